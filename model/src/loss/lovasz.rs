//! Lovász-softmax (Berman et al., CVPR 2018) over the classes present in the scan's labels: for each such
//! class c, the Lovász extension of the Jaccard loss evaluated at the errors `e_i = |[y_i = c] - p_i(c)|`
//! of the labelled points, then the mean over those classes.
//!
//! With the errors sorted in decreasing order (ties by point index, i.e. a stable sort) and `g` the 0/1
//! ground truth in that order, `J_k = 1 - (G - cumsum(g)_k) / (G + cumsum(1 - g)_k)` and the Lovász
//! gradient is `d_1 = J_1, d_k = J_k - J_(k-1)`; `loss_c = sum_k e_k d_k`. The gradient flows through `e`
//! only (the order and `d` are piecewise constant), then through the softmax.

use super::cross_entropy::check_logits;
use autograd::parallel::for_each_row;
use autograd::{record_with, Float, Result, Tensor, Var};
use rayon::prelude::*;
use std::sync::Arc;

/// One class's loss and `d loss_c / d p_i(c)` for every labelled point i.
fn lovasz_class(probs: &[f64], cols: usize, class: usize, fg: &[bool]) -> (f64, Vec<f64>) {
    let l = fg.len();
    let err = |i: usize| {
        let p = probs[i * cols + class];
        if fg[i] {
            1.0 - p
        } else {
            p
        }
    };
    let mut order: Vec<(f64, u32)> = (0..l).map(|i| (err(i), i as u32)).collect();
    order.sort_unstable_by(|a, b| b.0.total_cmp(&a.0).then(a.1.cmp(&b.1)));
    let total_fg = fg.iter().filter(|&&f| f).count() as f64;
    let (mut cum_fg, mut cum_bg, mut prev_j) = (0.0, 0.0, 0.0);
    let (mut loss, mut grad) = (0.0, vec![0.0; l]);
    for &(e, i) in &order {
        if fg[i as usize] {
            cum_fg += 1.0;
        } else {
            cum_bg += 1.0;
        }
        let j = 1.0 - (total_fg - cum_fg) / (total_fg + cum_bg);
        let d = j - prev_j;
        prev_j = j;
        loss += e * d;
        // de/dp is -1 for a foreground point (e = 1 - p) and +1 otherwise (e = p).
        grad[i as usize] = if fg[i as usize] { -d } else { d };
    }
    (loss, grad)
}

/// The Lovász-softmax loss of `logits [N, C]` with `targets[n]` in 0..=C (0 ignored, t means column
/// t-1). A scan without labelled points gives 0.
pub fn lovasz_softmax<T: Float>(logits: &Var<T>, targets: &Arc<[u32]>) -> Result<Var<T>> {
    const OP: &str = "lovasz_softmax";
    let c = check_logits(OP, logits, targets)?;
    let labelled: Vec<u32> = (0..targets.len() as u32).filter(|&n| targets[n as usize] != 0).collect();
    if labelled.is_empty() {
        return Ok(Var::constant(Tensor::scalar(T::ZERO)));
    }
    let z = logits.value().data();
    let mut probs = vec![0.0f64; labelled.len() * c];
    for_each_row(&mut probs, c, |r, row| {
        let zr = &z[labelled[r] as usize * c..(labelled[r] as usize + 1) * c];
        let m = zr.iter().fold(zr[0], |m, &v| m.max(v)).to_f64();
        let mut s = 0.0;
        for (p, v) in row.iter_mut().zip(zr) {
            *p = (v.to_f64() - m).exp();
            s += *p;
        }
        row.iter_mut().for_each(|p| *p /= s);
    });
    let mut present = vec![false; c];
    for &n in &labelled {
        present[targets[n as usize] as usize - 1] = true;
    }
    let classes: Vec<usize> = (0..c).filter(|&k| present[k]).collect();
    let per_class: Vec<(f64, Vec<f64>)> = classes
        .par_iter()
        .map(|&k| {
            let fg: Vec<bool> = labelled.iter().map(|&n| targets[n as usize] as usize == k + 1).collect();
            lovasz_class(&probs, c, k, &fg)
        })
        .collect();
    let n_present = classes.len() as f64;
    let loss = per_class.iter().fold(0.0, |s, (l, _)| s + l) / n_present;
    let y = Tensor::scalar(T::from_f64(loss));
    record_with(OP, &[logits], y, |_| {
        let shape = logits.shape().to_vec();
        move |g, _| {
            let scale = g.data()[0].to_f64() / n_present;
            // d loss / d p, then through the softmax: dz = p * (dp - sum(dp * p)).
            let mut dz_rows = vec![0.0f64; labelled.len() * c];
            for_each_row(&mut dz_rows, c, |r, row| {
                for (&k, (_, gk)) in classes.iter().zip(&per_class) {
                    row[k] = scale * gk[r];
                }
                let pr = &probs[r * c..(r + 1) * c];
                let dot: f64 = row.iter().zip(pr).map(|(d, p)| d * p).sum();
                for (d, p) in row.iter_mut().zip(pr) {
                    *d = p * (*d - dot);
                }
            });
            let mut dz = vec![T::ZERO; shape.iter().product()];
            for (r, &n) in labelled.iter().enumerate() {
                let out = &mut dz[n as usize * c..(n as usize + 1) * c];
                for (o, v) in out.iter_mut().zip(&dz_rows[r * c..(r + 1) * c]) {
                    *o = T::from_f64(*v);
                }
            }
            vec![Some(Tensor::new(dz, &shape).expect("shape"))]
        }
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use autograd::check_op;
    use autograd::gradcheck::uniform;

    #[test]
    fn gradients_with_ignored_points_and_absent_classes() {
        // Class 4 never appears, and point 2 and 6 are ignored.
        let targets: Arc<[u32]> = vec![1, 2, 0, 3, 5, 1, 0, 2, 5, 3, 1, 2].into();
        check_op!("lovasz_softmax", vec![uniform(&[12, 5], -2.0, 2.0, 1)], |v| lovasz_softmax(&v[0], &targets))
            .unwrap();
        let n = 3000;
        let targets: Arc<[u32]> = (0..n).map(|i| ((i * 13) % 20) as u32).collect::<Vec<_>>().into();
        check_op!("lovasz_softmax", vec![uniform(&[n, 19], -2.0, 2.0, 2)], |v| lovasz_softmax(&v[0], &targets))
            .unwrap();
    }

    #[test]
    fn hard_predictions_give_one_minus_miou() {
        // Near one-hot logits: the Lovász loss tends to 1 - mean IoU over present classes.
        let targets: Arc<[u32]> = vec![1, 1, 2, 2, 3, 0].into();
        let pred = [1usize, 2, 2, 2, 3, 1];
        let mut z = vec![0.0; 6 * 3];
        for (n, &p) in pred.iter().enumerate() {
            z[n * 3 + p - 1] = 60.0;
        }
        let l = lovasz_softmax(&Var::<f64>::constant(Tensor::new(z, &[6, 3]).unwrap()), &targets).unwrap();
        // IoU: class 1 = 1/2, class 2 = 2/3, class 3 = 1.
        let want = 1.0 - (0.5 + 2.0 / 3.0 + 1.0) / 3.0;
        assert!((l.value().data()[0] - want).abs() < 1e-12, "{}", l.value().data()[0]);
        let none: Arc<[u32]> = vec![0; 6].into();
        let z = Var::<f64>::constant(Tensor::zeros(&[6, 3]));
        assert_eq!(lovasz_softmax(&z, &none).unwrap().value().data(), &[0.0]);
    }
}
