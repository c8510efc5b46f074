//! `unary(in, out)`: Linear without bias + batch norm (+ leaky ReLU 0.1), KPConv's 1x1 layer.

use crate::nn::linear::RebuildInput;
use crate::nn::{BatchNorm, Context, Linear, LEAKY_SLOPE};
use crate::params::ParamStore;
use autograd::{Float, Result, Var};
use rand::Rng;

/// Linear + BN, with or without the activation.
#[derive(Clone, Debug)]
pub(crate) struct Unary {
    /// The linear map (`<prefix>.weight`).
    pub(crate) linear: Linear,
    /// Its batch norm (`<prefix>.bn.*`).
    pub(crate) bn: BatchNorm,
    /// Whether a leaky ReLU follows.
    pub(crate) activation: bool,
}

impl Unary {
    /// Adds the layer under `prefix`.
    pub(crate) fn new<T: Float>(
        store: &mut ParamStore<T>,
        rng: &mut impl Rng,
        prefix: &str,
        in_dim: usize,
        out_dim: usize,
        activation: bool,
    ) -> Result<Self> {
        Ok(Unary {
            linear: Linear::new(store, rng, prefix, in_dim, out_dim, false)?,
            bn: BatchNorm::new(store, &format!("{prefix}.bn"), out_dim)?,
            activation,
        })
    }

    /// `x [N, in] -> [N, out]`.
    pub(crate) fn forward<T: Float>(&self, ctx: &Context<T>, x: &Var<T>) -> Result<Var<T>> {
        self.forward_rebuilding(ctx, x, None)
    }

    /// [`Unary::forward`]; with `rebuild`, its linear makes `x` again for the backward instead of keeping it.
    pub(crate) fn forward_rebuilding<T: Float>(
        &self,
        ctx: &Context<T>,
        x: &Var<T>,
        rebuild: Option<RebuildInput<T>>,
    ) -> Result<Var<T>> {
        let slope = self.activation.then_some(LEAKY_SLOPE);
        self.bn.forward_act(ctx, &self.linear.forward_rebuilding(ctx, x, rebuild)?, slope)
    }
}
