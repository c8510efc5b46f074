//! The data of a run: the dataset root (the built-in synthetic dataset, made once into the cache, when none
//! is given), and the dataset statistics, computed once by rank 0 and shared with the other ranks.

use super::folder::{RunFolder, RunInfo};
use super::report::Reporter;
use super::TrainOptions;
use crate::config::TrainConfig;
use crate::data::{labeled_scans, stats, DatasetStats};
use crate::distributed::GradSync;
use crate::error::{Result, TrainError};
use crate::network::TrainNetwork;

use kitti::ScanRef;
use std::path::{Path, PathBuf};

/// The training sequence of the synthetic dataset (its validation sequence is 08).
pub(crate) const SYNTHETIC_TRAIN_SPLIT: &str = "00";

/// The synthetic dataset of `cfg`: its folder under `cache` and the simulator's config.
pub(crate) fn synthetic_dataset(cfg: &TrainConfig, cache: &Path) -> (PathBuf, sim::SynthConfig) {
    let s = &cfg.synthetic;
    let sc = sim::SynthConfig {
        seed: s.seed,
        sequences: vec![
            sim::SequenceSpec { sequence: 0, scans: s.train_scans },
            sim::SequenceSpec { sequence: 8, scans: s.valid_scans },
        ],
        scene: sim::SceneConfig::default(),
    };
    let name =
        format!("synthetic-v{}-seed{}-{}x{}", sim::dataset::GENERATOR_VERSION, s.seed, s.train_scans, s.valid_scans);
    (cache.join(name), sc)
}

/// The data root of the run, making the synthetic dataset if needed.
pub(crate) fn data_root(
    cfg: &TrainConfig,
    opts: &TrainOptions,
    saved: Option<RunInfo>,
    report: &Reporter,
) -> Result<RunInfo> {
    if let Some(d) = &opts.data {
        return Ok(RunInfo { data: d.clone(), synthetic: false });
    }
    if let Some(info) = saved.filter(|i| !i.synthetic) {
        return Ok(info);
    }
    let (dir, sc) = synthetic_dataset(cfg, &cache_dir(opts));
    report.synthetic_data(&dir);
    let summary = sim::ensure_dataset(&sc, &dir, opts.progress)?;
    report.synthetic_made(&summary);
    Ok(RunInfo { data: dir, synthetic: true })
}

/// Where the synthetic dataset is made.
fn cache_dir(opts: &TrainOptions) -> PathBuf {
    opts.cache_dir.clone().unwrap_or_else(|| PathBuf::from(".panoster-cache"))
}

/// The simulator scans of rehearsal (`rehearsal.share` > 0): the built-in synthetic dataset's training
/// sequence, the dataset made if needed; none without rehearsal.
pub(crate) fn rehearsal_scans(cfg: &TrainConfig, opts: &TrainOptions, report: &Reporter) -> Result<Vec<ScanRef>> {
    if cfg.rehearsal.share == 0.0 {
        return Ok(Vec::new());
    }
    let (dir, sc) = synthetic_dataset(cfg, &cache_dir(opts));
    let summary = sim::ensure_dataset(&sc, &dir, opts.progress)?;
    report.synthetic_made(&summary);
    let (scans, _) = labeled_scans(&dir, SYNTHETIC_TRAIN_SPLIT)?;
    report.rehearsal((cfg.rehearsal.share, cfg.rehearsal.calibration_share()), scans.len(), &dir);
    Ok(scans)
}

/// The dataset statistics, computed (or read from the run folder's cache) by rank 0 and sent to the others,
/// so every rank builds the same pyramids without writing the cache itself.
pub(crate) fn shared_stats<M: TrainNetwork>(
    opts: &TrainOptions,
    sync: &dyn GradSync,
    folder: &RunFolder,
    info: &RunInfo,
    train_scans: &[ScanRef],
    cfg: &TrainConfig,
    report: &Reporter,
) -> Result<DatasetStats> {
    let mut text = Vec::new();
    if sync.rank() == 0 {
        let (st, computed) = stats::load_or_compute::<M>(folder.dir(), &info.data, train_scans, cfg, opts.progress)?;
        if computed {
            report.dataset_stats(&st, M::POINTS_PER_SCAN);
        }
        text = serde_json::to_vec(&st).map_err(|e| TrainError::json("dataset statistics for the other ranks", e))?;
        if sync.ranks() == 1 {
            return Ok(st);
        }
    }
    let bytes = sync.share_from_rank0(&text)?;
    serde_json::from_slice(&bytes).map_err(|e| TrainError::json("dataset statistics from rank 0", e))
}
