//! Thin wrappers over kiddo 6's immutable k-d tree: radius neighbours (sorted by index) and nearest distance.

use kiddo::{ImmutableKdTree, SquaredEuclidean};
use std::num::NonZeroUsize;

/// A k-d tree over 3-D points whose items are the points' indices.
pub(crate) struct PointTree {
    tree: ImmutableKdTree<f32, 3>,
    len: usize,
}

impl PointTree {
    /// Builds the tree; errors on non-finite coordinates (which a k-d tree cannot order).
    pub(crate) fn new(points: &[[f32; 3]], what: &'static str) -> crate::Result<Self> {
        if let Some(i) = points.iter().position(|p| !p.iter().all(|v| v.is_finite())) {
            return Err(crate::EvalError::invalid(
                what,
                format!("point {i} has a non-finite coordinate {:?}", points[i]),
            ));
        }
        let tree = ImmutableKdTree::new_from_slice(points).map_err(|e| {
            crate::EvalError::invalid(what, format!("cannot build a k-d tree of {} points: {e:?}", points.len()))
        })?;
        Ok(PointTree { tree, len: points.len() })
    }

    /// True when the tree holds no point.
    pub(crate) fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// Indices of the points within distance `radius` of `q` (inclusive), sorted ascending.
    pub(crate) fn within(&self, q: &[f32; 3], radius: f32) -> Vec<u32> {
        if self.len == 0 {
            return Vec::new();
        }
        let mut out: Vec<u32> = self
            .tree
            .query(q)
            .within::<SquaredEuclidean<f32>>(radius * radius)
            .unsorted()
            .execute()
            .into_iter()
            .map(|r| r.item)
            .collect();
        out.sort_unstable();
        out
    }

    /// Distance from `q` to the nearest point, with that point's index (`None` for an empty tree).
    pub(crate) fn nearest(&self, q: &[f32; 3]) -> Option<(f32, u32)> {
        if self.len == 0 {
            return None;
        }
        let r = self.tree.query(q).nearest_n::<SquaredEuclidean<f32>>(NonZeroUsize::MIN).execute();
        r.first().map(|r| (r.distance.sqrt(), r.item))
    }
}
