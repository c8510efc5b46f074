//! The impurity loss (paper Eq. 1): the share of the soft confusion matrix outside its column maxima,
//! `L_imp = (sum S - sum_j max_i S[i][j]) / sum S`. Each column's maximum links a predicted cluster to one
//! object; everything else in the column is that cluster mixing objects. Ties go to the first row
//! (`max_axis`), and the gradient of a column maximum goes to that cell only.
//!
//! **Log form (beyond the paper).** With rows summing to 1, `sum S = G` and `L_imp = 1 - mean_i own_i`,
//! where `own_i` is the sum of the column maxima in row i (object i's share of the clusters it leads).
//! Through the softmax the gradient on a point of object i is proportional to its probabilities in
//! those clusters: an object merged into another's cluster leads only near-empty columns, so the pull
//! that would give it a cluster of its own vanishes with their probabilities (the merged state is almost
//! stationary; docs/clustering.md). [`ImpurityForm::Log`] takes `-mean_i ln own_i` instead: the same
//! minimum (0 at pure clusters), with each object's gradient divided by its own share, so a merged
//! object is pulled at full strength. The gradient per point stays bounded: a point's term is its share
//! of `own_i` over the object's size.

use autograd::{Error, Float, Result, Tensor, Var};

/// Which form of the impurity loss is minimised.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ImpurityForm {
    /// The paper's Eq. 1: the share of `S` outside the column maxima.
    #[default]
    Share,
    /// `-mean_i ln own_i` (see the module comment); objects leading no column count as `own = 1e-6`.
    Log,
}

/// Floor of `own_i` in the log form: an object that leads no column has no cluster to be pulled into.
pub(crate) const OWN_FLOOR: f64 = 1e-6;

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

/// `own_i`: the sum of the column maxima in each row of `s [G, K]`, as `[G]`.
pub(crate) fn own_shares<T: Float>(s: &Var<T>) -> Result<Var<T>> {
    let (g, k) = match s.shape() {
        [g, k] if *g > 0 && *k > 0 => (*g, *k),
        sh => return Err(Error::new("own_shares", format!("soft confusion matrix of shape {sh:?}, expected [G, K]"))),
    };
    let mut mask = vec![T::ZERO; g * k];
    for (j, i) in column_max_rows(s.value().data(), g, k).into_iter().enumerate() {
        mask[i * k + j] = T::ONE;
    }
    s.mul(&Var::constant(Tensor::new(mask, &[g, k])?))?.sum_axis(1, false)
}

/// The impurity loss of `s [G, K]` in the chosen form.
pub(crate) fn impurity_of<T: Float>(s: &Var<T>, form: ImpurityForm) -> Result<Var<T>> {
    match form {
        ImpurityForm::Share => impurity(s),
        ImpurityForm::Log => Ok(own_shares(s)?.clamp(OWN_FLOOR, f64::INFINITY).log().mean().neg()),
    }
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
    fn log_form_gradients_and_values() {
        for (g, k, seed) in [(3, 5, 11), (4, 12, 12), (1, 6, 13)] {
            check_op!("log impurity", vec![separated(g, k, 1e-3, seed)], |v| impurity_of(&v[0], ImpurityForm::Log))
                .unwrap();
        }
        // Rows summing to 1: the share form is 1 - mean own; the log form is 0 only when pure.
        let s = Tensor::new(vec![0.9, 0.1, 0.0, 0.2, 0.7, 0.1], &[2, 3]).unwrap();
        let v = |f| impurity_of(&Var::<f64>::constant(s.clone()), f).unwrap().value().data()[0];
        // Column maxima: 0.9 (row 0), 0.7 and 0.1 (row 1): own = [0.9, 0.8].
        assert!((v(ImpurityForm::Share) - (1.0 - 0.85)).abs() < 1e-12);
        assert!((v(ImpurityForm::Log) + (0.9f64.ln() + 0.8f64.ln()) / 2.0).abs() < 1e-12);
        let pure = Tensor::new(vec![1.0, 0.0, 0.0, 0.0, 0.5, 0.5], &[2, 3]).unwrap();
        assert_eq!(impurity_of(&Var::<f64>::constant(pure), ImpurityForm::Log).unwrap().value().data(), &[0.0]);
        // An object that leads no column sits at the floor, not at infinity.
        let merged = Tensor::new(vec![0.6, 0.4, 0.5, 0.3], &[2, 2]).unwrap();
        let l = impurity_of(&Var::<f64>::constant(merged), ImpurityForm::Log).unwrap().value().data()[0];
        assert!((l + (1.0f64.ln() + OWN_FLOOR.ln()) / 2.0).abs() < 1e-12, "{l}");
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
