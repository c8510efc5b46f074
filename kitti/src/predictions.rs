//! Packing per-point predictions (training ids and instance ids) into official `.label` values.

use super::labels::{is_thing, NUM_TRAIN_IDS, TRAIN_TO_RAW};

/// The labels to write for a prediction: raw id from `learning_map_inv` in the low 16 bits, the
/// instance in the high 16 bits for things and 0 for stuff (so that each stuff class is one segment, as
/// the official scorer expects). Errors on a training id above 19 or a thing instance above 65535.
pub fn prediction_labels(sem_train_ids: &[u8], instance_ids: &[u32]) -> Result<Vec<u32>, crate::KittiError> {
    if sem_train_ids.len() != instance_ids.len() {
        return Err(crate::KittiError::invalid(
            "prediction",
            format!("{} semantic ids but {} instance ids", sem_train_ids.len(), instance_ids.len()),
        ));
    }
    sem_train_ids
        .iter()
        .zip(instance_ids)
        .enumerate()
        .map(|(i, (&c, &id))| {
            if c as usize >= NUM_TRAIN_IDS {
                return Err(crate::KittiError::invalid(
                    "prediction",
                    format!("point {i} has training id {c} (expected 0..=19)"),
                ));
            }
            let inst = if is_thing(c) { id } else { 0 };
            if inst > u16::MAX as u32 {
                return Err(crate::KittiError::invalid(
                    "prediction",
                    format!("point {i} has instance id {inst}, above the 65535 a label can hold"),
                ));
            }
            Ok((inst << 16) | TRAIN_TO_RAW[c as usize] as u32)
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::pack_label;

    #[test]
    fn packs_raw_ids_and_thing_instances_only() {
        let got = prediction_labels(&[1, 10, 9, 0, 8], &[7, 3, 0, 5, 65535]).unwrap();
        assert_eq!(
            got,
            vec![pack_label(10, 7), pack_label(44, 0), pack_label(40, 0), pack_label(0, 0), pack_label(32, 65535)]
        );
        assert!(prediction_labels(&[20], &[0]).unwrap_err().to_string().contains("training id 20"));
        assert!(prediction_labels(&[1], &[65536]).unwrap_err().to_string().contains("65536"));
        assert!(prediction_labels(&[1], &[]).is_err());
    }
}
