//! `panoster bench` entries of the `autograd` crate: matmul (the KPConv weight GEMM and its two backward
//! shapes), elementwise, softmax, gather/scatter-add at point-cloud sizes.

use super::{time_it, Ctx, Entry, Measurement};
use autograd::linalg::gemm;
use autograd::{Tape, Tensor, Var};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde_json::json;
use std::sync::Arc;

/// This crate's entries.
pub fn entries() -> Vec<Entry> {
    vec![
        Entry { name: "matmul", group: "matmul", run: matmul },
        Entry { name: "elementwise", group: "elementwise", run: elementwise },
        Entry { name: "softmax", group: "softmax", run: softmax },
        Entry { name: "gather", group: "gather", run: gather },
    ]
}

fn rand(shape: &[usize], seed: u64) -> Tensor<f32> {
    Tensor::rand_uniform(shape, -1.0, 1.0, &mut ChaCha8Rng::seed_from_u64(seed))
}

/// The three GEMMs of a KPConv layer at N = 80,000, K·Cin = 960, Cout = 64 (and the C = 128 layer):
/// forward `y = A W`, weight gradient `dW = A^T dY`, input gradient `dA = dY W^T`.
fn matmul(ctx: &Ctx) -> Result<Vec<Measurement>, String> {
    let mut out = Vec::new();
    for (n, kc, c) in [(80_000usize, 960usize, 64usize), (80_000, 1920, 128)] {
        let a = rand(&[n, kc], 1);
        let w = rand(&[kc, c], 2);
        let dy = rand(&[n, c], 3);
        // (what, m, n, k, lhs, lhs transposed, rhs, rhs transposed)
        type Case<'a> = (&'static str, [usize; 3], (&'a Tensor<f32>, bool), (&'a Tensor<f32>, bool));
        let shapes: [Case; 3] = [
            ("y = A W", [n, c, kc], (&a, false), (&w, false)),
            ("dW = A^T dY", [kc, c, n], (&a, true), (&dy, false)),
            ("dA = dY W^T", [n, kc, c], (&dy, false), (&w, true)),
        ];
        for (what, [m, nn, k], (x, tx), (y, ty)) in shapes {
            let mut dst = vec![0f32; m * nn];
            let t = time_it(ctx, || gemm(m, nn, k, x.data(), tx, y.data(), ty, &mut dst, 1.0, false));
            let params = json!({"m": m, "n": nn, "k": k, "what": what, "dtype": "f32"});
            out.push(Measurement::new("matmul", params, ctx.threads, t).flops(2.0 * (m * nn * k) as f64));
        }
    }
    Ok(out)
}

/// Broadcast add of a bias row and a leaky ReLU over an [80,000, 128] activation, forward + backward.
fn elementwise(ctx: &Ctx) -> Result<Vec<Measurement>, String> {
    let (n, c) = (80_000usize, 128usize);
    let x = rand(&[n, c], 4);
    let b = rand(&[c], 5);
    let t = time_it(ctx, || {
        let tape = Tape::new();
        let (xv, bv) = (tape.leaf(x.clone()), tape.leaf(b.clone()));
        let y = xv.add(&bv).map_err(|e| e.to_string())?.leaky_relu(0.1);
        tape.backward_with(&y, Tensor::ones(&[n, c])).map_err(|e| e.to_string())
    });
    // Bytes: forward reads x, writes y twice (add, relu); backward reads g, x-or-y, writes dx; db reads g.
    let bytes = (8 * n * c * 4) as f64;
    Ok(vec![Measurement::new("add-bias-leaky-relu-fwd-bwd", json!({"n": n, "c": c, "dtype": "f32"}), ctx.threads, t)
        .bytes(bytes)])
}

/// Log-softmax over 60 instance logits for 80,000 points, forward + backward.
fn softmax(ctx: &Ctx) -> Result<Vec<Measurement>, String> {
    let (n, c) = (80_000usize, 60usize);
    let x = rand(&[n, c], 6);
    let t = time_it(ctx, || {
        let tape = Tape::new();
        let xv = tape.leaf(x.clone());
        let y = xv.log_softmax().map_err(|e| e.to_string())?;
        tape.backward_with(&y, Tensor::ones(&[n, c])).map_err(|e| e.to_string())
    });
    Ok(vec![Measurement::new("log-softmax-fwd-bwd", json!({"n": n, "c": c, "dtype": "f32"}), ctx.threads, t)
        .bytes((4 * n * c * 4) as f64)])
}

/// Gather of 80,000 x 25 rows of 64 channels (a KPConv neighbourhood gather) and its scatter-add backward.
fn gather(ctx: &Ctx) -> Result<Vec<Measurement>, String> {
    let (n, h, c) = (80_000usize, 25usize, 64usize);
    let x = rand(&[n, c], 7);
    let mut rng = ChaCha8Rng::seed_from_u64(8);
    let idx: Arc<[u32]> = (0..n * h)
        .map(|i| ((i / h) as i64 + rand::Rng::random_range(&mut rng, -200i64..200)).clamp(0, n as i64 - 1) as u32)
        .collect::<Vec<_>>()
        .into();
    let fwd = time_it(ctx, || Var::constant(x.clone()).gather_rows(&idx).map(|v| v.value().numel()));
    let g = Tensor::<f32>::ones(&[n * h, c]);
    let both = time_it(ctx, || {
        let tape = Tape::new();
        let xv = tape.leaf(x.clone());
        let y = xv.gather_rows(&idx).map_err(|e| e.to_string())?;
        tape.backward_with(&y, g.clone()).map_err(|e| e.to_string())
    });
    let p = json!({"rows": n * h, "source_rows": n, "c": c, "dtype": "f32"});
    let moved = (n * h * c * 4 * 2) as f64;
    Ok(vec![
        Measurement::new("gather-rows", p.clone(), ctx.threads, fwd).bytes(moved),
        Measurement::new("gather-rows-fwd-bwd", p, ctx.threads, both).bytes(2.0 * moved),
    ])
}
