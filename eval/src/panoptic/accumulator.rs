//! The official panoptic accumulator (`PanopticEval` of `eval_np.py` as `evaluate_panoptic.py` drives it).
//!
//! Per scan: a segment is one whole 32-bit label value (raw id and instance together), points whose
//! ground truth is ignored (training id 0) are dropped from both sides, and in every class 1..=19,
//! things and stuff alike, a gt and a pred segment match when their IoU is > 0.5; unmatched segments
//! count as FN / FP only with at least `min_points` points. TP, FP, FN, the TP IoU sums and the
//! semantic confusion matrix are summed over scans; nothing is normalised per scan.
//!
//! Implementation: one pass over the points builds the histogram of (gt label, pred label) pairs
//! (consecutive equal pairs are counted as one run, so the hash map is touched rarely); every
//! segment area, intersection and confusion count follows from that histogram.

use super::numpy_sum::np_sum;
use super::scores::Scores;
use kitti::{raw_lut, NUM_TRAIN_IDS};
use rustc_hash::FxHashMap;

/// The per-scan (gt label << 32 | pred label) histogram: point counts per pair.
type PairCounter = FxHashMap<u64, u32>;

/// The benchmark's minimum size of an unmatched segment that counts as FN or FP (`--min_inst_points`).
pub const DEFAULT_MIN_POINTS: u32 = 50;

/// Accumulated counts of the official panoptic metric over any number of scans.
#[derive(Clone, Debug, PartialEq)]
pub struct PanopticEval {
    min_points: u32,
    /// True positives per training id.
    pub(crate) tp: [u64; NUM_TRAIN_IDS],
    /// False positives per training id.
    pub(crate) fp: [u64; NUM_TRAIN_IDS],
    /// False negatives per training id.
    pub(crate) fn_: [u64; NUM_TRAIN_IDS],
    /// Sum of the IoUs of the true positives per training id.
    pub(crate) iou_sum: [f64; NUM_TRAIN_IDS],
    /// Point confusion matrix, `conf[pred][gt]`, over all points (ignored ones included).
    pub(crate) conf: [[u64; NUM_TRAIN_IDS]; NUM_TRAIN_IDS],
    scans: u64,
    points: u64,
    unknown_gt: u64,
    unknown_pred: u64,
}

#[derive(Clone, Copy, Default)]
struct Segment {
    area: u32,
    matched: bool,
}

impl PanopticEval {
    /// An empty accumulator; `min_points` is the official `--min_inst_points` (the benchmark uses 50).
    pub fn new(min_points: u32) -> Self {
        PanopticEval {
            min_points,
            tp: [0; NUM_TRAIN_IDS],
            fp: [0; NUM_TRAIN_IDS],
            fn_: [0; NUM_TRAIN_IDS],
            iou_sum: [0.0; NUM_TRAIN_IDS],
            conf: [[0; NUM_TRAIN_IDS]; NUM_TRAIN_IDS],
            scans: 0,
            points: 0,
            unknown_gt: 0,
            unknown_pred: 0,
        }
    }

    /// Scans added so far.
    pub fn scans(&self) -> u64 {
        self.scans
    }

    /// Points added so far (ignored ones included).
    pub(crate) fn points(&self) -> u64 {
        self.points
    }

    /// Ground-truth points whose raw id is outside the label table (scored as ignored).
    pub fn unknown_gt_points(&self) -> u64 {
        self.unknown_gt
    }

    /// Predicted points whose raw id is outside the label table (scored as unlabeled).
    pub fn unknown_pred_points(&self) -> u64 {
        self.unknown_pred
    }

    /// The point confusion matrix, `[pred training id][gt training id]`.
    pub fn confusion(&self) -> &[[u64; NUM_TRAIN_IDS]; NUM_TRAIN_IDS] {
        &self.conf
    }

    /// Adds one scan: `gt` and `pred` are whole 32-bit labels (raw id low 16 bits, instance high 16),
    /// one per point, in the same order. Errors when their lengths differ.
    pub fn add_scan(&mut self, gt: &[u32], pred: &[u32]) -> crate::Result<()> {
        if gt.len() != pred.len() {
            return Err(crate::EvalError::invalid(
                "panoptic scan",
                format!("ground truth has {} labels but the prediction has {}", gt.len(), pred.len()),
            ));
        }
        let pairs = pair_histogram(gt, pred);
        self.add_pairs(&pairs);
        self.points += gt.len() as u64;
        self.scans += 1;
        Ok(())
    }

    fn add_pairs(&mut self, pairs: &PairCounter) {
        let lut = raw_lut();
        let mut gt_seg: FxHashMap<u32, Segment> = FxHashMap::with_capacity_and_hasher(256, Default::default());
        let mut pred_seg: FxHashMap<u32, Segment> = FxHashMap::with_capacity_and_hasher(256, Default::default());
        // (gt label, pred label, shared points) of pairs in the same class: the IoU candidates.
        let mut candidates: Vec<(u32, u32, u32)> = Vec::new();
        for (&key, &n) in pairs {
            let (g, p) = ((key >> 32) as u32, key as u32);
            let (gs, ps) = (lut.train_of_label(g), lut.train_of_label(p));
            self.conf[ps as usize][gs as usize] += n as u64;
            self.unknown_gt += if lut.is_unknown(g) { n as u64 } else { 0 };
            self.unknown_pred += if lut.is_unknown(p) { n as u64 } else { 0 };
            if gs == 0 {
                continue; // gt ignored: dropped from both sides of the panoptic part
            }
            gt_seg.entry(g).or_default().area += n;
            if ps != 0 {
                pred_seg.entry(p).or_default().area += n;
                if ps == gs {
                    candidates.push((g, p, n));
                }
            }
        }
        // The official code visits pairs sorted by (gt id, pred id); keep that order for the IoU sums.
        candidates.sort_unstable();
        let mut tp_ious: Vec<(u8, f64)> = Vec::new();
        for &(g, p, n) in &candidates {
            let ga = gt_seg[&g].area as u64;
            let pa = pred_seg[&p].area as u64;
            let iou = n as f64 / (ga + pa - n as u64) as f64;
            if iou > 0.5 {
                tp_ious.push((lut.train_of_label(g), iou));
                gt_seg.get_mut(&g).expect("segment seen above").matched = true;
                pred_seg.get_mut(&p).expect("segment seen above").matched = true;
            }
        }
        // Per class, the scan's TP IoUs are summed (in numpy's order) and then added to the total.
        tp_ious.sort_by_key(|&(c, _)| c); // stable: keeps the pair order within a class
        for chunk in tp_ious.chunk_by(|a, b| a.0 == b.0) {
            let c = chunk[0].0 as usize;
            let ious: Vec<f64> = chunk.iter().map(|&(_, v)| v).collect();
            self.tp[c] += ious.len() as u64;
            self.iou_sum[c] += np_sum(&ious);
        }
        for (&g, s) in &gt_seg {
            if !s.matched && s.area >= self.min_points {
                self.fn_[lut.train_of_label(g) as usize] += 1;
            }
        }
        for (&p, s) in &pred_seg {
            if !s.matched && s.area >= self.min_points {
                self.fp[lut.train_of_label(p) as usize] += 1;
            }
        }
    }

    /// Adds another accumulator's counts (its scans come after ours). Integer counts are exact; the IoU
    /// sums are floats, so merge in a fixed order (e.g. sorted scan order) for bit-identical results.
    /// Errors when the two were made with different `min_points`.
    pub fn merge(&mut self, other: &PanopticEval) -> crate::Result<()> {
        if other.min_points != self.min_points {
            return Err(crate::EvalError::invalid(
                "panoptic merge",
                format!(
                    "cannot merge panoptic accumulators with min_points {} and {}",
                    self.min_points, other.min_points
                ),
            ));
        }
        for c in 0..NUM_TRAIN_IDS {
            self.tp[c] += other.tp[c];
            self.fp[c] += other.fp[c];
            self.fn_[c] += other.fn_[c];
            self.iou_sum[c] += other.iou_sum[c];
            for r in 0..NUM_TRAIN_IDS {
                self.conf[r][c] += other.conf[r][c];
            }
        }
        self.scans += other.scans;
        self.points += other.points;
        self.unknown_gt += other.unknown_gt;
        self.unknown_pred += other.unknown_pred;
        Ok(())
    }

    /// The official scores of everything added so far.
    pub fn summary(&self) -> Scores {
        Scores::from_eval(self)
    }
}

/// Histogram of (gt label << 32 | pred label) over the points, counting runs of equal pairs at once.
///
/// Run boundaries are found 64 points at a time as a bit mask (a loop the compiler vectorises, where a
/// branch per point would be mispredicted at almost every boundary); only each run touches the table.
fn pair_histogram(gt: &[u32], pred: &[u32]) -> PairCounter {
    let mut pairs = PairCounter::with_capacity_and_hasher(1024, Default::default());
    let n = gt.len().min(pred.len());
    if n == 0 {
        return pairs;
    }
    let key_at = |i: usize| ((gt[i] as u64) << 32) | pred[i] as u64;
    let mut run_start = 0usize;
    let mut i0 = 1usize;
    while i0 < n {
        let len = (n - i0).min(64);
        let mask = if len == 64 {
            boundary_mask_64(
                gt[i0..i0 + 64].try_into().expect("64 labels"),
                gt[i0 - 1..i0 + 63].try_into().expect("64 labels"),
                pred[i0..i0 + 64].try_into().expect("64 labels"),
                pred[i0 - 1..i0 + 63].try_into().expect("64 labels"),
            )
        } else {
            let mut m = 0u64;
            for j in 0..len {
                let i = i0 + j;
                m |= ((((gt[i] ^ gt[i - 1]) | (pred[i] ^ pred[i - 1])) != 0) as u64) << j;
            }
            m
        };
        let mut m = mask;
        while m != 0 {
            let s = i0 + m.trailing_zeros() as usize;
            *pairs.entry(key_at(run_start)).or_default() += (s - run_start) as u32;
            run_start = s;
            m &= m - 1;
        }
        i0 += len;
    }
    *pairs.entry(key_at(run_start)).or_default() += (n - run_start) as u32;
    pairs
}

/// Bit j is set when point j differs from point j - 1 (`*_prev` are the same slices shifted by one).
#[inline]
fn boundary_mask_64(g: &[u32; 64], g_prev: &[u32; 64], p: &[u32; 64], p_prev: &[u32; 64]) -> u64 {
    #[cfg(target_arch = "x86_64")]
    {
        boundary_mask_64_sse2(g, g_prev, p, p_prev)
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        boundary_mask_64_portable(g, g_prev, p, p_prev)
    }
}

/// The plain version of [`boundary_mask_64`] (the compiler does not turn it into a movemask).
#[cfg_attr(target_arch = "x86_64", allow(dead_code))]
fn boundary_mask_64_portable(g: &[u32; 64], g_prev: &[u32; 64], p: &[u32; 64], p_prev: &[u32; 64]) -> u64 {
    let mut m = 0u64;
    for j in 0..64 {
        m |= ((((g[j] ^ g_prev[j]) | (p[j] ^ p_prev[j])) != 0) as u64) << j;
    }
    m
}

/// [`boundary_mask_64`] with SSE2 (part of every x86_64 CPU): 4 points per compare and movemask.
#[cfg(target_arch = "x86_64")]
fn boundary_mask_64_sse2(g: &[u32; 64], g_prev: &[u32; 64], p: &[u32; 64], p_prev: &[u32; 64]) -> u64 {
    use std::arch::x86_64::*;
    let mut m = 0u64;
    // SAFETY: SSE2 is in the x86_64 baseline, and every unaligned 16-byte load reads elements
    // 4q..4q+4 of a 64-element array, q < 16.
    unsafe {
        let zero = _mm_setzero_si128();
        for q in 0..16 {
            let o = 4 * q;
            let load = |a: &[u32; 64]| _mm_loadu_si128(a.as_ptr().add(o) as *const __m128i);
            let diff = _mm_or_si128(_mm_xor_si128(load(g), load(g_prev)), _mm_xor_si128(load(p), load(p_prev)));
            let same = _mm_movemask_ps(_mm_castsi128_ps(_mm_cmpeq_epi32(diff, zero))) as u64;
            m |= (!same & 0xF) << o;
        }
    }
    m
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::collections::HashMap;

    #[test]
    fn pair_histogram_counts_every_pair() {
        let mut s = 3u64;
        let mut rnd = |k: u64| {
            s = s.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            (s >> 33) % k
        };
        for n in [0usize, 1, 2, 63, 64, 65, 129, 1000] {
            let gt: Vec<u32> = (0..n).map(|_| if rnd(3) == 0 { rnd(5) as u32 } else { 7 }).collect();
            let pred: Vec<u32> = (0..n).map(|_| if rnd(4) == 0 { u32::MAX - rnd(2) as u32 } else { 7 }).collect();
            let mut want: HashMap<u64, u32> = HashMap::new();
            for (&g, &p) in gt.iter().zip(&pred) {
                *want.entry(((g as u64) << 32) | p as u64).or_default() += 1;
            }
            let got: HashMap<u64, u32> = pair_histogram(&gt, &pred).into_iter().collect();
            assert_eq!(got, want, "n = {n}");
            if n >= 65 {
                let a: &[u32; 64] = gt[1..65].try_into().unwrap();
                let b: &[u32; 64] = gt[..64].try_into().unwrap();
                let c: &[u32; 64] = pred[1..65].try_into().unwrap();
                let d: &[u32; 64] = pred[..64].try_into().unwrap();
                assert_eq!(boundary_mask_64(a, b, c, d), boundary_mask_64_portable(a, b, c, d));
            }
        }
    }
}
