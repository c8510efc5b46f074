//! Linear layer `y = x W (+ b)` on rows of points. Weights are stored `[in, out]` so the product needs
//! no transpose; without bias the following batch norm supplies the shift (KPConv's unary layers). The
//! bias, used by the heads only, starts at zero as in KPConv (its `BatchNormBlock` without BN is a zero
//! bias).

use super::context::Context;
use super::init::kaiming_uniform;
use crate::params::{ParamId, ParamStore, Role};
use autograd::{Error, Float, Result, Tensor, Var};
use rand::Rng;

/// A linear layer.
#[derive(Clone, Debug)]
pub struct Linear {
    /// `[in, out]` weights, named `<prefix>.weight`.
    pub weight: ParamId,
    /// `[out]` bias, named `<prefix>.bias`, if any (initialised to zeros).
    pub bias: Option<ParamId>,
    /// Input channels.
    pub in_dim: usize,
    /// Output channels.
    pub out_dim: usize,
    name: String,
}

impl Linear {
    /// Adds the layer's tensors under `prefix`: weights like PyTorch's `nn.Linear`, bias zeros.
    pub fn new<T: Float>(
        store: &mut ParamStore<T>,
        rng: &mut impl Rng,
        prefix: &str,
        in_dim: usize,
        out_dim: usize,
        bias: bool,
    ) -> Result<Self> {
        let w = kaiming_uniform(&[in_dim, out_dim], in_dim, rng);
        let weight = store.add(format!("{prefix}.weight"), w, Role::Trainable)?;
        let bias = if bias {
            let b = Tensor::zeros(&[out_dim]);
            Some(store.add(format!("{prefix}.bias"), b, Role::Trainable)?)
        } else {
            None
        };
        Ok(Linear { weight, bias, in_dim, out_dim, name: prefix.to_string() })
    }

    /// `x [N, in] -> [N, out]`.
    pub fn forward<T: Float>(&self, ctx: &Context<T>, x: &Var<T>) -> Result<Var<T>> {
        if x.shape().len() != 2 || x.shape()[1] != self.in_dim {
            return Err(Error::new(
                format!("linear {}", self.name),
                format!("input of shape {:?}, expected [N, {}]", x.shape(), self.in_dim),
            ));
        }
        let y = x.matmul(ctx.param(self.weight))?;
        match self.bias {
            Some(b) => y.add(ctx.param(b)),
            None => Ok(y),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::nn::Mode;
    use autograd::check_op;
    use autograd::gradcheck::uniform;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    #[test]
    fn linear_with_and_without_bias() {
        for bias in [false, true] {
            let mut store = ParamStore::<f64>::new();
            let mut rng = ChaCha8Rng::seed_from_u64(1);
            let lin = Linear::new(&mut store, &mut rng, "head.mlp", 5, 3, bias).unwrap();
            let w = store.value(lin.weight).clone();
            assert!(w.max_abs() <= 1.0 / 5f64.sqrt());
            // A non-zero bias so the check sees it.
            let b = lin.bias.map(|_| uniform(&[3], -1.0, 1.0, 3));
            let n_params = store.len();
            let mut inputs = vec![uniform(&[7, 5], -1.0, 1.0, 2), w];
            inputs.extend(b);
            check_op!("linear", inputs, |v| {
                let st = store.cast();
                let bound = crate::Bound::from_vars(&st, v[1..1 + n_params].to_vec())?;
                lin.forward(&Context::new(&bound, Mode::Train), &v[0])
            })
            .unwrap();
        }
    }

    #[test]
    fn wrong_input_width_names_the_layer() {
        let mut store = ParamStore::<f32>::new();
        let lin = Linear::new(&mut store, &mut ChaCha8Rng::seed_from_u64(0), "dec.0", 4, 2, false).unwrap();
        let b = store.bind(None);
        let e =
            lin.forward(&Context::new(&b, Mode::Eval), &Var::constant(Tensor::zeros(&[3, 5]))).unwrap_err().to_string();
        assert!(e.contains("dec.0") && e.contains("[3, 5]"), "{e}");
    }
}
