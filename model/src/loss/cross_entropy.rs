//! Weighted cross-entropy fused with log-softmax: `sum_n w_n (-log softmax(z_n)[y_n - 1]) / sum_n w_n`
//! over the points with a training id (id 0 is ignored: it counts neither in the sum nor in the
//! normaliser, like PyTorch's `ignore_index` with class weights). Fusing saves the `[N, 19]` log-probability
//! tensor; the backward recomputes the softmax from the logits the tape keeps anyway.

use autograd::parallel::for_each_row;
use autograd::parallel::sum_by;
use autograd::{record_with, Error, Float, Result, Tensor, Var};
use std::sync::Arc;

/// Checks `[N, C]` logits against per-point targets (0..=C) and returns C.
pub(crate) fn check_logits<T: Float>(op: &str, logits: &Var<T>, targets: &[u32]) -> Result<usize> {
    let c = match logits.shape() {
        [n, c] if *n == targets.len() && *c > 0 => *c,
        s => {
            return Err(Error::new(
                op,
                format!("logits of shape {s:?} for {} targets (expected [N, C])", targets.len()),
            ))
        }
    };
    if let Some((n, t)) = targets.iter().enumerate().find(|(_, &t)| t as usize > c) {
        return Err(Error::new(op, format!("target {t} of point {n} is above {c} classes")));
    }
    Ok(c)
}

/// Row `r`'s log-sum-exp.
fn lse<T: Float>(row: &[T]) -> f64 {
    let m = row.iter().fold(row[0], |m, &v| m.max(v)).to_f64();
    m + row.iter().map(|v| (v.to_f64() - m).exp()).sum::<f64>().ln()
}

/// The weighted mean negative log-likelihood of `logits [N, C]`; `targets[n]` in 0..=C (0 ignored,
/// t means column t-1), `weights[n] >= 0` per point. A scan with no weighted point gives 0.
pub fn weighted_cross_entropy<T: Float>(logits: &Var<T>, targets: &Arc<[u32]>, weights: &Arc<[f64]>) -> Result<Var<T>> {
    const OP: &str = "weighted_cross_entropy";
    let c = check_logits(OP, logits, targets)?;
    if weights.len() != targets.len() {
        return Err(Error::new(OP, format!("{} weights for {} points", weights.len(), targets.len())));
    }
    let w_of = |n: usize| if targets[n] == 0 { 0.0 } else { weights[n] };
    let n = targets.len();
    let total_w = sum_by::<f64>(n, w_of);
    if total_w <= 0.0 {
        return Ok(Var::constant(Tensor::scalar(T::ZERO)));
    }
    let z = logits.value().data();
    let nll = sum_by::<f64>(n, |i| {
        let w = w_of(i);
        if w == 0.0 {
            return 0.0;
        }
        let row = &z[i * c..(i + 1) * c];
        w * (lse(row) - row[targets[i] as usize - 1].to_f64())
    });
    let y = Tensor::scalar(T::from_f64(nll / total_w));
    record_with(OP, &[logits], y, |_| {
        let (zs, targets, weights) = (logits.value().clone(), targets.clone(), weights.clone());
        move |g, _| {
            let scale = g.data()[0].to_f64() / total_w;
            let z = zs.data();
            let mut dz = vec![T::ZERO; z.len()];
            for_each_row(&mut dz, c, |i, out| {
                let t = targets[i] as usize;
                if t == 0 || weights[i] == 0.0 {
                    return;
                }
                let row = &z[i * c..(i + 1) * c];
                let l = lse(row);
                let k = scale * weights[i];
                for j in 0..c {
                    let p = (row[j].to_f64() - l).exp();
                    out[j] = T::from_f64(k * (p - if j + 1 == t { 1.0 } else { 0.0 }));
                }
            });
            vec![Some(Tensor::new(dz, zs.shape()).expect("shape"))]
        }
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use autograd::check_op;
    use autograd::gradcheck::uniform;

    #[test]
    fn gradients_with_weights_and_ignored_points() {
        let targets: Arc<[u32]> = vec![1, 0, 3, 5, 2, 0, 5, 4, 1, 3].into();
        let weights: Arc<[f64]> = vec![1.0, 7.0, 0.5, 3.0, 2.0, 1.0, 1.0, 0.0, 1.5, 1.0].into();
        check_op!("weighted_cross_entropy", vec![uniform(&[10, 5], -3.0, 3.0, 1)], |v| weighted_cross_entropy(
            &v[0], &targets, &weights
        ))
        .unwrap();
        // Large enough for the parallel paths.
        let n = 5000;
        let targets: Arc<[u32]> = (0..n).map(|i| ((i * 7) % 20) as u32).collect::<Vec<_>>().into();
        let weights: Arc<[f64]> = (0..n).map(|i| 0.5 + (i % 3) as f64).collect::<Vec<_>>().into();
        check_op!("weighted_cross_entropy", vec![uniform(&[n, 19], -3.0, 3.0, 2)], |v| weighted_cross_entropy(
            &v[0], &targets, &weights
        ))
        .unwrap();
    }

    #[test]
    fn matches_a_hand_computation() {
        let z = Tensor::new(vec![0.0, 1.0, 2.0, 1.0, 0.0, 0.0], &[2, 3]).unwrap();
        let t: Arc<[u32]> = vec![3, 1].into();
        let w: Arc<[f64]> = vec![2.0, 1.0].into();
        let l = weighted_cross_entropy(&Var::<f64>::constant(z), &t, &w).unwrap();
        let lse0 = (1.0f64 + 1f64.exp() + 2f64.exp()).ln();
        let lse1 = (1f64.exp() + 2.0).ln();
        let want = (2.0 * (lse0 - 2.0) + (lse1 - 1.0)) / 3.0;
        assert!((l.value().data()[0] - want).abs() < 1e-15);
        let none: Arc<[u32]> = vec![0, 0].into();
        let z = Var::<f64>::constant(Tensor::zeros(&[2, 3]));
        assert_eq!(weighted_cross_entropy(&z, &none, &w).unwrap().value().data(), &[0.0]);
        let bad: Arc<[u32]> = vec![4, 0].into();
        assert!(weighted_cross_entropy(&z, &bad, &w).unwrap_err().to_string().contains("target 4"));
    }
}
