//! The SemanticKITTI label table (`config/semantic-kitti.yaml`): raw ids, training ids, names, colours.

/// Number of training ids, 0 (ignored) included.
pub const NUM_TRAIN_IDS: usize = 20;
/// Number of evaluated classes (training ids 1..=19).
pub const NUM_CLASSES: usize = 19;
/// Training ids 1..=8 are things (carry instance ids); 9..=19 are stuff.
pub const NUM_THINGS: usize = 8;
/// Length of the official lookup table (`max raw id + 100`); raw ids below it that are not mapped are ignored.
pub const LUT_LEN: usize = 359;

/// One raw SemanticKITTI class.
#[derive(Clone, Copy, Debug)]
pub struct RawClass {
    /// Raw semantic id as stored in the low 16 bits of a label.
    pub raw: u16,
    /// Name in the yaml.
    pub name: &'static str,
    /// Training id 0..=19 (0 = ignored).
    pub train: u8,
    /// Colour, R, G, B.
    pub rgb: [u8; 3],
}

/// All raw classes of `semantic-kitti.yaml` (colours converted from the yaml's B,G,R).
pub const RAW_CLASSES: [RawClass; 34] = [
    RawClass { raw: 0, name: "unlabeled", train: 0, rgb: [0, 0, 0] },
    RawClass { raw: 1, name: "outlier", train: 0, rgb: [255, 0, 0] },
    RawClass { raw: 10, name: "car", train: 1, rgb: [100, 150, 245] },
    RawClass { raw: 11, name: "bicycle", train: 2, rgb: [100, 230, 245] },
    RawClass { raw: 13, name: "bus", train: 5, rgb: [100, 80, 250] },
    RawClass { raw: 15, name: "motorcycle", train: 3, rgb: [30, 60, 150] },
    RawClass { raw: 16, name: "on-rails", train: 5, rgb: [0, 0, 255] },
    RawClass { raw: 18, name: "truck", train: 4, rgb: [80, 30, 180] },
    RawClass { raw: 20, name: "other-vehicle", train: 5, rgb: [0, 0, 255] },
    RawClass { raw: 30, name: "person", train: 6, rgb: [255, 30, 30] },
    RawClass { raw: 31, name: "bicyclist", train: 7, rgb: [255, 40, 200] },
    RawClass { raw: 32, name: "motorcyclist", train: 8, rgb: [150, 30, 90] },
    RawClass { raw: 40, name: "road", train: 9, rgb: [255, 0, 255] },
    RawClass { raw: 44, name: "parking", train: 10, rgb: [255, 150, 255] },
    RawClass { raw: 48, name: "sidewalk", train: 11, rgb: [75, 0, 75] },
    RawClass { raw: 49, name: "other-ground", train: 12, rgb: [175, 0, 75] },
    RawClass { raw: 50, name: "building", train: 13, rgb: [255, 200, 0] },
    RawClass { raw: 51, name: "fence", train: 14, rgb: [255, 120, 50] },
    RawClass { raw: 52, name: "other-structure", train: 0, rgb: [255, 150, 0] },
    RawClass { raw: 60, name: "lane-marking", train: 9, rgb: [150, 255, 170] },
    RawClass { raw: 70, name: "vegetation", train: 15, rgb: [0, 175, 0] },
    RawClass { raw: 71, name: "trunk", train: 16, rgb: [135, 60, 0] },
    RawClass { raw: 72, name: "terrain", train: 17, rgb: [150, 240, 80] },
    RawClass { raw: 80, name: "pole", train: 18, rgb: [255, 240, 150] },
    RawClass { raw: 81, name: "traffic-sign", train: 19, rgb: [255, 0, 0] },
    RawClass { raw: 99, name: "other-object", train: 0, rgb: [50, 255, 255] },
    RawClass { raw: 252, name: "moving-car", train: 1, rgb: [100, 150, 245] },
    RawClass { raw: 253, name: "moving-bicyclist", train: 7, rgb: [255, 40, 200] },
    RawClass { raw: 254, name: "moving-person", train: 6, rgb: [255, 30, 30] },
    RawClass { raw: 255, name: "moving-motorcyclist", train: 8, rgb: [150, 30, 90] },
    RawClass { raw: 256, name: "moving-on-rails", train: 5, rgb: [0, 0, 255] },
    RawClass { raw: 257, name: "moving-bus", train: 5, rgb: [100, 80, 250] },
    RawClass { raw: 258, name: "moving-truck", train: 4, rgb: [80, 30, 180] },
    RawClass { raw: 259, name: "moving-other-vehicle", train: 5, rgb: [0, 0, 255] },
];

/// Training-id names, index = training id (0 = "unlabeled").
pub const CLASS_NAMES: [&str; NUM_TRAIN_IDS] = [
    "unlabeled",
    "car",
    "bicycle",
    "motorcycle",
    "truck",
    "other-vehicle",
    "person",
    "bicyclist",
    "motorcyclist",
    "road",
    "parking",
    "sidewalk",
    "other-ground",
    "building",
    "fence",
    "vegetation",
    "trunk",
    "terrain",
    "pole",
    "traffic-sign",
];

/// `learning_map_inv`: the raw id written for each training id.
pub const TRAIN_TO_RAW: [u16; NUM_TRAIN_IDS] =
    [0, 10, 11, 15, 18, 20, 30, 31, 32, 40, 44, 48, 49, 50, 51, 70, 71, 72, 80, 81];

/// True for thing training ids (1..=8).
pub fn is_thing(train_id: u8) -> bool {
    (1..=NUM_THINGS as u8).contains(&train_id)
}

/// Maps a raw semantic id to its training id; `None` when the id is outside the official table
/// (the official tools ignore such ids: callers map them to 0 and count them).
pub fn raw_to_train(raw: u16) -> Option<u8> {
    RAW_CLASSES.iter().find(|c| c.raw == raw).map(|c| c.train)
}

/// The official lookup array: raw id -> training id for raw ids below [`LUT_LEN`], 0 where unmapped.
pub fn learning_lut() -> [u8; LUT_LEN] {
    let mut lut = [0u8; LUT_LEN];
    for c in RAW_CLASSES.iter() {
        lut[c.raw as usize] = c.train;
    }
    lut
}

/// Colour of a training id (the colour of its `learning_map_inv` raw id).
pub fn train_rgb(train_id: u8) -> [u8; 3] {
    let raw = TRAIN_TO_RAW[(train_id as usize).min(NUM_TRAIN_IDS - 1)];
    RAW_CLASSES.iter().find(|c| c.raw == raw).map(|c| c.rgb).unwrap_or([0, 0, 0])
}

/// Packs a raw semantic id and an instance number into one 32-bit label.
pub fn pack_label(raw: u16, instance: u16) -> u32 {
    ((instance as u32) << 16) | raw as u32
}

/// Splits a 32-bit label into (raw semantic id, instance number).
pub fn unpack_label(label: u32) -> (u16, u16) {
    ((label & 0xFFFF) as u16, (label >> 16) as u16)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn table_is_consistent() {
        for (t, &raw) in TRAIN_TO_RAW.iter().enumerate() {
            assert_eq!(raw_to_train(raw), Some(t as u8), "inverse map of training id {t}");
        }
        assert_eq!(raw_to_train(9), None);
        assert_eq!(learning_lut()[252], 1);
        assert_eq!(learning_lut()[300], 0);
        assert!(is_thing(8) && !is_thing(9) && !is_thing(0));
        assert_eq!(unpack_label(pack_label(252, 7)), (252, 7));
    }
}
