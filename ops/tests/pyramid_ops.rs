//! The ops together the way the network uses them, on a pyramid built from a simulated LiDAR scan: a KPConv over
//! `neighbors[0]`, a strided KPConv and a max-pool shortcut over `pools[0]`, and a nearest upsample back over
//! `upsamples[0]`, gradient-checked end to end in f64 (fast mode) and compared in f32.

use autograd::gradcheck::{check_f32_matches_f64, gradcheck, uniform, Options};
use autograd::{Float, Result, Tensor, Var};
use ops::{
    conv_kernel_points, grid_subsample_points, kernel_disposition, kpconv, max_pool, nearest_upsample,
    DispositionConfig, NeighborList, Pyramid, PyramidConfig, SharedKpConvGeometry,
};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use std::sync::Arc;

struct Setup {
    pyr: Pyramid,
    lists: [Arc<NeighborList>; 3],
    kp0: Vec<[f64; 3]>,
    kp1: Vec<[f64; 3]>,
    sigma: f64,
}

fn setup() -> Setup {
    // A simulated scan's points within 6 m of the sensor: a few thousand after subsampling.
    let scan = sim::simulate_scan(3, &Default::default()).0;
    let near: Vec<[f32; 3]> = scan.xyz.into_iter().filter(|p| p[0] * p[0] + p[1] * p[1] < 36.0).collect();
    let cfg = PyramidConfig { layers: 3, first_dl: 0.1, neighbor_limits: vec![10, 12, 14], ..Default::default() };
    let p0 = grid_subsample_points(&near, cfg.first_dl).unwrap();
    let pyr = Pyramid::build(p0, &cfg).unwrap();
    let unit = kernel_disposition(15, 5, &DispositionConfig { candidates: 4, ..Default::default() }).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(9);
    let r0 = cfg.radius(0) as f64;
    let kp0 = conv_kernel_points(&unit, r0, 0.01, &mut rng);
    let kp1 = conv_kernel_points(&unit, r0, 0.01, &mut rng);
    // The tape ops share their lists through `Arc`s (a network would wrap them once per scan).
    let lists = [pyr.neighbors[0].clone(), pyr.pools[0].clone(), pyr.upsamples[0].clone()].map(Arc::new);
    Setup { pyr, lists, kp0, kp1, sigma: cfg.sigma(0) as f64 }
}

fn pts<T: Float>(p: &[[f32; 3]]) -> Arc<[[T; 3]]> {
    p.iter().map(|q| q.map(|c| T::from_f64(c as f64))).collect()
}

fn kps<T: Float>(p: &[[f64; 3]]) -> Tensor<T> {
    Tensor::new(p.iter().flatten().map(|&v| T::from_f64(v)).collect(), &[p.len(), 3]).unwrap()
}

/// conv0 = kpconv(x, W0) on layer 0; coarse = kpconv_strided(conv0, W1) + max_pool(conv0) on layer 1;
/// out = conv0 + nearest_upsample(coarse).
fn block<T: Float>(s: &Setup, v: &[Var<T>]) -> Result<Var<T>> {
    let (p0, p1) = (pts::<T>(&s.pyr.points[0]), pts::<T>(&s.pyr.points[1]));
    let sigma = T::from_f64(s.sigma);
    let same = SharedKpConvGeometry {
        query_points: p0.clone(),
        support_points: p0.clone(),
        neighbors: s.lists[0].clone(),
        kernel_points: kps(&s.kp0),
        sigma,
    };
    let strided = SharedKpConvGeometry {
        query_points: p1,
        neighbors: s.lists[1].clone(),
        kernel_points: kps(&s.kp1),
        ..same.clone()
    };
    let conv0 = kpconv(&same, &v[0], &v[1])?;
    let strided = kpconv(&strided, &conv0, &v[2])?;
    let coarse = strided.add(&max_pool(&conv0, &s.lists[1])?)?;
    conv0.add(&nearest_upsample(&coarse, &s.lists[2])?)
}

#[test]
fn pyramid_block_gradients_end_to_end() {
    let s = setup();
    let sizes = s.pyr.sizes();
    assert!(sizes[0] > 1000 && sizes[1] > 200, "{sizes:?}");
    let (cin, c) = (3, 4);
    let inputs = vec![
        uniform(&[sizes[0], cin], -1.0, 1.0, 1),
        uniform(&[15, cin, c], -1.0, 1.0, 2),
        uniform(&[15, c, c], -1.0, 1.0, 3),
    ];
    let f = |v: &[Var<f64>]| block(&s, v);
    let opts = Options { fast: Some(true), projections: 4, ..Options::default() };
    let report = gradcheck("pyramid block", f, &inputs, &opts).unwrap();
    println!(
        "pyramid block {sizes:?}: {} projections checked, max |a - n| {:.2e}",
        report.compared, report.max_abs_err
    );
    let worst = check_f32_matches_f64("pyramid block", f, |v: &[Var<f32>]| block(&s, v), &inputs, 1e-4).unwrap();
    println!("f32 vs f64: {worst:.2e} relative");
}
