//! Channel dropout (PyTorch's `Dropout2d`): each channel of the image is zeroed with probability `p` and
//! the others scaled by `1 / (1 - p)`. The mask is drawn from a ChaCha8 generator seeded by the caller
//! (deterministic: the same seed drops the same channels); the caller skips the op in evaluation.

use crate::error::OpsError;
use autograd::parallel::for_each_row;
use autograd::{is_recording, record, Float, Tensor, Var};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// The kept-channel scales of `channels` channels at drop probability `p` for `seed`: 0 or `1 / (1 - p)`.
pub(crate) fn channel_scales(channels: usize, p: f64, seed: u64) -> Vec<f64> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    (0..channels).map(|_| if rng.random::<f64>() < p { 0.0 } else { 1.0 / (1.0 - p) }).collect()
}

/// Dropout2d of `x [H, W, C]` with probability `p` in `[0, 1)` and mask seed `seed`.
pub fn dropout2d<T: Float>(x: &Var<T>, p: f64, seed: u64) -> autograd::Result<Var<T>> {
    const OP: &str = "dropout2d";
    let c = match x.shape() {
        [_, _, c] => *c,
        s => return Err(OpsError::new(OP, format!("input must be an image [H, W, C], got shape {s:?}")).into()),
    };
    if !(0.0..1.0).contains(&p) {
        return Err(OpsError::new(OP, format!("drop probability {p} must be in [0, 1)")).into());
    }
    if p == 0.0 {
        return Ok(x.clone());
    }
    let scale: Vec<T> = channel_scales(c, p, seed).into_iter().map(T::from_f64).collect();
    let apply = move |src: &[T], scale: &[T]| {
        let mut out = vec![T::ZERO; src.len()];
        for_each_row(&mut out, c, |i, row| {
            row.iter_mut().zip(&src[i * c..][..c]).zip(scale).for_each(|((o, &v), &s)| *o = v * s)
        });
        out
    };
    let y = Tensor::new(apply(x.value().data(), &scale), x.shape())?;
    if !is_recording(&[x]) {
        return Ok(Var::constant(y));
    }
    let shape = x.shape().to_vec();
    record(OP, &[x], y, move |g, _| vec![Some(Tensor::new(apply(g.data(), &scale), &shape).expect("shape"))])
}

#[cfg(test)]
mod tests {
    use super::*;
    use autograd::check_op;
    use autograd::gradcheck::uniform;

    #[test]
    fn drops_whole_channels_deterministically() {
        let x = Var::constant(Tensor::<f64>::ones(&[4, 5, 64]));
        let y = dropout2d(&x, 0.25, 7).unwrap();
        let d = y.value().data();
        let dropped: Vec<bool> = (0..64).map(|ch| d[ch] == 0.0).collect();
        for p in 0..20 {
            for ch in 0..64 {
                let v = d[p * 64 + ch];
                assert_eq!(v == 0.0, dropped[ch], "channel {ch} is dropped at every pixel or none");
                assert!(v == 0.0 || (v - 1.0 / 0.75).abs() < 1e-15);
            }
        }
        let n = dropped.iter().filter(|&&b| b).count();
        assert!((6..=28).contains(&n), "{n} of 64 dropped at p = 0.25");
        assert_eq!(dropout2d(&x, 0.25, 7).unwrap().value(), y.value());
        assert_ne!(dropout2d(&x, 0.25, 8).unwrap().value(), y.value());
        assert_eq!(dropout2d(&x, 0.0, 7).unwrap().value(), x.value());
        assert!(dropout2d(&x, 1.0, 7).is_err());
    }

    #[test]
    fn gradients() {
        check_op!("dropout2d", vec![uniform(&[3, 4, 6], -1.0, 1.0, 1)], |v| dropout2d(&v[0], 0.4, 3)).unwrap();
        check_op!("dropout2d (large)", vec![uniform(&[32, 64, 16], -1.0, 1.0, 2)], |v| dropout2d(&v[0], 0.2, 4))
            .unwrap();
    }
}
