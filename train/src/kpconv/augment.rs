//! Training augmentation of the coordinates the network sees (KPConv's `augmentation_transform`):
//! a rotation about z, an anisotropic scale per axis with an optional x flip, then Gaussian noise.

use crate::config::AugmentConfig;
use rand::Rng;

/// What one draw of the augmentation did (for logs and tests).
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct AugmentDraw {
    /// Rotation angle about z, radians.
    pub(crate) angle: f64,
    /// Scale per axis, the x flip included as a negative x scale.
    pub(crate) scale: [f64; 3],
    /// True when the remission feature is to be zeroed for this scan.
    pub(crate) drop_remission: bool,
}

/// Draws the augmentation parameters of one scan.
pub(crate) fn draw(cfg: &AugmentConfig, rng: &mut impl Rng) -> AugmentDraw {
    let angle = match (cfg.rotate, cfg.rotate_max_deg) {
        (false, _) => 0.0,
        // The full turn draws as it always did, so runs from before the limit keep their bits.
        (true, m) if m >= 180.0 => rng.random_range(0.0..std::f64::consts::TAU),
        (true, m) => rng.random_range(-m.to_radians()..m.to_radians()),
    };
    let mut scale = [1.0; 3];
    for s in &mut scale {
        *s = if cfg.scale_max > cfg.scale_min { rng.random_range(cfg.scale_min..cfg.scale_max) } else { cfg.scale_min };
    }
    if rng.random_bool(cfg.flip_x) {
        scale[0] = -scale[0];
    }
    let drop_remission = rng.random_bool(cfg.remission_drop);
    AugmentDraw { angle, scale, drop_remission }
}

/// Standard normal draw (Box-Muller, the same stream on every platform).
fn normal(rng: &mut impl Rng) -> f64 {
    let u1: f64 = 1.0 - rng.random::<f64>();
    let u2: f64 = rng.random();
    (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
}

/// Applies a drawn augmentation to `points`: rotate about z, scale, then add noise of `cfg.noise_sigma`.
pub(crate) fn augment_points(
    points: &[[f32; 3]],
    d: &AugmentDraw,
    noise_sigma: f64,
    rng: &mut impl Rng,
) -> Vec<[f32; 3]> {
    let (s, c) = d.angle.sin_cos();
    points
        .iter()
        .map(|p| {
            let (x, y, z) = (p[0] as f64, p[1] as f64, p[2] as f64);
            let r = [c * x - s * y, s * x + c * y, z];
            let mut out = [0f32; 3];
            for a in 0..3 {
                let noise = if noise_sigma > 0.0 { noise_sigma * normal(rng) } else { 0.0 };
                out[a] = (r[a] * d.scale[a] + noise) as f32;
            }
            out
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::TrainConfig;
    use rand::SeedableRng;

    #[test]
    fn draws_stay_in_range_and_transform_as_documented() {
        let cfg = TrainConfig::preset("paper").unwrap().augment;
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        let mut flips = 0;
        for _ in 0..400 {
            let d = draw(&cfg, &mut rng);
            assert!((0.0..std::f64::consts::TAU).contains(&d.angle));
            assert!(d.scale.iter().all(|s| (0.8..1.2).contains(&s.abs())));
            assert!(d.scale[1] > 0.0 && d.scale[2] > 0.0);
            flips += (d.scale[0] < 0.0) as usize;
        }
        assert!((150..250).contains(&flips), "{flips} flips of 400");
        // A limited rotation stays within +-limit and uses both signs.
        let limited = AugmentConfig { rotate_max_deg: 30.0, ..cfg.clone() };
        let angles: Vec<f64> = (0..200).map(|_| draw(&limited, &mut rng).angle.to_degrees()).collect();
        assert!(angles.iter().all(|a| a.abs() <= 30.0), "{angles:?}");
        assert!(angles.iter().any(|&a| a < -20.0) && angles.iter().any(|&a| a > 20.0));
        // A quarter turn then scale (2, 3, 4), no noise: (1, 0, 1) -> (0, 1, 1) -> (0, 3, 4).
        let d = AugmentDraw { angle: std::f64::consts::FRAC_PI_2, scale: [2.0, 3.0, 4.0], drop_remission: false };
        let out = augment_points(&[[1.0, 0.0, 1.0]], &d, 0.0, &mut rng);
        assert!((out[0][0]).abs() < 1e-6 && (out[0][1] - 3.0).abs() < 1e-6 && (out[0][2] - 4.0).abs() < 1e-6);
        // Noise of 1 mm moves points by about 1 mm.
        let id = AugmentDraw { angle: 0.0, scale: [1.0; 3], drop_remission: false };
        let pts = vec![[0.0f32; 3]; 2000];
        let moved = augment_points(&pts, &id, 0.001, &mut rng);
        let rms = (moved.iter().flatten().map(|&v| (v as f64).powi(2)).sum::<f64>() / 6000.0).sqrt();
        assert!((rms - 0.001).abs() < 1e-4, "{rms}");
    }
}
