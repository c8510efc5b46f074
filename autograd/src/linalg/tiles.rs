//! The register tiles of the f32 GEMM, one per [`KernelLevel`].
//!
//! A tile computes a full `MR x NR` block of `C`:
//! `c[r ldc + j] = (c[r ldc + j] if load_c else 0) + sum over p of a[r rsa + p csa] * b[p NR + j]`, the
//! sum taken in `p` order with one rounding per multiply-add (a fused multiply-add chain), where
//! `b[p NR + j]` stands for `b[p ldb + j]`. `a` is a packed panel (`rsa = 1`, `csa = MR`) or rows of `A`
//! read in place (`rsa` = the row length, `csa = 1`); `b` is a packed panel (`ldb = NR`) or rows of `B`
//! read in place (`ldb` = the row length). See [`super::pack`]. Because every level computes every element by that same chain,
//! the levels differ only in how many elements they compute at once, never in the bits of a result.

use super::level::KernelLevel;

/// A full tile on raw pointers: `(kc, a, (rsa, csa), b, ldb, c, ldc, load_c)`.
///
/// Safety: `a` holds the `MR x kc` values at `r rsa + p csa`, `b` holds `kc` rows of `NR` values `ldb`
/// apart, `c` holds `MR` rows of `NR` values `ldc` apart, and the CPU runs the tile's instruction set.
pub(crate) type TileFn = unsafe fn(usize, *const f32, (usize, usize), *const f32, usize, *mut f32, usize, bool);

/// Cache blocking of the GEMM driver: the reduction block and the row and column blocks of `C`.
/// They change only which elements are computed together, never a result's bits.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Blocking {
    /// Rows of `C` per block (a multiple of `MR`): the packed `mc x kc` block of `A` stays in L2.
    pub(crate) mc: usize,
    /// Reduction steps per block when `A` is packed.
    pub(crate) kc: usize,
    /// Reduction steps per block when `A` is read in place.
    pub(crate) kc_in_place: usize,
    /// Columns of `C` per block (a multiple of `NR`): the packed `kc x nc` block of `B`.
    pub(crate) nc: usize,
}

/// The tile of a level and its shape.
#[derive(Clone, Copy)]
pub(crate) struct Tiles {
    /// Rows of `C` per tile.
    pub(crate) mr: usize,
    /// Columns of `C` per tile.
    pub(crate) nr: usize,
    /// The tile.
    pub(crate) run: TileFn,
    /// Cache blocking for this tile.
    pub(crate) blocking: Blocking,
}

/// Largest `MR` of any level.
pub(crate) const MAX_MR: usize = 12;
/// Largest `MR x NR` of any level (the edge buffer's size).
pub(crate) const MAX_TILE: usize = MAX_MR * 32;
/// Reduction steps per block, on every level, when `A` is packed (its block of `MC x KC` stays in L2).
pub(crate) const KC: usize = 384;
/// Reduction steps per block when a row-major `A` is read in place (a row tile of `A` stays in L1
/// while the B panels stream: longer blocks mean fewer passes over `C`).
pub(crate) const KC_IN_PLACE: usize = 512;

/// The tile of `level`. Panics when the CPU cannot run it: [`KernelLevel::parse_forced`] refuses such a
/// level before any product runs.
pub(crate) fn tiles_for(level: KernelLevel) -> Tiles {
    assert!(level.is_supported(), "GEMM tiles: this CPU cannot run the {level} level");
    let blocking = Blocking { mc: 144, kc: KC, kc_in_place: KC_IN_PLACE, nc: 4096 };
    match level {
        KernelLevel::Portable => Tiles { mr: 6, nr: 16, run: portable::tile(), blocking },
        #[cfg(target_arch = "x86_64")]
        KernelLevel::Avx2 => Tiles { mr: 6, nr: 16, run: x86::avx2_6x16, blocking },
        #[cfg(target_arch = "x86_64")]
        KernelLevel::Avx512 => Tiles { mr: 12, nr: 32, run: x86::avx512_12x32, blocking },
        #[cfg(not(target_arch = "x86_64"))]
        KernelLevel::Avx2 | KernelLevel::Avx512 => unreachable!("no x86 level is supported on this target"),
    }
}

/// The portable tile (6 x 16): plain Rust on `f32::mul_add`, which is a fused multiply-add on every
/// target (an instruction where the CPU has one, an exact libm routine otherwise).
mod portable {
    use super::TileFn;

    const MR: usize = 6;
    const NR: usize = 16;

    /// The tile body; `#[inline(always)]` so that each wrapper below compiles it with its own features.
    #[inline(always)]
    #[allow(clippy::too_many_arguments)]
    unsafe fn body(
        kc: usize,
        a: *const f32,
        (rsa, csa): (usize, usize),
        b: *const f32,
        ldb: usize,
        c: *mut f32,
        ldc: usize,
        load_c: bool,
    ) {
        // SAFETY (whole body): the caller guarantees the extents documented on `TileFn`.
        unsafe {
            let mut acc = [[0f32; NR]; MR];
            if load_c {
                for (r, row) in acc.iter_mut().enumerate() {
                    row.copy_from_slice(std::slice::from_raw_parts(c.add(r * ldc), NR));
                }
            }
            for p in 0..kc {
                let bp: &[f32; NR] = &*(b.add(p * ldb) as *const [f32; NR]);
                let ap = a.add(p * csa);
                for (r, row) in acc.iter_mut().enumerate() {
                    let av = *ap.add(r * rsa);
                    for (x, &bv) in row.iter_mut().zip(bp) {
                        *x = av.mul_add(bv, *x);
                    }
                }
            }
            for (r, row) in acc.iter().enumerate() {
                std::slice::from_raw_parts_mut(c.add(r * ldc), NR).copy_from_slice(row);
            }
        }
    }

    /// Compiled for the target's baseline.
    #[allow(clippy::too_many_arguments)]
    unsafe fn plain(
        kc: usize,
        a: *const f32,
        st: (usize, usize),
        b: *const f32,
        ldb: usize,
        c: *mut f32,
        ldc: usize,
        load_c: bool,
    ) {
        // SAFETY: forwarded from the caller.
        unsafe { body(kc, a, st, b, ldb, c, ldc, load_c) }
    }

    /// The same source compiled with FMA enabled, for x86-64 hosts that have it: `mul_add` is then an
    /// instruction rather than a libm call, with the same result.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "fma")]
    #[allow(clippy::too_many_arguments)]
    unsafe fn with_fma(
        kc: usize,
        a: *const f32,
        st: (usize, usize),
        b: *const f32,
        ldb: usize,
        c: *mut f32,
        ldc: usize,
        load_c: bool,
    ) {
        // SAFETY: forwarded from the caller; the CPU has FMA (checked in `tile`).
        unsafe { body(kc, a, st, b, ldb, c, ldc, load_c) }
    }

    /// The portable tile for this CPU.
    pub(crate) fn tile() -> TileFn {
        #[cfg(target_arch = "x86_64")]
        if std::arch::is_x86_feature_detected!("fma") {
            return with_fma;
        }
        plain
    }
}

/// The x86 tiles: one source (the macro), instantiated for 256-bit AVX2 + FMA and 512-bit AVX-512F.
/// Per reduction step a tile loads `NV` vectors of the `B` panel and broadcasts `MR` values of the `A`
/// panel, into `MR x NV` accumulators (12 ymm of 16 for AVX2, 24 zmm of 32 for AVX-512).
#[cfg(target_arch = "x86_64")]
mod x86 {
    use std::arch::x86_64::*;

    /// How many reduction steps ahead a tile prefetches the rows of a `B` read in place (packed panels
    /// are contiguous, and the hardware prefetcher follows them).
    const PREFETCH_STEPS: usize = 16;

    macro_rules! simd_tile {
        ($name:ident, $feature:literal, $mr:literal, $nv:literal, $lanes:literal,
         $zero:ident, $load:ident, $store:ident, $set1:ident, $fma:ident) => {
            /// A full tile (see [`super::TileFn`]).
            #[target_feature(enable = $feature)]
            #[allow(clippy::too_many_arguments)]
            pub(crate) unsafe fn $name(
                kc: usize,
                a: *const f32,
                (rsa, csa): (usize, usize),
                b: *const f32,
                ldb: usize,
                c: *mut f32,
                ldc: usize,
                load_c: bool,
            ) {
                // SAFETY (whole body): the caller guarantees the extents documented on `TileFn` and
                // that the CPU has the features; prefetches never fault.
                unsafe {
                    let mut acc = [[$zero(); $nv]; $mr];
                    if load_c {
                        for (r, row) in acc.iter_mut().enumerate() {
                            for (v, x) in row.iter_mut().enumerate() {
                                *x = $load(c.add(r * ldc + v * $lanes));
                            }
                        }
                    } else {
                        for r in 0..$mr {
                            _mm_prefetch::<_MM_HINT_T0>(c.add(r * ldc) as *const i8);
                        }
                    }
                    // One reduction step: NV loads of B, MR broadcasts of A, MR x NV multiply-adds.
                    let step = |acc: &mut [[_; $nv]; $mr], p: usize| {
                        let bp = b.add(p * ldb);
                        if ldb != $nv * $lanes {
                            _mm_prefetch::<_MM_HINT_T0>(bp.wrapping_add(PREFETCH_STEPS * ldb) as *const i8);
                        }
                        let mut bv = [$zero(); $nv];
                        for (v, x) in bv.iter_mut().enumerate() {
                            *x = $load(bp.add(v * $lanes));
                        }
                        let ap = a.add(p * csa);
                        for (r, row) in acc.iter_mut().enumerate() {
                            let av = $set1(*ap.add(r * rsa));
                            for (x, y) in row.iter_mut().zip(bv.iter()) {
                                *x = $fma(av, *y, *x);
                            }
                        }
                    };
                    let mut p = 0;
                    while p + 2 <= kc {
                        step(&mut acc, p);
                        step(&mut acc, p + 1);
                        p += 2;
                    }
                    if p < kc {
                        step(&mut acc, p);
                    }
                    for (r, row) in acc.iter().enumerate() {
                        for (v, x) in row.iter().enumerate() {
                            $store(c.add(r * ldc + v * $lanes), *x);
                        }
                    }
                }
            }
        };
    }

    simd_tile!(
        avx2_6x16,
        "avx2,fma",
        6,
        2,
        8,
        _mm256_setzero_ps,
        _mm256_loadu_ps,
        _mm256_storeu_ps,
        _mm256_set1_ps,
        _mm256_fmadd_ps
    );
    simd_tile!(
        avx512_12x32,
        "avx512f",
        12,
        2,
        16,
        _mm512_setzero_ps,
        _mm512_loadu_ps,
        _mm512_storeu_ps,
        _mm512_set1_ps,
        _mm512_fmadd_ps
    );
}
