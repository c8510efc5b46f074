//! Batch norm over all points (`BatchNorm1d` on `[N, C]`), as one fused op with its own backward.
//!
//! Training: normalise with the batch mean and biased variance, and move the running statistics with
//! PyTorch's convention `running = (1 - momentum) running + momentum batch` (momentum 0.02 in KPConv),
//! the running variance taking the *unbiased* batch variance. Evaluation: normalise with the running
//! statistics. Statistics and the backward's column sums accumulate in f64 over fixed row blocks, so f32
//! training keeps its accuracy over 80k points and results do not depend on the thread count.

use super::context::{Context, Mode};
use crate::det_sum::column_sums_f64;
use crate::params::{ParamId, ParamStore, Role};
use autograd::parallel::for_each_row;
use autograd::{is_recording, record, Error, Float, Result, Tensor, Var};

/// PyTorch's default epsilon.
pub const BN_EPS: f64 = 1e-5;
/// KPConv's batch-norm momentum (PyTorch convention: weight of the new batch statistic).
pub const BN_MOMENTUM: f64 = 0.02;

fn check(op: &str, x: &Var<impl Float>, c: usize) -> Result<usize> {
    match x.shape() {
        [n, cc] if *cc == c => Ok(*n),
        s => Err(Error::new(op, format!("input of shape {s:?}, expected [N, {c}]"))),
    }
}

/// `y = x * scale + shift` per column.
fn affine<T: Float>(x: &Tensor<T>, scale: &[T], shift: &[T]) -> Tensor<T> {
    let c = scale.len();
    let xd = x.data();
    let mut y = vec![T::ZERO; xd.len()];
    for_each_row(&mut y, c, |r, row| {
        let xr = &xd[r * c..(r + 1) * c];
        for j in 0..c {
            row[j] = xr[j] * scale[j] + shift[j];
        }
    });
    Tensor::new(y, x.shape()).expect("same shape")
}

fn vec_tensor<T: Float>(v: &[f64]) -> Tensor<T> {
    Tensor::new(v.iter().map(|&x| T::from_f64(x)).collect(), &[v.len()]).expect("1-D")
}

/// Batch statistics of `x [N, C]`: mean and biased variance per column (two passes, f64).
pub fn batch_stats<T: Float>(x: &Tensor<T>) -> (Vec<f64>, Vec<f64>) {
    let (n, c) = (x.shape()[0], x.shape()[1]);
    let xd = x.data();
    let sums = column_sums_f64(n, c, |r, acc| {
        for (a, v) in acc.iter_mut().zip(&xd[r * c..(r + 1) * c]) {
            *a += v.to_f64();
        }
    });
    let mean: Vec<f64> = sums.iter().map(|s| s / n as f64).collect();
    let sq = column_sums_f64(n, c, |r, acc| {
        for ((a, v), m) in acc.iter_mut().zip(&xd[r * c..(r + 1) * c]).zip(&mean) {
            let d = v.to_f64() - m;
            *a += d * d;
        }
    });
    (mean, sq.iter().map(|s| s / n as f64).collect())
}

/// Training-mode batch norm of `x [N, C]` with `gamma`, `beta` `[C]`. Returns the output, the batch
/// mean and the *unbiased* batch variance (for the running statistics). Needs N >= 2.
pub fn batch_norm_train<T: Float>(
    x: &Var<T>,
    gamma: &Var<T>,
    beta: &Var<T>,
    eps: f64,
) -> Result<(Var<T>, Vec<f64>, Vec<f64>)> {
    const OP: &str = "batch_norm (train)";
    let c = gamma.value().numel();
    let n = check(OP, x, c)?;
    if beta.value().numel() != c || gamma.shape().len() != 1 || beta.shape().len() != 1 {
        return Err(Error::shapes(OP, gamma.shape(), beta.shape()));
    }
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
    let y = affine(x.value(), &scale, &shift);
    let unbiased: Vec<f64> = var.iter().map(|v| v * n as f64 / (n - 1) as f64).collect();
    if !is_recording(&[x, gamma, beta]) {
        return Ok((Var::constant(y), mean, unbiased));
    }
    let xs = x.value().clone();
    let gs = gamma.value().clone();
    let (m, s) = (mean.clone(), inv_std);
    let out = record(OP, &[x, gamma, beta], y, move |dy, needs| {
        let (xd, dyd) = (xs.data(), dy.data());
        // Column sums of dy and of dy * xhat.
        let sums = column_sums_f64(n, 2 * c, |r, acc| {
            let (xr, gr) = (&xd[r * c..(r + 1) * c], &dyd[r * c..(r + 1) * c]);
            for j in 0..c {
                let gv = gr[j].to_f64();
                acc[j] += gv;
                acc[c + j] += gv * (xr[j].to_f64() - m[j]) * s[j];
            }
        });
        let (sum_dy, sum_dy_xhat) = sums.split_at(c);
        let dx = needs[0].then(|| {
            let gd = gs.data();
            let k: Vec<f64> = (0..c).map(|j| gd[j].to_f64() * s[j]).collect();
            let mut out = vec![T::ZERO; n * c];
            for_each_row(&mut out, c, |r, row| {
                let (xr, gr) = (&xd[r * c..(r + 1) * c], &dyd[r * c..(r + 1) * c]);
                for j in 0..c {
                    let xhat = (xr[j].to_f64() - m[j]) * s[j];
                    let v = gr[j].to_f64() - sum_dy[j] / n as f64 - xhat * sum_dy_xhat[j] / n as f64;
                    row[j] = T::from_f64(k[j] * v);
                }
            });
            Tensor::new(out, &[n, c]).expect("shape")
        });
        vec![dx, needs[1].then(|| vec_tensor(sum_dy_xhat)), needs[2].then(|| vec_tensor(sum_dy))]
    })?;
    Ok((out, mean, unbiased))
}

/// Evaluation-mode batch norm: normalises with the given running mean and variance (constants).
pub fn batch_norm_eval<T: Float>(
    x: &Var<T>,
    gamma: &Var<T>,
    beta: &Var<T>,
    running_mean: &Tensor<T>,
    running_var: &Tensor<T>,
    eps: f64,
) -> Result<Var<T>> {
    const OP: &str = "batch_norm (eval)";
    let c = gamma.value().numel();
    let n = check(OP, x, c)?;
    if beta.value().numel() != c || running_mean.numel() != c || running_var.numel() != c {
        return Err(Error::new(
            OP,
            format!(
                "gamma {:?}, beta {:?}, running mean {:?} and var {:?} must all be [{c}]",
                gamma.shape(),
                beta.shape(),
                running_mean.shape(),
                running_var.shape()
            ),
        ));
    }
    let (g, b) = (gamma.value().data(), beta.value().data());
    let mean: Vec<f64> = running_mean.data().iter().map(|v| v.to_f64()).collect();
    let inv_std: Vec<f64> = running_var.data().iter().map(|v| 1.0 / (v.to_f64() + eps).sqrt()).collect();
    let scale: Vec<T> = (0..c).map(|j| T::from_f64(g[j].to_f64() * inv_std[j])).collect();
    let shift: Vec<T> = (0..c).map(|j| T::from_f64(b[j].to_f64() - mean[j] * g[j].to_f64() * inv_std[j])).collect();
    let y = affine(x.value(), &scale, &shift);
    if !is_recording(&[x, gamma, beta]) {
        return Ok(Var::constant(y));
    }
    let xs = needs_x_saved(gamma).then(|| x.value().clone());
    record(OP, &[x, gamma, beta], y, move |dy, needs| {
        let dyd = dy.data();
        let dx = needs[0].then(|| {
            let zero = vec![T::ZERO; c];
            affine(dy, &scale, &zero)
        });
        let dgamma = needs[1].then(|| {
            let xd = xs.as_ref().expect("saved when gamma needs a gradient").data();
            vec_tensor(&column_sums_f64(n, c, |r, acc| {
                let (xr, gr) = (&xd[r * c..(r + 1) * c], &dyd[r * c..(r + 1) * c]);
                for j in 0..c {
                    acc[j] += gr[j].to_f64() * (xr[j].to_f64() - mean[j]) * inv_std[j];
                }
            }))
        });
        let dbeta = needs[2].then(|| {
            vec_tensor(&column_sums_f64(n, c, |r, acc| {
                for (a, v) in acc.iter_mut().zip(&dyd[r * c..(r + 1) * c]) {
                    *a += v.to_f64();
                }
            }))
        });
        vec![dx, dgamma, dbeta]
    })
}

fn needs_x_saved<T: Float>(gamma: &Var<T>) -> bool {
    gamma.requires_grad()
}

/// A batch-norm layer: `<prefix>.weight` (gamma, ones), `<prefix>.bias` (beta, zeros) and the buffers
/// `<prefix>.running_mean` (zeros), `<prefix>.running_var` (ones), as in PyTorch.
#[derive(Clone, Debug)]
pub struct BatchNorm {
    /// Gamma.
    pub gamma: ParamId,
    /// Beta.
    pub beta: ParamId,
    /// Running mean (buffer).
    pub running_mean: ParamId,
    /// Running variance (buffer).
    pub running_var: ParamId,
    /// Channels.
    pub channels: usize,
    /// Weight of the new batch statistic in the running statistics.
    pub momentum: f64,
    /// Added to the variance.
    pub eps: f64,
    name: String,
}

impl BatchNorm {
    /// Adds the layer's tensors under `prefix` with KPConv's momentum and PyTorch's epsilon.
    pub fn new<T: Float>(store: &mut ParamStore<T>, prefix: &str, channels: usize) -> Result<Self> {
        let c = [channels];
        Ok(BatchNorm {
            gamma: store.add(format!("{prefix}.weight"), Tensor::ones(&c), Role::Trainable)?,
            beta: store.add(format!("{prefix}.bias"), Tensor::zeros(&c), Role::Trainable)?,
            running_mean: store.add(format!("{prefix}.running_mean"), Tensor::zeros(&c), Role::Buffer)?,
            running_var: store.add(format!("{prefix}.running_var"), Tensor::ones(&c), Role::Buffer)?,
            channels,
            momentum: BN_MOMENTUM,
            eps: BN_EPS,
            name: prefix.to_string(),
        })
    }

    /// Normalises `x [N, C]` in the context's mode; in training also records the new running statistics.
    pub fn forward<T: Float>(&self, ctx: &Context<T>, x: &Var<T>) -> Result<Var<T>> {
        let named = |e: Error| Error::new(format!("{} ({})", e.op, self.name), e.msg);
        let (gamma, beta) = (ctx.param(self.gamma), ctx.param(self.beta));
        match ctx.mode() {
            Mode::Train => {
                let (y, mean, var) = batch_norm_train(x, gamma, beta, self.eps).map_err(named)?;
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
                batch_norm_eval(x, gamma, beta, rm.value(), rv.value(), self.eps).map_err(named)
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
        // Shifted, scaled input so the centring matters; gamma away from 1, beta away from 0.
        let x = uniform(&[40, 5], -1.0, 3.0, 1);
        let inputs = vec![x, uniform(&[5], 0.5, 2.0, 2), uniform(&[5], -1.0, 1.0, 3)];
        check_op!("batch_norm_train", inputs, |v| Ok(batch_norm_train(&v[0], &v[1], &v[2], BN_EPS)?.0)).unwrap();
        // Large enough for the parallel row blocks.
        let inputs =
            vec![uniform(&[3000, 12], -2.0, 1.0, 4), uniform(&[12], 0.5, 2.0, 5), uniform(&[12], -1.0, 1.0, 6)];
        check_op!("batch_norm_train", inputs, |v| Ok(batch_norm_train(&v[0], &v[1], &v[2], BN_EPS)?.0)).unwrap();
    }

    #[test]
    fn eval_mode_gradients() {
        let rm = uniform(&[4], -1.0, 1.0, 7);
        let rv = positive(&[4], 0.2, 3.0, 8);
        let inputs = vec![uniform(&[30, 4], -1.0, 1.0, 9), uniform(&[4], 0.5, 2.0, 10), uniform(&[4], -1.0, 1.0, 11)];
        check_op!("batch_norm_eval", inputs, |v| batch_norm_eval(&v[0], &v[1], &v[2], &rm.cast(), &rv.cast(), BN_EPS))
            .unwrap();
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
