//! Writing a synthetic dataset in the SemanticKITTI layout, in parallel over scans, with its progress and a
//! manifest (`synth.json`) that lets the training code reuse a complete dataset instead of making it again.

use super::{simulate_scan, SceneConfig};
use crate::error::{Result, SimError};
use kitti::{raw_to_train, sequence_dir, unpack_label, write_atomic, write_labels, write_scan, NUM_TRAIN_IDS};
use progress::Progress;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use splitmix::mix_seed;
use std::path::Path;
use std::time::Instant;

/// Bumped whenever the simulator's output for a given configuration changes, so old datasets are remade.
pub const GENERATOR_VERSION: u32 = 5;
/// Name of the manifest written last into the dataset root.
pub(crate) const MANIFEST: &str = "synth.json";

/// One sequence of the dataset and how many scans it gets.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct SequenceSpec {
    /// Sequence number (`sequences/SS`).
    pub sequence: u32,
    /// Number of scans (frames 000000 ..).
    pub scans: usize,
}

/// What `panoster synth` makes.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SynthConfig {
    /// Master seed; each scan's seed derives from it, its sequence and its frame.
    pub seed: u64,
    /// The sequences and their scan counts.
    pub sequences: Vec<SequenceSpec>,
    /// The scene and sensor model.
    pub scene: SceneConfig,
}

impl Default for SynthConfig {
    /// 40 training scans in sequence 00 and 8 validation scans in sequence 08 (the standard validation
    /// sequence): about 10 s to make on 2 cores and 120 MB on disk; the statistics of the simulator against the
    /// real scans (`tests/against_real.rs`) are pinned on it. The built-in dataset of the presets has 40
    /// validation scans (`[synthetic] valid_scans`).
    fn default() -> Self {
        SynthConfig {
            seed: 0,
            sequences: vec![SequenceSpec { sequence: 0, scans: 40 }, SequenceSpec { sequence: 8, scans: 8 }],
            scene: SceneConfig::default(),
        }
    }
}

impl SynthConfig {
    /// All (sequence, frame) pairs, in order.
    pub fn jobs(&self) -> Vec<(u32, u32)> {
        self.sequences.iter().flat_map(|s| (0..s.scans as u32).map(move |f| (s.sequence, f))).collect()
    }

    fn validate(&self) -> Result<()> {
        self.scene.sensor.validate()?;
        let mut seen = std::collections::BTreeSet::new();
        for s in &self.sequences {
            if s.sequence > 99 || !seen.insert(s.sequence) {
                return Err(SimError::invalid(
                    "synth",
                    format!("sequence {} is out of range 0-99 or listed twice", s.sequence),
                ));
            }
            if s.scans > 999_999 {
                return Err(SimError::invalid(
                    "synth",
                    format!("sequence {:02}: too many scans ({})", s.sequence, s.scans),
                ));
            }
        }
        if self.jobs().is_empty() {
            return Err(SimError::invalid("synth", "no scans to make: every sequence has 0 scans"));
        }
        Ok(())
    }
}

/// What a run made.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Summary {
    /// Number of scans written.
    pub scans: usize,
    /// Number of points written.
    pub points: u64,
    /// Points per training id (index 0 = unlabeled).
    pub class_points: Vec<u64>,
    /// Thing instances per training id.
    pub class_instances: Vec<u64>,
    /// Wall-clock seconds of the run (0 when an existing dataset was reused).
    pub seconds: f64,
}

impl Summary {
    /// Scans per second of the run.
    pub fn scans_per_second(&self) -> f64 {
        if self.seconds > 0.0 {
            self.scans as f64 / self.seconds
        } else {
            0.0
        }
    }
}

/// The seed of one scan (SplitMix64 of the master seed, sequence and frame).
pub fn scan_seed(seed: u64, sequence: u32, frame: u32) -> u64 {
    mix_seed(seed, ((sequence as u64) << 32) | frame as u64)
}

/// Points per training id of a label file's contents (unknown raw ids count as unlabeled).
pub(crate) fn class_histogram(labels: &[u32]) -> [u64; NUM_TRAIN_IDS] {
    let mut h = [0u64; NUM_TRAIN_IDS];
    for &l in labels {
        h[raw_to_train(unpack_label(l).0).unwrap_or(0) as usize] += 1;
    }
    h
}

/// Thing instances per training id in one scan's labels.
fn instance_counts(labels: &[u32]) -> [u64; NUM_TRAIN_IDS] {
    let mut ids: Vec<u32> = labels.iter().copied().filter(|l| l >> 16 != 0).collect();
    ids.sort_unstable();
    ids.dedup();
    let mut h = [0u64; NUM_TRAIN_IDS];
    for l in ids {
        h[raw_to_train(unpack_label(l).0).unwrap_or(0) as usize] += 1;
    }
    h
}

#[derive(Serialize, Deserialize)]
struct Manifest {
    generator: String,
    version: u32,
    /// False while a run is writing (an interrupted run leaves it false).
    complete: bool,
    config: SynthConfig,
    summary: Summary,
}

fn read_manifest(out: &Path) -> Option<Manifest> {
    let text = std::fs::read_to_string(out.join(MANIFEST)).ok()?;
    serde_json::from_str(&text).ok()
}

/// Removes scans in `out` that the new configuration does not make (left from an earlier synthetic run), and
/// refuses to write into a folder holding scans that no synthetic run made.
fn prepare(cfg: &SynthConfig, out: &Path) -> Result<()> {
    let old = read_manifest(out);
    let mut seqs: Vec<u32> = cfg.sequences.iter().map(|s| s.sequence).collect();
    if let Some(m) = &old {
        seqs.extend(m.config.sequences.iter().map(|s| s.sequence));
    }
    seqs.sort_unstable();
    seqs.dedup();
    for seq in seqs {
        let keep = cfg.sequences.iter().find(|s| s.sequence == seq).map_or(0, |s| s.scans);
        for (folder, ext) in [("velodyne", "bin"), ("labels", "label")] {
            let dir = sequence_dir(out, seq).join(folder);
            let Ok(entries) = std::fs::read_dir(&dir) else {
                continue;
            };
            for e in entries.filter_map(|e| e.ok()) {
                let name = e.file_name().to_string_lossy().into_owned();
                let Some(frame) = name.strip_suffix(&format!(".{ext}")).and_then(|s| s.parse::<usize>().ok()) else {
                    continue;
                };
                if old.is_none() {
                    return Err(SimError::file(
                        &dir,
                        format!("already holds scans that panoster synth did not make (no {MANIFEST}): choose an empty folder"),
                    ));
                }
                if frame >= keep {
                    std::fs::remove_file(e.path()).map_err(|err| SimError::io(e.path(), "cannot remove", err))?;
                }
            }
        }
    }
    write_manifest(out, cfg, &Summary::default(), false)
}

fn write_manifest(out: &Path, cfg: &SynthConfig, summary: &Summary, complete: bool) -> Result<()> {
    let manifest = Manifest {
        generator: "panoster synth".into(),
        version: GENERATOR_VERSION,
        complete,
        config: cfg.clone(),
        summary: summary.clone(),
    };
    let text = serde_json::to_string_pretty(&manifest).map_err(|e| SimError::json("manifest", e))?;
    Ok(write_atomic(out.join(MANIFEST), text.as_bytes())?)
}

/// Points, per-class points and per-class instances of one written scan.
type ScanStats = (usize, [u64; NUM_TRAIN_IDS], [u64; NUM_TRAIN_IDS]);

/// Makes the dataset of `cfg` under `out` (`out/sequences/SS/{velodyne,labels}/NNNNNN.*`), in parallel over
/// scans in the current rayon pool; the bytes do not depend on the number of threads. Shows its progress
/// when `progress` is true. Keeps `out/synth.json` marked incomplete until every scan is written.
pub fn generate_dataset(cfg: &SynthConfig, out: &Path, progress: bool) -> Result<Summary> {
    cfg.validate()?;
    prepare(cfg, out)?;
    let jobs = cfg.jobs();
    let bar = Progress::new("synth", "scans", jobs.len() as u64, progress);
    let start = Instant::now();
    let results: Vec<Result<ScanStats>> = jobs
        .par_iter()
        .map(|&(seq, frame)| {
            let (scan, labels) = simulate_scan(scan_seed(cfg.seed, seq, frame), &cfg.scene);
            let dir = sequence_dir(out, seq);
            let name = format!("{frame:06}");
            write_scan(dir.join("velodyne").join(format!("{name}.bin")), &scan)?;
            write_labels(dir.join("labels").join(format!("{name}.label")), &labels)?;
            bar.inc();
            Ok((scan.len(), class_histogram(&labels), instance_counts(&labels)))
        })
        .collect();
    bar.finish();
    let mut summary =
        Summary { class_points: vec![0; NUM_TRAIN_IDS], class_instances: vec![0; NUM_TRAIN_IDS], ..Summary::default() };
    for r in results {
        let (n, h, inst) = r?;
        summary.scans += 1;
        summary.points += n as u64;
        for k in 0..NUM_TRAIN_IDS {
            summary.class_points[k] += h[k];
            summary.class_instances[k] += inst[k];
        }
    }
    summary.seconds = start.elapsed().as_secs_f64();
    write_manifest(out, cfg, &summary, true)?;
    Ok(summary)
}

/// Reuses the dataset under `out` when its manifest says it was made from `cfg` by this generator version
/// (and its files are all there); otherwise makes it. The training code calls this on first use.
pub fn ensure_dataset(cfg: &SynthConfig, out: &Path, progress: bool) -> Result<Summary> {
    if let Some(m) = read_manifest(out) {
        let complete = cfg.jobs().iter().all(|&(seq, frame)| {
            let dir = sequence_dir(out, seq);
            dir.join("velodyne").join(format!("{frame:06}.bin")).is_file()
                && dir.join("labels").join(format!("{frame:06}.label")).is_file()
        });
        if m.complete && m.version == GENERATOR_VERSION && &m.config == cfg && complete {
            return Ok(Summary { seconds: 0.0, ..m.summary });
        }
    }
    generate_dataset(cfg, out, progress)
}
