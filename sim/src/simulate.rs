//! Scanning a scene: one first-hit ray per beam and firing, range noise, dropouts and remission per material.

use super::scene::{Scene, Surface};
use super::sensor::SensorConfig;
use super::{generate_scene, SceneConfig, SceneRng};
use kitti::Scan;
use rand::{Rng, SeedableRng};

/// Simulates the scan of seed `seed`: its points and their labels (raw id, instance in the high 16 bits).
pub fn simulate_scan(seed: u64, cfg: &SceneConfig) -> (Scan, Vec<u32>) {
    let scene = generate_scene(seed, cfg);
    scan_scene(&scene, &cfg.sensor, seed)
}

/// Scans `scene` with `sensor`, noise drawn from `seed`. Points are in the sensor frame, ordered beam by beam
/// (top beam first), each beam in firing order, as in KITTI's files.
pub fn scan_scene(scene: &Scene, sensor: &SensorConfig, seed: u64) -> (Scan, Vec<u32>) {
    let mut rng = SceneRng::seed_from_u64(seed);
    rng.set_stream(1); // the scene used stream 0: noise does not change the scene
    let phase: f64 = rng.random();
    let n = sensor.beams * sensor.columns;
    let mut scan = Scan { xyz: Vec::with_capacity(n), remission: Vec::with_capacity(n) };
    let mut labels = Vec::with_capacity(n);
    let sigma = sensor.range_noise;
    for el in sensor.elevations() {
        for col in 0..sensor.columns {
            let d = sensor.direction(el, col, phase);
            if sensor.in_ego_shadow(d) {
                continue; // the recording car's own body
            }
            let Some(hit) = scene.cast(d) else { continue };
            let (label, base, normal, surface) = scene.surface(d, &hit);
            let (u_drop, u_rem, g1, g2): (f64, f64, f64, f64) =
                (rng.random(), rng.random(), rng.random(), rng.random());
            let u_depth: f64 = rng.random();
            let cos_inc = (normal[0] * d[0] + normal[1] * d[1] + normal[2] * d[2]).abs();
            if u_drop < drop_probability(hit.t / sensor.max_range, base, cos_inc, hit.prim.is_some(), surface, normal) {
                continue;
            }
            // Box-Muller, clipped at 3 sigma so that the range error stays bounded
            let gauss = (-2.0 * (1.0 - g1).ln()).sqrt() * (2.0 * std::f64::consts::PI * g2).cos();
            let mut r = (hit.t + sigma * gauss.clamp(-3.0, 3.0)).max(0.0);
            if surface == Surface::Foliage {
                r += foliage_depth(u_depth);
            } else if surface == Surface::Grass {
                r = (r - grass_depth(u_depth, cos_inc)).max(0.0);
            }
            scan.xyz.push([(r * d[0]) as f32, (r * d[1]) as f32, (r * d[2]) as f32]);
            scan.remission.push(remission(base, cos_inc, hit.t, surface, u_rem));
            labels.push(label);
        }
    }
    (scan, labels)
}

/// Range (metres) at which the remission reading has fallen to half of its near value.
pub(crate) const REMISSION_HALF_RANGE: f64 = 40.0;

/// The remission reading of a return from a material of remission `base` at `range` metres, `cos_inc` the
/// cosine of the incidence angle, from one uniform draw `u`.
///
/// Why (measured on the real sample scans, `docs/simulator.md`): real readings are nearly
/// independent of the incidence angle (real road, sidewalk and terrain read their material's value, where the
/// old `0.7 + 0.3 cos` made every grazing ground class 0.23-0.24); they spread about +-35% within a class;
/// they fall off with range (median 0.30 up to 30 m, 0.15 at 30-50 m) and read exactly 0 for 3-9% of the
/// near returns, a third at 30-50 m and three quarters beyond 50 m; glass (car windows) reads near 0.
fn remission(base: f32, cos_inc: f64, range: f64, surface: Surface, u: f64) -> f32 {
    let falloff = 1.0 / (1.0 + (range / REMISSION_HALF_RANGE).powi(4));
    let mut zero = 0.05 + 0.9 * (1.0 - falloff).powi(2);
    if surface == Surface::Glass {
        zero += 0.8 * (1.0 - zero);
    }
    if u < zero {
        return 0.0;
    }
    // the same draw, rescaled to [0, 1) again, spreads the reading
    let spread = 0.6 + 0.8 * (u - zero) / (1.0 - zero);
    (base as f64 * (0.9 + 0.1 * cos_inc) * falloff * spread).clamp(0.0, 0.99) as f32
}

/// Deepest a return goes into foliage (metres) past the crown's outer surface.
pub const MAX_FOLIAGE_DEPTH: f64 = 1.0;

/// How far into a crown a ray returns, from a uniform draw `u`: none for 40% of the rays (the outer leaves),
/// exponential with mean 0.3 m for the rest, at most [`MAX_FOLIAGE_DEPTH`].
fn foliage_depth(u: f64) -> f64 {
    if u < 0.4 {
        0.0
    } else {
        (-0.3 * ((u - 0.4) / 0.6).max(1e-12).ln()).min(MAX_FOLIAGE_DEPTH)
    }
}

/// Tallest grass (metres) a ray into terrain can return from.
pub(crate) const MAX_GRASS_HEIGHT: f64 = 0.1;
/// Farthest (metres, along the ray) a return from grass lies in front of the soil.
pub const MAX_GRASS_DEPTH: f64 = 1.5;

/// How much nearer than the soil a ray into terrain returns, from a uniform draw `u`: from a blade at a
/// height uniform in [0, [`MAX_GRASS_HEIGHT`]) above it, along a ray at incidence cosine `cos_inc` (at most
/// [`MAX_GRASS_DEPTH`] for grazing rays). Why: in 0.5 m cells at 5-15 m, the real
/// terrain's heights spread 3.4 cm, five times the real road's and sidewalk's 0.7-0.8 cm, where every
/// simulated ground class was as smooth as the others (0.23-0.26 cm): the network had no texture to tell
/// grass by.
fn grass_depth(u: f64, cos_inc: f64) -> f64 {
    (MAX_GRASS_HEIGHT * u / cos_inc.max(0.05)).min(MAX_GRASS_DEPTH)
}

/// Probability that a ray gives no return. `far` is the hit distance over the sensor's range, `base` the
/// material's remission, `cos_inc` the cosine of the incidence angle, `on_object` false for the ground plane.
///
/// Why each term: a small floor of random misses; dark surfaces far away return too little light
/// (quadratic in range); glass sides (car and bus windows) are mostly holes in real scans, their roofs are
/// not; and on objects, grazing rays and very dark materials (tyres, black paint) often give nothing. On
/// SemanticKITTI these halve the points per car at every distance against opaque boxes (`docs/simulator.md`).
fn drop_probability(far: f64, base: f32, cos_inc: f64, on_object: bool, surface: Surface, normal: [f64; 3]) -> f64 {
    let base = base as f64;
    let mut p = 0.004 + 0.35 * far * far * (1.0 - base).max(0.0);
    if on_object {
        if surface == Surface::Glass && normal[2].abs() < 0.5 {
            p += 0.6;
        }
        p += 0.25 * (1.0 - cos_inc / 0.3).max(0.0);
        p += 0.15 * (1.0 - base / 0.3).max(0.0);
    }
    p.min(1.0)
}
