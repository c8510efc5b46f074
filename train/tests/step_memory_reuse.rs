//! The buffer pool behind the tensor storage (`autograd::buffer_pool`): once a step has run, the next
//! step of the same size maps no new memory (no pool misses, few page faults), and the trained weights are
//! the same bits with the reuse on or off.

use autograd::buffer_pool::{pool_stats, set_caching, PooledAlloc};
use model::Network;
use rand::SeedableRng;
use train::config::TrainConfig;
use train::data::{DatasetStats, RawScan};
use train::kpconv::{build_sample, prepare, Sample};
use train::state::TrainState;

#[global_allocator]
static ALLOC: PooledAlloc = PooledAlloc;

fn minor_faults() -> u64 {
    // SAFETY: getrusage fills a plain struct we own.
    let mut ru: libc::rusage = unsafe { std::mem::zeroed() };
    assert_eq!(unsafe { libc::getrusage(libc::RUSAGE_SELF, &mut ru) }, 0);
    ru.ru_minflt as u64
}

/// A tiny-preset step input big enough that its activations are pooled (>= 1 MiB each).
fn setup() -> (TrainConfig, Sample, DatasetStats) {
    let mut cfg = TrainConfig::preset("tiny").unwrap();
    cfg.model.kpconv_mut().unwrap().first_dl = 0.08;
    cfg.data.max_points = 16_000;
    let (scan, labels) = sim::simulate_scan(3, &Default::default());
    let raw = RawScan { xyz: scan.xyz, remission: scan.remission, labels };
    let mut p = prepare::subsample_scan(&raw, cfg.data.crop_radius, cfg.kpconv().unwrap().first_dl, "synthetic seed 3")
        .unwrap();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
    prepare::cap_points(&mut p, cfg.data.max_points, &mut rng);
    let limits = ops::pyramid::DEFAULT_LIMITS.to_vec();
    let pyramid = cfg.kpconv().unwrap().pyramid_config(limits.clone());
    let sample = build_sample(p, (0, 0), cfg.data.features, None, &pyramid).unwrap();
    let stats = DatasetStats::uniform(limits, sample.len() as f64);
    (cfg, sample, stats)
}

/// Runs one step and returns (pool misses, pool hits, minor page faults) during it.
fn step(state: &mut TrainState, cfg: &TrainConfig, sample: &Sample, stats: &DatasetStats) -> (u64, u64, u64) {
    let (before, faults) = (pool_stats(), minor_faults());
    train::step::train_step(state, sample, cfg, stats).unwrap();
    let after = pool_stats();
    (after.misses - before.misses, after.hits - before.hits, minor_faults() - faults)
}

fn weights_bits(state: &TrainState) -> Vec<Vec<u32>> {
    let p = state.model.params();
    p.iter().map(|(_, t)| t.value.data().iter().map(|v| v.to_bits()).collect()).collect()
}

#[test]
fn a_second_step_maps_no_new_memory_and_trains_the_same_bits() {
    let (cfg, sample, stats) = setup();
    assert!(sample.len() > 8_000, "the sample is big enough to use the pool: {} points", sample.len());
    let mut pooled = TrainState::new(&cfg).unwrap();
    let first = step(&mut pooled, &cfg, &sample, &stats);
    let second = step(&mut pooled, &cfg, &sample, &stats);
    let third = step(&mut pooled, &cfg, &sample, &stats);
    assert!(first.0 > 0, "the first step maps its buffers: {first:?}");
    assert!(third.1 > 100, "the step's large buffers come from the pool: {third:?}");
    assert_eq!(third.0, 0, "a step after the first maps no new block (second {second:?}, third {third:?})");

    set_caching(false);
    let mut fresh = TrainState::new(&cfg).unwrap();
    let mut fresh_faults = 0;
    for _ in 0..3 {
        let s = step(&mut fresh, &cfg, &sample, &stats);
        assert!(s.0 > 100, "with the reuse off every large block is mapped fresh: {s:?}");
        fresh_faults = s.2;
    }
    set_caching(true);
    println!("(misses, hits, minor faults): steps 1-3 {first:?} {second:?} {third:?}; reuse off {fresh_faults} faults");
    assert!(
        third.2 * 4 < fresh_faults,
        "minor page faults of a steady step: {} with the pool, {fresh_faults} without",
        third.2
    );
    assert_eq!(weights_bits(&pooled), weights_bits(&fresh), "the pool changes where buffers live, not results");
}
