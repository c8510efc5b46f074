//! The entries of `panoster bench`: one per case of the shared per-op list ([`cases`]), and the
//! whole-network and scoring measurements, one file per crate measured ([`model`], [`train`], [`eval`],
//! [`salsanext`]), and the training step's memory against its estimate ([`memory`]).

pub(crate) mod cases;
pub(crate) mod eval;
pub(crate) mod infer;
pub(crate) mod memory;
pub(crate) mod model;
pub(crate) mod salsanext;
pub(crate) mod train;
