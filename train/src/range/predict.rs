//! PanosterS's predictions for every raw point: one forward pass in evaluation mode, the panoptic fusion
//! per pixel, then back to the points by RangeNet++'s kNN vote (class and instance id separately; stuff
//! points keep instance 0), or, without it, each point takes its own pixel's label.

use super::knn::{knn_voters, KnnConfig};
use super::sample::RangeSample;
use crate::error::{Context, Result};
use crate::network::PointPredictions;
use autograd::no_grad;
use model::loss::is_thing;
use model::{panoptic_fusion, Mode, PanosterS};

/// The fused class and instance id of every pixel (0 on empty pixels), row-major.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct PixelPredictions {
    /// Training id per pixel.
    pub semantic: Vec<u32>,
    /// Instance id per pixel (0 on stuff and empty pixels).
    pub instance: Vec<u32>,
}

/// Per-pixel predictions of `sample` (no tape, evaluation mode).
pub fn predict_pixels(model: &PanosterS<f32>, sample: &RangeSample) -> Result<PixelPredictions> {
    fuse_pixels(sample, &forward_pixels(model, sample)?)
}

/// The network's outputs for every pixel of `sample` (no tape, evaluation mode).
pub(crate) fn forward_pixels(model: &PanosterS<f32>, sample: &RangeSample) -> Result<model::Outputs<f32>> {
    let _guard = no_grad();
    let what = format!("scan {:02}/{:06}", sample.sequence, sample.frame);
    model.forward(None, &sample.image.input, Mode::Eval, None).with_context(|| format!("{what}: forward pass"))
}

/// The panoptic fusion of the network's outputs per pixel, 0 on empty pixels.
pub(crate) fn fuse_pixels(sample: &RangeSample, out: &model::Outputs<f32>) -> Result<PixelPredictions> {
    let fused = panoptic_fusion(out.sem_logits.value(), out.inst_logits.value())?;
    let img = &sample.image;
    // Empty pixels carry no vote.
    let mask = |v: &[u32]| -> Vec<u32> {
        v.iter().zip(&img.point_of_pixel).map(|(&l, p)| if p.is_some() { l } else { 0 }).collect()
    };
    Ok(PixelPredictions { semantic: mask(&fused.semantic), instance: mask(&fused.instance) })
}

/// Carries pixel predictions to every raw point of `sample`; `knn` selects the vote.
pub(crate) fn pixels_to_points(
    sample: &RangeSample,
    px: &PixelPredictions,
    knn: Option<&KnnConfig>,
) -> Result<PointPredictions> {
    let img = &sample.image;
    let (semantic, instance) = match knn {
        Some(k) => {
            let voters = knn_voters(img, k)?;
            (voters.labels(&px.semantic)?, voters.labels(&px.instance)?)
        }
        None => {
            let at = |v: &[u32]| img.pixel_of_point.iter().map(|&p| v[p as usize]).collect::<Vec<u32>>();
            (at(&px.semantic), at(&px.instance))
        }
    };
    let instance = instance.iter().zip(&semantic).map(|(&i, &c)| if is_thing(c) { i } else { 0 }).collect();
    Ok(PointPredictions { semantic: semantic.iter().map(|&c| c as u8).collect(), instance })
}

/// Per-point predictions of `sample` (whose image holds every raw point); `knn` selects the vote.
#[cfg(test)]
pub(crate) fn predict_points(
    model: &PanosterS<f32>,
    sample: &RangeSample,
    knn: Option<&KnnConfig>,
) -> Result<PointPredictions> {
    pixels_to_points(sample, &predict_pixels(model, sample)?, knn)
}
