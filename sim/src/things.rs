//! Things (objects with instance ids): cars, trucks, buses, other vehicles, bicycles, motorcycles, persons,
//! bicyclists and motorcyclists, each built from a few primitives with real-world sizes.
//!
//! Each builder samples the object's size, claims its footprint (returns false, adding nothing, when the spot is
//! taken) and adds its parts under one fresh instance label.

use super::builder::{Footprint, SceneBuilder};
use super::pose::Pose;
use super::SceneRng;
use rand::Rng;

/// Raw ids (static, moving) of the thing classes.
pub(crate) mod raw {
    /// car, moving-car.
    pub(crate) const CAR: (u16, u16) = (10, 252);
    /// truck, moving-truck.
    pub(crate) const TRUCK: (u16, u16) = (18, 258);
    /// bus, moving-bus.
    pub(crate) const BUS: (u16, u16) = (13, 257);
    /// other-vehicle, moving-other-vehicle.
    pub(crate) const OTHER_VEHICLE: (u16, u16) = (20, 259);
    /// bicycle (never moving without a rider).
    pub(crate) const BICYCLE: u16 = 11;
    /// motorcycle (never moving without a rider).
    pub(crate) const MOTORCYCLE: u16 = 15;
    /// person, moving-person.
    pub(crate) const PERSON: (u16, u16) = (30, 254);
    /// bicyclist, moving-bicyclist.
    pub(crate) const BICYCLIST: (u16, u16) = (31, 253);
    /// motorcyclist, moving-motorcyclist.
    pub(crate) const MOTORCYCLIST: (u16, u16) = (32, 255);
}

fn pick(ids: (u16, u16), moving: bool) -> u16 {
    if moving {
        ids.1
    } else {
        ids.0
    }
}

/// Claims a footprint of the given full length and width (plus a small margin) at `pose`.
fn claim(b: &mut SceneBuilder, pose: &Pose, len: f64, wid: f64) -> bool {
    b.claim(Footprint { u: pose.u, v: pose.v, half_len: len / 2.0 + 0.1, half_wid: wid / 2.0 + 0.1, yaw: pose.yaw })
}

/// A car (hatchback to van): body, cabin, wheels, number plates. Returns its length, or `None` when no room.
pub(crate) fn car(b: &mut SceneBuilder, rng: &mut SceneRng, pose: Pose, moving: bool) -> Option<f64> {
    let len = rng.random_range(3.6..4.9);
    let wid = rng.random_range(1.6..1.95);
    let hgt = rng.random_range(1.38..1.75);
    if !claim(b, &pose, len, wid) {
        return None;
    }
    let label = b.new_instance(pick(raw::CAR, moving));
    let paint = rng.random_range(0.03..0.42);
    let z_body = 0.22;
    let body_h = rng.random_range(0.42..0.52) * hgt;
    pose.block(b, [0.0, 0.0], z_body, [len, wid, body_h], label, paint);
    let cab_len = rng.random_range(0.45..0.62) * len;
    let cab_off = -rng.random_range(0.0..0.12) * len;
    let top = z_body + body_h;
    pose.glass_block(b, [cab_off, 0.0], top, [cab_len, wid - 0.14, hgt - top], label, paint);
    let r = rng.random_range(0.29..0.34);
    for a in [len / 2.0 - 0.8, -len / 2.0 + 0.75] {
        for c in [wid / 2.0 - 0.14, -wid / 2.0 + 0.14] {
            pose.wheel(b, [a, c], r, 0.11, label, 0.05);
        }
    }
    for a in [len / 2.0 + 0.01, -len / 2.0 - 0.01] {
        pose.block(b, [a, 0.0], z_body + 0.15, [0.03, 0.5, 0.12], label, 0.9);
    }
    Some(len)
}

/// A truck: cab and cargo box on three axles. Returns its length, or `None` when no room.
pub(crate) fn truck(b: &mut SceneBuilder, rng: &mut SceneRng, pose: Pose, moving: bool) -> Option<f64> {
    let cab = rng.random_range(1.8..2.4);
    let cargo = rng.random_range(4.0..8.5);
    let len = cab + 0.3 + cargo;
    let wid = rng.random_range(2.3..2.55);
    if !claim(b, &pose, len, wid) {
        return None;
    }
    let label = b.new_instance(pick(raw::TRUCK, moving));
    let front = len / 2.0;
    let cab_h = rng.random_range(2.7..3.3);
    pose.block(b, [front - cab / 2.0, 0.0], 0.6, [cab, wid, cab_h - 0.6], label, rng.random_range(0.15..0.5));
    let box_h = rng.random_range(3.0..3.9);
    let rem = rng.random_range(0.25..0.6);
    pose.block(b, [-len / 2.0 + cargo / 2.0, 0.0], 1.0, [cargo, wid, box_h - 1.0], label, rem);
    pose.block(b, [0.0, 0.0], 0.55, [len - 0.4, 1.0, 0.45], label, 0.1); // chassis
    let r = 0.5;
    for a in [front - 1.2, -len / 2.0 + 1.6, -len / 2.0 + 2.9] {
        for c in [wid / 2.0 - 0.3, -wid / 2.0 + 0.3] {
            pose.wheel(b, [a, c], r, 0.16, label, 0.05);
        }
    }
    Some(len)
}

/// A city bus. Returns its length, or `None` when no room.
pub(crate) fn bus(b: &mut SceneBuilder, rng: &mut SceneRng, pose: Pose, moving: bool) -> Option<f64> {
    let len = rng.random_range(10.0..13.0);
    let wid = rng.random_range(2.5..2.56);
    let hgt = rng.random_range(2.9..3.3);
    if !claim(b, &pose, len, wid) {
        return None;
    }
    let label = b.new_instance(pick(raw::BUS, moving));
    let paint = rng.random_range(0.2..0.5);
    pose.block(b, [0.0, 0.0], 0.35, [len, wid, 0.75], label, paint);
    pose.glass_block(b, [0.0, 0.0], 1.1, [len, wid, 0.95], label, 0.06); // windows band
    pose.block(b, [0.0, 0.0], 2.05, [len, wid, hgt - 2.05], label, paint);
    for a in [len / 2.0 - 2.5, -len / 2.0 + 3.0] {
        for c in [wid / 2.0 - 0.3, -wid / 2.0 + 0.3] {
            pose.wheel(b, [a, c], 0.5, 0.16, label, 0.05);
        }
    }
    Some(len)
}

/// An other-vehicle: a caravan or box trailer on one axle with a drawbar. Returns its length, or `None`.
pub(crate) fn other_vehicle(b: &mut SceneBuilder, rng: &mut SceneRng, pose: Pose, moving: bool) -> Option<f64> {
    let body = rng.random_range(3.0..6.0);
    let len = body + 1.2;
    let wid = rng.random_range(2.0..2.4);
    let hgt = rng.random_range(1.9..2.8);
    if !claim(b, &pose, len, wid) {
        return None;
    }
    let label = b.new_instance(pick(raw::OTHER_VEHICLE, moving));
    let rem = rng.random_range(0.3..0.7);
    pose.block(b, [-0.6, 0.0], 0.45, [body, wid, hgt - 0.45], label, rem);
    pose.block(b, [len / 2.0 - 0.6, 0.0], 0.35, [1.2, 0.12, 0.1], label, 0.1);
    for c in [wid / 2.0 - 0.25, -wid / 2.0 + 0.25] {
        pose.wheel(b, [-0.6, c], 0.33, 0.1, label, 0.05);
    }
    Some(len)
}

/// The parts of a two-wheeler at `pose`: wheels of radius `r`, `len` between wheel edges, a frame or body.
fn two_wheeler(b: &mut SceneBuilder, pose: &Pose, len: f64, r: f64, motor: bool, label: u32, rem: f32) {
    let axle = len / 2.0 - r;
    for a in [axle, -axle] {
        pose.wheel(b, [a, 0.0], r, if motor { 0.07 } else { 0.025 }, label, 0.06);
    }
    if motor {
        pose.block(b, [0.0, 0.0], r * 0.9, [axle * 1.6, 0.34, 0.5], label, rem);
        pose.block(b, [axle * 0.7, 0.0], r + 0.55, [0.08, 0.72, 0.06], label, 0.2);
    } else {
        pose.block(b, [0.0, 0.0], r + 0.1, [axle * 1.7, 0.04, 0.07], label, rem); // top tube / down tube
        pose.block(b, [-0.1, 0.0], r, [0.05, 0.04, 0.5], label, rem); // seat tube
        pose.block(b, [axle * 0.85, 0.0], r + 0.55, [0.05, 0.56, 0.04], label, rem);
        // handlebar
    }
}

/// A parked bicycle. Returns its length, or `None` when no room.
pub(crate) fn bicycle(b: &mut SceneBuilder, rng: &mut SceneRng, pose: Pose) -> Option<f64> {
    let len = rng.random_range(1.6..1.85);
    if !claim(b, &pose, len, 0.6) {
        return None;
    }
    let label = b.new_instance(raw::BICYCLE);
    two_wheeler(b, &pose, len, rng.random_range(0.31..0.35), false, label, rng.random_range(0.1..0.5));
    Some(len)
}

/// A parked motorcycle or scooter. Returns its length, or `None` when no room.
pub(crate) fn motorcycle(b: &mut SceneBuilder, rng: &mut SceneRng, pose: Pose) -> Option<f64> {
    let len = rng.random_range(1.8..2.2);
    if !claim(b, &pose, len, 0.8) {
        return None;
    }
    let label = b.new_instance(raw::MOTORCYCLE);
    two_wheeler(b, &pose, len, rng.random_range(0.27..0.32), true, label, rng.random_range(0.1..0.5));
    Some(len)
}

/// A human body of height `h`: standing (legs, torso, arms, head) or seated on a two-wheeler at `seat`.
fn body(b: &mut SceneBuilder, rng: &mut SceneRng, pose: &Pose, h: f64, seat: Option<f64>, label: u32) {
    let cloth = rng.random_range(0.08..0.5);
    let (hip, lean) = match seat {
        Some(z) => (z, 0.12 * h),
        None => (0.5 * h, 0.0),
    };
    match seat {
        None => {
            let stride = rng.random_range(-0.18..0.18);
            for (a, c) in [(stride, 0.1), (-stride, -0.1)] {
                pose.cylinder(b, [a, c], 0.075, [0.0, hip], label, cloth);
            }
        }
        Some(z) => {
            for c in [0.16, -0.16] {
                pose.cylinder(b, [0.2, c], 0.07, [(z - 0.55).max(0.1), z], label, cloth);
            }
        }
    }
    let torso = 0.3 * h;
    pose.ellipsoid(b, [lean * 0.5, 0.0], hip + torso / 2.0 + 0.03, [0.12, 0.2, torso / 2.0 + 0.05], label, cloth);
    for c in [0.24, -0.24] {
        pose.cylinder(b, [lean, c], 0.045, [hip - 0.05, hip + torso], label, cloth);
    }
    let head_z = hip + torso + 0.15;
    pose.ellipsoid(b, [lean, 0.0], head_z, [0.1, 0.09, 0.12], label, rng.random_range(0.15..0.45));
}

/// A standing or walking person. Returns its footprint length, or `None` when no room.
pub(crate) fn person(b: &mut SceneBuilder, rng: &mut SceneRng, pose: Pose, moving: bool) -> Option<f64> {
    if !claim(b, &pose, 0.5, 0.6) {
        return None;
    }
    let label = b.new_instance(pick(raw::PERSON, moving));
    let h = rng.random_range(1.5..1.95);
    body(b, rng, &pose, h, None, label);
    Some(0.5)
}

/// A person riding a bicycle (one instance). Returns its length, or `None` when no room.
pub(crate) fn bicyclist(b: &mut SceneBuilder, rng: &mut SceneRng, pose: Pose, moving: bool) -> Option<f64> {
    let len = rng.random_range(1.65..1.85);
    if !claim(b, &pose, len, 0.7) {
        return None;
    }
    let label = b.new_instance(pick(raw::BICYCLIST, moving));
    let r = rng.random_range(0.32..0.35);
    two_wheeler(b, &pose, len, r, false, label, rng.random_range(0.1..0.5));
    let h = rng.random_range(1.55..1.9);
    body(b, rng, &pose.offset(-0.15, 0.0), h * 0.85, Some(r + 0.55), label);
    Some(len)
}

/// A person riding a motorcycle (one instance). Returns its length, or `None` when no room.
pub(crate) fn motorcyclist(b: &mut SceneBuilder, rng: &mut SceneRng, pose: Pose, moving: bool) -> Option<f64> {
    let len = rng.random_range(1.9..2.2);
    if !claim(b, &pose, len, 0.85) {
        return None;
    }
    let label = b.new_instance(pick(raw::MOTORCYCLIST, moving));
    let r = rng.random_range(0.28..0.32);
    two_wheeler(b, &pose, len, r, true, label, rng.random_range(0.1..0.5));
    body(b, rng, &pose.offset(-0.2, 0.0), 1.55, Some(r + 0.5), label);
    Some(len)
}
