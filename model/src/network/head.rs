//! A head: Linear(in -> hidden) + bias + leaky ReLU, then Linear(hidden -> out) + bias: the logits. No
//! batch norm (KPConv's `head_mlp` and `head_softmax`).

use crate::nn::{Context, Linear, LEAKY_SLOPE};
use crate::params::ParamStore;
use autograd::{Float, Result, Var};
use rand::Rng;

/// A head, tensors `<prefix>.mlp.{weight,bias}` and `<prefix>.out.{weight,bias}`.
#[derive(Clone, Debug)]
pub(crate) struct Head {
    /// The hidden layer.
    pub(crate) mlp: Linear,
    /// The logits layer.
    pub(crate) out: Linear,
}

impl Head {
    /// Adds a head's tensors under `prefix`.
    pub(crate) fn new<T: Float>(
        store: &mut ParamStore<T>,
        rng: &mut impl Rng,
        prefix: &str,
        in_dim: usize,
        hidden: usize,
        out_dim: usize,
    ) -> Result<Self> {
        Ok(Head {
            mlp: Linear::new(store, rng, &format!("{prefix}.mlp"), in_dim, hidden, true)?,
            out: Linear::new(store, rng, &format!("{prefix}.out"), hidden, out_dim, true)?,
        })
    }

    /// Logits `[N, out]` from features `[N, in]`.
    pub(crate) fn forward<T: Float>(&self, ctx: &Context<T>, x: &Var<T>) -> Result<Var<T>> {
        let h = self.mlp.forward(ctx, x)?.leaky_relu(LEAKY_SLOPE);
        self.out.forward(ctx, &h)
    }
}
