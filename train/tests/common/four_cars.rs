//! A scene of four identical cars parked in a row (one class, same shape, same surroundings but for their
//! place) and a short training on it, read straight from the network's arg-max without post-processing:
//! shared by the instance-separation test and the `instance_ablation` example.

use autograd::Tensor;
use model::loss::ImpurityForm;
use model::InstanceCoordinates;
use train::config::TrainConfig;
use train::data::DatasetStats;
use train::kpconv::prepare::Prepared;
use train::kpconv::{build_sample, Sample};
use train::state::TrainState;
use train::step::train_step;

const CAR: u32 = 10;
const ROAD: u32 = 40;
const GRID: f32 = 0.3;

/// Points on the surface of an axis-aligned box (sides and top) every `GRID` metres.
fn box_surface(centre: [f32; 3], size: [f32; 3]) -> Vec<[f32; 3]> {
    let steps = |l: f32| (l / GRID).round() as usize;
    let (nx, ny, nz) = (steps(size[0]), steps(size[1]), steps(size[2]));
    let lo = [centre[0] - size[0] / 2.0, centre[1] - size[1] / 2.0, centre[2] - size[2] / 2.0];
    let at = |i: usize, n: usize, l: f32| i as f32 * l / n as f32;
    let mut pts = Vec::new();
    for i in 0..=nx {
        for j in 0..=ny {
            for k in 0..=nz {
                let on_side = i == 0 || i == nx || j == 0 || j == ny || k == nz;
                if on_side {
                    pts.push([lo[0] + at(i, nx, size[0]), lo[1] + at(j, ny, size[1]), lo[2] + at(k, nz, size[2])]);
                }
            }
        }
    }
    pts
}

/// A road patch with `cars` identical cars in a row along x, 1.5 m apart; car i has instance id i + 1.
fn scene(cars: usize) -> Prepared {
    let (mut points, mut labels) = (Vec::new(), Vec::new());
    let half = cars as f32 * 2.75 + 3.0;
    for i in 0..(2.0 * half / GRID) as usize {
        for j in 0..(8.0 / GRID) as usize {
            points.push([-half + i as f32 * GRID, -4.0 + j as f32 * GRID, -1.7]);
            labels.push(ROAD);
        }
    }
    for c in 0..cars {
        let x = (c as f32 - (cars - 1) as f32 / 2.0) * 5.5;
        for p in box_surface([x, 1.0, -0.9], [4.0, 1.8, 1.4]) {
            points.push(p);
            labels.push((c as u32 + 1) << 16 | CAR);
        }
    }
    Prepared { remission: vec![0.0; points.len()], points, labels }
}

/// For each car, the share of its points carrying its most frequent predicted (class car, id) and that id.
fn majority_ids(sample: &Sample, semantic: &[usize], instance: &[usize], cars: usize) -> Vec<(f64, usize)> {
    (1..=cars as u32)
        .map(|c| {
            let pts: Vec<usize> = (0..sample.len()).filter(|&i| sample.labels[i] == (c << 16 | CAR)).collect();
            let mut counts = std::collections::BTreeMap::new();
            for &i in &pts {
                if semantic[i] == 0 {
                    *counts.entry(instance[i]).or_insert(0usize) += 1;
                }
            }
            let (id, n) = counts.into_iter().max_by_key(|&(_, n)| n).unwrap_or((usize::MAX, 0));
            (n as f64 / pts.len() as f64, id)
        })
        .collect()
}

fn argmax_rows(t: &Tensor<f32>) -> Vec<usize> {
    let (_, k) = t.rows_cols();
    t.data().chunks(k).map(|r| (1..k).fold(0, |b, j| if r[j] > r[b] { j } else { b })).collect()
}

/// Trains the tiny network for 150 steps on the four-cars scene with the given head input and impurity
/// form; per car, the share of its points with its majority (car, id) and that id.
pub fn train_four_cars(coordinates: InstanceCoordinates, impurity: ImpurityForm) -> Vec<(f64, usize)> {
    let cars = 4;
    let mut cfg = TrainConfig::preset("tiny").unwrap();
    cfg.model.kpconv_mut().unwrap().first_dl = GRID as f64;
    cfg.model.kpconv_mut().unwrap().instance_coordinates = coordinates;
    cfg.loss.impurity_form = impurity;
    let steps = 150;
    cfg.optim.lr_decay_steps = steps;
    // This scene's own schedule: x0.1 over its 150 steps. With the tiny preset's x0.01 the rate is under
    // 0.03 for the second half of so short a run, and two of the four cars still shared an id at the end.
    cfg.optim.lr_decay = 0.1;
    let pyramid = cfg.kpconv().unwrap().pyramid_config(vec![24; cfg.kpconv().unwrap().resnet_blocks.len()]);
    let sample = build_sample(scene(cars), (0, 0), cfg.data.features, None, &pyramid).unwrap();
    let stats = DatasetStats {
        key: "four cars".into(),
        ..DatasetStats::uniform(pyramid.neighbor_limits.clone(), sample.len() as f64)
    };
    let mut state: TrainState = TrainState::new(&cfg).unwrap();
    for _ in 0..steps {
        train_step(&mut state, &sample, &cfg, &stats).unwrap();
    }
    // Batch statistics (one scan seen 150 times: its own statistics are what the running averages tend to).
    let out = {
        let _g = autograd::no_grad();
        state.model.forward(None, &sample.geometry, &sample.features, model::Mode::Train).unwrap()
    };
    let (semantic, instance) = (argmax_rows(out.sem_logits.value()), argmax_rows(out.inst_logits.value()));
    majority_ids(&sample, &semantic, &instance, cars)
}

pub fn distinct_ids(found: &[(f64, usize)]) -> usize {
    found.iter().map(|f| f.1).collect::<std::collections::BTreeSet<_>>().len()
}
