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

use super::fast_hash::IntMap;
use super::numpy_sum::np_sum;
use super::scores::Scores;
use crate::kitti::{raw_lut, NUM_TRAIN_IDS};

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

    /// The minimum unmatched-segment size in force.
    pub fn min_points(&self) -> u32 {
        self.min_points
    }

    /// Scans added so far.
    pub fn scans(&self) -> u64 {
        self.scans
    }

    /// Points added so far (ignored ones included).
    pub fn points(&self) -> u64 {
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
    pub fn add_scan(&mut self, gt: &[u32], pred: &[u32]) -> Result<(), String> {
        if gt.len() != pred.len() {
            return Err(format!(
                "ground truth has {} labels but the prediction has {}",
                gt.len(),
                pred.len()
            ));
        }
        let pairs = pair_histogram(gt, pred);
        self.add_pairs(&pairs);
        self.points += gt.len() as u64;
        self.scans += 1;
        Ok(())
    }

    fn add_pairs(&mut self, pairs: &IntMap<u64, u32>) {
        let lut = raw_lut();
        let mut gt_seg: IntMap<u32, Segment> = IntMap::default();
        let mut pred_seg: IntMap<u32, Segment> = IntMap::default();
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
    pub fn merge(&mut self, other: &PanopticEval) -> Result<(), String> {
        if other.min_points != self.min_points {
            return Err(format!(
                "cannot merge panoptic accumulators with min_points {} and {}",
                self.min_points, other.min_points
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
fn pair_histogram(gt: &[u32], pred: &[u32]) -> IntMap<u64, u32> {
    let mut pairs: IntMap<u64, u32> = IntMap::default();
    let mut iter = gt.iter().zip(pred);
    let Some((&g0, &p0)) = iter.next() else {
        return pairs;
    };
    let mut run_key = ((g0 as u64) << 32) | p0 as u64;
    let mut run_len = 1u32;
    for (&g, &p) in iter {
        let key = ((g as u64) << 32) | p as u64;
        if key == run_key {
            run_len += 1;
        } else {
            *pairs.entry(run_key).or_insert(0) += run_len;
            run_key = key;
            run_len = 1;
        }
    }
    *pairs.entry(run_key).or_insert(0) += run_len;
    pairs
}
