//! The training configuration: every hyper-parameter of the model, data, augmentation, optimiser, loss
//! and run, read from TOML over a preset (`tiny` or `paper`), saved resolved in the run folder.
//!
//! Defaults are KPConv's SemanticKITTI values and the paper's (docs/kpconv.md sections 4 and 7, docs/decisions.md);
//! the `tiny` preset changes only what a run of under 10 minutes on 2 cores needs (sizes, grid, schedule), and says
//! why next to each change in [`TrainConfig::tiny`].

use crate::error::{Context, Result, TrainError};
use model::config::{Arch, PanosterConfig, Preset};
use model::loss::{FragmentColumns, ImpurityForm, LossConfig, NUM_CLASSES};
use serde::{Deserialize, Serialize};
use std::path::Path;

/// The whole configuration of a training run.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TrainConfig {
    /// The preset these values started from (`tiny` or `paper`); informational once resolved.
    pub preset: String,
    /// Network architecture and the pyramid geometry it is built for (the model crate's own type: its
    /// fields are the `[model]` keys; `in_features` and `classes` follow from `data.features` and the labels).
    /// A second architecture (PanosterS) goes here as the model crate's type too, chosen by a `model.arch`
    /// key, so that this crate never copies a network's fields.
    pub model: PanosterConfig,
    /// Which scans and how they are turned into network inputs.
    pub data: DataConfig,
    /// Training-time augmentation of the coordinates fed to the network.
    pub augment: AugmentConfig,
    /// Optimiser, learning-rate schedule and gradient clipping.
    pub optim: OptimConfig,
    /// Loss weights and switches (the model crate's own type: its fields are the `[loss]` keys).
    pub loss: LossConfig,
    /// Length, validation, checkpoints and seed.
    pub run: RunConfig,
    /// The built-in synthetic dataset used when no `--data` is given.
    pub synthetic: SyntheticConfig,
    /// PanosterS's architecture and image size (read when `model.arch = "salsanext"`).
    #[serde(default = "model::SalsaNextConfig::tiny")]
    pub salsanext: model::SalsaNextConfig,
}

/// Input features per point.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Features {
    /// `[1]`.
    One,
    /// `[1, z]`: z is the sensor-frame height, not augmented (KPConv's SemanticKITTI setting).
    Z,
    /// `[1, z, remission]`.
    ZRemission,
}

impl Features {
    /// Number of feature columns.
    pub fn dim(self) -> usize {
        match self {
            Features::One => 1,
            Features::Z => 2,
            Features::ZRemission => 3,
        }
    }
}

/// Data selection and preprocessing.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DataConfig {
    /// Training split: `train`, `valid`, `test` or sequence numbers like `00,01`.
    pub train_split: String,
    /// Validation split (same syntax).
    pub valid_split: String,
    /// Points farther than this from the sensor (metres, 3-D) are dropped (Panoster: 50).
    pub crop_radius: f64,
    /// At most this many points per training scan after subsampling; a random subset if more (80,000).
    pub max_points: usize,
    /// Input features.
    pub features: Features,
    /// Percentile of neighbour counts used as the neighbour limit of each layer (KPConv: 0.9).
    pub neighbor_percentile: f64,
    /// Training scans the neighbour limits are calibrated on (spread over the split; 0 = all).
    pub calibration_scans: usize,
    /// Samples prepared ahead by the background loader.
    pub prefetch: usize,
}

fn full_turn_deg() -> f64 {
    180.0
}

/// Augmentation of the training coordinates (KPConv: vertical rotation, scale 0.8-1.2 per axis, x flip,
/// noise 1 mm, remission dropped with probability 0.2).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AugmentConfig {
    /// Master switch.
    pub enabled: bool,
    /// Random rotation about z, uniform over the full turn (or over +-`rotate_max_deg`); PanosterS: SalsaNext's
    /// rotation by N(0, 90) degrees (its flip and shift stay).
    pub rotate: bool,
    /// With `rotate`: the largest rotation, degrees (180, KPConv's full turn, by default). Absent from
    /// configs saved before it: they read as 180.
    #[serde(default = "full_turn_deg")]
    pub rotate_max_deg: f64,
    /// Smallest per-axis scale factor.
    pub scale_min: f64,
    /// Largest per-axis scale factor.
    pub scale_max: f64,
    /// Probability of negating x.
    pub flip_x: f64,
    /// Standard deviation of the Gaussian noise added to every coordinate, metres.
    pub noise_sigma: f64,
    /// Probability of zeroing the remission feature of a scan (KPConv `augment_color` 0.8 keeps it).
    pub remission_drop: f64,
}

/// Which optimiser.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum OptimizerKind {
    /// SGD with momentum and L2 weight decay (KPConv).
    Sgd,
    /// Adam (betas 0.9, 0.999) with L2 weight decay.
    Adam,
}

/// Optimiser and schedule: `lr(step) = lr * warm(step) * lr_decay ^ (floor(step / lr_decay_every) *
/// lr_decay_every / lr_decay_steps)`, `warm(step) = min(1, (step + 1) / warmup_steps)` (1 without warm-up);
/// KPConv multiplies by 0.1^(1/150) after each 500-step epoch, i.e. x0.1 every 75,000 steps, without warm-up;
/// SalsaNext warms up linearly over its first epoch, then decays x0.99 per epoch.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct OptimConfig {
    /// SGD (KPConv) or Adam.
    pub optimizer: OptimizerKind,
    /// Initial learning rate (1e-2).
    pub lr: f64,
    /// SGD momentum (0.98).
    pub momentum: f64,
    /// L2 weight decay on every parameter, batch norm included (1e-3).
    pub weight_decay: f64,
    /// Gradient values are clipped to +-this before the update (100; KPConv clips values, not the norm).
    pub grad_clip: f64,
    /// Factor the learning rate is multiplied by every `lr_decay_steps` steps (0.1).
    pub lr_decay: f64,
    /// Steps over which the learning rate is multiplied by `lr_decay` (75,000).
    pub lr_decay_steps: u64,
    /// The decay is applied in jumps every this many steps (500 = KPConv's epoch; 1 = smooth).
    pub lr_decay_every: u64,
    /// Scans per step (1 for PanosterK): the step's gradient is the mean over them, the learning rate
    /// applies per step (see `train::batch`). In a data-parallel run the ranks split these scans.
    #[serde(default = "one_scan")]
    pub batch_scans: usize,
    /// Steps over which the learning rate rises linearly to `lr` (SalsaNext: one epoch; 0 = no warm-up).
    #[serde(default)]
    pub warmup_steps: u64,
    /// Multiplies the learning rate of the instance branch's decoder and head (1 = one rate for all, the
    /// paper; beyond the paper: docs/clustering.md). Absent from configs saved before it: 1.
    #[serde(default = "unit_scale")]
    pub instance_lr_scale: f64,
    /// The first this many steps train the semantic losses alone (impurity and fragmentation weighted 0),
    /// then the panoptic loss: a semantic warm-up in one run (beyond the paper, which pre-trains PanosterS
    /// semantically in a run of its own; 0 = panoptic from the first step). Absent from older configs: 0.
    #[serde(default)]
    pub semantic_warmup_steps: u64,
}

/// A scale of 1: the default of `optim.instance_lr_scale`.
fn unit_scale() -> f64 {
    1.0
}

/// One scan per step: the default of `optim.batch_scans` (and its value in configs saved before it).
fn one_scan() -> usize {
    1
}

/// Run length, validation and checkpoints.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RunConfig {
    /// Training steps (one scan per step).
    pub steps: u64,
    /// Seed of the initialisation, the scan order and the augmentation.
    pub seed: u64,
    /// Validate every this many steps (and always at the end); 0 = only at the end.
    pub validate_every: u64,
    /// Validation scans used at the periodic validations (0 = all); the final validation uses all.
    pub validate_scans: usize,
    /// Write `last.safetensors` every this many steps (and at the end and on Ctrl-C).
    pub checkpoint_every: u64,
    /// Minimum size of an unmatched segment in the panoptic metric (the benchmark's 50).
    pub min_points: u32,
    /// Training scans the batch-norm running statistics are re-estimated on before each validation
    /// (see `bn_recalibration`; 0 keeps KPConv's running averages).
    pub bn_recalibration_scans: usize,
}

/// The synthetic dataset made when no `--data` is given.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SyntheticConfig {
    /// Seed of the simulator.
    pub seed: u64,
    /// Scans in the training sequence 00.
    pub train_scans: usize,
    /// Scans in the validation sequence 08.
    pub valid_scans: usize,
}

impl TrainConfig {
    /// KPConv's and the paper's values: PanosterK at full width, dl_0 = 0.06 m, 80k points, SGD 1e-2 decayed
    /// x0.1 every 75k steps, 200k steps.
    pub fn paper() -> Self {
        TrainConfig {
            preset: Preset::Paper.name().into(),
            model: PanosterConfig::paper(),
            data: DataConfig {
                train_split: "train".into(),
                valid_split: "valid".into(),
                crop_radius: 50.0,
                max_points: 80_000,
                features: Features::Z,
                neighbor_percentile: 0.9,
                calibration_scans: 50,
                prefetch: 2,
            },
            augment: AugmentConfig {
                enabled: true,
                rotate: true,
                rotate_max_deg: full_turn_deg(),
                scale_min: 0.8,
                scale_max: 1.2,
                flip_x: 0.5,
                noise_sigma: 0.001,
                remission_drop: 0.2,
            },
            optim: OptimConfig {
                optimizer: OptimizerKind::Sgd,
                lr: 1e-2,
                momentum: 0.98,
                weight_decay: 1e-3,
                grad_clip: 100.0,
                lr_decay: 0.1,
                lr_decay_steps: 75_000,
                lr_decay_every: 500,
                batch_scans: 1,
                warmup_steps: 0,
                instance_lr_scale: 1.0,
                semantic_warmup_steps: 0,
            },
            loss: LossConfig {
                // docs/decisions.md item 8, measured: with `all`, the default tiny run
                // on the synthetic data stopped at step 163 on a NaN gradient (validation at its step-150
                // checkpoint: PQ 0.010, mIoU 0.065), and so did the real-scan overfitting run at step 92: the
                // ~50 unused columns' maxima are pushed towards 0 until their 1/(N S) gradient overflows. With
                // `active` the same run finished (see the training README for its PQ / RQ_th). So `active`
                // is the default here, while the model crate's `LossConfig::default()` keeps the paper's `all`.
                fragment_columns: FragmentColumns::Active,
                ..LossConfig::default()
            },
            run: RunConfig {
                steps: 200_000,
                seed: 0,
                validate_every: 5_000,
                validate_scans: 200,
                checkpoint_every: 500,
                min_points: 50,
                bn_recalibration_scans: 16,
            },
            synthetic: SyntheticConfig { seed: 0, train_scans: 40, valid_scans: 8 },
            salsanext: model::SalsaNextConfig::paper(),
        }
    }

    /// The default: a small PanosterK that learns the synthetic data in 7.5 to 9 minutes on 2 cores (README).
    pub fn tiny() -> Self {
        let mut c = Self::paper();
        c.preset = Preset::Tiny.name().into();
        // The network (and its coarser first grid) is the model crate's preset.
        c.model = PanosterConfig::tiny();
        // A budget of under 10 minutes: 1600 steps (40 passes over the 40 synthetic training scans, about
        // 0.33 s each on 2 cores) at a larger learning rate than KPConv's 1e-2, decayed smoothly over the
        // run (x0.01 since issue 12's reading 8, x0.1 before). In a side-by-side sweep of 100 steps, SGD
        // lr 0.1 reached validation mIoU 0.13 where lr 0.01 reached 0.04 and Adam 3e-3 0.06. Measured on the default data: 800 steps (4.5 min) ended
        // at validation PQ 0.215, mIoU 0.377; 1600 steps at PQ 0.281, mIoU 0.465 (simulator v1 and the
        // paper's losses; 7.4 min that time, 7.5 to 9 min over later runs: the README's range).
        c.run.steps = 1600;
        c.run.validate_every = 400;
        c.run.validate_scans = 0;
        c.run.checkpoint_every = 50;
        c.optim.lr = 0.1;
        // Decayed smoothly x0.01 over the run (to 1e-3), not x0.1 (issue 12, docs/clustering.md reading 8;
        // simulator v1, 1600 steps, no post): PQ / RQ_th / car RQ / mIoU 0.347 / 0.460 / 0.480 / 0.432 (seed 0)
        // and 0.381 / 0.357 / 0.386 / 0.452 (seed 1) at x0.1; 0.424 / 0.599 / 0.629 / 0.538 and 0.384 / 0.459
        // / 0.600 / 0.466 at x0.01; 0.386 / 0.485 / 0.495 / 0.505 (seed 0) at x0.001.
        c.optim.lr_decay = 0.01;
        c.optim.lr_decay_steps = 1600;
        c.optim.lr_decay_every = 1;
        c.data.calibration_scans = 20;
        // Learned clustering beyond the paper (issue 12, docs/clustering.md; 1600 steps, validation without
        // post-processing): coordinates for the instance head (in `PanosterConfig::tiny`), the log form of
        // the impurity, and fragmentation at 0.5 instead of 0.05 (the log form alone over-split: 25 ids per
        // scan for 13.9 objects). The paper's settings gave PQ / RQ_th / car RQ 0.281 / 0.222 / 0.196
        // (seed 0); these give 0.347 / 0.460 / 0.480 (seed 0) and 0.381 / 0.357 / 0.386 (seed 1), with post
        // PQ 0.381 -> 0.420 and 0.458. Fragmentation 2.0 was worse (0.291 / 0.274 / 0.376). mIoU pays a
        // little: 0.465 -> 0.432 and 0.452. The paper preset keeps the paper's losses.
        c.loss.impurity_form = ImpurityForm::Log;
        c.loss.fragmentation = 0.5;
        // No random yaw (beyond KPConv's recipe; docs/clustering.md reading 10). The instance head's ids are
        // a partition of space, the same in every scan; in the sensor's frame the street runs along x, and a
        // fixed partition of 50-70 cells could keep 88-91% of the synthetic validation objects alone, against
        // 56-58% under a random yaw. Measured on simulator v3, 1600 steps, no post, seeds 0 / 1: PQ 0.357 /
        // 0.345 -> 0.424 / 0.474, RQ_th 0.409 / 0.413 -> 0.419 / 0.607, car RQ 0.262 / 0.197 -> 0.403 / 0.317,
        // mIoU 0.488 / 0.452 -> 0.553 / 0.521, post PQ 0.461 / 0.415 -> 0.545 / 0.544; with the coordinate
        // octaves of `PanosterConfig::tiny` PQ 0.484 / 0.454, RQ_th 0.571 / 0.517, car RQ 0.436 / 0.609, post
        // PQ 0.550 / 0.523. On the three real sample scans (a junction with a diagonal street) the
        // post-processed car RQ fell from 0.763 / 0.505 to 0.535 / 0.500 and mIoU over the classes present
        // rose from 0.373 / 0.352 to 0.370 / 0.409.
        c.augment.rotate = false;
        // Remission as an input (docs/simulator.md, issue 17). On the real sample scans, mIoU over the classes
        // present with [1, z] -> [1, z, remission]: simulator v2 0.330 -> 0.388, v3 0.373 -> 0.415, v3 with
        // 320 training scans 0.297 -> 0.390, v4 (seeds 0 / 1) 0.395 / 0.377 -> 0.369 / 0.442; car IoU moved
        // both ways (v3 0.806 -> 0.698, v4 0.660 / 0.630 -> 0.645 / 0.673), post-processed car RQ on v4
        // 0.596 / 0.448 -> 0.586 / 0.552. Synthetic validation on v4: PQ 0.502 / 0.507 -> 0.523 / 0.527,
        // RQ_th 0.489 / 0.486 -> 0.534 / 0.541, car RQ 0.410 / 0.393 -> 0.365 / 0.372.
        c.data.features = Features::ZRemission;
        c.with_derived_sizes()
    }

    /// PanosterS as the paper trains it: SalsaNext at width 32 on 64 x 2048 images, wCE + Lovász at weight
    /// 1.0 without the small-instance factor, batches of 4 projected scans, SGD momentum 0.9, weight decay
    /// 1e-4, lr 1e-3 with SalsaNext's schedule: linear warm-up over the first epoch, then x0.99 per epoch
    /// (smoothly, per step, as SalsaNext's `warmupLR`). An epoch of SemanticKITTI's 19,130 training scans is
    /// 4,783 steps of 4.
    pub fn paper_s() -> Self {
        let mut c = Self::paper();
        c.preset = Preset::PaperS.name().into();
        c.model.arch = Arch::Salsanext;
        c.salsanext = model::SalsaNextConfig::paper();
        c.loss.semantic = 1.0;
        c.loss.small_instance_factor = 1.0;
        c.optim.batch_scans = 4;
        c.optim.momentum = 0.9;
        c.optim.weight_decay = 1e-4;
        c.optim.lr = 1e-3;
        let epoch = 19_130u64.div_ceil(4);
        c.optim.warmup_steps = epoch;
        c.optim.lr_decay = 0.99;
        c.optim.lr_decay_steps = epoch;
        c.optim.lr_decay_every = 1;
        c
    }

    /// A small PanosterS for about 10 minutes on 2 cores: width 8 on 32 x 512 images; `tiny`'s schedule as
    /// it was before issue 12's reading 8 (1600 steps of one scan, no warm-up, a larger learning rate
    /// decayed smoothly x0.1 over the run, since the run is 1000x shorter than the paper's; `tiny` now
    /// decays x0.01, not measured on PanosterS), no dropout, and the batch-norm statistics
    /// re-estimated on 8 training scans before each validation (every 400 steps). Measured side by side,
    /// 300 steps each on the default synthetic data (validation mIoU / PQ, kNN): lr 0.02 with dropout (the
    /// first tiny-s) 0.142 / 0.005, lr 0.1 0.143 / 0.031, lr 0.1 without dropout 0.166 / 0.040, adding the
    /// recalibration 0.188 / 0.061, lr 0.3 0.095 / 0.023, Adam 3e-3 0.112 / 0.027 (docs/panoster-s.md).
    pub fn tiny_s() -> Self {
        let mut c = Self::paper_s();
        c.preset = Preset::TinyS.name().into();
        c.salsanext = model::SalsaNextConfig::tiny();
        c.salsanext.dropout = 0.0;
        c.run = Self::tiny().run;
        c.run.bn_recalibration_scans = 8;
        c.optim.batch_scans = 1;
        c.optim.warmup_steps = 0;
        c.optim.lr = 0.1;
        c.optim.lr_decay = 0.1;
        c.optim.lr_decay_steps = c.run.steps;
        c.optim.lr_decay_every = 1;
        c
    }

    /// The training config of a preset.
    pub fn preset(preset: Preset) -> Self {
        match preset {
            Preset::Tiny => Self::tiny(),
            Preset::Paper => Self::paper(),
            Preset::TinyS => Self::tiny_s(),
            Preset::PaperS => Self::paper_s(),
        }
    }

    /// Sets the network sizes that are not TOML keys: `model.in_features` from `data.features`, and
    /// `model.classes` from the label mapping.
    fn with_derived_sizes(mut self) -> Self {
        self.model.in_features = self.data.features.dim();
        self.model.classes = NUM_CLASSES;
        self
    }

    /// The preset (from `preset_override`, else the file's `preset` key, else `tiny`) with the TOML text
    /// `overrides` merged over it (tables merge key by key; unknown keys are errors naming them).
    pub fn resolve(preset_override: Option<&str>, overrides: Option<(&str, &Path)>) -> Result<Self> {
        let (file_value, file_name) = match overrides {
            Some((text, path)) => {
                let v: toml::Table = toml::from_str(text).map_err(|e| TrainError::toml(path, e))?;
                (Some(v), path)
            }
            None => (None, Path::new("")),
        };
        let file_preset = file_value.as_ref().and_then(|v| v.get("preset")).and_then(|p| p.as_str());
        let name = preset_override.or(file_preset).unwrap_or("tiny").to_string();
        let base = Self::preset(Preset::from_name(&name)?);
        let Some(mut over) = file_value else {
            return Ok(base);
        };
        over.insert("preset".into(), toml::Value::String(name));
        let mut merged = toml::Table::try_from(&base)?;
        merge(&mut merged, over);
        let cfg: TrainConfig = toml::Value::Table(merged).try_into().map_err(|e| TrainError::toml(file_name, e))?;
        cfg.checked(file_name)
    }

    /// Reads a resolved config saved by [`TrainConfig::to_toml`].
    pub fn from_toml(text: &str, path: &Path) -> Result<Self> {
        let cfg: TrainConfig = toml::from_str(text).map_err(|e| TrainError::toml(path, e))?;
        cfg.checked(path)
    }

    /// The config read from `path` with its derived sizes set and its values validated (errors name `path`).
    fn checked(self, path: &Path) -> Result<Self> {
        let cfg = self.with_derived_sizes();
        cfg.validate().with_context(|| path.display().to_string())?;
        Ok(cfg)
    }

    /// The config as TOML (every key present).
    pub fn to_toml(&self) -> Result<String> {
        Ok(toml::to_string(self)?)
    }

    /// Checks the values that would otherwise fail deep inside a run.
    pub fn validate(&self) -> Result<()> {
        let pos = |name: &str, v: f64| {
            if v.is_finite() && v > 0.0 {
                Ok(())
            } else {
                Err(TrainError::config(name, format!("= {v} must be positive and finite")))
            }
        };
        pos("data.crop_radius", self.data.crop_radius)?;
        pos("optim.lr", self.optim.lr)?;
        pos("optim.grad_clip", self.optim.grad_clip)?;
        pos("optim.lr_decay", self.optim.lr_decay)?;
        pos("optim.instance_lr_scale", self.optim.instance_lr_scale)?;
        if self.data.max_points < 2 {
            return Err(TrainError::config(
                "data.max_points",
                format!("= {} must be at least 2", self.data.max_points),
            ));
        }
        if !(self.data.neighbor_percentile > 0.0 && self.data.neighbor_percentile <= 1.0) {
            return Err(TrainError::config(
                "data.neighbor_percentile",
                format!("= {} must be in (0, 1]", self.data.neighbor_percentile),
            ));
        }
        let a = &self.augment;
        if !(a.scale_min > 0.0 && a.scale_min <= a.scale_max && a.scale_max.is_finite()) {
            return Err(TrainError::config(
                "augment.scale_min/max",
                format!("= {}/{} must satisfy 0 < min <= max", a.scale_min, a.scale_max),
            ));
        }
        if !(a.rotate_max_deg > 0.0 && a.rotate_max_deg <= 180.0) {
            return Err(TrainError::config(
                "augment.rotate_max_deg",
                format!("= {} must be in (0, 180] degrees", a.rotate_max_deg),
            ));
        }
        for (name, p) in [("augment.flip_x", a.flip_x), ("augment.remission_drop", a.remission_drop)] {
            if !(0.0..=1.0).contains(&p) {
                return Err(TrainError::config(name, format!("= {p} is a probability and must be in [0, 1]")));
            }
        }
        if !(a.noise_sigma >= 0.0 && a.noise_sigma.is_finite()) {
            return Err(TrainError::config("augment.noise_sigma", format!("= {} must be >= 0", a.noise_sigma)));
        }
        if !(0.0..1.0).contains(&self.optim.momentum) {
            return Err(TrainError::config("optim.momentum", format!("= {} must be in [0, 1)", self.optim.momentum)));
        }
        if self.optim.lr_decay_steps == 0 || self.optim.lr_decay_every == 0 {
            return Err(TrainError::config("optim.lr_decay_steps and optim.lr_decay_every", "must be at least 1"));
        }
        if self.optim.batch_scans == 0 {
            return Err(TrainError::config("optim.batch_scans", "must be at least 1 (scans per step)"));
        }
        if self.run.checkpoint_every == 0 {
            return Err(TrainError::config("run.checkpoint_every", "must be at least 1"));
        }
        if (self.model.in_features, self.model.classes) != (self.data.features.dim(), NUM_CLASSES) {
            return Err(TrainError::config(
                "model.in_features",
                format!(
                    "= {} and model.classes = {} do not match data.features ({} columns) and the {} classes",
                    self.model.in_features,
                    self.model.classes,
                    self.data.features.dim(),
                    NUM_CLASSES
                ),
            ));
        }
        self.model.validate().context("[model]")?;
        if self.model.arch == Arch::Salsanext {
            self.salsanext.validate().context("[salsanext]")?;
        }
        Ok(())
    }

    /// The loss weights of 1-based `step`: `loss`, with the instance terms off during the semantic warm-up.
    pub fn loss_at(&self, step: u64) -> LossConfig {
        let mut l = self.loss;
        if step <= self.optim.semantic_warmup_steps {
            (l.impurity, l.fragmentation) = (0.0, 0.0);
        }
        l
    }

    /// The learning rate at `step` (0-based).
    pub fn lr_at(&self, step: u64) -> f64 {
        let o = &self.optim;
        let applied = (step / o.lr_decay_every) * o.lr_decay_every;
        let warm = if step < o.warmup_steps { (step + 1) as f64 / o.warmup_steps as f64 } else { 1.0 };
        o.lr * warm * o.lr_decay.powf(applied as f64 / o.lr_decay_steps as f64)
    }
}

/// Merges `over` into `base`: tables recursively, other values replaced.
fn merge(base: &mut toml::Table, over: toml::Table) {
    for (k, v) in over {
        match (base.get_mut(&k), v) {
            (Some(toml::Value::Table(b)), toml::Value::Table(o)) => merge(b, o),
            (_, v) => {
                base.insert(k, v);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn presets_round_trip_through_toml() {
        for c in [TrainConfig::tiny(), TrainConfig::paper(), TrainConfig::tiny_s(), TrainConfig::paper_s()] {
            c.validate().unwrap();
            let text = c.to_toml().unwrap();
            assert_eq!(TrainConfig::from_toml(&text, Path::new("x.toml")).unwrap(), c);
        }
        assert_eq!(TrainConfig::paper().model.parameter_count(), 22_562_767);
        assert_eq!(TrainConfig::tiny().model.parameter_count(), 329_479);
    }

    #[test]
    fn overrides_merge_over_the_preset() {
        let p = Path::new("my.toml");
        let c = TrainConfig::resolve(None, Some(("[optim]\nlr = 0.5\n[run]\nsteps = 7\n", p))).unwrap();
        assert_eq!((c.optim.lr, c.run.steps, c.preset.as_str()), (0.5, 7, "tiny"));
        assert_eq!(c.optim.momentum, 0.98);
        let c = TrainConfig::resolve(None, Some(("preset = \"paper\"\n", p))).unwrap();
        assert_eq!(c.model.first_features, 128);
        let c = TrainConfig::resolve(Some("tiny"), Some(("preset = \"paper\"\n", p))).unwrap();
        assert_eq!(c.model.first_features, 16);
        let e = TrainConfig::resolve(None, Some(("[optim]\nlearning_rate = 1\n", p))).unwrap_err().to_string();
        assert!(e.contains("my.toml") && e.contains("learning_rate"), "{e}");
        let e = TrainConfig::resolve(None, Some(("[augment]\nflip_x = 2.0\n", p))).unwrap_err().to_string();
        assert!(e.contains("flip_x"), "{e}");
        let e = TrainConfig::resolve(None, Some(("[augment]\nrotate_max_deg = 0\n", p))).unwrap_err().to_string();
        assert!(e.contains("augment.rotate_max_deg") && e.contains("(0, 180]"), "{e}");
        assert!(TrainConfig::resolve(Some("huge"), None).unwrap_err().to_string().contains("huge"));
        // The keys a user writes reach the model crate's types; derived sizes are not keys.
        let c =
            TrainConfig::resolve(None, Some(("[model]\nfirst_features = 8\n[loss]\nfragment_columns = \"all\"\n", p)))
                .unwrap();
        assert_eq!((c.model.first_features, c.loss.fragment_columns), (8, FragmentColumns::All));
        let c = TrainConfig::resolve(None, Some(("[data]\nfeatures = \"z_remission\"\n", p))).unwrap();
        assert_eq!(c.model.in_features, 3);
        let e = TrainConfig::resolve(None, Some(("[model]\nin_features = 3\n", p))).unwrap_err().to_string();
        assert!(e.contains("in_features"), "{e}");
    }

    #[test]
    fn the_semantic_warm_up_switches_the_instance_terms_on_after_it() {
        let mut c = TrainConfig::tiny();
        assert_eq!(c.loss_at(1), c.loss, "no warm-up by default");
        c.optim.semantic_warmup_steps = 10;
        let (warm, on) = (c.loss_at(10), c.loss_at(11));
        assert_eq!((warm.impurity, warm.fragmentation, warm.semantic), (0.0, 0.0, c.loss.semantic));
        assert_eq!(on, c.loss);
        let p = Path::new("my.toml");
        let r = TrainConfig::resolve(None, Some(("[optim]\nsemantic_warmup_steps = 400\n", p))).unwrap();
        assert_eq!(r.optim.semantic_warmup_steps, 400);
    }

    #[test]
    fn learning_rate_schedule() {
        let mut c = TrainConfig::paper();
        assert_eq!(c.lr_at(0), 1e-2);
        assert_eq!(c.lr_at(499), 1e-2);
        assert!((c.lr_at(500) / 1e-2 - 0.1f64.powf(1.0 / 150.0)).abs() < 1e-12);
        assert!((c.lr_at(75_000) - 1e-3).abs() < 1e-12);
        c.optim.lr_decay_every = 1;
        assert!(c.lr_at(1) < c.lr_at(0));
        // SalsaNext's: linear warm-up over the first epoch, then x0.99 per epoch.
        let s = TrainConfig::paper_s();
        let epoch = s.optim.warmup_steps;
        assert_eq!((epoch, s.optim.batch_scans), (4783, 4));
        assert!((s.lr_at(0) - 1e-3 / epoch as f64).abs() < 1e-15);
        let half = epoch / 2;
        let expected = 1e-3 * half as f64 / epoch as f64 * 0.99f64.powf((half - 1) as f64 / epoch as f64);
        assert!((s.lr_at(half - 1) / expected - 1.0).abs() < 1e-12);
        assert!((s.lr_at(epoch) - 1e-3 * 0.99).abs() < 1e-15);
        assert!((s.lr_at(3 * epoch) - 1e-3 * 0.99f64.powi(3)).abs() < 1e-15);
    }
}
