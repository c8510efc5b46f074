//! Stuff (instance 0): buildings, fences, vegetation blobs and hedges, trees (trunk + crown), poles and
//! traffic signs, plus raised ground slabs (sidewalks with curbs, lawns, islands).

use super::builder::{Footprint, SceneBuilder};
use super::shape::Shape;
use super::SceneRng;
use rand::Rng;

/// Raw ids of the stuff classes.
pub(crate) mod raw {
    /// road.
    pub(crate) const ROAD: u16 = 40;
    /// parking.
    pub(crate) const PARKING: u16 = 44;
    /// sidewalk.
    pub(crate) const SIDEWALK: u16 = 48;
    /// other-ground.
    pub(crate) const OTHER_GROUND: u16 = 49;
    /// building.
    pub(crate) const BUILDING: u16 = 50;
    /// fence.
    pub(crate) const FENCE: u16 = 51;
    /// vegetation.
    pub(crate) const VEGETATION: u16 = 70;
    /// trunk.
    pub(crate) const TRUNK: u16 = 71;
    /// terrain.
    pub(crate) const TERRAIN: u16 = 72;
    /// pole.
    pub(crate) const POLE: u16 = 80;
    /// traffic-sign.
    pub(crate) const TRAFFIC_SIGN: u16 = 81;
    /// other-structure (ignored in training and evaluation).
    pub(crate) const OTHER_STRUCTURE: u16 = 52;
    /// other-object (ignored in training and evaluation).
    pub(crate) const OTHER_OBJECT: u16 = 99;
}

fn free(b: &mut SceneBuilder, u: f64, v: f64, half_len: f64, half_wid: f64, yaw: f64) -> bool {
    b.claim(Footprint { u, v, half_len, half_wid, yaw })
}

/// A raised slab of ground (sidewalk, lawn, island) over the street-frame rectangle, `height` thick.
pub(crate) fn slab(b: &mut SceneBuilder, u: (f64, f64), v: (f64, f64), height: f64, raw: u16, rem: f32) {
    if u.1 - u.0 < 0.05 || v.1 - v.0 < 0.05 {
        return;
    }
    let size = [u.1 - u.0, v.1 - v.0, height];
    b.stuff(Shape::block((u.0 + u.1) / 2.0, (v.0 + v.1) / 2.0, 0.0, size, 0.0), raw, rem);
}

/// A building over the street-frame footprint, on ground level `z0`: a main block, sometimes a recessed upper
/// part or a side wing. Returns false when the footprint is taken.
pub(crate) fn building(b: &mut SceneBuilder, rng: &mut SceneRng, u: (f64, f64), v: (f64, f64), height: f64) -> bool {
    let (cu, cv) = ((u.0 + u.1) / 2.0, (v.0 + v.1) / 2.0);
    let (lu, lv) = (u.1 - u.0, v.1 - v.0);
    if !free(b, cu, cv, lu / 2.0, lv / 2.0, 0.0) {
        return false;
    }
    let rem = rng.random_range(0.35..0.6);
    b.stuff(Shape::block(cu, cv, 0.0, [lu, lv, height], 0.0), raw::BUILDING, rem);
    if rng.random_bool(0.35) && height > 7.0 {
        let top = rng.random_range(2.5..6.0);
        let shrink = rng.random_range(0.6..0.9);
        let size = [lu * shrink, lv * shrink, top];
        b.stuff(Shape::block(cu, cv, height, size, 0.0), raw::BUILDING, rem);
    }
    if rng.random_bool(0.3) {
        // a porch, bay or shop front towards the street
        let side = if cv > 0.0 { -1.0 } else { 1.0 };
        let w = rng.random_range(2.0..(lu * 0.5).max(2.5));
        let d = rng.random_range(0.8..2.0);
        let a = rng.random_range(u.0 + w / 2.0..(u.1 - w / 2.0).max(u.0 + w / 2.0 + 0.01));
        let edge = if side > 0.0 { v.1 } else { v.0 };
        let size = [w, d, rng.random_range(2.5..4.0)];
        b.stuff(Shape::block(a, edge + side * d / 2.0, 0.0, size, 0.0), raw::BUILDING, rem);
    }
    true
}

/// A low mound of rough ground (terrain) at (u, v): a flat ellipsoid sunk into the ground, so that scan rings
/// over fields wiggle as they do over real grass.
pub(crate) fn mound(b: &mut SceneBuilder, rng: &mut SceneRng, u: f64, v: f64, radius: f64) {
    let h = rng.random_range(0.08..0.35);
    let radii = [radius, radius * rng.random_range(0.5..1.0), h];
    let yaw = rng.random_range(0.0..std::f64::consts::PI);
    let rem = rng.random_range(0.3..0.42);
    b.stuff(Shape::ellipsoid([u, v, 0.0], radii, yaw), raw::TERRAIN, rem);
}

/// A straight fence from (u0, v0) to (u1, v1), `height` tall.
pub(crate) fn fence(b: &mut SceneBuilder, rng: &mut SceneRng, from: (f64, f64), to: (f64, f64), height: f64) {
    let (du, dv) = (to.0 - from.0, to.1 - from.1);
    let len = du.hypot(dv);
    if len < 0.5 {
        return;
    }
    let yaw = dv.atan2(du);
    let (cu, cv) = ((from.0 + to.0) / 2.0, (from.1 + to.1) / 2.0);
    if !free(b, cu, cv, len / 2.0, 0.1, yaw) {
        return;
    }
    let thick = rng.random_range(0.04..0.12);
    let rem = rng.random_range(0.2..0.4);
    b.stuff(Shape::block(cu, cv, 0.0, [len, thick, height], yaw), raw::FENCE, rem);
}

/// An irregular vegetation blob (bush): a cluster of overlapping ellipsoids around (u, v) of about `size` m.
pub(crate) fn bush(b: &mut SceneBuilder, rng: &mut SceneRng, u: f64, v: f64, size: f64) -> bool {
    if !free(b, u, v, size * 0.6, size * 0.6, 0.0) {
        return false;
    }
    let rem = rng.random_range(0.28..0.45);
    let n = rng.random_range(3..7);
    for _ in 0..n {
        let r = size * rng.random_range(0.25..0.5);
        let (ou, ov) = (rng.random_range(-0.35..0.35) * size, rng.random_range(-0.35..0.35) * size);
        let rz = r * rng.random_range(0.6..1.1);
        let z = rz * rng.random_range(0.3..0.9);
        let yaw = rng.random_range(0.0..std::f64::consts::PI);
        b.stuff(
            Shape::ellipsoid([u + ou, v + ov, z], [r, r * rng.random_range(0.6..1.0), rz], yaw),
            raw::VEGETATION,
            rem,
        );
    }
    true
}

/// A hedge along u from `u0` to `u1` at `v`: a row of overlapping blobs, `height` tall.
pub(crate) fn hedge(b: &mut SceneBuilder, rng: &mut SceneRng, u: (f64, f64), v: f64, height: f64) {
    let len = u.1 - u.0;
    if len < 1.0 || !free(b, (u.0 + u.1) / 2.0, v, len / 2.0, 0.6, 0.0) {
        return;
    }
    let rem = rng.random_range(0.28..0.45);
    let n = (len / 0.9).ceil() as usize;
    for i in 0..n {
        let cu = u.0 + (i as f64 + 0.5) * len / n as f64;
        let r = rng.random_range(0.55..0.8);
        let rz = height / 2.0 * rng.random_range(0.85..1.1);
        b.stuff(
            Shape::ellipsoid([cu, v + rng.random_range(-0.1..0.1), rz * 0.9], [r, 0.6, rz], 0.0),
            raw::VEGETATION,
            rem,
        );
    }
}

/// A tree at (u, v): trunk up into a crown of 2-4 ellipsoids. Returns false when the spot is taken.
pub(crate) fn tree(b: &mut SceneBuilder, rng: &mut SceneRng, u: f64, v: f64) -> bool {
    let trunk_r = rng.random_range(0.1..0.3);
    if !free(b, u, v, trunk_r + 0.4, trunk_r + 0.4, 0.0) {
        return false;
    }
    let crown_r = rng.random_range(1.2..3.2);
    let base = rng.random_range(1.8..3.5);
    let centre = base + crown_r * 0.9;
    b.stuff(
        Shape::Cylinder { center: [u, v], radius: trunk_r, z0: 0.0, z1: centre },
        raw::TRUNK,
        rng.random_range(0.25..0.38),
    );
    let rem = rng.random_range(0.28..0.45);
    for _ in 0..rng.random_range(2..5) {
        let r = crown_r * rng.random_range(0.6..1.0);
        let (ou, ov) = (rng.random_range(-0.4..0.4) * crown_r, rng.random_range(-0.4..0.4) * crown_r);
        let z = centre + rng.random_range(-0.2..0.4) * crown_r;
        b.stuff(
            Shape::ellipsoid(
                [u + ou, v + ov, z],
                [r, r * rng.random_range(0.75..1.0), r * 0.9],
                rng.random_range(0.0..3.0),
            ),
            raw::VEGETATION,
            rem,
        );
    }
    true
}

/// A street lamp at (u, v): a pole with an arm towards the road (`toward` = +1 or -1 in v).
pub(crate) fn pole(b: &mut SceneBuilder, rng: &mut SceneRng, u: f64, v: f64, toward: f64) -> bool {
    let r = rng.random_range(0.07..0.15);
    if !free(b, u, v, r + 0.3, r + 0.3, 0.0) {
        return false;
    }
    let h = rng.random_range(4.5..9.0);
    let rem = rng.random_range(0.15..0.3);
    let pole = Shape::Cylinder { center: [u, v], radius: r, z0: 0.0, z1: h };
    b.stuff(pole, raw::POLE, rem);
    if rng.random_bool(0.7) {
        let arm = rng.random_range(0.8..2.0);
        let size = [0.12, arm, 0.12];
        b.stuff(Shape::block(u, v + toward * arm / 2.0, h - 0.3, size, 0.0), raw::POLE, rem);
    }
    true
}

/// Street clutter that SemanticKITTI leaves unevaluated: a bin, bench or utility box (other-object) or a low
/// wall or shelter (other-structure), standing on `z0` at (u, v), long side along u.
pub(crate) fn clutter(b: &mut SceneBuilder, rng: &mut SceneRng, u: f64, v: f64, z0: f64) -> bool {
    let (size, id) = match rng.random_range(0..4) {
        0 => ([0.6, 0.6, 1.0], raw::OTHER_OBJECT), // bin
        1 => ([1.8, 0.6, 0.9], raw::OTHER_OBJECT), // bench
        2 => ([1.0, 0.5, 1.3], raw::OTHER_OBJECT), // utility box
        _ => ([rng.random_range(3.0..8.0), 0.3, rng.random_range(0.6..2.5)], raw::OTHER_STRUCTURE),
    };
    if !free(b, u, v, size[0] / 2.0 + 0.1, size[1] / 2.0 + 0.1, 0.0) {
        return false;
    }
    let rem = rng.random_range(0.15..0.5);
    b.stuff(Shape::block(u, v, z0, size, 0.0), id, rem);
    true
}

/// A traffic sign at (u, v): a thin pole with one or two plates facing along the road.
pub(crate) fn sign(b: &mut SceneBuilder, rng: &mut SceneRng, u: f64, v: f64) -> bool {
    if !free(b, u, v, 0.45, 0.45, 0.0) {
        return false;
    }
    let h = rng.random_range(2.0..2.8);
    b.stuff(
        Shape::Cylinder { center: [u, v], radius: rng.random_range(0.035..0.06), z0: 0.0, z1: h },
        raw::POLE,
        rng.random_range(0.15..0.3),
    );
    let plates = if rng.random_bool(0.3) { 2 } else { 1 };
    let mut top = h + 0.05;
    for _ in 0..plates {
        let w = rng.random_range(0.6..0.9);
        let hh = if rng.random_bool(0.5) { w } else { rng.random_range(0.35..0.6) };
        let size = [0.05, w, hh];
        b.stuff(Shape::block(u + 0.06, v, top - hh, size, 0.0), raw::TRAFFIC_SIGN, rng.random_range(0.3..0.8));
        top -= hh + 0.05;
    }
    true
}
