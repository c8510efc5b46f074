//! 2-D convolution of a channels-last image `[H, W, Cin]` (stride 1, zero padding, dilation), as
//! SalsaNext uses it (kernels 1x1, 3x3, 2x2; dilation 1 or 2).
//!
//! Forward: im2col over fixed tiles of output pixels and one GEMM per tile with the weights
//! `[kh * kw * Cin, Cout]` (rows ordered (ky, kx, ci)). The input gradient is the same kernel run on the
//! output gradient with the flipped, transposed weights (a stride-1 convolution's adjoint is a
//! convolution), so every input pixel is owned by one tile: no scatter, no atomics. The weight gradient
//! sums tile products over a fixed number of tile groups, added in group order. Tiles and groups depend on
//! the sizes only, so the bits do not depend on the thread count; the tile bounds the im2col buffer.

use crate::error::{OpsError, Result};
use autograd::linalg::{gemm, Gemm, Operand};
use autograd::parallel::{column_sums, for_each_row, in_task, worth_parallel};
use autograd::{is_recording, record, Float, Tensor, Var};
use rayon::prelude::*;

/// Elements of one im2col tile (1 MiB in f32): small enough to stay in cache-sized pieces, large enough
/// for an efficient GEMM.
const TILE_ELEMS: usize = 1 << 18;
/// Most partial weight gradients summed (fixed, so the sum order never depends on the thread count).
const WEIGHT_GROUPS: usize = 8;

/// The geometry of a stride-1 convolution: kernel size, zero padding and dilation per axis.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Conv2dSpec {
    /// Kernel height.
    pub kh: usize,
    /// Kernel width.
    pub kw: usize,
    /// Zero rows added above and below.
    pub pad_h: usize,
    /// Zero columns added left and right.
    pub pad_w: usize,
    /// Spacing of the kernel taps (1 = dense).
    pub dilation: usize,
}

impl Conv2dSpec {
    /// A square `kernel x kernel` convolution with `padding` on every side and `dilation`.
    pub fn square(kernel: usize, padding: usize, dilation: usize) -> Self {
        Conv2dSpec { kh: kernel, kw: kernel, pad_h: padding, pad_w: padding, dilation }
    }

    /// Rows of the weight matrix for `cin` input channels: `kh * kw * cin`.
    pub fn weight_rows(&self, cin: usize) -> usize {
        self.kh * self.kw * cin
    }

    /// Output size for an `h x w` input (`h + 2 pad - dilation (k - 1)`), `None` when not positive.
    pub(crate) fn out_size(&self, h: usize, w: usize) -> Option<(usize, usize)> {
        let span = |k: usize| self.dilation * (k.max(1) - 1);
        let ho = (h + 2 * self.pad_h).checked_sub(span(self.kh))?;
        let wo = (w + 2 * self.pad_w).checked_sub(span(self.kw))?;
        (ho > 0 && wo > 0).then_some((ho, wo))
    }
}

/// Where the taps of output pixel (0, 0) start in the input (negative: in the padding), and their spacing.
#[derive(Clone, Copy, Debug)]
struct Window {
    kh: usize,
    kw: usize,
    dil: usize,
    origin_h: isize,
    origin_w: isize,
}

impl Window {
    fn of(spec: &Conv2dSpec) -> Self {
        Window {
            kh: spec.kh,
            kw: spec.kw,
            dil: spec.dilation,
            origin_h: -(spec.pad_h as isize),
            origin_w: -(spec.pad_w as isize),
        }
    }

    /// The window of the adjoint: taps over the output gradient that reach each input pixel.
    fn adjoint(&self) -> Self {
        let span = |k: usize| (self.dil * (k - 1)) as isize;
        Window { origin_h: -self.origin_h - span(self.kh), origin_w: -self.origin_w - span(self.kw), ..*self }
    }

    /// True when im2col is the identity (a 1x1 kernel without padding).
    fn is_pointwise(&self) -> bool {
        self.kh == 1 && self.kw == 1 && self.origin_h == 0 && self.origin_w == 0
    }
}

/// An image's size.
#[derive(Clone, Copy, Debug)]
struct Size {
    h: usize,
    w: usize,
    c: usize,
}

/// im2col of output pixels `p0..p0 + rows.len() / k` of an `ho x wo` output into `rows` (`k` = kh kw c each).
fn im2col<T: Float>(x: &[T], size: Size, win: &Window, wo: usize, p0: usize, rows: &mut [T]) {
    let c = size.c;
    let k = win.kh * win.kw * c;
    let fill = |i: usize, row: &mut [T]| {
        let (oy, ox) = ((p0 + i) / wo, (p0 + i) % wo);
        for ky in 0..win.kh {
            let iy = oy as isize + win.origin_h + (ky * win.dil) as isize;
            for kx in 0..win.kw {
                let ix = ox as isize + win.origin_w + (kx * win.dil) as isize;
                let dst = &mut row[(ky * win.kw + kx) * c..][..c];
                if iy >= 0 && (iy as usize) < size.h && ix >= 0 && (ix as usize) < size.w {
                    dst.copy_from_slice(&x[(iy as usize * size.w + ix as usize) * c..][..c]);
                } else {
                    dst.fill(T::ZERO);
                }
            }
        }
    };
    if autograd::parallel::is_in_task() {
        rows.chunks_mut(k).enumerate().for_each(|(i, r)| fill(i, r));
    } else {
        for_each_row(rows, k, fill);
    }
}

/// Output pixels per tile for `k`-long im2col rows.
fn tile_pixels(k: usize) -> usize {
    (TILE_ELEMS / k.max(1)).max(16)
}

/// `out [ho * wo, cout] = im2col(x) @ weights [k, cout]`, tile by tile.
fn conv_core<T: Float>(x: &[T], size: Size, win: &Window, weights: &[T], cout: usize, ho: usize, wo: usize) -> Vec<T> {
    let k = win.kh * win.kw * size.c;
    let pixels = ho * wo;
    let mut out = vec![T::ZERO; pixels * cout];
    if cout == 0 || pixels == 0 {
        return out;
    }
    let tp = tile_pixels(k);
    let pointwise = win.is_pointwise();
    let tile = |t: usize, out_tile: &mut [T], buf: &mut Vec<T>| {
        let p0 = t * tp;
        let np = out_tile.len() / cout;
        let a: &[T] = if pointwise {
            &x[p0 * k..(p0 + np) * k]
        } else {
            buf.resize(np * k, T::ZERO);
            im2col(x, size, win, wo, p0, &mut buf[..np * k]);
            &buf[..np * k]
        };
        gemm(Gemm::new([np, cout, k], Operand::plain(a), Operand::plain(weights)), out_tile);
    };
    let tiles = pixels.div_ceil(tp);
    if tiles > 1 && worth_parallel(pixels * k.max(cout)) {
        out.par_chunks_mut(tp * cout).enumerate().for_each_init(Vec::new, |buf, (t, o)| in_task(|| tile(t, o, buf)));
    } else {
        let mut buf = Vec::new();
        out.chunks_mut(tp * cout).enumerate().for_each(|(t, o)| tile(t, o, &mut buf));
    }
    out
}

/// `dW [k, cout] = im2col(x)^T @ dy`: tiles in `WEIGHT_GROUPS` contiguous groups, each group's sum in
/// tile order, the groups added in order.
fn weight_grad<T: Float>(x: &[T], size: Size, win: &Window, dy: &[T], cout: usize, ho: usize, wo: usize) -> Vec<T> {
    let k = win.kh * win.kw * size.c;
    let pixels = ho * wo;
    let tp = tile_pixels(k);
    let tiles = pixels.div_ceil(tp);
    let groups = tiles.clamp(1, WEIGHT_GROUPS);
    let per_group = tiles.div_ceil(groups);
    let pointwise = win.is_pointwise();
    let group = |g: usize| {
        let mut acc = vec![T::ZERO; k * cout];
        let mut buf = Vec::new();
        for t in g * per_group..((g + 1) * per_group).min(tiles) {
            let (p0, p1) = (t * tp, ((t + 1) * tp).min(pixels));
            let np = p1 - p0;
            let a: &[T] = if pointwise {
                &x[p0 * k..p1 * k]
            } else {
                buf.resize(np * k, T::ZERO);
                im2col(x, size, win, wo, p0, &mut buf[..np * k]);
                &buf[..np * k]
            };
            gemm(
                Gemm::new([k, cout, np], Operand::transposed(a), Operand::plain(&dy[p0 * cout..p1 * cout]))
                    .accumulate(true),
                &mut acc,
            );
        }
        acc
    };
    let parts: Vec<Vec<T>> = if groups > 1 && worth_parallel(pixels * k.max(cout)) {
        (0..groups).into_par_iter().map(|g| in_task(|| group(g))).collect()
    } else {
        (0..groups).map(group).collect()
    };
    let mut parts = parts.into_iter();
    let mut dw = parts.next().unwrap_or_else(|| vec![T::ZERO; k * cout]);
    for p in parts {
        dw.iter_mut().zip(p).for_each(|(a, b)| *a += b);
    }
    dw
}

/// The adjoint's weights: `w'[(ky', kx', co), ci] = w[(kh-1-ky', kw-1-kx', ci), co]`.
fn flipped_transposed<T: Float>(w: &[T], win: &Window, cin: usize, cout: usize) -> Vec<T> {
    let (kh, kw) = (win.kh, win.kw);
    let mut out = vec![T::ZERO; w.len()];
    for ky in 0..kh {
        for kx in 0..kw {
            let src_tap = (kh - 1 - ky) * kw + (kw - 1 - kx);
            let dst_tap = ky * kw + kx;
            for ci in 0..cin {
                for co in 0..cout {
                    out[(dst_tap * cout + co) * cin + ci] = w[(src_tap * cin + ci) * cout + co];
                }
            }
        }
    }
    out
}

fn image_size(op: &'static str, tensor: &str, shape: &[usize]) -> Result<Size> {
    match shape {
        [h, w, c] => Ok(Size { h: *h, w: *w, c: *c }),
        s => Err(OpsError::new(op, format!("{tensor} must be an image [H, W, C], got shape {s:?}"))),
    }
}

/// `conv2d(x [H, W, Cin], weight [kh kw Cin, Cout], bias [Cout]) -> [Ho, Wo, Cout]` on the tape.
pub fn conv2d<T: Float>(
    x: &Var<T>,
    weight: &Var<T>,
    bias: Option<&Var<T>>,
    spec: Conv2dSpec,
) -> autograd::Result<Var<T>> {
    const OP: &str = "conv2d";
    let size = image_size(OP, "input", x.shape())?;
    let k = spec.weight_rows(size.c);
    let cout = match weight.shape() {
        [r, co] if *r == k => *co,
        s => {
            return Err(OpsError::new(
                OP,
                format!(
                    "weight of shape {s:?}, expected [{k}, Cout] ({}x{} kernel, {} input channels)",
                    spec.kh, spec.kw, size.c
                ),
            )
            .into())
        }
    };
    if spec.kh == 0 || spec.kw == 0 || spec.dilation == 0 {
        return Err(OpsError::new(
            OP,
            format!("kernel {}x{} with dilation {} is empty", spec.kh, spec.kw, spec.dilation),
        )
        .into());
    }
    if let Some(b) = bias {
        if b.shape() != [cout] {
            return Err(OpsError::new(OP, format!("bias of shape {:?}, expected [{cout}]", b.shape())).into());
        }
    }
    let (ho, wo) = spec.out_size(size.h, size.w).ok_or_else(|| {
        OpsError::new(
            OP,
            format!(
                "input {:?} is smaller than the {}x{} kernel (dilation {}, padding {}/{})",
                x.shape(),
                spec.kh,
                spec.kw,
                spec.dilation,
                spec.pad_h,
                spec.pad_w
            ),
        )
    })?;
    let win = Window::of(&spec);
    let mut y = conv_core(x.value().data(), size, &win, weight.value().data(), cout, ho, wo);
    if let Some(b) = bias {
        let bd = b.value().data();
        for_each_row(&mut y, cout, |_, row| row.iter_mut().zip(bd).for_each(|(v, &c)| *v += c));
    }
    let y = Tensor::new(y, &[ho, wo, cout])?;
    let mut inputs = vec![x, weight];
    inputs.extend(bias);
    if !is_recording(&inputs) {
        return Ok(Var::constant(y));
    }
    let xv = weight.requires_grad().then(|| x.value().clone());
    let wv = x.requires_grad().then(|| weight.value().clone());
    record(OP, &inputs, y, move |g, needs| {
        let gd = g.data();
        let dx = needs[0].then(|| {
            let w = wv.as_ref().expect("saved when x needs a gradient");
            let wt = flipped_transposed(w.data(), &win, size.c, cout);
            let gsize = Size { h: ho, w: wo, c: cout };
            let dx = conv_core(gd, gsize, &win.adjoint(), &wt, size.c, size.h, size.w);
            Tensor::new(dx, &[size.h, size.w, size.c]).expect("input shape")
        });
        let dw = needs[1].then(|| {
            let x = xv.as_ref().expect("saved when the weight needs a gradient");
            Tensor::new(weight_grad(x.data(), size, &win, gd, cout, ho, wo), &[k, cout]).expect("weight shape")
        });
        let mut out = vec![dx, dw];
        if needs.len() == 3 {
            out.push(needs[2].then(|| Tensor::new(column_sums(gd, ho * wo, cout), &[cout]).expect("bias shape")));
        }
        out
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use autograd::check_op;
    use autograd::gradcheck::{gradcheck, uniform, Options};

    /// Direct 6-loop convolution in f64.
    fn reference(x: &Tensor<f64>, w: &Tensor<f64>, b: &[f64], spec: Conv2dSpec) -> Vec<f64> {
        let (h, wd, cin) = (x.shape()[0], x.shape()[1], x.shape()[2]);
        let cout = w.shape()[1];
        let (ho, wo) = spec.out_size(h, wd).unwrap();
        let mut y = vec![0.0; ho * wo * cout];
        for oy in 0..ho {
            for ox in 0..wo {
                for co in 0..cout {
                    let mut s = b.get(co).copied().unwrap_or(0.0);
                    for ky in 0..spec.kh {
                        for kx in 0..spec.kw {
                            let iy = oy as isize - spec.pad_h as isize + (ky * spec.dilation) as isize;
                            let ix = ox as isize - spec.pad_w as isize + (kx * spec.dilation) as isize;
                            if iy < 0 || ix < 0 || iy as usize >= h || ix as usize >= wd {
                                continue;
                            }
                            for ci in 0..cin {
                                s += x.data()[(iy as usize * wd + ix as usize) * cin + ci]
                                    * w.data()[((ky * spec.kw + kx) * cin + ci) * cout + co];
                            }
                        }
                    }
                    y[(oy * wo + ox) * cout + co] = s;
                }
            }
        }
        y
    }

    /// SalsaNext's kernels: 1x1; 3x3 pad 1; 3x3 dilation 2 pad 2; 2x2 dilation 2 pad 1.
    fn salsanext_specs() -> [Conv2dSpec; 4] {
        [
            Conv2dSpec::square(1, 0, 1),
            Conv2dSpec::square(3, 1, 1),
            Conv2dSpec::square(3, 2, 2),
            Conv2dSpec::square(2, 1, 2),
        ]
    }

    #[test]
    fn forward_matches_the_direct_convolution() {
        for (i, spec) in salsanext_specs()
            .into_iter()
            .chain([Conv2dSpec { kh: 3, kw: 1, pad_h: 0, pad_w: 2, dilation: 1 }])
            .enumerate()
        {
            let x = uniform(&[7, 9, 3], -1.0, 1.0, i as u64);
            let w = uniform(&[spec.weight_rows(3), 4], -1.0, 1.0, 10 + i as u64);
            let b = uniform(&[4], -1.0, 1.0, 20 + i as u64);
            let y = conv2d(&Var::constant(x.clone()), &Var::constant(w.clone()), Some(&Var::constant(b.clone())), spec)
                .unwrap();
            let (ho, wo) = spec.out_size(7, 9).unwrap();
            assert_eq!(y.shape(), &[ho, wo, 4]);
            let want = reference(&x, &w, b.data(), spec);
            for (a, r) in y.value().data().iter().zip(&want) {
                assert!((a - r).abs() < 1e-12, "{spec:?}: {a} vs {r}");
            }
        }
    }

    #[test]
    fn gradients_of_every_salsanext_kernel() {
        for (i, spec) in salsanext_specs().into_iter().enumerate() {
            let s = i as u64;
            let inputs = vec![
                uniform(&[5, 6, 3], -1.0, 1.0, s),
                uniform(&[spec.weight_rows(3), 4], -1.0, 1.0, 10 + s),
                uniform(&[4], -1.0, 1.0, 20 + s),
            ];
            check_op!("conv2d", inputs, |v| conv2d(&v[0], &v[1], Some(&v[2]), spec)).unwrap();
        }
    }

    #[test]
    fn large_tiled_gradients_are_thread_independent() {
        // 64 x 128 pixels x 72-long rows: three tiles, parallel tiles and weight groups.
        let spec = Conv2dSpec::square(3, 2, 2);
        let inputs = vec![uniform(&[64, 128, 8], -1.0, 1.0, 1), uniform(&[72, 24], -1.0, 1.0, 2)];
        assert!(tile_pixels(72) * 2 < 64 * 128);
        let r = check_op!("conv2d (tiled)", inputs.clone(), |v| conv2d(&v[0], &v[1], None, spec)).unwrap();
        assert!(r.fast);
        let point = vec![uniform(&[40, 60, 8], -1.0, 1.0, 3), uniform(&[8, 24], -1.0, 1.0, 4)];
        check_op!("conv2d (1x1)", point, |v| conv2d(&v[0], &v[1], None, Conv2dSpec::square(1, 0, 1))).unwrap();
        let opts = Options { fast: Some(true), ..Options::default() };
        gradcheck("conv2d (fast)", |v| conv2d(&v[0], &v[1], None, spec), &inputs, &opts).unwrap();
    }

    #[test]
    fn bad_shapes_are_errors() {
        let x = Var::constant(Tensor::<f64>::zeros(&[4, 4, 3]));
        let w = Var::constant(Tensor::<f64>::zeros(&[27, 2]));
        let e = conv2d(&x, &Var::constant(Tensor::zeros(&[9, 2])), None, Conv2dSpec::square(3, 1, 1)).unwrap_err();
        assert!(e.to_string().contains("[27, Cout]"), "{e}");
        let e =
            conv2d(&Var::constant(Tensor::<f64>::zeros(&[16, 3])), &w, None, Conv2dSpec::square(3, 1, 1)).unwrap_err();
        assert!(e.to_string().contains("[H, W, C]"), "{e}");
        let e = conv2d(&x, &w, Some(&Var::constant(Tensor::zeros(&[3]))), Conv2dSpec::square(3, 1, 1)).unwrap_err();
        assert!(e.to_string().contains("bias"), "{e}");
        let small = Var::constant(Tensor::<f64>::zeros(&[1, 1, 3]));
        assert!(conv2d(&small, &w, None, Conv2dSpec::square(3, 0, 2)).is_err());
    }
}
