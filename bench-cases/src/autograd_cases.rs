//! The autograd per-op benchmark cases (`matmul`, `elementwise`, `softmax`, `gather`), iterated by the
//! criterion bench `cargo bench -p autograd` and by `panoster bench`.

use crate::case::{Case, Output, Param, Prepared, Setup, Size, Work};
use crate::Result;
use autograd::linalg::gemm;
use autograd::{Tape, Tensor, Var};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use std::sync::Arc;

/// Criterion's samples and seconds for every autograd case.
const CRITERION: (usize, u64) = (10, 4);

/// Every autograd case, in the order both harnesses run them.
pub fn autograd_cases() -> Vec<Case> {
    vec![
        Case { name: "matmul", group: "matmul", criterion: CRITERION, prepare: matmul },
        Case { name: "elementwise", group: "elementwise", criterion: CRITERION, prepare: elementwise },
        Case { name: "softmax", group: "softmax", criterion: CRITERION, prepare: softmax },
        Case { name: "gather", group: "gather", criterion: CRITERION, prepare: gather },
    ]
}

fn rand(shape: &[usize], seed: u64) -> Tensor<f32> {
    Tensor::rand_uniform(shape, -1.0, 1.0, &mut ChaCha8Rng::seed_from_u64(seed))
}

/// Points of the point-cloud layer at `size`.
fn points(size: Size) -> usize {
    match size {
        Size::Full => 80_000,
        Size::Tiny => 64,
    }
}

/// The three GEMMs of a KPConv layer at N = 80,000, K·Cin = 960, Cout = 64 (and the C = 128 layer):
/// forward `y = A W`, weight gradient `dW = A^T dY`, input gradient `dA = dY W^T`.
fn matmul(setup: &Setup) -> Result<Vec<Prepared>> {
    let size = setup.size;
    let n = points(size);
    let mut out = Vec::new();
    for (kc, c) in [(960usize, 64usize), (1920, 128)] {
        let a = Arc::new(rand(&[n, kc], 1));
        let w = Arc::new(rand(&[kc, c], 2));
        let dy = Arc::new(rand(&[n, c], 3));
        // (what, [m, n, k], (lhs, transposed), (rhs, transposed))
        type Shape = (&'static str, [usize; 3], (Arc<Tensor<f32>>, bool), (Arc<Tensor<f32>>, bool));
        let shapes: [Shape; 3] = [
            ("y = A W", [n, c, kc], (a.clone(), false), (w.clone(), false)),
            ("dW = A^T dY", [kc, c, n], (a.clone(), true), (dy.clone(), false)),
            ("dA = dY W^T", [n, kc, c], (dy.clone(), false), (w.clone(), true)),
        ];
        for (what, [m, nn, k], (x, tx), (y, ty)) in shapes {
            let mut dst = vec![0f32; m * nn];
            out.push(Prepared {
                op: "matmul",
                label: format!("{what} {m}x{nn}x{k}"),
                params: vec![
                    ("m", Param::Count(m)),
                    ("n", Param::Count(nn)),
                    ("k", Param::Count(k)),
                    ("what", Param::from(what)),
                    ("dtype", Param::from("f32")),
                ],
                work: Work::Flops(2.0 * (m * nn * k) as f64),
                run: Box::new(move || {
                    gemm(m, nn, k, x.data(), tx, y.data(), ty, &mut dst, 1.0, false);
                    Ok(Box::new(()) as Output)
                }),
            });
        }
    }
    Ok(out)
}

/// Broadcast add of a bias row and a leaky ReLU over an [80,000, 128] activation, forward + backward.
fn elementwise(setup: &Setup) -> Result<Vec<Prepared>> {
    let size = setup.size;
    let (n, c) = (points(size), 128usize);
    let x = rand(&[n, c], 4);
    let b = rand(&[c], 5);
    // Bytes: forward reads x, writes y twice (add, relu); backward reads g, x-or-y, writes dx; db reads g.
    Ok(vec![Prepared {
        op: "add-bias-leaky-relu-fwd-bwd",
        label: format!("add-bias+leaky_relu fwd+bwd {n}x{c}"),
        params: vec![("n", Param::Count(n)), ("c", Param::Count(c)), ("dtype", Param::from("f32"))],
        work: Work::Bytes((8 * n * c * 4) as f64),
        run: Box::new(move || {
            let tape = Tape::new();
            let (xv, bv) = (tape.leaf(x.clone()), tape.leaf(b.clone()));
            let y = xv.add(&bv)?.leaky_relu(0.1);
            Ok(Box::new(tape.backward_with(&y, Tensor::ones(&[n, c]))?) as Output)
        }),
    }])
}

/// Log-softmax over 60 instance logits for 80,000 points, forward + backward.
fn softmax(setup: &Setup) -> Result<Vec<Prepared>> {
    let size = setup.size;
    let (n, c) = (points(size), 60usize);
    let x = rand(&[n, c], 6);
    Ok(vec![Prepared {
        op: "log-softmax-fwd-bwd",
        label: format!("log_softmax fwd+bwd {n}x{c}"),
        params: vec![("n", Param::Count(n)), ("c", Param::Count(c)), ("dtype", Param::from("f32"))],
        work: Work::Bytes((4 * n * c * 4) as f64),
        run: Box::new(move || {
            let tape = Tape::new();
            let xv = tape.leaf(x.clone());
            let y = xv.log_softmax()?;
            Ok(Box::new(tape.backward_with(&y, Tensor::ones(&[n, c]))?) as Output)
        }),
    }])
}

/// Gather of 80,000 x 25 rows of 64 channels (a KPConv neighbourhood gather, neighbours within 200 rows
/// of their centre), with and without its scatter-add backward.
fn gather(setup: &Setup) -> Result<Vec<Prepared>> {
    let size = setup.size;
    let (n, h, c) = (points(size), 25usize, 64usize);
    let x = Arc::new(rand(&[n, c], 7));
    let mut rng = ChaCha8Rng::seed_from_u64(8);
    let idx: Arc<[u32]> = (0..n * h)
        .map(|i| ((i / h) as i64 + rand::Rng::random_range(&mut rng, -200i64..200)).clamp(0, n as i64 - 1) as u32)
        .collect::<Vec<_>>()
        .into();
    let params = || vec![("rows", Param::Count(n * h)), ("source_rows", Param::Count(n)), ("c", Param::Count(c))];
    let with_dtype = |mut p: Vec<(&'static str, Param)>| {
        p.push(("dtype", Param::from("f32")));
        p
    };
    let moved = (n * h * c * 4 * 2) as f64;
    let (x1, idx1) = (x.clone(), idx.clone());
    let g = Tensor::<f32>::ones(&[n * h, c]);
    Ok(vec![
        Prepared {
            op: "gather-rows",
            label: format!("gather_rows {n}x{h} rows of {c}"),
            params: with_dtype(params()),
            work: Work::Bytes(moved),
            run: Box::new(move || {
                let y = Var::constant((*x1).clone()).gather_rows(&idx1)?;
                Ok(Box::new(y.value().numel()) as Output)
            }),
        },
        Prepared {
            op: "gather-rows-fwd-bwd",
            label: format!("gather_rows fwd+bwd {n}x{h} rows of {c}"),
            params: with_dtype(params()),
            work: Work::Bytes(2.0 * moved),
            run: Box::new(move || {
                let tape = Tape::new();
                let xv = tape.leaf((*x).clone());
                let y = xv.gather_rows(&idx)?;
                Ok(Box::new(tape.backward_with(&y, g.clone())?) as Output)
            }),
        },
    ])
}
