//! A range-image sample: the (augmented) scan projected, with the targets of the pixels that show a point.

use super::projection::{project, salsanext_augment, Projection, RangeImage};
use crate::config::TrainConfig;
use crate::data::RawScan;
use crate::data::{targets_of_labels, DataRng};
use crate::error::{Result, TrainError};
use std::sync::Arc;

/// One projected scan ready for PanosterS.
#[derive(Clone, Debug)]
pub struct RangeSample {
    /// Sequence of the scan.
    pub(crate) sequence: u32,
    /// Frame of the scan.
    pub(crate) frame: u32,
    /// The projection (input tensor, pixel of each raw point).
    pub image: RangeImage,
    /// The pixels that show a point (the rows the losses see).
    pub valid: Arc<[u32]>,
    /// Training id of each valid pixel (0 = ignored); empty without labels.
    pub(crate) train_ids: Vec<u32>,
    /// Full label of each valid pixel; empty without labels.
    pub labels: Vec<u32>,
    /// Seed of the Dropout2d masks of a training pass over this sample.
    pub dropout_seed: u64,
}

/// The projection of `cfg`'s PanosterS.
pub fn projection(s: &model::SalsaNextConfig) -> Projection {
    Projection::hdl64(s.height, s.width)
}

/// Projects `raw` (augmented as SalsaNext when `augment` is given and enabled in `cfg`; its rotation only
/// with `augment.rotate`).
pub fn range_sample(
    raw: &RawScan,
    cfg: &TrainConfig,
    augment: Option<&mut DataRng>,
    (sequence, frame): (u32, u32),
) -> Result<RangeSample> {
    let what = format!("scan {sequence:02}/{frame:06}");
    if raw.xyz.is_empty() {
        return Err(TrainError::invalid(what, "the scan has no point"));
    }
    let points = match augment {
        Some(rng) if cfg.augment.enabled => salsanext_augment(&raw.xyz, rng, cfg.augment.rotate),
        _ => raw.xyz.clone(),
    };
    let image = project(&points, &raw.remission, &projection(cfg.salsanext()?), &what)?;
    let valid: Arc<[u32]> = image.valid_pixels().into();
    let (train_ids, labels) = if raw.labels.is_empty() {
        (Vec::new(), Vec::new())
    } else {
        let pixel_labels = image.project_values(&raw.labels, 0);
        let labels: Vec<u32> = valid.iter().map(|&p| pixel_labels[p as usize]).collect();
        (targets_of_labels(&labels).0, labels)
    };
    Ok(RangeSample { sequence, frame, image, valid, train_ids, labels, dropout_seed: 0 })
}
