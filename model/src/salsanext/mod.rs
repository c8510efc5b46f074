//! PanosterS: SalsaNext (Cortinhal et al. 2020) on a spherical range image, with Panoster's instance
//! decoder and head. [`SalsaNextConfig`] holds the architecture and its presets, [`PanosterS`] the
//! network; the blocks follow SalsaNext's published code tensor for tensor.

pub mod blocks;
pub mod config;
pub mod layers;
pub mod network;

pub use config::SalsaNextConfig;
pub use network::PanosterS;
