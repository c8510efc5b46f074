//! The tape leaves nothing behind: after each step the tape is empty and the live heap is back where it
//! was, over many steps; no-grad mode records nothing and keeps no intermediates.

use autograd::{concat, no_grad, Tape, Tensor, Var};
use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::sync::Arc;

/// Counts the bytes each thread has live (tests run on parallel threads; the sizes here stay below the
/// kernels' parallel thresholds, so every allocation of a test happens on its own thread).
struct Counting;

thread_local! {
    static LIVE_HERE: Cell<isize> = const { Cell::new(0) };
}

fn live() -> isize {
    LIVE_HERE.with(|c| c.get())
}

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, l: Layout) -> *mut u8 {
        let _ = LIVE_HERE.try_with(|c| c.set(c.get() + l.size() as isize));
        unsafe { System.alloc(l) }
    }
    unsafe fn dealloc(&self, p: *mut u8, l: Layout) {
        let _ = LIVE_HERE.try_with(|c| c.set(c.get() - l.size() as isize));
        unsafe { System.dealloc(p, l) }
    }
}

#[global_allocator]
static A: Counting = Counting;

/// A small two-layer network step: matmuls, broadcast bias, activations, gather, concat, log-softmax, a
/// reused node, and a max over an axis.
fn step(
    tape: &Tape<f32>,
    w1: &Tensor<f32>,
    b1: &Tensor<f32>,
    w2: &Tensor<f32>,
    x: &Tensor<f32>,
    idx: &Arc<[u32]>,
) -> f32 {
    let (w1, b1, w2) = (tape.leaf(w1.clone()), tape.leaf(b1.clone()), tape.leaf(w2.clone()));
    let x = Var::constant(x.clone());
    let h = x.matmul(&w1).unwrap().add(&b1).unwrap().leaky_relu(0.1);
    let g = h.gather_rows(idx).unwrap();
    let c = concat(&[&g, &h], 1).unwrap();
    let logits = c.matmul(&w2).unwrap();
    let lp = logits.log_softmax().unwrap();
    let m = lp.max_axis(1, false).unwrap();
    let loss = lp.mean().neg().add(&m.mean().mul(&m.mean()).unwrap()).unwrap();
    let v = loss.value().item().unwrap();
    let grads = tape.backward(&loss).unwrap();
    assert_eq!(grads.len(), 3);
    assert!(tape.is_empty(), "backward must consume the tape");
    v
}

#[test]
fn many_steps_do_not_grow_the_tape_or_the_heap() {
    let mut rng = <rand_chacha::ChaCha8Rng as rand::SeedableRng>::seed_from_u64(1);
    let x = Tensor::<f32>::rand_uniform(&[200, 16], -1.0, 1.0, &mut rng);
    let w1 = Tensor::<f32>::rand_uniform(&[16, 32], -0.3, 0.3, &mut rng);
    let b1 = Tensor::<f32>::rand_uniform(&[32], -0.1, 0.1, &mut rng);
    let w2 = Tensor::<f32>::rand_uniform(&[64, 10], -0.3, 0.3, &mut rng);
    let idx: Arc<[u32]> = (0..200u32).map(|i| (i * 7) % 200).collect::<Vec<_>>().into();
    let tape = Tape::new();
    // Warm up (thread-locals, rayon, allocator caches), then measure.
    for _ in 0..3 {
        step(&tape, &w1, &b1, &w2, &x, &idx);
    }
    let base = live();
    let mut first = None;
    for i in 0..200 {
        let v = step(&tape, &w1, &b1, &w2, &x, &idx);
        assert_eq!(*first.get_or_insert(v), v, "step {i} differs: the steps are identical");
        let live = live();
        assert!(live <= base + 4096, "step {i}: live heap grew from {base} to {live} bytes");
    }
}

#[test]
fn no_grad_records_nothing_and_keeps_no_intermediates() {
    let tape = Tape::<f64>::new();
    let w = tape.leaf(Tensor::ones(&[64, 64]));
    let x = Var::constant(Tensor::ones(&[256, 64]));
    let _g = no_grad();
    // Warm up: faer keeps a per-thread packing buffer (sized from the reported L3, reserved once and
    // mostly untouched), which must not count as an intermediate.
    x.matmul(&w).unwrap();
    let before = live();
    let mut h = x.clone();
    for _ in 0..10 {
        h = h.matmul(&w).unwrap().mul_scalar(1.0 / 64.0).relu();
    }
    assert!(!h.requires_grad());
    assert_eq!(tape.len(), 1, "only the leaf is on the tape");
    drop(x);
    // Only the final activation is alive (its 256 x 64 f64 values plus small bookkeeping).
    let live = live();
    assert!(live <= before + 256 * 64 * 8 + 4096, "no-grad kept intermediates: {} extra bytes", live - before);
}

#[test]
fn detach_stops_the_gradient_and_a_reused_node_accumulates() {
    let tape = Tape::<f64>::new();
    let x = tape.leaf(Tensor::new(vec![2.0, 3.0], &[2]).unwrap());
    // y = x * x + detach(x) * x: d/dx = 2x + detach(x) = 3x.
    let y = x.mul(&x).unwrap().add(&x.detach().mul(&x).unwrap()).unwrap().sum();
    let g = tape.backward(&y).unwrap();
    assert_eq!(g.get(&x).unwrap().data(), &[6.0, 9.0]);
}

#[test]
fn stale_vars_and_mixed_tapes_are_errors() {
    let t1 = Tape::<f64>::new();
    let t2 = Tape::<f64>::new();
    let a = t1.leaf(Tensor::ones(&[2]));
    let b = t2.leaf(Tensor::ones(&[2]));
    assert!(a.add(&b).unwrap_err().to_string().contains("different tapes"));
    let l = a.sum();
    t1.backward(&l).unwrap();
    assert!(a.add(&a).unwrap_err().to_string().contains("finished step"));
    assert!(t1.backward(&l).is_err(), "a consumed tape cannot run backward again");
}
