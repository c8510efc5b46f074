//! The acceleration structure: primitives binned by the azimuth interval they cover as seen from the sensor,
//! each bin sorted by distance, with an elevation interval per entry.
//!
//! All rays start at the sensor, so a ray only needs the primitives of its azimuth bin, nearest first; it stops
//! as soon as the next primitive's bounding box is farther than the best hit so far (usually the ground).

use super::shape::{Aabb, V3};
use std::f64::consts::PI;

/// One primitive as seen from the sensor.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Entry {
    /// Distance from the sensor to the primitive's bounding box.
    pub(crate) near: f64,
    /// Lowest tangent of elevation (dz / horizontal distance) any ray through the box can have.
    pub(crate) tan_lo: f64,
    /// Highest tangent of elevation any ray through the box can have.
    pub(crate) tan_hi: f64,
    /// Index of the primitive.
    pub(crate) prim: u32,
}

/// Primitives binned by azimuth around a sensor at `(0, 0, height)`.
#[derive(Clone, Debug)]
pub(crate) struct AzimuthIndex {
    bin_width: f64,
    /// CSR offsets into `entries`, one more than the number of bins.
    starts: Vec<u32>,
    entries: Vec<Entry>,
}

/// The bin of an azimuth (radians, any value).
#[inline]
fn bin_of(azimuth: f64, bin_width: f64, bins: usize) -> usize {
    (((azimuth + PI) / bin_width).floor() as i64).rem_euclid(bins as i64) as usize
}

/// Wraps an angle into (-pi, pi].
#[inline]
fn wrap(a: f64) -> f64 {
    let mut a = a % (2.0 * PI);
    if a > PI {
        a -= 2.0 * PI;
    } else if a <= -PI {
        a += 2.0 * PI;
    }
    a
}

/// Entry (without the primitive index) and azimuth bin range of a box; `None` range means all bins.
fn view_of(b: &Aabb, height: f64) -> (Entry, Option<(f64, f64)>) {
    let nx = 0f64.clamp(b.min[0], b.max[0]);
    let ny = 0f64.clamp(b.min[1], b.max[1]);
    let rho_near = (nx * nx + ny * ny).sqrt();
    let fx = b.min[0].abs().max(b.max[0].abs());
    let fy = b.min[1].abs().max(b.max[1].abs());
    let rho_far = (fx * fx + fy * fy).sqrt();
    let dz_lo = b.min[2] - height;
    let dz_hi = b.max[2] - height;
    let dz_near = height.clamp(b.min[2], b.max[2]) - height;
    let near = (rho_near * rho_near + dz_near * dz_near).sqrt();
    let tan = |dz: f64, rho: f64, inf: f64| if rho > 0.0 { dz / rho } else { inf };
    let tan_lo =
        if dz_lo < 0.0 { tan(dz_lo, rho_near, f64::NEG_INFINITY) } else { tan(dz_lo, rho_far, f64::NEG_INFINITY) };
    let tan_hi = if dz_hi > 0.0 { tan(dz_hi, rho_near, f64::INFINITY) } else { tan(dz_hi, rho_far, f64::INFINITY) };
    let entry = Entry { near, tan_lo, tan_hi, prim: 0 };
    if rho_near == 0.0 {
        return (entry, None);
    }
    let centre = ((b.min[1] + b.max[1]) / 2.0).atan2((b.min[0] + b.max[0]) / 2.0);
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for x in [b.min[0], b.max[0]] {
        for y in [b.min[1], b.max[1]] {
            let d = wrap(y.atan2(x) - centre);
            lo = lo.min(d);
            hi = hi.max(d);
        }
    }
    (entry, Some((centre + lo - 1e-9, centre + hi + 1e-9)))
}

impl AzimuthIndex {
    /// Builds the index of the given bounding boxes (index in the slice = primitive index).
    pub(crate) fn build(bounds: &[Aabb], height: f64, bins: usize) -> AzimuthIndex {
        let bin_width = 2.0 * PI / bins as f64;
        let mut per_bin: Vec<Vec<Entry>> = vec![Vec::new(); bins];
        for (i, b) in bounds.iter().enumerate() {
            let (mut e, range) = view_of(b, height);
            e.prim = i as u32;
            match range {
                None => per_bin.iter_mut().for_each(|v| v.push(e)),
                Some((lo, hi)) => {
                    let first = ((lo + PI) / bin_width).floor() as i64;
                    let last = ((hi + PI) / bin_width).floor() as i64;
                    let span = (last - first + 1).min(bins as i64);
                    for k in 0..span {
                        per_bin[(first + k).rem_euclid(bins as i64) as usize].push(e);
                    }
                }
            }
        }
        let mut starts = Vec::with_capacity(bins + 1);
        let mut entries = Vec::new();
        starts.push(0);
        for mut v in per_bin {
            v.sort_by(|a, b| a.near.total_cmp(&b.near).then(a.prim.cmp(&b.prim)));
            entries.extend(v);
            starts.push(entries.len() as u32);
        }
        AzimuthIndex { bin_width, starts, entries }
    }

    /// The entries a ray with direction `d` may hit, nearest first.
    #[inline]
    pub(crate) fn candidates(&self, d: V3) -> &[Entry] {
        let bins = self.starts.len() - 1;
        let b = bin_of(d[1].atan2(d[0]), self.bin_width, bins);
        &self.entries[self.starts[b] as usize..self.starts[b + 1] as usize]
    }
}
