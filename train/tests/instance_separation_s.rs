//! PanosterS's instance branch on its own: a short training on a small range image of four identical cars
//! parked on a circle around the sensor, each turned to face it alike, gives each car its own predicted
//! instance id, read straight from the panoptic fusion, without post-processing. The scene is ray-cast
//! through the pixel centres of the training image and the cars stand a whole number of columns apart on a
//! round road patch, so the four cars are the same pixels shifted along the image: only the x, y input
//! channels (and the image's edges) tell them apart.
//!
//! What it guards: the instance losses train the head to separate the cars. With impurity and fragmentation
//! weighted 0 the same run fails (three of the four cars share one id, each car's majority id covers 27-66%
//! of its pixels); without the head's coordinates it still passes, since the x, y input channels already
//! differ between the cars. About 13 CPU-seconds in release.

use model::loss::ImpurityForm;
use model::{InstanceCoordinates, PanosterS};
use train::config::TrainConfig;
use train::data::{DatasetStats, RawScan};
use train::range::predict::predict_pixels;
use train::range::projection::Projection;
use train::range::sample::{projection, range_sample, RangeSample};
use train::state::TrainState;
use train::step::train_step;

const CAR: u32 = 10;
const ROAD: u32 = 40;
/// Height of the road below the sensor, metres (the HDL-64E on the KITTI car).
const GROUND: f64 = -1.73;
/// Cars: 1.8 m across the line of sight, 4 m along the circle, 1.4 m high, centred 7 m from the sensor.
const CAR_SIZE: [f64; 3] = [1.8, 4.0, 1.4];
const CAR_RANGE: f64 = 7.0;
/// Columns between two cars' centres: 45 degrees at 256 columns, 1.7 m between bumpers.
const CAR_COLUMNS: usize = 32;

/// The distance along the unit ray `d` from the origin to the axis-aligned box `[lo, hi]`, if it is hit.
fn hit_box(d: [f64; 3], lo: [f64; 3], hi: [f64; 3]) -> Option<f64> {
    let (mut near, mut far) = (0.0f64, f64::INFINITY);
    for a in 0..3 {
        if d[a].abs() < 1e-12 {
            if lo[a] > 0.0 || hi[a] < 0.0 {
                return None;
            }
            continue;
        }
        let (t0, t1) = (lo[a] / d[a], hi[a] / d[a]);
        near = near.max(t0.min(t1));
        far = far.min(t0.max(t1));
    }
    (near <= far && near > 0.0).then_some(near)
}

/// One point per pixel centre of `proj` that sees the road (within 30 m) or a car; car i has instance id i + 1
/// and stands at the yaw of column `(2 i + 1) CAR_COLUMNS / 2` from the left edge of the left half.
fn scene(cars: usize, proj: &Projection) -> RawScan {
    let yaw_of = |columns: f64| std::f64::consts::PI * columns / (proj.width as f64 / 2.0);
    let car_yaw: Vec<f64> = (0..cars).map(|c| yaw_of((c as f64 + 0.5) * CAR_COLUMNS as f64)).collect();
    let lo = [CAR_RANGE - CAR_SIZE[0] / 2.0, -CAR_SIZE[1] / 2.0, GROUND];
    let hi = [CAR_RANGE + CAR_SIZE[0] / 2.0, CAR_SIZE[1] / 2.0, GROUND + CAR_SIZE[2]];
    let (mut xyz, mut labels) = (Vec::new(), Vec::new());
    let (up, down) = (proj.fov_up_deg.to_radians(), proj.fov_down_deg.to_radians());
    for v in 0..proj.height {
        let pitch = up - (v as f64 + 0.5) / proj.height as f64 * (up - down);
        for u in 0..proj.width {
            let yaw = std::f64::consts::PI * (1.0 - 2.0 * (u as f64 + 0.5) / proj.width as f64);
            let d = [pitch.cos() * yaw.cos(), pitch.cos() * yaw.sin(), pitch.sin()];
            let mut best = (d[2] < 0.0).then(|| (GROUND / d[2], ROAD)).filter(|&(t, _)| t < 30.0);
            for (c, &phi) in car_yaw.iter().enumerate() {
                // The ray in the car's frame (turned by -phi about z), where the car is an axis-aligned box.
                let (s, co) = phi.sin_cos();
                let dc = [co * d[0] + s * d[1], -s * d[0] + co * d[1], d[2]];
                if let Some(t) = hit_box(dc, lo, hi) {
                    if best.is_none_or(|(b, _)| t < b) {
                        best = Some((t, (c as u32 + 1) << 16 | CAR));
                    }
                }
            }
            if let Some((t, label)) = best {
                xyz.push(d.map(|x| (x * t) as f32));
                labels.push(label);
            }
        }
    }
    RawScan { remission: vec![0.3; xyz.len()], xyz, labels }
}

/// For each car, the share of its pixels carrying its most frequent predicted (class car, id) and that id.
fn majority_ids(sample: &RangeSample, semantic: &[u32], instance: &[u32], cars: usize) -> Vec<(f64, u32)> {
    (1..=cars as u32)
        .map(|c| {
            let pixels: Vec<usize> = (0..sample.valid.len()).filter(|&i| sample.labels[i] == (c << 16 | CAR)).collect();
            let mut counts = std::collections::BTreeMap::new();
            for &i in &pixels {
                let p = sample.valid[i] as usize;
                if semantic[p] == 1 {
                    *counts.entry(instance[p]).or_insert(0usize) += 1;
                }
            }
            let (id, n) = counts.into_iter().max_by_key(|&(_, n)| n).unwrap_or((u32::MAX, 0));
            (n as f64 / pixels.len().max(1) as f64, id)
        })
        .collect()
}

/// The head input and instance losses of a run.
#[derive(Clone, Copy, Debug)]
struct Setting {
    coordinates: InstanceCoordinates,
    octaves: usize,
    impurity: ImpurityForm,
    fragmentation: f64,
}

/// Trains a small PanosterS for `steps` steps on the four-cars image with the given setting; per car, the
/// share of its pixels with its majority (car, id) and that id.
fn train_four_cars(setting: Setting, steps: u64) -> Vec<(f64, u32)> {
    let cars = 4;
    let mut cfg = TrainConfig::preset("tiny-s").unwrap();
    let s = cfg.model.salsanext_mut().unwrap();
    (s.height, s.width) = (16, 256);
    cfg.model.salsanext_mut().unwrap().instance_coordinates = setting.coordinates;
    cfg.model.salsanext_mut().unwrap().instance_coordinate_octaves = setting.octaves;
    cfg.loss.impurity_form = setting.impurity;
    cfg.loss.fragmentation = setting.fragmentation;
    cfg.optim.lr_decay_steps = steps;
    let raw = scene(cars, &projection(cfg.salsanext().unwrap()));
    let sample = range_sample(&raw, &cfg, None, (0, 0)).unwrap();
    let car_pixels = sample.labels.iter().filter(|&&l| l & 0xFFFF == CAR).count();
    assert!(car_pixels > 300 && sample.valid.len() > 2000, "{car_pixels} car pixels of {}", sample.valid.len());
    let stats = DatasetStats { key: "four cars".into(), ..DatasetStats::uniform(Vec::new(), 1.0) };
    let mut state = TrainState::<PanosterS<f32>>::new(&cfg).unwrap();
    for _ in 0..steps {
        train_step(&mut state, &sample, &cfg, &stats).unwrap();
    }
    let px = predict_pixels(&state.model, &sample).unwrap();
    majority_ids(&sample, &px.semantic, &px.instance, cars)
}

fn distinct_ids(found: &[(f64, u32)]) -> usize {
    found.iter().map(|f| f.1).collect::<std::collections::BTreeSet<_>>().len()
}

#[test]
fn a_short_training_gives_alike_cars_distinct_ids() {
    let setting = Setting {
        coordinates: InstanceCoordinates::Absolute,
        octaves: 3,
        impurity: ImpurityForm::Log,
        fragmentation: 0.5,
    };
    let found = train_four_cars(setting, 150);
    eprintln!("per car (share of its pixels with its majority id, id): {found:?}");
    for (c, &(share, _)) in found.iter().enumerate() {
        assert!(share >= 0.8, "car {c}: only {share:.2} of its pixels share one predicted car id ({found:?})");
    }
    assert_eq!(distinct_ids(&found), found.len(), "the cars share predicted ids: {found:?}");
}
