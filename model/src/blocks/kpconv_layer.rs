//! A rigid KPConv with its parameters: weights `[K, Cin, Cout]` (trainable, `<prefix>.weights`) and the
//! kernel points `[K, 3]` of this convolution (a buffer, `<prefix>.kernel_points`: saved with the weights
//! because each convolution draws its own rotation and noise).

use super::geometry::{Geometry, Support};
use super::init::BlockInit;
use crate::nn::init::kaiming_uniform;
use crate::nn::Context;
use crate::params::{ParamId, Role};
use autograd::{Error, Float, Result, Tensor, Var};
use rand::Rng;

/// One KPConv of a block.
#[derive(Clone, Debug)]
pub(crate) struct KpConvLayer {
    /// `[K, Cin, Cout]` weights.
    pub(crate) weights: ParamId,
    /// `[K, 3]` kernel points, metres, already rotated and scaled to the layer's radius.
    pub(crate) kernel_points: ParamId,
    /// The layer of its support points (a strided conv queries layer + 1).
    pub(crate) layer: usize,
    /// Input channels.
    pub(crate) cin: usize,
    /// Influence extent sigma, metres.
    pub(crate) sigma: f64,
    name: String,
}

impl KpConvLayer {
    /// Adds the convolution under `prefix`: weights `U(+-1/sqrt(Cin Cout))` (PyTorch's fan-in of a 3-D
    /// tensor, as in KPConv), kernel points from the unit disposition `unit` with this conv's own noise,
    /// scale and rotation about z.
    pub(crate) fn new<T: Float, R: Rng>(
        init: &mut BlockInit<'_, T, R>,
        prefix: &str,
        layer: usize,
        cin: usize,
        cout: usize,
    ) -> Result<Self> {
        let BlockInit { store, rng, cfg, unit } = init;
        let k = unit.len();
        let w = kaiming_uniform(&[k, cin, cout], cin * cout, rng);
        let weights = store.add(format!("{prefix}.weights"), w, Role::Trainable)?;
        let radius = cfg.conv_radius * cfg.dl(layer);
        let kp: Vec<[f64; 3]> = ops::conv_kernel_points(unit, radius, cfg.kernel_noise, rng);
        let kp = Tensor::new(kp.iter().flatten().map(|&v| T::from_f64(v)).collect(), &[k, 3])?;
        let kernel_points = store.add(format!("{prefix}.kernel_points"), kp, Role::Buffer)?;
        Ok(KpConvLayer {
            weights,
            kernel_points,
            layer,
            cin,
            sigma: cfg.kp_extent * cfg.dl(layer),
            name: prefix.to_string(),
        })
    }

    /// Convolves features `x [N_l, Cin]` of layer `layer` onto the queries of `support` (the same layer,
    /// or layer + 1 for a strided conv).
    pub(crate) fn forward<T: Float>(
        &self,
        ctx: &Context<T>,
        geo: &Geometry<T>,
        support: Support,
        x: &Var<T>,
    ) -> Result<Var<T>> {
        if x.shape() != [geo.layer_len(self.layer)?, self.cin] {
            return Err(Error::new(
                format!("kpconv {}", self.name),
                format!(
                    "features of shape {:?}, expected [{}, {}] (layer {})",
                    x.shape(),
                    geo.layer_len(self.layer)?,
                    self.cin,
                    self.layer
                ),
            ));
        }
        let kp = ctx.param(self.kernel_points).value();
        geo.kpconv(self.layer, support, kp, T::from_f64(self.sigma), x, ctx.param(self.weights))
            .map_err(|e| Error::within(format!("kpconv {}", self.name), e))
    }
}
