//! Panoptic predictions of a whole scan: one forward pass without a tape, in evaluation mode (batch norm
//! on its running statistics), the panoptic fusion on the layer-0 points, and every raw point given the
//! prediction of its nearest layer-0 point (KPConv's rule for validation and test).

use super::sample::Sample;
use crate::error::{Context, Result, TrainError};
use crate::network::PointPredictions;
use autograd::no_grad;
use kiddo::{ImmutableKdTree, SquaredEuclidean};
use model::{panoptic_fusion, Mode, PanosterK};
use rayon::prelude::*;
use std::num::NonZeroUsize;

/// The fused predictions of the layer-0 points of `sample`.
pub(crate) fn predict_layer0(model: &PanosterK<f32>, sample: &Sample) -> Result<PointPredictions> {
    let _guard = no_grad();
    let out = model
        .forward(None, &sample.geometry, &sample.features, Mode::Eval)
        .with_context(|| format!("scan {:02}/{:06}: forward pass", sample.sequence, sample.frame))?;
    let p = panoptic_fusion(out.sem_logits.value(), out.inst_logits.value())?;
    Ok(PointPredictions { semantic: p.semantic.iter().map(|&c| c as u8).collect(), instance: p.instance })
}

/// For each of `queries`, the index of the nearest of `support` (which must not be empty).
pub(crate) fn nearest_indices(support: &[[f32; 3]], queries: &[[f32; 3]]) -> Result<Vec<u32>> {
    if support.is_empty() {
        return Err(TrainError::invalid("nearest_indices", "no support points"));
    }
    let tree: ImmutableKdTree<f32, 3> = ImmutableKdTree::new_from_slice(support)
        .map_err(|e| TrainError::invalid("nearest_indices", format!("k-d tree of {} points: {e:?}", support.len())))?;
    Ok(queries
        .par_iter()
        .with_min_len(1024)
        .map(|q| {
            let r = tree.query(q).nearest_n::<SquaredEuclidean<f32>>(NonZeroUsize::MIN).execute();
            r.first().map_or(0, |n| n.item)
        })
        .collect())
}

/// Carries layer-0 predictions to `raw` points by nearest layer-0 point.
pub(crate) fn to_raw_points(
    layer0: &[[f32; 3]],
    pred: &PointPredictions,
    raw: &[[f32; 3]],
) -> Result<PointPredictions> {
    let nn = nearest_indices(layer0, raw)?;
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
        let r = to_raw_points(&layer0, &pred, &raw).unwrap();
        assert_eq!(r.semantic, vec![1, 9, 9, 1]);
        assert_eq!(r.instance, vec![4, 0, 0, 4]);
        assert!(nearest_indices(&[], &raw).is_err());
    }
}
