//! What every KPConv block's constructor draws on, in one place: the store its tensors go into, the
//! generator of their initial values, the network's sizes and the unit kernel disposition.

use crate::config::PanosterConfig;
use crate::params::ParamStore;
use autograd::Float;
use rand::Rng;

/// The context blocks are built in (one per network; the generator's draws follow the build order).
pub(crate) struct BlockInit<'a, T: Float, R: Rng> {
    /// Where the blocks' parameters and buffers go.
    pub(crate) store: &'a mut ParamStore<T>,
    /// The generator of initial weights and kernel-point noise.
    pub(crate) rng: &'a mut R,
    /// The network's sizes (grid, conv radius, kernel extent and noise).
    pub(crate) cfg: &'a PanosterConfig,
    /// The unit kernel disposition every KPConv scales and rotates.
    pub(crate) unit: &'a [[f64; 3]],
}
