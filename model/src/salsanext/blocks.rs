//! SalsaNext's three blocks (`ResContextBlock`, `ResBlock`, `UpBlock`), tensor for tensor as in its
//! published code: every convolution but the 1x1 shortcut is followed by a leaky ReLU then batch norm.

use super::layers::{Conv, ConvActBn, Dropout, SALSA_LEAKY_SLOPE};
use crate::nn::Context;
use crate::params::ParamStore;
use autograd::{concat, Float, Result, Var};
use ops::image::{avg_pool2d, pixel_shuffle, Conv2dSpec, PoolSpec};
use rand::Rng;

/// 1x1.
const POINT: Conv2dSpec = Conv2dSpec { kh: 1, kw: 1, pad_h: 0, pad_w: 0, dilation: 1 };
/// 3x3, padding 1.
const DENSE3: Conv2dSpec = Conv2dSpec { kh: 3, kw: 3, pad_h: 1, pad_w: 1, dilation: 1 };
/// 3x3, dilation 2, padding 2.
const DILATED3: Conv2dSpec = Conv2dSpec { kh: 3, kw: 3, pad_h: 2, pad_w: 2, dilation: 2 };
/// 2x2, dilation 2, padding 1 (same size out).
const DILATED2: Conv2dSpec = Conv2dSpec { kh: 2, kw: 2, pad_h: 1, pad_w: 1, dilation: 2 };

/// One unit of a block's plan: (name under the block's prefix, (in, out) channels, convolution).
type UnitPlan = (&'static str, (usize, usize), Conv2dSpec);

/// The units of `plan` under prefix `p`, created in order (the order fixes the initialisation).
fn units<T: Float>(
    s: &mut ParamStore<T>,
    r: &mut impl Rng,
    p: &str,
    plan: &[UnitPlan],
    m: f64,
) -> Result<Vec<ConvActBn>> {
    plan.iter().map(|&(name, io, spec)| ConvActBn::new(s, r, &format!("{p}.{name}"), io, spec, m)).collect()
}

/// The plan of a chain of three units (3x3, dilated 3x3, dilated 2x2, the first taking `cin` channels)
/// and the 1x1 unit that fuses their concatenation, named `names`: the body of `ResBlock` and `UpBlock`.
fn chain_plan(names: [&'static str; 4], cin: usize, cout: usize) -> [UnitPlan; 4] {
    [
        (names[0], (cin, cout), DENSE3),
        (names[1], (cout, cout), DILATED3),
        (names[2], (cout, cout), DILATED2),
        (names[3], (3 * cout, cout), POINT),
    ]
}

/// The chain of [`chain_plan`] on `x`: three units one after another, the fourth over their concatenation.
fn chain_forward<T: Float>(units: &[ConvActBn], ctx: &Context<T>, x: &Var<T>) -> Result<Var<T>> {
    let a1 = units[0].forward(ctx, x)?;
    let a2 = units[1].forward(ctx, &a1)?;
    let a3 = units[2].forward(ctx, &a2)?;
    units[3].forward(ctx, &concat(&[&a1, &a2, &a3], 2)?)
}

/// `ResContextBlock(cin, cout)`: a 1x1 shortcut, then 3x3 and dilated 3x3 units added to it.
#[derive(Clone, Debug)]
pub(crate) struct ResContextBlock {
    shortcut: Conv,
    /// unit2 (3x3), unit3 (dilated 3x3).
    units: Vec<ConvActBn>,
}

impl ResContextBlock {
    /// Adds the block's tensors under `prefix`.
    pub(crate) fn new<T: Float>(
        s: &mut ParamStore<T>,
        r: &mut impl Rng,
        p: &str,
        cin: usize,
        cout: usize,
        m: f64,
    ) -> Result<Self> {
        let shortcut = Conv::new(s, r, &format!("{p}.conv1"), cin, cout, POINT)?;
        let plan = [("unit2", (cout, cout), DENSE3), ("unit3", (cout, cout), DILATED3)];
        Ok(ResContextBlock { shortcut, units: units(s, r, p, &plan, m)? })
    }

    /// `[H, W, cin] -> [H, W, cout]`.
    pub(crate) fn forward<T: Float>(&self, ctx: &Context<T>, x: &Var<T>) -> Result<Var<T>> {
        let shortcut = self.shortcut.forward(ctx, x)?.leaky_relu(SALSA_LEAKY_SLOPE);
        let a1 = self.units[0].forward(ctx, &shortcut)?;
        let a2 = self.units[1].forward(ctx, &a1)?;
        shortcut.add(&a2)
    }
}

/// `ResBlock(cin, cout)`: shortcut plus the 1x1 fusion of three chained units (3x3, dilated 3x3, dilated
/// 2x2), then optional Dropout2d and 3x3 / 2 average pooling.
#[derive(Clone, Debug)]
pub(crate) struct ResBlock {
    shortcut: Conv,
    /// unit2 (3x3), unit3 (dilated 3x3), unit4 (dilated 2x2), unit5 (the 1x1 fusion).
    units: Vec<ConvActBn>,
    pooling: bool,
    dropout: bool,
}

/// A `ResBlock`'s outputs: the pooled (or, without pooling, dropped-out) result and the skip before it.
pub(crate) struct ResOut<T: Float> {
    /// Input of the next block.
    pub(crate) next: Var<T>,
    /// The un-pooled result, the decoder's skip.
    pub(crate) skip: Var<T>,
}

impl ResBlock {
    /// Adds the block's tensors under `prefix`.
    pub(crate) fn new<T: Float>(
        s: &mut ParamStore<T>,
        r: &mut impl Rng,
        p: &str,
        (cin, cout): (usize, usize),
        (pooling, dropout): (bool, bool),
        m: f64,
    ) -> Result<Self> {
        let shortcut = Conv::new(s, r, &format!("{p}.conv1"), cin, cout, POINT)?;
        let plan = chain_plan(["unit2", "unit3", "unit4", "unit5"], cin, cout);
        Ok(ResBlock { shortcut, units: units(s, r, p, &plan, m)?, pooling, dropout })
    }

    /// `[H, W, cin] -> next [H/2, W/2, cout]` (or `[H, W, cout]` without pooling) and skip `[H, W, cout]`.
    pub(crate) fn forward<T: Float>(&self, ctx: &Context<T>, drop: &Dropout, x: &Var<T>) -> Result<ResOut<T>> {
        let shortcut = self.shortcut.forward(ctx, x)?.leaky_relu(SALSA_LEAKY_SLOPE);
        let fused = chain_forward(&self.units, ctx, x)?;
        let skip = shortcut.add(&fused)?;
        let b = if self.dropout { drop.apply(&skip)? } else { skip.clone() };
        let next = if self.pooling { avg_pool2d(&b, PoolSpec::SALSANEXT)? } else { b };
        Ok(ResOut { next, skip })
    }
}

/// `UpBlock(cin, cout)`: pixel shuffle x2, concat with the skip, three chained units fused by a 1x1 unit.
#[derive(Clone, Debug)]
pub(crate) struct UpBlock {
    /// unit1 (3x3), unit2 (dilated 3x3), unit3 (dilated 2x2), unit4 (the 1x1 fusion).
    units: Vec<ConvActBn>,
    dropout: bool,
}

impl UpBlock {
    /// Adds the block's tensors under `prefix`; the skip has `2 cout` channels.
    pub(crate) fn new<T: Float>(
        s: &mut ParamStore<T>,
        r: &mut impl Rng,
        p: &str,
        (cin, cout): (usize, usize),
        dropout: bool,
        m: f64,
    ) -> Result<Self> {
        let plan = chain_plan(["unit1", "unit2", "unit3", "unit4"], cin / 4 + 2 * cout, cout);
        Ok(UpBlock { units: units(s, r, p, &plan, m)?, dropout })
    }

    /// `x [H, W, cin]` and `skip [2H, 2W, 2 cout]` -> `[2H, 2W, cout]`.
    pub(crate) fn forward<T: Float>(
        &self,
        ctx: &Context<T>,
        drop: &Dropout,
        x: &Var<T>,
        skip: &Var<T>,
    ) -> Result<Var<T>> {
        let maybe = |v: Var<T>| if self.dropout { drop.apply(&v) } else { Ok(v) };
        let up = maybe(pixel_shuffle(x, 2)?)?;
        let joined = maybe(concat(&[&up, skip], 2)?)?;
        maybe(chain_forward(&self.units, ctx, &joined)?)
    }
}
