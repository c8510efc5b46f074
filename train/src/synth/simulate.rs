//! Scanning a scene: one first-hit ray per beam and firing, range noise, dropouts and remission per material.

use super::scene::Scene;
use super::sensor::SensorConfig;
use super::{generate_scene, SceneConfig, SceneRng};
use eval::kitti::Scan;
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
            let Some(hit) = scene.cast(d) else { continue };
            let (label, base, normal) = scene.surface(d, &hit);
            let (u_drop, u_rem, g1, g2): (f64, f64, f64, f64) =
                (rng.random(), rng.random(), rng.random(), rng.random());
            // dark surfaces far away often give no return
            let far = hit.t / sensor.max_range;
            let p_drop = 0.004 + 0.35 * far * far * (1.0 - base as f64).max(0.0);
            if u_drop < p_drop {
                continue;
            }
            // Box-Muller, clipped at 3 sigma so that the range error stays bounded
            let gauss = (-2.0 * (1.0 - g1).ln()).sqrt() * (2.0 * std::f64::consts::PI * g2).cos();
            let r = (hit.t + sigma * gauss.clamp(-3.0, 3.0)).max(0.0);
            let cos_inc = (normal[0] * d[0] + normal[1] * d[1] + normal[2] * d[2]).abs();
            let rem = base as f64 * (0.7 + 0.3 * cos_inc) * (0.85 + 0.3 * u_rem);
            scan.xyz.push([(r * d[0]) as f32, (r * d[1]) as f32, (r * d[2]) as f32]);
            scan.remission.push(rem.clamp(0.0, 0.99) as f32);
            labels.push(label);
        }
    }
    (scan, labels)
}
