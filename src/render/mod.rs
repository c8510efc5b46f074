//! Pictures of scans for a person: a bird's-eye-view PNG coloured by class or instance, and a coloured PLY.

pub mod bev;
pub mod colors;
pub mod error;
pub mod font;
pub mod image;
pub mod ply;

pub use bev::{render_bev, BevOptions};
pub use colors::{point_colors, ColorBy};
pub use image::write_png;
pub use ply::write_ply;
