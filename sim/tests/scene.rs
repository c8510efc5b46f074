//! The simulator's geometry and labels: the index finds exactly what brute force finds, no returned point lies
//! behind a closer surface (nor, but for grass, in front of its own), thing points carry instance ids and stuff points none, one label per object.

use kitti::{is_thing, raw_to_train, unpack_label};
use sim::simulate::{MAX_FOLIAGE_DEPTH, MAX_GRASS_DEPTH};
use sim::{generate_scene, scan_scene, SceneConfig};
use std::collections::BTreeMap;

#[test]
fn index_finds_what_brute_force_finds() {
    let cfg = SceneConfig::default();
    let s = &cfg.sensor;
    for seed in [1u64, 2] {
        let scene = generate_scene(seed, &cfg);
        assert!(scene.prims.len() > 100, "a street has many parts: {}", scene.prims.len());
        let mut hits = 0;
        for el in s.elevations() {
            for col in (0..s.columns).step_by(5) {
                let d = s.direction(el, col, 0.37);
                let a = scene.cast(d);
                assert_eq!(a, scene.cast_brute(d), "seed {seed} elevation {el} column {col}");
                hits += a.is_some() as usize;
            }
        }
        assert!(hits > s.beams * s.columns / 5 / 2, "most rays hit something: {hits}");
    }
}

#[test]
fn no_point_lies_behind_a_closer_surface() {
    let cfg = SceneConfig::default();
    let seed = 11;
    let scene = generate_scene(seed, &cfg);
    let (scan, labels) = scan_scene(&scene, &cfg.sensor, seed);
    // range noise is clipped at 3 sigma; f32 storage adds well under a millimetre
    let tol = 3.0 * cfg.sensor.range_noise + 2e-3;
    let mut same_label = 0usize;
    for (p, &label) in scan.xyz.iter().zip(&labels) {
        let r = ((p[0] as f64).powi(2) + (p[1] as f64).powi(2) + (p[2] as f64).powi(2)).sqrt();
        let d = [p[0] as f64 / r, p[1] as f64 / r, p[2] as f64 / r];
        let hit = scene.cast_brute(d).unwrap_or_else(|| panic!("point {p:?} has no surface along its ray"));
        // foliage returns come from inside the crown, at most MAX_FOLIAGE_DEPTH past its surface
        let depth = if label & 0xFFFF == 70 { MAX_FOLIAGE_DEPTH } else { 0.0 };
        // grass returns come from blades above the soil, at most MAX_GRASS_DEPTH in front of it
        let grass = if label & 0xFFFF == 72 { MAX_GRASS_DEPTH } else { 0.0 };
        assert!(hit.t >= r - tol - depth, "point {p:?} at {r:.3} m lies behind a surface at {:.3} m", hit.t);
        assert!(hit.t <= r + tol + grass, "point {p:?} at {r:.3} m is in front of its first surface at {:.3} m", hit.t);
        same_label += (scene.surface(d, &hit).0 == label) as usize;
    }
    // the f32 direction may slip off an edge in a handful of grazing rays
    assert!(same_label as f64 >= 0.999 * labels.len() as f64, "{same_label} of {}", labels.len());
}

#[test]
fn things_carry_instances_and_stuff_does_not() {
    let cfg = SceneConfig::default();
    for seed in [3u64, 4, 5] {
        let scene = generate_scene(seed, &cfg);
        let (_, labels) = scan_scene(&scene, &cfg.sensor, seed);
        let (mut things, mut ignored) = (0, 0);
        for &l in &labels {
            let (raw, inst) = unpack_label(l);
            let train = raw_to_train(raw).unwrap_or_else(|| panic!("raw id {raw} not in the table"));
            if train == 0 {
                assert!(raw == 52 || raw == 99, "only street clutter is unevaluated, got raw {raw}");
                ignored += 1;
            }
            assert_eq!(is_thing(train), inst != 0, "label {l:#x}: raw {raw} instance {inst}");
            things += is_thing(train) as usize;
        }
        assert!(things > 1000, "seed {seed}: {things} thing points");
        assert!(ignored * 20 < labels.len(), "seed {seed}: {ignored} unevaluated points");
        // one label per object: the parts sharing a thing label lie within one vehicle's length
        let mut boxes: BTreeMap<u32, ([f64; 3], [f64; 3])> = BTreeMap::new();
        for p in &scene.prims {
            if p.label >> 16 == 0 {
                continue;
            }
            let b = p.shape.bounds();
            let e = boxes.entry(p.label).or_insert((b.min, b.max));
            for k in 0..3 {
                e.0[k] = e.0[k].min(b.min[k]);
                e.1[k] = e.1[k].max(b.max[k]);
            }
        }
        assert!(boxes.len() >= 5, "seed {seed}: several thing instances, got {}", boxes.len());
        for (label, (lo, hi)) in boxes {
            let extent = (hi[0] - lo[0]).hypot(hi[1] - lo[1]);
            assert!(extent < 14.0, "label {label:#x} spans {extent:.1} m: two objects share it");
        }
    }
}

#[test]
fn scenes_build_for_many_seeds() {
    // scene drawing has many random ranges computed from other draws: none may be empty for any seed
    let cfg = SceneConfig::default();
    for seed in 0..400u64 {
        let scene = generate_scene(seed.wrapping_mul(0x9E37_79B9_7F4A_7C15), &cfg);
        assert!(scene.prims.len() > 50, "seed {seed}: {} primitives", scene.prims.len());
        assert!(scene.prims.iter().all(|p| {
            let b = p.shape.bounds();
            (0..3).all(|k| b.min[k].is_finite() && b.max[k].is_finite() && b.min[k] <= b.max[k])
        }));
    }
}
