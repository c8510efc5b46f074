//! Row gather by an index list and its adjoint, the row scatter-add; both are each other's backward.
//!
//! Scatter-add runs through an [`InverseIndex`](crate::InverseIndex) (a CSR transpose of the index list): every output row is
//! owned by one task, which adds its contributions in increasing source order. No atomics, so the result
//! is bit-identical whatever the thread count.

use crate::element::Float;
use crate::error::{Error, Result};
use crate::inverse_index::InverseIndex;
use crate::parallel;
use crate::tensor::Tensor;
use crate::var::{record, Var};
use std::sync::Arc;

fn check_index(op: &str, index: &[u32], n_rows: usize) -> Result<()> {
    if let Some((p, &r)) = index.iter().enumerate().find(|(_, &r)| r as usize >= n_rows) {
        return Err(Error::new(op, format!("index[{p}] = {r} is out of range for {n_rows} rows")));
    }
    Ok(())
}

/// Rows of `x` picked by `index`.
fn gather_tensor<T: Float>(x: &Tensor<T>, index: &[u32]) -> Tensor<T> {
    let (_, cols) = x.rows_cols();
    let mut shape = x.shape().to_vec();
    shape[0] = index.len();
    let xd = x.data();
    let mut out = vec![T::ZERO; index.len() * cols];
    parallel::for_each_row(&mut out, cols, |i, row| {
        let r = index[i] as usize;
        row.copy_from_slice(&xd[r * cols..(r + 1) * cols]);
    });
    Tensor::from_vec(out, &shape)
}

impl<T: Float> Var<T> {
    /// `out[i] = self[index[i]]` along the first axis. Backward: scatter-add of the rows.
    pub fn gather_rows(&self, index: &Arc<[u32]>) -> Result<Var<T>> {
        if self.shape().is_empty() {
            return Err(Error::new("gather_rows", "cannot gather rows of a scalar"));
        }
        let n_rows = self.shape()[0];
        check_index("gather_rows", index, n_rows)?;
        let y = gather_tensor(self.value(), index);
        let in_shape = self.shape().to_vec();
        let index = index.clone();
        record("gather_rows", &[self], y, move |g, _| {
            let (_, cols) = g.rows_cols();
            let inv = InverseIndex::build(&index, n_rows);
            vec![Some(Tensor::from_vec(inv.scatter_add(g.data(), cols), &in_shape))]
        })
    }

    /// `out[index[i]] += self[i]` into `n_rows` zero rows. Backward: gather of the rows.
    pub fn scatter_add_rows(&self, index: &Arc<[u32]>, n_rows: usize) -> Result<Var<T>> {
        if self.shape().first() != Some(&index.len()) {
            return Err(Error::new(
                "scatter_add_rows",
                format!("{} indices for source of shape {:?}", index.len(), self.shape()),
            ));
        }
        check_index("scatter_add_rows", index, n_rows)?;
        let (_, cols) = self.value().rows_cols();
        let mut shape = self.shape().to_vec();
        shape[0] = n_rows;
        let inv = InverseIndex::build(index, n_rows);
        let y = Tensor::from_vec(inv.scatter_add(self.value().data(), cols), &shape);
        let index = index.clone();
        record("scatter_add_rows", &[self], y, move |g, _| vec![Some(gather_tensor(g, &index))])
    }
}

#[cfg(test)]
mod tests {
    use crate::check_op;
    use crate::gradcheck::uniform;
    use std::sync::Arc;

    #[test]
    fn gather_with_repeats_and_scatter_add() {
        let idx: Arc<[u32]> = vec![2, 0, 2, 3, 2, 1].into();
        let i2 = idx.clone();
        check_op!("gather_rows", vec![uniform(&[5, 3], -1.0, 1.0, 1)], |v| v[0].gather_rows(&i2)).unwrap();
        check_op!("scatter_add_rows", vec![uniform(&[6, 3], -1.0, 1.0, 2)], |v| v[0].scatter_add_rows(&idx, 5))
            .unwrap();
    }

    #[test]
    fn large_gather_runs_the_parallel_path() {
        let idx: Arc<[u32]> = (0..40_000u32).map(|i| (i * 7919) % 3000).collect::<Vec<_>>().into();
        check_op!("gather_rows", vec![uniform(&[3000, 4], -1.0, 1.0, 3)], |v| v[0].gather_rows(&idx)).unwrap();
    }

    #[test]
    fn bad_indices_are_errors() {
        use crate::{Tensor, Var};
        let x = Var::constant(Tensor::<f32>::zeros(&[3, 2]));
        let e = x.gather_rows(&vec![0u32, 3].into()).unwrap_err().to_string();
        assert!(e.contains("index[1] = 3") && e.contains("3 rows"), "{e}");
        assert!(x.scatter_add_rows(&vec![0u32].into(), 4).is_err());
    }
}
