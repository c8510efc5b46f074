//! An object's pose on the ground (street frame), for building its parts in its own frame
//! (a along its heading, c to its left, z up).

use super::builder::SceneBuilder;
use super::shape::Shape;

/// Position and heading of one object.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Pose {
    /// Street u of the object's origin.
    pub(crate) u: f64,
    /// Street v of the object's origin.
    pub(crate) v: f64,
    /// Heading (radians).
    pub(crate) yaw: f64,
    /// Height of the surface it stands on (a sidewalk's top, say).
    pub(crate) z: f64,
    cos: f64,
    sin: f64,
}

impl Pose {
    /// A pose at (u, v) heading `yaw`.
    pub(crate) fn new(u: f64, v: f64, yaw: f64) -> Pose {
        let (sin, cos) = yaw.sin_cos();
        Pose { u, v, yaw, z: 0.0, cos, sin }
    }

    /// The same pose standing on a surface at height `z`.
    pub(crate) fn on(self, z: f64) -> Pose {
        Pose { z, ..self }
    }

    /// Street (u, v) of the local point (a, c).
    pub(crate) fn at(&self, a: f64, c: f64) -> (f64, f64) {
        (self.u + self.cos * a - self.sin * c, self.v + self.sin * a + self.cos * c)
    }

    /// The same pose moved by (a, c) in its own frame.
    pub(crate) fn offset(&self, a: f64, c: f64) -> Pose {
        let (u, v) = self.at(a, c);
        Pose::new(u, v, self.yaw).on(self.z)
    }

    /// A box standing on `z0` centred at local `(a, c)`: size (length, width, height).
    pub(crate) fn block(&self, b: &mut SceneBuilder, [a, c]: [f64; 2], z0: f64, size: [f64; 3], label: u32, rem: f32) {
        let (u, v) = self.at(a, c);
        b.add(Shape::block(u, v, z0 + self.z, size, self.yaw), label, rem);
    }

    /// A glass box (a cabin with windows) standing on `z0` centred at local `(a, c)`: size (length, width,
    /// height); its top is opaque (see `simulate`).
    pub(crate) fn glass_block(
        &self,
        b: &mut SceneBuilder,
        [a, c]: [f64; 2],
        z0: f64,
        size: [f64; 3],
        label: u32,
        rem: f32,
    ) {
        let (u, v) = self.at(a, c);
        b.add_glass(Shape::block(u, v, z0 + self.z, size, self.yaw), label, rem);
    }

    /// An ellipsoid centred at local `(a, c)` and height `z` with radii along (heading, left, up).
    pub(crate) fn ellipsoid(
        &self,
        b: &mut SceneBuilder,
        [a, c]: [f64; 2],
        z: f64,
        radii: [f64; 3],
        label: u32,
        rem: f32,
    ) {
        let (u, v) = self.at(a, c);
        b.add(Shape::ellipsoid([u, v, z + self.z], radii, self.yaw), label, rem);
    }

    /// A vertical cylinder at local `(a, c)` from height `z0` to `z1`.
    pub(crate) fn cylinder(
        &self,
        b: &mut SceneBuilder,
        [a, c]: [f64; 2],
        radius: f64,
        [z0, z1]: [f64; 2],
        label: u32,
        rem: f32,
    ) {
        let (u, v) = self.at(a, c);
        b.add(Shape::Cylinder { center: [u, v], radius, z0: z0 + self.z, z1: z1 + self.z }, label, rem);
    }

    /// A wheel (flat ellipsoid in the heading plane) of radius `r` and half thickness `w` at local `(a, c)`.
    pub(crate) fn wheel(&self, b: &mut SceneBuilder, at: [f64; 2], r: f64, w: f64, label: u32, rem: f32) {
        self.ellipsoid(b, at, r, [r, w, r], label, rem);
    }
}
