//! Assembling a scene in the street frame: labelled primitives, per-class instance numbering and
//! collision-free footprints; then turned into the sensor frame.

use super::ground::GroundMap;
use super::scene::{Primitive, Scene, Surface};
use super::shape::Shape;
use kitti::{pack_label, raw_to_train};

/// A rectangle on the ground (street frame) that an object occupies.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct Footprint {
    /// Centre u.
    pub(crate) u: f64,
    /// Centre v.
    pub(crate) v: f64,
    /// Half length along the heading.
    pub(crate) half_len: f64,
    /// Half width across the heading.
    pub(crate) half_wid: f64,
    /// Heading (radians, street frame).
    pub(crate) yaw: f64,
}

impl Footprint {
    /// Corner points.
    fn corners(&self) -> [[f64; 2]; 4] {
        let (s, c) = self.yaw.sin_cos();
        let (l, w) = (self.half_len, self.half_wid);
        [(l, w), (l, -w), (-l, -w), (-l, w)].map(|(a, b)| [self.u + c * a - s * b, self.v + s * a + c * b])
    }

    /// True when the two rectangles overlap (separating-axis test).
    pub(crate) fn overlaps(&self, other: &Footprint) -> bool {
        let dist2 = (self.u - other.u).powi(2) + (self.v - other.v).powi(2);
        let r = self.half_len.hypot(self.half_wid) + other.half_len.hypot(other.half_wid);
        if dist2 > r * r {
            return false;
        }
        let (ca, cb) = (self.corners(), other.corners());
        for yaw in [self.yaw, other.yaw] {
            let (s, c) = yaw.sin_cos();
            for axis in [[c, s], [-s, c]] {
                let proj = |pts: &[[f64; 2]; 4]| {
                    pts.iter()
                        .map(|p| p[0] * axis[0] + p[1] * axis[1])
                        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), x| (lo.min(x), hi.max(x)))
                };
                let (a0, a1) = proj(&ca);
                let (b0, b1) = proj(&cb);
                if a1 < b0 || b1 < a0 {
                    return false;
                }
            }
        }
        true
    }
}

/// A scene under construction, in the street frame (u along the main road, v to its left, sensor at u = v = 0).
#[derive(Clone, Debug)]
pub(crate) struct SceneBuilder {
    prims: Vec<Primitive>,
    footprints: Vec<Footprint>,
    /// Next instance number per training class. SemanticKITTI only needs numbers unique per raw id; counting
    /// per training class also keeps a parked car (10) and a moving car (252) from sharing a number.
    next_instance: Vec<(u8, u16)>,
}

impl Default for SceneBuilder {
    fn default() -> Self {
        Self::new()
    }
}

impl SceneBuilder {
    /// An empty scene whose only occupied footprint is the ego vehicle around the sensor, with room around it
    /// (nothing closer than about a metre to its sides, or than 2 m to its bumpers).
    pub(crate) fn new() -> SceneBuilder {
        SceneBuilder {
            prims: Vec::new(),
            footprints: vec![Footprint { u: -0.5, v: 0.0, half_len: 4.5, half_wid: 2.0, yaw: 0.0 }],
            next_instance: Vec::new(),
        }
    }

    /// A fresh label for a new object of class `raw` (instance numbers start at 1 per training class).
    pub(crate) fn new_instance(&mut self, raw: u16) -> u32 {
        let class = raw_to_train(raw).unwrap_or(0);
        let slot = match self.next_instance.iter_mut().find(|(c, _)| *c == class) {
            Some((_, n)) => n,
            None => {
                self.next_instance.push((class, 1));
                &mut self.next_instance.last_mut().unwrap().1
            }
        };
        let id = *slot;
        *slot = slot.saturating_add(1);
        pack_label(raw, id)
    }

    /// Adds a solid with a full label (raw id and instance); how it returns light follows its class
    /// ([`Surface::of_raw`]).
    pub(crate) fn add(&mut self, shape: Shape, label: u32, remission: f32) {
        let surface = Surface::of_raw((label & 0xFFFF) as u16);
        self.prims.push(Primitive { shape, label, remission, surface });
    }

    /// Adds a window: glass with a full label.
    pub(crate) fn add_glass(&mut self, shape: Shape, label: u32, remission: f32) {
        self.prims.push(Primitive { shape, label, remission, surface: Surface::Glass });
    }

    /// Adds a stuff solid (instance 0).
    pub(crate) fn stuff(&mut self, shape: Shape, raw: u16, remission: f32) {
        self.add(shape, raw as u32, remission);
    }

    /// Occupies `fp` when it overlaps nothing placed so far; returns whether it did.
    pub(crate) fn claim(&mut self, fp: Footprint) -> bool {
        if self.footprints.iter().any(|o| o.overlaps(&fp)) {
            return false;
        }
        self.footprints.push(fp);
        true
    }

    /// The scene in the sensor frame: everything rotated by the street's yaw about the sensor.
    pub(crate) fn finish(self, mut ground: GroundMap, street_yaw: f64, sensor_height: f64, max_range: f64) -> Scene {
        let (sin, cos) = street_yaw.sin_cos();
        ground.cos = cos;
        ground.sin = sin;
        let prims = self.prims.into_iter().map(|p| Primitive { shape: p.shape.rotated(cos, sin), ..p }).collect();
        Scene::new(prims, ground, sensor_height, max_range)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn footprints_overlap_exactly_when_they_touch() {
        let a = Footprint { u: 0.0, v: 0.0, half_len: 2.0, half_wid: 1.0, yaw: 0.0 };
        let mut b = Footprint { u: 4.5, ..a };
        assert!(!a.overlaps(&b));
        b.u = 3.5;
        assert!(a.overlaps(&b));
        // rotated 90 degrees at (0, 2.5): its half length now spans v from 0.5 to 4.5
        let c = Footprint { u: 0.0, v: 2.5, yaw: std::f64::consts::FRAC_PI_2, ..a };
        assert!(a.overlaps(&c));
        let d = Footprint { v: 3.5, ..c };
        assert!(!a.overlaps(&d));
    }

    #[test]
    fn instances_are_numbered_per_class() {
        let mut b = SceneBuilder::new();
        assert_eq!(b.new_instance(10), pack_label(10, 1));
        assert_eq!(b.new_instance(30), pack_label(30, 1));
        assert_eq!(b.new_instance(10), pack_label(10, 2));
        assert_eq!(b.new_instance(252), pack_label(252, 3), "moving cars count with cars");
    }
}
