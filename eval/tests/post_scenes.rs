//! The post-processing steps on constructed scenes: two cars predicted as one are split, one car
//! predicted in two pieces is merged, a bicyclist on a motorbike becomes a motorcyclist.

use eval::post::{apply, PostConfig};
use std::collections::BTreeSet;

const CAR: u8 = 1;
const BICYCLE: u8 = 2;
const MOTORCYCLE: u8 = 3;
const BICYCLIST: u8 = 7;
const MOTORCYCLIST: u8 = 8;
const ROAD: u8 = 9;

/// Points on the sides and top of a box of size `l x w x h` (metres) standing on z = `z0`, centred at
/// (cx, cy), rotated by `heading` radians, sampled every 0.1 m.
fn box_points(c: [f32; 2], size: [f32; 3], z0: f32, heading: f32) -> Vec<[f32; 3]> {
    let [l, w, h] = size;
    let step = 0.1;
    let steps = |len: f32| (len / step).round() as usize;
    let mut local = Vec::new();
    for i in 0..=steps(l) {
        for k in 0..=steps(h) {
            let (x, z) = (i as f32 * step - l / 2.0, k as f32 * step);
            local.push([x, -w / 2.0, z]);
            local.push([x, w / 2.0, z]);
        }
        for j in 1..steps(w) {
            local.push([i as f32 * step - l / 2.0, j as f32 * step - w / 2.0, h]);
        }
    }
    for j in 1..steps(w) {
        for k in 0..steps(h) {
            let (y, z) = (j as f32 * step - w / 2.0, k as f32 * step);
            local.push([-l / 2.0, y, z]);
            local.push([l / 2.0, y, z]);
        }
    }
    let (s, co) = heading.sin_cos();
    local.into_iter().map(|[x, y, z]| [c[0] + co * x - s * y, c[1] + s * x + co * y, z0 + z]).collect()
}

/// A scene under construction: points with their predicted class and instance.
#[derive(Default)]
struct Scene {
    points: Vec<[f32; 3]>,
    sem: Vec<u8>,
    inst: Vec<u32>,
}

impl Scene {
    /// Adds points, returning their index range.
    fn add(&mut self, pts: Vec<[f32; 3]>, sem: u8, inst: u32) -> std::ops::Range<usize> {
        let start = self.points.len();
        self.sem.extend(std::iter::repeat_n(sem, pts.len()));
        self.inst.extend(std::iter::repeat_n(inst, pts.len()));
        self.points.extend(pts);
        start..self.points.len()
    }

    fn road(&mut self) {
        let pts: Vec<[f32; 3]> =
            (0..2000).map(|i| [(i % 50) as f32 * 0.8, (i / 50) as f32 * 0.5 - 10.0, -0.05]).collect();
        self.add(pts, ROAD, 0);
    }

    fn ids(&self, r: std::ops::Range<usize>) -> BTreeSet<u32> {
        self.inst[r].iter().copied().collect()
    }

    fn run(&mut self, cfg: &PostConfig) -> eval::post::PostStats {
        apply(cfg, &self.points, &mut self.sem, &mut self.inst).unwrap()
    }
}

const CAR_SIZE: [f32; 3] = [4.2, 1.8, 1.5];

#[test]
fn two_cars_predicted_as_one_are_split() {
    for (second, heading) in [([15.2f32, 0.0f32], 0.0f32), ([10.0, 2.6], 0.0), ([10.0, 2.6], 0.7)] {
        let mut s = Scene::default();
        s.road();
        // Two cars 1.0 m apart end to end, or 0.8 m apart side by side (also rotated), one predicted id.
        let rot = |p: [f32; 2]| {
            let (sn, c) = heading.sin_cos();
            [c * p[0] - sn * p[1], sn * p[0] + c * p[1]]
        };
        let a = s.add(box_points(rot([10.0, 0.0]), CAR_SIZE, 0.0, heading), CAR, 5);
        let b = s.add(box_points(rot(second), CAR_SIZE, 0.0, heading), CAR, 5);
        let lone = s.add(box_points([30.0, -6.0], CAR_SIZE, 0.0, 1.0), CAR, 6);
        let stats = s.run(&PostConfig::default());
        assert_eq!(stats.instances_split_off, 1, "second car at {second:?}, heading {heading}");
        let (ia, ib) = (s.ids(a), s.ids(b));
        assert_eq!(ia.len(), 1, "car A is one instance");
        assert_eq!(ib.len(), 1, "car B is one instance");
        assert_ne!(ia, ib);
        assert!(ia.contains(&5) || ib.contains(&5), "the larger piece keeps the id");
        assert_eq!(s.ids(lone), BTreeSet::from([6]), "a car of normal size is left whole");
        assert_eq!(stats.instances_merged, 0, "the merger must not undo the split");
    }
    // Switched off, nothing changes.
    let mut s = Scene::default();
    let a = s.add(box_points([10.0, 0.0], CAR_SIZE, 0.0, 0.0), CAR, 5);
    let b = s.add(box_points([15.2, 0.0], CAR_SIZE, 0.0, 0.0), CAR, 5);
    let mut cfg = PostConfig::default();
    cfg.splitter.enabled = false;
    s.run(&cfg);
    assert_eq!(s.ids(a.start..b.end), BTreeSet::from([5]));
}

#[test]
fn one_car_in_two_pieces_is_merged() {
    let mut s = Scene::default();
    s.road();
    let car = box_points([10.0, 5.0], CAR_SIZE, 0.0, 0.3);
    let (front, back): (Vec<[f32; 3]>, Vec<[f32; 3]>) = car.into_iter().partition(|p| p[0] >= 10.0);
    let f = s.add(front, CAR, 3);
    let b = s.add(back, CAR, 4);
    let other = s.add(box_points([20.0, 5.0], CAR_SIZE, 0.0, 0.3), CAR, 7);
    // Two cars side by side 0.6 m apart: centres 2.4 m apart (< 3 m), but together too wide for one car.
    let l = s.add(box_points([10.0, -8.0], CAR_SIZE, 0.0, 0.0), CAR, 8);
    let r = s.add(box_points([10.0, -5.6], CAR_SIZE, 0.0, 0.0), CAR, 9);
    let before = s.inst.clone();
    let stats = s.run(&PostConfig::default());
    assert_eq!(stats.instances_merged, 1);
    assert_eq!(s.ids(f.start..b.end), BTreeSet::from([3]), "the pieces take the smaller id");
    assert_eq!(s.ids(other), BTreeSet::from([7]));
    assert_eq!((s.ids(l.clone()), s.ids(r.clone())), (BTreeSet::from([8]), BTreeSet::from([9])));
    // Without the size check the side-by-side pair merges too.
    let mut cfg = PostConfig::default();
    cfg.merger.check_size = false;
    s.inst = before;
    let stats = s.run(&cfg);
    assert_eq!(stats.instances_merged, 2);
    assert_eq!(s.ids(l.start..r.end), BTreeSet::from([8]));
}

#[test]
fn a_bicyclist_on_a_motorbike_is_relabelled() {
    let mut s = Scene::default();
    s.road();
    // A rider (0.6 x 0.5 x 0.8) sitting on a motorcycle (2.0 x 0.8 x 1.0).
    s.add(box_points([15.0, -3.0], [2.0, 0.8, 1.0], 0.0, 0.0), MOTORCYCLE, 2);
    let rider = s.add(box_points([15.0, -3.0], [0.6, 0.5, 0.8], 1.0, 0.0), BICYCLIST, 2);
    // A rider on a bicycle stays a bicyclist; so does one with no vehicle nearby.
    s.add(box_points([30.0, 3.0], [1.8, 0.6, 1.0], 0.0, 0.0), BICYCLE, 4);
    let on_bike = s.add(box_points([30.0, 3.0], [0.6, 0.5, 0.8], 1.0, 0.0), BICYCLIST, 4);
    let alone = s.add(box_points([40.0, -9.0], [0.6, 0.5, 0.8], 1.0, 0.0), BICYCLIST, 5);
    // A motorcyclist already using id 9, and a second rider with id 9 on another motorbike.
    s.add(box_points([22.0, -9.0], [0.6, 0.5, 0.8], 1.0, 0.0), MOTORCYCLIST, 9);
    s.add(box_points([22.0, 9.0], [2.0, 0.8, 1.0], 0.0, 0.0), MOTORCYCLE, 3);
    let rider9 = s.add(box_points([22.0, 9.0], [0.6, 0.5, 0.8], 1.0, 0.0), BICYCLIST, 9);
    let stats = s.run(&PostConfig::default());
    assert_eq!(stats.cyclists_relabelled, 2);
    assert!(s.sem[rider.clone()].iter().all(|&c| c == MOTORCYCLIST));
    assert_eq!(s.ids(rider), BTreeSet::from([2]));
    assert!(s.sem[on_bike].iter().all(|&c| c == BICYCLIST));
    assert!(s.sem[alone].iter().all(|&c| c == BICYCLIST));
    assert!(s.sem[rider9.clone()].iter().all(|&c| c == MOTORCYCLIST));
    let id9 = s.ids(rider9);
    assert_eq!(id9.len(), 1);
    assert!(!id9.contains(&9), "it must not join the other motorcyclist's segment");
}

#[test]
fn bad_input_is_an_error_and_changes_nothing() {
    let pts = vec![[0.0f32, 0.0, 0.0], [1.0, f32::NAN, 0.0]];
    let mut sem = vec![1u8, 1];
    let mut inst = vec![1u32, 1];
    let err = apply(&PostConfig::default(), &pts, &mut sem, &mut inst).unwrap_err().to_string();
    assert!(err.contains("point 1") && err.contains("non-finite"), "{err}");
    let err = apply(&PostConfig::default(), &pts[..1], &mut sem, &mut inst).unwrap_err().to_string();
    assert!(err.contains("1 points but 2"), "{err}");
    let mut sem = vec![20u8, 1];
    let err = apply(&PostConfig::default(), &[[0.0; 3]; 2], &mut sem, &mut inst).unwrap_err().to_string();
    assert!(err.contains("training id 20"), "{err}");
    assert_eq!(inst, vec![1, 1]);
    // Empty scans are fine.
    assert_eq!(apply(&PostConfig::default(), &[], &mut [], &mut []).unwrap(), Default::default());
    let none = PostConfig::none();
    assert!(!none.splitter.enabled && !none.merger.enabled && !none.cyclists.enabled);
}

#[test]
fn splitting_two_merged_cars_raises_their_panoptic_quality() {
    use eval::panoptic::PanopticEval;
    use kitti::{pack_label, TRAIN_TO_RAW};
    let mut s = Scene::default();
    s.road();
    let a = s.add(box_points([10.0, 0.0], CAR_SIZE, 0.0, 0.0), CAR, 5);
    let b = s.add(box_points([15.2, 0.0], CAR_SIZE, 0.0, 0.0), CAR, 5);
    // Ground truth: two cars, instances 1 and 2; the rest road.
    let mut gt: Vec<u32> = vec![pack_label(40, 0); s.points.len()];
    gt[a].fill(pack_label(10, 1));
    gt[b].fill(pack_label(10, 2));
    let write = |s: &Scene| -> Vec<u32> {
        let inst = |i: usize| if s.sem[i] <= 8 { s.inst[i] as u16 } else { 0 };
        (0..s.points.len()).map(|i| pack_label(TRAIN_TO_RAW[s.sem[i] as usize], inst(i))).collect()
    };
    let score = |pred: &[u32]| {
        let mut e = PanopticEval::new(50);
        e.add_scan(&gt, pred).unwrap();
        e.summary().class(CAR).unwrap().pq
    };
    let before = score(&write(&s));
    s.run(&PostConfig::default());
    let after = score(&write(&s));
    // One segment over two equal cars has IoU exactly 0.5 with each: no match at all.
    assert_eq!(before, 0.0);
    assert_eq!(after, 1.0);
}
