//! The architecture of PanosterS (SalsaNext on a range image): channel width, image size, heads, dropout,
//! with the paper's sizes. Serde, so a training config can embed it as a table.

use crate::config::{InstanceCoordinates, MAX_COORDINATE_OCTAVES};
use autograd::{Error, Result};
use serde::{Deserialize, Serialize};

/// Architecture of a SalsaNext / PanosterS network.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SalsaNextConfig {
    /// Input channels of the range image (5: range, x, y, z, remission).
    pub in_channels: usize,
    /// Channels of the context blocks (SalsaNext: 32); the encoder widens to 2x, 4x, 8x this.
    pub base_channels: usize,
    /// Semantic classes (19; training id c is logit column c-1).
    pub classes: usize,
    /// Instance clusters N (60); unused when `panoptic` is false.
    pub clusters: usize,
    /// Add the instance decoder and head (PanosterS); false builds semantic-only SalsaNext.
    pub panoptic: bool,
    /// Detach the semantic decoder output entering the instance head (the paper's dashed line).
    pub(crate) detach_semantic_skip: bool,
    /// Dropout2d probability of the blocks that have it (SalsaNext: 0.2).
    pub(crate) dropout: f64,
    /// Batch-norm momentum (PyTorch's default 0.1, which SalsaNext keeps).
    pub bn_momentum: f64,
    /// Range-image rows (64 beams of the HDL-64E).
    pub height: usize,
    /// Range-image columns (2048).
    pub width: usize,
    /// Coordinates appended to the instance head's input (beyond the paper): `absolute` appends the
    /// image's own x, y, z input channels (each pixel's point in the network's frame, normalised by
    /// SemanticKITTI's statistics; zero on empty pixels); `none` is the paper's head. Why: as PanosterK's
    /// (docs/clustering.md), the head's ids are a partition of space, and alike cars get alike features.
    /// Absent from configs saved before it: `none`.
    #[serde(default)]
    pub instance_coordinates: InstanceCoordinates,
    /// With coordinates: also `sin` and `cos` of `pi 2^k c` of each coordinate channel c for k in
    /// 0..octaves (beyond the paper; 0 = the plain channels). Absent from older configs: 0.
    #[serde(default)]
    pub instance_coordinate_octaves: usize,
}

/// The image channels the instance head's `absolute` coordinates are read from: x, y, z of
/// `[range, x, y, z, remission]`.
pub(crate) const XYZ_CHANNELS: std::ops::Range<usize> = 1..4;

/// Pooling steps of the encoder: the image must divide by 2^4.
pub(crate) const POOLINGS: u32 = 4;

impl SalsaNextConfig {
    /// The paper's PanosterS: SalsaNext at width 32 on 64 x 2048 images, 19 classes, N = 60.
    pub fn paper() -> Self {
        SalsaNextConfig {
            in_channels: 5,
            base_channels: 32,
            classes: 19,
            clusters: 60,
            panoptic: true,
            detach_semantic_skip: true,
            dropout: 0.2,
            bn_momentum: 0.1,
            height: 64,
            width: 2048,
            instance_coordinates: InstanceCoordinates::None,
            instance_coordinate_octaves: 0,
        }
    }

    /// Extra input channels of the instance head (the coordinates and their octaves).
    pub(crate) fn instance_coordinate_channels(&self) -> usize {
        self.instance_coordinates.channels_with_octaves(self.instance_coordinate_octaves)
    }

    /// Semantic-only SalsaNext as published (20 classes including "unlabeled").
    #[cfg(test)]
    pub(crate) fn salsanext_semantic() -> Self {
        SalsaNextConfig { classes: 20, panoptic: false, ..Self::paper() }
    }

    /// Trainable scalars, counted from the block plan of `PanosterS::new` without building the network
    /// (batch-norm gamma and beta included; running statistics are buffers and not counted). Saturates
    /// rather than overflowing, so an absurd width reads as an absurd count.
    pub(crate) fn parameter_count(&self) -> usize {
        let mul = |a: usize, b: usize| a.saturating_mul(b);
        // A convolution of `k x k` taps with its bias; with the batch norm after it.
        let conv = |k: usize, cin: usize, cout: usize| mul(mul(k * k, cin), cout).saturating_add(cout);
        let unit = |k: usize, cin: usize, cout: usize| conv(k, cin, cout).saturating_add(2 * cout);
        // Three units (3x3, dilated 3x3, dilated 2x2) and a 1x1 over their concatenation.
        let chain = |cin: usize, cout: usize| {
            [unit(3, cin, cout), unit(3, cout, cout), unit(2, cout, cout), unit(1, mul(3, cout), cout)]
                .into_iter()
                .fold(0usize, usize::saturating_add)
        };
        let b = self.base_channels;
        let (b2, b4, b8) = (mul(2, b), mul(4, b), mul(8, b));
        let mut n = 0usize;
        for cin in [self.in_channels, b, b] {
            n = [n, conv(1, cin, b), unit(3, b, b), unit(3, b, b)].into_iter().fold(0, usize::saturating_add);
        }
        for (cin, cout) in [(b, b2), (b2, b4), (b4, b8), (b8, b8), (b8, b8)] {
            n = [n, conv(1, cin, cout), chain(cin, cout)].into_iter().fold(0, usize::saturating_add);
        }
        let decoder = [(b8, b4), (b4, b4), (b4, b2), (b2, b)]
            .into_iter()
            .map(|(cin, cout)| chain((cin / 4).saturating_add(mul(2, cout)), cout))
            .fold(0usize, usize::saturating_add);
        n = [n, decoder, conv(1, b, self.classes)].into_iter().fold(0, usize::saturating_add);
        if self.panoptic {
            // The instance head sees both decoders' outputs and the coordinate channels.
            let head_in = b2.saturating_add(self.instance_coordinate_channels());
            n = [n, decoder, conv(1, head_in, self.clusters)].into_iter().fold(0, usize::saturating_add);
        }
        n
    }

    /// Checks the sizes the network relies on.
    pub fn validate(&self) -> Result<()> {
        let err = |m: String| Err(Error::new("SalsaNextConfig", m));
        if self.in_channels == 0 || self.base_channels == 0 || self.classes == 0 {
            return err(format!(
                "in_channels {}, base_channels {} and classes {} must be positive",
                self.in_channels, self.base_channels, self.classes
            ));
        }
        if self.panoptic && self.clusters == 0 {
            return err("clusters must be positive for PanosterS".into());
        }
        let m = 1usize << POOLINGS;
        if self.height == 0 || self.width == 0 || !self.height.is_multiple_of(m) || !self.width.is_multiple_of(m) {
            return err(format!(
                "image {} x {} must be a positive multiple of {m} on both sides",
                self.height, self.width
            ));
        }
        match self.instance_coordinates {
            InstanceCoordinates::Sensor => {
                return err("instance_coordinates = \"sensor\" is PanosterK's; PanosterS takes \"absolute\" (its \
                            image's x, y, z channels) or \"none\""
                    .into())
            }
            InstanceCoordinates::Absolute if self.in_channels < XYZ_CHANNELS.end => {
                return err(format!(
                    "instance_coordinates = \"absolute\" reads the x, y, z image channels {XYZ_CHANNELS:?}, but \
                     in_channels = {}",
                    self.in_channels
                ))
            }
            _ => {}
        }
        if self.instance_coordinate_octaves > MAX_COORDINATE_OCTAVES {
            let o = self.instance_coordinate_octaves;
            return err(format!("instance_coordinate_octaves = {o} (at most {MAX_COORDINATE_OCTAVES})"));
        }
        if !(0.0..1.0).contains(&self.dropout) {
            return err(format!("dropout {} must be in [0, 1)", self.dropout));
        }
        if !(self.bn_momentum > 0.0 && self.bn_momentum <= 1.0) {
            return err(format!("bn_momentum {} must be in (0, 1]", self.bn_momentum));
        }
        Ok(())
    }
}
