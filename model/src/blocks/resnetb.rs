//! `resnetb(in, out)` and `resnetb_strided(in, out)`: KPConv's bottleneck residual block.
//!
//! `unary1` = Linear(in -> out/4) + BN + LReLU (identity when in == out/4); KPConv(out/4 -> out/4) + BN +
//! LReLU; `unary2` = Linear(out/4 -> out) + BN (no activation); shortcut = identity when in == out, else
//! Linear(in -> out) + BN; output = LReLU(unary2 + shortcut). The strided version convolves from layer l
//! onto the points of layer l+1 (over `pools[l]`, with the radius, sigma and kernel of layer l) and
//! max-pools the block input over the same lists for the shortcut.

use super::geometry::{Geometry, Support};
use super::init::BlockInit;
use super::kpconv_layer::KpConvLayer;
use super::unary::Unary;
use crate::config::{BlockKind, BlockSpec};
use crate::nn::{add_leaky_relu, BatchNorm, Context, LEAKY_SLOPE};
use autograd::{Float, Result, Var};
use rand::Rng;

/// A bottleneck residual block, strided or not.
#[derive(Clone, Debug)]
pub(crate) struct ResnetB {
    /// `<prefix>.unary1`, absent when in == out/4.
    pub(crate) unary1: Option<Unary>,
    /// `<prefix>.kpconv`.
    pub(crate) conv: KpConvLayer,
    /// `<prefix>.kpconv.bn`.
    pub(crate) conv_bn: BatchNorm,
    /// `<prefix>.unary2` (no activation).
    pub(crate) unary2: Unary,
    /// `<prefix>.shortcut` (no activation), absent when in == out.
    pub(crate) shortcut: Option<Unary>,
    /// Whether the block goes from layer l to l+1.
    pub(crate) strided: bool,
}

impl ResnetB {
    /// Adds the block of `spec` (a `resnetb` or `resnetb_strided`) under `prefix`.
    pub(crate) fn new<T: Float, R: Rng>(
        init: &mut BlockInit<'_, T, R>,
        prefix: &str,
        spec: &BlockSpec,
    ) -> Result<Self> {
        let (in_dim, out_dim) = (spec.in_dim, spec.out_dim);
        let mid = out_dim / 4;
        let unary1 = (in_dim != mid)
            .then(|| Unary::new(init.store, init.rng, &format!("{prefix}.unary1"), in_dim, mid, true))
            .transpose()?;
        let conv = KpConvLayer::new(init, &format!("{prefix}.kpconv"), spec.layer, mid, mid)?;
        let conv_bn = BatchNorm::new(init.store, &format!("{prefix}.kpconv.bn"), mid)?;
        let unary2 = Unary::new(init.store, init.rng, &format!("{prefix}.unary2"), mid, out_dim, false)?;
        let shortcut = (in_dim != out_dim)
            .then(|| Unary::new(init.store, init.rng, &format!("{prefix}.shortcut"), in_dim, out_dim, false))
            .transpose()?;
        let strided = spec.kind == BlockKind::ResnetBStrided;
        Ok(ResnetB { unary1, conv, conv_bn, unary2, shortcut, strided })
    }

    /// `x [N_l, in] -> [N_l, out]`, or `[N_(l+1), out]` when strided.
    pub(crate) fn forward<T: Float>(&self, ctx: &Context<T>, geo: &Geometry<T>, x: &Var<T>) -> Result<Var<T>> {
        let support = if self.strided { Support::Pool } else { Support::Same };
        let h = match &self.unary1 {
            Some(u) => u.forward(ctx, x)?,
            None => x.clone(),
        };
        let h = self.conv.forward(ctx, geo, support, &h)?;
        let h = self.conv_bn.forward_act(ctx, &h, Some(LEAKY_SLOPE))?;
        let h = self.unary2.forward(ctx, &h)?;
        let short = if self.strided { geo.max_pool(self.conv.layer, x)? } else { x.clone() };
        let short = match &self.shortcut {
            Some(u) => u.forward(ctx, &short)?,
            None => short,
        };
        add_leaky_relu(&h, &short, LEAKY_SLOPE)
    }
}
