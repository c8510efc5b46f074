//! SGD with momentum and L2 weight decay, exactly as `torch.optim.SGD` (dampening 0, no Nesterov):
//! `g' = g + wd·p`, `v = μ·v + g'` (v = g' on the first step), `p -= lr·v`.

use super::{check_pairs, Optimizer};
use crate::error::{Result, TrainError};
use autograd::Tensor;

/// SGD with momentum (KPConv: momentum 0.98, weight decay 1e-3, applied to every parameter).
pub(crate) struct Sgd {
    momentum: f32,
    weight_decay: f32,
    velocity: Vec<Option<Tensor<f32>>>,
    lr_scales: Vec<f32>,
}

impl Sgd {
    /// An optimiser for `n_params` parameters.
    pub(crate) fn new(n_params: usize, momentum: f64, weight_decay: f64) -> Self {
        let (momentum, weight_decay) = (momentum as f32, weight_decay as f32);
        Sgd { momentum, weight_decay, velocity: vec![None; n_params], lr_scales: vec![1.0; n_params] }
    }

    /// The same optimiser with parameter `i`'s learning rate multiplied by `scales[i]` (one per parameter).
    pub(crate) fn with_lr_scales(mut self, scales: Vec<f32>) -> Self {
        assert_eq!(scales.len(), self.velocity.len(), "one learning-rate scale per parameter");
        self.lr_scales = scales;
        self
    }
}

impl Optimizer for Sgd {
    fn step(&mut self, lr: f64, params: &mut [Tensor<f32>], grads: &[Tensor<f32>]) -> Result<()> {
        check_pairs(params, grads, self.velocity.len())?;
        let (mu, wd) = (self.momentum, self.weight_decay);
        for (((p, g), v), &scale) in params.iter_mut().zip(grads).zip(self.velocity.iter_mut()).zip(&self.lr_scales) {
            // A scale of 1 leaves the learning rate's bits as they are.
            let lr = lr as f32 * scale;
            let pd = p.data_mut();
            match v {
                // PyTorch starts the buffer at the first (decayed) gradient itself.
                None => {
                    let vel: Vec<f32> = g.data().iter().zip(pd.iter()).map(|(&g, &p)| g + wd * p).collect();
                    for (p, &v) in pd.iter_mut().zip(&vel) {
                        *p -= lr * v;
                    }
                    *v = Some(Tensor::new(vel, g.shape())?);
                }
                Some(vel) => {
                    for ((p, &g), v) in pd.iter_mut().zip(g.data()).zip(vel.data_mut()) {
                        *v = mu * *v + (g + wd * *p);
                        *p -= lr * *v;
                    }
                }
            }
        }
        Ok(())
    }

    fn state(&self) -> Vec<(String, Vec<Tensor<f32>>)> {
        let v = self.velocity.iter().map(|v| v.clone().unwrap_or_else(|| Tensor::zeros(&[0]))).collect();
        vec![("momentum".into(), v)]
    }

    fn load_state(&mut self, state: Vec<(String, Vec<Tensor<f32>>)>) -> Result<()> {
        let Some((_, v)) = state.into_iter().find(|(k, _)| k == "momentum") else {
            return Err(TrainError::invalid("SGD state", "no momentum buffers in the checkpoint"));
        };
        if v.len() != self.velocity.len() {
            return Err(TrainError::invalid(
                "SGD state",
                format!("{} momentum buffers for {} parameters", v.len(), self.velocity.len()),
            ));
        }
        self.velocity = v.into_iter().map(|t| (t.numel() > 0).then_some(t)).collect();
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Three steps by hand, in f64, of torch.optim.SGD(lr, momentum=0.9, weight_decay=0.1).
    #[test]
    fn matches_the_pytorch_recurrence() {
        let (lr, mu, wd) = (0.1, 0.9, 0.1);
        let grads = [[1.0, -2.0], [0.5, 0.5], [-1.0, 3.0]];
        let mut p = vec![Tensor::new(vec![1.0f32, 2.0], &[2]).unwrap()];
        let mut opt = Sgd::new(1, mu, wd);
        let (mut pr, mut vr) = ([1.0f64, 2.0], [0.0f64; 2]);
        for (step, g) in grads.iter().enumerate() {
            let gt = vec![Tensor::new(vec![g[0] as f32, g[1] as f32], &[2]).unwrap()];
            opt.step(lr, &mut p, &gt).unwrap();
            for i in 0..2 {
                let d = g[i] + wd * pr[i];
                vr[i] = if step == 0 { d } else { mu * vr[i] + d };
                pr[i] -= lr * vr[i];
            }
            for (got, want) in p[0].data().iter().zip(&pr) {
                assert!((*got as f64 - want).abs() < 1e-6, "step {step}: {got} vs {want}");
            }
        }
        // Saving and restoring the state continues identically.
        let mut twin = Sgd::new(1, mu, wd);
        twin.load_state(opt.state()).unwrap();
        let (mut a, mut b) = (p.clone(), p.clone());
        let g = vec![Tensor::new(vec![0.3f32, -0.7], &[2]).unwrap()];
        opt.step(lr, &mut a, &g).unwrap();
        twin.step(lr, &mut b, &g).unwrap();
        assert_eq!(a[0].data(), b[0].data());
    }

    /// `with_lr_scales`: parameter 1 at scale 0.5 steps exactly as a lone parameter at half the rate, and
    /// parameter 0 at scale 1 exactly as without scales (the bits of `optim.instance_lr_scale = 1`).
    #[test]
    fn a_learning_rate_scale_applies_to_its_parameter_only() {
        let t = |v: [f32; 2]| Tensor::new(v.to_vec(), &[2]).unwrap();
        let grads = [[1.0, -2.0], [0.5, 0.25], [-1.0, 3.0]];
        let mut scaled = Sgd::new(2, 0.9, 0.1).with_lr_scales(vec![1.0, 0.5]);
        let (mut plain0, mut plain1) = (Sgd::new(1, 0.9, 0.1), Sgd::new(1, 0.9, 0.1));
        let mut p = vec![t([1.0, 2.0]), t([-1.0, 0.5])];
        let (mut q0, mut q1) = (vec![t([1.0, 2.0])], vec![t([-1.0, 0.5])]);
        for g in grads {
            scaled.step(0.125, &mut p, &[t(g), t(g)]).unwrap();
            plain0.step(0.125, &mut q0, &[t(g)]).unwrap();
            plain1.step(0.0625, &mut q1, &[t(g)]).unwrap();
        }
        assert_eq!(p[0].data(), q0[0].data());
        assert_eq!(p[1].data(), q1[0].data());
        assert_ne!(p[1].data(), q0[0].data());
    }

    #[test]
    fn mismatched_gradients_are_errors() {
        let mut p = vec![Tensor::<f32>::zeros(&[2])];
        let e = Sgd::new(1, 0.9, 0.0).step(0.1, &mut p, &[Tensor::zeros(&[3])]).unwrap_err().to_string();
        assert!(e.contains("[2]") && e.contains("[3]"), "{e}");
    }
}
