//! The sensor model: a Velodyne HDL-64E-like spinning LiDAR (beam elevations, azimuth step, range, noise).

use super::shape::V3;
use crate::error::{Result, TrainError};
use serde::{Deserialize, Serialize};
use std::f64::consts::PI;

/// Geometry and noise of the simulated LiDAR.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SensorConfig {
    /// Height of the optical centre above the ground (metres); KITTI's is 1.73.
    pub height: f64,
    /// Number of beams (lasers).
    pub beams: usize,
    /// Elevation of the top beam (degrees).
    pub top_deg: f64,
    /// Elevation of the bottom beam (degrees).
    pub bottom_deg: f64,
    /// Firings per revolution (360 / azimuth step).
    pub columns: usize,
    /// Farthest return (metres).
    pub max_range: f64,
    /// Standard deviation of the range noise (metres); clipped at 3 sigma.
    pub range_noise: f64,
    /// Largest pitch and roll (degrees) of the sensor against the scene, drawn uniformly per scan: a tilted
    /// mount or a sloping road, so that the ground is not always at exactly the mounting height.
    pub max_tilt_deg: f64,
}

impl Default for SensorConfig {
    /// HDL-64E at KITTI's mounting: 64 beams from +2.0 to -24.9 degrees, 2083 firings (0.173 degrees), 80 m,
    /// tilted up to 1 degree.
    fn default() -> Self {
        SensorConfig {
            height: 1.73,
            beams: 64,
            top_deg: 2.0,
            bottom_deg: -24.9,
            columns: 2083,
            max_range: 80.0,
            range_noise: 0.012,
            max_tilt_deg: 1.0,
        }
    }
}

impl SensorConfig {
    /// Checks that the configuration can be simulated.
    pub fn validate(&self) -> Result<()> {
        let ok = self.height > 0.0
            && self.beams >= 2
            && self.top_deg > self.bottom_deg
            && self.top_deg < 90.0
            && self.bottom_deg > -90.0
            && self.columns >= 4
            && self.max_range > 0.0
            && self.range_noise >= 0.0
            && (0.0..10.0).contains(&self.max_tilt_deg)
            && self.height.is_finite()
            && self.max_range.is_finite();
        if ok {
            Ok(())
        } else {
            Err(TrainError::invalid("SensorConfig", format!("sensor configuration is not usable: {self:?}")))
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
        assert!(SensorConfig { beams: 1, ..s }.validate().is_err());
    }
}
