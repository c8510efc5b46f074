//! The sensor model: a Velodyne HDL-64E-like spinning LiDAR (beam elevations, azimuth step, range, noise).

use super::shape::V3;
use crate::error::{Result, SimError};
use serde::{Deserialize, Serialize};
use std::f64::consts::PI;

/// Geometry and noise of the simulated LiDAR.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SensorConfig {
    /// Height of the optical centre above the ground (metres); KITTI's is 1.73.
    pub(crate) height: f64,
    /// Number of beams (lasers).
    pub beams: usize,
    /// Elevation of the top beam (degrees).
    pub(crate) top_deg: f64,
    /// Elevation of the bottom beam (degrees).
    pub(crate) bottom_deg: f64,
    /// Firings per revolution (360 / azimuth step).
    pub columns: usize,
    /// Farthest return (metres).
    pub(crate) max_range: f64,
    /// Standard deviation of the range noise (metres); clipped at 3 sigma.
    pub range_noise: f64,
    /// Largest pitch and roll (degrees) of the sensor against the scene, drawn uniformly per scan: a tilted
    /// mount or a sloping road, so that the ground is not always at exactly the mounting height.
    pub(crate) max_tilt_deg: f64,
    /// Largest change (metres) of the height above the ground, drawn uniformly per scan: the road under the
    /// wheels is not the plane the rest of the street lies on (camber, slopes, a kerb-side parking spot).
    pub(crate) height_jitter: f64,
    /// The recording vehicle's shadow: (azimuth, lowest elevation that gets a return), in degrees, by
    /// increasing azimuth from -180 (behind, to the right) through 0 (ahead) to 180; rays lower than the
    /// elevation interpolated between the two nearest azimuths give no return (the car's own body).
    pub(crate) ego_shadow: Vec<[f64; 2]>,
}

/// The shadow of KITTI's recording car under its roof-mounted HDL-64E, read off the six real sample scans
/// (`docs/simulator.md`): per 22.5-degree sector, the lowest elevation whose returns are at least
/// about half of the firings. Every SemanticKITTI sequence has the same car and mount. Why: without it the
/// lowest lasers return all round, and the simulated scans had three times the real share of points within
/// 5 m; the bonnet hides the beams below -21 degrees ahead, the boot and what is mounted behind the sensor
/// those below -17 to -20 degrees behind, the roof only the lowest beam beside.
pub(crate) fn kitti_ego_shadow() -> Vec<[f64; 2]> {
    vec![
        [-180.0, -18.2],
        [-168.75, -19.5],
        [-146.25, -23.0],
        [-123.75, -23.5],
        [-101.25, -24.5],
        [-78.75, -24.5],
        [-56.25, -24.0],
        [-33.75, -23.0],
        [-11.25, -21.0],
        [11.25, -21.5],
        [33.75, -24.0],
        [56.25, -24.8],
        [78.75, -24.8],
        [101.25, -24.5],
        [123.75, -23.5],
        [146.25, -21.5],
        [168.75, -17.0],
        [180.0, -18.2],
    ]
}

impl Default for SensorConfig {
    /// HDL-64E at KITTI's mounting: 64 beams from +2.0 to -24.9 degrees, 2083 firings (0.173 degrees), 80 m,
    /// tilted up to 1 degree, with KITTI's car's shadow.
    fn default() -> Self {
        SensorConfig {
            height: 1.73,
            beams: 64,
            top_deg: 2.0,
            bottom_deg: -24.9,
            columns: 2083,
            max_range: 80.0,
            range_noise: 0.03,
            max_tilt_deg: 1.0,
            // 0.1 m, together with a third of the lawns at road level, took the real sidewalk IoU from 0.42 to
            // 0.26 (docs/results.md): a kerb is about that high
            height_jitter: 0.0,
            ego_shadow: kitti_ego_shadow(),
        }
    }
}

impl SensorConfig {
    /// Checks that the configuration can be simulated.
    pub(crate) fn validate(&self) -> Result<()> {
        let ok = self.height > 0.0
            && self.beams >= 2
            && self.top_deg > self.bottom_deg
            && self.top_deg < 90.0
            && self.bottom_deg > -90.0
            && self.columns >= 4
            && self.max_range > 0.0
            && self.range_noise >= 0.0
            && (0.0..10.0).contains(&self.max_tilt_deg)
            && (0.0..self.height).contains(&self.height_jitter)
            && self.ego_shadow.windows(2).all(|w| w[0][0] < w[1][0])
            && self.ego_shadow.iter().all(|p| (-180.0..=180.0).contains(&p[0]) && (-90.0..90.0).contains(&p[1]))
            && self.height.is_finite()
            && self.max_range.is_finite();
        if ok {
            Ok(())
        } else {
            Err(SimError::invalid("SensorConfig", format!("sensor configuration is not usable: {self:?}")))
        }
    }

    /// Beam elevations in radians, top first. As on the HDL-64E, the upper half of the lasers is packed into
    /// the upper 38% of the field of view (denser near the horizon), the lower half spans the rest.
    pub fn elevations(&self) -> Vec<f64> {
        let fov = self.top_deg - self.bottom_deg;
        let upper = self.beams / 2;
        let lower = self.beams - upper;
        let split = self.top_deg - 0.384 * fov;
        let lower_step = (split - self.bottom_deg) / lower as f64;
        let upper_step = if upper > 1 { (self.top_deg - split) / (upper - 1) as f64 } else { 0.0 };
        let mut out = Vec::with_capacity(self.beams);
        out.extend((0..upper).map(|i| self.top_deg - i as f64 * upper_step));
        out.extend((0..lower).map(|i| split - (i + 1) as f64 * lower_step));
        out.into_iter().map(|e| e.to_radians()).collect()
    }

    /// True when the recording car hides unit direction `d` (see [`SensorConfig::ego_shadow`]).
    pub(crate) fn in_ego_shadow(&self, d: V3) -> bool {
        let Some(first) = self.ego_shadow.first() else { return false };
        let az = d[1].atan2(d[0]).to_degrees();
        let el = d[2].atan2(d[0].hypot(d[1])).to_degrees();
        let i = self.ego_shadow.partition_point(|p| p[0] <= az);
        let lowest = match (i.checked_sub(1).map(|k| self.ego_shadow[k]), self.ego_shadow.get(i)) {
            (Some(a), Some(b)) => a[1] + (b[1] - a[1]) * (az - a[0]) / (b[0] - a[0]),
            (Some(a), None) => a[1],
            (None, _) => first[1],
        };
        el < lowest
    }

    /// Unit direction of firing `column` (clockwise from behind the vehicle, as the sensor spins) at
    /// elevation `el` (radians), with the revolution's azimuth phase `phase` in [0, 1).
    pub fn direction(&self, el: f64, column: usize, phase: f64) -> V3 {
        let az = PI - (column as f64 + phase) * 2.0 * PI / self.columns as f64;
        let (se, ce) = el.sin_cos();
        let (sa, ca) = az.sin_cos();
        [ce * ca, ce * sa, se]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn beams_span_the_field_of_view() {
        let s = SensorConfig::default();
        let e = s.elevations();
        assert_eq!(e.len(), 64);
        assert!((e[0].to_degrees() - 2.0).abs() < 1e-9);
        assert!((e[63].to_degrees() + 24.9).abs() < 1e-9);
        assert!(e.windows(2).all(|w| w[0] > w[1]), "strictly decreasing");
        let up = (e[0] - e[1]).to_degrees();
        let low = (e[62] - e[63]).to_degrees();
        assert!(up < 0.4 && low > 0.45, "upper {up} lower {low} spacing");
        let d = s.direction(0.0, 0, 0.0);
        assert!((d[0] + 1.0).abs() < 1e-12, "column 0 looks backwards");
        assert!(SensorConfig { beams: 1, ..s.clone() }.validate().is_err());
        assert!(SensorConfig { height_jitter: 2.0, ..s }.validate().is_err());
    }

    #[test]
    fn the_ego_shadow_hides_the_lowest_beams_behind_and_ahead_not_above() {
        let s = SensorConfig::default();
        let hidden = |el_deg: f64, az_deg: f64| {
            let (el, az) = (el_deg.to_radians(), az_deg.to_radians());
            s.in_ego_shadow([el.cos() * az.cos(), el.cos() * az.sin(), el.sin()])
        };
        assert!(hidden(-24.9, 180.0) && hidden(-18.5, 180.0) && hidden(-18.5, -180.0), "behind");
        assert!(hidden(-22.0, 0.0) && !hidden(-20.0, 0.0), "ahead, the bonnet");
        assert!(hidden(-24.9, 90.0) && !hidden(-24.0, 90.0), "beside, only the lowest beam");
        // interpolated: azimuth -22.5 is halfway between -33.75 (-23.0) and -11.25 (-21.0)
        assert!(hidden(-22.2, -22.5) && !hidden(-21.8, -22.5));
        assert!(!hidden(-10.0, 180.0) && !hidden(10.0, 0.0), "nothing above the car");
        assert!(!SensorConfig { ego_shadow: vec![], ..s.clone() }.in_ego_shadow([0.0, 0.0, -1.0]));
        let unsorted = vec![[10.0, -20.0], [0.0, -20.0]];
        assert!(SensorConfig { ego_shadow: unsorted, ..s }.validate().is_err());
    }
}
