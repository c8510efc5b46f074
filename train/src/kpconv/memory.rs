//! PanosterK's side of the memory estimate (`crate::memory`, docs/memory.md): the activations one point
//! of layer 0 carries through the network, from the block plan, times a measured number of bytes each.

use crate::memory::ScanBytes;
use model::config::{BlockKind, PanosterConfig};

/// Points of layer l+1 per point of layer l where the dataset's own shares are not known (a dry run before
/// the statistics): each layer's cell is twice the last and a LiDAR scan is nearly a surface; on the
/// SemanticKITTI sample scans the shares fall by 0.32 to 0.62 a layer.
const LAYER_RATIO: f64 = 0.5;
/// Tape bytes per point of a layer and channel of an encoder block's output (about 5.5 f32 copies: the
/// unary, kernel and batch-norm outputs and activations the backward keeps). The three constants are
/// fitted to the one-scan tape peaks of `tiny`, `tiny` at 0.06 m and `paper` (docs/memory.md).
const ENCODER_BYTES: f64 = 22.1;
/// Tape bytes per point and channel of a decoder level's input and output (the concatenation is rebuilt
/// in the backward, not kept).
const DECODER_BYTES: f64 = 0.52;
/// Tape bytes per layer-0 point and column of the heads and the loss (logits, softmaxes, their gradients).
const HEAD_BYTES: f64 = 5.9;
/// Bytes of a prepared sample per layer-0 point (points, features, labels, the pyramid's neighbour
/// lists): 414 on the `tiny` sample, 524 on the `paper` one (its finer cell keeps more neighbours).
const SAMPLE_BYTES_PER_POINT: f64 = 470.0;

/// Tape bytes per layer-0 point: every encoder block's outputs at its layer's share of the points (the
/// dataset's `shares` where known), both decoders', and the heads' and the loss's per-point columns.
pub(crate) fn tape_bytes_per_point(m: &PanosterConfig, shares: &[f64]) -> f64 {
    let share = |l: usize| shares.get(l).copied().unwrap_or_else(|| LAYER_RATIO.powi(l as i32));
    let mut encoder = 0.0;
    for b in m.encoder_plan() {
        let layer = if b.kind == BlockKind::ResnetBStrided { b.layer + 1 } else { b.layer };
        encoder += b.out_features() as f64 * share(layer);
    }
    let decoder: f64 = m.decoder_plan().iter().map(|&(l, input, out)| 2.0 * (input + out) as f64 * share(l)).sum();
    let heads = (2 * m.head_features + m.instance_head_in_dim() + 2 * (m.classes + m.clusters)) as f64;
    ENCODER_BYTES * encoder + DECODER_BYTES * decoder + HEAD_BYTES * heads
}

/// One training scan of `points` layer-0 points, the layers sharing them as `shares` (see
/// [`tape_bytes_per_point`]).
pub(crate) fn scan_bytes(m: &PanosterConfig, points: f64, shares: &[f64]) -> ScanBytes {
    ScanBytes {
        points,
        unit: "points",
        tape: points * tape_bytes_per_point(m, shares),
        sample: points * SAMPLE_BYTES_PER_POINT,
    }
}
