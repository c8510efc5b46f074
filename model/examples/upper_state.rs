//! Shows the cost of the dirty AVX upper state that faer's GEMM kernels leave behind (see
//! `model::simd_state`): the weighted cross-entropy on 80k points, on fresh threads, after one f32 GEMM
//! through `autograd`'s `matmul`, and after `clear_upper_state`.
//!
//! `cargo run --release -p model --example upper_state`

use autograd::gradcheck::uniform;
use autograd::Var;
use model::loss::{weighted_cross_entropy, ScanTargets, SmallInstanceRule, NUM_CLASSES};
use std::time::Instant;

fn main() {
    let n = 80_000;
    let ids: Vec<u32> = (0..n).map(|i| [1, 9, 9, 11, 0, 13, 15, 1][i % 8]).collect();
    let t = ScanTargets::new(&ids, &vec![0; n], &[1.0; NUM_CLASSES], SmallInstanceRule::default()).unwrap();
    let z = Var::constant(uniform(&[n, NUM_CLASSES], -2.0, 2.0, 1).cast::<f32>());
    let time = |what: &str| {
        let best = (0..5)
            .map(|_| {
                let t0 = Instant::now();
                weighted_cross_entropy(&z, &t.train_ids, &t.ce_weights).unwrap();
                t0.elapsed().as_secs_f64()
            })
            .fold(f64::INFINITY, f64::min);
        println!("weighted cross-entropy forward, {what}: {:.1} ms (best of 5)", best * 1e3);
    };
    time("fresh threads");
    let a = Var::constant(uniform(&[2000, 256], -1.0, 1.0, 3).cast::<f32>());
    let b = Var::constant(uniform(&[256, 256], -1.0, 1.0, 4).cast::<f32>());
    a.matmul(&b).unwrap();
    time("after one f32 GEMM");
    model::simd_state::clear_upper_state();
    time("after clear_upper_state");
}
