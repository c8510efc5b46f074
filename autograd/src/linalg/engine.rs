//! The f32 GEMM driver: GotoBLAS-style blocking around the register tiles of [`super::tiles`].
//!
//! For each column block of `C` and each reduction block, the block of `op(B)` is packed once into
//! tile-wide panels; then tasks (row blocks of `C`, split by column groups when there are few rows)
//! run the tiles over their block of `op(A)`: read in place when `A` is row-major, packed into
//! tile-high panels when it is transposed. A tile continues
//! each element's multiply-add chain from where the previous reduction block left it in `C`, so every
//! element is one fused chain over the whole reduction in order. Neither the blocking, the tile shape
//! nor the thread count enters a result: the bits depend on the sizes alone, on every level.
//!
//! Long reductions into small outputs (weight gradients over many points) are split into fixed
//! pieces of [`SPLIT_K_CHUNK`], each its own chain from zero, added into `C` in piece order.

use super::pack::{pack_a, pack_b_panel, BPanels, Dims};
use super::tiles::{tiles_for, Tiles, KC_IN_PLACE, MAX_MR, MAX_TILE};

/// Values of a packed edge block of `A` read in place: `kc x MR` at the largest.
const MAX_EDGE_A: usize = KC_IN_PLACE * MAX_MR;
use super::{KernelLevel, Operand};
use rayon::prelude::*;
use std::cell::RefCell;

/// Reduction length of one piece of a split-K product.
pub(crate) const SPLIT_K_CHUNK: usize = 8192;

/// Pieces of a split-K product computed (and held) at once, whatever the thread count.
const SPLIT_K_WAVE: usize = 8;

/// True for products whose reduction dwarfs the output (`A^T dY` over 80,000 points into a small
/// weight): blocks of `C` alone would give too few parallel tasks. Decided by the sizes only.
pub(crate) fn use_split_k(m: usize, n: usize, k: usize) -> bool {
    k >= 4 * SPLIT_K_CHUNK
        && k >= 8 * m.max(n)
        && m.saturating_mul(n).saturating_mul(k) >= super::PARALLEL_GEMM_MIN_FMAS
}

/// One f32 product `C [m, n] = alpha op(A) op(B) (+ C)`, as [`super::Gemm`] describes it.
#[derive(Clone, Copy)]
pub(crate) struct Product<'a> {
    pub(crate) m: usize,
    pub(crate) n: usize,
    pub(crate) k: usize,
    pub(crate) a: Operand<'a, f32>,
    pub(crate) b: Operand<'a, f32>,
    pub(crate) alpha: f32,
    pub(crate) accumulate: bool,
}

/// `C = alpha op(A) op(B) (+ C)` at `level`; tasks spread over rayon's threads when `parallel`.
pub(crate) fn gemm_f32(level: KernelLevel, p: Product<'_>, c: &mut [f32], parallel: bool) {
    let (m, n, k) = (p.m, p.n, p.k);
    assert!(
        p.a.data.len() >= m * k && p.b.data.len() >= k * n && c.len() >= m * n,
        "gemm: slices shorter than {m}x{n}x{k}"
    );
    let c = &mut c[..m * n];
    if m == 0 || n == 0 {
        return;
    }
    if k == 0 {
        if !p.accumulate {
            c.fill(0.0);
        }
        return;
    }
    let tiles = tiles_for(level);
    if use_split_k(m, n, k) {
        split_k(&tiles, p, c, parallel);
    } else {
        blocked(&tiles, p, (0, k), c, parallel);
    }
}

/// The split-K path: pieces of [`SPLIT_K_CHUNK`] in waves of [`SPLIT_K_WAVE`], each piece a sequential
/// product from zero; the partial products are added into `C` in piece order.
fn split_k(tiles: &Tiles, p: Product<'_>, c: &mut [f32], parallel: bool) {
    let (m, n, k) = (p.m, p.n, p.k);
    let pieces = k.div_ceil(SPLIT_K_CHUNK);
    if !p.accumulate {
        c.fill(0.0);
    }
    let piece = |q: usize| {
        let mut part = vec![0f32; m * n];
        let range = (q * SPLIT_K_CHUNK, ((q + 1) * SPLIT_K_CHUNK).min(k));
        crate::parallel::in_task(|| blocked(tiles, Product { accumulate: false, ..p }, range, &mut part, false));
        part
    };
    for wave in (0..pieces).step_by(SPLIT_K_WAVE) {
        let qs = wave..(wave + SPLIT_K_WAVE).min(pieces);
        let parts: Vec<Vec<f32>> =
            if parallel { qs.into_par_iter().map(piece).collect() } else { qs.map(piece).collect() };
        for part in parts {
            for (o, v) in c.iter_mut().zip(part) {
                *o += v;
            }
        }
    }
}

thread_local! {
    /// Each thread's packed block of `op(A)` (reused: a fresh 150 KB vector per task would be an mmap).
    static A_PACK: RefCell<Vec<f32>> = const { RefCell::new(Vec::new()) };
    /// Each calling thread's packed block of `op(B)`.
    static B_PACK: RefCell<Vec<f32>> = const { RefCell::new(Vec::new()) };
    /// Each thread's edge buffers: an edge tile of `C` and an edge row tile of `A` read in place.
    static EDGES: RefCell<(Vec<f32>, Vec<f32>)> = const { RefCell::new((Vec::new(), Vec::new())) };
}

/// A `C` pointer shared by tasks that write disjoint blocks.
#[derive(Clone, Copy)]
struct SharedC(*mut f32);
// SAFETY: tasks write disjoint elements (each (row block, column group) once per reduction block).
unsafe impl Send for SharedC {}
unsafe impl Sync for SharedC {}

/// Products with at most this many rows read a row-major `B` in place: each `B` panel then serves a
/// few row tiles only, and packing it would cost as much as the product (KPConv's 96-query blocks).
const B_IN_PLACE_MAX_M: usize = 96;

/// `C = alpha op(A)[.., k0..k1] op(B)[k0..k1, ..] (+ C)` over the reduction range `(k0, k1)`.
fn blocked(tiles: &Tiles, p: Product<'_>, (k0, k1): (usize, usize), c: &mut [f32], parallel: bool) {
    let (m, n, k) = (p.m, p.n, p.k);
    let (mr, nr) = (tiles.mr, tiles.nr);
    let bl = tiles.blocking;
    let a_dims = Dims { rows: m, cols: k };
    let b_dims = Dims { rows: k, cols: n };
    let threads = if parallel { rayon::current_num_threads() } else { 1 };
    // In parallel, row blocks small enough to give every thread a few (the blocking never changes bits).
    let mc = if parallel { bl.mc.min(m.div_ceil(4 * threads).next_multiple_of(mr)).max(mr) } else { bl.mc };
    let row_blocks = m.div_ceil(mc);
    // A row-major A is read in place (each row tile's rows are contiguous runs, and packing them costs
    // more than it saves); a transposed A is packed (in place, every step would be a new cache line).
    let a_in_place = !p.a.transposed;
    // A row-major B is read in place when few rows share it and no scale has to be applied.
    let b_in_place = !p.b.transposed && p.alpha == 1.0 && m <= B_IN_PLACE_MAX_M;
    let kc_block = if a_in_place { bl.kc_in_place } else { bl.kc };
    let kc_max = kc_block.min(k1 - k0);
    let b_len = if b_in_place { usize::from(n % nr != 0) } else { bl.nc.min(n).div_ceil(nr) } * nr * kc_max;
    // This thread's packing buffer, unless a product that this thread is helping with (rayon lets a
    // waiting thread run other tasks) holds it.
    let mut own = Vec::new();
    let mut cached = B_PACK.with(|b| b.try_borrow_mut().ok().map(|mut v| std::mem::take(&mut *v)));
    let b_pack = cached.as_mut().unwrap_or(&mut own);
    if b_pack.len() < b_len {
        b_pack.resize(b_len, 0.0);
    }
    let c_ptr = SharedC(c.as_mut_ptr());
    for j0 in (0..n).step_by(bl.nc) {
        let nc = bl.nc.min(n - j0);
        let b_panels = nc.div_ceil(nr);
        // Few row blocks: split the columns too, in whole panels.
        let groups = if row_blocks >= 2 * threads { 1 } else { (2 * threads).div_ceil(row_blocks).min(b_panels) };
        let group_panels = b_panels.div_ceil(groups);
        let groups = b_panels.div_ceil(group_panels);
        for q0 in (k0..k1).step_by(kc_block) {
            let kc = kc_block.min(k1 - q0);
            let load_c = p.accumulate || q0 > k0;
            // In place, only a last partial panel is packed (so that no tile reads past B).
            let first_packed = if b_in_place { nc / nr } else { 0 };
            let pack = |(t, panel): (usize, &mut [f32])| {
                pack_b_panel(
                    p.b,
                    b_dims,
                    p.alpha,
                    BPanels { rows: (q0, kc), cols: (j0, nc), nr },
                    first_packed + t,
                    panel,
                )
            };
            let packed = &mut b_pack[..(b_panels - first_packed) * kc * nr];
            if parallel && b_panels - first_packed >= 2 {
                packed.par_chunks_mut(kc * nr).enumerate().for_each(pack);
            } else {
                packed.chunks_mut(kc * nr).enumerate().for_each(pack);
            }
            let b_block = if b_in_place {
                BBlock::InPlace { b: p.b.data, ldb: n, p0: q0, last: &b_pack[..], first_packed }
            } else {
                BBlock::Packed(&b_pack[..])
            };
            let task = |t: usize| {
                let (rb, g) = (t / groups, t % groups);
                let (i0, rows) = (rb * mc, mc.min(m - rb * mc));
                let (t0, t1) = (g * group_panels, ((g + 1) * group_panels).min(b_panels));
                // SAFETY: this task alone writes rows i0..i0 + rows, columns of panels t0..t1 of this
                // column block, during this reduction block.
                let run = |a: ABlock<'_>| unsafe {
                    Block { a, b: b_block, rows: (i0, rows), cols: (j0, nc), panels: (t0, t1), kc, load_c }
                        .run(tiles, c_ptr, n)
                };
                if a_in_place {
                    return run(ABlock::InPlace { a: p.a.data, lda: k, p0: q0 });
                }
                A_PACK.with(|buf| {
                    let mut buf = buf.borrow_mut();
                    let need = rows.div_ceil(mr) * mr * kc;
                    if buf.len() < need {
                        buf.resize(need, 0.0);
                    }
                    pack_a(p.a, a_dims, (i0, rows), (q0, kc), mr, &mut buf);
                    run(ABlock::Packed(&buf));
                });
            };
            let tasks = row_blocks * groups;
            if parallel && tasks > 1 {
                (0..tasks).into_par_iter().for_each(|t| crate::parallel::in_task(|| task(t)));
            } else {
                (0..tasks).for_each(task);
            }
        }
    }
    if let Some(buf) = cached {
        B_PACK.with(|b| {
            if let Ok(mut slot) = b.try_borrow_mut() {
                *slot = buf;
            }
        });
    }
}

/// The `A` operand of one block of tiles: packed panels, or rows of a row-major `A` read in place.
#[derive(Clone, Copy)]
enum ABlock<'a> {
    /// Panels of `mr` rows (`pack_a`) of the block's rows.
    Packed(&'a [f32]),
    /// The stored `[m, lda]` matrix; the block's reduction steps start at column `p0`.
    InPlace { a: &'a [f32], lda: usize, p0: usize },
}

/// The `B` operand of one block of tiles: packed panels, or a row-major `B` read in place.
#[derive(Clone, Copy)]
enum BBlock<'a> {
    /// Panels of `nr` columns (`pack_b_panel`) of the column block.
    Packed(&'a [f32]),
    /// The stored `[k, ldb]` matrix from row `p0`; panels from `first_packed` on (a last partial one)
    /// are packed in `last`.
    InPlace { b: &'a [f32], ldb: usize, p0: usize, last: &'a [f32], first_packed: usize },
}

/// One block of tiles: rows `i0..i0 + rows` of `C` against `B` panels `t0..t1` of the column block at
/// `j0` (`nc` columns), over `kc` reduction steps.
struct Block<'a> {
    a: ABlock<'a>,
    b: BBlock<'a>,
    rows: (usize, usize),
    cols: (usize, usize),
    panels: (usize, usize),
    kc: usize,
    load_c: bool,
}

impl Block<'_> {
    /// Runs the tiles into `C` (row length `ldc`).
    ///
    /// Safety: the caller owns those elements of `C` for the duration.
    unsafe fn run(&self, tiles: &Tiles, c: SharedC, ldc: usize) {
        EDGES.with(|edges| {
            let (edge, edge_a) = &mut *edges.borrow_mut();
            edge.resize(MAX_TILE, 0.0);
            edge_a.resize(MAX_EDGE_A, 0.0);
            // SAFETY: forwarded from the caller.
            unsafe { self.run_with(tiles, c, ldc, edge, edge_a) }
        })
    }

    /// [`Block::run`] with the edge buffers.
    ///
    /// Safety: as [`Block::run`].
    unsafe fn run_with(&self, tiles: &Tiles, c: SharedC, ldc: usize, edge: &mut [f32], edge_a: &mut [f32]) {
        let (mr, nr, kc) = (tiles.mr, tiles.nr, self.kc);
        let ((i0, rows), (j0, nc), (t0, t1)) = (self.rows, self.cols, self.panels);
        let row_tiles = rows.div_ceil(mr);
        // Panel `t` of B and its row stride.
        let panel = |t: usize| -> (*const f32, usize) {
            match self.b {
                BBlock::Packed(pack) => (pack[t * kc * nr..(t + 1) * kc * nr].as_ptr(), nr),
                BBlock::InPlace { last, first_packed, .. } if t >= first_packed => {
                    let t = t - first_packed;
                    (last[t * kc * nr..(t + 1) * kc * nr].as_ptr(), nr)
                }
                BBlock::InPlace { b, ldb, p0, .. } => {
                    let col = j0 + t * nr;
                    assert!((p0 + kc - 1) * ldb + col + nr <= b.len(), "gemm: B block out of bounds");
                    (b[p0 * ldb + col..].as_ptr(), ldb)
                }
            }
        };
        // One tile: row tile `s` of the A block (at `ap` with `strides`, `r` valid rows) against panel `t`.
        let mut tile = |s: usize, r: usize, ap: *const f32, strides: (usize, usize), t: usize| {
            let cols = nr.min(nc - t * nr);
            let (bp, ldb) = panel(t);
            // SAFETY: the tile reads the kc steps of A from ap with those strides and of B from bp
            // with row stride ldb (bounds checked by the slicing above and below); it writes mr x nr
            // values of C, owned by the caller, or of the edge buffer.
            unsafe {
                let dst = c.0.add((i0 + s * mr) * ldc + j0 + t * nr);
                if r == mr && cols == nr {
                    (tiles.run)(kc, ap, strides, bp, ldb, dst, ldc, self.load_c);
                } else {
                    if self.load_c {
                        for i in 0..r {
                            std::ptr::copy_nonoverlapping(dst.add(i * ldc), edge.as_mut_ptr().add(i * nr), cols);
                        }
                    }
                    (tiles.run)(kc, ap, strides, bp, ldb, edge.as_mut_ptr(), nr, self.load_c);
                    for i in 0..r {
                        std::ptr::copy_nonoverlapping(edge.as_ptr().add(i * nr), dst.add(i * ldc), cols);
                    }
                }
            }
        };
        match self.a {
            // Packed: each B panel stays in L1 while the A block streams from L2 (BLIS's order).
            ABlock::Packed(pack) => {
                for t in t0..t1 {
                    for s in 0..row_tiles {
                        let r = mr.min(rows - s * mr);
                        tile(s, r, pack[s * kc * mr..(s + 1) * kc * mr].as_ptr(), (1, mr), t);
                    }
                }
            }
            // In place: each row tile of A stays in L1 while the B panels stream from L2.
            ABlock::InPlace { a, lda, p0 } => {
                for s in 0..row_tiles {
                    let (r, row0) = (mr.min(rows - s * mr), i0 + s * mr);
                    let (ap, strides) = if r == mr {
                        assert!((row0 + mr - 1) * lda + p0 + kc <= a.len(), "gemm: A block out of bounds");
                        (a[row0 * lda + p0..].as_ptr(), (lda, 1))
                    } else {
                        // The last rows of A: packed here, so that the tile never reads past A.
                        let dims = Dims { rows: row0 + r, cols: lda };
                        pack_a(Operand::plain(a), dims, (row0, r), (p0, kc), mr, edge_a);
                        (edge_a.as_ptr(), (1, mr))
                    };
                    for t in t0..t1 {
                        tile(s, r, ap, strides, t);
                    }
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::linalg::test_support::{assert_close, naive};

    /// Inputs that are not exactly representable sums, so a changed summation order would show.
    fn inexact(len: usize, seed: f32) -> Vec<f32> {
        (0..len).map(|i| ((i as f32) * 0.618 + seed).sin()).collect()
    }

    /// Odd sizes: off every tile (6, 12) and panel (16, 32) size, across row, column and reduction
    /// blocks, skinny and empty.
    const SIZES: [(usize, usize, usize); 14] = [
        (7, 5, 9),
        (1, 1, 1),
        (13, 19, 300),
        (149, 60, 300),
        (50, 1, 17),
        (1, 33, 1000),
        (37, 4100, 20),
        (24, 48, 129),
        (9, 16, 257),
        (100, 64, 64),
        (5, 9, 0),
        (0, 9, 5),
        (300, 37, 513),
        (12, 4 * SPLIT_K_CHUNK + 5, 3),
    ];

    /// The product at `level` of inputs made from the sizes, scaled by `alpha`; returns
    /// `(C, A, B, C before)`.
    fn run(
        level: KernelLevel,
        (m, n, k): (usize, usize, usize),
        (ta, tb): (bool, bool),
        alpha: f32,
        acc: bool,
        par: bool,
    ) -> (Vec<f32>, Vec<f32>, Vec<f32>, Vec<f32>) {
        let (a, b, c0) = (inexact(m * k, 0.1), inexact(k * n, 0.7), inexact(m * n, 1.3));
        let mut c = c0.clone();
        let p = Product {
            m,
            n,
            k,
            a: Operand { data: &a, transposed: ta },
            b: Operand { data: &b, transposed: tb },
            alpha,
            accumulate: acc,
        };
        gemm_f32(level, p, &mut c, par);
        (c, a, b, c0)
    }

    #[test]
    fn every_level_matches_a_naive_product_for_all_layouts() {
        for level in KernelLevel::supported() {
            for &(m, n, k) in &SIZES {
                for layout in [(false, false), (true, false), (false, true), (true, true)] {
                    // alpha 1 reads a row-major B of a short product in place; 0.75 packs it.
                    for (acc, alpha) in [(false, 1.0), (true, 1.0), (false, 0.75), (true, 0.75)] {
                        let (ta, tb) = layout;
                        let (c, a, b, c0) = run(level, (m, n, k), layout, alpha, acc, false);
                        let want = naive(m, n, k, &a, ta, &b, tb, acc.then_some(&c0[..]), alpha as f64);
                        let tol = 1e-5 * (k as f64).sqrt().max(1.0);
                        let what = format!("{level} {m}x{n}x{k} ta={ta} tb={tb} acc={acc} alpha={alpha}");
                        assert_close(&c, &want, tol, &what);
                    }
                }
            }
        }
    }

    #[test]
    fn every_level_and_thread_count_gives_the_same_bits() {
        let shapes =
            [(301, 70, 700), (150, 4100, 33), (64, 32, 5 * SPLIT_K_CHUNK + 3), (1000, 19, 128), (64, 1000, 70)];
        let layouts = [((false, false), 1.0), ((false, false), 0.75), ((true, false), 1.0), ((false, true), 0.75)];
        for shape in shapes {
            for (layout, alpha) in layouts {
                let bits = |level, threads: usize| {
                    let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
                    let (c, ..) = pool.install(|| run(level, shape, layout, alpha, true, threads > 1));
                    c.iter().map(|v| v.to_bits()).collect::<Vec<u32>>()
                };
                let reference = bits(KernelLevel::Portable, 1);
                for level in KernelLevel::supported() {
                    for threads in [1, 2, 3] {
                        let what = format!("{level} at {threads} threads, {shape:?} {layout:?} alpha={alpha}");
                        assert!(bits(level, threads) == reference, "{what}");
                    }
                }
            }
        }
    }

    /// Values in [-1, 1) from a counter hash, by exact arithmetic (no libm), so every host makes the same.
    fn hashed(len: usize, seed: u64) -> Vec<f32> {
        (0..len as u64)
            .map(|i| {
                let mut x =
                    (i ^ seed.rotate_left(32)).wrapping_add(0x9e37_79b9_7f4a_7c15).wrapping_mul(0xbf58_476d_1ce4_e5b9);
                x ^= x >> 31;
                (x >> 40) as f32 / (1u64 << 23) as f32 - 1.0
            })
            .collect()
    }

    /// FNV-1a over the bits of `c`.
    fn fingerprint(c: &[f32]) -> u64 {
        c.iter().fold(0xcbf2_9ce4_8422_2325, |h, v| (h ^ v.to_bits() as u64).wrapping_mul(0x0100_0000_01b3))
    }

    /// The fingerprints of fixed products, recorded once: a host whose kernels summed in another order
    /// (or rounded a multiply-add twice) would give other bits. Together with the test above this ties
    /// every level of every host (AVX-512, AVX2, portable on any target) to one result.
    #[test]
    fn fixed_products_have_the_recorded_bits_on_every_host() {
        type Case = ((usize, usize, usize), bool, bool, u64);
        let cases: [Case; 4] = [
            ((301, 70, 700), false, false, 0x2f46_d8b7_5874_c2de),
            ((301, 70, 700), true, false, 0xcb49_04b4_3767_df16),
            ((150, 4100, 33), false, true, 0x9932_0a29_ad63_a876),
            ((64, 32, 5 * SPLIT_K_CHUNK + 3), true, false, 0xab8f_0cd1_ec21_7846),
        ];
        for ((m, n, k), ta, tb, want) in cases {
            let (a, b) = (hashed(m * k, 1), hashed(k * n, 2));
            for level in KernelLevel::supported() {
                let mut c = hashed(m * n, 3);
                let p = Product {
                    m,
                    n,
                    k,
                    a: Operand { data: &a, transposed: ta },
                    b: Operand { data: &b, transposed: tb },
                    alpha: 0.75,
                    accumulate: true,
                };
                gemm_f32(level, p, &mut c, true);
                let got = fingerprint(&c);
                assert_eq!(got, want, "{level} {m}x{n}x{k} ta={ta} tb={tb}: bits {got:#018x}");
            }
        }
    }

    #[test]
    fn split_k_sums_its_pieces_in_order() {
        let (m, n, k) = (8, 8, 4 * SPLIT_K_CHUNK + 77);
        assert!(use_split_k(m, n, k));
        let (c, a, b, c0) = run(KernelLevel::best_supported(), (m, n, k), (true, false), 0.75, true, true);
        let want = naive(m, n, k, &a, true, &b, false, Some(&c0), 0.75);
        assert_close(&c, &want, 1e-3, "split-K");
    }
}
