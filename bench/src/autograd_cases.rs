//! The autograd per-op benchmark cases (`matmul`, `linear-gemm`, `elementwise`, `softmax`, `gather`), iterated by the
//! criterion bench `cargo bench -p autograd` and by `panoster bench`.

use crate::case::{Case, Output, Param, Prepared, Setup, Size, Work};
use crate::Result;
use autograd::linalg::{gemm, Gemm, Operand};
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
        Case { name: "linear-gemm", group: "linear-gemm", criterion: CRITERION, prepare: linear_gemm },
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

/// `(what, [m, n, k], (lhs, stored transposed), (rhs, stored transposed))` of one GEMM case.
type GemmShape = (&'static str, [usize; 3], (Arc<Tensor<f32>>, bool), (Arc<Tensor<f32>>, bool));

/// The three products of a layer `y = A W` with `A [rows, inner]`, `W [inner, outer]`: forward `y = A W`,
/// weight gradient `dW = A^T dY` (the long reduction over the rows), input gradient `dA = dY W^T`; the
/// operands as the layer stores them, so each runs through `gemm` exactly as the layer's op calls it.
fn layer_products(rows: usize, inner: usize, outer: usize, seed: u64) -> [GemmShape; 3] {
    let a = Arc::new(rand(&[rows, inner], seed));
    let w = Arc::new(rand(&[inner, outer], seed + 1));
    let dy = Arc::new(rand(&[rows, outer], seed + 2));
    [
        ("y = A W", [rows, outer, inner], (a.clone(), false), (w.clone(), false)),
        ("dW = A^T dY", [inner, outer, rows], (a, true), (dy.clone(), false)),
        ("dA = dY W^T", [rows, inner, outer], (dy, false), (w, true)),
    ]
}

/// One timed `gemm` call of `op` (a `GemmShape`), writing a fresh product each run.
fn gemm_case(op: &'static str, (what, [m, n, k], (x, tx), (y, ty)): GemmShape) -> Prepared {
    let mut dst = vec![0f32; m * n];
    Prepared {
        op,
        label: format!("{what} {m}x{n}x{k}"),
        params: vec![
            ("m", Param::Count(m)),
            ("n", Param::Count(n)),
            ("k", Param::Count(k)),
            ("what", Param::from(what)),
            ("dtype", Param::from("f32")),
        ],
        work: Work::Flops(2.0 * (m * n * k) as f64),
        run: Box::new(move || {
            gemm(Gemm::new([m, n, k], Operand::new(x.data(), tx), Operand::new(y.data(), ty)), &mut dst);
            Ok(Box::new(()) as Output)
        }),
    }
}

/// The three GEMMs of a KPConv layer at N = 80,000, K·Cin = 960, Cout = 64 (and the C = 128 layer):
/// forward `y = A W`, weight gradient `dW = A^T dY`, input gradient `dA = dY W^T`.
fn matmul(setup: &Setup) -> Result<Vec<Prepared>> {
    let size = setup.size;
    let n = points(size);
    Ok([(960usize, 64usize), (1920, 128)]
        .into_iter()
        .flat_map(|(kc, c)| layer_products(n, kc, c, 1))
        .map(|shape| gemm_case("matmul", shape))
        .collect())
}

/// `(points, in, out)` of the paper network's 1x1 layers (unary blocks, shortcuts, heads) on the real
/// sample scan 00/000000 capped at 80,000 points (layers of 80,000, 47,071, 23,466, 9,803, 3,624
/// points), as the linear op saw them in one `panoster bench forward-paper`: the four decoder unaries
/// (2 calls each, 250 of the forward's 357 linear GFLOP), the largest encoder ones, and the skinniest
/// layer-0 products. The full list is in `docs/notes/step-speed.md`.
pub(crate) const PAPER_LINEAR_SHAPES: [(usize, usize, usize); 10] = [
    (9803, 3072, 1024),
    (23466, 1536, 512),
    (47071, 768, 256),
    (80000, 384, 128),
    (3624, 1024, 2048),
    (9803, 1024, 256),
    (9803, 256, 1024),
    (47071, 256, 64),
    (80000, 64, 32),
    (80000, 128, 19),
];

/// The three GEMMs of each 1x1 layer of [`PAPER_LINEAR_SHAPES`] (at `Size::Tiny`: 64 points and the
/// channels divided by 32).
fn linear_gemm(setup: &Setup) -> Result<Vec<Prepared>> {
    let size = setup.size;
    Ok(PAPER_LINEAR_SHAPES
        .iter()
        .enumerate()
        .flat_map(|(s, &(rows, inner, outer))| match size {
            Size::Full => layer_products(rows, inner, outer, 10 * s as u64),
            Size::Tiny => layer_products(64, inner.div_ceil(32), outer.div_ceil(32), 10 * s as u64),
        })
        .map(|shape| gemm_case("linear-gemm", shape))
        .collect())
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
