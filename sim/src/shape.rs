//! Analytic primitives (yawed boxes, vertical cylinders, yawed ellipsoids): ray intersection, normal, bounds.

/// A 3-vector in metres (f64: intersection tests near edges stay exact enough for the occlusion test).
pub(crate) type V3 = [f64; 3];

/// Smallest ray parameter accepted as a hit (avoids self-hits at the origin).
const T_EPS: f64 = 1e-6;

/// An axis-aligned bounding box.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Aabb {
    /// Minimum corner.
    pub min: V3,
    /// Maximum corner.
    pub max: V3,
}

/// One analytic solid. Yaw is stored as its cosine and sine (rotation about +z).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Shape {
    /// A box with half extents `half` along its local x, y, z, rotated by yaw about z.
    Cuboid {
        /// Centre.
        center: V3,
        /// Half extents along the local axes.
        half: V3,
        /// cos(yaw).
        cos: f64,
        /// sin(yaw).
        sin: f64,
    },
    /// A vertical capped cylinder.
    Cylinder {
        /// Axis position (x, y).
        center: [f64; 2],
        /// Radius.
        radius: f64,
        /// Bottom height.
        z0: f64,
        /// Top height.
        z1: f64,
    },
    /// An ellipsoid with radii along its local x, y, z, rotated by yaw about z.
    Ellipsoid {
        /// Centre.
        center: V3,
        /// Radii along the local axes.
        radii: V3,
        /// cos(yaw).
        cos: f64,
        /// sin(yaw).
        sin: f64,
    },
}

/// Rotates (x, y) by -yaw: world offset to local frame.
#[inline]
fn to_local(v: V3, cos: f64, sin: f64) -> V3 {
    [cos * v[0] + sin * v[1], -sin * v[0] + cos * v[1], v[2]]
}

/// Rotates (x, y) by +yaw: local vector to world frame.
#[inline]
fn to_world(v: V3, cos: f64, sin: f64) -> V3 {
    [cos * v[0] - sin * v[1], sin * v[0] + cos * v[1], v[2]]
}

#[inline]
fn sub(a: V3, b: V3) -> V3 {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

/// Entry and exit of a ray through a slab `lo <= o + t d <= hi`; `None` when parallel and outside.
#[inline]
fn slab(o: f64, d: f64, lo: f64, hi: f64) -> Option<(f64, f64)> {
    if d.abs() < 1e-300 {
        return (lo <= o && o <= hi).then_some((f64::NEG_INFINITY, f64::INFINITY));
    }
    let inv = 1.0 / d;
    let (a, b) = ((lo - o) * inv, (hi - o) * inv);
    Some(if a < b { (a, b) } else { (b, a) })
}

impl Shape {
    /// A box from its centre, full size (length along yaw, width, height) and yaw.
    pub(crate) fn cuboid(center: V3, size: V3, yaw: f64) -> Shape {
        Shape::Cuboid { center, half: [size[0] / 2.0, size[1] / 2.0, size[2] / 2.0], cos: yaw.cos(), sin: yaw.sin() }
    }

    /// A box standing on height `z0`: footprint centre (x, y), size (length, width, height), yaw.
    pub(crate) fn block(x: f64, y: f64, z0: f64, size: V3, yaw: f64) -> Shape {
        Shape::cuboid([x, y, z0 + size[2] / 2.0], size, yaw)
    }

    /// An ellipsoid from its centre, radii and yaw.
    pub(crate) fn ellipsoid(center: V3, radii: V3, yaw: f64) -> Shape {
        Shape::Ellipsoid { center, radii, cos: yaw.cos(), sin: yaw.sin() }
    }

    /// Ray parameter of the first surface hit of `o + t d` with `t > 0`, when the origin is outside.
    #[inline]
    pub(crate) fn intersect(&self, o: V3, d: V3) -> Option<f64> {
        match *self {
            Shape::Cuboid { center, half, cos, sin } => {
                let lo = to_local(sub(o, center), cos, sin);
                let ld = to_local(d, cos, sin);
                let mut t0 = f64::NEG_INFINITY;
                let mut t1 = f64::INFINITY;
                for k in 0..3 {
                    let (a, b) = slab(lo[k], ld[k], -half[k], half[k])?;
                    t0 = t0.max(a);
                    t1 = t1.min(b);
                }
                (t0 <= t1 && t0 > T_EPS).then_some(t0)
            }
            Shape::Cylinder { center, radius, z0, z1 } => {
                let (px, py) = (o[0] - center[0], o[1] - center[1]);
                let a = d[0] * d[0] + d[1] * d[1];
                let (mut t0, mut t1) = if a < 1e-300 {
                    if px * px + py * py > radius * radius {
                        return None;
                    }
                    (f64::NEG_INFINITY, f64::INFINITY)
                } else {
                    let b = px * d[0] + py * d[1];
                    let c = px * px + py * py - radius * radius;
                    let disc = b * b - a * c;
                    if disc < 0.0 {
                        return None;
                    }
                    let s = disc.sqrt();
                    ((-b - s) / a, (-b + s) / a)
                };
                let (za, zb) = slab(o[2], d[2], z0, z1)?;
                t0 = t0.max(za);
                t1 = t1.min(zb);
                (t0 <= t1 && t0 > T_EPS).then_some(t0)
            }
            Shape::Ellipsoid { center, radii, cos, sin } => {
                let lo = to_local(sub(o, center), cos, sin);
                let ld = to_local(d, cos, sin);
                let p = [lo[0] / radii[0], lo[1] / radii[1], lo[2] / radii[2]];
                let q = [ld[0] / radii[0], ld[1] / radii[1], ld[2] / radii[2]];
                let a = q[0] * q[0] + q[1] * q[1] + q[2] * q[2];
                let b = p[0] * q[0] + p[1] * q[1] + p[2] * q[2];
                let c = p[0] * p[0] + p[1] * p[1] + p[2] * p[2] - 1.0;
                let disc = b * b - a * c;
                if disc < 0.0 || c <= 0.0 {
                    return None;
                }
                let t = (-b - disc.sqrt()) / a;
                (t > T_EPS).then_some(t)
            }
        }
    }

    /// Outward unit normal at a surface point `p` (used for the incidence angle of the remission).
    pub(crate) fn normal(&self, p: V3) -> V3 {
        let n = match *self {
            Shape::Cuboid { center, half, cos, sin } => {
                let l = to_local(sub(p, center), cos, sin);
                let mut k = 0;
                let mut best = f64::NEG_INFINITY;
                for (i, (&li, &hi)) in l.iter().zip(&half).enumerate() {
                    let r = li.abs() / hi.max(1e-9);
                    if r > best {
                        best = r;
                        k = i;
                    }
                }
                let mut n = [0.0; 3];
                n[k] = l[k].signum();
                to_world(n, cos, sin)
            }
            Shape::Cylinder { center, radius, z0, z1 } => {
                let (dx, dy) = (p[0] - center[0], p[1] - center[1]);
                let radial = (dx * dx + dy * dy).sqrt();
                if (p[2] - z1).abs() < 1e-6 && radial < radius * (1.0 - 1e-6) {
                    [0.0, 0.0, 1.0]
                } else if (p[2] - z0).abs() < 1e-6 && radial < radius * (1.0 - 1e-6) {
                    [0.0, 0.0, -1.0]
                } else {
                    [dx, dy, 0.0]
                }
            }
            Shape::Ellipsoid { center, radii, cos, sin } => {
                let l = to_local(sub(p, center), cos, sin);
                let g = [l[0] / (radii[0] * radii[0]), l[1] / (radii[1] * radii[1]), l[2] / (radii[2] * radii[2])];
                to_world(g, cos, sin)
            }
        };
        let len = (n[0] * n[0] + n[1] * n[1] + n[2] * n[2]).sqrt().max(1e-300);
        [n[0] / len, n[1] / len, n[2] / len]
    }

    /// The tight world-axis-aligned bounding box.
    pub fn bounds(&self) -> Aabb {
        let (c, e) = match *self {
            Shape::Cuboid { center, half, cos, sin } => (
                center,
                [cos.abs() * half[0] + sin.abs() * half[1], sin.abs() * half[0] + cos.abs() * half[1], half[2]],
            ),
            Shape::Cylinder { center, radius, z0, z1 } => {
                ([center[0], center[1], (z0 + z1) / 2.0], [radius, radius, (z1 - z0) / 2.0])
            }
            Shape::Ellipsoid { center, radii, cos, sin } => (
                center,
                [
                    ((cos * radii[0]).powi(2) + (sin * radii[1]).powi(2)).sqrt(),
                    ((sin * radii[0]).powi(2) + (cos * radii[1]).powi(2)).sqrt(),
                    radii[2],
                ],
            ),
        };
        Aabb { min: [c[0] - e[0], c[1] - e[1], c[2] - e[2]], max: [c[0] + e[0], c[1] + e[1], c[2] + e[2]] }
    }

    /// The same solid rotated by yaw (cos, sin) about the vertical axis through the origin.
    pub(crate) fn rotated(&self, cos: f64, sin: f64) -> Shape {
        let rot = |v: V3| to_world(v, cos, sin);
        // yaw addition: (c1 + i s1)(c2 + i s2)
        let add = |c1: f64, s1: f64| (c1 * cos - s1 * sin, s1 * cos + c1 * sin);
        match *self {
            Shape::Cuboid { center, half, cos: c, sin: s } => {
                let (c, s) = add(c, s);
                Shape::Cuboid { center: rot(center), half, cos: c, sin: s }
            }
            Shape::Cylinder { center, radius, z0, z1 } => {
                let p = rot([center[0], center[1], 0.0]);
                Shape::Cylinder { center: [p[0], p[1]], radius, z0, z1 }
            }
            Shape::Ellipsoid { center, radii, cos: c, sin: s } => {
                let (c, s) = add(c, s);
                Shape::Ellipsoid { center: rot(center), radii, cos: c, sin: s }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn close(a: f64, b: f64) -> bool {
        (a - b).abs() < 1e-9
    }

    #[test]
    fn cuboid_hit_distance_and_normal() {
        let b = Shape::cuboid([5.0, 0.0, 0.0], [2.0, 2.0, 2.0], 0.0);
        let t = b.intersect([0.0, 0.0, 0.0], [1.0, 0.0, 0.0]).unwrap();
        assert!(close(t, 4.0));
        assert_eq!(b.normal([4.0, 0.0, 0.0]), [-1.0, 0.0, 0.0]);
        assert!(b.intersect([0.0, 0.0, 0.0], [0.0, 1.0, 0.0]).is_none());
        // rotated by 45 degrees: the nearest corner is at 5 - sqrt(2)
        let r = Shape::cuboid([5.0, 0.0, 0.0], [2.0, 2.0, 2.0], std::f64::consts::FRAC_PI_4);
        let t = r.intersect([0.0, 0.0, 0.0], [1.0, 0.0, 0.0]).unwrap();
        assert!(close(t, 5.0 - 2f64.sqrt()));
        let bb = r.bounds();
        assert!(close(bb.min[0], 5.0 - 2f64.sqrt()) && close(bb.max[1], 2f64.sqrt()));
    }

    #[test]
    fn cylinder_side_and_cap() {
        let c = Shape::Cylinder { center: [3.0, 0.0], radius: 0.5, z0: 0.0, z1: 2.0 };
        let t = c.intersect([0.0, 0.0, 1.0], [1.0, 0.0, 0.0]).unwrap();
        assert!(close(t, 2.5));
        assert!(c.intersect([0.0, 0.0, 3.0], [1.0, 0.0, 0.0]).is_none());
        // from above, straight down onto the top cap
        let t = c.intersect([3.0, 0.1, 5.0], [0.0, 0.0, -1.0]).unwrap();
        assert!(close(t, 3.0));
        assert_eq!(c.normal([3.0, 0.1, 2.0]), [0.0, 0.0, 1.0]);
    }

    #[test]
    fn ellipsoid_hit_and_rotation() {
        let e = Shape::ellipsoid([0.0, 4.0, 0.0], [2.0, 1.0, 1.0], 0.0);
        let t = e.intersect([0.0, 0.0, 0.0], [0.0, 1.0, 0.0]).unwrap();
        assert!(close(t, 3.0));
        // rotating the world by 90 degrees moves it onto -x with its long axis along y
        let r = e.rotated(0.0, 1.0);
        let t = r.intersect([0.0, 0.0, 0.0], [-1.0, 0.0, 0.0]).unwrap();
        assert!(close(t, 3.0));
        let bb = r.bounds();
        assert!(close(bb.max[1] - bb.min[1], 4.0));
        // origin inside: no hit
        assert!(e.intersect([0.0, 4.0, 0.0], [1.0, 0.0, 0.0]).is_none());
    }
}
