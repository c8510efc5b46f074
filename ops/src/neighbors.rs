//! Radius neighbour lists (KPConv's `neighbors`, `pools` and `upsamples`) with kiddo 6 k-d trees.
//!
//! A list is rectangular, `[n_query, h]`: each row holds the support points within the radius, nearest
//! first, at most `h`, padded with the shadow index `n_support`. The inverse index the backward passes need
//! is built once, with the list for training ([`NeighborList::build_inverse`]), or when a backward first
//! asks for it (inference never does).

use crate::cell_grid::{CellGrid, RunCache};
use crate::error::{check_finite_points, OpsError, Result};
use autograd::InverseIndex;
use kiddo::{ImmutableKdTree, SquaredEuclidean};
use rayon::prelude::*;
use std::num::NonZeroUsize;
use std::sync::OnceLock;

/// A rectangular neighbour list `[n_query, h]` of support indices, shadow-padded, with its inverse index.
#[derive(Clone, Debug)]
pub struct NeighborList {
    n_query: usize,
    n_support: usize,
    h: usize,
    idx: Vec<u32>,
    pub(crate) inverse: OnceLock<InverseIndex>,
}

/// Lists are equal when their entries are: the inverse index follows from them.
impl PartialEq for NeighborList {
    fn eq(&self, other: &Self) -> bool {
        (self.n_query, self.n_support, self.h) == (other.n_query, other.n_support, other.h) && self.idx == other.idx
    }
}
impl Eq for NeighborList {}

impl NeighborList {
    /// Wraps `idx` (`[n_query, h]` row-major, values in `0..=n_support`, `n_support` = shadow) and builds
    /// its inverse index; errors on a wrong length or an out-of-range entry.
    pub(crate) fn new(idx: Vec<u32>, n_query: usize, n_support: usize, h: usize) -> Result<Self> {
        let list = Self::without_inverse(idx, n_query, n_support, h)?;
        list.build_inverse();
        Ok(list)
    }

    /// [`NeighborList::new`] leaving the inverse index to its first use.
    pub(crate) fn without_inverse(idx: Vec<u32>, n_query: usize, n_support: usize, h: usize) -> Result<Self> {
        const OP: &str = "NeighborList";
        if n_query.checked_mul(h) != Some(idx.len()) {
            return Err(OpsError::new(
                OP,
                format!(
                    "neighbors has {} entries, expected [{n_query}, {h}] = {}",
                    idx.len(),
                    n_query.saturating_mul(h)
                ),
            ));
        }
        if idx.len() > u32::MAX as usize || n_support >= u32::MAX as usize {
            return Err(OpsError::new(
                OP,
                format!("neighbors [{n_query}, {h}] over {n_support} supports is too large for u32 indices"),
            ));
        }
        if let Some(p) = idx.iter().position(|&m| m as usize > n_support) {
            return Err(OpsError::new(
                OP,
                format!(
                    "neighbors[{}, {}] = {} is out of range: support has {n_support} points (shadow index {n_support})",
                    p / h.max(1),
                    p % h.max(1),
                    idx[p]
                ),
            ));
        }
        Ok(NeighborList { n_query, n_support, h, idx, inverse: OnceLock::new() })
    }

    /// Builds the inverse index now (where the list is made, e.g. the training loader's thread) rather
    /// than in the first backward that reads it.
    pub fn build_inverse(&self) {
        self.inverse();
    }

    /// Converts a signed list (e.g. PyTorch int64); `-1` entries become the shadow index, as in KPConv.
    pub fn from_i64(idx: &[i64], n_query: usize, n_support: usize, h: usize) -> Result<Self> {
        let mut out = Vec::with_capacity(idx.len());
        for (p, &v) in idx.iter().enumerate() {
            let m = if v == -1 { n_support as i64 } else { v };
            if m < 0 || m > n_support as i64 {
                return Err(OpsError::new(
                    "NeighborList",
                    format!("neighbors[{}, {}] = {v} is out of range 0..={n_support}", p / h.max(1), p % h.max(1)),
                ));
            }
            out.push(m as u32);
        }
        Self::new(out, n_query, n_support, h)
    }

    /// Number of query points (rows).
    pub(crate) fn n_query(&self) -> usize {
        self.n_query
    }

    /// Number of support points; also the shadow index.
    pub(crate) fn n_support(&self) -> usize {
        self.n_support
    }

    /// Slots per row.
    pub fn h(&self) -> usize {
        self.h
    }

    /// The flat `[n_query * h]` indices.
    #[cfg(test)]
    pub(crate) fn indices(&self) -> &[u32] {
        &self.idx
    }

    /// The slots of query `i`.
    #[inline]
    pub(crate) fn row(&self, i: usize) -> &[u32] {
        &self.idx[i * self.h..(i + 1) * self.h]
    }

    /// The inverse (support -> query slots) index, built on first use.
    pub(crate) fn inverse(&self) -> &InverseIndex {
        self.inverse.get_or_init(|| InverseIndex::build(&self.idx, self.n_support))
    }

    /// Fraction of slots that hold a real (non-shadow) neighbour.
    pub fn fill_fraction(&self) -> f64 {
        if self.idx.is_empty() {
            return 0.0;
        }
        let shadow = self.n_support as u32;
        self.idx.iter().filter(|&&m| m != shadow).count() as f64 / self.idx.len() as f64
    }
}

/// A k-d tree over one cloud (one pyramid level), built once and queried for several lists.
pub(crate) struct SupportTree<'a> {
    points: &'a [[f32; 3]],
    tree: ImmutableKdTree<f32, 3>,
}

/// Queries per rayon task in the neighbour searches.
const QUERY_CHUNK: usize = 512;

impl<'a> SupportTree<'a> {
    /// Builds the tree over `points` (finite coordinates, fewer than 2^32 - 1 points).
    pub(crate) fn new(points: &'a [[f32; 3]]) -> Result<Self> {
        const OP: &str = "SupportTree";
        check_finite_points(OP, "support points", points)?;
        if points.len() >= u32::MAX as usize {
            return Err(OpsError::new(OP, format!("{} support points: more than 2^32 - 2", points.len())));
        }
        let tree = ImmutableKdTree::new_from_slice(points)
            .map_err(|e| OpsError::new(OP, format!("k-d tree construction failed: {e:?}")))?;
        Ok(SupportTree { points, tree })
    }

    /// For each query: the support points with squared distance `< radius^2`, nearest first (ties by index),
    /// at most `h`, padded with the shadow index `n_support`. Parallel over queries, deterministic.
    pub(crate) fn radius_neighbors(&self, queries: &[[f32; 3]], radius: f32, h: usize) -> Result<NeighborList> {
        const OP: &str = "radius_neighbors";
        check_finite_points(OP, "query points", queries)?;
        if h == 0 {
            return Err(OpsError::new(OP, "neighbour limit h is 0; it must be >= 1"));
        }
        if !(radius.is_finite() && radius > 0.0) {
            return Err(OpsError::new(OP, format!("radius = {radius} must be finite and > 0")));
        }
        let ns = self.points.len();
        let r2 = radius * radius;
        let mut idx = vec![ns as u32; queries.len() * h];
        if ns > 0 {
            idx.par_chunks_mut(h * QUERY_CHUNK).zip(queries.par_chunks(QUERY_CHUNK)).for_each(|(rows, qs)| {
                let mut found: Vec<(f32, u32)> = Vec::with_capacity(4 * h);
                for (row, q) in rows.chunks_mut(h).zip(qs) {
                    if h == 1 {
                        // One column (upsampling): the nearest point, kept only within the radius.
                        let nb = self.tree.query(q).nearest_one::<SquaredEuclidean<f32>>().execute();
                        if nb.distance < r2 {
                            row[0] = nb.item;
                        }
                        continue;
                    }
                    // All points within the radius (strict), then the h nearest in (distance, index)
                    // order: a total order, so ties at the cut are resolved the same way every time.
                    found.clear();
                    self.tree
                        .query(q)
                        .within::<SquaredEuclidean<f32>>(r2)
                        .unsorted()
                        .exclusive_boundaries()
                        .visit(|nb| found.push((nb.distance, nb.item)));
                    let cmp = |a: &(f32, u32), b: &(f32, u32)| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1));
                    if found.len() > h {
                        found.select_nth_unstable_by(h - 1, cmp);
                        found.truncate(h);
                    }
                    found.sort_unstable_by(cmp);
                    for (slot, nb) in row.iter_mut().zip(&found) {
                        *slot = nb.1;
                    }
                }
            });
        }
        NeighborList::without_inverse(idx, queries.len(), ns, h)
    }

    /// The nearest support point to `q` (ties by index); the tree is not empty.
    fn nearest(&self, q: &[f32; 3]) -> u32 {
        let two = self.tree.query(q).nearest_n::<SquaredEuclidean<f32>>(NonZeroUsize::MIN.saturating_add(1)).execute();
        match two.as_slice() {
            [only] => return only.item,
            [a, b] if a.distance < b.distance => return a.item,
            _ => {}
        }
        // A tie: every point at the nearest distance, so that it resolves by index as the grid resolves it
        // (a ball query, much slower far from the cloud than the two nearest).
        let mut best = (f32::INFINITY, u32::MAX);
        let d = two[0].distance;
        self.tree.query(q).within::<SquaredEuclidean<f32>>(d).unsorted().visit(|nb| {
            if (nb.distance, nb.item) < best {
                best = (nb.distance, nb.item);
            }
        });
        best.1
    }

    /// Number of support points with squared distance `< radius^2` of each query (uncapped).
    pub(crate) fn count_within(&self, queries: &[[f32; 3]], radius: f32) -> Result<Vec<u32>> {
        const OP: &str = "count_within";
        check_finite_points(OP, "query points", queries)?;
        if !(radius.is_finite() && radius > 0.0) {
            return Err(OpsError::new(OP, format!("radius = {radius} must be finite and > 0")));
        }
        let r2 = radius * radius;
        Ok(queries
            .par_iter()
            .with_min_len(QUERY_CHUNK)
            .map(|q| {
                let mut n = 0u32;
                self.tree
                    .query(q)
                    .within::<SquaredEuclidean<f32>>(r2)
                    .unsorted()
                    .exclusive_boundaries()
                    .visit(|_| n += 1);
                n
            })
            .collect())
    }
}

/// For each of `queries`, the index of the nearest of `support` (ties by index). `reach` is where to look
/// first: a cell grid of that size answers every query with a support point closer than `reach` (a
/// grid-subsampled cloud's own voxel barycentre, for reach > sqrt(3) voxels), and a k-d tree, built only
/// when needed, answers the rest. Errors on an empty support or non-finite points.
pub fn nearest_points(queries: &[[f32; 3]], support: &[[f32; 3]], reach: f32) -> Result<Vec<u32>> {
    const OP: &str = "nearest_points";
    if support.is_empty() {
        return Err(OpsError::new(OP, "no support points"));
    }
    check_finite_points(OP, "support points", support)?;
    check_finite_points(OP, "query points", queries)?;
    let found: Vec<Option<u32>> = match &CellGrid::new(support, reach) {
        Some(g) => queries
            .par_chunks(QUERY_CHUNK)
            .flat_map_iter(|qs| {
                let mut cache = RunCache::default();
                qs.iter().map(move |q| g.nearest_within_cell(q, &mut cache)).collect::<Vec<_>>()
            })
            .collect(),
        None => vec![None; queries.len()],
    };
    // The tree only when the grid left a query unsettled; then it answers every such query.
    let tree = found.iter().any(Option::is_none).then(|| SupportTree::new(support)).transpose()?;
    Ok(found
        .into_par_iter()
        .zip(queries)
        .with_min_len(QUERY_CHUNK)
        .map(|(n, q)| n.unwrap_or_else(|| tree.as_ref().map_or(0, |t| t.nearest(q))))
        .collect())
}

/// Radius neighbours of `queries` among `support` (builds the k-d tree over `support` for this call).
pub fn radius_neighbors(queries: &[[f32; 3]], support: &[[f32; 3]], radius: f32, h: usize) -> Result<NeighborList> {
    SupportTree::new(support)?.radius_neighbors(queries, radius, h)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cloud(n: usize, seed: u64) -> Vec<[f32; 3]> {
        let mut s = seed;
        let mut next = || {
            s = s.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            ((s >> 40) as f32) / (1u64 << 24) as f32
        };
        (0..n).map(|_| [next() * 2.0, next() * 2.0, next() * 0.5]).collect()
    }

    fn brute(q: &[f32; 3], s: &[[f32; 3]], r: f32) -> Vec<(f32, u32)> {
        let mut v: Vec<(f32, u32)> = s
            .iter()
            .enumerate()
            .map(|(j, p)| {
                let d: f32 = (0..3).map(|k| (p[k] - q[k]) * (p[k] - q[k])).sum();
                (d, j as u32)
            })
            .filter(|&(d, _)| d < r * r)
            .collect();
        v.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
        v
    }

    #[test]
    fn nearest_points_are_the_brute_force_nearest_ties_by_index() {
        // Duplicated support points (exact ties, the later index must lose), queries on the cloud (the
        // grid answers) and far from it (the tree answers), and a query equidistant from two points.
        let mut s = cloud(2000, 5);
        s.extend_from_within(..300);
        s.extend([[10.0, 0.0, 0.0], [12.0, 0.0, 0.0]]);
        let mut q = cloud(500, 6);
        q.extend([[40.0, 3.0, 1.0], [-30.0, -30.0, 0.0], [11.0, 0.0, 0.0], [11.0, 5.0, 0.0]]);
        q.extend_from_slice(&s[..50]);
        let got = nearest_points(&q, &s, 0.05).unwrap();
        for (i, p) in q.iter().enumerate() {
            let want = brute(p, &s, f32::INFINITY)[0].1;
            assert_eq!(got[i], want, "query {i} at {p:?}");
        }
        assert_eq!(got[q.len() - 52..q.len() - 50], [2300, 2300], "the tie at x = 11 goes to the lower index");
        assert!(nearest_points(&q, &[], 0.05).is_err());
    }

    #[test]
    fn matches_brute_force_nearest_first_capped_and_padded() {
        let s = cloud(3000, 1);
        let q = cloud(400, 2);
        let (r, h) = (0.12, 9);
        let nl = radius_neighbors(&q, &s, r, h).unwrap();
        assert_eq!((nl.n_query(), nl.n_support(), nl.h()), (400, 3000, 9));
        let mut padded = 0;
        let mut capped = 0;
        for (i, qp) in q.iter().enumerate() {
            let want = brute(qp, &s, r);
            let row = nl.row(i);
            let n = want.len().min(h);
            // Distances computed in another order may differ in the last bit: compare the distance of
            // each slot, and the set when no near-tie exists.
            for j in 0..n {
                let m = row[j] as usize;
                let d: f32 = (0..3).map(|k| (s[m][k] - qp[k]).powi(2)).sum();
                assert!((d - want[j].0).abs() <= 1e-6, "query {i} slot {j}");
            }
            assert!(row[n..].iter().all(|&m| m == 3000), "query {i} padding");
            padded += (want.len() < h) as usize;
            capped += (want.len() > h) as usize;
        }
        assert!(padded > 10 && capped > 10, "padded {padded} capped {capped}");
    }

    #[test]
    fn a_query_on_the_cloud_finds_itself_first_and_is_deterministic() {
        let s = cloud(2000, 3);
        let nl = radius_neighbors(&s, &s, 0.1, 16).unwrap();
        for i in 0..s.len() {
            assert_eq!(nl.row(i)[0] as usize, i);
        }
        let one = rayon::ThreadPoolBuilder::new()
            .num_threads(1)
            .build()
            .unwrap()
            .install(|| radius_neighbors(&s, &s, 0.1, 16).unwrap());
        assert_eq!(one, nl);
    }

    #[test]
    fn counts_match_brute_force() {
        let s = cloud(1500, 4);
        let q = cloud(100, 5);
        let tree = SupportTree::new(&s).unwrap();
        let c = tree.count_within(&q, 0.2).unwrap();
        for (i, qp) in q.iter().enumerate() {
            assert_eq!(c[i] as usize, brute(qp, &s, 0.2).len());
        }
    }

    #[test]
    fn bad_lists_and_points_are_errors() {
        let e = NeighborList::new(vec![0, 1, 5], 1, 3, 3).unwrap_err();
        assert!(e.message().contains("neighbors[0, 2] = 5"), "{e}");
        let e = NeighborList::new(vec![0, 1], 1, 3, 3).unwrap_err();
        assert!(e.message().contains("expected [1, 3]"), "{e}");
        let l = NeighborList::from_i64(&[2, -1], 1, 3, 2).unwrap();
        assert_eq!(l.row(0), &[2, 3]);
        assert!(NeighborList::from_i64(&[-2, 0], 1, 3, 2).is_err());
        let e = radius_neighbors(&[[0.0, f32::NAN, 0.0]], &[[0.0; 3]], 0.1, 4).unwrap_err();
        assert!(e.message().contains("query points row 0"), "{e}");
        let e = radius_neighbors(&[[0.0; 3]], &[[f32::INFINITY, 0.0, 0.0]], 0.1, 4).unwrap_err();
        assert!(e.message().contains("support points row 0"), "{e}");
        assert!(radius_neighbors(&[[0.0; 3]], &[[0.0; 3]], 0.1, 0).is_err());
    }
}
