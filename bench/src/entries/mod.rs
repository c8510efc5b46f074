//! The entries of `panoster bench`: one per case of the shared per-op list ([`cases`]), and the
//! whole-network and scoring measurements, one file per crate measured ([`model`], [`train`], [`eval`],
//! [`salsanext`]).

pub mod cases;
pub mod eval;
pub mod model;
pub mod salsanext;
pub mod train;
