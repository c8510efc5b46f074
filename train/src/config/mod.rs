//! The training configuration: every hyper-parameter of the model, data, augmentation, optimiser, loss
//! and run, read from TOML over a preset, saved resolved in the run folder.
//!
//! The presets are data: `presets/<name>.toml` in the repository, embedded in the binary (`presets`),
//! every key with a line saying why it has its value.

mod legacy;
pub(crate) mod presets;

use crate::error::{Context, Result, TrainError};
use crate::network::{with_network, NetworkJob, TrainNetwork};
use model::config::{ModelConfig, PanosterConfig};
use model::loss::{LossConfig, NUM_CLASSES};
use serde::{Deserialize, Serialize};
use std::path::Path;

/// The whole configuration of a training run.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TrainConfig {
    /// The preset these values started from (`tiny`, `paper`, `tiny-s`, `paper-s`, `tiny-real`).
    pub preset: String,
    /// The network: `model.arch` chooses PanosterK or PanosterS, and the table holds that network's keys only
    /// (the model crate's own types; PanosterK's `in_features` and `classes` follow from `data.features` and
    /// the labels).
    pub model: ModelConfig,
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
    pub(crate) synthetic: SyntheticConfig,
    /// Simulator scans mixed into the training samples (a fine-tune that should not forget them). Absent
    /// from configs saved before it: off.
    #[serde(default)]
    pub(crate) rehearsal: RehearsalConfig,
}

/// Rehearsal: a share of the training samples are scans of the built-in synthetic dataset's training
/// sequence (the `[synthetic]` table says which), the rest the run's own training split.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct RehearsalConfig {
    /// Fraction of the training samples that are simulator scans, in [0, 1); 0 = off. Sample `i` is one
    /// when `floor((i + 1) share) > floor(i share)`: at 0.5 every second sample.
    #[serde(default)]
    pub(crate) share: f64,
    /// Fraction of the batch-norm recalibration scans that are simulator scans, in [0, 1] (unused when
    /// `share` is 0); absent in configs saved before it, which recalibrated in the samples' share.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub(crate) calibration_share: Option<f64>,
}

impl RehearsalConfig {
    /// The simulator's fraction of the batch-norm recalibration scans.
    pub(crate) fn calibration_share(&self) -> f64 {
        self.calibration_share.unwrap_or(self.share)
    }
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
    pub(crate) fn dim(self) -> usize {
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
    pub(crate) train_split: String,
    /// Validation split (same syntax).
    pub(crate) valid_split: String,
    /// Points farther than this from the sensor (metres, 3-D) are dropped (Panoster: 50).
    pub crop_radius: f64,
    /// At most this many points per training scan after subsampling; a random subset if more (80,000).
    pub max_points: usize,
    /// Input features.
    pub features: Features,
    /// Percentile of neighbour counts used as the neighbour limit of each layer (KPConv: 0.9).
    pub(crate) neighbor_percentile: f64,
    /// Training scans the neighbour limits are calibrated on (spread over the split; 0 = all).
    pub calibration_scans: usize,
    /// Samples prepared ahead by the background loader.
    pub prefetch: usize,
    /// When the validation split holds no labelled scan: `true` trains without validation (said in the
    /// output; `last.safetensors` is the result), `false` refuses the run. Absent from older configs: false.
    #[serde(default)]
    pub(crate) valid_optional: bool,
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
    pub(crate) enabled: bool,
    /// Random rotation about z, uniform over the full turn (or over +-`rotate_max_deg`); PanosterS: SalsaNext's
    /// rotation by N(0, 90) degrees (its flip and shift stay).
    pub(crate) rotate: bool,
    /// With `rotate`: the largest rotation, degrees (180, KPConv's full turn, by default). Absent from
    /// configs saved before it: they read as 180.
    #[serde(default = "full_turn_deg")]
    pub(crate) rotate_max_deg: f64,
    /// Smallest per-axis scale factor.
    pub(crate) scale_min: f64,
    /// Largest per-axis scale factor.
    pub(crate) scale_max: f64,
    /// Probability of negating x.
    pub(crate) flip_x: f64,
    /// Standard deviation of the Gaussian noise added to every coordinate, metres.
    pub(crate) noise_sigma: f64,
    /// Probability of zeroing the remission feature of a scan (KPConv `augment_color` 0.8 keeps it).
    pub(crate) remission_drop: f64,
}

/// Which optimiser.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub(crate) enum OptimizerKind {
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
    pub(crate) optimizer: OptimizerKind,
    /// Initial learning rate (1e-2).
    pub(crate) lr: f64,
    /// SGD momentum (0.98).
    pub(crate) momentum: f64,
    /// L2 weight decay on every parameter, batch norm included (1e-3).
    pub(crate) weight_decay: f64,
    /// Gradient values are clipped to +-this before the update (100; KPConv clips values, not the norm).
    pub grad_clip: f64,
    /// Factor the learning rate is multiplied by every `lr_decay_steps` steps (0.1).
    pub lr_decay: f64,
    /// Steps over which the learning rate is multiplied by `lr_decay` (75,000).
    pub lr_decay_steps: u64,
    /// The decay is applied in jumps every this many steps (500 = KPConv's epoch; 1 = smooth).
    pub(crate) lr_decay_every: u64,
    /// Scans per step (1 for PanosterK): the step's gradient is the mean over them, the learning rate
    /// applies per step (see `train::batch`). In a data-parallel run the ranks split these scans.
    #[serde(default = "one_scan")]
    pub batch_scans: usize,
    /// Steps over which the learning rate rises linearly to `lr` (SalsaNext: one epoch; 0 = no warm-up).
    #[serde(default)]
    pub(crate) warmup_steps: u64,
    /// Multiplies the learning rate of the instance branch's decoder and head (1 = one rate for all, the
    /// paper; beyond the paper: docs/clustering.md). Absent from configs saved before it: 1.
    #[serde(default = "unit_scale")]
    pub(crate) instance_lr_scale: f64,
    /// Multiplies the learning rate of the encoder (`encoder.*`; 0 freezes its weights, not its batch-norm
    /// statistics): a fine-tune that keeps the features it starts from. Absent from older configs: 1.
    #[serde(default = "unit_scale")]
    pub(crate) encoder_lr_scale: f64,
    /// The first this many steps train the semantic losses alone (impurity and fragmentation weighted 0),
    /// then the panoptic loss: a semantic warm-up in one run (beyond the paper, which pre-trains PanosterS
    /// semantically in a run of its own; 0 = panoptic from the first step). Absent from older configs: 0.
    #[serde(default)]
    pub(crate) semantic_warmup_steps: u64,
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
    pub(crate) steps: u64,
    /// Seed of the initialisation, the scan order and the augmentation.
    pub seed: u64,
    /// Validate every this many steps (and always at the end); 0 = only at the end.
    pub(crate) validate_every: u64,
    /// Validation scans used at the periodic validations (0 = all); the final validation uses all.
    pub(crate) validate_scans: usize,
    /// Write `last.safetensors` every this many steps (and at the end and on Ctrl-C).
    pub(crate) checkpoint_every: u64,
    /// Minimum size of an unmatched segment in the panoptic metric (the benchmark's 50).
    pub(crate) min_points: u32,
    /// Training scans the batch-norm running statistics are re-estimated on before each validation
    /// (see `bn_recalibration`; 0 keeps KPConv's running averages).
    pub(crate) bn_recalibration_scans: usize,
}

/// The synthetic dataset made when no `--data` is given.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct SyntheticConfig {
    /// Seed of the simulator.
    pub(crate) seed: u64,
    /// Scans in the training sequence 00.
    pub(crate) train_scans: usize,
    /// Scans in the validation sequence 08.
    pub(crate) valid_scans: usize,
}

impl TrainConfig {
    /// The preset called `name` (`tiny`, `paper`, `tiny-s`, `paper-s`, `tiny-real`), read from its embedded
    /// `presets/<name>.toml`.
    pub fn preset(name: &str) -> Result<Self> {
        let (text, path) = (presets::text(name)?, presets::path(name));
        Self::from_toml(text, &path)
    }

    /// Sets PanosterK's sizes that are not TOML keys: `model.in_features` from `data.features`, and
    /// `model.classes` from the label mapping.
    fn with_derived_sizes(mut self) -> Self {
        let features = self.data.features.dim();
        if let Some(m) = self.model.kpconv_mut() {
            m.in_features = features;
            m.classes = NUM_CLASSES;
        }
        self
    }

    /// PanosterK's `[model]` table; an error naming `model.arch` when the config is PanosterS's.
    pub fn kpconv(&self) -> Result<&PanosterConfig> {
        self.model
            .kpconv()
            .ok_or_else(|| TrainError::config("model.arch", "is \"salsanext\", not PanosterK's \"kpconv\""))
    }

    /// PanosterS's `[model]` table; an error naming `model.arch` when the config is PanosterK's.
    pub fn salsanext(&self) -> Result<&model::SalsaNextConfig> {
        self.model
            .salsanext()
            .ok_or_else(|| TrainError::config("model.arch", "is \"kpconv\", not PanosterS's \"salsanext\""))
    }

    /// The preset (from `preset_override`, else the file's `preset` key, else `tiny`) with the TOML text
    /// `overrides` merged over it (tables merge key by key; unknown keys are errors naming them).
    pub(crate) fn resolve(preset_override: Option<&str>, overrides: Option<(&str, &Path)>) -> Result<Self> {
        let (file_value, file_name) = match overrides {
            Some((text, path)) => {
                let v: toml::Table = toml::from_str(text).map_err(|e| TrainError::toml(path, e))?;
                legacy::refuse_salsanext_table(&v).with_context(|| path.display().to_string())?;
                (Some(v), path)
            }
            None => (None, Path::new("")),
        };
        let file_preset = file_value.as_ref().and_then(|v| v.get("preset")).and_then(|p| p.as_str());
        let name = preset_override.or(file_preset).unwrap_or(presets::DEFAULT).to_string();
        let base = Self::preset(&name)?;
        let Some(mut over) = file_value else {
            return Ok(base);
        };
        over.insert("preset".into(), toml::Value::String(name.clone()));
        let over_arch = over.get("model").and_then(|m| m.get("arch")).and_then(|a| a.as_str());
        let base_arch = base.model.arch().key();
        if let Some(arch) = over_arch.filter(|&a| a != base_arch) {
            let msg = format!(
                "= {arch:?}, but preset {name:?} is a {base_arch} network: name a preset of that network (--preset \
                 or the file's `preset` key) instead of switching `arch` over another network's keys"
            );
            return Err(TrainError::config("model.arch", msg)).with_context(|| file_name.display().to_string());
        }
        let mut merged = toml::Table::try_from(&base)?;
        merge(&mut merged, over);
        let cfg: TrainConfig = toml::Value::Table(merged).try_into().map_err(|e| TrainError::toml(file_name, e))?;
        cfg.checked(file_name)
    }

    /// Reads a resolved config saved by [`TrainConfig::to_toml`], in a checkpoint or a run folder; one saved
    /// before `[model]` held either network's keys (with a `[salsanext]` table) is read as the same network.
    pub fn from_toml(text: &str, path: &Path) -> Result<Self> {
        let mut table: toml::Table = toml::from_str(text).map_err(|e| TrainError::toml(path, e))?;
        legacy::upgrade(&mut table);
        let cfg: TrainConfig = toml::Value::Table(table).try_into().map_err(|e| TrainError::toml(path, e))?;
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
        let o = &self.optim;
        if !(o.encoder_lr_scale >= 0.0 && o.encoder_lr_scale.is_finite()) {
            return Err(TrainError::config("optim.encoder_lr_scale", format!("= {} must be >= 0", o.encoder_lr_scale)));
        }
        let share = self.rehearsal.share;
        if !(0.0..1.0).contains(&share) {
            return Err(TrainError::config(
                "rehearsal.share",
                format!("= {share} must be in [0, 1) (the fraction of training samples from the simulator)"),
            ));
        }
        let calibration = self.rehearsal.calibration_share();
        if !(0.0..=1.0).contains(&calibration) {
            return Err(TrainError::config(
                "rehearsal.calibration_share",
                format!("= {calibration} must be in [0, 1] (the fraction of recalibration scans from the simulator)"),
            ));
        }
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
        if self.synthetic.train_scans == 0 {
            return Err(TrainError::config(
                "synthetic.train_scans",
                "must be at least 1 (the built-in data's training scans)",
            ));
        }
        if let Some(m) = self.model.kpconv() {
            if (m.in_features, m.classes) != (self.data.features.dim(), NUM_CLASSES) {
                return Err(TrainError::config(
                    "model.in_features",
                    format!(
                        "= {} and model.classes = {} do not match data.features ({} columns) and the {} classes",
                        m.in_features,
                        m.classes,
                        self.data.features.dim(),
                        NUM_CLASSES
                    ),
                ));
            }
        }
        self.model.validate().context("[model]")?;
        with_network(self.model.arch(), NetworkChecks(self))
    }

    /// The loss weights of 1-based `step`: `loss`, with the instance terms off during the semantic warm-up.
    pub(crate) fn loss_at(&self, step: u64) -> LossConfig {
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

/// The checks the network of a config adds to [`TrainConfig::validate`].
struct NetworkChecks<'a>(&'a TrainConfig);

impl NetworkJob for NetworkChecks<'_> {
    type Output = Result<()>;
    fn run<M: TrainNetwork>(self) -> Result<()> {
        M::validate_config(self.0)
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
        for (name, _) in presets::PRESETS {
            let c = TrainConfig::preset(name).unwrap();
            let text = c.to_toml().unwrap();
            assert_eq!(TrainConfig::from_toml(&text, Path::new("x.toml")).unwrap(), c);
        }
    }

    #[test]
    fn overrides_merge_over_the_preset() {
        let p = Path::new("my.toml");
        let c = TrainConfig::resolve(None, Some(("[optim]\nlr = 0.5\n[run]\nsteps = 7\n", p))).unwrap();
        assert_eq!((c.optim.lr, c.run.steps, c.preset.as_str()), (0.5, 7, "tiny"));
        assert_eq!(c.optim.momentum, 0.98);
        let c = TrainConfig::resolve(None, Some(("preset = \"paper\"\n", p))).unwrap();
        assert_eq!(c.kpconv().unwrap().first_features, 128);
        let c = TrainConfig::resolve(Some("tiny"), Some(("preset = \"paper\"\n", p))).unwrap();
        assert_eq!(c.kpconv().unwrap().first_features, 16);
        let e = TrainConfig::resolve(None, Some(("[optim]\nlearning_rate = 1\n", p))).unwrap_err().to_string();
        assert!(e.contains("my.toml") && e.contains("learning_rate"), "{e}");
        let e = TrainConfig::resolve(None, Some(("[augment]\nflip_x = 2.0\n", p))).unwrap_err().to_string();
        assert!(e.contains("flip_x"), "{e}");
        let e = TrainConfig::resolve(None, Some(("[augment]\nrotate_max_deg = 0\n", p))).unwrap_err().to_string();
        assert!(e.contains("augment.rotate_max_deg") && e.contains("(0, 180]"), "{e}");
        let e = TrainConfig::resolve(None, Some(("[synthetic]\ntrain_scans = 0\n", p))).unwrap_err().to_string();
        assert!(e.contains("synthetic.train_scans"), "{e}");
        assert!(TrainConfig::resolve(Some("huge"), None).unwrap_err().to_string().contains("huge"));
        // The keys a user writes reach the model crate's types; derived sizes are not keys.
        let c =
            TrainConfig::resolve(None, Some(("[model]\nfirst_features = 8\n[loss]\nfragment_columns = \"all\"\n", p)))
                .unwrap();
        assert_eq!(
            (c.kpconv().unwrap().first_features, c.loss.fragment_columns),
            (8, model::loss::FragmentColumns::All)
        );
        let c = TrainConfig::resolve(None, Some(("[data]\nfeatures = \"z_remission\"\n", p))).unwrap();
        assert_eq!(c.kpconv().unwrap().in_features, 3);
        let e = TrainConfig::resolve(None, Some(("[model]\nin_features = 3\n", p))).unwrap_err().to_string();
        assert!(e.contains("in_features"), "{e}");
    }

    #[test]
    fn the_model_table_holds_one_network_s_keys() {
        let p = Path::new("my.toml");
        let s = TrainConfig::resolve(Some("tiny-s"), Some(("[model]\nwidth = 1024\n", p))).unwrap();
        assert_eq!((s.model.arch(), s.salsanext().unwrap().width), (model::Arch::Salsanext, 1024));
        assert!(s.kpconv().unwrap_err().to_string().contains("model.arch"));
        // PanosterK's keys are no PanosterS key, and the other way round: the error names the key.
        let e = TrainConfig::resolve(Some("tiny-s"), Some(("[model]\nfirst_features = 8\n", p))).unwrap_err();
        assert!(e.to_string().contains("first_features") && e.to_string().contains("my.toml"), "{e}");
        let e = TrainConfig::resolve(None, Some(("[model]\nbase_channels = 8\n", p))).unwrap_err().to_string();
        assert!(e.contains("base_channels"), "{e}");
        // Switching `arch` over the other network's preset is refused with what to do instead.
        let e = TrainConfig::resolve(None, Some(("[model]\narch = \"salsanext\"\n", p))).unwrap_err().to_string();
        assert!(e.contains("model.arch") && e.contains("tiny") && e.contains("name a preset"), "{e}");
        for (name, _) in presets::PRESETS {
            let text = presets::text(name).unwrap();
            assert!(!text.contains("[salsanext]"), "{name}");
            let t: toml::Table = toml::from_str(text).unwrap();
            let keys = t["model"].as_table().unwrap().len();
            let own = match TrainConfig::preset(name).unwrap().model {
                model::ModelConfig::Kpconv(_) => 14,
                model::ModelConfig::Salsanext(_) => 13,
            };
            assert_eq!(keys, own, "{name}: [model] holds {keys} keys");
        }
    }

    #[test]
    fn the_semantic_warm_up_switches_the_instance_terms_on_after_it() {
        let mut c = TrainConfig::preset("tiny").unwrap();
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
        let mut c = TrainConfig::preset("paper").unwrap();
        assert_eq!(c.lr_at(0), 1e-2);
        assert_eq!(c.lr_at(499), 1e-2);
        assert!((c.lr_at(500) / 1e-2 - 0.1f64.powf(1.0 / 150.0)).abs() < 1e-12);
        assert!((c.lr_at(75_000) - 1e-3).abs() < 1e-12);
        c.optim.lr_decay_every = 1;
        assert!(c.lr_at(1) < c.lr_at(0));
        // SalsaNext's: linear warm-up over the first epoch, then x0.99 per epoch.
        let s = TrainConfig::preset("paper-s").unwrap();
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
