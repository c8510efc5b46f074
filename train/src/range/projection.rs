//! The spherical projection of a scan onto a range image, as RangeNet++ / SalsaNext do it for the
//! HDL-64E: `u = 0.5 (1 - atan2(y, x) / pi) W`, `v = (1 - (pitch + |fov_down|) / fov) H`, floored and
//! clamped; points are written in order of decreasing range, so the closest point of a pixel wins. The
//! five input channels [range, x, y, z, remission] are normalised with SemanticKITTI's statistics and
//! multiplied by the valid-pixel mask. Labels are projected the same way (the winner's label). SalsaNext's
//! augmentation (each with probability 0.5: y flip, translation, rotation about z) moves the points before
//! the projection.

use crate::data::DataRng;
use crate::error::{Context, Result, TrainError};
use autograd::Tensor;
use rand::Rng;

/// SemanticKITTI means of [range, x, y, z, remission] (SalsaNext's `arch_cfg.yaml`).
pub(crate) const CHANNEL_MEANS: [f32; 5] = [12.12, 10.88, 0.23, -1.04, 0.21];
/// SemanticKITTI standard deviations of [range, x, y, z, remission].
pub(crate) const CHANNEL_STDS: [f32; 5] = [12.32, 11.47, 6.91, 0.86, 0.16];
/// Input channels of the range image.
pub(crate) const CHANNELS: usize = 5;

/// The sensor's vertical field of view and the image size.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Projection {
    /// Image rows.
    pub height: usize,
    /// Image columns.
    pub width: usize,
    /// Upper edge of the field of view, degrees (3).
    pub fov_up_deg: f64,
    /// Lower edge, degrees (-25).
    pub fov_down_deg: f64,
}

impl Projection {
    /// The HDL-64E projection at `height x width` (RangeNet++: 64 x 2048, fov +3 / -25 degrees).
    pub(crate) fn hdl64(height: usize, width: usize) -> Self {
        Projection { height, width, fov_up_deg: 3.0, fov_down_deg: -25.0 }
    }

    /// Pixel `(v, u)` of a point (any finite point; the origin maps to pitch 0).
    pub(crate) fn pixel(&self, p: [f32; 3]) -> (usize, usize) {
        let (x, y, z) = (p[0] as f64, p[1] as f64, p[2] as f64);
        let r = (x * x + y * y + z * z).sqrt();
        let pitch = if r > 0.0 { (z / r).clamp(-1.0, 1.0).asin() } else { 0.0 };
        let yaw = y.atan2(x);
        let (up, down) = (self.fov_up_deg.to_radians(), self.fov_down_deg.to_radians());
        let fov = up + down.abs();
        let u = 0.5 * (1.0 - yaw / std::f64::consts::PI) * self.width as f64;
        let v = (1.0 - (pitch + down.abs()) / fov) * self.height as f64;
        let clamp = |t: f64, n: usize| (t.floor().max(0.0) as usize).min(n - 1);
        (clamp(v, self.height), clamp(u, self.width))
    }
}

/// A projected scan.
#[derive(Clone, Debug)]
pub struct RangeImage {
    /// Rows.
    pub(crate) height: usize,
    /// Columns.
    pub(crate) width: usize,
    /// Pixel `v * width + u` of every point (also of points that lost their pixel to a closer one).
    pub(crate) pixel_of_point: Vec<u32>,
    /// Range of every point, metres.
    pub(crate) point_range: Vec<f32>,
    /// The point shown in each pixel (`None` where empty).
    pub(crate) point_of_pixel: Vec<Option<u32>>,
    /// The normalised input `[H, W, 5]`, zero on empty pixels.
    pub input: Tensor<f32>,
}

impl RangeImage {
    /// Range of each pixel (`f32::INFINITY` where empty).
    pub(crate) fn pixel_range(&self) -> Vec<f32> {
        self.point_of_pixel.iter().map(|p| p.map_or(f32::INFINITY, |i| self.point_range[i as usize])).collect()
    }

    /// `values` of the points carried to their pixels (`empty` where no point).
    pub(crate) fn project_values<V: Copy>(&self, values: &[V], empty: V) -> Vec<V> {
        self.point_of_pixel.iter().map(|p| p.map_or(empty, |i| values[i as usize])).collect()
    }

    /// Indices of the pixels that show a point, in pixel order.
    pub(crate) fn valid_pixels(&self) -> Vec<u32> {
        (0..self.point_of_pixel.len() as u32).filter(|&i| self.point_of_pixel[i as usize].is_some()).collect()
    }
}

/// Projects `points` with their `remission`; errors name `what` and the first non-finite point.
pub(crate) fn project(points: &[[f32; 3]], remission: &[f32], proj: &Projection, what: &str) -> Result<RangeImage> {
    if points.len() != remission.len() {
        return Err(TrainError::invalid(
            what,
            format!("{} points but {} remission values", points.len(), remission.len()),
        ));
    }
    if let Some(i) = points.iter().position(|p| !p.iter().all(|c| c.is_finite())) {
        return Err(TrainError::invalid(what, format!("point {i} is not finite: {:?}", points[i])));
    }
    let (h, w) = (proj.height, proj.width);
    let range: Vec<f32> = points.iter().map(|p| (p[0] * p[0] + p[1] * p[1] + p[2] * p[2]).sqrt()).collect();
    let pixel_of_point: Vec<u32> = points
        .iter()
        .map(|&p| {
            let (v, u) = proj.pixel(p);
            (v * w + u) as u32
        })
        .collect();
    // Decreasing range, ties by index: the closest point is written last and wins its pixel.
    let mut order: Vec<u32> = (0..points.len() as u32).collect();
    order.sort_by(|&a, &b| range[b as usize].total_cmp(&range[a as usize]).then(b.cmp(&a)));
    let mut point_of_pixel = vec![None; h * w];
    for &i in &order {
        point_of_pixel[pixel_of_point[i as usize] as usize] = Some(i);
    }
    let mut input = vec![0.0f32; h * w * CHANNELS];
    for (px, p) in point_of_pixel.iter().enumerate() {
        if let Some(i) = *p {
            let i = i as usize;
            let raw = [range[i], points[i][0], points[i][1], points[i][2], remission[i]];
            for c in 0..CHANNELS {
                input[px * CHANNELS + c] = (raw[c] - CHANNEL_MEANS[c]) / CHANNEL_STDS[c];
            }
        }
    }
    let input = Tensor::new(input, &[h, w, CHANNELS]).context(what)?;
    Ok(RangeImage { height: h, width: w, pixel_of_point, point_range: range, point_of_pixel, input })
}

/// SalsaNext's training augmentation of the points, each part with probability 0.5: negate y; translate
/// by U(-5, 5), U(-3, 3), U(-1, 0) m; rotate about z by N(0, 90) degrees (only with `rotate`; the angle is
/// drawn either way, so the other parts are the same draws with and without it).
pub(crate) fn salsanext_augment(points: &[[f32; 3]], rng: &mut DataRng, rotate: bool) -> Vec<[f32; 3]> {
    let flip = rng.random::<f64>() < 0.5;
    let shift = (rng.random::<f64>() < 0.5)
        .then(|| [rng.random_range(-5.0..5.0), rng.random_range(-3.0..3.0), rng.random_range(-1.0..0.0)]);
    let angle = (rng.random::<f64>() < 0.5).then(|| {
        // Box-Muller: platform-independent normal draw.
        let (u1, u2): (f64, f64) = (1.0 - rng.random::<f64>(), rng.random());
        (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos() * 90f64.to_radians()
    });
    let (s, c) = angle.filter(|_| rotate).map_or((0.0, 1.0), f64::sin_cos);
    points
        .iter()
        .map(|p| {
            let (mut x, mut y, mut z) = (p[0] as f64, p[1] as f64, p[2] as f64);
            if flip {
                y = -y;
            }
            if let Some(t) = shift {
                x += t[0];
                y += t[1];
                z += t[2];
            }
            [(c * x - s * y) as f32, (s * x + c * y) as f32, z as f32]
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    #[test]
    fn hand_made_points_land_on_predicted_pixels() {
        let proj = Projection::hdl64(64, 2048);
        // Straight ahead (yaw 0) at pitch 0: u = W/2, v = (1 - 25/28) 64 = 6.857 -> 6.
        assert_eq!(proj.pixel([10.0, 0.0, 0.0]), (6, 1024));
        // Behind (yaw pi): u = 0; to the left (yaw pi/2): u = W/4.
        assert_eq!(proj.pixel([-10.0, 1e-6, 0.0]).1, 0);
        assert_eq!(proj.pixel([0.0, 10.0, 0.0]), (6, 512));
        // Pitch -25 deg is the bottom edge (v = H, clamped to 63); +3 deg the top (v = 0).
        let down = (-25f64).to_radians();
        assert_eq!(proj.pixel([(10.0 * down.cos()) as f32, 0.0, (10.0 * down.sin() + 1e-4) as f32]).0, 63);
        let up = 2.9f64.to_radians();
        assert_eq!(proj.pixel([(10.0 * up.cos()) as f32, 0.0, (10.0 * up.sin()) as f32]).0, 0);
        // Far above the field of view is clamped too.
        assert_eq!(proj.pixel([1.0, 0.0, 5.0]).0, 0);
    }

    #[test]
    fn closest_point_wins_and_channels_are_normalised() {
        let proj = Projection::hdl64(64, 2048);
        let pts = [[20.0, 0.0, 0.0], [10.0, 0.0, 0.0], [0.0, 10.0, 0.0]];
        let img = project(&pts, &[0.5, 0.25, 0.0], &proj, "scan").unwrap();
        let px = 6 * 2048 + 1024;
        assert_eq!(img.pixel_of_point[0], px as u32);
        assert_eq!(img.point_of_pixel[px], Some(1), "the 10 m point hides the 20 m one");
        assert_eq!(img.valid_pixels(), vec![(6 * 2048 + 512) as u32, px as u32]);
        let x = &img.input.data()[px * 5..px * 5 + 5];
        let want = [
            (10.0 - 12.12) / 12.32,
            (10.0 - 10.88) / 11.47,
            (0.0 - 0.23) / 6.91,
            (0.0 + 1.04) / 0.86,
            (0.25 - 0.21) / 0.16,
        ];
        for (a, b) in x.iter().zip(want) {
            assert!((a - b).abs() < 1e-6);
        }
        assert!(img.input.data()[..5].iter().all(|&v| v == 0.0), "empty pixels are masked to 0");
        assert_eq!(img.project_values(&[7u32, 8, 9], 0)[px], 8);
        assert_eq!(img.pixel_range()[px], 10.0);
        assert!(img.pixel_range()[0].is_infinite());
        assert!(project(&[[f32::NAN, 0.0, 0.0]], &[0.0], &proj, "scan 08/000001")
            .unwrap_err()
            .to_string()
            .contains("08/000001"));
    }

    #[test]
    fn augmentation_is_seeded_and_rigid() {
        let pts = vec![[1.0, 2.0, 0.5], [-3.0, 0.5, -1.0]];
        let a = salsanext_augment(&pts, &mut DataRng::seed_from_u64(3), true);
        assert_eq!(a, salsanext_augment(&pts, &mut DataRng::seed_from_u64(3), true));
        let d =
            |p: [f32; 3], q: [f32; 3]| ((p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2) + (p[2] - q[2]).powi(2)).sqrt();
        assert!((d(a[0], a[1]) - d(pts[0], pts[1])).abs() < 1e-5, "flip, shift and rotation keep distances");
        let moved = (0..20).filter(|&s| salsanext_augment(&pts, &mut DataRng::seed_from_u64(s), true) != pts).count();
        assert!(moved >= 15, "{moved} of 20 seeds changed the points");
    }

    #[test]
    fn without_rotation_the_augmentation_only_flips_and_shifts() {
        let pts = vec![[1.0, 2.0, 0.5], [-3.0, 0.5, -1.0]];
        let mut rotated = 0;
        for seed in 0..20 {
            let a = salsanext_augment(&pts, &mut DataRng::seed_from_u64(seed), false);
            // Without rotation the offset between the two points is kept up to the sign of y.
            let (d, e) = ([a[1][0] - a[0][0], a[1][1] - a[0][1]], [pts[1][0] - pts[0][0], pts[1][1] - pts[0][1]]);
            assert!((d[0] - e[0]).abs() < 1e-5 && (d[1].abs() - e[1].abs()).abs() < 1e-5, "seed {seed}: {a:?}");
            let full = salsanext_augment(&pts, &mut DataRng::seed_from_u64(seed), true);
            rotated += usize::from(full != a);
        }
        assert!(rotated >= 5, "only {rotated} of 20 seeds drew a rotation");
    }
}
