//! The official panoptic metric on the design note's worked examples and on every edge case of the official
//! scorer (ignored points, matching, small segments, absent classes).

use eval::panoptic::{PanopticEval, Scores, DEFAULT_MIN_POINTS};
use kitti::pack_label as l;

/// Builds a scan from blocks of (gt label, pred label, count).
fn scan(blocks: &[(u32, u32, usize)]) -> (Vec<u32>, Vec<u32>) {
    let mut gt = Vec::new();
    let mut pred = Vec::new();
    for &(g, p, n) in blocks {
        gt.extend(std::iter::repeat_n(g, n));
        pred.extend(std::iter::repeat_n(p, n));
    }
    (gt, pred)
}

fn score(min_points: u32, blocks: &[(u32, u32, usize)]) -> Scores {
    let (gt, pred) = scan(blocks);
    let mut e = PanopticEval::new(min_points);
    e.add_scan(&gt, &pred).unwrap();
    e.summary()
}

fn close(a: f64, b: f64) -> bool {
    (a - b).abs() <= 1e-12
}

macro_rules! assert_close {
    ($a:expr, $b:expr) => {
        assert!(close($a, $b), "{} = {} but expected {}", stringify!($a), $a, $b)
    };
}

/// (tp, fp, fn, pq, sq, rq) of one class.
fn counts(s: &Scores, c: u8) -> (u64, u64, u64) {
    let k = s.class(c).unwrap();
    (k.tp, k.fp, k.fn_)
}

const CAR: u8 = 1;
const PERSON: u8 = 6;
const ROAD: u8 = 9;
const SIDEWALK: u8 = 11;

fn worked_example() -> Vec<(u32, u32, usize)> {
    vec![
        (l(40, 0), l(40, 0), 170),
        (l(40, 0), l(48, 0), 20),
        (l(40, 0), l(10, 5), 10),
        (l(48, 0), l(48, 0), 100),
        (l(10, 1), l(10, 5), 80),
        (l(10, 1), l(40, 0), 20),
        (l(30, 1), l(30, 2), 30),
        (l(30, 2), l(0, 0), 60),
        (l(0, 0), l(10, 9), 70),
        (l(60, 0), l(40, 0), 40),
    ]
}

#[test]
fn design_note_worked_example() {
    let s = score(50, &worked_example());
    let car = s.class(CAR).unwrap();
    assert_close!(car.sq, 0.7272727272727273);
    assert_close!(car.pq, 0.7272727272727273);
    assert_close!(car.iou, 80.0 / 110.0);
    let person = s.class(PERSON).unwrap();
    assert_close!(person.pq, 0.6666666666666666);
    assert_close!(person.rq, 0.6666666666666666);
    assert_close!(person.iou, 30.0 / 90.0);
    assert_eq!(counts(&s, PERSON), (1, 0, 1)); // the 30-point TP counts although < 50 points
    let road = s.class(ROAD).unwrap();
    assert_close!(road.pq, 0.6538461538461539);
    assert_close!(road.iou, 0.8076923076923077);
    assert_eq!(counts(&s, ROAD), (1, 0, 0)); // the 40-point lane marking is below 50: forgotten
    assert_close!(s.class(SIDEWALK).unwrap().pq, 0.8333333333333334);
    assert_eq!(counts(&s, CAR), (1, 0, 0)); // the car on gt-unlabeled points is no FP
    assert_close!(s.pq, 0.15163783584836218);
    assert_close!(s.sq, 0.169181695497485);
    assert_close!(s.rq, 0.19298245614035087);
    assert_close!(s.pq_dagger, 0.159735001840265);
    assert_close!(s.pq_th, 0.17424242424242425);
    assert_close!(s.pq_st, 0.1351981351981352);
    assert_close!(s.miou, 0.1421911421911422);
    // Sums and means follow numpy's order, so the totals are bit-identical to the official scorer's.
    assert_eq!(s.pq, 0.15163783584836218);
    assert_eq!(s.sq, 0.169181695497485);
    assert_eq!(s.pq_dagger, 0.159735001840265);
    assert_eq!(s.miou, 0.1421911421911422);
}

/// The toy example of `eval_np.py` (He et al.'s figure), with its 4 classes mapped onto SemanticKITTI
/// ones (grass -> terrain, sky -> vegetation, person -> person, dog -> car). Its means are over those 4
/// classes, ours over 19, so we compare the sums.
#[test]
fn eval_np_toy_example() {
    let (grass, sky, person, dog) = (72, 70, 30, 10);
    let blocks = vec![
        (l(0, 0), l(0, 0), 50),
        (l(grass, 0), l(grass, 0), 40),
        (l(grass, 0), l(sky, 0), 10),
        (l(sky, 0), l(sky, 0), 40),
        (l(sky, 0), l(grass, 0), 10),
        (l(dog, 22), l(person, 35), 50),
        (l(person, 33), l(person, 8), 150),
        (l(person, 42), l(person, 8), 50),
        (l(person, 11), l(person, 95), 100),
    ];
    let s = score(1, &blocks);
    let four = 19.0 / 4.0;
    assert_close!(s.pq * four, 0.47916666666666663);
    assert_close!(s.sq * four, 0.5520833333333333);
    assert_close!(s.rq * four, 0.6666666666666666);
    assert_close!(s.miou * four, 0.5476190476190476);
    assert_eq!(counts(&s, PERSON), (2, 1, 1));
}

#[test]
fn perfect_predictions_score_one_on_present_classes() {
    let blocks = vec![
        (l(10, 1), l(10, 1), 300),
        (l(10, 2), l(10, 2), 20),
        (l(30, 1), l(30, 1), 80),
        (l(40, 0), l(40, 0), 1000),
        (l(70, 0), l(70, 0), 500),
        (l(0, 0), l(0, 0), 100),
    ];
    let s = score(50, &blocks);
    for c in 1..=19u8 {
        let k = s.class(c).unwrap();
        let present = [CAR, PERSON, ROAD, 15].contains(&c);
        let want = if present { 1.0 } else { 0.0 };
        assert_eq!((k.pq, k.sq, k.rq, k.iou), (want, want, want, want), "class {c}");
    }
    assert_close!(s.pq, 4.0 / 19.0);
    assert_close!(s.pq_th, 2.0 / 8.0);
    assert_close!(s.pq_st, 2.0 / 11.0);
    assert_close!(s.miou, 4.0 / 19.0);
    // over the 4 classes the ground truth holds, each perfect
    assert_close!(s.miou_present, 1.0);
    assert_eq!(s.class(ROAD).unwrap().gt_points, 1000);
    assert_eq!(s.class(2).unwrap().gt_points, 0);
    assert_eq!(counts(&s, CAR), (2, 0, 0));
}

#[test]
fn split_instance_gives_one_tp_and_one_fp() {
    let s = score(50, &[(l(10, 1), l(10, 1), 120), (l(10, 1), l(10, 2), 80)]);
    assert_eq!(counts(&s, CAR), (1, 1, 0));
    let car = s.class(CAR).unwrap();
    assert_close!(car.sq, 0.6);
    assert_close!(car.rq, 1.0 / 1.5);
    assert_close!(car.iou, 1.0);
}

#[test]
fn merged_instance_gives_one_tp_and_one_fn() {
    let s = score(50, &[(l(10, 1), l(10, 7), 120), (l(10, 2), l(10, 7), 80)]);
    assert_eq!(counts(&s, CAR), (1, 0, 1));
    assert_close!(s.class(CAR).unwrap().sq, 0.6);
}

#[test]
fn stuff_over_two_raw_ids_is_two_segments() {
    // gt road as raw 40 and lane marking 60: the 60 segment is its own segment and, >= 50 points, an FN.
    let s = score(50, &[(l(40, 0), l(40, 0), 300), (l(60, 0), l(40, 0), 100)]);
    assert_eq!(counts(&s, ROAD), (1, 0, 1));
    assert_close!(s.class(ROAD).unwrap().sq, 0.75);
    assert_close!(s.class(ROAD).unwrap().iou, 1.0);
    // A predictor that writes stuff with two instance numbers splits its own segment.
    let s = score(50, &[(l(40, 0), l(40, 0), 200), (l(40, 0), l(40, 3), 100)]);
    assert_eq!(counts(&s, ROAD), (1, 1, 0));
    // moving-car 252 and car 10 with the same instance are two segments of class car.
    let s = score(50, &[(l(10, 1), l(10, 1), 100), (l(252, 1), l(10, 1), 100)]);
    assert_eq!(counts(&s, CAR), (0, 1, 2)); // IoU 100/200 = 0.5 each: not > 0.5
}

#[test]
fn predictions_of_zero_on_labeled_points_are_misses() {
    let s = score(50, &[(l(10, 1), l(0, 0), 100)]);
    assert_eq!(counts(&s, CAR), (0, 0, 1));
    assert_eq!(s.class(CAR).unwrap().iou, 0.0);
    // Not dropped: they are in the gt segment's area, so the IoU of the rest is 60/100.
    let s = score(50, &[(l(10, 1), l(10, 4), 60), (l(10, 1), l(0, 0), 40)]);
    assert_eq!(counts(&s, CAR), (1, 0, 0));
    assert_close!(s.class(CAR).unwrap().sq, 0.6);
    assert_close!(s.class(CAR).unwrap().iou, 0.6);
}

#[test]
fn ignored_gt_under_predicted_things_is_dropped() {
    // A predicted car over 200 gt-unlabeled points is no FP, and its area there does not count.
    let s = score(
        50,
        &[
            (l(10, 1), l(10, 4), 60),
            (l(0, 0), l(10, 4), 200),
            (l(52, 0), l(10, 8), 200), // other-structure is ignored too
        ],
    );
    assert_eq!(counts(&s, CAR), (1, 0, 0));
    assert_eq!(s.class(CAR).unwrap().sq, 1.0);
    assert_eq!(s.class(CAR).unwrap().iou, 1.0);
}

#[test]
fn min_points_boundary_is_inclusive() {
    for (n, counted) in [(49usize, 0u64), (50, 1)] {
        let s = score(50, &[(l(10, 1), l(0, 0), n), (l(0, 0), l(30, 3), 10), (l(40, 0), l(30, 3), n)]);
        assert_eq!(counts(&s, CAR), (0, 0, counted), "unmatched gt of {n} points");
        assert_eq!(counts(&s, PERSON), (0, counted, 0), "unmatched pred of {n} points");
        assert_eq!(counts(&s, ROAD), (0, 0, counted), "unmatched stuff of {n} points");
    }
    // The default is the benchmark's 50, not the class default of 30.
    assert_eq!(DEFAULT_MIN_POINTS, 50);
}

#[test]
fn iou_must_be_strictly_above_one_half() {
    // Exactly 0.5: gt 150 and pred 150 sharing 100 points (union 200): no match, one FN and one FP.
    let s = score(50, &[(l(10, 1), l(10, 2), 100), (l(10, 1), l(0, 0), 50), (l(40, 0), l(10, 2), 50)]);
    assert_eq!(counts(&s, CAR), (0, 1, 1));
    // Just above: 51 of 101 gt points, nothing else predicted: IoU 51/101.
    let s = score(50, &[(l(10, 1), l(10, 2), 51), (l(10, 1), l(0, 0), 50)]);
    assert_eq!(counts(&s, CAR), (1, 0, 0));
    assert_close!(s.class(CAR).unwrap().sq, 51.0 / 101.0);
}

#[test]
fn empty_scans_add_nothing() {
    let mut e = PanopticEval::new(50);
    e.add_scan(&[], &[]).unwrap();
    assert_eq!(e.scans(), 1);
    let s = e.summary();
    assert_eq!((s.pq, s.sq, s.rq, s.pq_dagger, s.miou), (0.0, 0.0, 0.0, 0.0, 0.0));
    let (gt, pred) = scan(&worked_example());
    e.add_scan(&gt, &pred).unwrap();
    let mut f = PanopticEval::new(50);
    f.add_scan(&gt, &pred).unwrap();
    assert_eq!(e.summary().per_class, f.summary().per_class);
}

#[test]
fn counts_are_summed_over_scans_not_averaged() {
    // Scan 1: a perfect car; scan 2: a missed car. Per-scan averaging would give different numbers.
    let mut e = PanopticEval::new(50);
    let (g1, p1) = scan(&[(l(10, 1), l(10, 1), 100)]);
    let (g2, p2) = scan(&[(l(10, 1), l(10, 2), 60), (l(10, 1), l(40, 0), 140)]);
    e.add_scan(&g1, &p1).unwrap();
    e.add_scan(&g2, &p2).unwrap();
    let s = e.summary();
    assert_eq!(counts(&s, CAR), (1, 1, 1)); // the same ids in two scans are two segments
    assert_close!(s.class(CAR).unwrap().rq, 0.5);
    assert_close!(s.class(CAR).unwrap().iou, 160.0 / 300.0);
}

#[test]
fn merge_equals_sequential_adding() {
    let scans: Vec<(Vec<u32>, Vec<u32>)> = vec![
        scan(&worked_example()),
        scan(&[(l(10, 1), l(10, 2), 60), (l(10, 1), l(40, 0), 140)]),
        scan(&[(l(40, 0), l(40, 0), 300), (l(60, 0), l(40, 0), 100)]),
    ];
    let mut seq = PanopticEval::new(50);
    let mut merged = PanopticEval::new(50);
    for (g, p) in &scans {
        seq.add_scan(g, p).unwrap();
        let mut one = PanopticEval::new(50);
        one.add_scan(g, p).unwrap();
        merged.merge(&one).unwrap();
    }
    assert_eq!(seq, merged);
    assert!(merged.merge(&PanopticEval::new(30)).is_err());
}

#[test]
fn bad_input_is_an_error_and_unknown_ids_are_counted() {
    let mut e = PanopticEval::new(50);
    let err = e.add_scan(&[1, 2, 3], &[1, 2]).unwrap_err().to_string();
    assert!(err.contains("3 labels") && err.contains("has 2"), "{err}");
    // Raw 9 (unmapped) and 400 (beyond the official table) in gt are ignored; in pred they are "unlabeled".
    e.add_scan(&[l(9, 0), l(400, 0), l(10, 1)], &[l(10, 1), l(10, 1), l(400, 2)]).unwrap();
    assert_eq!(e.unknown_gt_points(), 2);
    assert_eq!(e.unknown_pred_points(), 1);
    assert_eq!(e.confusion()[0][1], 1);
    assert_eq!(e.confusion()[1][0], 2);
}

#[test]
fn json_has_exactly_the_listed_keys() {
    let v = score(50, &worked_example()).to_json();
    let obj = v.as_object().unwrap();
    let mut keys: Vec<&str> = obj.keys().map(|k| k.as_str()).collect();
    keys.sort_unstable();
    let mut want = vec![
        "pq",
        "sq",
        "rq",
        "pq_dagger",
        "pq_th",
        "sq_th",
        "rq_th",
        "pq_st",
        "sq_st",
        "rq_st",
        "miou",
        "miou_present",
        "per_class",
    ];
    want.sort_unstable();
    assert_eq!(keys, want);
    let per_class = obj["per_class"].as_object().unwrap();
    assert_eq!(per_class.len(), 19);
    for (name, c) in per_class {
        let c = c.as_object().unwrap();
        assert_eq!(c.len(), 8, "{name}");
        for k in ["pq", "sq", "rq", "iou"] {
            let x = c[k].as_f64().unwrap();
            assert!((0.0..=1.0).contains(&x), "{name}.{k} = {x}");
        }
        for k in ["tp", "fp", "fn", "gt_points"] {
            assert!(c[k].is_u64(), "{name}.{k} is a count");
        }
    }
    assert_close!(per_class["car"]["sq"].as_f64().unwrap(), 0.7272727272727273);
    assert_close!(obj["miou"].as_f64().unwrap(), 0.1421911421911422);
    assert!(score(50, &worked_example()).report().contains("traffic-sign"));
}
