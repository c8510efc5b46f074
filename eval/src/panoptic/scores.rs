//! The official final scores from accumulated counts: per-class PQ/SQ/RQ/IoU, class means, PQ-dagger, mIoU.

use super::accumulator::PanopticEval;
use super::numpy_sum::np_mean;
use kitti::{is_thing, CLASS_NAMES, NUM_CLASSES, NUM_TRAIN_IDS};
use serde_json::{json, Map, Value};

/// The official floor of every denominator.
pub(crate) const EPS: f64 = 1e-15;

/// The order of the thing classes in `evaluate_panoptic.py` (training ids), used for its means.
pub const THINGS_ORDER: [u8; 8] = [1, 4, 2, 3, 5, 6, 7, 8];
/// The order of the stuff classes in `evaluate_panoptic.py` (training ids), used for its means.
pub(crate) const STUFF_ORDER: [u8; 11] = [9, 11, 10, 12, 13, 15, 16, 17, 14, 18, 19];

/// Scores of one evaluated class.
#[derive(Clone, Debug, PartialEq)]
pub struct ClassScores {
    /// Training id 1..=19.
    pub(crate) train_id: u8,
    /// Name as in the label table.
    pub name: &'static str,
    /// Thing (true) or stuff.
    pub(crate) thing: bool,
    /// Panoptic quality, SQ * RQ.
    pub pq: f64,
    /// Segmentation quality: mean IoU of the matched segments.
    pub sq: f64,
    /// Recognition quality: TP / (TP + FP/2 + FN/2).
    pub rq: f64,
    /// Point IoU from the confusion matrix (ignored gt columns zeroed).
    pub iou: f64,
    /// Matched segment pairs.
    pub tp: u64,
    /// Unmatched predicted segments with at least `min_points` points.
    pub fp: u64,
    /// Unmatched gt segments with at least `min_points` points.
    pub fn_: u64,
    /// Ground-truth points of the class (0 when it is absent from the scored scans).
    pub gt_points: u64,
}

/// The official summary: every field is a fraction in [0, 1].
#[derive(Clone, Debug, PartialEq)]
pub struct Scores {
    /// Mean PQ over the 19 classes.
    pub pq: f64,
    /// Mean SQ over the 19 classes.
    pub sq: f64,
    /// Mean RQ over the 19 classes.
    pub rq: f64,
    /// Mean of PQ for things and point IoU for stuff.
    pub pq_dagger: f64,
    /// Mean PQ over the 8 things.
    pub pq_th: f64,
    /// Mean SQ over the 8 things.
    pub(crate) sq_th: f64,
    /// Mean RQ over the 8 things.
    pub rq_th: f64,
    /// Mean PQ over the 11 stuff classes.
    pub pq_st: f64,
    /// Mean SQ over the 11 stuff classes.
    pub(crate) sq_st: f64,
    /// Mean RQ over the 11 stuff classes.
    pub(crate) rq_st: f64,
    /// Mean point IoU over the 19 classes.
    pub miou: f64,
    /// Mean point IoU over the classes present in the ground truth (a few scans of one street hold only
    /// some of the 19; not part of the official summary).
    pub miou_present: f64,
    /// Per class, in training-id order 1..=19.
    pub per_class: Vec<ClassScores>,
    /// Scans scored.
    pub scans: u64,
    /// Points scored.
    pub(crate) points: u64,
}

impl Scores {
    /// Computes the scores of an accumulator exactly as `getPQ`, `getSemIoU` and the driver do.
    pub(crate) fn from_eval(e: &PanopticEval) -> Scores {
        // Point IoU: zero the ignored gt column (0), then tp = diagonal, fp = row - tp, fn = column - tp.
        let conf: Vec<[f64; NUM_TRAIN_IDS]> = e
            .conf
            .iter()
            .map(|row| {
                let mut r = [0.0; NUM_TRAIN_IDS];
                for (gt, &v) in row.iter().enumerate().skip(1) {
                    r[gt] = v as f64;
                }
                r
            })
            .collect();
        let mut per_class = Vec::with_capacity(NUM_CLASSES);
        for c in 1..NUM_TRAIN_IDS {
            let tp_px = conf[c][c];
            let row: f64 = conf[c].iter().sum();
            let col: f64 = conf.iter().map(|r| r[c]).sum();
            let (fp_px, fn_px) = (row - tp_px, col - tp_px);
            let iou = tp_px / (tp_px + fp_px + fn_px).max(EPS);
            let (tp, fp, fn_) = (e.tp[c] as f64, e.fp[c] as f64, e.fn_[c] as f64);
            let sq = e.iou_sum[c] / tp.max(EPS);
            let rq = tp / (tp + 0.5 * fp + 0.5 * fn_).max(EPS);
            per_class.push(ClassScores {
                train_id: c as u8,
                name: CLASS_NAMES[c],
                thing: is_thing(c as u8),
                pq: sq * rq,
                sq,
                rq,
                iou,
                tp: e.tp[c],
                fp: e.fp[c],
                fn_: e.fn_[c],
                gt_points: col as u64,
            });
        }
        let get = |ids: &[u8], f: fn(&ClassScores) -> f64| -> Vec<f64> {
            ids.iter().map(|&c| f(&per_class[c as usize - 1])).collect()
        };
        let all: Vec<u8> = THINGS_ORDER.iter().chain(&STUFF_ORDER).copied().collect();
        let mean = |ids: &[u8], f: fn(&ClassScores) -> f64| np_mean(&get(ids, f));
        let mut dagger = get(&THINGS_ORDER, |s| s.pq);
        dagger.extend(get(&STUFF_ORDER, |s| s.iou));
        // mIoU is `getSemIoU`'s mean, over the include list in training-id order.
        let ious: Vec<f64> = per_class.iter().map(|s| s.iou).collect();
        let present: Vec<f64> = per_class.iter().filter(|s| s.gt_points > 0).map(|s| s.iou).collect();
        Scores {
            pq: mean(&all, |s| s.pq),
            sq: mean(&all, |s| s.sq),
            rq: mean(&all, |s| s.rq),
            pq_dagger: np_mean(&dagger),
            pq_th: mean(&THINGS_ORDER, |s| s.pq),
            sq_th: mean(&THINGS_ORDER, |s| s.sq),
            rq_th: mean(&THINGS_ORDER, |s| s.rq),
            pq_st: mean(&STUFF_ORDER, |s| s.pq),
            sq_st: mean(&STUFF_ORDER, |s| s.sq),
            rq_st: mean(&STUFF_ORDER, |s| s.rq),
            miou: np_mean(&ious),
            miou_present: np_mean(&present),
            per_class,
            scans: e.scans(),
            points: e.points(),
        }
    }

    /// Scores of one class by training id 1..=19.
    pub fn class(&self, train_id: u8) -> Option<&ClassScores> {
        self.per_class.iter().find(|s| s.train_id == train_id)
    }

    /// The `--json` object: exactly `pq, sq, rq, pq_dagger, pq_th, sq_th, rq_th, pq_st, sq_st, rq_st,
    /// miou` and `per_class: {name: {pq, sq, rq, iou}}`, all fractions.
    pub fn to_json(&self) -> Value {
        let mut per_class = Map::new();
        for s in &self.per_class {
            per_class.insert(s.name.to_string(), json!({"pq": s.pq, "sq": s.sq, "rq": s.rq, "iou": s.iou, "tp": s.tp, "fp": s.fp, "fn": s.fn_, "gt_points": s.gt_points}));
        }
        json!({
            "pq": self.pq, "sq": self.sq, "rq": self.rq, "pq_dagger": self.pq_dagger,
            "pq_th": self.pq_th, "sq_th": self.sq_th, "rq_th": self.rq_th,
            "pq_st": self.pq_st, "sq_st": self.sq_st, "rq_st": self.rq_st,
            "miou": self.miou, "miou_present": self.miou_present, "per_class": per_class,
        })
    }

    /// The summary and a per-class table (percent), things and stuff marked, as `panoster eval` prints.
    pub fn report(&self) -> String {
        let p = |v: f64| format!("{:6.2}", 100.0 * v);
        let mut out = format!(
            "{} scans, {} points\n\n         PQ     SQ     RQ    PQ-dagger  mIoU\nall   {} {} {}   {}    {}\nthings{} {} {}\nstuff {} {} {}\n\n",
            self.scans, self.points,
            p(self.pq), p(self.sq), p(self.rq), p(self.pq_dagger), p(self.miou),
            p(self.pq_th), p(self.sq_th), p(self.rq_th),
            p(self.pq_st), p(self.sq_st), p(self.rq_st),
        );
        out.push_str(&format!(
            "{:<15} {:<5} {:>6} {:>6} {:>6} {:>6} {:>8} {:>8} {:>8}\n",
            "class", "kind", "PQ", "SQ", "RQ", "IoU", "TP", "FP", "FN"
        ));
        for s in &self.per_class {
            out.push_str(&format!(
                "{:<15} {:<5} {} {} {} {} {:>8} {:>8} {:>8}\n",
                s.name,
                if s.thing { "thing" } else { "stuff" },
                p(s.pq),
                p(s.sq),
                p(s.rq),
                p(s.iou),
                s.tp,
                s.fp,
                s.fn_
            ));
        }
        let n_present = self.per_class.iter().filter(|s| s.gt_points > 0).count();
        out.push_str("(values in percent; means are over all 19 classes, absent classes count 0)\n");
        out.push_str(&format!(
            "mIoU over the {n_present} classes present in the ground truth: {}\n",
            p(self.miou_present)
        ));
        out
    }
}
