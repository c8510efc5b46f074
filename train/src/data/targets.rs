//! Training targets of full 32-bit labels, shared by every network: training ids through the official table
//! and per-scan instance ids over the distinct thing labels.

use kitti::{is_thing, raw_lut};
use std::collections::BTreeMap;

/// Training ids and per-scan instance ids of full labels; also the count of unknown raw ids.
pub(crate) fn targets_of_labels(labels: &[u32]) -> (Vec<u32>, Vec<u32>, usize) {
    let lut = raw_lut();
    let train: Vec<u32> = labels.iter().map(|&l| lut.train_of_label(l) as u32).collect();
    let unknown = labels.iter().filter(|&&l| lut.is_unknown(l)).count();
    let mut rank: BTreeMap<u32, u32> = BTreeMap::new();
    for (&l, &t) in labels.iter().zip(&train) {
        if is_thing(t as u8) {
            rank.insert(l, 0);
        }
    }
    for (i, v) in rank.values_mut().enumerate() {
        *v = i as u32 + 1;
    }
    let inst = labels.iter().zip(&train).map(|(l, &t)| if is_thing(t as u8) { rank[l] } else { 0 }).collect();
    (train, inst, unknown)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn targets_number_objects_per_scan() {
        // car A, road, person B, car A, unlabeled, car C (moving car 252), unknown raw id 7.
        let labels = [(5 << 16) | 10, 40, (2 << 16) | 30, (5 << 16) | 10, 0, (1 << 16) | 252, 7];
        let (t, i, unknown) = targets_of_labels(&labels);
        assert_eq!(t, vec![1, 9, 6, 1, 0, 1, 0]);
        // Ordered by full label: 0x0001_00fc (C) < 0x0002_001e (B) < 0x0005_000a (A).
        assert_eq!(i, vec![3, 0, 2, 3, 0, 1, 0]);
        assert_eq!(unknown, 1);
    }
}
