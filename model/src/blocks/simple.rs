//! `simple(in, out)`: KPConv(in -> out/2) + BN + leaky ReLU, the first block of the encoder (note the
//! halved width, as in KPConv).

use super::geometry::{Geometry, Support};
use super::kpconv_layer::KpConvLayer;
use crate::config::PanosterConfig;
use crate::nn::{BatchNorm, Context, LEAKY_SLOPE};
use crate::params::ParamStore;
use autograd::{Float, Result, Var};
use rand::Rng;

/// The `simple` block.
#[derive(Clone, Debug)]
pub struct Simple {
    /// `<prefix>.kpconv`.
    pub conv: KpConvLayer,
    /// `<prefix>.bn`.
    pub bn: BatchNorm,
}

impl Simple {
    /// Adds the block under `prefix`.
    #[allow(clippy::too_many_arguments)]
    pub fn new<T: Float>(
        store: &mut ParamStore<T>,
        rng: &mut impl Rng,
        prefix: &str,
        cfg: &PanosterConfig,
        unit: &[[f64; 3]],
        layer: usize,
        in_dim: usize,
        out_dim: usize,
    ) -> Result<Self> {
        let conv = KpConvLayer::new(store, rng, &format!("{prefix}.kpconv"), cfg, unit, layer, in_dim, out_dim / 2)?;
        Ok(Simple { conv, bn: BatchNorm::new(store, &format!("{prefix}.bn"), out_dim / 2)? })
    }

    /// `x [N_l, in] -> [N_l, out/2]`.
    pub fn forward<T: Float>(&self, ctx: &Context<T>, geo: &Geometry<T>, x: &Var<T>) -> Result<Var<T>> {
        let y = self.conv.forward(ctx, geo, Support::Same, x)?;
        self.bn.forward_act(ctx, &y, Some(LEAKY_SLOPE))
    }
}
