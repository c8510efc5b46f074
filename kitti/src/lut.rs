//! A fast raw-id -> training-id lookup over the whole 16-bit range, counting ids outside the table.
//!
//! The official tools build `lut = zeros(max raw id + 100)`: unmapped raw ids below 359 become 0
//! (ignored), and ids of 359 or more crash them. We map every raw id that is not in the table to 0,
//! as they do for the small ones, and report how many points had such an id so that a caller can warn.

use super::labels::RAW_CLASSES;

/// Marker stored in the table for raw ids that are not in `semantic-kitti.yaml`.
const UNKNOWN: u8 = u8::MAX;

/// Raw semantic id (low 16 bits of a label) -> training id 0..=19, for all 65,536 raw ids.
#[derive(Clone)]
pub struct RawLut {
    table: Box<[u8; 1 << 16]>,
}

/// Training ids of a label file, with the number of points whose raw id is not in the table.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct TrainIds {
    /// Training id per point (0 = ignored; unknown raw ids are 0 too).
    pub ids: Vec<u8>,
    /// Points whose raw id is not in the table (mapped to 0).
    pub unknown: usize,
}

impl Default for RawLut {
    fn default() -> Self {
        Self::new()
    }
}

impl RawLut {
    /// Builds the table from [`RAW_CLASSES`].
    pub(crate) fn new() -> Self {
        let mut table = Box::new([UNKNOWN; 1 << 16]);
        for c in RAW_CLASSES.iter() {
            table[c.raw as usize] = c.train;
        }
        RawLut { table }
    }

    /// Training id of a raw id; `None` when the raw id is not in the table.
    #[inline]
    #[cfg(test)]
    pub(crate) fn get(&self, raw: u16) -> Option<u8> {
        match self.table[raw as usize] {
            UNKNOWN => None,
            t => Some(t),
        }
    }

    /// Training id of a whole 32-bit label (its low 16 bits); unknown raw ids give 0.
    #[inline]
    pub fn train_of_label(&self, label: u32) -> u8 {
        let t = self.table[(label & 0xFFFF) as usize];
        if t == UNKNOWN {
            0
        } else {
            t
        }
    }

    /// True when the label's raw id is not in the table.
    #[inline]
    pub fn is_unknown(&self, label: u32) -> bool {
        self.table[(label & 0xFFFF) as usize] == UNKNOWN
    }

    /// Maps a label file to training ids, counting the points whose raw id is unknown.
    pub fn train_ids(&self, labels: &[u32]) -> TrainIds {
        let mut unknown = 0usize;
        let ids = labels
            .iter()
            .map(|&l| {
                let t = self.table[(l & 0xFFFF) as usize];
                unknown += (t == UNKNOWN) as usize;
                if t == UNKNOWN {
                    0
                } else {
                    t
                }
            })
            .collect();
        TrainIds { ids, unknown }
    }
}

/// The process-wide [`RawLut`], built on first use.
pub fn raw_lut() -> &'static RawLut {
    static LUT: std::sync::OnceLock<RawLut> = std::sync::OnceLock::new();
    LUT.get_or_init(RawLut::new)
}

/// A warning line for `unknown` points with raw ids outside the table in `what` (empty when none).
pub fn unknown_ids_warning(unknown: usize, what: &str) -> Option<String> {
    (unknown > 0).then(|| {
        format!(
            "warning: {unknown} point(s) in {what} have a raw semantic id outside the SemanticKITTI \
             table; they were mapped to 0 (ignored / unlabeled), as the official tools do"
        )
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{learning_lut, pack_label, LUT_LEN};

    #[test]
    fn agrees_with_the_official_lut_below_359() {
        let lut = RawLut::new();
        let official = learning_lut();
        for raw in 0..LUT_LEN as u16 {
            assert_eq!(lut.train_of_label(raw as u32), official[raw as usize], "raw {raw}");
        }
    }

    #[test]
    fn unknown_ids_become_ignored_and_are_counted() {
        let lut = RawLut::new();
        let labels = [
            pack_label(10, 3),  // car
            pack_label(9, 0),   // unmapped, below 359
            pack_label(400, 1), // beyond the official table (it would crash)
            pack_label(0xFFFF, 0xFFFF),
            pack_label(60, 0), // lane marking -> road
        ];
        let t = lut.train_ids(&labels);
        assert_eq!(t.ids, vec![1, 0, 0, 0, 9]);
        assert_eq!(t.unknown, 3);
        assert_eq!(lut.get(9), None);
        assert_eq!(lut.get(0), Some(0));
        assert!(unknown_ids_warning(3, "x.label").unwrap().contains("3 point(s) in x.label"));
        assert!(unknown_ids_warning(0, "x.label").is_none());
    }
}
