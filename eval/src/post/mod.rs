//! The paper's optional post-processing (Panoster, section III-D): post_splitter, post_merger and
//! post_cyclists, each switchable in [`PostConfig`].
//!
//! Id conventions: `sem_train_ids` are training ids 0..=19 (0 = unlabeled, 1..=8 things, 9..=19
//! stuff, see [`kitti::CLASS_NAMES`]); `instance_ids` are per scan, 0 = no instance. An
//! instance is one (thing class, instance id != 0) pair, the segment the metric sees once the labels are
//! written as `instance << 16 | raw id`; stuff points and thing points with instance 0 are left alone
//! by the splitter and merger. New ids are taken above the largest id in the scan, never beyond 65535.

mod config;
mod cyclists;
mod dbscan;
mod instances;
mod merger;
mod spatial;
mod splitter;

pub use config::*;
pub(crate) use cyclists::relabel_cyclists;
pub(crate) use merger::merge_instances;
pub(crate) use splitter::split_instances;

use crate::{EvalError, Result};
use kitti::NUM_TRAIN_IDS;

/// What [`apply`] changed.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct PostStats {
    /// Bicyclist groups relabelled as motorcyclists.
    pub cyclists_relabelled: usize,
    /// New instances made by splitting.
    pub instances_split_off: usize,
    /// Instances merged into another.
    pub instances_merged: usize,
}

/// Runs the enabled steps on one scan, in place: post_cyclists first (so that the size limits and merge
/// distances of the final class apply), then post_splitter, then post_merger. Errors on mismatched
/// lengths, training ids above 19 or non-finite coordinates, before changing anything.
pub fn apply(
    cfg: &PostConfig,
    points: &[[f32; 3]],
    sem_train_ids: &mut [u8],
    instance_ids: &mut [u32],
) -> Result<PostStats> {
    if sem_train_ids.len() != points.len() || instance_ids.len() != points.len() {
        return Err(EvalError::invalid(
            "post-processing",
            format!(
                "{} points but {} semantic ids and {} instance ids",
                points.len(),
                sem_train_ids.len(),
                instance_ids.len()
            ),
        ));
    }
    if let Some(i) = sem_train_ids.iter().position(|&c| c as usize >= NUM_TRAIN_IDS) {
        return Err(EvalError::invalid(
            "post-processing",
            format!("point {i} has training id {} (expected 0..=19)", sem_train_ids[i]),
        ));
    }
    if let Some(i) = points.iter().position(|p| !p.iter().all(|v| v.is_finite())) {
        return Err(EvalError::invalid(
            "post-processing",
            format!("point {i} has a non-finite coordinate {:?}", points[i]),
        ));
    }
    let mut stats = PostStats::default();
    if cfg.cyclists.enabled {
        stats.cyclists_relabelled = relabel_cyclists(&cfg.cyclists, points, sem_train_ids, instance_ids)?;
    }
    if cfg.splitter.enabled {
        stats.instances_split_off = split_instances(&cfg.splitter, points, sem_train_ids, instance_ids)?;
    }
    if cfg.merger.enabled {
        stats.instances_merged =
            merge_instances(&cfg.merger, &cfg.splitter.limits, points, sem_train_ids, instance_ids)?;
    }
    Ok(stats)
}
