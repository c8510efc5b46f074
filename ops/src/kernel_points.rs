//! Kernel point dispositions: K points in 3-D, one pinned at the centre, spread by a repulsion optimisation
//! (KPConv's `kernel_point_optimization_debug`), then placed per convolution with a random rotation about z,
//! a little noise and the layer's radius.

use crate::error::{OpsError, Result};
use autograd::Float;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;

/// Settings of the repulsion optimisation (defaults are KPConv's).
#[derive(Clone, Debug)]
pub struct DispositionConfig {
    /// Independent random starts; the one that ends with the smallest maximum gradient norm is kept.
    pub candidates: usize,
    /// Most descent steps per start.
    pub max_steps: usize,
    /// Mean distance of the non-centre points to the centre after rescaling (unit radius).
    pub mean_radius: f64,
}

impl Default for DispositionConfig {
    fn default() -> Self {
        DispositionConfig { candidates: 100, max_steps: 10_000, mean_radius: 0.66 }
    }
}

/// The outcome of one optimised start: its points and the largest gradient norm at its last step.
struct Candidate {
    points: Vec<[f64; 3]>,
    max_grad: f64,
}

/// Gradient of `E = sum_{i<j} 1/|x_i - x_j| + 5 sum_i |x_i|^2` for every point (KPConv's form, with the
/// same `+1e-6` in the denominator), and the gradient norms.
fn gradients(p: &[[f64; 3]], g: &mut [[f64; 3]], norms: &mut [f64]) {
    for (j, gj) in g.iter_mut().enumerate() {
        let mut acc = [10.0 * p[j][0], 10.0 * p[j][1], 10.0 * p[j][2]];
        for (i, pi) in p.iter().enumerate() {
            if i == j {
                continue;
            }
            let d = [pi[0] - p[j][0], pi[1] - p[j][1], pi[2] - p[j][2]];
            let d2 = d[0] * d[0] + d[1] * d[1] + d[2] * d[2];
            let den = d2 * d2.sqrt() + 1e-6;
            for a in 0..3 {
                acc[a] += d[a] / den;
            }
        }
        *gj = acc;
        norms[j] = (acc[0] * acc[0] + acc[1] * acc[1] + acc[2] * acc[2]).sqrt();
    }
}

fn optimise_one(k: usize, seed: u64, candidate: usize, max_steps: usize) -> Candidate {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    rng.set_stream(candidate as u64);
    // Uniform start in the ball |x|^2 < 0.5 (rejection from [-1, 1]^3); point 0 is the fixed centre.
    let mut p = vec![[0.0f64; 3]; k];
    for q in p.iter_mut().skip(1) {
        loop {
            let c: [f64; 3] = std::array::from_fn(|_| rng.random::<f64>() * 2.0 - 1.0);
            if c[0] * c[0] + c[1] * c[1] + c[2] * c[2] < 0.5 {
                *q = c;
                break;
            }
        }
    }
    let mut g = vec![[0.0; 3]; k];
    let mut norms = vec![0.0; k];
    let mut old = vec![f64::INFINITY; k];
    let mut moving_factor = 1e-2;
    let clip = 0.05;
    for _ in 0..max_steps {
        gradients(&p, &mut g, &mut norms);
        let change = (1..k).map(|j| (old[j] - norms[j]).abs()).fold(0.0, f64::max);
        if change < 1e-5 {
            break;
        }
        old.copy_from_slice(&norms);
        for j in 1..k {
            let step = (moving_factor * norms[j]).min(clip) / (norms[j] + 1e-6);
            for a in 0..3 {
                p[j][a] -= step * g[j][a];
            }
        }
        moving_factor *= 0.9995;
    }
    let max_grad = norms.iter().copied().fold(0.0, f64::max);
    Candidate { points: p, max_grad }
}

/// The unit kernel disposition for `k` points (point 0 at the origin), deterministic for `seed`; the
/// non-centre points have mean distance `cfg.mean_radius` to the centre.
pub fn kernel_disposition(k: usize, seed: u64, cfg: &DispositionConfig) -> Result<Vec<[f64; 3]>> {
    const OP: &str = "kernel_disposition";
    if !(2..=64).contains(&k) {
        return Err(OpsError::new(OP, format!("k = {k} kernel points: the repulsion optimisation supports 2..=64")));
    }
    if cfg.candidates == 0 || !(cfg.mean_radius.is_finite() && cfg.mean_radius > 0.0) {
        return Err(OpsError::new(
            OP,
            format!(
                "candidates = {} must be >= 1 and mean_radius = {} finite and > 0",
                cfg.candidates, cfg.mean_radius
            ),
        ));
    }
    let cands: Vec<Candidate> =
        (0..cfg.candidates).into_par_iter().map(|c| optimise_one(k, seed, c, cfg.max_steps)).collect();
    // Smallest final gradient; the first such candidate on ties (collect keeps index order).
    let best = cands
        .iter()
        .enumerate()
        .min_by(|a, b| a.1.max_grad.total_cmp(&b.1.max_grad).then(a.0.cmp(&b.0)))
        .map(|(_, c)| c)
        .expect("at least one candidate");
    let mean_r =
        best.points[1..].iter().map(|q| (q[0] * q[0] + q[1] * q[1] + q[2] * q[2]).sqrt()).sum::<f64>() / (k - 1) as f64;
    let s = cfg.mean_radius / mean_r;
    Ok(best.points.iter().map(|q| q.map(|v| v * s)).collect())
}

/// A standard normal draw (Box-Muller; `rand_distr` is not a dependency).
fn normal(rng: &mut impl Rng) -> f64 {
    let u1 = 1.0 - rng.random::<f64>(); // in (0, 1]
    let u2 = rng.random::<f64>();
    (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
}

/// The kernel points of one convolution: the unit disposition plus Gaussian noise (`noise` at unit scale,
/// KPConv uses 0.01), scaled by the conv radius, then rotated about z by a uniform angle (KPConv's order).
pub fn conv_kernel_points<T: Float>(unit: &[[f64; 3]], radius: f64, noise: f64, rng: &mut impl Rng) -> Vec<[T; 3]> {
    let theta = rng.random::<f64>() * std::f64::consts::TAU;
    let (s, c) = theta.sin_cos();
    unit.iter()
        .map(|p| {
            let q: [f64; 3] = std::array::from_fn(|a| (p[a] + noise * normal(rng)) * radius);
            // Row vector times R, R = [[c, -s, 0], [s, c, 0], [0, 0, 1]].
            [T::from_f64(q[0] * c + q[1] * s), T::from_f64(-q[0] * s + q[1] * c), T::from_f64(q[2])]
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn dist(a: &[f64; 3], b: &[f64; 3]) -> f64 {
        (0..3).map(|i| (a[i] - b[i]).powi(2)).sum::<f64>().sqrt()
    }

    #[test]
    fn disposition_is_spread_centred_scaled_and_seeded() {
        let cfg = DispositionConfig { candidates: 16, ..Default::default() };
        let p = kernel_disposition(15, 42, &cfg).unwrap();
        assert_eq!(p.len(), 15);
        assert_eq!(p[0], [0.0; 3], "the centre point stays at the origin");
        let mean_r: f64 = p[1..].iter().map(|q| dist(q, &[0.0; 3])).sum::<f64>() / 14.0;
        assert!((mean_r - 0.66).abs() < 1e-12, "mean radius {mean_r}");
        let mut min_d = f64::INFINITY;
        for i in 0..15 {
            for j in 0..i {
                min_d = min_d.min(dist(&p[i], &p[j]));
            }
        }
        // 14 points on a sphere of radius 0.66 spaced evenly are ~0.6 apart; a clumped or
        // unconverged start would put some pair much closer.
        assert!(min_d > 0.45, "minimum pairwise distance {min_d}");
        // Outer points sit near one shell (the quadratic pull balances the repulsion).
        for q in &p[1..] {
            let r = dist(q, &[0.0; 3]);
            assert!((r - 0.66).abs() < 0.1, "radius {r}");
        }
        assert_eq!(p, kernel_disposition(15, 42, &cfg).unwrap());
        assert_ne!(p, kernel_disposition(15, 43, &cfg).unwrap());
    }

    #[test]
    fn conv_points_are_rotated_about_z_noised_and_scaled() {
        let cfg = DispositionConfig { candidates: 4, ..Default::default() };
        let unit = kernel_disposition(15, 7, &cfg).unwrap();
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let kp: Vec<[f64; 3]> = conv_kernel_points(&unit, 0.15, 0.0, &mut rng);
        // Without noise: heights scale exactly, horizontal radii are preserved by the z rotation.
        for (u, k) in unit.iter().zip(&kp) {
            assert!((k[2] - 0.15 * u[2]).abs() < 1e-12);
            let ru = (u[0] * u[0] + u[1] * u[1]).sqrt() * 0.15;
            let rk = (k[0] * k[0] + k[1] * k[1]).sqrt();
            assert!((ru - rk).abs() < 1e-12);
        }
        let moved = unit.iter().zip(&kp).any(|(u, k)| (k[0] - 0.15 * u[0]).abs() > 1e-3);
        assert!(moved, "a random rotation moves some point");
        let mut rng = ChaCha8Rng::seed_from_u64(2);
        let noisy: Vec<[f32; 3]> = conv_kernel_points(&unit, 0.15, 0.01, &mut rng);
        assert_ne!(noisy[0], [0.0; 3], "noise moves the centre slightly too");
        assert!(noisy[0].iter().all(|v| v.abs() < 0.15 * 0.05));
    }

    #[test]
    fn bad_sizes_are_errors() {
        assert!(kernel_disposition(1, 0, &DispositionConfig::default()).is_err());
        let cfg = DispositionConfig { candidates: 0, ..Default::default() };
        assert!(kernel_disposition(15, 0, &cfg).is_err());
    }
}
