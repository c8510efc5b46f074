//! The SemanticKITTI label table (`config/semantic-kitti.yaml`): raw ids, training ids, names, colours.

/// Number of training ids, 0 (ignored) included.
pub const NUM_TRAIN_IDS: usize = 20;
/// Number of evaluated classes (training ids 1..=19).
pub const NUM_CLASSES: usize = 19;
/// Training ids 1..=8 are things (carry instance ids); 9..=19 are stuff.
pub const NUM_THINGS: usize = 8;
/// Length of the official lookup table (`max raw id + 100`); raw ids below it that are not mapped are ignored.
#[cfg(test)]
pub(crate) const LUT_LEN: usize = 359;

/// One raw SemanticKITTI class (its name in the yaml follows each row of [`RAW_CLASSES`]).
#[derive(Clone, Copy, Debug)]
pub(crate) struct RawClass {
    /// Raw semantic id as stored in the low 16 bits of a label.
    pub(crate) raw: u16,
    /// Training id 0..=19 (0 = ignored).
    pub(crate) train: u8,
    /// Colour, R, G, B.
    pub(crate) rgb: [u8; 3],
}

/// All raw classes of `semantic-kitti.yaml` (colours converted from the yaml's B,G,R).
pub(crate) const RAW_CLASSES: [RawClass; 34] = [
    RawClass { raw: 0, train: 0, rgb: [0, 0, 0] },         // unlabeled
    RawClass { raw: 1, train: 0, rgb: [255, 0, 0] },       // outlier
    RawClass { raw: 10, train: 1, rgb: [100, 150, 245] },  // car
    RawClass { raw: 11, train: 2, rgb: [100, 230, 245] },  // bicycle
    RawClass { raw: 13, train: 5, rgb: [100, 80, 250] },   // bus
    RawClass { raw: 15, train: 3, rgb: [30, 60, 150] },    // motorcycle
    RawClass { raw: 16, train: 5, rgb: [0, 0, 255] },      // on-rails
    RawClass { raw: 18, train: 4, rgb: [80, 30, 180] },    // truck
    RawClass { raw: 20, train: 5, rgb: [0, 0, 255] },      // other-vehicle
    RawClass { raw: 30, train: 6, rgb: [255, 30, 30] },    // person
    RawClass { raw: 31, train: 7, rgb: [255, 40, 200] },   // bicyclist
    RawClass { raw: 32, train: 8, rgb: [150, 30, 90] },    // motorcyclist
    RawClass { raw: 40, train: 9, rgb: [255, 0, 255] },    // road
    RawClass { raw: 44, train: 10, rgb: [255, 150, 255] }, // parking
    RawClass { raw: 48, train: 11, rgb: [75, 0, 75] },     // sidewalk
    RawClass { raw: 49, train: 12, rgb: [175, 0, 75] },    // other-ground
    RawClass { raw: 50, train: 13, rgb: [255, 200, 0] },   // building
    RawClass { raw: 51, train: 14, rgb: [255, 120, 50] },  // fence
    RawClass { raw: 52, train: 0, rgb: [255, 150, 0] },    // other-structure
    RawClass { raw: 60, train: 9, rgb: [150, 255, 170] },  // lane-marking
    RawClass { raw: 70, train: 15, rgb: [0, 175, 0] },     // vegetation
    RawClass { raw: 71, train: 16, rgb: [135, 60, 0] },    // trunk
    RawClass { raw: 72, train: 17, rgb: [150, 240, 80] },  // terrain
    RawClass { raw: 80, train: 18, rgb: [255, 240, 150] }, // pole
    RawClass { raw: 81, train: 19, rgb: [255, 0, 0] },     // traffic-sign
    RawClass { raw: 99, train: 0, rgb: [50, 255, 255] },   // other-object
    RawClass { raw: 252, train: 1, rgb: [100, 150, 245] }, // moving-car
    RawClass { raw: 253, train: 7, rgb: [255, 40, 200] },  // moving-bicyclist
    RawClass { raw: 254, train: 6, rgb: [255, 30, 30] },   // moving-person
    RawClass { raw: 255, train: 8, rgb: [150, 30, 90] },   // moving-motorcyclist
    RawClass { raw: 256, train: 5, rgb: [0, 0, 255] },     // moving-on-rails
    RawClass { raw: 257, train: 5, rgb: [100, 80, 250] },  // moving-bus
    RawClass { raw: 258, train: 4, rgb: [80, 30, 180] },   // moving-truck
    RawClass { raw: 259, train: 5, rgb: [0, 0, 255] },     // moving-other-vehicle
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
#[cfg(test)]
pub(crate) fn learning_lut() -> [u8; LUT_LEN] {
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
