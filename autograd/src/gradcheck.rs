//! Gradient checks for every op, here and in the other crates.
//!
//! [`gradcheck`] compares the tape's vector-Jacobian product with central finite differences in f64
//! (eps 1e-6, `|a - n| <= atol + rtol |n|` with PyTorch gradcheck's atol 1e-5, rtol 1e-3), using a random,
//! non-uniform upstream gradient from a seeded rng. It also checks that backward is deterministic (two
//! runs, bit-identical) and linear (a zero upstream gradient gives zero gradients). For large inputs the
//! *fast mode* compares random projections `v^T J u` (one numeric directional derivative against one
//! analytic VJP) instead of the full Jacobian.
//!
//! [`check_op`] (usually through the [`check_op!`](crate::check_op) macro) runs all of that plus the f32
//! vs f64 comparison and a 1-thread vs 2-thread bit comparison: the standard test of an op.

use crate::element::Float;
use crate::error::{Error, Result};
use crate::grad_mode::no_grad;
use crate::tape::Tape;
use crate::tensor::Tensor;
use crate::var::Var;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// Settings of [`gradcheck`].
#[derive(Clone, Debug)]
pub struct Options {
    /// Finite-difference step.
    pub eps: f64,
    /// Absolute tolerance.
    pub atol: f64,
    /// Relative tolerance (of the numeric value).
    pub rtol: f64,
    /// Seed of the upstream gradient and of the fast-mode directions.
    pub seed: u64,
    /// Use random projections instead of the full Jacobian; `None` picks it for inputs above
    /// [`Options::full_max_elems`] elements in all.
    pub fast: Option<bool>,
    /// Largest total input size checked element by element when `fast` is `None`.
    pub full_max_elems: usize,
    /// Random directions per input in fast mode.
    pub projections: usize,
}

impl Default for Options {
    fn default() -> Self {
        Options { eps: 1e-6, atol: 1e-5, rtol: 1e-3, seed: 0x5eed, fast: None, full_max_elems: 1500, projections: 4 }
    }
}

/// What a passing [`gradcheck`] compared.
#[derive(Clone, Debug)]
pub struct Report {
    /// Number of analytic-vs-numeric comparisons made.
    pub compared: usize,
    /// Largest `|a - n|` seen.
    pub max_abs_err: f64,
    /// Whether fast mode (projections) was used.
    pub fast: bool,
}

/// Seeded uniform input in `[lo, hi)`.
pub fn uniform(shape: &[usize], lo: f64, hi: f64, seed: u64) -> Tensor<f64> {
    Tensor::rand_uniform(shape, lo, hi, &mut ChaCha8Rng::seed_from_u64(seed))
}

/// Seeded positive input in `[lo, hi)` (`lo > 0`), for log, sqrt, division.
pub fn positive(shape: &[usize], lo: f64, hi: f64, seed: u64) -> Tensor<f64> {
    assert!(lo > 0.0, "positive() needs lo > 0");
    uniform(shape, lo, hi, seed)
}

/// Seeded input with `gap <= |x| < max_abs` and random sign: keeps abs/relu-like kinks at 0 out of reach
/// of the finite-difference step.
pub fn away_from_zero(shape: &[usize], max_abs: f64, gap: f64, seed: u64) -> Tensor<f64> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let n = crate::tensor::numel(shape);
    let data = (0..n)
        .map(|_| {
            let m = rng.random_range(gap..max_abs);
            if rng.random::<bool>() {
                m
            } else {
                -m
            }
        })
        .collect();
    Tensor::new(data, shape).expect("shape")
}

/// A failed check of `name`.
fn failed(name: &str, what: String) -> Error {
    Error::Check { op: name.to_string(), what }
}

/// Forward + backward of `name` with upstream gradient `seed`: the output and the gradient of every input.
fn vjp<T: Float>(
    name: &str,
    f: &impl Fn(&[Var<T>]) -> Result<Var<T>>,
    inputs: &[Tensor<T>],
    seed: Option<&Tensor<T>>,
) -> Result<(Tensor<T>, Vec<Tensor<T>>)> {
    let tape = Tape::new();
    let leaves: Vec<Var<T>> = inputs.iter().map(|t| tape.leaf(t.clone())).collect();
    let y = f(&leaves).map_err(|e| Error::within(format!("{name}: forward"), e))?;
    let seed = match seed {
        Some(s) => s.clone(),
        None => Tensor::zeros(y.shape()),
    };
    let grads = tape.backward_with(&y, seed).map_err(|e| Error::within(format!("{name}: backward"), e))?;
    if !tape.is_empty() {
        return Err(failed(name, "the tape is not empty after backward".into()));
    }
    Ok((y.value().clone(), leaves.iter().map(|l| grads.get_or_zeros(l)).collect()))
}

/// `sum(f(inputs) * v)` evaluated without a tape.
fn projected<F: Fn(&[Var<f64>]) -> Result<Var<f64>>>(
    name: &str,
    f: &F,
    inputs: &[Tensor<f64>],
    v: &Tensor<f64>,
) -> Result<f64> {
    let _g = no_grad();
    let vars: Vec<Var<f64>> = inputs.iter().map(|t| Var::constant(t.clone())).collect();
    let y = f(&vars).map_err(|e| Error::within(format!("{name}: forward at a moved input"), e))?;
    Ok(y.value().data().iter().zip(v.data()).map(|(a, b)| a * b).sum())
}

fn bits(t: &[Tensor<f64>]) -> Vec<Vec<u64>> {
    t.iter().map(|t| t.data().iter().map(|v| v.to_bits()).collect()).collect()
}

/// Checks the gradients of `f` at `inputs` against central finite differences (see the module docs).
pub fn gradcheck<F>(name: &str, f: F, inputs: &[Tensor<f64>], opts: &Options) -> Result<Report>
where
    F: Fn(&[Var<f64>]) -> Result<Var<f64>>,
{
    let mut rng = ChaCha8Rng::seed_from_u64(opts.seed);
    let (y0, _) = vjp(name, &f, inputs, None)?;
    // Upstream gradient: random normal, never all ones, so a wrong reduction cannot hide.
    let v = Tensor::<f64>::rand_normal(y0.shape(), &mut rng).map(|x| x + 0.1);
    let (_, analytic) = vjp(name, &f, inputs, Some(&v))?;
    let (_, again) = vjp(name, &f, inputs, Some(&v))?;
    if bits(&analytic) != bits(&again) {
        return Err(failed(name, "backward is not deterministic (two runs differ in their bits)".into()));
    }
    let (_, zero) = vjp(name, &f, inputs, Some(&Tensor::zeros(y0.shape())))?;
    if let Some((i, _)) = zero.iter().enumerate().find(|(_, g)| g.max_abs() != 0.0) {
        return Err(failed(name, format!("a zero upstream gradient gave a non-zero gradient for input {i}")));
    }
    let total: usize = inputs.iter().map(|t| t.numel()).sum();
    let fast = opts.fast.unwrap_or(total > opts.full_max_elems);
    let mut report = Report { compared: 0, max_abs_err: 0.0, fast };
    let mut compare = |what: String, a: f64, n: f64| -> Result<()> {
        let err = (a - n).abs();
        report.compared += 1;
        report.max_abs_err = report.max_abs_err.max(err);
        // Written so that a NaN on either side fails the check.
        let within = err <= opts.atol + opts.rtol * n.abs();
        if !within {
            return Err(failed(
                name,
                format!("gradient mismatch at {what}: analytic {a:.10e}, numeric {n:.10e} (|diff| {err:.3e})"),
            ));
        }
        Ok(())
    };
    for (i, x) in inputs.iter().enumerate() {
        if fast {
            for p in 0..opts.projections {
                let u = Tensor::<f64>::rand_normal(x.shape(), &mut rng);
                let step = |s: f64| {
                    let mut moved = inputs.to_vec();
                    moved[i] = x.zip_map(&u, |a, b| a + s * b);
                    projected(name, &f, &moved, &v)
                };
                let n = (step(opts.eps)? - step(-opts.eps)?) / (2.0 * opts.eps);
                let a: f64 = analytic[i].data().iter().zip(u.data()).map(|(g, u)| g * u).sum();
                compare(format!("input {i}, projection {p}"), a, n)?;
            }
        } else {
            for j in 0..x.numel() {
                let step = |s: f64| {
                    let mut moved = inputs.to_vec();
                    moved[i].data_mut()[j] += s;
                    projected(name, &f, &moved, &v)
                };
                let n = (step(opts.eps)? - step(-opts.eps)?) / (2.0 * opts.eps);
                compare(format!("input {i}, element {j} (shape {:?})", x.shape()), analytic[i].data()[j], n)?;
            }
        }
    }
    Ok(report)
}

/// Largest `|a - b|` over `max |b|`: the norm-relative difference of an f32 result from its f64 reference.
fn rel_diff(a: &Tensor<f32>, b: &Tensor<f64>) -> f64 {
    let scale = b.max_abs().max(1e-30);
    a.data().iter().zip(b.data()).fold(0.0f64, |m, (&x, &y)| m.max((x as f64 - y).abs())) / scale
}

/// Checks that the f32 forward output and gradients of an op agree with f64 within `rtol` (relative to
/// each tensor's largest magnitude).
pub fn check_f32_matches_f64<F64, F32>(
    name: &str,
    f64fn: F64,
    f32fn: F32,
    inputs: &[Tensor<f64>],
    rtol: f64,
) -> Result<f64>
where
    F64: Fn(&[Var<f64>]) -> Result<Var<f64>>,
    F32: Fn(&[Var<f32>]) -> Result<Var<f32>>,
{
    let (y, _) = vjp(name, &f64fn, inputs, None)?;
    let v = Tensor::<f64>::rand_normal(y.shape(), &mut ChaCha8Rng::seed_from_u64(7)).map(|x| x + 0.1);
    let (y64, g64) = vjp(name, &f64fn, inputs, Some(&v))?;
    let in32: Vec<Tensor<f32>> = inputs.iter().map(|t| t.cast()).collect();
    let (y32, g32) = vjp(name, &f32fn, &in32, Some(&v.cast()))?;
    let mut worst = rel_diff(&y32, &y64);
    if worst > rtol {
        return Err(failed(name, format!("f32 output differs from f64 by {worst:.3e} relative (> {rtol:.0e})")));
    }
    for (i, (a, b)) in g32.iter().zip(&g64).enumerate() {
        let d = rel_diff(a, b);
        if d > rtol {
            return Err(failed(
                name,
                format!("f32 gradient of input {i} differs from f64 by {d:.3e} relative (> {rtol:.0e})"),
            ));
        }
        worst = worst.max(d);
    }
    Ok(worst)
}

/// Runs forward + backward of `f` in a 1-thread and a 2-thread pool and requires identical bits.
pub(crate) fn check_thread_independent<F>(name: &str, f: F, inputs: &[Tensor<f64>]) -> Result<()>
where
    F: Fn(&[Var<f64>]) -> Result<Var<f64>> + Sync,
{
    let run = |threads: usize| -> Result<Vec<Vec<u64>>> {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .map_err(|e| Error::within(format!("{name}: a pool of {threads} threads"), e))?;
        pool.install(|| {
            let (y, _) = vjp(name, &f, inputs, None)?;
            let v = Tensor::<f64>::rand_normal(y.shape(), &mut ChaCha8Rng::seed_from_u64(11));
            let (y, g) = vjp(name, &f, inputs, Some(&v))?;
            let mut all = vec![y];
            all.extend(g);
            Ok(bits(&all))
        })
    };
    if run(1)? != run(2)? {
        return Err(failed(name, "results with 1 and 2 threads differ in their bits".into()));
    }
    Ok(())
}

/// The standard test of a differentiable op: [`gradcheck`] in f64 (full or fast mode by size), f32 within
/// 1e-4 of f64, and bit-identical results with 1 and 2 threads. Returns the first failure as an error.
pub fn check_op<F64, F32>(name: &str, inputs: Vec<Tensor<f64>>, f64fn: F64, f32fn: F32) -> Result<Report>
where
    F64: Fn(&[Var<f64>]) -> Result<Var<f64>> + Sync,
    F32: Fn(&[Var<f32>]) -> Result<Var<f32>>,
{
    let report = gradcheck(name, &f64fn, &inputs, &Options::default())?;
    check_f32_matches_f64(name, &f64fn, f32fn, &inputs, 1e-4)?;
    check_thread_independent(name, &f64fn, &inputs)?;
    Ok(report)
}

/// `check_op!(name, inputs, |v| body)`: runs [`check_op`] with `body` instantiated for f64 and for f32
/// (`v: &[Var<T>]` are the inputs as leaves; `body` returns `Result<Var<T>>`).
#[macro_export]
macro_rules! check_op {
    ($name:expr, $inputs:expr, |$v:ident| $body:expr) => {
        $crate::gradcheck::check_op(
            $name,
            $inputs,
            |$v: &[$crate::Var<f64>]| -> $crate::Result<$crate::Var<f64>> { $body },
            |$v: &[$crate::Var<f32>]| -> $crate::Result<$crate::Var<f32>> { $body },
        )
    };
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::var::record;

    /// y = x² with a deliberately wrong backward (x instead of 2x): the check must catch it.
    #[test]
    fn catches_a_wrong_backward() {
        let f = |v: &[Var<f64>]| {
            let x = v[0].value().clone();
            record("bad_square", &[&v[0]], x.map(|a| a * a), move |g, _| vec![Some(g.zip_map(&x, |g, x| g * x))])
        };
        let e = gradcheck("bad_square", f, &[uniform(&[4], 0.5, 1.0, 1)], &Options::default()).unwrap_err();
        assert!(
            matches!(&e, Error::Check { op, what } if op == "bad_square" && what.contains("gradient mismatch")),
            "{e}"
        );
        let fast = Options { fast: Some(true), ..Options::default() };
        assert!(gradcheck("bad_square", f, &[uniform(&[4], 0.5, 1.0, 1)], &fast).is_err());
    }

    #[test]
    fn catches_a_backward_that_ignores_the_upstream_gradient() {
        let f = |v: &[Var<f64>]| {
            let x = v[0].value().clone();
            record("affine", &[&v[0]], x.map(|a| 2.0 * a), move |g, _| vec![Some(Tensor::full(g.shape(), 2.0))])
        };
        let e = gradcheck("affine", f, &[uniform(&[3], -1.0, 1.0, 2)], &Options::default()).unwrap_err();
        assert!(e.to_string().starts_with("affine: a zero upstream gradient"), "{e}");
    }

    #[test]
    fn catches_a_nondeterministic_backward() {
        use std::sync::atomic::{AtomicU32, Ordering};
        static CALLS: AtomicU32 = AtomicU32::new(0);
        let f = |v: &[Var<f64>]| {
            let jitter = 1.0 + 1e-12 * CALLS.fetch_add(1, Ordering::Relaxed) as f64;
            record("jittery", &[&v[0]], v[0].value().clone(), move |g, _| vec![Some(g.map(|g| g * jitter))])
        };
        let e = gradcheck("jittery", f, &[uniform(&[3], -1.0, 1.0, 3)], &Options::default()).unwrap_err();
        assert!(e.to_string().contains("not deterministic"), "{e}");
    }

    #[test]
    fn fast_mode_passes_a_correct_op() {
        let opts = Options { fast: Some(true), ..Options::default() };
        let r = gradcheck("exp", |v: &[Var<f64>]| Ok(v[0].exp()), &[uniform(&[50, 40], -1.0, 1.0, 4)], &opts).unwrap();
        assert!(r.fast && r.compared == opts.projections);
    }
}
