//! The fragmentation loss (paper Eq. 2): `L_fr = sum(F(S) / F(S)) / N`, where the fragments F(S) are the
//! column maxima of a row other than that row's largest column maximum (an object split over clusters).
//!
//! **The division.** Literally `x / x` is 1 with zero gradient and would train nothing. The project's
//! reading (docs/decisions.md item 1) holds the denominator constant: `F / stopgrad(F)`. The value counts the
//! fragments over N, and each fragment cell `S[i][j]` gets gradient `1 / (N S[i][j])`: pushing it down in
//! log space, which through the softmax stays bounded on the logits. [`FragmentDivision::Literal`] keeps
//! the zero-gradient reading for ablation.
//!
//! **Columns.** The paper takes the maxima over all N columns, so unused clusters count as fragments
//! (docs/decisions.md item 8). [`FragmentColumns::Active`] keeps only the columns that are the arg-max of at
//! least one object point; the result is still divided by N (the number of clusters), so both modes
//! weigh one fragment alike and their values compare directly.

use super::impurity::column_max_rows;
use autograd::{is_recording, record, Error, Float, Result, Tensor, Var};

/// How the Hadamard division of `L_fr` is differentiated.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum FragmentDivision {
    /// `F / stopgrad(F)`: each fragment contributes 1 to the value and `1 / (N F)` to the gradient.
    StopGradient,
    /// `F / F` taken literally: the same value, zero gradient (ablation only).
    Literal,
}

/// Which columns take part in the column maxima of `L_fr`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum FragmentColumns {
    /// All N clusters (the paper's definition).
    All,
    /// Only clusters that are the arg-max of at least one object point of the scan.
    Active,
}

/// The fragment cells `(row, column)` of `s [G, K]`, in increasing column order. `active` (one flag per
/// column) restricts the columns; `None` takes all. Ties: a column's maximum is its first maximal row,
/// and a row's largest maximum its first maximal column.
pub fn fragment_cells<T: Float>(s: &Tensor<T>, active: Option<&[bool]>) -> Result<Vec<(usize, usize)>> {
    let (g, k) = match s.shape() {
        [g, k] if *g > 0 && *k > 0 => (*g, *k),
        sh => {
            return Err(Error::new(
                "fragmentation",
                format!("soft confusion matrix of shape {sh:?}, expected non-empty [G, K]"),
            ))
        }
    };
    if let Some(a) = active {
        if a.len() != k {
            return Err(Error::new("fragmentation", format!("{} active flags for {k} columns", a.len())));
        }
    }
    let d = s.data();
    let rows = column_max_rows(d, g, k);
    let counts = |j: usize| active.is_none_or(|a| a[j]);
    // The largest column maximum of each row (first column on ties).
    let mut keep: Vec<Option<usize>> = vec![None; g];
    for j in (0..k).filter(|&j| counts(j)) {
        let i = rows[j];
        match keep[i] {
            Some(b) if d[i * k + j] <= d[i * k + b] => {}
            _ => keep[i] = Some(j),
        }
    }
    Ok((0..k).filter(|&j| counts(j) && keep[rows[j]] != Some(j)).map(|j| (rows[j], j)).collect())
}

/// `L_fr` of a soft confusion matrix `[G, K]`; `active` as in [`fragment_cells`].
pub fn fragmentation<T: Float>(s: &Var<T>, active: Option<&[bool]>, division: FragmentDivision) -> Result<Var<T>> {
    let cells = fragment_cells(s.value(), active)?;
    let k = s.shape()[1];
    // The value is the count: S / S is exactly 1 for every finite non-zero cell (and 0 / 0 is no fragment
    // worth a NaN).
    let y = Tensor::scalar(T::from_f64(cells.len() as f64 / k as f64));
    if division == FragmentDivision::Literal || cells.is_empty() || !is_recording(&[s]) {
        return Ok(Var::constant(y));
    }
    let denom: Vec<f64> = cells.iter().map(|&(i, j)| s.value().data()[i * k + j].to_f64()).collect();
    frozen_op(s, cells, denom, k, y)
}

/// `sum over cells of S[c] / denominators[c] / n_clusters` with the cells and denominators fixed: the
/// function whose gradient [`fragmentation`] (stop-gradient) gives at the point where they were taken.
/// Gradient checks use it with the cells and denominators frozen at the base point.
pub fn fragmentation_frozen<T: Float>(
    s: &Var<T>,
    cells: &[(usize, usize)],
    denominators: &[f64],
    n_clusters: usize,
) -> Result<Var<T>> {
    let (g, k) = match s.shape() {
        [g, k] => (*g, *k),
        sh => return Err(Error::new("fragmentation_frozen", format!("shape {sh:?}, expected [G, K]"))),
    };
    if cells.len() != denominators.len() || cells.iter().any(|&(i, j)| i >= g || j >= k) {
        return Err(Error::new(
            "fragmentation_frozen",
            format!("{} cells, {} denominators for shape {:?}", cells.len(), denominators.len(), s.shape()),
        ));
    }
    let d = s.value().data();
    let v: f64 = cells.iter().zip(denominators).map(|(&(i, j), q)| d[i * k + j].to_f64() / q).sum();
    let y = Tensor::scalar(T::from_f64(v / n_clusters as f64));
    frozen_op(s, cells.to_vec(), denominators.to_vec(), n_clusters, y)
}

fn frozen_op<T: Float>(
    s: &Var<T>,
    cells: Vec<(usize, usize)>,
    denom: Vec<f64>,
    n: usize,
    y: Tensor<T>,
) -> Result<Var<T>> {
    let shape = s.shape().to_vec();
    record("fragmentation", &[s], y, move |g, _| {
        let k = shape[1];
        let gv = g.data()[0].to_f64();
        let mut ds = vec![T::ZERO; shape[0] * k];
        for (&(i, j), &q) in cells.iter().zip(&denom) {
            let v = gv / (n as f64 * q);
            // A cell that underflowed to 0 gets no push (its points' probabilities are all 0 there).
            ds[i * k + j] = T::from_f64(if v.is_finite() { v } else { 0.0 });
        }
        vec![Some(Tensor::new(ds, &shape).expect("shape"))]
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use autograd::gradcheck::{gradcheck, uniform, Options};
    use autograd::Tape;

    fn t(v: &[f64], g: usize, k: usize) -> Tensor<f64> {
        Tensor::new(v.to_vec(), &[g, k]).unwrap()
    }

    #[test]
    fn fragments_of_the_papers_figure() {
        // 3 objects, 5 clusters. Columns 0 and 1 both peak in row 0 (object 0 split), column 2 in row 1,
        // columns 3 and 4 in row 2 (column 4 is an almost empty cluster).
        let s = t(&[0.5, 0.4, 0.05, 0.03, 0.02, 0.1, 0.1, 0.7, 0.05, 0.05, 0.05, 0.05, 0.1, 0.7, 0.1], 3, 5);
        assert_eq!(fragment_cells(&s, None).unwrap(), vec![(0, 1), (2, 4)]);
        let active = [true, true, true, true, false];
        assert_eq!(fragment_cells(&s, Some(&active)).unwrap(), vec![(0, 1)]);
        let l = fragmentation(&Var::constant(s), None, FragmentDivision::StopGradient).unwrap();
        assert_eq!(l.value().data(), &[2.0 / 5.0]);
    }

    #[test]
    fn stop_gradient_matches_the_frozen_function_and_its_gradcheck() {
        let s = crate::loss::impurity::tests::separated(4, 9, 1e-3, 5);
        let cells = fragment_cells(&s, None).unwrap();
        assert!(!cells.is_empty());
        let denom: Vec<f64> = cells.iter().map(|&(i, j)| s.data()[i * 9 + j]).collect();
        let grad = |f: &dyn Fn(&Var<f64>) -> Var<f64>| {
            let tape = Tape::new();
            let x = tape.leaf(s.clone());
            let y = f(&x);
            let g = tape.backward(&y).unwrap();
            (y.value().data()[0], g.get_or_zeros(&x))
        };
        let (v1, g1) = grad(&|x| fragmentation(x, None, FragmentDivision::StopGradient).unwrap());
        let (v2, g2) = grad(&|x| fragmentation_frozen(x, &cells, &denom, 9).unwrap());
        assert_eq!(v1, cells.len() as f64 / 9.0);
        assert!((v1 - v2).abs() < 1e-15);
        assert_eq!(g1, g2);
        for (&(i, j), q) in cells.iter().zip(&denom) {
            assert!((g1.data()[i * 9 + j] - 1.0 / (9.0 * q)).abs() < 1e-12);
        }
        // The frozen function's gradient against finite differences.
        let opts = Options::default();
        gradcheck(
            "fragmentation_frozen",
            |v: &[Var<f64>]| fragmentation_frozen(&v[0], &cells, &denom, 9),
            std::slice::from_ref(&s),
            &opts,
        )
        .unwrap();
        // Literal reading: same value, no gradient.
        let (v3, g3) = grad(&|x| fragmentation(x, None, FragmentDivision::Literal).unwrap());
        assert_eq!(v3, v1);
        assert_eq!(g3.max_abs(), 0.0);
    }

    #[test]
    fn bad_shapes_are_errors() {
        let s = uniform(&[2, 3], 0.0, 1.0, 1);
        assert!(fragment_cells(&s, Some(&[true])).is_err());
        assert!(fragment_cells(&Tensor::<f64>::zeros(&[0, 3]), None).is_err());
        assert!(fragmentation_frozen(&Var::constant(s), &[(2, 0)], &[1.0], 3).is_err());
    }
}
