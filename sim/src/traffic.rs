//! Placing the things: parked rows in the parking strips, moving traffic in the lanes and the cross street,
//! riders at the road edge, pedestrians in groups, bicycle racks and parked motorcycles.
//!
//! The rare classes are put within 45 m of the sensor, where they are seen, and most scenes get one of each, so
//! that every class appears across a few scans.

use super::builder::SceneBuilder;
use super::pose::Pose;
use super::street::{Side, Street, EXTENT};
use super::things;
use super::SceneRng;
use rand::Rng;
use std::f64::consts::{FRAC_PI_2, PI};

/// Small heading noise (radians).
fn jitter(rng: &mut SceneRng, s: f64) -> f64 {
    rng.random_range(-s..s)
}

/// Adds all things to the scene.
pub(crate) fn build(b: &mut SceneBuilder, rng: &mut SceneRng, st: &Street) {
    for side in &st.sides {
        parked_row(b, rng, st, side);
    }
    lanes(b, rng, st);
    cross_traffic(b, rng, st);
    riders(b, rng, st);
    pedestrians(b, rng, st);
    two_wheelers(b, rng, st);
}

/// Cars (and a few other vehicles) parked one after another, some bumper to bumper.
fn parked_row(b: &mut SceneBuilder, rng: &mut SceneRng, st: &Street, side: &Side) {
    let (d, z) = match side.parking {
        Some((a, e)) => ((a + e) / 2.0, 0.0),
        None if rng.random_bool(0.55) => (st.edge() - 1.1, 0.0),
        None => return,
    };
    let yaw0 = if side.sign < 0.0 { 0.0 } else { PI };
    let mut u = -EXTENT + rng.random_range(0.0..8.0);
    while u < EXTENT - 5.0 {
        if rng.random_bool(0.3) {
            u += rng.random_range(5.0..20.0);
            continue;
        }
        let yaw = yaw0 + if rng.random_bool(0.15) { PI } else { 0.0 } + jitter(rng, 0.04);
        // `u` is where the next vehicle's rear may start; its centre assumes a typical half length
        let centre = u + 2.2;
        let pose = Pose::new(centre, st.v(side, d + jitter(rng, 0.15)), yaw).on(z);
        let placed = if st.in_cross(centre) {
            None
        } else {
            match rng.random_range(0..100) {
                0..=3 => things::truck(b, rng, pose, false),
                4..=8 => things::other_vehicle(b, rng, pose, false),
                9..=11 => things::motorcycle(b, rng, Pose::new(pose.u, pose.v, yaw + 1.2).on(z)),
                _ => things::car(b, rng, pose, false),
            }
        };
        u = match placed {
            Some(len) => centre + len / 2.0 + rng.random_range(0.4..2.5),
            None => u + 1.0,
        };
    }
}

/// Vehicles in every lane of the main street, mostly moving.
fn lanes(b: &mut SceneBuilder, rng: &mut SceneRng, st: &Street) {
    for side in &st.sides {
        for i in 0..st.lanes {
            let (d, yaw) = st.lane(side, i);
            for _ in 0..rng.random_range(0..3) {
                let u = rng.random_range(-60.0..60.0_f64);
                if u.abs() < 8.0 {
                    continue; // keep a driving distance around the ego vehicle
                }
                let pose = Pose::new(u, st.v(side, d + jitter(rng, 0.3)), yaw + jitter(rng, 0.03));
                let moving = rng.random_bool(0.85);
                vehicle(b, rng, pose, moving);
            }
        }
    }
    // the rare large vehicles, near enough to be seen
    let side = &st.sides[rng.random_range(0..2)];
    let (d, yaw) = st.lane(side, rng.random_range(0..st.lanes));
    for k in 0..3 {
        let p = [0.55, 0.45, 0.4][k];
        if !rng.random_bool(p) {
            continue;
        }
        for _ in 0..6 {
            let pose = Pose::new(rng.random_range(-40.0..40.0), st.v(side, d), yaw + jitter(rng, 0.03));
            let moving = rng.random_bool(0.7);
            let ok = match k {
                0 => things::truck(b, rng, pose, moving),
                1 => things::bus(b, rng, pose, moving),
                _ => things::other_vehicle(b, rng, pose, moving),
            };
            if ok.is_some() {
                break;
            }
        }
    }
}

/// One lane vehicle: mostly cars, some trucks, buses, other vehicles and motorcyclists.
fn vehicle(b: &mut SceneBuilder, rng: &mut SceneRng, pose: Pose, moving: bool) -> Option<f64> {
    match rng.random_range(0..100) {
        0..=5 => things::truck(b, rng, pose, moving),
        6..=10 => things::bus(b, rng, pose, moving),
        11..=13 => things::other_vehicle(b, rng, pose, moving),
        14..=18 => things::motorcyclist(b, rng, pose, moving),
        _ => things::car(b, rng, pose, moving),
    }
}

/// Traffic in the cross street: some waiting at the junction, some crossing.
fn cross_traffic(b: &mut SceneBuilder, rng: &mut SceneRng, st: &Street) {
    let Some(c) = st.cross else { return };
    for _ in 0..rng.random_range(0..5) {
        let dir = if rng.random_bool(0.5) { 1.0 } else { -1.0 };
        let lane = c.u - dir * c.half / 2.0;
        let v = st.centre + rng.random_range(-50.0..50.0);
        let pose = Pose::new(lane, v, dir * FRAC_PI_2 + jitter(rng, 0.04));
        let moving = rng.random_bool(0.6);
        vehicle(b, rng, pose, moving);
    }
}

/// Bicyclists at the road edge and a motorcyclist in a lane.
fn riders(b: &mut SceneBuilder, rng: &mut SceneRng, st: &Street) {
    let n = if rng.random_bool(0.7) { rng.random_range(1..3) } else { 0 };
    for _ in 0..n {
        let side = &st.sides[rng.random_range(0..2)];
        let (_, yaw) = st.lane(side, 0);
        for _ in 0..5 {
            let pose = Pose::new(rng.random_range(-40.0..40.0), st.v(side, st.edge() - 0.7), yaw + jitter(rng, 0.1));
            let moving = rng.random_bool(0.85);
            if things::bicyclist(b, rng, pose, moving).is_some() {
                break;
            }
        }
    }
    if rng.random_bool(0.5) {
        let side = &st.sides[rng.random_range(0..2)];
        let (d, yaw) = st.lane(side, rng.random_range(0..st.lanes));
        for _ in 0..5 {
            let pose =
                Pose::new(rng.random_range(-40.0..40.0), st.v(side, d + jitter(rng, 0.8)), yaw + jitter(rng, 0.1));
            let moving = rng.random_bool(0.8);
            if things::motorcyclist(b, rng, pose, moving).is_some() {
                break;
            }
        }
    }
}

/// Groups of one to four pedestrians on the walkways, a few crossing the road.
fn pedestrians(b: &mut SceneBuilder, rng: &mut SceneRng, st: &Street) {
    let groups = rng.random_range(1..5);
    for _ in 0..groups {
        let side = &st.sides[rng.random_range(0..2)];
        let (w0, w1) = side.walkway();
        let u = rng.random_range(-45.0..45.0);
        let d = super::uniform(rng, w0 + 0.4, w1 - 0.4);
        let heading = if rng.random_bool(0.5) { 0.0 } else { PI };
        let moving = rng.random_bool(0.6);
        let size = rng.random_range(1..5);
        for k in 0..size {
            let (a, c) = (k as f64 * rng.random_range(0.65..0.95), jitter(rng, 0.3));
            let pose = Pose::new(u + a, st.v(side, d) + c, heading + jitter(rng, 0.6)).on(side.walk_height());
            things::person(b, rng, pose, moving);
        }
    }
    if rng.random_bool(0.3) {
        let u = st.cross.map_or(rng.random_range(-30.0..30.0), |c| c.u - c.half - c.sidewalk - 2.0);
        let v = st.centre + rng.random_range(-st.edge()..st.edge());
        let pose = Pose::new(u, v, FRAC_PI_2 + jitter(rng, 0.3));
        things::person(b, rng, pose, true);
    }
}

/// Bicycle racks (bicycles side by side) and parked motorcycles on the walkways.
fn two_wheelers(b: &mut SceneBuilder, rng: &mut SceneRng, st: &Street) {
    if rng.random_bool(0.75) {
        let side = &st.sides[rng.random_range(0..2)];
        let (w0, w1) = side.walkway();
        let d = super::uniform(rng, w0 + 1.0, w1 - 0.9);
        let u0 = rng.random_range(-35.0..35.0);
        let gap = rng.random_range(0.85..1.0);
        let yaw = side.sign * FRAC_PI_2;
        for k in 0..rng.random_range(1..6) {
            let pose = Pose::new(u0 + k as f64 * gap, st.v(side, d), yaw + jitter(rng, 0.1)).on(side.walk_height());
            things::bicycle(b, rng, pose);
        }
    }
    if rng.random_bool(0.55) {
        let side = &st.sides[rng.random_range(0..2)];
        for _ in 0..rng.random_range(1..3) {
            let (w0, w1) = side.walkway();
            let d = super::uniform(rng, w0 + 1.1, w1 - 1.0);
            let pose =
                Pose::new(rng.random_range(-35.0..35.0), st.v(side, d), side.sign * FRAC_PI_2 + jitter(rng, 0.3));
            things::motorcycle(b, rng, pose.on(side.walk_height()));
        }
    }
}
