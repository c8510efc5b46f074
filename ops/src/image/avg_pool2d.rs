//! Average pooling of a channels-last image `[H, W, C]`, PyTorch's `AvgPool2d` with its default
//! `count_include_pad = True` (every window divides by `k * k`, padding counting as zeros); SalsaNext
//! pools 3x3, stride 2, padding 1. The backward is a gather (each input pixel sums the windows that
//! cover it), so every gradient element is owned by one task.

use crate::error::OpsError;
use autograd::parallel::for_each_row;
use autograd::{is_recording, record, Float, Tensor, Var};

/// Window, stride and zero padding of a square pooling.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct PoolSpec {
    /// Window side.
    pub(crate) kernel: usize,
    /// Step between windows.
    pub(crate) stride: usize,
    /// Zeros added on every side.
    pub(crate) padding: usize,
}

impl PoolSpec {
    /// SalsaNext's pooling: 3x3, stride 2, padding 1 (halves even sizes).
    pub const SALSANEXT: PoolSpec = PoolSpec { kernel: 3, stride: 2, padding: 1 };

    /// Output length along an axis of length `n` (`floor((n + 2p - k) / s) + 1`), `None` if empty.
    pub(crate) fn out_len(&self, n: usize) -> Option<usize> {
        (n + 2 * self.padding).checked_sub(self.kernel).map(|r| r / self.stride + 1)
    }

    /// The output indices whose window covers input index `i` (of an axis with `out` outputs).
    fn covering(&self, i: usize, out: usize) -> std::ops::Range<usize> {
        let (i, p, k, s) = (i as isize, self.padding as isize, self.kernel as isize, self.stride as isize);
        let lo = (i + p - k + 1).max(0);
        let lo = (lo + s - 1) / s;
        let hi = ((i + p) / s + 1).min(out as isize);
        lo as usize..(hi.max(lo)) as usize
    }

    /// The input indices in window `o` (clipped to the image).
    fn window(&self, o: usize, n: usize) -> std::ops::Range<usize> {
        let start = (o * self.stride) as isize - self.padding as isize;
        let lo = start.max(0) as usize;
        let hi = ((start + self.kernel as isize).max(0) as usize).min(n);
        lo..hi.max(lo)
    }
}

/// Average pooling `[H, W, C] -> [Ho, Wo, C]` on the tape.
pub fn avg_pool2d<T: Float>(x: &Var<T>, spec: PoolSpec) -> autograd::Result<Var<T>> {
    const OP: &str = "avg_pool2d";
    let (h, w, c) = match x.shape() {
        [h, w, c] => (*h, *w, *c),
        s => return Err(OpsError::new(OP, format!("input must be an image [H, W, C], got shape {s:?}")).into()),
    };
    if spec.kernel == 0 || spec.stride == 0 || spec.padding * 2 > spec.kernel {
        return Err(OpsError::new(OP, format!("{spec:?}: need kernel, stride >= 1 and padding <= kernel / 2")).into());
    }
    let (ho, wo) = match (spec.out_len(h), spec.out_len(w)) {
        (Some(a), Some(b)) => (a, b),
        _ => return Err(OpsError::new(OP, format!("input {:?} is smaller than the {spec:?} window", x.shape())).into()),
    };
    let inv = T::from_f64(1.0 / (spec.kernel * spec.kernel) as f64);
    let xd = x.value().data();
    let mut y = vec![T::ZERO; ho * wo * c];
    for_each_row(&mut y, c, |p, out| {
        let (oy, ox) = (p / wo, p % wo);
        for iy in spec.window(oy, h) {
            for ix in spec.window(ox, w) {
                out.iter_mut().zip(&xd[(iy * w + ix) * c..][..c]).for_each(|(o, &v)| *o += v);
            }
        }
        out.iter_mut().for_each(|o| *o *= inv);
    });
    let y = Tensor::new(y, &[ho, wo, c])?;
    if !is_recording(&[x]) {
        return Ok(Var::constant(y));
    }
    record(OP, &[x], y, move |g, _| {
        let gd = g.data();
        let mut dx = vec![T::ZERO; h * w * c];
        for_each_row(&mut dx, c, |p, out| {
            let (iy, ix) = (p / w, p % w);
            for oy in spec.covering(iy, ho) {
                for ox in spec.covering(ix, wo) {
                    out.iter_mut().zip(&gd[(oy * wo + ox) * c..][..c]).for_each(|(o, &v)| *o += v);
                }
            }
            out.iter_mut().for_each(|o| *o *= inv);
        });
        vec![Some(Tensor::new(dx, &[h, w, c]).expect("input shape"))]
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use autograd::check_op;
    use autograd::gradcheck::uniform;

    #[test]
    fn values_count_the_padding_as_zeros() {
        // 4 x 4 single-channel image 0..16: output 2 x 2; the corner window holds 0,1,4,5 of 9 cells.
        let x = Var::constant(Tensor::new((0..16).map(|v| v as f64).collect(), &[4, 4, 1]).unwrap());
        let y = avg_pool2d(&x, PoolSpec::SALSANEXT).unwrap();
        assert_eq!(y.shape(), &[2, 2, 1]);
        let d = y.value().data();
        assert!((d[0] - 10.0 / 9.0).abs() < 1e-15);
        // Window centred on (2, 2): rows 1..=3, cols 1..=3.
        let centre: f64 = [5, 6, 7, 9, 10, 11, 13, 14, 15].iter().map(|&v| v as f64).sum();
        assert!((d[3] - centre / 9.0).abs() < 1e-15);
        assert_eq!(PoolSpec::SALSANEXT.out_len(64), Some(32));
        assert_eq!(PoolSpec::SALSANEXT.out_len(2048), Some(1024));
        assert_eq!(PoolSpec::SALSANEXT.out_len(5), Some(3));
    }

    #[test]
    fn gradients() {
        for (h, w) in [(6, 8), (5, 7)] {
            check_op!("avg_pool2d", vec![uniform(&[h, w, 3], -1.0, 1.0, h as u64)], |v| avg_pool2d(
                &v[0],
                PoolSpec::SALSANEXT
            ))
            .unwrap();
        }
        let other = PoolSpec { kernel: 2, stride: 2, padding: 0 };
        check_op!("avg_pool2d 2x2", vec![uniform(&[4, 6, 2], -1.0, 1.0, 3)], |v| avg_pool2d(&v[0], other)).unwrap();
        // Large enough for the parallel rows.
        check_op!("avg_pool2d (large)", vec![uniform(&[64, 128, 8], -1.0, 1.0, 4)], |v| avg_pool2d(
            &v[0],
            PoolSpec::SALSANEXT
        ))
        .unwrap();
    }

    #[test]
    fn bad_inputs_are_errors() {
        assert!(avg_pool2d(&Var::constant(Tensor::<f64>::zeros(&[4, 4])), PoolSpec::SALSANEXT).is_err());
        let bad = PoolSpec { kernel: 3, stride: 0, padding: 1 };
        assert!(avg_pool2d(&Var::constant(Tensor::<f64>::zeros(&[4, 4, 1])), bad).is_err());
    }
}
