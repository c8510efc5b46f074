//! A scene as the sensor sees it: labelled primitives, the ground plane and the azimuth index; first-hit ray
//! casting from the sensor, through the index and (for tests) by brute force.

use super::accel::AzimuthIndex;
use super::ground::GroundMap;
use super::shape::{Shape, V3};
use super::stuff::raw;

/// How a surface returns laser light, beyond its remission (see `simulate::scan_scene`).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Surface {
    /// Opaque: the return is on the surface.
    Solid,
    /// Window glass: most rays on its sides give no return (real car windows are mostly holes in the scan).
    Glass,
    /// Foliage: rays go some way into the crown before they return, so leaves form a volume of points.
    Foliage,
    /// Grass: rays return from blades a little above the soil, so terrain is rough (`simulate::grass_depth`).
    Grass,
}

impl Surface {
    /// How a material of raw SemanticKITTI id `raw` returns light, glass aside: vegetation is foliage,
    /// terrain is grass, the rest is opaque.
    pub(crate) fn of_raw(raw: u16) -> Surface {
        match raw {
            raw::VEGETATION => Surface::Foliage,
            raw::TERRAIN => Surface::Grass,
            _ => Surface::Solid,
        }
    }
}

/// One labelled solid.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Primitive {
    /// Its geometry, in the sensor frame (ground at z = 0, sensor at (0, 0, sensor height)).
    pub shape: Shape,
    /// SemanticKITTI label: raw id in the low 16 bits, instance in the high 16.
    pub label: u32,
    /// Base remission of its material.
    pub(crate) remission: f32,
    /// How it returns light.
    pub(crate) surface: Surface,
}

/// A small rotation of the sensor against the scene (pitch and roll: a tilted mount or a sloping road), as
/// the rows of the matrix that takes sensor-frame directions into the scene frame.
pub(crate) type Tilt = [[f64; 3]; 3];

/// No tilt.
pub(crate) const LEVEL: Tilt = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];

/// The tilt of pitch `pitch` (about the sensor's y axis, radians) then roll `roll` (about its x axis).
pub(crate) fn tilt(pitch: f64, roll: f64) -> Tilt {
    let (sp, cp) = pitch.sin_cos();
    let (sr, cr) = roll.sin_cos();
    // R = Ry(pitch) * Rx(roll)
    [[cp, sp * sr, sp * cr], [0.0, cr, -sr], [-sp, cp * sr, cp * cr]]
}

fn apply(m: &Tilt, d: V3) -> V3 {
    [0, 1, 2].map(|i| m[i][0] * d[0] + m[i][1] * d[1] + m[i][2] * d[2])
}

fn apply_transposed(m: &Tilt, d: V3) -> V3 {
    [0, 1, 2].map(|i| m[0][i] * d[0] + m[1][i] * d[1] + m[2][i] * d[2])
}

/// What a ray hit first.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Hit {
    /// Distance from the sensor (rays are unit vectors).
    pub t: f64,
    /// Index of the primitive, `None` for the ground plane.
    pub(crate) prim: Option<u32>,
}

/// Number of azimuth bins of the index (0.5 degree each).
const AZIMUTH_BINS: usize = 720;

/// A finished scene in the sensor frame.
#[derive(Clone, Debug)]
pub struct Scene {
    /// The solids.
    pub prims: Vec<Primitive>,
    /// The plane z = 0 and what it is made of.
    pub(crate) ground: GroundMap,
    /// Sensor height above the ground (metres).
    pub(crate) sensor_height: f64,
    /// Hits farther than this give no return.
    pub(crate) max_range: f64,
    /// Sensor-frame directions to scene-frame ones.
    pub(crate) tilt: Tilt,
    index: AzimuthIndex,
}

impl Scene {
    /// Builds a scene and its index, with a level sensor.
    pub(crate) fn new(prims: Vec<Primitive>, ground: GroundMap, sensor_height: f64, max_range: f64) -> Scene {
        let bounds: Vec<_> = prims.iter().map(|p| p.shape.bounds()).collect();
        let index = AzimuthIndex::build(&bounds, sensor_height, AZIMUTH_BINS);
        Scene { prims, ground, sensor_height, max_range, tilt: LEVEL, index }
    }

    /// The same scene seen by a sensor tilted by `tilt`.
    pub(crate) fn tilted(self, tilt: Tilt) -> Scene {
        Scene { tilt, ..self }
    }

    /// The sensor position.
    pub(crate) fn origin(&self) -> V3 {
        [0.0, 0.0, self.sensor_height]
    }

    /// The ground hit of unit direction `d` within range, as the initial best hit.
    fn ground_hit(&self, d: V3) -> (f64, Option<u32>) {
        if d[2] < 0.0 {
            let t = self.sensor_height / -d[2];
            if t <= self.max_range {
                return (t, None);
            }
        }
        (f64::INFINITY, None)
    }

    /// Replaces `best` when `(t, prim)` is nearer (ties go to the lower primitive index, then to the ground).
    #[inline]
    fn keep_nearest(best: &mut (f64, Option<u32>), t: f64, prim: u32) {
        if t < best.0 || (t == best.0 && best.1.is_none_or(|b| prim < b)) {
            *best = (t, Some(prim));
        }
    }

    /// First hit of the ray from the sensor along unit sensor-frame direction `d`, within range; uses the
    /// index.
    pub fn cast(&self, d: V3) -> Option<Hit> {
        let d = apply(&self.tilt, d);
        let o = self.origin();
        let mut best = self.ground_hit(d);
        let tan_el = d[2] / (d[0] * d[0] + d[1] * d[1]).sqrt();
        for e in self.index.candidates(d) {
            if e.near > best.0.min(self.max_range) {
                break;
            }
            if tan_el < e.tan_lo || tan_el > e.tan_hi {
                continue;
            }
            if let Some(t) = self.prims[e.prim as usize].shape.intersect(o, d) {
                Self::keep_nearest(&mut best, t, e.prim);
            }
        }
        Self::finish(best, self.max_range)
    }

    /// The same as [`Scene::cast`], testing every primitive (the reference for the index).
    pub fn cast_brute(&self, d: V3) -> Option<Hit> {
        let d = apply(&self.tilt, d);
        let o = self.origin();
        let mut best = self.ground_hit(d);
        for (i, p) in self.prims.iter().enumerate() {
            if let Some(t) = p.shape.intersect(o, d) {
                Self::keep_nearest(&mut best, t, i as u32);
            }
        }
        Self::finish(best, self.max_range)
    }

    fn finish(best: (f64, Option<u32>), max_range: f64) -> Option<Hit> {
        (best.0 <= max_range).then_some(Hit { t: best.0, prim: best.1 })
    }

    /// Label, base remission, unit surface normal (sensor frame) and surface kind of a hit along the
    /// sensor-frame direction `d`.
    pub fn surface(&self, d: V3, hit: &Hit) -> (u32, f32, V3, Surface) {
        let d = apply(&self.tilt, d);
        let o = self.origin();
        let p = [o[0] + hit.t * d[0], o[1] + hit.t * d[1], o[2] + hit.t * d[2]];
        let (label, rem, normal, surface) = match hit.prim {
            None => {
                let (raw, rem) = self.ground.material(p[0], p[1]);
                (raw as u32, rem, [0.0, 0.0, 1.0], Surface::of_raw(raw))
            }
            Some(i) => {
                let prim = &self.prims[i as usize];
                (prim.label, prim.remission, prim.shape.normal(p), prim.surface)
            }
        };
        (label, rem, apply_transposed(&self.tilt, normal), surface)
    }
}
