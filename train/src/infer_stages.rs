//! Where a predicted scan's time goes, stage by stage: the summary line of `panoster infer` and the
//! profile of `panoster bench infer-real` read the same figures.

use std::time::Instant;

/// Seconds of each stage of predicting scans, summed over the scans.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct InferStages {
    /// Reading the `.bin` (and the `.label` when asked for).
    pub read_s: f64,
    /// The network's input: the crop and grid subsampling (PanosterK), the range projection (PanosterS).
    pub prepare_s: f64,
    /// The neighbour lists of the pyramid (PanosterK; 0 for PanosterS).
    pub neighbors_s: f64,
    /// The forward pass (no tape, evaluation mode).
    pub forward_s: f64,
    /// The panoptic fusion (the two argmaxes) on the network's own pixels (PanosterS; PanosterK's runs
    /// within its forward, whose instance branch ends on the thing points alone).
    pub fusion_s: f64,
    /// Carrying the predictions to every raw point (nearest layer-0 point, kNN vote).
    pub to_points_s: f64,
    /// The post-processing, when asked for.
    pub post_s: f64,
    /// Encoding the labels and writing the prediction file.
    pub write_s: f64,
}

impl InferStages {
    /// Each stage's name and seconds, in pipeline order.
    pub fn named(&self) -> [(&'static str, f64); 8] {
        [
            ("read", self.read_s),
            ("prepare", self.prepare_s),
            ("neighbors", self.neighbors_s),
            ("forward", self.forward_s),
            ("fusion", self.fusion_s),
            ("to_points", self.to_points_s),
            ("post", self.post_s),
            ("write", self.write_s),
        ]
    }

    /// The sum of the stages.
    pub fn total_s(&self) -> f64 {
        self.named().iter().map(|(_, s)| s).sum()
    }

    /// Adds `other`'s seconds stage by stage.
    pub fn add(&mut self, other: &InferStages) {
        self.read_s += other.read_s;
        self.prepare_s += other.prepare_s;
        self.neighbors_s += other.neighbors_s;
        self.forward_s += other.forward_s;
        self.fusion_s += other.fusion_s;
        self.to_points_s += other.to_points_s;
        self.post_s += other.post_s;
        self.write_s += other.write_s;
    }

    /// One line of milliseconds per scan for `scans` scans: `read 12.0, prepare 30.1, ...`.
    pub fn per_scan_line(&self, scans: usize) -> String {
        let n = scans.max(1) as f64;
        self.named()
            .iter()
            .filter(|(_, s)| *s > 0.0)
            .map(|(name, s)| format!("{name} {:.1}", s * 1e3 / n))
            .collect::<Vec<_>>()
            .join(", ")
    }
}

/// Seconds since `*since`, restarting it: one stage's lap.
pub(crate) fn lap_seconds(since: &mut Instant) -> f64 {
    let now = Instant::now();
    let s = (now - *since).as_secs_f64();
    *since = now;
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn stages_add_and_print_per_scan() {
        let mut a = InferStages { read_s: 0.010, forward_s: 0.100, ..Default::default() };
        a.add(&InferStages { read_s: 0.030, write_s: 0.002, ..Default::default() });
        assert!((a.total_s() - 0.142).abs() < 1e-12);
        assert_eq!(a.per_scan_line(2), "read 20.0, forward 50.0, write 1.0");
        let mut t = Instant::now();
        assert!(lap_seconds(&mut t) >= 0.0 && t.elapsed().as_secs_f64() < 1.0);
    }
}
