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

/// Points of layer `l` per point of layer 0: the dataset's `shares` where known, else [`LAYER_RATIO`] a layer.
fn layer_share(shares: &[f64], l: usize) -> f64 {
    shares.get(l).copied().unwrap_or_else(|| LAYER_RATIO.powi(l as i32))
}

/// Tape bytes per layer-0 point: every encoder block's outputs at its layer's share of the points (the
/// dataset's `shares` where known), both decoders', and the heads' and the loss's per-point columns.
pub(crate) fn tape_bytes_per_point(m: &PanosterConfig, shares: &[f64]) -> f64 {
    let share = |l: usize| layer_share(shares, l);
    let mut encoder = 0.0;
    for b in m.encoder_plan() {
        let layer = if b.kind == BlockKind::ResnetBStrided { b.layer + 1 } else { b.layer };
        encoder += b.out_features() as f64 * share(layer);
    }
    let decoder: f64 = m.decoder_plan().iter().map(|&(l, input, out)| 2.0 * (input + out) as f64 * share(l)).sum();
    let heads = (2 * m.head_features + m.instance_head_in_dim() + 2 * (m.classes + m.clusters)) as f64;
    ENCODER_BYTES * encoder + DECODER_BYTES * decoder + HEAD_BYTES * heads
}

/// Bytes per layer-0 point of the pyramid's neighbour lists at the limits `limits`, the layers sharing the
/// points as `shares`: layer l's convolution list (`H_l` slots a point) and the pooling list of layer l+1's
/// points over it (`H_l` slots each), a `u32` a slot, and the inverse index a training sample builds with
/// them, at most as large again (every slot filled).
pub(crate) fn neighbor_bytes_per_point(limits: &[usize], shares: &[f64]) -> f64 {
    let share = |l: usize| layer_share(shares, l);
    let slots: f64 = limits
        .iter()
        .enumerate()
        .map(|(l, &h)| h as f64 * (share(l) + if l + 1 < limits.len() { share(l + 1) } else { 0.0 }))
        .sum();
    2.0 * 4.0 * slots
}

/// One training scan of `points` layer-0 points, the layers sharing them as `shares` (see
/// [`tape_bytes_per_point`]), at the neighbour limits `limits` where known: a sample costs the measured
/// bytes a point, or its neighbour lists with every slot filled where those are more (limits far above the
/// calibrated ones of the presets).
pub(crate) fn scan_bytes(m: &PanosterConfig, points: f64, shares: &[f64], limits: &[usize]) -> ScanBytes {
    ScanBytes {
        points,
        unit: "points",
        tape: points * tape_bytes_per_point(m, shares),
        sample: points * SAMPLE_BYTES_PER_POINT.max(neighbor_bytes_per_point(limits, shares)),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn samples_count_their_neighbour_lists_where_the_limits_are_far_above_the_presets() {
        let m = PanosterConfig::paper();
        let shares = [1.0, 0.5, 0.2, 0.1, 0.05];
        // Without limits (before the statistics) and at small ones: the measured bytes a point.
        assert_eq!(scan_bytes(&m, 1000.0, &shares, &[]).sample, 1000.0 * SAMPLE_BYTES_PER_POINT);
        assert_eq!(scan_bytes(&m, 1000.0, &shares, &[20; 5]).sample, 1000.0 * SAMPLE_BYTES_PER_POINT);
        // `tiny`'s calibrated limits: the lists at full fill, a little above the measured bytes.
        let tiny = scan_bytes(&m, 1000.0, &shares, &[35, 34, 31, 32, 27]).sample / 1000.0;
        assert!((SAMPLE_BYTES_PER_POINT..800.0).contains(&tiny), "{tiny}");
        // A radius that makes every point a neighbour: the lists and their inverse, slot by slot (the last
        // layer has no pooling list over it).
        let h = 30_000;
        let slots = h as f64 * (1.0 + 0.5) + h as f64 * (0.5 + 0.2) + h as f64 * 0.2;
        let big = scan_bytes(&m, 1000.0, &shares[..3], &[h; 3]);
        assert_eq!(big.sample, 1000.0 * 8.0 * slots);
        assert_eq!(big.tape, scan_bytes(&m, 1000.0, &shares[..3], &[]).tape, "the tape does not hold the lists");
    }
}
