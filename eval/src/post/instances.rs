//! Instances of a scan as the post-processing sees them, and their horizontal extent.
//!
//! An instance is the set of points with one (thing training id, instance id) pair, instance id != 0:
//! the same pair the panoptic metric treats as one segment once written as `instance << 16 | raw id`.

use std::collections::BTreeMap;

/// The largest instance id that fits the high 16 bits of a SemanticKITTI label.
pub(crate) const MAX_INSTANCE_ID: u32 = u16::MAX as u32;

/// Point indices of every thing instance, keyed by (training id, instance id), in key order.
pub(crate) fn thing_instances(sem: &[u8], inst: &[u32]) -> BTreeMap<(u8, u32), Vec<usize>> {
    let mut map: BTreeMap<(u8, u32), Vec<usize>> = BTreeMap::new();
    for (i, (&c, &id)) in sem.iter().zip(inst).enumerate() {
        if id != 0 && kitti::is_thing(c) {
            map.entry((c, id)).or_default().push(i);
        }
    }
    map
}

/// Horizontal size of a set of points along its principal axes in the x-y plane, metres.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct Extent {
    /// Size along the main axis (the longer one).
    pub(crate) length: f32,
    /// Size across it.
    pub(crate) width: f32,
}

/// The extent of `idx` points of `points` along the principal axes of their x-y covariance
/// (orientation-free, unlike an axis-aligned box). Zero for fewer than two points.
pub(crate) fn extent(points: &[[f32; 3]], idx: &[usize]) -> Extent {
    if idx.len() < 2 {
        return Extent { length: 0.0, width: 0.0 };
    }
    let n = idx.len() as f64;
    let (mut mx, mut my) = (0.0f64, 0.0f64);
    for &i in idx {
        mx += points[i][0] as f64;
        my += points[i][1] as f64;
    }
    mx /= n;
    my /= n;
    let (mut cxx, mut cyy, mut cxy) = (0.0f64, 0.0f64, 0.0f64);
    for &i in idx {
        let (dx, dy) = (points[i][0] as f64 - mx, points[i][1] as f64 - my);
        cxx += dx * dx;
        cyy += dy * dy;
        cxy += dx * dy;
    }
    let theta = 0.5 * (2.0 * cxy).atan2(cxx - cyy);
    let (s, c) = theta.sin_cos();
    let (mut u0, mut u1, mut v0, mut v1) = (f64::MAX, f64::MIN, f64::MAX, f64::MIN);
    for &i in idx {
        let (x, y) = (points[i][0] as f64, points[i][1] as f64);
        let (u, v) = (c * x + s * y, -s * x + c * y);
        u0 = u0.min(u);
        u1 = u1.max(u);
        v0 = v0.min(v);
        v1 = v1.max(v);
    }
    let (a, b) = ((u1 - u0) as f32, (v1 - v0) as f32);
    Extent { length: a.max(b), width: a.min(b) }
}

/// Mean position of `idx` points of `points`.
pub(crate) fn centre(points: &[[f32; 3]], idx: &[usize]) -> [f32; 3] {
    let mut m = [0.0f64; 3];
    for &i in idx {
        for k in 0..3 {
            m[k] += points[i][k] as f64;
        }
    }
    let n = idx.len().max(1) as f64;
    [(m[0] / n) as f32, (m[1] / n) as f32, (m[2] / n) as f32]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn extent_is_orientation_free() {
        // A 4 x 1 m rectangle of points, rotated by 30 degrees.
        let (s, c) = 30f32.to_radians().sin_cos();
        let mut pts = Vec::new();
        for i in 0..=40 {
            for j in 0..=10 {
                let (x, y) = (i as f32 * 0.1, j as f32 * 0.1);
                pts.push([c * x - s * y + 7.0, s * x + c * y - 3.0, 0.5]);
            }
        }
        let idx: Vec<usize> = (0..pts.len()).collect();
        let e = extent(&pts, &idx);
        assert!((e.length - 4.0).abs() < 1e-3 && (e.width - 1.0).abs() < 1e-3, "{e:?}");
        let m = centre(&pts, &idx);
        assert!((m[2] - 0.5).abs() < 1e-6);
        assert_eq!(extent(&pts, &idx[..1]).length, 0.0);
    }

    #[test]
    fn instances_are_thing_class_and_id_pairs() {
        let sem = [1u8, 1, 2, 9, 1, 1];
        let inst = [3u32, 3, 3, 5, 0, 4];
        let m = thing_instances(&sem, &inst);
        let keys: Vec<_> = m.keys().copied().collect();
        assert_eq!(keys, vec![(1, 3), (1, 4), (2, 3)]);
        assert_eq!(m[&(1, 3)], vec![0, 1]);
    }
}
