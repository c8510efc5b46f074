//! A uniform grid over one cloud for searches within one cell's reach: radius neighbour lists with a
//! radius up to the cell size, and the nearest point when it lies closer than the cell size.
//!
//! A grid-subsampled cloud holds at most one point per subsampling voxel, so a cell of a few voxels holds
//! a bounded handful: the 27 cells around a query are the whole search, with no tree to descend. Point
//! indices are sorted by (x, y) column, then z cell, with a dense table of where each column starts, so
//! the three cells of one column are one run found by a binary search in that short column, and a query
//! reads 9 runs. The squared distance is `dx*dx + dy*dy + dz*dz` in f32, left to right, the
//! arithmetic of the k-d tree's scalar path, and candidates are ordered by (distance, index): the lists
//! are those of [`crate::neighbors`]'s k-d tree, bit for bit, on every host.

use crate::error::{OpsError, Result};
use crate::neighbors::NeighborList;
use rayon::prelude::*;

/// The most (x, y) columns a grid's table may hold (16 MiB of offsets); a wider cloud gets none.
const MAX_COLUMNS: usize = 1 << 22;
/// The cell is this much wider than the radius it serves, so that rounding in the cell coordinates
/// (f64) and in the f32 distances cannot hide a point in a farther cell.
const CELL_MARGIN: f64 = 1.001;
/// Queries per rayon task.
const QUERY_CHUNK: usize = 512;
/// Candidates whose distances are computed at once: one vector register's worth on every x86-64 host,
/// two of SSE2's (the arithmetic of each lane is the scalar one, so the bits do not change).
const LANES: usize = 8;

/// Points bucketed by a uniform grid of one cell size.
pub(crate) struct CellGrid<'a> {
    points: &'a [[f32; 3]],
    inv_cell: f64,
    /// The smallest cell coordinate of the cloud on each axis.
    origin: [i64; 3],
    /// Columns along x and y.
    extent: [i64; 2],
    /// `columns[c]..columns[c + 1]`: column `c`'s occupied cells in `cells` (x-major, then y).
    columns: Vec<u32>,
    /// Each occupied cell's z coordinate and first slot in `order`, by (column, z), with one closing
    /// entry after the last (its slot is `order.len()`), so a cell's slots end where the next one's start.
    cells: Vec<(i32, u32)>,
    /// Point indices sorted by (column, z cell, index).
    order: Vec<u32>,
    /// The points' x, y and z in `order`'s order, one axis per vector (for reading a run [`LANES`] at a
    /// time), each padded with [`LANES`] unreachable points so that a run's last lanes stay in bounds.
    axes: [Vec<f32>; 3],
}

/// The cell coordinates of `p` at `inv_cell` cells per metre, when they fit in an i32 with room for the
/// neighbouring cells.
fn cell_of(p: &[f32; 3], inv_cell: f64) -> Option<[i64; 3]> {
    let mut c = [0i64; 3];
    for a in 0..3 {
        let v = (p[a] as f64 * inv_cell).floor();
        if v.is_nan() || v.abs() >= (1u64 << 30) as f64 {
            return None;
        }
        c[a] = v as i64;
    }
    Some(c)
}

/// The squared distance between `a` and `b`, in the k-d tree's order of operations.
#[inline]
fn squared_distance(a: &[f32; 3], b: &[f32; 3]) -> f32 {
    let (dx, dy, dz) = (a[0] - b[0], a[1] - b[1], a[2] - b[2]);
    dx * dx + dy * dy + dz * dz
}

/// The (distance, index) order of candidates: total, so ties resolve the same way every time.
#[inline]
fn by_distance_then_index(a: &(f32, u32), b: &(f32, u32)) -> std::cmp::Ordering {
    a.0.total_cmp(&b.0).then(a.1.cmp(&b.1))
}

impl<'a> CellGrid<'a> {
    /// Buckets `points` for searches of radius up to `reach`; `None` for an empty or non-finite cloud,
    /// or one wider than the column table holds, where a k-d tree serves instead.
    pub(crate) fn new(points: &'a [[f32; 3]], reach: f32) -> Option<Self> {
        if points.is_empty() || !(reach.is_finite() && reach > 0.0) || points.len() >= u32::MAX as usize {
            return None;
        }
        let inv_cell = 1.0 / (reach as f64 * CELL_MARGIN);
        let cells_of: Vec<[i64; 3]> =
            points.par_iter().with_min_len(4096).map(|p| cell_of(p, inv_cell)).collect::<Option<_>>()?;
        let (mut lo, mut hi) = ([i64::MAX; 3], [i64::MIN; 3]);
        for c in &cells_of {
            for a in 0..3 {
                lo[a] = lo[a].min(c[a]);
                hi[a] = hi[a].max(c[a]);
            }
        }
        let extent = [hi[0] - lo[0] + 1, hi[1] - lo[1] + 1];
        let n_columns = (extent[0] as u64).checked_mul(extent[1] as u64)?;
        if n_columns > MAX_COLUMNS as u64 {
            return None;
        }
        let column = |c: &[i64; 3]| ((c[0] - lo[0]) * extent[1] + (c[1] - lo[1])) as u32;
        let mut order: Vec<u32> = (0..points.len() as u32).collect();
        order.par_sort_unstable_by_key(|&i| {
            let c = &cells_of[i as usize];
            (column(c), c[2], i)
        });
        let mut columns = vec![0u32; n_columns as usize + 1];
        let mut cells: Vec<(i32, u32)> = Vec::new();
        let mut last = None;
        for (slot, &i) in order.iter().enumerate() {
            let c = &cells_of[i as usize];
            let id = (column(c), c[2]);
            if last != Some(id) {
                last = Some(id);
                columns[id.0 as usize + 1] += 1;
                cells.push((c[2] as i32, slot as u32));
            }
        }
        cells.push((i32::MAX, order.len() as u32));
        for k in 1..columns.len() {
            columns[k] += columns[k - 1];
        }
        let axis = |a: usize| {
            let mut v: Vec<f32> = order.iter().map(|&i| points[i as usize][a]).collect();
            v.resize(order.len() + LANES, f32::INFINITY);
            v
        };
        let axes = [axis(0), axis(1), axis(2)];
        Some(CellGrid { points, inv_cell, origin: lo, extent, columns, cells, order, axes })
    }

    /// The slots in `order` of the 27 cells around cell `c`, as 9 (x, y) column runs (empty runs for
    /// columns beyond the cloud).
    fn runs(&self, c: [i64; 3]) -> [(usize, usize); 9] {
        let mut runs = [(0, 0); 9];
        let mut n = 0;
        for dx in -1..=1 {
            for dy in -1..=1 {
                let (x, y) = (c[0] + dx - self.origin[0], c[1] + dy - self.origin[1]);
                if (0..self.extent[0]).contains(&x) && (0..self.extent[1]).contains(&y) {
                    let col = (x * self.extent[1] + y) as usize;
                    let (a, b) = (self.columns[col] as usize, self.columns[col + 1] as usize);
                    let column = &self.cells[a..b];
                    let z = c[2];
                    let first = column.partition_point(|&(v, _)| (v as i64) < z - 1);
                    let last = first + column[first..].partition_point(|&(v, _)| (v as i64) <= z + 1);
                    runs[n] = (self.cells[a + first].1 as usize, self.cells[a + last].1 as usize);
                }
                n += 1;
            }
        }
        runs
    }

    /// Calls `f(distances², indices)` for the points in the 27 cells around `q`, up to [`LANES`] at a
    /// time (none when `q` lies outside the i32 cell range).
    fn visit_around(&self, q: &[f32; 3], cache: &mut RunCache, mut f: impl FnMut(&[f32], &[u32])) {
        let Some(c) = cell_of(q, self.inv_cell) else {
            return;
        };
        if cache.cell != Some(c) {
            cache.cell = Some(c);
            cache.runs = self.runs(c);
        }
        let [xs, ys, zs] = &self.axes;
        for &(a, b) in &cache.runs {
            for s in (a..b).step_by(LANES) {
                // A whole vector of lanes, the ones past the run read and left out (the padding keeps
                // the last run's in bounds).
                let (x, y, z) = (&xs[s..s + LANES], &ys[s..s + LANES], &zs[s..s + LANES]);
                let mut d = [0f32; LANES];
                for l in 0..LANES {
                    d[l] = squared_distance(q, &[x[l], y[l], z[l]]);
                }
                let n = LANES.min(b - s);
                f(&d[..n], &self.order[s..s + n]);
            }
        }
    }

    /// For each query: the points with squared distance `< radius^2`, nearest first (ties by index), at
    /// most `h`, padded with the shadow index; `h = 1` keeps the nearest within the radius. `radius` must
    /// be within the grid's reach (an error otherwise). The same lists as the k-d tree's.
    pub(crate) fn radius_neighbors(&self, queries: &[[f32; 3]], radius: f32, h: usize) -> Result<NeighborList> {
        const OP: &str = "radius_neighbors";
        if h == 0 {
            return Err(OpsError::new(OP, "neighbour limit h is 0; it must be >= 1"));
        }
        if !(radius.is_finite() && radius > 0.0 && radius as f64 * self.inv_cell * CELL_MARGIN <= 1.0 + 1e-9) {
            return Err(OpsError::new(OP, format!("radius = {radius} is beyond the grid's cell")));
        }
        let ns = self.points.len();
        let r2 = radius * radius;
        let mut idx = vec![ns as u32; queries.len() * h];
        idx.par_chunks_mut(h * QUERY_CHUNK).zip(queries.par_chunks(QUERY_CHUNK)).for_each(|(rows, qs)| {
            let mut cache = RunCache::default();
            // (distance bits, index) in one u64: a squared distance is never negative, and the bits of
            // non-negative floats sort as the floats do, so this is the (distance, index) order.
            let mut found: Vec<u64> = vec![0; 4 * h + LANES];
            for (row, q) in rows.chunks_mut(h).zip(qs) {
                // Every candidate is written; the count moves past it only when it lies within the radius (no branch).
                let mut len = 0;
                // A query beyond the cloud's columns is more than a cell from every point: no neighbour.
                self.visit_around(q, &mut cache, |ds, is| {
                    if len + LANES > found.len() {
                        found.resize(2 * found.len(), 0);
                    }
                    for (&d, &i) in ds.iter().zip(is) {
                        found[len] = ((d.to_bits() as u64) << 32) | i as u64;
                        len += usize::from(d < r2);
                    }
                });
                let mut kept = &mut found[..len];
                if kept.len() > h {
                    kept.select_nth_unstable(h - 1);
                    kept = &mut kept[..h];
                }
                kept.sort_unstable();
                for (slot, nb) in row.iter_mut().zip(kept.iter()) {
                    *slot = *nb as u32;
                }
            }
        });
        NeighborList::without_inverse(idx, queries.len(), ns, h)
    }

    /// The nearest point to `q` (ties by index) when it is certainly the nearest of the whole cloud:
    /// closer than one cell (every point beyond the 27 cells is at least a cell away); `None` otherwise.
    pub(crate) fn nearest_within_cell(&self, q: &[f32; 3], cache: &mut RunCache) -> Option<u32> {
        // A cell's width less the margin, squared: below it nothing outside the 27 cells can be closer.
        let sure = (1.0 / self.inv_cell / CELL_MARGIN) as f32;
        let mut best = (sure * sure, u32::MAX);
        self.visit_around(q, cache, |ds, is| {
            for (&d, &i) in ds.iter().zip(is) {
                if by_distance_then_index(&(d, i), &best).is_lt() {
                    best = (d, i);
                }
            }
        });
        (best.1 != u32::MAX).then_some(best.1)
    }
}

/// The runs of the last query's cell: consecutive queries of a grid-subsampled cloud often share it.
#[derive(Default)]
pub(crate) struct RunCache {
    cell: Option<[i64; 3]>,
    runs: [(usize, usize); 9],
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::grid_subsample::grid_subsample_points;
    use crate::neighbors::radius_neighbors;

    fn cloud(n: usize, seed: u64, scale: f32) -> Vec<[f32; 3]> {
        let mut s = seed;
        let mut next = || {
            s = s.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            ((s >> 40) as f32) / (1u64 << 24) as f32
        };
        (0..n).map(|_| [(next() - 0.5) * scale, (next() - 0.5) * scale, next() * 0.2 * scale]).collect()
    }

    #[test]
    fn lists_are_the_k_d_trees_bit_for_bit() {
        // A subsampled cloud, far-off queries, points exactly on cell borders, duplicate points.
        let mut s = grid_subsample_points(&cloud(20_000, 1, 8.0), 0.1).unwrap();
        s.extend([[0.25, 0.25, 0.25], [0.25, 0.25, 0.25], [-0.25, 0.0, 0.5]]);
        let mut q = cloud(3000, 2, 9.0);
        q.extend_from_slice(&s[..500]);
        q.extend([[0.25, 0.25, 0.25], [100.0, 0.0, 0.0]]);
        for (r, h) in [(0.25f32, 16usize), (0.25, 1), (0.5, 40), (0.1, 3)] {
            let grid = CellGrid::new(&s, r).unwrap();
            assert_eq!(
                grid.radius_neighbors(&q, r, h).unwrap(),
                radius_neighbors(&q, &s, r, h).unwrap(),
                "r {r} h {h}"
            );
            // A smaller radius on the same grid.
            assert_eq!(grid.radius_neighbors(&q, r * 0.7, h).unwrap(), radius_neighbors(&q, &s, r * 0.7, h).unwrap());
        }
        let grid = CellGrid::new(&s, 0.25).unwrap();
        let one = rayon::ThreadPoolBuilder::new().num_threads(1).build().unwrap();
        assert_eq!(
            one.install(|| grid.radius_neighbors(&q, 0.25, 9).unwrap()),
            grid.radius_neighbors(&q, 0.25, 9).unwrap()
        );
        assert!(grid.radius_neighbors(&q, 0.3, 9).is_err(), "a radius beyond the cell");
        assert!(grid.radius_neighbors(&q, 0.2, 0).is_err());
    }

    #[test]
    fn runs_of_any_length_against_the_vector_width_give_the_trees_lists() {
        // One cell holding 1..=3 vectors' worth of points and a few over: the last lanes of a run, and
        // of the cloud (its padding), must neither be lost nor reported.
        for n in [1, LANES - 1, LANES, LANES + 1, 2 * LANES + 3] {
            let s: Vec<[f32; 3]> = (0..n).map(|i| [0.01 * i as f32, 0.02, 0.03]).collect();
            let q = [[0.0, 0.0, 0.0], [0.05, 0.02, 0.03], [0.3, 0.3, 0.3]];
            let grid = CellGrid::new(&s, 0.4).unwrap();
            assert_eq!(grid.radius_neighbors(&q, 0.4, n + 2).unwrap(), radius_neighbors(&q, &s, 0.4, n + 2).unwrap());
            let mut cache = RunCache::default();
            assert_eq!(
                grid.nearest_within_cell(&[0.01 * (n - 1) as f32 + 0.004, 0.02, 0.03], &mut cache),
                Some(n as u32 - 1)
            );
        }
    }

    #[test]
    fn nearest_is_the_brute_force_nearest_or_none() {
        let s = grid_subsample_points(&cloud(10_000, 3, 6.0), 0.2).unwrap();
        let q = cloud(2000, 4, 9.0);
        let grid = CellGrid::new(&s, 0.4).unwrap();
        let mut cache = RunCache::default();
        let (mut sure, mut unsure) = (0, 0);
        for p in &q {
            let brute = (0..s.len() as u32)
                .map(|i| (squared_distance(p, &s[i as usize]), i))
                .min_by(by_distance_then_index)
                .unwrap();
            match grid.nearest_within_cell(p, &mut cache) {
                Some(i) => {
                    assert_eq!(i, brute.1);
                    sure += 1;
                }
                None => {
                    assert!(brute.0.sqrt() >= 0.39, "missed a point {} away", brute.0.sqrt());
                    unsure += 1;
                }
            }
        }
        assert!(sure > 500 && unsure > 100, "sure {sure} unsure {unsure}");
    }

    #[test]
    fn clouds_beyond_the_key_range_get_no_grid() {
        assert!(CellGrid::new(&[[0.0, 0.0, 0.0], [1e4, 1e4, 0.0]], 1.0).is_none(), "10^8 columns");
        assert!(CellGrid::new(&[[0.0, 0.0, 0.0], [1e4, 0.0, 1e4]], 1.0).is_some(), "a tall cloud is narrow");
        assert!(CellGrid::new(&[], 1.0).is_none());
        assert!(CellGrid::new(&[[0.0; 3]], 0.0).is_none());
        let g = CellGrid::new(&[[0.0; 3]], 1.0).unwrap();
        assert_eq!(g.radius_neighbors(&[[1e9, 0.0, 0.0]], 1.0, 2).unwrap().row(0), &[1, 1]);
        assert_eq!(g.nearest_within_cell(&[1e9, 0.0, 0.0], &mut RunCache::default()), None);
    }
}
