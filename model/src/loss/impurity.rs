//! The impurity loss (paper Eq. 1): the share of the soft confusion matrix outside its column maxima,
//! `L_imp = (sum S - sum_j max_i S[i][j]) / sum S`. Each column's maximum links a predicted cluster to one
//! object; everything else in the column is that cluster mixing objects. Ties go to the first row
//! (`max_axis`), and the gradient of a column maximum goes to that cell only.

use autograd::{Error, Float, Result, Var};

/// For each column of `s [G, K]` (row-major), the row of its maximum (first row on ties).
pub fn column_max_rows<T: Float>(s: &[T], rows: usize, cols: usize) -> Vec<usize> {
    (0..cols).map(|j| (1..rows).fold(0, |b, i| if s[i * cols + j] > s[b * cols + j] { i } else { b })).collect()
}

/// `L_imp` of a soft confusion matrix `[G, K]` (G, K >= 1).
pub fn impurity<T: Float>(s: &Var<T>) -> Result<Var<T>> {
    if !matches!(s.shape(), [g, k] if *g > 0 && *k > 0) {
        return Err(Error::new(
            "impurity",
            format!("soft confusion matrix of shape {:?}, expected non-empty [G, K]", s.shape()),
        ));
    }
    let total = s.sum();
    let maxima = s.max_axis(0, false)?.sum();
    total.sub(&maxima)?.div(&total)
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use autograd::check_op;
    use autograd::gradcheck::uniform;
    use autograd::Tensor;

    /// Random matrices whose column maxima lead the runner-up by more than `gap` (away from ties, so
    /// the finite differences never cross a selection boundary).
    pub(crate) fn separated(g: usize, k: usize, gap: f64, mut seed: u64) -> Tensor<f64> {
        loop {
            let t = uniform(&[g, k], 0.0, 1.0, seed);
            let ok = (0..k).all(|j| {
                let mut col: Vec<f64> = (0..g).map(|i| t.data()[i * k + j]).collect();
                col.sort_by(|a, b| b.total_cmp(a));
                g < 2 || col[0] - col[1] > gap
            });
            if ok {
                return t;
            }
            seed += 1000;
        }
    }

    #[test]
    fn gradients_away_from_ties() {
        for (g, k, seed) in [(3, 5, 1), (4, 12, 2), (1, 6, 3)] {
            check_op!("impurity", vec![separated(g, k, 1e-3, seed)], |v| impurity(&v[0])).unwrap();
        }
    }

    #[test]
    fn values() {
        // Perfect: each column has a single non-zero cell.
        let s = Tensor::new(vec![1.0, 0.0, 0.0, 0.0, 0.5, 0.5], &[2, 3]).unwrap();
        assert_eq!(impurity(&Var::<f64>::constant(s.clone())).unwrap().value().data(), &[0.0]);
        assert_eq!(column_max_rows(s.data(), 2, 3), vec![0, 1, 1]);
        // Two objects in one cluster: half of the mass is outside the maxima.
        let merged = Tensor::new(vec![1.0, 0.0, 1.0, 0.0], &[2, 2]).unwrap();
        assert_eq!(impurity(&Var::<f64>::constant(merged.clone())).unwrap().value().data(), &[0.5]);
        assert_eq!(column_max_rows(merged.data(), 2, 2), vec![0, 0]);
        assert!(impurity(&Var::<f64>::constant(Tensor::zeros(&[0, 3]))).is_err());
    }
}
