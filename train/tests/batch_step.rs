//! Batches of scans and the data-parallel step: a batch of one is the plain one-scan step bit for bit, a
//! batch of two is the mean of two one-scan gradients, R ranks (threads here, MPI in
//! `scripts/mpi-check.sh`) with one scan each give one process's `batch_scans = R` weights bit for bit,
//! and a rank that meets a NaN stops every rank before any weight moves.

use autograd::{Tape, Tensor};
use kitti::TempDir;
use model::Network;
use train::batch::{batch_step, scan_gradient, ScanGradient};
use train::config::TrainConfig;
use train::data::{labeled_scans, DatasetStats};
use train::distributed::local::LocalRanks;
use train::distributed::{sample_index, GradSync, SingleProcess};
use train::error::StepError;
use train::kpconv::network::targets;
use train::kpconv::stats::kpconv_stats;
use train::kpconv::{train_sample, Sample};
use train::optim::clip_grad_values;
use train::state::TrainState;

struct Setup {
    _root: TempDir,
    cfg: TrainConfig,
    stats: DatasetStats,
    scans: Vec<kitti::ScanRef>,
}

fn setup(name: &str) -> Setup {
    let root = TempDir::new(&format!("batch-{name}")).unwrap();
    let synth = sim::SynthConfig {
        seed: 5,
        sequences: vec![sim::SequenceSpec { sequence: 0, scans: 3 }],
        scene: Default::default(),
    };
    sim::generate_dataset(&synth, &root, false).unwrap();
    let mut cfg = TrainConfig::preset("tiny").unwrap();
    cfg.model.kpconv_mut().unwrap().first_dl = 0.4;
    cfg.data.crop_radius = 20.0;
    cfg.data.max_points = 3000;
    let (scans, _) = labeled_scans(&root, "00").unwrap();
    let stats = kpconv_stats(&root, &scans, &cfg, false).unwrap();
    Setup { _root: root, cfg, stats, scans }
}

impl Setup {
    fn sample(&self, index: u64) -> Sample {
        let pyr = self.cfg.kpconv().unwrap().pyramid_config(self.stats.neighbor_limits.clone());
        train_sample(&self.scans, &self.cfg, &pyr, index).unwrap()
    }
}

/// Every tensor of a checkpoint by name, as bits.
type Bits = Vec<(String, Vec<u32>)>;

/// Every tensor of the state's checkpoint (weights, batch-norm statistics, optimiser state) as bits.
fn bits(state: &TrainState, s: &Setup) -> Bits {
    let c = state.to_checkpoint(&s.cfg, &s.stats, None).unwrap();
    c.tensors.into_iter().map(|(k, t)| (k, t.data().iter().map(|v| v.to_bits()).collect())).collect()
}

/// The one-scan step written out from the model, loss and optimiser APIs (the step as it was before
/// batches): forward, loss, backward, clip, optimiser, running statistics.
fn reference_step(state: &mut TrainState, sample: &Sample, cfg: &TrainConfig, stats: &DatasetStats) {
    let t = targets(sample, cfg, stats).unwrap();
    let tape = Tape::<f32>::new();
    let out = state.model.forward(Some(&tape), &sample.geometry, &sample.features, model::Mode::Train).unwrap();
    let terms = model::loss::panoster_loss(&out.sem_logits, &out.inst_logits, &t, &cfg.loss).unwrap();
    let grads = tape.backward(&terms.total).unwrap();
    let g: Vec<Tensor<f32>> = out.params.gradients(state.model.params(), &grads).into_iter().map(|(_, g)| g).collect();
    apply(state, g, out.buffer_updates, cfg);
}

fn apply(
    state: &mut TrainState,
    mut g: Vec<Tensor<f32>>,
    buffers: Vec<(model::ParamId, Tensor<f32>)>,
    cfg: &TrainConfig,
) {
    clip_grad_values(&mut g, cfg.optim.grad_clip as f32);
    let (ids, mut values): (Vec<_>, Vec<_>) = state.trainable_values().into_iter().unzip();
    state.optimizer.step(cfg.lr_at(state.step), &mut values, &g).unwrap();
    for (id, v) in ids.into_iter().zip(values) {
        state.model.params_mut().set(id, v).unwrap();
    }
    state.model.apply_buffer_updates(buffers).unwrap();
    state.step += 1;
}

fn mean2(a: &Tensor<f32>, b: &Tensor<f32>) -> Tensor<f32> {
    let v = a.data().iter().zip(b.data()).map(|(x, y)| (x + y) / 2.0).collect();
    Tensor::new(v, a.shape()).unwrap()
}

#[test]
fn a_batch_of_one_is_the_one_scan_step_bit_for_bit() {
    let s = setup("one");
    let (mut a, mut b) = (TrainState::new(&s.cfg).unwrap(), TrainState::new(&s.cfg).unwrap());
    for step in 0..2 {
        let sample = s.sample(step);
        batch_step(&mut a, std::slice::from_ref(&sample), &s.cfg, &s.stats, &SingleProcess).unwrap();
        reference_step(&mut b, &sample, &s.cfg, &s.stats);
    }
    assert_eq!(a.step, 2);
    let fresh = bits(&TrainState::new(&s.cfg).unwrap(), &s);
    assert_ne!(bits(&a, &s), fresh, "the steps moved the weights");
    assert_eq!(bits(&a, &s), bits(&b, &s));
}

#[test]
fn a_batch_of_two_is_the_mean_of_two_one_scan_gradients() {
    let s = setup("two");
    let (s0, s1) = (s.sample(sample_index(0, 0, 2)), s.sample(sample_index(0, 1, 2)));
    let mut batched = TrainState::new(&s.cfg).unwrap();
    let rec = batch_step(&mut batched, &[s0.clone(), s1.clone()], &s.cfg, &s.stats, &SingleProcess).unwrap();
    assert_eq!(rec.points, s0.len() + s1.len());
    let mut by_hand = TrainState::new(&s.cfg).unwrap();
    let g0: ScanGradient = scan_gradient(&by_hand, &s0, &s.cfg, &s.stats, 1).unwrap();
    let g1: ScanGradient = scan_gradient(&by_hand, &s1, &s.cfg, &s.stats, 1).unwrap();
    assert!((rec.loss - (g0.report.terms[0] + g1.report.terms[0]) / 2.0).abs() < 1e-12);
    let g: Vec<_> = g0.grads.iter().zip(&g1.grads).map(|(a, b)| mean2(a, b)).collect();
    let buffers: Vec<_> = g0.buffers.iter().zip(&g1.buffers).map(|((id, a), (_, b))| (*id, mean2(a, b))).collect();
    apply(&mut by_hand, g, buffers, &s.cfg);
    assert_eq!(bits(&batched, &s), bits(&by_hand, &s));
    // ... and it is not the step of either scan alone.
    let mut first_only = TrainState::new(&s.cfg).unwrap();
    batch_step(&mut first_only, std::slice::from_ref(&s0), &s.cfg, &s.stats, &SingleProcess).unwrap();
    assert_ne!(bits(&batched, &s), bits(&first_only, &s));
}

/// Two steps of `ranks` thread-ranks with one scan each; the states of every rank.
fn thread_ranks(s: &Setup, ranks: usize) -> Vec<Result<TrainState, StepError>> {
    let group = LocalRanks::group(ranks);
    std::thread::scope(|scope| {
        let handles: Vec<_> = group
            .iter()
            .map(|sync| {
                scope.spawn(move || {
                    let mut state = TrainState::new(&s.cfg).unwrap();
                    for step in 0..2 {
                        let sample = s.sample(sample_index(step, sync.rank(), ranks));
                        batch_step(&mut state, &[sample], &s.cfg, &s.stats, sync)?;
                    }
                    Ok(state)
                })
            })
            .collect();
        handles.into_iter().map(|h| h.join().unwrap()).collect()
    })
}

#[test]
fn ranks_with_one_scan_each_match_one_process_with_the_whole_batch() {
    let s = setup("ranks");
    let ranks = 3;
    let mut one = TrainState::new(&s.cfg).unwrap();
    for step in 0..2 {
        let batch: Vec<_> = (0..ranks).map(|b| s.sample(sample_index(step, b, ranks))).collect();
        batch_step(&mut one, &batch, &s.cfg, &s.stats, &SingleProcess).unwrap();
    }
    let want = bits(&one, &s);
    for (r, state) in thread_ranks(&s, ranks).into_iter().enumerate() {
        assert_eq!(bits(&state.unwrap(), &s), want, "rank {r}");
    }
}

#[test]
fn a_nan_on_one_rank_stops_every_rank_before_any_update() {
    let s = setup("nan");
    let fresh = bits(&TrainState::new(&s.cfg).unwrap(), &s);
    let group = LocalRanks::group(2);
    let results: Vec<(Result<_, StepError>, Bits)> = std::thread::scope(|scope| {
        let handles: Vec<_> = group
            .iter()
            .map(|sync| {
                let s = &s;
                scope.spawn(move || {
                    let mut state = TrainState::new(&s.cfg).unwrap();
                    let mut sample = s.sample(sync.rank() as u64);
                    if sync.rank() == 1 {
                        sample.features.data_mut()[0] = f32::NAN;
                    }
                    let r = batch_step(&mut state, &[sample], &s.cfg, &s.stats, sync);
                    (r, bits(&state, s))
                })
            })
            .collect();
        handles.into_iter().map(|h| h.join().unwrap()).collect()
    });
    for (r, (result, after)) in results.into_iter().enumerate() {
        match result {
            Err(StepError::NonFinite(m)) => assert!(m.starts_with("rank 1: step 1"), "rank {r}: {m}"),
            other => panic!("rank {r}: expected a NaN error, got {other:?}"),
        }
        assert!(after == fresh, "rank {r} changed its state");
    }
}

#[test]
fn configs_saved_before_batches_train_one_scan_per_step() {
    let text = TrainConfig::preset("tiny").unwrap().to_toml().unwrap();
    assert!(text.contains("batch_scans = 1"), "{text}");
    let old: String = text.lines().filter(|l| !l.starts_with("batch_scans")).collect::<Vec<_>>().join("\n");
    let cfg = TrainConfig::from_toml(&old, std::path::Path::new("old.toml")).unwrap();
    assert_eq!(cfg.optim.batch_scans, 1);
    let mut bad = TrainConfig::preset("tiny").unwrap();
    bad.optim.batch_scans = 0;
    assert!(bad.validate().unwrap_err().to_string().contains("optim.batch_scans"));
}
