//! SalsaNext's unit layers on channels-last images: a convolution with bias, and SalsaNext's
//! "conv, leaky ReLU, then batch norm" unit (batch norm over all pixels: the `[H W, C]` view).

use crate::nn::init::kaiming_uniform;
use crate::nn::{BatchNorm, Context, Mode};
use crate::params::{ParamId, ParamStore, Role};
use autograd::{Float, Result, Var};
use ops::image::{conv2d, dropout2d, Conv2dSpec};
use rand::Rng;
use std::cell::Cell;

/// Negative slope of SalsaNext's `nn.LeakyReLU()` (PyTorch's default).
pub(crate) const SALSA_LEAKY_SLOPE: f64 = 0.01;

/// A convolution: weights `[kh kw Cin, Cout]` and bias `[Cout]`, both PyTorch's default uniform
/// `+-1/sqrt(Cin kh kw)`.
#[derive(Clone, Debug)]
pub(crate) struct Conv {
    /// `<prefix>.weight`.
    pub(crate) weight: ParamId,
    /// `<prefix>.bias`.
    pub(crate) bias: ParamId,
    /// Kernel, padding, dilation.
    pub(crate) spec: Conv2dSpec,
}

impl Conv {
    /// Adds the layer's tensors under `prefix`.
    pub(crate) fn new<T: Float>(
        store: &mut ParamStore<T>,
        rng: &mut impl Rng,
        prefix: &str,
        cin: usize,
        cout: usize,
        spec: Conv2dSpec,
    ) -> Result<Self> {
        let rows = spec.weight_rows(cin);
        let weight =
            store.add(format!("{prefix}.weight"), kaiming_uniform(&[rows, cout], rows, rng), Role::Trainable)?;
        let bias = store.add(format!("{prefix}.bias"), kaiming_uniform(&[cout], rows, rng), Role::Trainable)?;
        Ok(Conv { weight, bias, spec })
    }

    /// `x [H, W, Cin] -> [Ho, Wo, Cout]`.
    pub(crate) fn forward<T: Float>(&self, ctx: &Context<T>, x: &Var<T>) -> Result<Var<T>> {
        conv2d(x, ctx.param(self.weight), Some(ctx.param(self.bias)), self.spec)
    }
}

/// Conv, leaky ReLU (0.01), batch norm: SalsaNext's order.
#[derive(Clone, Debug)]
pub(crate) struct ConvActBn {
    /// The convolution (`<prefix>.conv`).
    pub(crate) conv: Conv,
    /// The batch norm (`<prefix>.bn`).
    pub(crate) bn: BatchNorm,
}

impl ConvActBn {
    /// Adds the unit's tensors under `prefix`.
    pub(crate) fn new<T: Float>(
        store: &mut ParamStore<T>,
        rng: &mut impl Rng,
        prefix: &str,
        (cin, cout): (usize, usize),
        spec: Conv2dSpec,
        bn_momentum: f64,
    ) -> Result<Self> {
        let conv = Conv::new(store, rng, &format!("{prefix}.conv"), cin, cout, spec)?;
        let mut bn = BatchNorm::new(store, &format!("{prefix}.bn"), cout)?;
        bn.momentum = bn_momentum;
        Ok(ConvActBn { conv, bn })
    }

    /// `bn(leaky_relu(conv(x)))` on `[H, W, C]`.
    pub(crate) fn forward<T: Float>(&self, ctx: &Context<T>, x: &Var<T>) -> Result<Var<T>> {
        let y = self.conv.forward(ctx, x)?.leaky_relu(SALSA_LEAKY_SLOPE);
        image_batch_norm(&self.bn, ctx, &y)
    }
}

/// Batch norm of an image `[H, W, C]` over its pixels (BatchNorm2d at batch 1) through the `[H W, C]` view.
pub(crate) fn image_batch_norm<T: Float>(bn: &BatchNorm, ctx: &Context<T>, x: &Var<T>) -> Result<Var<T>> {
    let shape = x.shape().to_vec();
    let (h, w, c) = (shape[0], shape[1], shape[2]);
    bn.forward(ctx, &x.reshape(&[h * w, c])?)?.reshape(&[h, w, c])
}

/// Dropout2d sites of one forward pass: each site draws its own mask from the pass seed and its position;
/// no seed (evaluation) leaves the input as it is.
pub(crate) struct Dropout {
    seed: Option<u64>,
    p: f64,
    site: Cell<u64>,
}

impl Dropout {
    /// Dropout with probability `p` in training mode with `seed`; off in evaluation or without a seed.
    pub(crate) fn new(mode: Mode, seed: Option<u64>, p: f64) -> Self {
        Dropout { seed: seed.filter(|_| mode == Mode::Train && p > 0.0), p, site: Cell::new(0) }
    }

    /// Applies the next site's mask.
    pub(crate) fn apply<T: Float>(&self, x: &Var<T>) -> Result<Var<T>> {
        let site = self.site.get();
        self.site.set(site + 1);
        match self.seed {
            // Neighbouring sites and seeds get unrelated masks.
            Some(s) => dropout2d(x, self.p, splitmix::site_seed(s, site)),
            None => Ok(x.clone()),
        }
    }
}
