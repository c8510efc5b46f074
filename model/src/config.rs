//! The architecture of PanosterK: sizes, the two presets, and the block plan derived from them
//! (docs/kpconv.md sections 4 and 7); and [`ModelConfig`], the `[model]` table of a training config: PanosterK's
//! [`PanosterConfig`] or PanosterS's [`SalsaNextConfig`], chosen by its `arch` key, so that a config holds the
//! keys of its own network only and their field names are the TOML keys a user writes.

use crate::SalsaNextConfig;
use autograd::{Error, Result};
use serde::{Deserialize, Serialize};

/// The `[model]` table of a training config: `arch = "kpconv"` and PanosterK's keys, or `arch = "salsanext"`
/// and PanosterS's.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "arch", rename_all = "snake_case")]
pub enum ModelConfig {
    /// PanosterK: KPConv on the point pyramid.
    Kpconv(PanosterConfig),
    /// PanosterS: SalsaNext on the spherical range image.
    Salsanext(SalsaNextConfig),
}

impl ModelConfig {
    /// The network family.
    pub fn arch(&self) -> Arch {
        match self {
            ModelConfig::Kpconv(_) => Arch::Kpconv,
            ModelConfig::Salsanext(_) => Arch::Salsanext,
        }
    }

    /// PanosterK's sizes, when this is PanosterK.
    pub fn kpconv(&self) -> Option<&PanosterConfig> {
        match self {
            ModelConfig::Kpconv(c) => Some(c),
            ModelConfig::Salsanext(_) => None,
        }
    }

    /// PanosterK's sizes, mutable, when this is PanosterK.
    pub fn kpconv_mut(&mut self) -> Option<&mut PanosterConfig> {
        match self {
            ModelConfig::Kpconv(c) => Some(c),
            ModelConfig::Salsanext(_) => None,
        }
    }

    /// PanosterS's sizes, when this is PanosterS.
    pub fn salsanext(&self) -> Option<&SalsaNextConfig> {
        match self {
            ModelConfig::Salsanext(c) => Some(c),
            ModelConfig::Kpconv(_) => None,
        }
    }

    /// PanosterS's sizes, mutable, when this is PanosterS.
    pub fn salsanext_mut(&mut self) -> Option<&mut SalsaNextConfig> {
        match self {
            ModelConfig::Salsanext(c) => Some(c),
            ModelConfig::Kpconv(_) => None,
        }
    }

    /// Trainable scalars of the network this table builds.
    pub fn parameter_count(&self) -> usize {
        match self {
            ModelConfig::Kpconv(c) => c.parameter_count(),
            ModelConfig::Salsanext(c) => c.parameter_count(),
        }
    }

    /// Checks that the sizes make a network.
    pub fn validate(&self) -> Result<()> {
        match self {
            ModelConfig::Kpconv(c) => c.validate(),
            ModelConfig::Salsanext(c) => c.validate(),
        }
    }
}

/// Architecture and geometry of a PanosterK network; the `[model]` table of a training config.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PanosterConfig {
    /// Input feature channels (2 = `[1, z]` in KPConv's SemanticKITTI setting). Not a TOML key: a training
    /// config derives it from `data.features`, so it reads as 0 until then (and `validate` rejects 0).
    #[serde(skip)]
    pub in_features: usize,
    /// Channels of layer 0 (`first_features_dim`); layer l has `first_features * 2^l`.
    pub first_features: usize,
    /// Plain `resnetb` blocks per layer (the list's length is the number of layers); every layer but the
    /// last ends with a `resnetb_strided` block. KPConv's SemanticKITTI list is `[1, 2, 2, 2, 1]`.
    pub resnet_blocks: Vec<usize>,
    /// Kernel points per KPConv (15).
    pub kernel_points: usize,
    /// Semantic classes (19; training id c is logit column c-1). Not a TOML key: fixed by the label
    /// mapping (`model::loss::NUM_CLASSES`), set by the training config like `in_features`.
    #[serde(skip)]
    pub classes: usize,
    /// Instance clusters N (60).
    pub clusters: usize,
    /// Channels of the head MLPs (128).
    pub head_features: usize,
    /// Detach the semantic decoder output that enters the instance head (the paper's dashed line).
    pub detach_semantic_skip: bool,
    /// Point coordinates appended to the instance head's input (beyond the paper; `none` in both presets).
    /// Absent from configs saved before it: they read as `none`.
    #[serde(default)]
    pub instance_coordinates: InstanceCoordinates,
    /// Metres per unit of the coordinates fed to the instance head with `absolute` (10).
    #[serde(default = "default_instance_coordinate_scale")]
    pub instance_coordinate_scale: f64,
    /// With coordinates: also `sin` and `cos` of `pi 2^k c` for each scaled coordinate c and k in
    /// 0..octaves (periods of 2, 1, 0.5, ... scale units), so that a small head can cut space into cells a
    /// few metres wide (beyond the paper; 0 = the plain coordinates). Absent from older configs: 0.
    #[serde(default)]
    pub instance_coordinate_octaves: usize,
    /// Grid size of layer 0, metres; layer l has `first_dl * 2^l` (must match the pyramid).
    pub first_dl: f64,
    /// Conv radius in grid cells (2.5): the kernel points of layer l sit at mean `0.66 * conv_radius * dl_l`.
    pub conv_radius: f64,
    /// Kernel influence extent in grid cells (1.2): sigma_l = `kp_extent * dl_l`.
    pub kp_extent: f64,
    /// Gaussian noise on the unit kernel points before scaling (0.01, as KPConv).
    pub kernel_noise: f64,
}

/// What the instance head sees of where a point is, besides the two decoders' features.
///
/// Why: KPConv features are translation equivariant and the inputs are `[1, z]`, so two alike objects in
/// alike surroundings get alike features and the head's arg-max gives them one id; only the point's
/// position can break that tie (docs/clustering.md has the measurements).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum InstanceCoordinates {
    /// The paper's head input `[semantic decoder, instance decoder]`.
    #[default]
    None,
    /// Also the layer-0 point's `(x, y, z)` in the network's (augmented) frame divided by
    /// `instance_coordinate_scale` metres.
    Absolute,
    /// Also the layer-0 point's `(x, y, z)` in the sensor's frame, before the training augmentation, divided
    /// by `instance_coordinate_scale` metres (the same as `absolute` at inference). Why: the head's ids are a
    /// partition of space, and in the sensor's frame the road runs along x, so cells along x and across the
    /// road keep parked cars apart; a random yaw spreads each car over every direction (docs/clustering.md).
    Sensor,
}

fn default_instance_coordinate_scale() -> f64 {
    10.0
}

/// The most coordinate octaves a config may ask for (beyond them the periods are finer than the data).
pub(crate) const MAX_COORDINATE_OCTAVES: usize = 16;
/// Largest `conv_radius` and `kp_extent`, in grid cells: a ball of 16 cells already holds about 800 points
/// of a surface per query (KPConv uses 2.5 and 1.2), and the neighbour lists grow with its square.
pub(crate) const MAX_RADIUS_CELLS: f64 = 16.0;

impl InstanceCoordinates {
    /// Extra input channels of the instance head.
    pub(crate) fn channels(self) -> usize {
        match self {
            InstanceCoordinates::None => 0,
            InstanceCoordinates::Absolute | InstanceCoordinates::Sensor => 3,
        }
    }

    /// Extra input channels of the instance head with `octaves`: the coordinates and a sine and a cosine of
    /// each per octave.
    pub(crate) fn channels_with_octaves(self, octaves: usize) -> usize {
        self.channels() * (1 + 2 * octaves)
    }
}

impl PanosterConfig {
    /// The paper's PanosterK: KPConv's SemanticKITTI KPFCNN (13 encoder blocks, 128 -> 2048 channels),
    /// two decoders, heads 128 -> 128 -> 19 and 256 -> 128 -> 60. About 22.56 M parameters.
    pub fn paper() -> Self {
        PanosterConfig {
            in_features: 2,
            first_features: 128,
            resnet_blocks: vec![1, 2, 2, 2, 1],
            kernel_points: 15,
            classes: 19,
            clusters: 60,
            head_features: 128,
            detach_semantic_skip: true,
            instance_coordinates: InstanceCoordinates::None,
            instance_coordinate_scale: default_instance_coordinate_scale(),
            instance_coordinate_octaves: 0,
            first_dl: 0.06,
            conv_radius: 2.5,
            kp_extent: 1.2,
            kernel_noise: 0.01,
        }
    }

    /// Number of layers.
    pub fn layers(&self) -> usize {
        self.resnet_blocks.len()
    }

    /// Channels of layer `l`.
    pub(crate) fn layer_features(&self, l: usize) -> usize {
        self.first_features << l
    }

    /// Grid size of layer `l`.
    pub(crate) fn dl(&self, l: usize) -> f64 {
        self.first_dl * (1u64 << l) as f64
    }

    /// The pyramid settings matching this network's geometry, with the given neighbour limits (one per
    /// layer, e.g. `ops::pyramid::DEFAULT_LIMITS` or calibrated ones).
    pub fn pyramid_config(&self, neighbor_limits: Vec<usize>) -> ops::PyramidConfig {
        ops::PyramidConfig {
            layers: self.layers(),
            first_dl: self.first_dl as f32,
            conv_radius: self.conv_radius as f32,
            kp_extent: self.kp_extent as f32,
            neighbor_limits,
        }
    }

    /// Checks that the sizes make a network.
    pub(crate) fn validate(&self) -> Result<()> {
        let err = |m: String| Err(Error::new("PanosterConfig", m));
        if !(1..=8).contains(&self.layers()) {
            return err(format!("{} layers (resnet_blocks {:?}); 1..=8 supported", self.layers(), self.resnet_blocks));
        }
        // Bounds far above any network that fits a machine, so that the sizes derived from them cannot
        // overflow; the memory estimate refuses what lies between.
        for (name, v, most) in [
            ("first_features", self.first_features, MAX_WIDTH),
            ("kernel_points", self.kernel_points, 1024),
            ("clusters", self.clusters, MAX_WIDTH),
            ("head_features", self.head_features, MAX_WIDTH),
            ("in_features", self.in_features, MAX_WIDTH),
            ("classes", self.classes, MAX_WIDTH),
        ] {
            if v > most {
                return err(format!("{name} = {v} is beyond any network this code trains (at most {most})"));
            }
        }
        if let Some(&n) = self.resnet_blocks.iter().find(|&&n| n > MAX_BLOCKS_PER_LAYER) {
            return err(format!(
                "resnet_blocks {:?}: {n} blocks in a layer (at most {MAX_BLOCKS_PER_LAYER})",
                self.resnet_blocks
            ));
        }
        if self.first_features < 4 || !self.first_features.is_multiple_of(4) {
            return err(format!(
                "first_features = {} must be a positive multiple of 4 (bottleneck = out / 4)",
                self.first_features
            ));
        }
        for (name, v) in [
            ("in_features", self.in_features),
            ("kernel_points", self.kernel_points),
            ("classes", self.classes),
            ("clusters", self.clusters),
            ("head_features", self.head_features),
        ] {
            if v == 0 {
                return err(format!("{name} must be at least 1"));
            }
        }
        for (name, v) in [("first_dl", self.first_dl), ("conv_radius", self.conv_radius), ("kp_extent", self.kp_extent)]
        {
            if !(v.is_finite() && v > 0.0) {
                return err(format!("{name} = {v} must be positive and finite"));
            }
        }
        for (name, v) in [("conv_radius", self.conv_radius), ("kp_extent", self.kp_extent)] {
            if v > MAX_RADIUS_CELLS {
                return err(format!(
                    "{name} = {v} grid cells is beyond any neighbourhood this code trains (at most {MAX_RADIUS_CELLS})"
                ));
            }
        }
        if !(self.kernel_noise.is_finite() && self.kernel_noise >= 0.0) {
            return err(format!("kernel_noise = {} must be >= 0", self.kernel_noise));
        }
        let scale = self.instance_coordinate_scale;
        if self.instance_coordinates == InstanceCoordinates::Absolute && !(scale.is_finite() && scale > 0.0) {
            return err(format!("instance_coordinate_scale = {scale} must be positive and finite"));
        }
        if self.instance_coordinate_octaves > MAX_COORDINATE_OCTAVES {
            let o = self.instance_coordinate_octaves;
            return err(format!("instance_coordinate_octaves = {o} (at most {MAX_COORDINATE_OCTAVES})"));
        }
        Ok(())
    }

    /// The encoder's blocks in order.
    pub fn encoder_plan(&self) -> Vec<BlockSpec> {
        let mut plan = vec![BlockSpec {
            kind: BlockKind::Simple,
            layer: 0,
            in_dim: self.in_features,
            out_dim: self.first_features,
        }];
        let mut cur = self.first_features / 2;
        for (l, &n) in self.resnet_blocks.iter().enumerate() {
            let out = self.layer_features(l);
            for _ in 0..n {
                plan.push(BlockSpec { kind: BlockKind::ResnetB, layer: l, in_dim: cur, out_dim: out });
                cur = out;
            }
            if l + 1 < self.layers() {
                plan.push(BlockSpec { kind: BlockKind::ResnetBStrided, layer: l, in_dim: cur, out_dim: out });
                cur = out;
            }
        }
        plan
    }

    /// Channels of the skip saved at each layer but the last (the input of its strided block).
    pub(crate) fn skip_dims(&self) -> Vec<usize> {
        self.encoder_plan().iter().filter(|b| b.kind == BlockKind::ResnetBStrided).map(|b| b.in_dim).collect()
    }

    /// Channels of the encoder output (the last layer).
    pub(crate) fn encoder_out_dim(&self) -> usize {
        self.encoder_plan().last().map_or(0, |b| b.out_features())
    }

    /// The decoder's unary blocks, from layer L-2 down to 0: `(layer, in_dim, out_dim)`, each after a
    /// nearest upsample and the concat `[upsampled, skip]`.
    pub fn decoder_plan(&self) -> Vec<(usize, usize, usize)> {
        let skips = self.skip_dims();
        let mut prev = self.encoder_out_dim();
        (0..self.layers().saturating_sub(1))
            .rev()
            .map(|l| {
                let out = self.layer_features(l);
                let step = (l, prev + skips[l], out);
                prev = out;
                step
            })
            .collect()
    }

    /// Channels of a decoder's output (layer 0).
    pub(crate) fn decoder_out_dim(&self) -> usize {
        self.decoder_plan().last().map_or(self.encoder_out_dim(), |d| d.2)
    }

    /// Trainable scalars, counted from the plan (BN gamma and beta included; running statistics and kernel
    /// points are buffers and not counted).
    /// Counted in 128 bits within `PanosterConfig::validate`'s bounds, so that a huge width reads as a
    /// huge count (saturating at `usize::MAX`), never as a wrapped small one.
    pub fn parameter_count(&self) -> usize {
        let w = |v: usize| v as u128;
        let k = w(self.kernel_points);
        let bn = |c: u128| 2 * c;
        let block = |b: &BlockSpec| {
            let (i, o) = (w(b.in_dim), w(b.out_dim));
            match b.kind {
                BlockKind::Simple => k * i * (o / 2) + bn(o / 2),
                BlockKind::ResnetB | BlockKind::ResnetBStrided => {
                    let m = o / 4;
                    let u1 = if i != m { i * m + bn(m) } else { 0 };
                    let short = if i != o { i * o + bn(o) } else { 0 };
                    u1 + k * m * m + bn(m) + m * o + bn(o) + short
                }
            }
        };
        let encoder: u128 = self.encoder_plan().iter().map(block).sum();
        let decoder: u128 = self.decoder_plan().iter().map(|&(_, i, o)| w(i) * w(o) + bn(w(o))).sum();
        let (d, h) = (w(self.decoder_out_dim()), w(self.head_features));
        let head = |i: u128, o: u128| i * h + h + h * o + o;
        let n =
            encoder + 2 * decoder + head(d, w(self.classes)) + head(w(self.instance_head_in_dim()), w(self.clusters));
        usize::try_from(n).unwrap_or(usize::MAX)
    }

    /// Input channels of the instance head: both decoders' outputs and the coordinates, if any.
    pub fn instance_head_in_dim(&self) -> usize {
        2 * self.decoder_out_dim() + self.instance_coordinates.channels_with_octaves(self.instance_coordinate_octaves)
    }
}

/// The most channels (layer-0 features, clusters, head width) a config may ask for.
pub(crate) const MAX_WIDTH: usize = 1 << 20;
/// The most resnet blocks of one layer.
pub(crate) const MAX_BLOCKS_PER_LAYER: usize = 64;

/// The network family a config builds (the `arch` key of its `[model]` table).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Arch {
    /// PanosterK: KPConv on the point pyramid.
    Kpconv,
    /// PanosterS: SalsaNext on the spherical range image.
    Salsanext,
}

impl Arch {
    /// The value of the `arch` key.
    pub fn key(self) -> &'static str {
        match self {
            Arch::Kpconv => "kpconv",
            Arch::Salsanext => "salsanext",
        }
    }
}

/// The kind of an encoder block.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum BlockKind {
    /// KPConv(in -> out/2) + BN + leaky ReLU.
    Simple,
    /// Bottleneck: unary(in -> out/4), KPConv(out/4 -> out/4), unary(out/4 -> out) + shortcut.
    ResnetB,
    /// The same from layer l to l+1 (KPConv over `pools[l]`), with a max-pooled shortcut.
    ResnetBStrided,
}

/// One encoder block of the plan.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct BlockSpec {
    /// Its kind.
    pub kind: BlockKind,
    /// The layer of its input points (a strided block outputs on layer + 1).
    pub layer: usize,
    /// Input channels.
    pub(crate) in_dim: usize,
    /// The block's `out_dim` argument (a `simple` block outputs `out_dim / 2`).
    pub(crate) out_dim: usize,
}

impl BlockSpec {
    /// Channels of the block's output.
    pub fn out_features(&self) -> usize {
        if self.kind == BlockKind::Simple {
            self.out_dim / 2
        } else {
            self.out_dim
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn paper_plan_matches_kpconv() {
        let c = PanosterConfig::paper();
        c.validate().unwrap();
        let plan = c.encoder_plan();
        assert_eq!(plan.len(), 13);
        let dims: Vec<(usize, usize)> = plan.iter().map(|b| (b.in_dim, b.out_dim)).collect();
        assert_eq!(
            dims,
            vec![
                (2, 128),
                (64, 128),
                (128, 128),
                (128, 256),
                (256, 256),
                (256, 256),
                (256, 512),
                (512, 512),
                (512, 512),
                (512, 1024),
                (1024, 1024),
                (1024, 1024),
                (1024, 2048),
            ]
        );
        assert_eq!(c.skip_dims(), vec![128, 256, 512, 1024]);
        assert_eq!(c.decoder_plan(), vec![(3, 3072, 1024), (2, 1536, 512), (1, 768, 256), (0, 384, 128)]);
        // docs/kpconv.md section 8: encoder 14.14 M, decoder 4.18 M, heads 19.0 K and 40.6 K.
        assert_eq!(c.parameter_count(), 22_562_767);
    }

    /// A small network: 16 channels at layer 0, one block per layer.
    fn small() -> PanosterConfig {
        PanosterConfig { first_features: 16, resnet_blocks: vec![1; 5], head_features: 32, ..PanosterConfig::paper() }
    }

    #[test]
    fn validation() {
        let mut c = small();
        c.validate().unwrap();
        c.first_features = 10;
        assert!(c.validate().unwrap_err().to_string().contains("multiple of 4"));
        let one = PanosterConfig { resnet_blocks: vec![2], ..small() };
        one.validate().unwrap();
        assert!(one.decoder_plan().is_empty());
        assert_eq!(one.decoder_out_dim(), one.first_features);
        for c in [PanosterConfig { conv_radius: 1e30, ..small() }, PanosterConfig { kp_extent: 16.5, ..small() }] {
            let e = c.validate().unwrap_err().to_string();
            assert!(e.contains("grid cells") && e.contains("at most 16"), "{e}");
        }
        PanosterConfig { conv_radius: 16.0, kp_extent: 16.0, ..small() }.validate().unwrap();
    }
}
