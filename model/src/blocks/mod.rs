//! KPConv's blocks (docs/kpconv.md section 4): `simple`, `resnetb`, `resnetb_strided`, `unary` and
//! `nearest_upsample`, on the layers of a point pyramid.

pub mod geometry;
pub mod init;
pub mod kpconv_layer;
pub mod resnetb;
pub mod simple;
pub mod unary;

pub use geometry::Geometry;
pub use init::BlockInit;
pub use kpconv_layer::KpConvLayer;
pub use resnetb::ResnetB;
pub use simple::Simple;
pub use unary::Unary;
