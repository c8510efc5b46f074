//! PanosterS's side of the memory estimate (`crate::memory`, docs/memory.md): the activations one pixel
//! of the range image carries through SalsaNext, from the block plan, times a measured number of bytes
//! each. The image size is fixed by the config, so the estimate does not depend on the data.

use crate::memory::ScanBytes;
use model::SalsaNextConfig;

/// Bytes of tape per activation of the plan, measured on the `tiny-s` and `paper-s` steps.
const TAPE_BYTES_PER_ACTIVATION: f64 = 7.0;
/// Bytes of a prepared sample per pixel (the input image, the labels, the point-to-pixel maps), measured
/// on the `tiny-s` sample.
const SAMPLE_BYTES_PER_PIXEL: f64 = 100.0;

/// Activations per pixel of the full-size image: each block's units at its level's share of the pixels
/// (a quarter per pooling), both decoders', the heads' and the loss's per-pixel columns.
pub(crate) fn activations_per_pixel(s: &SalsaNextConfig) -> f64 {
    let b = s.base_channels as f64;
    // Context blocks: shortcut and two units, three blocks, at full size.
    let mut a = 3.0 * 3.0 * b;
    // Residual blocks 1..5: (channels, level of their units); each keeps a shortcut, four units, the
    // concatenation of three and the sum.
    for (c, level) in [(2.0 * b, 0), (4.0 * b, 1), (8.0 * b, 2), (8.0 * b, 3), (8.0 * b, 4)] {
        a += 9.0 * c * 0.25f64.powi(level);
    }
    // Up blocks (per decoder): the shuffled input, the skip, the concatenation, the chain.
    let up: f64 = [(4.0 * b, 3), (4.0 * b, 2), (2.0 * b, 1), (b, 0)]
        .iter()
        .map(|&(c, level)| 9.0 * c * 0.25f64.powi(level))
        .sum();
    let decoders = if s.panoptic { 2.0 } else { 1.0 };
    a + decoders * up + (s.in_channels + 2 * (s.classes + s.clusters)) as f64
}

/// One training scan: the whole image, whatever the points.
pub(crate) fn scan_bytes(s: &SalsaNextConfig) -> ScanBytes {
    let pixels = s.height as f64 * s.width as f64;
    ScanBytes {
        points: pixels,
        unit: "pixels",
        tape: pixels * activations_per_pixel(s) * TAPE_BYTES_PER_ACTIVATION,
        sample: pixels * SAMPLE_BYTES_PER_PIXEL,
    }
}
