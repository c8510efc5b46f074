//! The entries of `panoster bench`: one per case of the shared per-op list ([`cases`]), and the
//! whole-network and scoring measurements, one file per crate measured ([`model`], [`train`], [`eval`],
//! [`salsanext`]), and the training step's memory against its estimate ([`memory`]).

pub mod cases;
pub mod eval;
pub mod memory;
pub mod model;
pub mod salsanext;
pub mod train;
