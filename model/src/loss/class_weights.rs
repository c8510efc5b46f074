//! Cross-entropy class weights from label counts: inverse square root of the class frequency,
//! normalised to mean 1 (docs/decisions.md item 3). Computed once from the training data, stored with the run.

use super::targets::NUM_CLASSES;
use autograd::{Error, Result};

/// Points per training class 1..=19 (index c-1) among `train_ids`; id 0 (ignored) is not counted.
pub fn class_counts(train_ids: &[u32]) -> Result<Vec<u64>> {
    let mut counts = vec![0u64; NUM_CLASSES];
    for (n, &t) in train_ids.iter().enumerate() {
        match t as usize {
            0 => {}
            c if c <= NUM_CLASSES => counts[c - 1] += 1,
            _ => {
                return Err(Error::new("class_counts", format!("training id {t} of point {n} is above {NUM_CLASSES}")))
            }
        }
    }
    Ok(counts)
}

/// Weights `w_c = 1 / sqrt(f_c)` with `f_c` the share of class c among labelled points, scaled so that
/// the present classes average 1. **Absent classes** (count 0) have no frequency; they get weight 1, which
/// keeps the mean over all 19 classes at 1 and gives a class that shows up later an ordinary weight.
pub fn class_weights_from_counts(counts: &[u64]) -> Result<Vec<f64>> {
    const OP: &str = "class_weights_from_counts";
    if counts.len() != NUM_CLASSES {
        return Err(Error::new(OP, format!("{} counts, expected {NUM_CLASSES}", counts.len())));
    }
    let total: u64 = counts.iter().sum();
    if total == 0 {
        return Err(Error::new(OP, "no labelled points: class weights are undefined"));
    }
    let raw: Vec<Option<f64>> =
        counts.iter().map(|&c| (c > 0).then(|| 1.0 / (c as f64 / total as f64).sqrt())).collect();
    let present = raw.iter().flatten().count() as f64;
    let scale = present / raw.iter().flatten().sum::<f64>();
    Ok(raw.iter().map(|w| w.map_or(1.0, |w| w * scale)).collect())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn inverse_sqrt_frequency_mean_one() {
        let mut counts = vec![0u64; NUM_CLASSES];
        counts[0] = 100; // car: f = 0.8
        counts[8] = 25; // road: f = 0.2 -> twice the weight of car
        let w = class_weights_from_counts(&counts).unwrap();
        assert!((w[8] / w[0] - 2.0).abs() < 1e-12);
        assert!((w[0] + w[8] - 2.0).abs() < 1e-12);
        assert_eq!(w[1], 1.0);
        assert!((w.iter().sum::<f64>() / NUM_CLASSES as f64 - 1.0).abs() < 1e-12);
        assert_eq!(class_counts(&[0, 1, 1, 9, 19]).unwrap()[..2], [2, 0]);
        assert!(class_counts(&[21]).is_err());
        assert!(class_weights_from_counts(&[0; NUM_CLASSES]).is_err());
        assert!(class_weights_from_counts(&[1; 3]).is_err());
    }
}
