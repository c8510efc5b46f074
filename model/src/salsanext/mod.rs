//! PanosterS: SalsaNext (Cortinhal et al. 2020) on a spherical range image, with Panoster's instance
//! decoder and head. [`SalsaNextConfig`] holds the architecture and its presets, [`PanosterS`] the
//! network; the blocks follow SalsaNext's published code tensor for tensor.

pub(crate) mod blocks;
pub(crate) mod config;
pub(crate) mod layers;
pub(crate) mod network;

pub use config::SalsaNextConfig;
pub use network::PanosterS;
