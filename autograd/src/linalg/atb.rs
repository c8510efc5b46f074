//! `C += alpha A^T B` for row-major `A [k, m]`, `B [k, n]` with a long reduction `k`: the weight gradient
//! `X^T dY` of every linear and KPConv layer over a point cloud. faer handles this layout poorly (its
//! parallel path barely scales on it), so this is a small register-tiled kernel of our own: for each
//! reduction step `p`, a tile of `C` gains the outer product of a slice of row `p` of `A` and of `B`; both
//! slices are contiguous. Compiled for AVX-512 and AVX2+FMA and picked at run
//! time, with a portable fallback.

// BLAS-style kernels take sizes, pointers and leading dimensions: many arguments by nature.
#![allow(clippy::too_many_arguments)]

/// Rows of the reduction handled per cache block (the `B` block of `KC x n` stays in L2).
const KC: usize = 256;

#[inline(always)]
fn tile<const MR: usize, const NR: usize>(
    kc: usize,
    a: &[f32],
    lda: usize,
    b: &[f32],
    ldb: usize,
    alpha: f32,
    c: &mut [f32],
    ldc: usize,
) {
    let mut acc = [[0f32; NR]; MR];
    for p in 0..kc {
        let arow: &[f32; MR] = a[p * lda..p * lda + MR].try_into().unwrap();
        let brow: &[f32; NR] = b[p * ldb..p * ldb + NR].try_into().unwrap();
        for r in 0..MR {
            let av = arow[r];
            for j in 0..NR {
                acc[r][j] = av.mul_add(brow[j], acc[r][j]);
            }
        }
    }
    for r in 0..MR {
        let crow = &mut c[r * ldc..r * ldc + NR];
        for j in 0..NR {
            crow[j] += alpha * acc[r][j];
        }
    }
}

/// Any edge tile (fewer than MR rows or NR columns).
fn edge(
    kc: usize,
    rows: usize,
    cols: usize,
    a: &[f32],
    lda: usize,
    b: &[f32],
    ldb: usize,
    alpha: f32,
    c: &mut [f32],
    ldc: usize,
) {
    for r in 0..rows {
        for j in 0..cols {
            let mut s = 0f32;
            for p in 0..kc {
                s = a[p * lda + r].mul_add(b[p * ldb + j], s);
            }
            c[r * ldc + j] += alpha * s;
        }
    }
}

#[inline(always)]
fn blocked<const MR: usize, const NR: usize>(
    m: usize,
    n: usize,
    k: usize,
    a: &[f32],
    b: &[f32],
    alpha: f32,
    c: &mut [f32],
) {
    for p0 in (0..k).step_by(KC) {
        let kc = KC.min(k - p0);
        let (ab, bb) = (&a[p0 * m..], &b[p0 * n..]);
        for i0 in (0..m).step_by(MR) {
            let rows = MR.min(m - i0);
            for j0 in (0..n).step_by(NR) {
                let cols = NR.min(n - j0);
                let cb = &mut c[i0 * n + j0..];
                if rows == MR && cols == NR {
                    tile::<MR, NR>(kc, &ab[i0..], m, &bb[j0..], n, alpha, cb, n);
                } else {
                    edge(kc, rows, cols, &ab[i0..], m, &bb[j0..], n, alpha, cb, n);
                }
            }
        }
    }
}

/// The AVX2 register tile, with explicit intrinsics: 6 x 16 (12 ymm accumulators). Written out because
/// LLVM's auto-vectorised tile spilled its accumulators.
#[cfg(target_arch = "x86_64")]
mod x86 {
    use std::arch::x86_64::*;

    #[target_feature(enable = "avx2,fma")]
    pub unsafe fn tile_6x16(
        kc: usize,
        a: *const f32,
        lda: usize,
        b: *const f32,
        ldb: usize,
        alpha: f32,
        c: *mut f32,
        ldc: usize,
    ) {
        unsafe {
            let mut acc = [[_mm256_setzero_ps(); 2]; 6];
            for p in 0..kc {
                let bp = b.add(p * ldb);
                let (b0, b1) = (_mm256_loadu_ps(bp), _mm256_loadu_ps(bp.add(8)));
                let ap = a.add(p * lda);
                for (r, row) in acc.iter_mut().enumerate() {
                    let av = _mm256_set1_ps(*ap.add(r));
                    row[0] = _mm256_fmadd_ps(av, b0, row[0]);
                    row[1] = _mm256_fmadd_ps(av, b1, row[1]);
                }
            }
            let al = _mm256_set1_ps(alpha);
            for (r, row) in acc.iter().enumerate() {
                for (h, v) in row.iter().enumerate() {
                    let dst = c.add(r * ldc + 8 * h);
                    _mm256_storeu_ps(dst, _mm256_fmadd_ps(al, *v, _mm256_loadu_ps(dst)));
                }
            }
        }
    }
}

/// The AVX-512 path: a 6 x 64 register tile (24 zmm accumulators; per reduction step four `B` vectors and
/// six broadcasts of `A`), so a 64-wide `C` is one tile column and each `B` vector feeds six FMAs. `A` is
/// read in place (only a last partial 6-wide strip is copied, zero-padded); the column chunks of a tile
/// run back to back so its `A` lines are still in L1 for all of them; the reduction block is small
/// (`KC`, 64 rows at n = 64) so the `B` block every tile shares stays in L1. While a block is computed, its tiles prefetch
/// the next block of `A` and `B` into L2 (without that, the strided reads of `A` wait on memory: half the
/// speed at n = 64). Masked loads and stores cover the columns of a last partial chunk, so edges run
/// through the vector kernel too.
#[cfg(target_arch = "x86_64")]
mod avx512 {
    use std::arch::x86_64::*;

    /// Rows of `C` (columns of `A`) per tile.
    pub const MR: usize = 6;
    /// Columns of `C` per tile: four zmm vectors.
    pub const NR: usize = 64;
    /// Reduction rows per cache block for `n <= NR`; scaled by `NR / n` beyond, so the `kc x n` block of
    /// `B` (16 KiB) stays in L1 while every tile of the block reads it. Measured on a Xeon (AVX-512, 48 KiB
    /// L1d) at m = 960, n = 64: 64 rows beat 128 by ~15% and 256 by ~60%.
    pub const KC: usize = 64;

    /// `C[rows, cols] += alpha * panel^T B` for one tile: `a` is a packed `[kc][MR]` panel (zero-padded
    /// past `rows`), `b` has `16 (NV - 1) < cols <= 16 NV` valid columns (`mask` selects those of the last
    /// vector). Prefetches `npf` lines from `pf` (64 bytes apart) on the way.
    #[target_feature(enable = "avx512f")]
    #[inline]
    unsafe fn tile<const NV: usize>(
        kc: usize,
        a: *const f32,
        lda: usize,
        b: *const f32,
        ldb: usize,
        mask: __mmask16,
        rows: usize,
        alpha: f32,
        c: *mut f32,
        ldc: usize,
        pf: *const u8,
        npf: usize,
    ) {
        unsafe {
            let mut acc = [[_mm512_setzero_ps(); NV]; MR];
            for p in 0..kc {
                if p < npf {
                    _mm_prefetch::<_MM_HINT_T1>(pf.wrapping_add(64 * p) as *const i8);
                }
                let bp = b.add(p * ldb);
                let mut bv = [_mm512_setzero_ps(); NV];
                for (v, x) in bv.iter_mut().enumerate() {
                    *x = if v + 1 == NV {
                        _mm512_maskz_loadu_ps(mask, bp.add(16 * v))
                    } else {
                        _mm512_loadu_ps(bp.add(16 * v))
                    };
                }
                let ap = a.add(p * lda);
                for (r, row) in acc.iter_mut().enumerate() {
                    let av = _mm512_set1_ps(*ap.add(r));
                    for (x, y) in row.iter_mut().zip(bv.iter()) {
                        *x = _mm512_fmadd_ps(av, *y, *x);
                    }
                }
            }
            let al = _mm512_set1_ps(alpha);
            for (r, row) in acc.iter().enumerate() {
                if r < rows {
                    for (v, x) in row.iter().enumerate() {
                        let m = if v + 1 == NV { mask } else { 0xffff };
                        let dst = c.add(r * ldc + 16 * v);
                        _mm512_mask_storeu_ps(dst, m, _mm512_fmadd_ps(al, *x, _mm512_maskz_loadu_ps(m, dst)));
                    }
                }
            }
        }
    }

    /// A tile kernel: `(kc, panel, b, ldb, mask, rows, alpha, c, ldc, prefetch from, lines to prefetch)`.
    type Tile = unsafe fn(
        usize,
        *const f32,
        usize,
        *const f32,
        usize,
        __mmask16,
        usize,
        f32,
        *mut f32,
        usize,
        *const u8,
        usize,
    );

    /// Packs the last, partial `MR` columns of rows `0..kc` of `a` (`[kc, m]`, row-major), zero-padded:
    /// `panel[p MR + r] = a[p m + (m / MR) MR + r]`.
    fn pack_tail(kc: usize, m: usize, a: &[f32], panel: &mut [f32]) {
        let (i0, rem) = (m / MR * MR, m % MR);
        for p in 0..kc {
            let dst = &mut panel[p * MR..(p + 1) * MR];
            dst[..rem].copy_from_slice(&a[p * m + i0..(p + 1) * m]);
            dst[rem..].fill(0.0);
        }
    }

    /// `c += alpha a^T b`, as [`super::atb_f32`].
    #[target_feature(enable = "avx512f")]
    pub unsafe fn blocked(m: usize, n: usize, k: usize, a: &[f32], b: &[f32], alpha: f32, c: &mut [f32]) {
        if m == 0 || n == 0 {
            return;
        }
        let tiles = m.div_ceil(MR);
        let full = m / MR;
        // Per column chunk of NR: its first column, the mask of its last vector and its kernel.
        let chunks: Vec<(usize, __mmask16, Tile)> = (0..n)
            .step_by(NR)
            .map(|j0| {
                let cols = NR.min(n - j0);
                let nv = cols.div_ceil(16);
                let last = cols - 16 * (nv - 1);
                let mask: __mmask16 = if last == 16 { 0xffff } else { (1u16 << last) - 1 };
                let kernel: Tile = match nv {
                    1 => tile::<1>,
                    2 => tile::<2>,
                    3 => tile::<3>,
                    _ => tile::<4>,
                };
                (j0, mask, kernel)
            })
            .collect();
        // The B block (kc x n) should stay in L1 across all tiles.
        let kc_max = (KC * NR / n.max(NR)).max(16);
        let mut panel = vec![0f32; MR * kc_max];
        for p0 in (0..k).step_by(kc_max) {
            let kc = kc_max.min(k - p0);
            if full < tiles {
                pack_tail(kc, m, &a[p0 * m..], &mut panel);
            }
            // The next block, as lines to prefetch: first its rows of A, then those of B (each contiguous).
            let next = p0 + kc;
            let nkc = kc_max.min(k - next);
            let (pa, pb) = (a[next * m..].as_ptr() as *const u8, b[next * n..].as_ptr() as *const u8);
            let (la, lb) = ((nkc * m * 4).div_ceil(64), (nkc * n * 4).div_ceil(64));
            let quota = (la + lb).div_ceil(tiles * chunks.len());
            let mut call = 0;
            for t in 0..tiles {
                let rows = MR.min(m - t * MR);
                let (ap, lda) = if t < full { (a[p0 * m + t * MR..].as_ptr(), m) } else { (panel.as_ptr(), MR) };
                for &(j0, mask, kernel) in &chunks {
                    let start = call * quota;
                    call += 1;
                    let (pf, npf) = if start < la {
                        (pa.wrapping_add(64 * start), quota.min(la - start))
                    } else if start - la < lb {
                        (pb.wrapping_add(64 * (start - la)), quota.min(lb - (start - la)))
                    } else {
                        (pa, 0)
                    };
                    // SAFETY: A (or the tail panel) holds kc rows of MR values from `ap`, `lda` apart; B has
                    // kc rows of the chunk's valid columns from (p0, j0) (the rest are masked off); C has
                    // `rows` rows of those columns from (t MR, j0); prefetches never fault.
                    unsafe {
                        kernel(
                            kc,
                            ap,
                            lda,
                            b[p0 * n + j0..].as_ptr(),
                            n,
                            mask,
                            rows,
                            alpha,
                            c[t * MR * n + j0..].as_mut_ptr(),
                            n,
                            pf,
                            npf,
                        )
                    }
                }
            }
        }
    }
}

/// A full `MR x NR` tile kernel: `(kc, a, lda, b, ldb, alpha, c, ldc)` on raw pointers.
type TileFn = unsafe fn(usize, *const f32, usize, *const f32, usize, f32, *mut f32, usize);

/// Blocked loop over cache blocks and tiles, full tiles through `tile_fn`, edges through [`edge`].
///
/// Each `KC`-row block of `A` is first packed into `MR`-wide panels (`panel[t][p][r] = A[p0 + p][t*MR + r]`):
/// read straight from `A`, consecutive reduction steps of a tile are a whole row of `A` apart (a new page
/// almost every step), which starves the tile of loads; packed, a tile reads one contiguous run.
#[allow(clippy::too_many_arguments)]
fn blocked_with(
    mr: usize,
    nr: usize,
    tile_fn: TileFn,
    m: usize,
    n: usize,
    k: usize,
    a: &[f32],
    b: &[f32],
    alpha: f32,
    c: &mut [f32],
) {
    let full_tiles = m / mr;
    let mut panel = vec![0f32; full_tiles * mr * KC];
    for p0 in (0..k).step_by(KC) {
        let kc = KC.min(k - p0);
        let (ab, bb) = (&a[p0 * m..], &b[p0 * n..]);
        for p in 0..kc {
            let row = &ab[p * m..p * m + full_tiles * mr];
            for (t, src) in row.chunks_exact(mr).enumerate() {
                panel[(t * kc + p) * mr..(t * kc + p + 1) * mr].copy_from_slice(src);
            }
        }
        for i0 in (0..m).step_by(mr) {
            let rows = mr.min(m - i0);
            for j0 in (0..n).step_by(nr) {
                let cols = nr.min(n - j0);
                if rows == mr && cols == nr {
                    let t = i0 / mr;
                    // SAFETY: a full tile: rows i0..i0+mr and columns j0..j0+nr of C are in bounds, the
                    // panel holds kc x mr values for tile t, and B holds kc rows from p0.
                    unsafe {
                        tile_fn(
                            kc,
                            panel[t * kc * mr..].as_ptr(),
                            mr,
                            bb[j0..].as_ptr(),
                            n,
                            alpha,
                            c[i0 * n + j0..].as_mut_ptr(),
                            n,
                        )
                    };
                } else {
                    edge(kc, rows, cols, &ab[i0..], m, &bb[j0..], n, alpha, &mut c[i0 * n + j0..], n);
                }
            }
        }
    }
}

/// `c += alpha a^T b` with `a` `[k, m]`, `b` `[k, n]`, `c` `[m, n]`, all row-major, on this thread.
pub fn atb_f32(m: usize, n: usize, k: usize, a: &[f32], b: &[f32], alpha: f32, c: &mut [f32]) {
    assert!(a.len() >= k * m && b.len() >= k * n && c.len() >= m * n, "atb_f32: slices shorter than the sizes");
    #[cfg(target_arch = "x86_64")]
    {
        // The tiles are only called after checking that the CPU has their features.
        if std::arch::is_x86_feature_detected!("avx512f") {
            // SAFETY: the CPU has AVX-512F; the slice lengths were checked above.
            return unsafe { avx512::blocked(m, n, k, a, b, alpha, c) };
        }
        if std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma") {
            return blocked_with(6, 16, x86::tile_6x16, m, n, k, a, b, alpha, c);
        }
    }
    blocked::<4, 8>(m, n, k, a, b, alpha, c)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn matches_a_naive_product_with_edge_tiles() {
        // Edges of the AVX-512 6 x 64 tile: m % 6 != 0, partial and several column chunks (n = 130: a
        // 2-column last chunk, n = 80: a 16-wide one), k off the block size, k = 0.
        for (m, n, k) in [
            (17, 37, 600),
            (8, 32, 256),
            (3, 5, 7),
            (40, 64, 1000),
            (13, 130, 300),
            (6, 64, 128),
            (1, 1, 1),
            (61, 64, 257),
            (12, 80, 129),
            (7, 16, 33),
            (5, 9, 0),
            (960, 64, 200),
        ] {
            let a: Vec<f32> = (0..k * m).map(|i| ((i * 31 % 17) as f32 - 8.0) / 8.0).collect();
            let b: Vec<f32> = (0..k * n).map(|i| ((i * 7 % 13) as f32 - 6.0) / 8.0).collect();
            let mut c = vec![1.0f32; m * n];
            atb_f32(m, n, k, &a, &b, 2.0, &mut c);
            check(m, n, k, &a, &b, &c);
            #[cfg(target_arch = "x86_64")]
            if std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma") {
                let mut c2 = vec![1.0f32; m * n];
                blocked_with(6, 16, x86::tile_6x16, m, n, k, &a, &b, 2.0, &mut c2);
                check(m, n, k, &a, &b, &c2);
            }
            let mut c3 = vec![1.0f32; m * n];
            blocked::<4, 8>(m, n, k, &a, &b, 2.0, &mut c3);
            check(m, n, k, &a, &b, &c3);
        }
    }

    fn check(m: usize, n: usize, k: usize, a: &[f32], b: &[f32], c: &[f32]) {
        {
            for i in 0..m {
                for j in 0..n {
                    let want: f64 = 1.0 + 2.0 * (0..k).map(|p| a[p * m + i] as f64 * b[p * n + j] as f64).sum::<f64>();
                    assert!(
                        (c[i * n + j] as f64 - want).abs() < 1e-3 * want.abs().max(1.0),
                        "({i},{j}) of {m}x{n}x{k}"
                    );
                }
            }
        }
    }
}
