//! PanosterK's network input: the geometry (pyramid) of the (augmented) layer-0 points, ready for the
//! forward pass, the input features and the targets; the sample of a training step and of a whole scan.

use super::augment::{augment_points, draw};
use super::prepare::{cap_points, subsample_scan, Prepared};
use crate::config::{AugmentConfig, Features, TrainConfig};
use crate::data::loader::{scan_for_step, step_seed, DataRng};
use crate::data::source::{read_raw, RawScan};
use crate::data::targets::targets_of_labels;
use crate::error::{Context, Result, TrainError};
use crate::infer_stages::{lap_seconds, InferStages};
use autograd::Tensor;
use kitti::ScanRef;
use rand::SeedableRng;
use std::time::Instant;

/// A scan ready for a forward pass.
#[derive(Clone, Debug)]
pub struct Sample {
    /// Sequence of the scan.
    pub(crate) sequence: u32,
    /// Frame of the scan.
    pub(crate) frame: u32,
    /// The pyramid over the layer-0 points as the network sees them (augmented in training), built once
    /// here (in the loader's thread) for every forward pass over this sample.
    pub geometry: model::Geometry<f32>,
    /// Input features `[N_0, features.dim()]`.
    pub features: Tensor<f32>,
    /// Training id 0..=19 of each layer-0 point (0 = ignored); empty without labels.
    pub train_ids: Vec<u32>,
    /// Full 32-bit label of each layer-0 point (the segment id the metric and the losses group by).
    pub labels: Vec<u32>,
    /// Instance id per point, unique in the scan: 1..=G for the G thing objects (ordered by full label),
    /// 0 on stuff and ignored points; empty without labels.
    pub instance_ids: Vec<u32>,
}

impl Sample {
    /// Layer-0 points in the sensor frame, not augmented (for mapping predictions back to raw points);
    /// the geometry holds them.
    pub fn sensor_points(&self) -> &[[f32; 3]] {
        self.geometry.sensor_points()
    }

    /// Number of layer-0 points.
    pub fn len(&self) -> usize {
        self.sensor_points().len()
    }

    /// True when the sample has no point.
    pub fn is_empty(&self) -> bool {
        self.sensor_points().is_empty()
    }
}

/// Builds the sample of a prepared scan: features, targets, augmentation (when `augment` is given) and
/// the pyramid with `pyramid_cfg` (neighbour limits included).
pub fn build_sample(
    p: Prepared,
    (sequence, frame): (u32, u32),
    features: Features,
    augment: Option<(&AugmentConfig, &mut DataRng)>,
    pyramid_cfg: &ops::PyramidConfig,
) -> Result<Sample> {
    let what = format!("scan {sequence:02}/{frame:06}");
    if p.is_empty() {
        return Err(TrainError::invalid(what, "no point left after subsampling"));
    }
    let for_training = augment.is_some();
    let (net_points, drop_remission, augmented) = match augment {
        Some((cfg, rng)) if cfg.enabled => {
            let d = draw(cfg, rng);
            (augment_points(&p.points, &d, cfg.noise_sigma, rng), d.drop_remission, true)
        }
        _ => (p.points.clone(), false, false),
    };
    let n = p.len();
    let dim = features.dim();
    let mut f = Vec::with_capacity(n * dim);
    for (pt, &r) in p.points.iter().zip(&p.remission) {
        f.push(1.0);
        if dim >= 2 {
            f.push(pt[2]);
        }
        if dim >= 3 {
            f.push(if drop_remission { 0.0 } else { r });
        }
    }
    let features = Tensor::new(f, &[n, dim]).context(what.as_str())?;
    // A sample without augmentation settings is for validation or inference, whose lists need no inverse
    // index (a backward over one, as in some tests, builds them when it first reads them).
    let pyramid = if for_training {
        ops::Pyramid::build(net_points, pyramid_cfg)
    } else {
        ops::Pyramid::build_for_inference(net_points, pyramid_cfg)
    };
    let pyramid = pyramid.context(what.as_str())?;
    let mut geometry = model::Geometry::new(pyramid).context(what.as_str())?;
    if augmented {
        // The pyramid keeps layer 0 in the order of its input, so point i is `p.points[i]` before augmentation.
        geometry = geometry.with_sensor_points(&p.points).context(what.as_str())?;
    }
    let (train_ids, instance_ids, _) = targets_of_labels(&p.labels);
    Ok(Sample { sequence, frame, geometry, features, train_ids, labels: p.labels, instance_ids })
}

/// The training sample of `step`: its scan cropped, subsampled, capped and augmented, with its geometry
/// (the pyramid, ready for the forward pass) built here in the loader thread.
pub fn train_sample(scans: &[ScanRef], cfg: &TrainConfig, pyramid: &ops::PyramidConfig, step: u64) -> Result<Sample> {
    let s = &scans[scan_for_step(cfg.run.seed, step, scans.len())];
    let mut rng = DataRng::seed_from_u64(step_seed(cfg.run.seed, step));
    let raw = read_raw(s, true)?;
    let mut p = subsample_scan(&raw, cfg.data.crop_radius, cfg.kpconv()?.first_dl, &s.velodyne.display().to_string())?;
    cap_points(&mut p, cfg.data.max_points, &mut rng);
    build_sample(p, (s.sequence, s.frame), cfg.data.features, Some((&cfg.augment, &mut rng)), pyramid)
        .with_context(|| s.velodyne.display().to_string())
}

/// The sample of a whole scan for validation or inference (no cap, no augmentation), with the raw scan
/// it came from (labels read when `with_labels`).
pub fn eval_sample(
    s: &ScanRef,
    cfg: &TrainConfig,
    pyramid: &ops::PyramidConfig,
    with_labels: bool,
) -> Result<(Sample, RawScan)> {
    eval_sample_timed(s, cfg, pyramid, with_labels, &mut InferStages::default())
}

/// [`eval_sample`], adding the seconds of its stages (read, prepare, neighbours) to `stages`.
pub(crate) fn eval_sample_timed(
    s: &ScanRef,
    cfg: &TrainConfig,
    pyramid: &ops::PyramidConfig,
    with_labels: bool,
    stages: &mut InferStages,
) -> Result<(Sample, RawScan)> {
    let mut t = Instant::now();
    let raw = read_raw(s, with_labels)?;
    stages.read_s += lap_seconds(&mut t);
    let p = subsample_scan(&raw, cfg.data.crop_radius, cfg.kpconv()?.first_dl, &s.velodyne.display().to_string())?;
    stages.prepare_s += lap_seconds(&mut t);
    let sample = build_sample(p, (s.sequence, s.frame), cfg.data.features, None, pyramid)
        .with_context(|| s.velodyne.display().to_string())?;
    stages.neighbors_s += lap_seconds(&mut t);
    Ok((sample, raw))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn features_and_pyramid() {
        let cfg = TrainConfig::preset("tiny").unwrap();
        let pts: Vec<[f32; 3]> = (0..400).map(|i| [(i % 20) as f32 * 0.3, (i / 20) as f32 * 0.3, 0.5]).collect();
        let p = Prepared { points: pts.clone(), remission: vec![0.25; 400], labels: vec![40; 400] };
        let pc = ops::PyramidConfig {
            first_dl: 0.3,
            neighbor_limits: vec![10; 5],
            ..cfg.kpconv().unwrap().pyramid_config(vec![])
        };
        let mut rng = DataRng::seed_from_u64(1);
        let s = build_sample(p.clone(), (8, 3), Features::ZRemission, Some((&cfg.augment, &mut rng)), &pc).unwrap();
        assert_eq!(s.features.shape(), &[400, 3]);
        assert_eq!(&s.features.data()[..3], &[1.0, 0.5, if s.features.data()[2] == 0.0 { 0.0 } else { 0.25 }]);
        assert_eq!(s.sensor_points(), pts, "the sensor frame is kept beside the augmented points");
        assert_ne!(s.geometry.points(0).unwrap(), pts, "training coordinates are augmented");
        assert_eq!(s.train_ids, vec![9; 400]);
        let plain = build_sample(p, (8, 3), Features::Z, None, &pc).unwrap();
        assert_eq!(plain.geometry.points(0).unwrap(), pts);
        assert_eq!(plain.features.shape(), &[400, 2]);
    }
}
