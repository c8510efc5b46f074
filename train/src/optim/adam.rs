//! Adam as `torch.optim.Adam` (L2 weight decay added to the gradient, bias-corrected moments).

use super::{check_pairs, Optimizer};
use crate::error::{Result, TrainError};
use autograd::Tensor;

/// Adam with betas (0.9, 0.999) by default, eps 1e-8.
pub(crate) struct Adam {
    beta1: f64,
    beta2: f64,
    eps: f64,
    weight_decay: f32,
    step: u64,
    m: Vec<Tensor<f32>>,
    v: Vec<Tensor<f32>>,
    lr_scales: Vec<f32>,
}

impl Adam {
    /// An optimiser for parameters of the given shapes.
    pub(crate) fn new(shapes: &[Vec<usize>], weight_decay: f64) -> Self {
        let zeros = || shapes.iter().map(|s| Tensor::zeros(s)).collect::<Vec<_>>();
        let (m, v, lr_scales) = (zeros(), zeros(), vec![1.0; shapes.len()]);
        Adam { beta1: 0.9, beta2: 0.999, eps: 1e-8, weight_decay: weight_decay as f32, step: 0, m, v, lr_scales }
    }

    /// The same optimiser with parameter `i`'s learning rate multiplied by `scales[i]` (one per parameter).
    pub(crate) fn with_lr_scales(mut self, scales: Vec<f32>) -> Self {
        assert_eq!(scales.len(), self.m.len(), "one learning-rate scale per parameter");
        self.lr_scales = scales;
        self
    }
}

impl Optimizer for Adam {
    fn step(&mut self, lr: f64, params: &mut [Tensor<f32>], grads: &[Tensor<f32>]) -> Result<()> {
        check_pairs(params, grads, self.m.len())?;
        self.step += 1;
        let (b1, b2) = (self.beta1 as f32, self.beta2 as f32);
        let bc1 = 1.0 - self.beta1.powi(self.step as i32);
        let bc2 = 1.0 - self.beta2.powi(self.step as i32);
        let step_size = (lr / bc1) as f32;
        let bc2_sqrt = bc2.sqrt() as f32;
        let (eps, wd) = (self.eps as f32, self.weight_decay);
        let groups = params.iter_mut().zip(grads).zip(self.m.iter_mut()).zip(self.v.iter_mut());
        for ((((p, g), m), v), &scale) in groups.zip(&self.lr_scales) {
            let step_size = step_size * scale;
            for (((p, &g), m), v) in p.data_mut().iter_mut().zip(g.data()).zip(m.data_mut()).zip(v.data_mut()) {
                let g = g + wd * *p;
                *m = b1 * *m + (1.0 - b1) * g;
                *v = b2 * *v + (1.0 - b2) * g * g;
                *p -= step_size * *m / (v.sqrt() / bc2_sqrt + eps);
            }
        }
        Ok(())
    }

    fn state(&self) -> Vec<(String, Vec<Tensor<f32>>)> {
        let step = Tensor::new(vec![self.step as f32], &[1]).expect("scalar");
        vec![("adam_m".into(), self.m.clone()), ("adam_v".into(), self.v.clone()), ("adam_step".into(), vec![step])]
    }

    fn load_state(&mut self, state: Vec<(String, Vec<Tensor<f32>>)>) -> Result<()> {
        for (k, t) in state {
            match k.as_str() {
                "adam_m" if t.len() == self.m.len() => self.m = t,
                "adam_v" if t.len() == self.v.len() => self.v = t,
                "adam_step" if t.len() == 1 => self.step = t[0].data()[0] as u64,
                _ => {
                    return Err(TrainError::invalid(
                        "Adam state",
                        format!("unexpected entry '{k}' with {} tensors", t.len()),
                    ))
                }
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Adam's first step moves every parameter by lr·sign(g) (bias correction makes m/sqrt(v) = ±1).
    #[test]
    fn first_step_is_lr_times_sign() {
        let mut p = vec![Tensor::new(vec![1.0f32, -1.0, 0.5], &[3]).unwrap()];
        let mut opt = Adam::new(&[vec![3]], 0.0);
        opt.step(0.01, &mut p, &[Tensor::new(vec![2.0, -0.1, 5.0], &[3]).unwrap()]).unwrap();
        let want = [0.99f32, -0.99, 0.49];
        for (a, b) in p[0].data().iter().zip(want) {
            assert!((a - b).abs() < 1e-6, "{a} vs {b}");
        }
    }
}
