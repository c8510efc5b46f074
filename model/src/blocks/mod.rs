//! KPConv's blocks (docs/kpconv.md section 4): `simple`, `resnetb`, `resnetb_strided`, `unary` and
//! `nearest_upsample`, on the layers of a point pyramid.

pub(crate) mod geometry;
pub(crate) mod init;
pub(crate) mod kpconv_layer;
pub(crate) mod resnetb;
pub(crate) mod simple;
pub(crate) mod unary;

pub use geometry::Geometry;
pub(crate) use init::BlockInit;
pub(crate) use resnetb::ResnetB;
pub(crate) use simple::Simple;
pub(crate) use unary::Unary;
