//! Packing of the GEMM operands into the panels the tiles read contiguously ([`super::tiles`]).
//!
//! A block of `op(A)` becomes panels of `mr` rows: `out[(t kc + p) mr + r] = op(A)[i0 + t mr + r, p0 + p]`;
//! a block of `op(B)` becomes panels of `nr` columns, scaled by `alpha`:
//! `out[(t kc + p) nr + j] = alpha op(B)[p0 + p, j0 + t nr + j]`. Both are zero past the valid rows or
//! columns, so edge tiles run the same code and their padding never reaches `C`.

use super::Operand;

/// Shape of a stored operand: `op(X)` is `rows x cols`.
#[derive(Clone, Copy)]
pub(crate) struct Dims {
    /// Rows of `op(X)`.
    pub(crate) rows: usize,
    /// Columns of `op(X)`.
    pub(crate) cols: usize,
}

/// Packs rows `i0..i0 + mc` and columns `p0..p0 + kc` of `op(A)` (`dims`) into `mr`-row panels.
pub(crate) fn pack_a(
    a: Operand<'_, f32>,
    dims: Dims,
    (i0, mc): (usize, usize),
    (p0, kc): (usize, usize),
    mr: usize,
    out: &mut [f32],
) {
    let panels = mc.div_ceil(mr);
    let out = &mut out[..panels * kc * mr];
    if a.transposed {
        // Stored as [k, m]: row p of the store holds column p of op(A), contiguous over i.
        let src = |p: usize| &a.data[(p0 + p) * dims.rows + i0..(p0 + p) * dims.rows + i0 + mc];
        match mr {
            6 => pack_a_transposed::<6>(src, kc, mc, out),
            12 => pack_a_transposed::<12>(src, kc, mc, out),
            _ => pack_a_transposed_any(src, kc, mc, mr, out),
        }
    } else {
        // Stored as [m, k]: each row of op(A) is contiguous over p.
        let k = dims.cols;
        for t in 0..panels {
            let panel = &mut out[t * kc * mr..(t + 1) * kc * mr];
            let valid = mr.min(mc - t * mr);
            for r in 0..valid {
                let row = i0 + t * mr + r;
                let src = &a.data[row * k + p0..row * k + p0 + kc];
                for (p, &v) in src.iter().enumerate() {
                    panel[p * mr + r] = v;
                }
            }
            if valid < mr {
                for p in 0..kc {
                    panel[p * mr + valid..(p + 1) * mr].fill(0.0);
                }
            }
        }
    }
}

/// Transposed `A` into `MR`-row panels: whole panels as fixed-size copies (a memmove call per few
/// values would cost more than the copy), the last partial one zero-padded.
fn pack_a_transposed<'a, const MR: usize>(src: impl Fn(usize) -> &'a [f32], kc: usize, mc: usize, out: &mut [f32]) {
    let full = mc / MR;
    for p in 0..kc {
        let row = src(p);
        for t in 0..full {
            let dst: &mut [f32; MR] = (&mut out[(t * kc + p) * MR..(t * kc + p + 1) * MR]).try_into().expect("panel");
            *dst = row[t * MR..(t + 1) * MR].try_into().expect("row");
        }
        if full * MR < mc {
            let dst = &mut out[(full * kc + p) * MR..(full * kc + p + 1) * MR];
            dst[..mc - full * MR].copy_from_slice(&row[full * MR..]);
            dst[mc - full * MR..].fill(0.0);
        }
    }
}

/// [`pack_a_transposed`] for any panel height.
fn pack_a_transposed_any<'a>(src: impl Fn(usize) -> &'a [f32], kc: usize, mc: usize, mr: usize, out: &mut [f32]) {
    for p in 0..kc {
        let row = src(p);
        for t in 0..mc.div_ceil(mr) {
            let dst = &mut out[(t * kc + p) * mr..(t * kc + p + 1) * mr];
            let seg = &row[t * mr..(t * mr + mr).min(mc)];
            dst[..seg.len()].copy_from_slice(seg);
            dst[seg.len()..].fill(0.0);
        }
    }
}

/// A block of `op(B)`: reduction rows `p0..p0 + kc`, columns `j0..j0 + nc`, in panels `nr` wide.
#[derive(Clone, Copy)]
pub(crate) struct BPanels {
    /// First row and number of rows.
    pub(crate) rows: (usize, usize),
    /// First column and number of columns.
    pub(crate) cols: (usize, usize),
    /// Columns per panel.
    pub(crate) nr: usize,
}

/// Packs panel `t` of the block `blk` of `op(B)` (`dims`), times `alpha`, into `panel`; the panels are
/// independent, so a block may be packed one panel per task.
pub(crate) fn pack_b_panel(b: Operand<'_, f32>, dims: Dims, alpha: f32, blk: BPanels, t: usize, panel: &mut [f32]) {
    let BPanels { rows: (p0, kc), cols: (j0, nc), nr } = blk;
    let panel = &mut panel[..kc * nr];
    let c0 = j0 + t * nr;
    let valid = nr.min(nc - t * nr);
    if b.transposed {
        // Stored as [n, k]: column j of op(B) is a contiguous row of the store.
        let k = dims.rows;
        for j in 0..valid {
            let src = &b.data[(c0 + j) * k + p0..(c0 + j) * k + p0 + kc];
            for (p, &v) in src.iter().enumerate() {
                panel[p * nr + j] = alpha * v;
            }
        }
        if valid < nr {
            for p in 0..kc {
                panel[p * nr + valid..(p + 1) * nr].fill(0.0);
            }
        }
    } else {
        let n = dims.cols;
        for p in 0..kc {
            let src = &b.data[(p0 + p) * n + c0..(p0 + p) * n + c0 + valid];
            let dst = &mut panel[p * nr..(p + 1) * nr];
            for (d, &v) in dst.iter_mut().zip(src) {
                *d = alpha * v;
            }
            dst[valid..].fill(0.0);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// op(X)[i, j] read straight from the store.
    fn at(x: &[f32], transposed: bool, d: Dims, i: usize, j: usize) -> f32 {
        if transposed {
            x[j * d.rows + i]
        } else {
            x[i * d.cols + j]
        }
    }

    #[test]
    fn panels_hold_the_block_in_order_and_zeros_past_it() {
        let d = Dims { rows: 13, cols: 11 };
        let x: Vec<f32> = (0..d.rows * d.cols).map(|v| v as f32 + 1.0).collect();
        for transposed in [false, true] {
            let op = Operand { data: &x, transposed };
            let (i0, mc, p0, kc, mr) = (2usize, 9usize, 3, 7, 4);
            let mut out = vec![f32::NAN; mc.div_ceil(mr) * kc * mr];
            pack_a(op, d, (i0, mc), (p0, kc), mr, &mut out);
            for t in 0..mc.div_ceil(mr) {
                for p in 0..kc {
                    for r in 0..mr {
                        let want = if t * mr + r < mc { at(&x, transposed, d, i0 + t * mr + r, p0 + p) } else { 0.0 };
                        assert_eq!(out[(t * kc + p) * mr + r], want, "A t={t} p={p} r={r} transposed={transposed}");
                    }
                }
            }
            // B: op(B) is rows x cols = k x n.
            let (p0, kc, j0, nc, nr) = (1, 10, 2, 7usize, 4usize);
            for t in 0..nc.div_ceil(nr) {
                let mut panel = vec![f32::NAN; kc * nr];
                pack_b_panel(op, d, 0.5, BPanels { rows: (p0, kc), cols: (j0, nc), nr }, t, &mut panel);
                for p in 0..kc {
                    for j in 0..nr {
                        let col = t * nr + j;
                        let want = if col < nc { 0.5 * at(&x, transposed, d, p0 + p, j0 + col) } else { 0.0 };
                        assert_eq!(panel[p * nr + j], want, "B t={t} p={p} j={j} transposed={transposed}");
                    }
                }
            }
        }
    }
}
