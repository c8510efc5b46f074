//! Settings of the post-processing steps, each switchable, with documented defaults.
//!
//! Per-class arrays are indexed by thing training id - 1: car, bicycle, motorcycle, truck,
//! other-vehicle, person, bicyclist, motorcyclist.

use kitti::NUM_THINGS;

/// Largest plausible horizontal size of one instance of a class (metres, along its principal axes).
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct SizeLimit {
    /// Largest length (the longer horizontal side).
    pub(crate) length: f32,
    /// Largest width (the shorter horizontal side).
    pub(crate) width: f32,
}

/// Default size limits: real-world sizes with a margin for LiDAR noise and mis-labelled border points.
/// car 6.5 x 2.8 (vans included), bicycle 2.5 x 1.2, motorcycle 3.0 x 1.5, truck 20 x 3.5 (semi-trailer),
/// other-vehicle 40 x 4 (buses, trams, trailers), person 1.5 x 1.2, bicyclist 2.5 x 1.3,
/// motorcyclist 3.0 x 1.5.
pub(crate) const DEFAULT_SIZE_LIMITS: [SizeLimit; NUM_THINGS] = [
    SizeLimit { length: 6.5, width: 2.8 },
    SizeLimit { length: 2.5, width: 1.2 },
    SizeLimit { length: 3.0, width: 1.5 },
    SizeLimit { length: 20.0, width: 3.5 },
    SizeLimit { length: 40.0, width: 4.0 },
    SizeLimit { length: 1.5, width: 1.2 },
    SizeLimit { length: 2.5, width: 1.3 },
    SizeLimit { length: 3.0, width: 1.5 },
];

/// post_splitter: an instance larger than its class's `SizeLimit` is split by DBSCAN on its points.
#[derive(Clone, Debug, PartialEq)]
pub struct SplitterConfig {
    /// Run this step (default on).
    pub enabled: bool,
    /// Size limits per thing class (default [`DEFAULT_SIZE_LIMITS`]).
    pub(crate) limits: [SizeLimit; NUM_THINGS],
    /// DBSCAN radius in metres (default 0.5: above the ring spacing of a 64-beam sensor at 50 m, about
    /// 0.35 m, and below the usual gap between parked cars).
    pub(crate) eps: f32,
    /// DBSCAN core-point size, the point itself included (default 3); noise points join the cluster of
    /// their nearest clustered point.
    pub(crate) min_samples: usize,
}

impl Default for SplitterConfig {
    fn default() -> Self {
        SplitterConfig { enabled: true, limits: DEFAULT_SIZE_LIMITS, eps: 0.5, min_samples: 3 }
    }
}

/// post_merger: instances of one class whose 3-D centres are closer than the class's distance are merged
/// (DBSCAN with min_samples 1 on the centres, i.e. chains of close centres).
#[derive(Clone, Debug, PartialEq)]
pub struct MergerConfig {
    /// Run this step (default on).
    pub enabled: bool,
    /// Centre distance per thing class, metres (default car 3.0, bicycle 1.2, motorcycle 1.5, truck 6,
    /// other-vehicle 10, person 0.6, bicyclist 1.2, motorcyclist 1.5: a little over half the class's
    /// typical length, so the two halves of one object merge (the centroids of the halves of a 4.2 m
    /// car seen all round are 2.5 m apart) and two objects parked in a row do not).
    pub(crate) distance: [f32; NUM_THINGS],
    /// Merge a group only if the result fits the splitter's size limits (default on): two cars side by
    /// side have close centres but a merged width no car has.
    pub check_size: bool,
}

impl Default for MergerConfig {
    fn default() -> Self {
        MergerConfig { enabled: true, distance: [3.0, 1.2, 1.5, 6.0, 10.0, 0.6, 1.2, 1.5], check_size: true }
    }
}

/// post_cyclists: a bicyclist with no bicycle point within `radius` but a motorcycle point within it
/// becomes a motorcyclist.
#[derive(Clone, Debug, PartialEq)]
pub struct CyclistsConfig {
    /// Run this step (default on).
    pub enabled: bool,
    /// How near the vehicle must be to any of the rider's points, metres (default 0.8).
    pub(crate) radius: f32,
}

impl Default for CyclistsConfig {
    fn default() -> Self {
        CyclistsConfig { enabled: true, radius: 0.8 }
    }
}

/// All post-processing settings; `PostConfig::default()` runs every step, [`PostConfig::none`] none.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct PostConfig {
    /// post_splitter settings.
    pub splitter: SplitterConfig,
    /// post_merger settings.
    pub merger: MergerConfig,
    /// post_cyclists settings.
    pub cyclists: CyclistsConfig,
}

impl PostConfig {
    /// Every step switched off.
    pub fn none() -> Self {
        let mut c = PostConfig::default();
        c.splitter.enabled = false;
        c.merger.enabled = false;
        c.cyclists.enabled = false;
        c
    }
}
