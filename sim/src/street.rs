//! The street's cross-section (lanes, median, parking strips, curbs, sidewalks, verges), an optional cross
//! street, and from them the ground material map, the lane markings and the raised sidewalk slabs.

use super::builder::SceneBuilder;
use super::ground::{GroundMap, GroundRect, Marking};
use super::stuff::{self, raw};
use super::SceneRng;
use rand::Rng;

/// How far (metres, along and across the street) the scene is built; beyond the sensor's 80 m.
pub(crate) const EXTENT: f64 = 90.0;

/// What lines a side of the street beyond its sidewalk.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum Frontage {
    /// Continuous building blocks close to the sidewalk.
    Urban,
    /// Houses set back in yards with fences, hedges and trees.
    Suburban,
    /// Fields: terrain, vegetation, tree rows, few buildings.
    Open,
}

/// One side of the main street, as distances from the centre line outwards.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Side {
    /// -1 for the right side (v < centre), +1 for the left.
    pub(crate) sign: f64,
    /// Parking strip (from the road edge), if any: (start, end).
    pub(crate) parking: Option<(f64, f64)>,
    /// Curb distance (end of road or parking).
    pub(crate) curb: f64,
    /// Sidewalk (from the curb): (end, height), if any.
    pub(crate) sidewalk: Option<(f64, f64)>,
    /// Where the frontage (buildings, yards, fields) starts.
    pub(crate) front: f64,
    /// What the frontage is.
    pub(crate) frontage: Frontage,
    /// The verge and lawns behind the sidewalk lie at road level, below the sidewalk: so do real grass strips
    /// (in the sample scans terrain lies 0.03 m above the road, sidewalks 0.17 m), which a model that only
    /// saw lawns at sidewalk height took for sidewalk.
    pub(crate) low_verge: bool,
}

impl Side {
    /// Height of the walkable surface next to the curb (sidewalk top, else ground).
    pub(crate) fn walk_height(&self) -> f64 {
        self.sidewalk.map_or(0.0, |s| s.1)
    }

    /// Height of a verge or lawn behind the sidewalk: at road level (0-5 cm) on a low-verge side, else the
    /// walkable surface's height raised by a draw from `rise`.
    pub(crate) fn lawn_height(&self, rng: &mut SceneRng, rise: std::ops::Range<f64>) -> f64 {
        if self.low_verge {
            rng.random_range(0.0..0.05)
        } else {
            self.walk_height() + rng.random_range(rise)
        }
    }

    /// Distances (start, end) of the strip pedestrians use: the sidewalk, else the first 2 m of verge.
    pub(crate) fn walkway(&self) -> (f64, f64) {
        self.sidewalk.map_or((self.curb + 0.5, self.curb + 2.5), |s| (self.curb, s.0))
    }
}

/// A cross street along v at `u`.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Cross {
    /// Its centre line's u.
    pub(crate) u: f64,
    /// Half of its road width.
    pub(crate) half: f64,
    /// Width of its sidewalks.
    pub(crate) sidewalk: f64,
}

/// The street layout in the street frame (sensor at u = v = 0, driving along +u in a right-hand lane).
#[derive(Clone, Debug)]
pub(crate) struct Street {
    /// v of the centre line.
    pub(crate) centre: f64,
    /// Width of the median (0 when none).
    pub(crate) median: f64,
    /// Lanes per direction.
    pub(crate) lanes: usize,
    /// Lane width.
    pub(crate) lane_width: f64,
    /// Right (index 0) and left (index 1) sides.
    pub(crate) sides: [Side; 2],
    /// The cross street, if any.
    pub(crate) cross: Option<Cross>,
}

impl Street {
    /// A random street.
    pub(crate) fn random(rng: &mut SceneRng) -> Street {
        let lanes = if rng.random_bool(0.35) { 2 } else { 1 };
        let lane_width = rng.random_range(3.2..3.8);
        let median = if lanes == 2 && rng.random_bool(0.4) { rng.random_range(1.0..3.0) } else { 0.0 };
        let ego_lane = rng.random_range(0..lanes) as f64;
        let centre = median / 2.0 + (ego_lane + 0.5) * lane_width + rng.random_range(-0.3..0.3);
        let edge = median / 2.0 + lanes as f64 * lane_width;
        let kind = match rng.random_range(0..10) {
            0..=2 => Frontage::Urban,
            3..=6 => Frontage::Suburban,
            _ => Frontage::Open,
        };
        let sides = [-1.0, 1.0].map(|sign| {
            let parking = rng.random_bool(0.4).then(|| (edge, edge + rng.random_range(2.0..2.6)));
            let curb = parking.map_or(edge, |p| p.1);
            let sidewalk = (kind != Frontage::Open || rng.random_bool(0.4))
                .then(|| (curb + rng.random_range(2.2..5.0), rng.random_range(0.1..0.17)));
            let front = sidewalk.map_or(curb, |s| s.0) + rng.random_range(0.0..6.0);
            // the two sides mostly match; sometimes one is different
            let frontage = if rng.random_bool(0.75) {
                kind
            } else {
                [Frontage::Urban, Frontage::Suburban, Frontage::Open][rng.random_range(0..3)]
            };
            let low_verge = sidewalk.is_some() && rng.random_bool(0.75);
            Side { sign, parking, curb, sidewalk, front, frontage, low_verge }
        });
        let cross = rng.random_bool(0.4).then(|| Cross {
            u: rng.random_range(-35.0..35.0),
            half: rng.random_range(3.0..7.0),
            sidewalk: rng.random_range(1.8..3.5),
        });
        Street { centre, median, lanes, lane_width, sides, cross }
    }

    /// Distance of the road edge from the centre line.
    pub(crate) fn edge(&self) -> f64 {
        self.median / 2.0 + self.lanes as f64 * self.lane_width
    }

    /// v of the point at distance `d` from the centre line on `side`.
    pub(crate) fn v(&self, side: &Side, d: f64) -> f64 {
        self.centre + side.sign * d
    }

    /// The v interval (low, high) between distances `d0` and `d1` on `side`.
    pub(crate) fn v_range(&self, side: &Side, d0: f64, d1: f64) -> (f64, f64) {
        let (a, b) = (self.v(side, d0), self.v(side, d1));
        (a.min(b), a.max(b))
    }

    /// Centre distance of lane `i` (0 = next to the centre) and its heading on `side`.
    pub(crate) fn lane(&self, side: &Side, i: usize) -> (f64, f64) {
        let d = self.median / 2.0 + (i as f64 + 0.5) * self.lane_width;
        let yaw = if side.sign < 0.0 { 0.0 } else { std::f64::consts::PI };
        (d, yaw)
    }

    /// The u band the cross street (with its sidewalks) takes, if any.
    pub(crate) fn cross_band(&self) -> Option<(f64, f64)> {
        self.cross.map(|c| (c.u - c.half - c.sidewalk, c.u + c.half + c.sidewalk))
    }

    /// Parts of the u interval `u` outside the cross street band.
    pub(crate) fn cut(&self, u: (f64, f64)) -> Vec<(f64, f64)> {
        match self.cross_band() {
            Some((a, b)) if a < u.1 && b > u.0 => {
                [(u.0, a.min(u.1)), (b.max(u.0), u.1)].into_iter().filter(|(x, y)| y - x > 0.5).collect()
            }
            _ => vec![u],
        }
    }

    /// True when `u` is inside the cross street band.
    pub(crate) fn in_cross(&self, u: f64) -> bool {
        self.cross_band().is_some_and(|(a, b)| a <= u && u <= b)
    }

    /// The ground material map and the lane markings.
    pub(crate) fn ground(&self, rng: &mut SceneRng) -> GroundMap {
        let e = self.edge();
        let road_rem = rng.random_range(0.22..0.32);
        let mut rects = Vec::new();
        let all = (-1e4, 1e4);
        if let Some(c) = self.cross {
            rects.push(rect((c.u - c.half, c.u + c.half), all, raw::ROAD, road_rem));
        }
        rects.push(rect(all, (self.centre - e, self.centre + e), raw::ROAD, road_rem));
        let side_raw = match rng.random_range(0..10) {
            0..=5 => raw::TERRAIN,
            6..=8 => raw::OTHER_GROUND,
            _ => raw::PARKING,
        };
        for s in &self.sides {
            if let Some((a, b)) = s.parking {
                rects.push(rect(all, self.v_range(s, a, b), raw::PARKING, 0.34));
            }
        }
        let mut markings = Vec::new();
        let line = |along_u, centre, hw, lo, hi, dash, period| Marking {
            along_u,
            centre,
            half_width: hw,
            lo,
            hi,
            dash,
            period,
        };
        let runs = self.cut((-EXTENT, EXTENT));
        let dashed = rng.random_bool(0.7);
        for &(lo, hi) in &runs {
            if self.median == 0.0 {
                let (dash, period) = if dashed { (3.0, 9.0) } else { (1.0, 1.0) };
                markings.push(line(true, self.centre, 0.07, lo, hi, dash, period));
            }
            for s in &self.sides {
                for i in 1..self.lanes {
                    let d = self.median / 2.0 + i as f64 * self.lane_width;
                    markings.push(line(true, self.v(s, d), 0.07, lo, hi, 3.0, 9.0));
                }
                if s.parking.is_some() || rng.random_bool(0.6) {
                    markings.push(line(true, self.v(s, e - 0.25), 0.08, lo, hi, 1.0, 1.0));
                }
            }
        }
        if let Some(c) = self.cross {
            if rng.random_bool(0.6) {
                let u = c.u - c.half - c.sidewalk - 2.0;
                let (lo, hi) = (self.centre - e, self.centre + e);
                markings.push(line(false, u, rng.random_range(1.5..2.0), lo, hi, 0.5, 1.0));
            }
            for s in &self.sides {
                let (lo, hi) = self.v_range(s, s.curb, EXTENT);
                markings.push(line(false, c.u, 0.07, lo, hi, 3.0, 9.0));
            }
        }
        GroundMap {
            cos: 1.0,
            sin: 0.0,
            rects: {
                for s in &self.sides {
                    rects.push(rect(all, self.v_range(s, s.curb, 1e4), side_raw, 0.35));
                }
                rects
            },
            markings,
            default_raw: raw::TERRAIN,
            default_remission: 0.36,
            marking_remission: rng.random_range(0.35..0.65),
        }
    }

    /// Adds the raised slabs: sidewalks (their curbs are the slab sides), cross-street sidewalks, the median.
    pub(crate) fn slabs(&self, b: &mut SceneBuilder, rng: &mut SceneRng) {
        let rem = rng.random_range(0.3..0.38);
        for s in &self.sides {
            if let Some((end, h)) = s.sidewalk {
                for u in self.cut((-EXTENT, EXTENT)) {
                    stuff::slab(b, u, self.v_range(s, s.curb, end), h, raw::SIDEWALK, rem);
                }
            }
            if let Some(c) = self.cross {
                let h = s.walk_height().max(0.12);
                for u in [(c.u - c.half - c.sidewalk, c.u - c.half), (c.u + c.half, c.u + c.half + c.sidewalk)] {
                    stuff::slab(b, u, self.v_range(s, s.curb, EXTENT), h, raw::SIDEWALK, rem);
                }
            }
        }
        if self.median > 0.0 {
            let v = (self.centre - self.median / 2.0, self.centre + self.median / 2.0);
            let grass = rng.random_bool(0.5);
            let (raw_id, rem) = if grass { (raw::TERRAIN, 0.36) } else { (raw::OTHER_GROUND, 0.3) };
            for u in self.cut((-EXTENT, EXTENT)) {
                stuff::slab(b, u, v, 0.15, raw_id, rem);
            }
        }
    }
}

fn rect(u: (f64, f64), v: (f64, f64), raw: u16, remission: f32) -> GroundRect {
    GroundRect { u0: u.0, u1: u.1, v0: v.0, v1: v.1, raw, remission }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    #[test]
    fn three_quarters_of_the_verges_behind_a_sidewalk_lie_at_road_level() {
        let (mut with_sidewalk, mut low) = (0, 0);
        for seed in 0..400 {
            let st = Street::random(&mut SceneRng::seed_from_u64(seed));
            for s in &st.sides {
                assert!(s.sidewalk.is_some() || !s.low_verge, "a low verge needs a sidewalk to lie below");
                with_sidewalk += s.sidewalk.is_some() as usize;
                low += s.low_verge as usize;
            }
        }
        let share = low as f64 / with_sidewalk as f64;
        assert!(with_sidewalk > 400 && (0.7..0.8).contains(&share), "{low} of {with_sidewalk} low");
    }
}
