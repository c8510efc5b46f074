//! The ground plane (z = 0): its material map in the street frame (road, parking, lane markings, terrain...).
//!
//! Raised ground (sidewalks with their curbs, lawns, traffic islands) is made of boxes in the scene; this map
//! only says what the flat plane under them is made of.

/// An axis-aligned rectangle of the street frame (u along the main road, v to its left) with one material.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct GroundRect {
    /// Lowest u.
    pub(crate) u0: f64,
    /// Highest u.
    pub(crate) u1: f64,
    /// Lowest v.
    pub(crate) v0: f64,
    /// Highest v.
    pub(crate) v1: f64,
    /// Raw SemanticKITTI id.
    pub(crate) raw: u16,
    /// Base remission.
    pub(crate) remission: f32,
}

impl GroundRect {
    fn contains(&self, u: f64, v: f64) -> bool {
        self.u0 <= u && u <= self.u1 && self.v0 <= v && v <= self.v1
    }
}

/// A painted line on the road, possibly dashed: along `a` (u or v) from `lo` to `hi`, centred on `b = centre`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct Marking {
    /// True when the line runs along u (its centre is a v value); false when it runs along v.
    pub(crate) along_u: bool,
    /// Position of the line's centre across it.
    pub(crate) centre: f64,
    /// Half of the line's width.
    pub(crate) half_width: f64,
    /// Start of the line along it.
    pub(crate) lo: f64,
    /// End of the line along it.
    pub(crate) hi: f64,
    /// Painted length of each dash (equal to `period` for a solid line).
    pub(crate) dash: f64,
    /// Dash plus gap.
    pub(crate) period: f64,
}

impl Marking {
    fn contains(&self, u: f64, v: f64) -> bool {
        let (a, b) = if self.along_u { (u, v) } else { (v, u) };
        if (b - self.centre).abs() > self.half_width || a < self.lo || a > self.hi {
            return false;
        }
        self.dash >= self.period || (a - self.lo).rem_euclid(self.period) < self.dash
    }
}

/// Raw id of lane markings.
pub(crate) const LANE_MARKING: u16 = 60;
/// Raw id of road.
pub(crate) const ROAD: u16 = 40;

/// What the plane z = 0 is made of, point by point.
#[derive(Clone, Debug, PartialEq)]
pub(crate) struct GroundMap {
    /// cos of the street's yaw in the sensor frame.
    pub(crate) cos: f64,
    /// sin of the street's yaw in the sensor frame.
    pub(crate) sin: f64,
    /// Regions, first match wins.
    pub(crate) rects: Vec<GroundRect>,
    /// Painted lines (only on road).
    pub(crate) markings: Vec<Marking>,
    /// Material outside every region: raw id.
    pub(crate) default_raw: u16,
    /// Material outside every region: remission.
    pub(crate) default_remission: f32,
    /// Remission of the paint.
    pub(crate) marking_remission: f32,
}

impl GroundMap {
    /// Raw id and base remission of the plane at sensor-frame (x, y).
    pub(crate) fn material(&self, x: f64, y: f64) -> (u16, f32) {
        // sensor frame -> street frame: rotate by -yaw
        let u = self.cos * x + self.sin * y;
        let v = -self.sin * x + self.cos * y;
        for r in &self.rects {
            if r.contains(u, v) {
                if r.raw == ROAD && self.markings.iter().any(|m| m.contains(u, v)) {
                    return (LANE_MARKING, self.marking_remission);
                }
                return (r.raw, r.remission);
            }
        }
        (self.default_raw, self.default_remission)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn first_region_wins_and_markings_only_on_road() {
        let g = GroundMap {
            cos: 1.0,
            sin: 0.0,
            rects: vec![
                GroundRect { u0: -10.0, u1: 10.0, v0: -3.0, v1: 3.0, raw: ROAD, remission: 0.2 },
                GroundRect { u0: -10.0, u1: 10.0, v0: -6.0, v1: 6.0, raw: 44, remission: 0.3 },
            ],
            markings: vec![Marking {
                along_u: true,
                centre: 0.0,
                half_width: 0.1,
                lo: -10.0,
                hi: 10.0,
                dash: 3.0,
                period: 9.0,
            }],
            default_raw: 72,
            default_remission: 0.3,
            marking_remission: 0.7,
        };
        assert_eq!(g.material(1.0, 0.0).0, LANE_MARKING);
        assert_eq!(g.material(-10.0 + 4.0, 0.0).0, ROAD); // in a gap
        assert_eq!(g.material(1.0, 2.0).0, ROAD);
        assert_eq!(g.material(1.0, 5.0).0, 44);
        assert_eq!(g.material(20.0, 0.0).0, 72);
        // rotated street: yaw 90 degrees puts the street's u along the sensor's y
        let r = GroundMap { cos: 0.0, sin: 1.0, ..g };
        assert_eq!(r.material(0.0, 1.0).0, LANE_MARKING);
        assert_eq!(r.material(5.0, 1.0).0, 44);
    }
}
