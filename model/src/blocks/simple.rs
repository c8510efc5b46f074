//! `simple(in, out)`: KPConv(in -> out/2) + BN + leaky ReLU, the first block of the encoder (note the
//! halved width, as in KPConv).

use super::geometry::{Geometry, Support};
use super::init::BlockInit;
use super::kpconv_layer::KpConvLayer;
use crate::config::BlockSpec;
use crate::nn::{BatchNorm, Context, LEAKY_SLOPE};
use autograd::{Float, Result, Var};
use rand::Rng;

/// The `simple` block.
#[derive(Clone, Debug)]
pub(crate) struct Simple {
    /// `<prefix>.kpconv`.
    pub(crate) conv: KpConvLayer,
    /// `<prefix>.bn`.
    pub(crate) bn: BatchNorm,
}

impl Simple {
    /// Adds the block of `spec` under `prefix`.
    pub(crate) fn new<T: Float, R: Rng>(
        init: &mut BlockInit<'_, T, R>,
        prefix: &str,
        spec: &BlockSpec,
    ) -> Result<Self> {
        let out = spec.out_dim / 2;
        let conv = KpConvLayer::new(init, &format!("{prefix}.kpconv"), spec.layer, spec.in_dim, out)?;
        Ok(Simple { conv, bn: BatchNorm::new(init.store, &format!("{prefix}.bn"), out)? })
    }

    /// `x [N_l, in] -> [N_l, out/2]`.
    pub(crate) fn forward<T: Float>(&self, ctx: &Context<T>, geo: &Geometry<T>, x: &Var<T>) -> Result<Var<T>> {
        let y = self.conv.forward(ctx, geo, Support::Same, x)?;
        self.bn.forward_act(ctx, &y, Some(LEAKY_SLOPE))
    }
}
