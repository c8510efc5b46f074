//! The multi-scale pyramid of one cloud: points per layer and the neighbour lists the network reads
//! (`neighbors[l]`, `pools[l]`, `upsamples[l]`), built outside the tape.
//!
//! Layer `l` has grid size `dl_l = dl_0 * 2^l` and conv radius `r_l = conv_radius * dl_l`:
//! - `neighbors[l]`: layer-l points -> layer-l points within `r_l`, `H_l` nearest;
//! - `pools[l]`: layer-(l+1) points -> layer-l points within `r_l` (the fine radius), `H_l` nearest;
//! - `upsamples[l]`: layer-l points -> the nearest layer-(l+1) point within `2 r_l` (one column).

use crate::cell_grid::{CellGrid, RunCache};
use crate::error::{check_finite_points, OpsError, Result};
use crate::grid_subsample::grid_subsample_points;
use crate::neighbors::{NeighborList, SupportTree};
use rayon::prelude::*;

/// Sizes of the pyramid (KPConv's SemanticKITTI settings by default, neighbour limits to calibrate).
#[derive(Clone, Debug, PartialEq)]
pub struct PyramidConfig {
    /// Number of layers L.
    pub layers: usize,
    /// Grid size of layer 0, metres (the input subsampling).
    pub first_dl: f32,
    /// Conv (neighbour) radius in grid cells: `r_l = conv_radius * dl_l`.
    pub conv_radius: f32,
    /// Kernel point influence extent in grid cells: `sigma_l = kp_extent * dl_l`.
    pub kp_extent: f32,
    /// Neighbour limit H per layer (`neighbors[l]` and `pools[l]` keep the `H_l` nearest).
    pub neighbor_limits: Vec<usize>,
}

impl Default for PyramidConfig {
    /// 5 layers, dl_0 = 0.06 m, radius 2.5 cells, extent 1.2 cells; the limits are the 90th percentiles
    /// calibrated on the SemanticKITTI sample scans of sequence 00 (see `calibrate_neighbor_limits`).
    fn default() -> Self {
        PyramidConfig {
            layers: 5,
            first_dl: 0.06,
            conv_radius: 2.5,
            kp_extent: 1.2,
            neighbor_limits: DEFAULT_LIMITS.to_vec(),
        }
    }
}

/// p90 neighbour counts of layers 0..5 on the six SemanticKITTI sample scans 00/000000-000005 (whole scans
/// subsampled at 0.06 m, ~82k points each); the `sample_scans` test recomputes and checks them.
pub const DEFAULT_LIMITS: [usize; 5] = [18, 27, 29, 31, 31];

impl PyramidConfig {
    /// Grid size of layer `l`.
    pub(crate) fn dl(&self, l: usize) -> f32 {
        self.first_dl * (1u64 << l) as f32
    }

    /// Conv radius of layer `l`.
    pub fn radius(&self, l: usize) -> f32 {
        self.conv_radius * self.dl(l)
    }

    /// Kernel point extent (sigma) of layer `l`.
    pub fn sigma(&self, l: usize) -> f32 {
        self.kp_extent * self.dl(l)
    }

    /// Checks the sizes (layers >= 1, positive finite lengths); `need_limits` also checks one limit >= 1
    /// per layer.
    pub(crate) fn validate(&self, need_limits: bool) -> Result<()> {
        const OP: &str = "PyramidConfig";
        if !(1..=16).contains(&self.layers) {
            return Err(OpsError::new(OP, format!("layers = {} must be in 1..=16", self.layers)));
        }
        for (name, v) in [("first_dl", self.first_dl), ("conv_radius", self.conv_radius), ("kp_extent", self.kp_extent)]
        {
            if !(v.is_finite() && v > 0.0) {
                return Err(OpsError::new(OP, format!("{name} = {v} must be finite and > 0")));
            }
        }
        if need_limits && (self.neighbor_limits.len() != self.layers || self.neighbor_limits.contains(&0)) {
            return Err(OpsError::new(
                OP,
                format!(
                    "neighbor_limits {:?} must hold one limit >= 1 per layer ({} layers)",
                    self.neighbor_limits, self.layers
                ),
            ));
        }
        Ok(())
    }
}

/// The points of every layer: layer 0 as given (already subsampled at `first_dl`), layer l+1 the grid
/// subsampling of layer l at `dl_{l+1}`.
pub fn layer_points(points: Vec<[f32; 3]>, cfg: &PyramidConfig) -> Result<Vec<Vec<[f32; 3]>>> {
    cfg.validate(false)?;
    if points.is_empty() {
        return Err(OpsError::new("pyramid", "layer-0 points is empty (a scan with no points)"));
    }
    let mut layers = vec![points];
    for l in 1..cfg.layers {
        let next = grid_subsample_points(&layers[l - 1], cfg.dl(l))?;
        layers.push(next);
    }
    Ok(layers)
}

/// The pyramid of one cloud: points per layer and its neighbour, pooling and upsampling lists.
#[derive(Clone, Debug)]
pub struct Pyramid {
    /// Points of each layer, `[L][N_l]`.
    pub points: Vec<Vec<[f32; 3]>>,
    /// `neighbors[l]`: `[N_l, H_l]` over layer l.
    pub neighbors: Vec<NeighborList>,
    /// `pools[l]`: `[N_{l+1}, H_l]` over layer l (L - 1 lists).
    pub pools: Vec<NeighborList>,
    /// `upsamples[l]`: `[N_l, 1]` over layer l+1 (L - 1 lists).
    pub upsamples: Vec<NeighborList>,
}

impl Pyramid {
    /// Builds the pyramid from the layer-0 points (grid-subsampled at `cfg.first_dl` by the caller), with
    /// the inverse indices a backward pass reads.
    pub fn build(points: Vec<[f32; 3]>, cfg: &PyramidConfig) -> Result<Self> {
        Self::build_with(points, cfg, true)
    }

    /// [`Pyramid::build`] for a forward pass alone: the lists leave their inverse indices to a first
    /// backward, which inference never runs.
    pub fn build_for_inference(points: Vec<[f32; 3]>, cfg: &PyramidConfig) -> Result<Self> {
        Self::build_with(points, cfg, false)
    }

    fn build_with(points: Vec<[f32; 3]>, cfg: &PyramidConfig, inverse: bool) -> Result<Self> {
        cfg.validate(true)?;
        let points = layer_points(points, cfg)?;
        // One search structure per layer, at its conv radius: layer l's serves neighbors[l] and pools[l]
        // (radius r_l), and, as r_{l+1} = 2 r_l, layer l+1's serves upsamples[l].
        let search: Vec<LayerSearch> = (0..cfg.layers)
            .into_par_iter()
            .map(|l| LayerSearch::new(&points[l], cfg.radius(l)))
            .collect::<Result<_>>()?;
        let nl = cfg.layers;
        // One job per list, all independent once the structures exist; each list also runs its queries in
        // parallel. Collected in job order, so the layout is fixed.
        let lists: Vec<NeighborList> = (0..3 * nl - 2)
            .into_par_iter()
            .map(|job| {
                let list = if job < nl {
                    let l = job;
                    search[l].radius_neighbors(&points[l], cfg.radius(l), cfg.neighbor_limits[l])
                } else if job < 2 * nl - 1 {
                    let l = job - nl;
                    search[l].radius_neighbors(&points[l + 1], cfg.radius(l), cfg.neighbor_limits[l])
                } else {
                    let l = job - (2 * nl - 1);
                    upsample_list(&points[l], &points[l + 1], cfg.dl(l + 1), 2.0 * cfg.radius(l), &search[l + 1])
                }?;
                if inverse {
                    list.build_inverse();
                }
                Ok(list)
            })
            .collect::<Result<_>>()?;
        let mut it = lists.into_iter();
        let neighbors = it.by_ref().take(nl).collect();
        let pools = it.by_ref().take(nl - 1).collect();
        let upsamples = it.collect();
        drop(search);
        Ok(Pyramid { points, neighbors, pools, upsamples })
    }

    /// Number of layers.
    pub fn layers(&self) -> usize {
        self.points.len()
    }

    /// Points per layer.
    pub fn sizes(&self) -> Vec<usize> {
        self.points.iter().map(Vec::len).collect()
    }
}

/// `upsamples[l]`: each `fine` point's nearest `coarse` point within `radius` (one column, the shadow
/// where none is), the list `search.radius_neighbors(fine, radius, 1)` gives. A grid of the coarse
/// layer's own voxel size `dl` settles most queries from the few points of the 27 voxels around them
/// (a fine point's own voxel holds the barycentre it went into, under sqrt(3) voxels away, and usually
/// the nearest within one); the rest go to the radius search, whose 27 cells span 2.5 voxels each.
fn upsample_list(
    fine: &[[f32; 3]],
    coarse: &[[f32; 3]],
    dl: f32,
    radius: f32,
    search: &LayerSearch,
) -> Result<NeighborList> {
    // At most half the radius, so that a settled nearest lies within it whatever the rounding.
    let Some(grid) = CellGrid::new(coarse, dl.min(0.5 * radius)) else {
        return search.radius_neighbors(fine, radius, 1);
    };
    let grid = &grid;
    let mut idx: Vec<u32> = fine
        .par_chunks(QUERY_CHUNK)
        .flat_map_iter(|qs| {
            let mut cache = RunCache::default();
            qs.iter().map(move |q| grid.nearest_within_cell(q, &mut cache).unwrap_or(u32::MAX)).collect::<Vec<_>>()
        })
        .collect();
    let open: Vec<usize> = (0..idx.len()).filter(|&i| idx[i] == u32::MAX).collect();
    let rest = search.radius_neighbors(&open.iter().map(|&i| fine[i]).collect::<Vec<_>>(), radius, 1)?;
    for (k, &i) in open.iter().enumerate() {
        idx[i] = rest.row(k)[0];
    }
    NeighborList::without_inverse(idx, fine.len(), coarse.len(), 1)
}

/// Queries per rayon task of the upsample lists.
const QUERY_CHUNK: usize = 512;

/// One layer's radius search: the cell grid, or the k-d tree where the grid's column table cannot span the
/// cloud (over 2^22 columns of one radius). Both give the same lists.
enum LayerSearch<'a> {
    Grid(CellGrid<'a>),
    Tree(SupportTree<'a>),
}

impl<'a> LayerSearch<'a> {
    /// The search over `points` for radii up to `reach`.
    fn new(points: &'a [[f32; 3]], reach: f32) -> Result<Self> {
        check_finite_points("pyramid", "layer points", points)?;
        Ok(match CellGrid::new(points, reach) {
            Some(g) => LayerSearch::Grid(g),
            None => LayerSearch::Tree(SupportTree::new(points)?),
        })
    }

    /// See [`SupportTree::radius_neighbors`].
    fn radius_neighbors(&self, queries: &[[f32; 3]], radius: f32, h: usize) -> Result<NeighborList> {
        match self {
            LayerSearch::Grid(g) => g.radius_neighbors(queries, radius, h),
            LayerSearch::Tree(t) => t.radius_neighbors(queries, radius, h),
        }
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use crate::neighbors::radius_neighbors;

    /// A LiDAR-like cloud: a ground plane and a few walls, points about 3 cm apart.
    pub(crate) fn scene(seed: u64) -> Vec<[f32; 3]> {
        let mut s = seed;
        let mut next = move || {
            s = s.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            ((s >> 40) as f32) / (1u64 << 24) as f32
        };
        let mut v = Vec::new();
        for _ in 0..60_000 {
            v.push([next() * 12.0, next() * 12.0, 0.02 * next()]);
        }
        for w in 0..3 {
            for _ in 0..8000 {
                v.push([2.0 + 3.0 * w as f32 + 0.02 * next(), next() * 6.0, next() * 2.5]);
            }
        }
        v
    }

    #[test]
    fn upsample_lists_settle_far_queries_by_the_radius_search() {
        // Coarse points 1 apart; fine queries near one (the voxel grid settles them), between two at
        // equal distance (a tie: the lower index), 3 away (the radius search), and two beyond the radius.
        let coarse = [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [5.0, 5.0, 5.0]];
        let fine = [[0.05, 0.0, 0.0], [0.5, 0.0, 0.0], [1.0, 3.0, 0.0], [1.0, 0.0, 4.5], [20.0, 0.0, 0.0]];
        let search = LayerSearch::new(&coarse, 4.0).unwrap();
        let list = upsample_list(&fine, &coarse, 0.5, 4.0, &search).unwrap();
        assert_eq!(list.indices(), &[0, 0, 1, 3, 3]);
        assert_eq!(list, radius_neighbors(&fine, &coarse, 4.0, 1).unwrap());
    }

    #[test]
    fn pyramid_layers_and_lists_have_the_documented_shapes() {
        let cfg = PyramidConfig { neighbor_limits: vec![20, 22, 24, 26, 28], ..Default::default() };
        let p0 = grid_subsample_points(&scene(1), cfg.first_dl).unwrap();
        let pyr = Pyramid::build(p0.clone(), &cfg).unwrap();
        let lazy = Pyramid::build_for_inference(p0.clone(), &cfg).unwrap();
        assert!(pyr.neighbors.iter().chain(&pyr.pools).all(|l| l.inverse.get().is_some()), "built for a backward");
        assert!(lazy.neighbors.iter().chain(&lazy.pools).all(|l| l.inverse.get().is_none()), "left to a backward");
        assert_eq!((&lazy.points, &lazy.neighbors, &lazy.pools), (&pyr.points, &pyr.neighbors, &pyr.pools));
        assert_eq!(lazy.pools[0].inverse(), pyr.pools[0].inverse(), "built on first use");
        let sizes = pyr.sizes();
        assert_eq!(sizes.len(), 5);
        assert_eq!(sizes[0], p0.len());
        assert!(sizes.windows(2).all(|w| w[1] < w[0]), "{sizes:?}");
        for l in 0..5 {
            let nb = &pyr.neighbors[l];
            assert_eq!((nb.n_query(), nb.n_support(), nb.h()), (sizes[l], sizes[l], cfg.neighbor_limits[l]));
            // Each point is its own nearest neighbour.
            assert!((0..sizes[l]).all(|i| nb.row(i)[0] as usize == i));
            if l + 1 < 5 {
                assert_eq!(pyr.points[l + 1], grid_subsample_points(&pyr.points[l], cfg.dl(l + 1)).unwrap());
                let pl = &pyr.pools[l];
                assert_eq!((pl.n_query(), pl.n_support(), pl.h()), (sizes[l + 1], sizes[l], cfg.neighbor_limits[l]));
                assert_eq!(
                    pl,
                    &radius_neighbors(&pyr.points[l + 1], &pyr.points[l], cfg.radius(l), cfg.neighbor_limits[l])
                        .unwrap()
                );
                let up = &pyr.upsamples[l];
                assert_eq!((up.n_query(), up.n_support(), up.h()), (sizes[l], sizes[l + 1], 1));
                // The nearest coarse point always exists within 2 r_l.
                assert!(up.indices().iter().all(|&m| (m as usize) < sizes[l + 1]));
                let by_tree = radius_neighbors(&pyr.points[l], &pyr.points[l + 1], 2.0 * cfg.radius(l), 1).unwrap();
                assert_eq!(up, &by_tree, "layer {l}: the k-d tree's list, ties by index");
                for i in (0..sizes[l]).step_by(97) {
                    let q = pyr.points[l][i];
                    let d = |m: usize| (0..3).map(|a| (pyr.points[l + 1][m][a] - q[a]).powi(2)).sum::<f32>();
                    let best = (0..sizes[l + 1]).map(d).fold(f32::INFINITY, f32::min);
                    assert_eq!(d(up.row(i)[0] as usize), best);
                }
            }
        }
        let again = rayon::ThreadPoolBuilder::new()
            .num_threads(1)
            .build()
            .unwrap()
            .install(|| Pyramid::build(p0, &cfg).unwrap());
        assert_eq!(again.neighbors, pyr.neighbors);
        assert_eq!(again.pools, pyr.pools);
        assert_eq!(again.upsamples, pyr.upsamples);
    }

    #[test]
    fn bad_configs_are_errors() {
        let cfg = PyramidConfig { neighbor_limits: vec![10, 10], ..Default::default() };
        assert!(Pyramid::build(vec![[0.0; 3]], &cfg).unwrap_err().message().contains("neighbor_limits"));
        assert!(Pyramid::build(Vec::new(), &PyramidConfig::default()).is_err());
        let cfg = PyramidConfig { first_dl: -1.0, ..Default::default() };
        assert!(Pyramid::build(vec![[0.0; 3]], &cfg).is_err());
    }
}
