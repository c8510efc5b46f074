//! Panoptic predictions of a whole scan: the network's labels of the layer-0 points (one pass without a
//! tape, batch norm on its running statistics, fused into classes and ids), and every raw point given
//! the prediction of its nearest layer-0 point (KPConv's rule for validation and test).

use super::sample::Sample;
use crate::error::{Context, Result};
use crate::network::PointPredictions;
use model::PanosterK;

/// The panoptic labels of the layer-0 points of `sample` (no tape, evaluation-mode batch norm): a class
/// and an instance id per point, the fusion of the network's two outputs.
pub(crate) fn predict_layer0(model: &PanosterK<f32>, sample: &Sample) -> Result<PointPredictions> {
    let p = model
        .predict_panoptic(&sample.geometry, &sample.features)
        .with_context(|| format!("scan {:02}/{:06}: forward pass", sample.sequence, sample.frame))?;
    Ok(PointPredictions { semantic: p.semantic.iter().map(|&c| c as u8).collect(), instance: p.instance })
}

/// Carries layer-0 predictions to `raw` points by nearest layer-0 point (ties by index); `first_dl` is
/// the layer-0 grid size, where the search looks first.
pub(crate) fn to_raw_points(
    layer0: &[[f32; 3]],
    pred: &PointPredictions,
    raw: &[[f32; 3]],
    first_dl: f32,
) -> Result<PointPredictions> {
    let nn = ops::nearest_points(raw, layer0, first_dl).context("layer-0 predictions to the raw points")?;
    Ok(PointPredictions {
        semantic: nn.iter().map(|&i| pred.semantic[i as usize]).collect(),
        instance: nn.iter().map(|&i| pred.instance[i as usize]).collect(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn raw_points_take_their_nearest_prediction() {
        let layer0 = [[0.0, 0.0, 0.0], [10.0, 0.0, 0.0]];
        let pred = PointPredictions { semantic: vec![1, 9], instance: vec![4, 0] };
        let raw = [[0.2, 0.1, 0.0], [9.0, 0.0, 0.0], [70.0, 5.0, 1.0], [4.9, 0.0, 0.0]];
        let r = to_raw_points(&layer0, &pred, &raw, 1.0).unwrap();
        assert_eq!(r.semantic, vec![1, 9, 9, 1]);
        assert_eq!(r.instance, vec![4, 0, 0, 4]);
        assert!(to_raw_points(&[], &pred, &raw, 1.0).is_err());
    }
}
