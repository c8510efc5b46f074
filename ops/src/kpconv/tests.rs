//! KPConv kernels against a dense reference, adjoint identities, thread-count independence, and errors.

use super::*;
use crate::neighbors::radius_neighbors;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// A random test case: a cloud on a bumpy sheet (so neighbourhoods look like LiDAR), queries a subset of the
/// supports moved slightly (like a pooling layer), real radius neighbours (capped and padded).
pub(crate) struct Case {
    pub q: Vec<[f64; 3]>,
    pub s: Vec<[f64; 3]>,
    pub nb: NeighborList,
    pub kp: Vec<[f64; 3]>,
    pub sigma: f64,
}

pub(crate) fn case(ns: usize, nq: usize, h: usize, seed: u64) -> Case {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let side = (ns as f32 * 0.06 * 0.06 / 2.0).sqrt();
    let s32: Vec<[f32; 3]> = (0..ns)
        .map(|_| {
            let x = rng.random::<f32>() * side;
            let y = rng.random::<f32>() * side;
            [x, y, 0.05 * (3.0 * x).sin() + 0.02 * rng.random::<f32>()]
        })
        .collect();
    let q32: Vec<[f32; 3]> = (0..nq)
        .map(|i| {
            let p = s32[(i * 7919) % ns];
            [p[0] + 0.004, p[1] - 0.003, p[2] + 0.002]
        })
        .collect();
    let nb = radius_neighbors(&q32, &s32, 0.15, h).unwrap();
    let kp: Vec<[f64; 3]> = (0..15)
        .map(|k| {
            if k == 0 {
                [0.0; 3]
            } else {
                let t = k as f64 * 2.4;
                let z = 1.0 - 2.0 * (k as f64 - 0.5) / 14.0;
                let r = (1.0 - z * z).sqrt();
                [0.099 * r * t.cos(), 0.099 * r * t.sin(), 0.099 * z]
            }
        })
        .collect();
    let to64 = |v: &[[f32; 3]]| v.iter().map(|p| p.map(|c| c as f64)).collect::<Vec<_>>();
    Case { q: to64(&q32), s: to64(&s32), nb, kp, sigma: 0.072 }
}

impl Case {
    pub fn geom(&self) -> KpConvGeometry<'_, f64> {
        KpConvGeometry {
            query_points: &self.q,
            support_points: &self.s,
            neighbors: &self.nb,
            kernel_points: &self.kp,
            sigma: self.sigma,
        }
    }
}

pub(crate) fn random(n: usize, seed: u64) -> Vec<f64> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    (0..n).map(|_| rng.random::<f64>() * 2.0 - 1.0).collect()
}

/// The formula, written out densely with the shadow point and zero feature row appended.
fn dense_reference(c: &Case, x: &[f64], w: &[f64], cin: usize, cout: usize) -> Vec<f64> {
    let (n, h, k) = (c.q.len(), c.nb.h(), c.kp.len());
    let mut s = c.s.clone();
    s.push([1e6; 3]);
    let mut xs = x.to_vec();
    xs.extend(std::iter::repeat_n(0.0, cin));
    let mut out = vec![0.0; n * cout];
    for i in 0..n {
        let mut a = vec![0.0; k * cin];
        for j in 0..h {
            let m = c.nb.row(i)[j] as usize;
            let y: [f64; 3] = std::array::from_fn(|d| s[m][d] - c.q[i][d]);
            for kk in 0..k {
                let d: f64 = (0..3).map(|d| (y[d] - c.kp[kk][d]).powi(2)).sum::<f64>().sqrt();
                let wt = (1.0 - d / c.sigma).max(0.0);
                for ci in 0..cin {
                    a[kk * cin + ci] += wt * xs[m * cin + ci];
                }
            }
        }
        for o in 0..cout {
            out[i * cout + o] = (0..k * cin).map(|j| a[j] * w[j * cout + o]).sum();
        }
    }
    out
}

fn rel_diff(a: &[f64], b: &[f64]) -> f64 {
    let m = b.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    a.iter().zip(b).fold(0.0f64, |d, (x, y)| d.max((x - y).abs())) / m.max(1e-300)
}

fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

#[test]
fn forward_matches_the_dense_formula() {
    let c = case(900, 300, 40, 1);
    assert!(c.nb.fill_fraction() < 0.999, "some rows must be padded");
    let (cin, cout) = (5, 7);
    let x = random(900 * cin, 2);
    let w = random(15 * cin * cout, 3);
    let got = kpconv_forward(&c.geom(), &x, &w, cin, cout).unwrap();
    let want = dense_reference(&c, &x, &w, cin, cout);
    assert!(rel_diff(&got, &want) < 1e-12, "{}", rel_diff(&got, &want));
    let nnz = kpconv_nonzero_influences(&c.geom()).unwrap();
    assert!(nnz > 0 && nnz < 300 * 40 * 15 / 3, "nnz {nnz}");
}

#[test]
fn gradients_satisfy_the_adjoint_identities() {
    // out is bilinear in (x, W): <R, f(v, W)> = <grad_x(R), v> and <R, f(x, V)> = <grad_W(R), V>.
    let c = case(700, 700, 10, 4);
    let (cin, cout) = (6, 4);
    let x = random(700 * cin, 5);
    let w = random(15 * cin * cout, 6);
    let r = random(700 * cout, 7);
    let v = random(700 * cin, 8);
    let vw = random(15 * cin * cout, 9);
    let g = c.geom();
    let gx = kpconv_grad_features(&g, &w, &r, cin, cout).unwrap();
    let gw = kpconv_grad_weights(&g, &x, &r, cin, cout).unwrap();
    let lhs_x = dot(&r, &kpconv_forward(&g, &v, &w, cin, cout).unwrap());
    let lhs_w = dot(&r, &kpconv_forward(&g, &x, &vw, cin, cout).unwrap());
    assert!((lhs_x - dot(&gx, &v)).abs() < 1e-10 * lhs_x.abs().max(1.0), "{lhs_x} vs {}", dot(&gx, &v));
    assert!((lhs_w - dot(&gw, &vw)).abs() < 1e-10 * lhs_w.abs().max(1.0), "{lhs_w} vs {}", dot(&gw, &vw));
    // And each gradient entry against the dense reference of one basis direction (a few entries).
    for &j in &[0usize, 17, 311, 700 * cin - 1] {
        let mut e = vec![0.0; 700 * cin];
        e[j] = 1.0;
        let want = dot(&r, &dense_reference(&c, &e, &w, cin, cout));
        assert!((gx[j] - want).abs() < 1e-12 * want.abs().max(1.0), "grad_x[{j}]");
    }
}

#[test]
fn results_are_bit_identical_across_thread_counts() {
    // Several blocks and several dW chunks, in f32 (the training type).
    let c = case(5000, 5000, 20, 10);
    let (cin, cout) = (16, 8);
    let to32 = |v: &[[f64; 3]]| v.iter().map(|p| p.map(|a| a as f32)).collect::<Vec<_>>();
    let (q, s, kp) = (to32(&c.q), to32(&c.s), to32(&c.kp));
    let g =
        KpConvGeometry { query_points: &q, support_points: &s, neighbors: &c.nb, kernel_points: &kp, sigma: 0.072f32 };
    let x: Vec<f32> = random(5000 * cin, 11).iter().map(|&v| v as f32).collect();
    let w: Vec<f32> = random(15 * cin * cout, 12).iter().map(|&v| v as f32).collect();
    let r: Vec<f32> = random(5000 * cout, 13).iter().map(|&v| v as f32).collect();
    let run = |t: usize| {
        rayon::ThreadPoolBuilder::new().num_threads(t).build().unwrap().install(|| {
            (
                kpconv_forward(&g, &x, &w, cin, cout).unwrap(),
                kpconv_grad_features(&g, &w, &r, cin, cout).unwrap(),
                kpconv_grad_weights(&g, &x, &r, cin, cout).unwrap(),
            )
        })
    };
    let one = run(1);
    assert_eq!(one, run(2));
    assert_eq!(one, run(3));
    assert!(one.0.iter().any(|&v| v != 0.0) && one.1.iter().any(|&v| v != 0.0));
}

#[test]
fn shape_and_value_errors_name_the_tensor() {
    let c = case(200, 100, 8, 20);
    let g = c.geom();
    let x = random(200 * 3, 1);
    let w = random(15 * 3 * 2, 2);
    let e = kpconv_forward(&g, &x[..597], &w, 3, 2).unwrap_err();
    assert!(e.to_string().contains("features has 597 values, expected [200, 3]"), "{e}");
    let e = kpconv_forward(&g, &x, &w[..80], 3, 2).unwrap_err();
    assert!(e.to_string().contains("weights has 80 values"), "{e}");
    let e = kpconv_grad_features(&g, &w, &random(99 * 2, 3), 3, 2).unwrap_err();
    assert!(e.to_string().contains("grad_out has 198 values, expected [100, 2]"), "{e}");
    let mut bad = g;
    bad.query_points = &c.q[..99];
    let e = kpconv_forward(&bad, &x, &w, 3, 2).unwrap_err();
    assert!(e.to_string().contains("query_points has 99 rows"), "{e}");
    let mut s = c.s.clone();
    s[5][1] = f64::NAN;
    let mut bad = g;
    bad.support_points = &s;
    let e = kpconv_forward(&bad, &x, &w, 3, 2).unwrap_err();
    assert!(e.to_string().contains("support_points row 5"), "{e}");
    let mut bad = g;
    bad.sigma = 0.0;
    assert!(kpconv_forward(&bad, &x, &w, 3, 2).is_err());
}
