//! The seam between the training side and the architectures: what the training loop, the validation,
//! `panoster infer` and the dataset statistics need of a network, so that one loop (batches, resume,
//! checkpoints, validation with and without post-processing) serves PanosterK ([`crate::kpconv`]) and
//! PanosterS ([`crate::range`]) alike. `with_network` is the one place that maps `model.arch` to a type;
//! each network reads its own `[model]` table through [`TrainConfig::kpconv`] or [`TrainConfig::salsanext`].

use crate::config::TrainConfig;
use crate::data::{DatasetStats, RawScan};
use crate::error::Result;
use crate::infer_stages::InferStages;
use crate::memory::ScanBytes;
use autograd::Tape;
use kitti::ScanRef;
use model::config::Arch;
use model::loss::LossTerms;
use model::nn::context::BufferUpdates;
use model::{Bound, Network, PanosterK, PanosterS};
use std::collections::BTreeSet;
use std::path::Path;

/// A training forward pass of one scan with its loss.
pub struct ScanForward {
    /// The loss terms (the total to backpropagate).
    pub(crate) terms: LossTerms<f32>,
    /// The parameter values used: the tape's leaves.
    pub(crate) params: Bound<f32>,
    /// Proposed batch-norm running statistics.
    pub(crate) buffer_updates: BufferUpdates<f32>,
    /// (sequence, frame) of the scan.
    pub(crate) scan: (u32, u32),
    /// Points the loss covered (PanosterK's layer-0 points, PanosterS's valid pixels).
    pub(crate) points: usize,
}

/// Predictions per point: training ids 0..=19 and instance ids (0 on stuff).
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub(crate) struct PointPredictions {
    /// Training id of each point.
    pub(crate) semantic: Vec<u8>,
    /// Instance id of each point (cluster + 1 on things, 0 on stuff).
    pub(crate) instance: Vec<u32>,
}

/// Whole-scan predictions, carried to every raw point, for validation and inference.
pub struct ScanPrediction {
    /// The scan as read (labels when asked for).
    pub(crate) raw: RawScan,
    /// Training id and instance id of every raw point.
    pub(crate) points: PointPredictions,
    /// Distinct instance ids on the network's own points (layer-0 points, pixels) predicted as things.
    pub(crate) clusters: usize,
    /// Ground-truth thing objects among the network's own points (0 without labels).
    pub(crate) objects: usize,
    /// Seconds of each stage (read, prepare, neighbours, forward, fusion, back to the points).
    pub(crate) stages: InferStages,
}

/// An architecture the training loop can train, checkpoint, validate and infer with.
pub trait TrainNetwork: Network<f32> + Clone + Send + Sync + Sized + 'static {
    /// What the loader prepares for one training scan.
    type Sample: Send + Sync + 'static;
    /// Name in the progress lines.
    const NAME: &'static str;
    /// `format` metadata of its checkpoints.
    const FORMAT: &'static str;
    /// What [`DatasetStats::mean_points`] counts for this network (`points per scan after subsampling`).
    const POINTS_PER_SCAN: &'static str;
    /// What the estimate of `--dry-run`, made before the data is read, counts a scan's tape at.
    const ESTIMATE_BASIS: &'static str;

    /// The checks of `cfg` this network adds to [`TrainConfig::validate`] (its own table's sizes).
    fn validate_config(cfg: &TrainConfig) -> Result<()>;

    /// A freshly initialised network (seeded by `cfg.run.seed`).
    fn from_config(cfg: &TrainConfig) -> Result<Self>;

    /// Trainable scalars of the network `cfg` describes, counted from its plan (nothing is allocated).
    fn planned_parameters(cfg: &TrainConfig) -> usize;

    /// The tape and the sample of one training scan (docs/memory.md): at the dataset's points per scan
    /// from `stats` where the size depends on the data, else at the most a scan can have.
    fn scan_bytes(cfg: &TrainConfig, stats: Option<&DatasetStats>) -> Result<ScanBytes>;

    /// The lines `panoster train --dry-run` prints about the network (sizes, parameter counts).
    fn describe(&self, cfg: &TrainConfig) -> Vec<String>;

    /// What the dataset statistics of `scans` under `root` depend on for this network: a cached file whose
    /// key differs is computed again.
    fn stats_key(root: &Path, scans: &[ScanRef], cfg: &TrainConfig) -> Result<String>;

    /// The dataset statistics of the training `scans` under `root` (in parallel over scans; the result
    /// does not depend on the thread count); shows its progress when `progress`.
    fn dataset_stats(root: &Path, scans: &[ScanRef], cfg: &TrainConfig, progress: bool) -> Result<DatasetStats>;

    /// The training sample of sample index `index` (a pure function of the seed and the index).
    fn train_sample(scans: &[ScanRef], cfg: &TrainConfig, stats: &DatasetStats, index: u64) -> Result<Self::Sample>;

    /// Forward pass of `sample` on `tape` in training mode and its Panoster loss, at 1-based `step`.
    fn forward_loss(
        &self,
        tape: &Tape<f32>,
        sample: &Self::Sample,
        cfg: &TrainConfig,
        stats: &DatasetStats,
        step: u64,
    ) -> Result<ScanForward>;

    /// Predictions for every raw point of `scan` (no tape, evaluation mode); labels read when `with_labels`.
    fn predict_scan(
        &self,
        scan: &ScanRef,
        cfg: &TrainConfig,
        stats: &DatasetStats,
        with_labels: bool,
    ) -> Result<ScanPrediction>;

    /// The running-statistics proposals of one training-mode pass over the whole, unaugmented scan (no
    /// tape): what batch-norm recalibration averages.
    fn calibration_updates(
        &self,
        scan: &ScanRef,
        cfg: &TrainConfig,
        stats: &DatasetStats,
    ) -> Result<BufferUpdates<f32>>;

    /// The batch-norm momentum m of the running-statistics update `(1 - m) running + m batch`.
    fn bn_momentum(&self) -> f64;
}

/// Work to do with the network type a config names (see [`with_network`]).
pub(crate) trait NetworkJob {
    /// What the work returns.
    type Output;
    /// Does the work with the network type `M`.
    fn run<M: TrainNetwork>(self) -> Self::Output;
}

/// Runs `job` with the network type of `arch`: PanosterK for `kpconv`, PanosterS for `salsanext`.
pub(crate) fn with_network<J: NetworkJob>(arch: Arch, job: J) -> J::Output {
    match arch {
        Arch::Kpconv => job.run::<PanosterK<f32>>(),
        Arch::Salsanext => job.run::<PanosterS<f32>>(),
    }
}

/// Distinct non-zero ids of `ids`.
pub(crate) fn distinct_nonzero(ids: impl IntoIterator<Item = u32>) -> usize {
    ids.into_iter().filter(|&i| i != 0).collect::<BTreeSet<_>>().len()
}
