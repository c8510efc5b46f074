//! The per-scan targets of the losses, built once per scan from the labels of its (subsampled) points:
//! training ids, ground-truth thing objects, and the cross-entropy weight of every point.

use autograd::{Error, Result};
use std::borrow::Cow;
use std::collections::BTreeMap;
use std::sync::Arc;

/// Semantic classes predicted (training ids 1..=19; id 0 is "unlabeled" and ignored).
pub const NUM_CLASSES: usize = 19;
/// Training ids 1..=8 are things (objects with instances); 9..=19 are stuff.
pub(crate) const NUM_THING_CLASSES: u32 = 8;

/// True for a thing class (training ids 1..=8).
pub fn is_thing(train_id: u32) -> bool {
    (1..=NUM_THING_CLASSES).contains(&train_id)
}

/// Panoster's small-instance rule: cross-entropy weight times `factor` on points of ground-truth
/// objects with fewer than `min_points` points (counted after subsampling, what the network sees).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SmallInstanceRule {
    /// Objects with fewer points than this are small.
    pub min_points: usize,
    /// Weight multiplier of their points.
    pub factor: f64,
}

impl Default for SmallInstanceRule {
    fn default() -> Self {
        SmallInstanceRule { min_points: 100, factor: 3.0 }
    }
}

/// The ground-truth thing objects of one scan: distinct full 32-bit labels among points of thing classes,
/// ordered by label value.
#[derive(Clone, Debug)]
pub struct Objects {
    /// The points that belong to an object, in increasing order.
    pub(crate) points: Arc<[u32]>,
    /// For each entry of `points`, its object (0..G).
    pub(crate) object_of: Arc<[u32]>,
    /// Number of points of each object.
    pub sizes: Vec<usize>,
    /// Full 32-bit label of each object.
    pub labels: Vec<u32>,
}

impl Objects {
    /// Groups the points of thing classes by their full label (`instance_label`, the raw 32-bit value).
    pub(crate) fn from_labels(train_ids: &[u32], instance_label: &[u32]) -> Result<Self> {
        if train_ids.len() != instance_label.len() {
            return Err(Error::new(
                "Objects::from_labels",
                format!("{} training ids but {} instance labels", train_ids.len(), instance_label.len()),
            ));
        }
        let mut by_label: BTreeMap<u32, usize> = BTreeMap::new();
        for (&t, &l) in train_ids.iter().zip(instance_label) {
            if is_thing(t) {
                *by_label.entry(l).or_default() += 1;
            }
        }
        let rank: BTreeMap<u32, u32> = by_label.keys().enumerate().map(|(i, &l)| (l, i as u32)).collect();
        let (mut points, mut object_of) = (Vec::new(), Vec::new());
        for (n, (&t, &l)) in train_ids.iter().zip(instance_label).enumerate() {
            if is_thing(t) {
                points.push(n as u32);
                object_of.push(rank[&l]);
            }
        }
        Ok(Objects {
            points: points.into(),
            object_of: object_of.into(),
            sizes: by_label.values().copied().collect(),
            labels: by_label.keys().copied().collect(),
        })
    }

    /// The objects with at least `min_points` points, in the same order (all of them, shared, when none is
    /// smaller); points of the others belong to no object.
    pub(crate) fn at_least(&self, min_points: usize) -> Cow<'_, Objects> {
        if self.sizes.iter().all(|&n| n >= min_points) {
            return Cow::Borrowed(self);
        }
        let mut rank = vec![u32::MAX; self.len()];
        let mut kept = 0;
        for (r, &n) in rank.iter_mut().zip(&self.sizes) {
            if n >= min_points {
                *r = kept;
                kept += 1;
            }
        }
        let (mut points, mut object_of) = (Vec::new(), Vec::new());
        for (&p, &o) in self.points.iter().zip(self.object_of.iter()) {
            if rank[o as usize] != u32::MAX {
                points.push(p);
                object_of.push(rank[o as usize]);
            }
        }
        fn keep<X: Copy>(v: &[X], rank: &[u32]) -> Vec<X> {
            v.iter().zip(rank).filter(|(_, &r)| r != u32::MAX).map(|(x, _)| *x).collect()
        }
        Cow::Owned(Objects {
            points: points.into(),
            object_of: object_of.into(),
            sizes: keep(&self.sizes, &rank),
            labels: keep(&self.labels, &rank),
        })
    }

    /// Number of objects G.
    pub fn len(&self) -> usize {
        self.sizes.len()
    }

    /// True when the scan has no thing object.
    pub fn is_empty(&self) -> bool {
        self.sizes.is_empty()
    }

    /// The object of every point of a scan of `n_points` (-1 outside objects).
    pub fn index_per_point(&self, n_points: usize) -> Vec<i64> {
        let mut out = vec![-1; n_points];
        for (&p, &o) in self.points.iter().zip(self.object_of.iter()) {
            out[p as usize] = o as i64;
        }
        out
    }
}

/// Everything the losses need about one scan.
#[derive(Clone, Debug)]
pub struct ScanTargets {
    /// Training id of every point (0 = ignored, 1..=19).
    pub train_ids: Arc<[u32]>,
    /// Ground-truth thing objects.
    pub objects: Objects,
    /// Cross-entropy weight of every point: its class weight, times the small-instance factor; 0 if ignored.
    pub ce_weights: Arc<[f64]>,
}

impl ScanTargets {
    /// Targets of a scan from per-point training ids, full labels, the 19 class weights (index c-1 =
    /// class c) and the small-instance rule.
    pub fn new(
        train_ids: &[u32],
        instance_label: &[u32],
        class_weights: &[f64],
        rule: SmallInstanceRule,
    ) -> Result<Self> {
        const OP: &str = "ScanTargets::new";
        if class_weights.len() != NUM_CLASSES {
            return Err(Error::new(OP, format!("{} class weights, expected {NUM_CLASSES}", class_weights.len())));
        }
        if let Some((c, w)) = class_weights.iter().enumerate().find(|(_, w)| !(w.is_finite() && **w >= 0.0)) {
            return Err(Error::new(OP, format!("class weight of class {} is {w}", c + 1)));
        }
        if let Some((n, t)) = train_ids.iter().enumerate().find(|(_, &t)| t as usize > NUM_CLASSES) {
            return Err(Error::new(OP, format!("training id {t} of point {n} is above {NUM_CLASSES}")));
        }
        let objects = Objects::from_labels(train_ids, instance_label)?;
        let mut ce: Vec<f64> =
            train_ids.iter().map(|&t| if t == 0 { 0.0 } else { class_weights[t as usize - 1] }).collect();
        for (&p, &o) in objects.points.iter().zip(objects.object_of.iter()) {
            if objects.sizes[o as usize] < rule.min_points {
                ce[p as usize] *= rule.factor;
            }
        }
        Ok(ScanTargets { train_ids: train_ids.into(), objects, ce_weights: ce.into() })
    }

    /// Number of points.
    pub(crate) fn len(&self) -> usize {
        self.train_ids.len()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn objects_and_weights() {
        // Points: car instance A (3 points), stuff, ignored, person instance B (1 point), car label C.
        let ids = [1, 1, 9, 0, 6, 1, 1];
        let labels = [0x0005_000a, 0x0005_000a, 40, 0, 0x0002_001e, 0x0005_000a, 0x0001_000a];
        let mut w = vec![1.0; NUM_CLASSES];
        w[0] = 2.0;
        let rule = SmallInstanceRule { min_points: 2, factor: 3.0 };
        let t = ScanTargets::new(&ids, &labels, &w, rule).unwrap();
        assert_eq!(t.objects.labels, vec![0x0001_000a, 0x0002_001e, 0x0005_000a]);
        assert_eq!(t.objects.sizes, vec![1, 1, 3]);
        assert_eq!(&*t.objects.points, &[0, 1, 4, 5, 6]);
        assert_eq!(t.objects.index_per_point(7), vec![2, 2, -1, -1, 1, 2, 0]);
        assert_eq!(&*t.ce_weights, &[2.0, 2.0, 1.0, 0.0, 3.0, 2.0, 6.0]);
    }

    #[test]
    fn objects_below_a_size_leave_the_instance_targets() {
        // Objects: car A (3 points), person B (1 point), car C (2 points), in label order C, B, A.
        let ids = [1, 1, 9, 6, 1, 1, 1];
        let labels = [0x0005_000a, 0x0005_000a, 40, 0x0002_001e, 0x0005_000a, 0x0001_000a, 0x0001_000a];
        let o = Objects::from_labels(&ids, &labels).unwrap();
        assert!(matches!(o.at_least(1), Cow::Borrowed(_)));
        let two = o.at_least(2);
        assert_eq!(two.labels, vec![0x0001_000a, 0x0005_000a]);
        assert_eq!(two.sizes, vec![2, 3]);
        assert_eq!(&*two.points, &[0, 1, 4, 5, 6]);
        assert_eq!(two.index_per_point(7), vec![1, 1, -1, -1, 1, 0, 0]);
        assert!(o.at_least(4).is_empty());
    }

    #[test]
    fn bad_targets_are_errors() {
        let w = vec![1.0; NUM_CLASSES];
        let r = SmallInstanceRule::default();
        let e = ScanTargets::new(&[1, 20], &[0, 0], &w, r).unwrap_err().to_string();
        assert!(e.contains("training id 20 of point 1"), "{e}");
        assert!(ScanTargets::new(&[1], &[0, 0], &w, r).is_err());
        assert!(ScanTargets::new(&[1], &[0], &w[..5], r).is_err());
        let mut nan = w.clone();
        nan[3] = f64::NAN;
        assert!(ScanTargets::new(&[1], &[0], &nan, r).unwrap_err().to_string().contains("class 4"));
    }
}
