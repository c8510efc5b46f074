//! The register tiles and the `B` panel packing of our own GEMM driver ([`super::weight_grad`], `A^T B`
//! with a long reduction).
//!
//! A tile computes `C[rows, cols] = (C if load_c else 0) + A_tile[rows, kc] panel[kc, width]`, summing
//! over the reduction in order with one rounding per multiply-add. `A_tile` is read from a packed panel
//! (`a[p MR + r]`, as [`pack_a_panels`] writes it); the panel of `B` is `width` columns wide, zero-padded
//! past the valid `cols`. Tiles past the valid rows read zeros or real rows but store only `rows` rows.

// BLAS-style kernels take sizes, pointers and strides: many arguments by nature.
#![allow(clippy::too_many_arguments)]

use crate::element::Float;

/// Bytes of a panel block of `B` kept in L1 while the tiles of a block read it.
const PANEL_BLOCK_BYTES: usize = 32 * 1024;

/// Reduction steps per block for panels `width` wide of `T` (the block of a panel stays in L1).
pub(crate) fn reduction_block<T>(width: usize) -> usize {
    (PANEL_BLOCK_BYTES / (width * std::mem::size_of::<T>())).max(16)
}

/// A tile: `(kc, packed a, panel, panel width, c, ldc, rows, cols, load_c)`.
pub(crate) type TileFn<T> = fn(usize, &[T], &[T], usize, &mut [T], usize, usize, usize, bool);

/// A tile kernel and its shape.
#[derive(Clone, Copy)]
pub(crate) struct Tile<T> {
    /// Rows of `C` per tile.
    pub mr: usize,
    /// Columns of a `B` panel.
    pub width: usize,
    /// The kernel.
    pub run: TileFn<T>,
}

/// Packs rows `p0..p0 + kc` and columns `j0..j0 + cols` of a row-major `B [k, n]`, scaled by `alpha`,
/// into panels `width` wide: `out[(jp kc + p) width + w] = alpha B[p0 + p, j0 + jp width + w]`, zero
/// past `cols`. `out` holds `cols.div_ceil(width) kc width` values.
pub(crate) fn pack_b_panels<T: Float>(
    b: &[T],
    n: usize,
    alpha: T,
    (p0, kc): (usize, usize),
    (j0, cols): (usize, usize),
    width: usize,
    out: &mut [T],
) {
    if kc == 0 {
        return;
    }
    for (jp, panel) in out.chunks_mut(kc * width).take(cols.div_ceil(width)).enumerate() {
        let (c0, valid) = (j0 + jp * width, width.min(cols - jp * width));
        for p in 0..kc {
            let src = &b[(p0 + p) * n + c0..(p0 + p) * n + c0 + valid];
            let dst = &mut panel[p * width..(p + 1) * width];
            for (d, &v) in dst.iter_mut().zip(src) {
                *d = alpha * v;
            }
            dst[valid..].fill(T::ZERO);
        }
    }
}

/// Packs rows `p0..p0 + kc`, columns `i0..i0 + rows` of a row-major `A [k, m]` (the columns of
/// `A^T`) into panels of `mr` columns: `out[(t kc + p) mr + r] = A[p0 + p, i0 + t mr + r]`, zero past
/// `rows`. `out` holds `rows.div_ceil(mr) kc mr` values.
pub(crate) fn pack_a_panels<T: Float>(
    a: &[T],
    m: usize,
    (p0, kc): (usize, usize),
    (i0, rows): (usize, usize),
    mr: usize,
    out: &mut [T],
) {
    let tiles = rows.div_ceil(mr);
    for p in 0..kc {
        let src = &a[(p0 + p) * m + i0..(p0 + p) * m + i0 + rows];
        for t in 0..tiles {
            let dst = &mut out[(t * kc + p) * mr..(t * kc + p + 1) * mr];
            let seg = &src[t * mr..(t * mr + mr).min(rows)];
            dst[..seg.len()].copy_from_slice(seg);
            dst[seg.len()..].fill(T::ZERO);
        }
    }
}

/// The portable tile (`MR x NR`, any float type): accumulators in an array LLVM keeps in registers.
fn portable_tile<T: Float, const MR: usize, const NR: usize>(
    kc: usize,
    a: &[T],
    b: &[T],
    ldb: usize,
    c: &mut [T],
    ldc: usize,
    rows: usize,
    cols: usize,
    load_c: bool,
) {
    let mut acc = [[T::ZERO; NR]; MR];
    if load_c {
        for (r, row) in acc.iter_mut().enumerate().take(rows) {
            row[..cols].copy_from_slice(&c[r * ldc..r * ldc + cols]);
        }
    }
    for p in 0..kc {
        let brow: &[T; NR] = b[p * ldb..p * ldb + NR].try_into().expect("panel row");
        for (r, row) in acc.iter_mut().enumerate() {
            let av = a[p * MR + r];
            for (x, &bv) in row.iter_mut().zip(brow) {
                *x = av.mul_add(bv, *x);
            }
        }
    }
    for (r, row) in acc.iter().enumerate().take(rows) {
        c[r * ldc..r * ldc + cols].copy_from_slice(&row[..cols]);
    }
}

/// The AVX-512 tiles for f32: `MR x 16 NV`, `MR NV <= 24` zmm accumulators, `NV` panel vectors and one
/// broadcast of `A` per step.
#[cfg(target_arch = "x86_64")]
mod avx512 {
    use std::arch::x86_64::*;

    /// `(tile height, vectors per panel row)` for a product `n` columns wide: the widest tile that `n`
    /// fills, as high as the 24 accumulators allow.
    pub fn shape(n: usize) -> (usize, usize) {
        match n {
            0..=16 => (16, 1),
            17..=32 => (12, 2),
            33..=48 => (8, 3),
            _ => (6, 4),
        }
    }

    /// One tile (see [`super::TileFn`]); `cols` columns valid of the `16 NV`-wide panel.
    #[target_feature(enable = "avx512f")]
    unsafe fn tile<const MR: usize, const NV: usize>(
        kc: usize,
        a: *const f32,
        b: *const f32,
        ldb: usize,
        c: *mut f32,
        ldc: usize,
        rows: usize,
        cols: usize,
        load_c: bool,
    ) {
        // SAFETY (whole body): the caller guarantees the tile's packed A values (kc x MR), kc rows of 16 NV values of the panel from `b`, ldb apart, and `rows` rows of
        // `cols` values of C from `c`, ldc apart; masked loads and stores touch only those columns.
        unsafe {
            let mask = |v: usize| -> __mmask16 {
                let valid = cols.saturating_sub(16 * v).min(16);
                if valid == 16 {
                    0xffff
                } else {
                    (1u16 << valid) - 1
                }
            };
            let mut acc = [[_mm512_setzero_ps(); NV]; MR];
            if load_c {
                for (r, row) in acc.iter_mut().enumerate().take(rows) {
                    for (v, x) in row.iter_mut().enumerate() {
                        *x = _mm512_maskz_loadu_ps(mask(v), c.add(r * ldc + 16 * v));
                    }
                }
            }
            for p in 0..kc {
                let bp = b.add(p * ldb);
                let mut bv = [_mm512_setzero_ps(); NV];
                for (v, x) in bv.iter_mut().enumerate() {
                    *x = _mm512_loadu_ps(bp.add(16 * v));
                }
                for (r, row) in acc.iter_mut().enumerate() {
                    let av = _mm512_set1_ps(*a.add(p * MR + r));
                    for (x, y) in row.iter_mut().zip(bv.iter()) {
                        *x = _mm512_fmadd_ps(av, *y, *x);
                    }
                }
            }
            for (r, row) in acc.iter().enumerate().take(rows) {
                for (v, x) in row.iter().enumerate() {
                    _mm512_mask_storeu_ps(c.add(r * ldc + 16 * v), mask(v), *x);
                }
            }
        }
    }

    /// The tile as a safe [`super::TileFn`]: bounds are checked on the slices; handed out by
    /// [`tile_for`] only when the CPU has AVX-512F.
    fn checked<const MR: usize, const NV: usize>(
        kc: usize,
        a: &[f32],
        b: &[f32],
        ldb: usize,
        c: &mut [f32],
        ldc: usize,
        rows: usize,
        cols: usize,
        load_c: bool,
    ) {
        assert!(a.len() >= kc * MR, "tile: A slice too short");
        assert!(kc == 0 || b.len() >= (kc - 1) * ldb + 16 * NV, "tile: panel slice too short");
        assert!(rows <= MR && cols <= 16 * NV && (rows == 0 || c.len() >= (rows - 1) * ldc + cols));
        // SAFETY: the slices cover what the tile reads and writes (asserted above), and the CPU has
        // AVX-512F (`tile_for` checked it).
        unsafe { tile::<MR, NV>(kc, a.as_ptr(), b.as_ptr(), ldb, c.as_mut_ptr(), ldc, rows, cols, load_c) }
    }

    /// The tile for a product `n` columns wide; `None` without AVX-512F.
    pub fn tile_for(n: usize) -> Option<super::Tile<f32>> {
        if !std::arch::is_x86_feature_detected!("avx512f") {
            return None;
        }
        let (mr, nv) = shape(n);
        let run: super::TileFn<f32> = match nv {
            1 => checked::<16, 1>,
            2 => checked::<12, 2>,
            3 => checked::<8, 3>,
            _ => checked::<6, 4>,
        };
        Some(super::Tile { mr, width: 16 * nv, run })
    }
}

/// True when the CPU has the fast (AVX-512F) f32 tiles; elsewhere f32 gets the portable tile, slower
/// than faer, so callers choosing a kernel for speed check this.
pub(crate) fn has_fast_f32_tiles() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        std::arch::is_x86_feature_detected!("avx512f")
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        false
    }
}

/// The portable tile.
pub(crate) fn portable<T: Float>() -> Tile<T> {
    Tile { mr: 4, width: 8, run: portable_tile::<T, 4, 8> }
}

/// The tile for `T` and a product `n` columns wide: AVX-512 for f32 where the CPU has it, the portable
/// tile otherwise.
pub(crate) fn tile_for<T: Float>(n: usize) -> Tile<T> {
    #[cfg(target_arch = "x86_64")]
    if std::any::TypeId::of::<T>() == std::any::TypeId::of::<f32>() {
        if let Some(t) = avx512::tile_for(n) {
            // SAFETY: T is f32 (same type id), so `Tile<f32>` and `Tile<T>` are one type.
            return unsafe { std::mem::transmute_copy::<Tile<f32>, Tile<T>>(&t) };
        }
    }
    let _ = n;
    portable()
}
