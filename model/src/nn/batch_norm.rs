//! Batch norm over all points (`BatchNorm1d` on `[N, C]`), as one fused op with its own backward.
//!
//! Training: normalise with the batch mean and biased variance, and move the running statistics with
//! PyTorch's convention `running = (1 - momentum) running + momentum batch` (momentum 0.02 in KPConv),
//! the running variance taking the *unbiased* batch variance. Evaluation: normalise with the running
//! statistics. Statistics and the backward's column sums accumulate in f64 over fixed row blocks, so f32
//! training keeps its accuracy over 80k points and results do not depend on the thread count.

use super::context::{Context, Mode};
use crate::params::{ParamId, ParamStore, Role};
use autograd::parallel::for_each_row;
use autograd::parallel::{column_sums_by, STAT_BLOCK_ROWS};
use autograd::{leaky, leaky_grad, record_with, Error, Float, Result, Tensor, Var};

/// PyTorch's default epsilon.
pub(crate) const BN_EPS: f64 = 1e-5;
/// KPConv's batch-norm momentum (PyTorch convention: weight of the new batch statistic).
pub const BN_MOMENTUM: f64 = 0.02;

fn check(op: &str, x: &Var<impl Float>, c: usize) -> Result<usize> {
    match x.shape() {
        [n, cc] if *cc == c => Ok(*n),
        s => Err(Error::new(op, format!("input of shape {s:?}, expected [N, {c}]"))),
    }
}

/// `y = act(x * scale + shift)` per column, `act` a leaky ReLU of negative slope `slope` if given.
fn affine<T: Float>(x: &Tensor<T>, scale: &[T], shift: &[T], slope: Option<f64>) -> Tensor<T> {
    let c = scale.len();
    let xd = x.data();
    let mut y = vec![T::ZERO; xd.len()];
    let s = T::from_f64(slope.unwrap_or(1.0));
    for_each_row(&mut y, c, |r, row| {
        // Zipped slices, no indexing: the loop has no bounds checks and compiles to vector selects.
        let xr = &xd[r * c..(r + 1) * c];
        for (((o, &xv), &sc), &sh) in row.iter_mut().zip(xr).zip(scale).zip(shift) {
            *o = leaky(xv * sc + sh, s);
        }
    });
    Tensor::new(y, x.shape()).expect("same shape")
}

fn vec_tensor<T: Float>(v: &[f64]) -> Tensor<T> {
    Tensor::new(v.iter().map(|&x| T::from_f64(x)).collect(), &[v.len()]).expect("1-D")
}

/// Batch statistics of `x [N, C]`: mean and biased variance per column (two passes, f64).
pub(crate) fn batch_stats<T: Float>(x: &Tensor<T>) -> (Vec<f64>, Vec<f64>) {
    let (n, c) = (x.shape()[0], x.shape()[1]);
    let xd = x.data();
    let sums = column_sums_by(n, c, STAT_BLOCK_ROWS, |r, acc: &mut [f64]| {
        for (a, v) in acc.iter_mut().zip(&xd[r * c..(r + 1) * c]) {
            *a += v.to_f64();
        }
    });
    let mean: Vec<f64> = sums.iter().map(|s| s / n as f64).collect();
    let sq = column_sums_by(n, c, STAT_BLOCK_ROWS, |r, acc: &mut [f64]| {
        for ((a, v), m) in acc.iter_mut().zip(&xd[r * c..(r + 1) * c]).zip(&mean) {
            let d = v.to_f64() - m;
            *a += d * d;
        }
    });
    (mean, sq.iter().map(|s| s / n as f64).collect())
}

fn check_affine(op: &str, c: usize, gamma: &[usize], beta: &[usize]) -> Result<()> {
    if gamma != [c] || beta != [c] {
        return Err(Error::new(op, format!("gamma {gamma:?} and beta {beta:?} must both be [{c}]")));
    }
    Ok(())
}

/// Training-mode batch norm of `x [N, C]` with `gamma`, `beta` `[C]`, followed by a leaky ReLU of
/// negative slope `slope` when given (fused: one pass, and the pre-activation is never stored). Returns
/// the output, the batch mean and the *unbiased* batch variance (for the running statistics). Needs N >= 2.
pub(crate) fn batch_norm_train<T: Float>(
    x: &Var<T>,
    gamma: &Var<T>,
    beta: &Var<T>,
    eps: f64,
    slope: Option<f64>,
) -> Result<(Var<T>, Vec<f64>, Vec<f64>)> {
    const OP: &str = "batch_norm (train)";
    let c = gamma.value().numel();
    let n = check(OP, x, c)?;
    check_affine(OP, c, gamma.shape(), beta.shape())?;
    if n < 2 {
        return Err(Error::new(
            OP,
            format!("needs at least 2 points per channel in training, got input {:?}", x.shape()),
        ));
    }
    let (mean, var) = batch_stats(x.value());
    let inv_std: Vec<f64> = var.iter().map(|v| 1.0 / (v + eps).sqrt()).collect();
    let (g, b) = (gamma.value().data(), beta.value().data());
    let scale: Vec<T> = (0..c).map(|j| T::from_f64(g[j].to_f64() * inv_std[j])).collect();
    let shift: Vec<T> = (0..c).map(|j| T::from_f64(b[j].to_f64() - mean[j] * g[j].to_f64() * inv_std[j])).collect();
    let y = affine(x.value(), &scale, &shift, slope);
    let unbiased: Vec<f64> = var.iter().map(|v| v * n as f64 / (n - 1) as f64).collect();
    let out = record_with(OP, &[x, gamma, beta], y, |y| {
        // The output is kept only when an activation needs its sign.
        let (xs, ys, gs) = (x.value().clone(), slope.map(|_| y.clone()), gamma.value().clone());
        let (m, s) = (mean.clone(), inv_std);
        let sl = T::from_f64(slope.unwrap_or(1.0));
        move |dy, needs| {
            let (xd, dyd) = (xs.data(), dy.data());
            // Without an activation `dy` stands in for the output: `leaky_grad(g, g, 1)` is `g`.
            let yd = ys.as_ref().map_or(dyd, |y| y.data());
            let rows = |r: usize| {
                let at = r * c..(r + 1) * c;
                (&xd[at.clone()], &dyd[at.clone()], &yd[at])
            };
            // Column sums of dz and of dz * xhat, dz the gradient before the activation.
            let sums = column_sums_by(n, 2 * c, STAT_BLOCK_ROWS, |r, acc: &mut [f64]| {
                let (xr, gr, yr) = rows(r);
                let (acc_dz, acc_dz_xhat) = acc.split_at_mut(c);
                let terms =
                    acc_dz.iter_mut().zip(acc_dz_xhat).zip(gr.iter().zip(yr)).zip(xr.iter().zip(m.iter().zip(&s)));
                for (((a_dz, a_xh), (&g, &y)), (&xv, (&mj, &sj))) in terms {
                    let dz = leaky_grad(g, y, sl).to_f64();
                    *a_dz += dz;
                    *a_xh += dz * (xv.to_f64() - mj) * sj;
                }
            });
            let (sum_dz, sum_dz_xhat) = sums.split_at(c);
            let dx = needs[0].then(|| {
                // dx = k (dz - mean(dz) - xhat mean(dz xhat)), k = gamma / std, as `a dz + b x + c0` per column.
                let gd = gs.data();
                let nf = n as f64;
                let k: Vec<f64> = (0..c).map(|j| gd[j].to_f64() * s[j]).collect();
                let a: Vec<T> = k.iter().map(|&k| T::from_f64(k)).collect();
                let bx: Vec<T> = (0..c).map(|j| T::from_f64(-k[j] * s[j] * sum_dz_xhat[j] / nf)).collect();
                let c0: Vec<T> = (0..c)
                    .map(|j| T::from_f64(-k[j] * sum_dz[j] / nf + k[j] * s[j] * sum_dz_xhat[j] / nf * m[j]))
                    .collect();
                let mut out = vec![T::ZERO; n * c];
                for_each_row(&mut out, c, |r, row| {
                    let (xr, gr, yr) = rows(r);
                    let coefs = a.iter().zip(&bx).zip(&c0);
                    for ((o, ((&g, &y), &xv)), ((&aj, &bj), &cj)) in
                        row.iter_mut().zip(gr.iter().zip(yr).zip(xr)).zip(coefs)
                    {
                        *o = aj * leaky_grad(g, y, sl) + bj * xv + cj;
                    }
                });
                Tensor::new(out, &[n, c]).expect("shape")
            });
            vec![dx, needs[1].then(|| vec_tensor(sum_dz_xhat)), needs[2].then(|| vec_tensor(sum_dz))]
        }
    })?;
    Ok((out, mean, unbiased))
}

/// Evaluation-mode batch norm (and optional fused leaky ReLU): normalises with the given running mean and
/// variance (constants).
pub(crate) fn batch_norm_eval<T: Float>(
    x: &Var<T>,
    gamma: &Var<T>,
    beta: &Var<T>,
    running_mean: &Tensor<T>,
    running_var: &Tensor<T>,
    eps: f64,
    slope: Option<f64>,
) -> Result<Var<T>> {
    const OP: &str = "batch_norm (eval)";
    let c = gamma.value().numel();
    let n = check(OP, x, c)?;
    check_affine(OP, c, gamma.shape(), beta.shape())?;
    if running_mean.shape() != [c] || running_var.shape() != [c] {
        return Err(Error::new(
            OP,
            format!("running mean {:?} and var {:?} must be [{c}]", running_mean.shape(), running_var.shape()),
        ));
    }
    let (g, b) = (gamma.value().data(), beta.value().data());
    let mean: Vec<f64> = running_mean.data().iter().map(|v| v.to_f64()).collect();
    let inv_std: Vec<f64> = running_var.data().iter().map(|v| 1.0 / (v.to_f64() + eps).sqrt()).collect();
    let scale: Vec<T> = (0..c).map(|j| T::from_f64(g[j].to_f64() * inv_std[j])).collect();
    let shift: Vec<T> = (0..c).map(|j| T::from_f64(b[j].to_f64() - mean[j] * g[j].to_f64() * inv_std[j])).collect();
    let y = affine(x.value(), &scale, &shift, slope);
    record_with(OP, &[x, gamma, beta], y, |y| {
        let xs = gamma.requires_grad().then(|| x.value().clone());
        let ys = slope.map(|_| y.clone());
        let sl = T::from_f64(slope.unwrap_or(1.0));
        move |dy, needs| {
            let dyd = dy.data();
            // As in training: without an activation `dy` stands in for the output.
            let yd = ys.as_ref().map_or(dyd, |y| y.data());
            let rows = |r: usize| (&dyd[r * c..(r + 1) * c], &yd[r * c..(r + 1) * c]);
            let dx = needs[0].then(|| {
                let mut out = vec![T::ZERO; n * c];
                for_each_row(&mut out, c, |r, row| {
                    let (gr, yr) = rows(r);
                    for ((o, (&g, &y)), &sc) in row.iter_mut().zip(gr.iter().zip(yr)).zip(&scale) {
                        *o = sc * leaky_grad(g, y, sl);
                    }
                });
                Tensor::new(out, &[n, c]).expect("shape")
            });
            let sums = (needs[1] || needs[2]).then(|| {
                column_sums_by(n, 2 * c, STAT_BLOCK_ROWS, |r, acc: &mut [f64]| {
                    let (gr, yr) = rows(r);
                    let (acc_dz, acc_dz_xhat) = acc.split_at_mut(c);
                    let dz = gr.iter().zip(yr).map(|(&g, &y)| leaky_grad(g, y, sl).to_f64());
                    match &xs {
                        Some(xs) => {
                            let xr = &xs.data()[r * c..(r + 1) * c];
                            let xhat = xr.iter().zip(mean.iter().zip(&inv_std));
                            for (((a_dz, a_xh), dz), (&xv, (&mj, &sj))) in
                                acc_dz.iter_mut().zip(acc_dz_xhat).zip(dz).zip(xhat)
                            {
                                *a_dz += dz;
                                *a_xh += dz * (xv.to_f64() - mj) * sj;
                            }
                        }
                        None => acc_dz.iter_mut().zip(dz).for_each(|(a_dz, dz)| *a_dz += dz),
                    }
                })
            });
            let (dgamma, dbeta) = match &sums {
                Some(s) => (needs[1].then(|| vec_tensor(&s[c..])), needs[2].then(|| vec_tensor(&s[..c]))),
                None => (None, None),
            };
            vec![dx, dgamma, dbeta]
        }
    })
}

/// A batch-norm layer: `<prefix>.weight` (gamma, ones), `<prefix>.bias` (beta, zeros) and the buffers
/// `<prefix>.running_mean` (zeros), `<prefix>.running_var` (ones), as in PyTorch.
#[derive(Clone, Debug)]
pub(crate) struct BatchNorm {
    /// Gamma.
    pub(crate) gamma: ParamId,
    /// Beta.
    pub(crate) beta: ParamId,
    /// Running mean (buffer).
    pub(crate) running_mean: ParamId,
    /// Running variance (buffer).
    pub(crate) running_var: ParamId,
    /// Weight of the new batch statistic in the running statistics.
    pub(crate) momentum: f64,
    /// Added to the variance.
    pub(crate) eps: f64,
    name: String,
}

impl BatchNorm {
    /// Adds the layer's tensors under `prefix` with KPConv's momentum and PyTorch's epsilon.
    pub(crate) fn new<T: Float>(store: &mut ParamStore<T>, prefix: &str, channels: usize) -> Result<Self> {
        let c = [channels];
        Ok(BatchNorm {
            gamma: store.add(format!("{prefix}.weight"), Tensor::ones(&c), Role::Trainable)?,
            beta: store.add(format!("{prefix}.bias"), Tensor::zeros(&c), Role::Trainable)?,
            running_mean: store.add(format!("{prefix}.running_mean"), Tensor::zeros(&c), Role::Buffer)?,
            running_var: store.add(format!("{prefix}.running_var"), Tensor::ones(&c), Role::Buffer)?,
            momentum: BN_MOMENTUM,
            eps: BN_EPS,
            name: prefix.to_string(),
        })
    }

    /// Normalises `x [N, C]` in the context's mode; in training also records the new running statistics.
    pub(crate) fn forward<T: Float>(&self, ctx: &Context<T>, x: &Var<T>) -> Result<Var<T>> {
        self.forward_act(ctx, x, None)
    }

    /// [`BatchNorm::forward`] followed by a fused leaky ReLU of negative slope `slope` when given.
    pub(crate) fn forward_act<T: Float>(&self, ctx: &Context<T>, x: &Var<T>, slope: Option<f64>) -> Result<Var<T>> {
        let named = |e: Error| e.qualified(&self.name);
        let (gamma, beta) = (ctx.param(self.gamma), ctx.param(self.beta));
        match ctx.mode() {
            Mode::Train => {
                let (y, mean, var) = batch_norm_train(x, gamma, beta, self.eps, slope).map_err(named)?;
                let m = self.momentum;
                let blend = |id: ParamId, new: &[f64]| {
                    let old = ctx.param(id).value().data();
                    let v: Vec<f64> = old.iter().zip(new).map(|(o, n)| (1.0 - m) * o.to_f64() + m * n).collect();
                    vec_tensor::<T>(&v)
                };
                ctx.update_buffer(self.running_mean, blend(self.running_mean, &mean));
                ctx.update_buffer(self.running_var, blend(self.running_var, &var));
                Ok(y)
            }
            Mode::Eval => {
                let (rm, rv) = (ctx.param(self.running_mean), ctx.param(self.running_var));
                batch_norm_eval(x, gamma, beta, rm.value(), rv.value(), self.eps, slope).map_err(named)
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use autograd::gradcheck::{positive, uniform};
    use autograd::{check_op, Tape};

    #[test]
    fn training_mode_gradients() {
        for slope in [None, Some(0.1)] {
            // Shifted, scaled input so the centring matters; gamma away from 1, beta away from 0.
            let x = uniform(&[40, 5], -1.0, 3.0, 1);
            let inputs = vec![x, uniform(&[5], 0.5, 2.0, 2), uniform(&[5], -1.0, 1.0, 3)];
            check_op!("batch_norm_train", inputs, |v| Ok(batch_norm_train(&v[0], &v[1], &v[2], BN_EPS, slope)?.0))
                .unwrap();
            // Large enough for the parallel row blocks.
            let inputs =
                vec![uniform(&[3000, 12], -2.0, 1.0, 4), uniform(&[12], 0.5, 2.0, 5), uniform(&[12], -1.0, 1.0, 6)];
            check_op!("batch_norm_train", inputs, |v| Ok(batch_norm_train(&v[0], &v[1], &v[2], BN_EPS, slope)?.0))
                .unwrap();
        }
    }

    #[test]
    fn eval_mode_gradients() {
        let rm = uniform(&[4], -1.0, 1.0, 7);
        let rv = positive(&[4], 0.2, 3.0, 8);
        for slope in [None, Some(0.1)] {
            let inputs =
                vec![uniform(&[30, 4], -1.0, 1.0, 9), uniform(&[4], 0.5, 2.0, 10), uniform(&[4], -1.0, 1.0, 11)];
            check_op!("batch_norm_eval", inputs, |v| batch_norm_eval(
                &v[0],
                &v[1],
                &v[2],
                &rm.cast(),
                &rv.cast(),
                BN_EPS,
                slope
            ))
            .unwrap();
        }
    }

    #[test]
    fn fused_activation_is_bn_then_leaky_relu() {
        let x = Var::constant(uniform(&[50, 3], -2.0, 2.0, 12));
        let (g, b) = (Var::constant(uniform(&[3], 0.5, 2.0, 13)), Var::constant(uniform(&[3], -1.0, 1.0, 14)));
        let fused = batch_norm_train(&x, &g, &b, BN_EPS, Some(0.1)).unwrap().0;
        let plain = batch_norm_train(&x, &g, &b, BN_EPS, None).unwrap().0.leaky_relu(0.1);
        assert_eq!(fused.value(), plain.value());
    }

    #[test]
    fn statistics_match_pytorch_conventions() {
        // Column 0: values 1..=4 (mean 2.5, biased var 1.25, unbiased 5/3); column 1 constant.
        let x = Tensor::new(vec![1.0, 7.0, 2.0, 7.0, 3.0, 7.0, 4.0, 7.0], &[4, 2]).unwrap();
        let mut store = ParamStore::<f64>::new();
        let bn = BatchNorm::new(&mut store, "enc.0.bn", 2).unwrap();
        let bound = store.bind(None);
        let ctx = Context::new(&bound, Mode::Train);
        let y = bn.forward(&ctx, &Var::constant(x.clone())).unwrap();
        let want0 = (1.0 - 2.5) / (1.25f64 + BN_EPS).sqrt();
        assert!((y.value().data()[0] - want0).abs() < 1e-15);
        assert_eq!(y.value().data()[1], 0.0);
        crate::nn::context::apply_updates(&mut store, ctx.into_updates()).unwrap();
        let rm = store.value(bn.running_mean).data().to_vec();
        let rv = store.value(bn.running_var).data().to_vec();
        assert!((rm[0] - 0.02 * 2.5).abs() < 1e-15 && (rm[1] - 0.02 * 7.0).abs() < 1e-15);
        assert!((rv[0] - (0.98 + 0.02 * 5.0 / 3.0)).abs() < 1e-15 && (rv[1] - 0.98).abs() < 1e-15);
        // Eval mode uses those running statistics.
        let bound = store.bind(None);
        let y = bn.forward(&Context::new(&bound, Mode::Eval), &Var::constant(x)).unwrap();
        assert!((y.value().data()[0] - (1.0 - rm[0]) / (rv[0] + BN_EPS).sqrt()).abs() < 1e-15);
    }

    #[test]
    fn bad_inputs_are_errors_naming_the_layer() {
        let mut store = ParamStore::<f32>::new();
        let bn = BatchNorm::new(&mut store, "encoder.4.unary1.bn", 3).unwrap();
        let tape = Tape::new();
        let bound = store.bind(Some(&tape));
        let ctx = Context::new(&bound, Mode::Train);
        let e = bn.forward(&ctx, &Var::constant(Tensor::zeros(&[5, 2]))).unwrap_err().to_string();
        assert!(e.contains("encoder.4.unary1.bn") && e.contains("[5, 2]"), "{e}");
        let e = bn.forward(&ctx, &Var::constant(Tensor::zeros(&[1, 3]))).unwrap_err().to_string();
        assert!(e.contains("at least 2 points"), "{e}");
    }
}
