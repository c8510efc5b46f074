//! The run's metrics log: one JSON object per line (`metrics.jsonl`), a `train` record per step and a
//! `valid` record per validation. Numbers are written with full precision (they round-trip), so two runs
//! can be compared bit for bit. A resumed run first cuts the log back to the checkpoint's step.

use crate::error::{Result, TrainError};
use serde::{Deserialize, Serialize};
use std::fs::{File, OpenOptions};
use std::io::{BufRead, BufReader, Write};
use std::path::{Path, PathBuf};

/// File name of the log in the run folder.
pub(crate) const METRICS_FILE: &str = "metrics.jsonl";

/// One training step.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct StepRecord {
    /// Steps completed after this one (1 = the first update).
    pub step: u64,
    /// Sequence of the scan trained on.
    pub(crate) sequence: u32,
    /// Frame of the scan trained on.
    pub(crate) frame: u32,
    /// Weighted total loss.
    pub loss: f64,
    /// Weighted cross-entropy (unweighted by the 0.7).
    pub cross_entropy: f64,
    /// Lovász-softmax.
    pub lovasz: f64,
    /// Impurity.
    pub impurity: f64,
    /// Fragmentation.
    pub fragmentation: f64,
    /// Learning rate used.
    pub(crate) lr: f64,
    /// Layer-0 points of the scan.
    pub points: usize,
    /// Ground-truth thing objects of the scan.
    pub(crate) objects: usize,
    /// Gradient values clipped at this step.
    pub(crate) clipped: usize,
    /// Seconds the step took (forward, backward, update; not the data loading).
    pub(crate) seconds: f64,
}

impl StepRecord {
    /// The loss terms and learning rate as the progress lines show them.
    pub(crate) fn loss_summary(&self) -> String {
        format!(
            "loss {:.3} (ce {:.3} lov {:.3} imp {:.3} fr {:.3}) lr {:.2e}",
            self.loss, self.cross_entropy, self.lovasz, self.impurity, self.fragmentation, self.lr
        )
    }
}

/// One validation.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ValidRecord {
    /// Steps completed when it ran.
    pub(crate) step: u64,
    /// Scans scored.
    pub(crate) scans: u64,
    /// Mean PQ.
    pub(crate) pq: f64,
    /// PQ-dagger.
    pub(crate) pq_dagger: f64,
    /// Mean PQ over things.
    pub(crate) pq_th: f64,
    /// Mean RQ over things.
    pub(crate) rq_th: f64,
    /// Mean PQ over stuff.
    pub(crate) pq_st: f64,
    /// Mean SQ.
    pub(crate) sq: f64,
    /// Mean RQ.
    pub(crate) rq: f64,
    /// Mean IoU.
    pub(crate) miou: f64,
    /// Seconds the validation took.
    pub(crate) seconds: f64,
    /// RQ of the car class.
    #[serde(default)]
    pub(crate) car_rq: f64,
    /// Thing true positives (summed over the thing classes), no post-processing.
    #[serde(default)]
    pub(crate) thing_tp: u64,
    /// Thing false positives, no post-processing.
    #[serde(default)]
    pub(crate) thing_fp: u64,
    /// Thing false negatives, no post-processing.
    #[serde(default)]
    pub(crate) thing_fn: u64,
    /// Mean distinct instance ids per scan on the layer-0 points predicted as things (cluster usage).
    #[serde(default)]
    pub(crate) clusters_per_scan: f64,
    /// Mean ground-truth thing objects per scan on the layer-0 points.
    #[serde(default)]
    pub(crate) objects_per_scan: f64,
    /// Mean PQ after the post-processing.
    #[serde(default)]
    pub(crate) post_pq: f64,
    /// Mean PQ over things after the post-processing.
    #[serde(default)]
    pub(crate) post_pq_th: f64,
    /// Mean RQ over things after the post-processing.
    #[serde(default)]
    pub(crate) post_rq_th: f64,
    /// Car RQ after the post-processing.
    #[serde(default)]
    pub(crate) post_car_rq: f64,
    /// Thing true positives after the post-processing.
    #[serde(default)]
    pub(crate) post_thing_tp: u64,
    /// Thing false positives after the post-processing.
    #[serde(default)]
    pub(crate) post_thing_fp: u64,
    /// Thing false negatives after the post-processing.
    #[serde(default)]
    pub(crate) post_thing_fn: u64,
}

/// A line of the log.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum Record {
    /// A training step.
    Train(StepRecord),
    /// A validation.
    Valid(ValidRecord),
}

impl Record {
    /// The step of the record.
    pub(crate) fn step(&self) -> u64 {
        match self {
            Record::Train(r) => r.step,
            Record::Valid(r) => r.step,
        }
    }
}

/// Appends records to the log, flushing each line so a killed run loses at most the line being written.
pub(crate) struct MetricsLog {
    path: PathBuf,
    file: File,
}

impl MetricsLog {
    /// Opens the log of `run_dir` for appending, keeping only the records of steps `<= keep_up_to`
    /// (`None` starts an empty log). A torn last line (a killed run) is dropped.
    pub(crate) fn open(run_dir: &Path, keep_up_to: Option<u64>) -> Result<Self> {
        let path = run_dir.join(METRICS_FILE);
        let kept: Vec<Record> = match keep_up_to {
            None => Vec::new(),
            Some(s) => read_log(&path)?.into_iter().filter(|r| r.step() <= s).collect(),
        };
        let mut text = String::new();
        for r in &kept {
            text.push_str(&serde_json::to_string(r).map_err(|e| TrainError::json("a metrics record", e))?);
            text.push('\n');
        }
        kitti::write_atomic(&path, text.as_bytes())?;
        let file = OpenOptions::new()
            .append(true)
            .open(&path)
            .map_err(|e| TrainError::io(&path, "cannot open the metrics log", e))?;
        Ok(MetricsLog { path, file })
    }

    /// Appends one record.
    pub(crate) fn append(&mut self, r: &Record) -> Result<()> {
        let mut line = serde_json::to_string(r).map_err(|e| TrainError::json("a metrics record", e))?;
        line.push('\n');
        self.file
            .write_all(line.as_bytes())
            .and_then(|_| self.file.flush())
            .map_err(|e| TrainError::io(&self.path, "cannot append", e))
    }
}

/// Reads a log (missing file: empty). Lines that do not parse are an error, except a torn last line.
pub fn read_log(path: &Path) -> Result<Vec<Record>> {
    let Ok(f) = File::open(path) else {
        return Ok(Vec::new());
    };
    let lines: Vec<String> =
        BufReader::new(f).lines().collect::<Result<_, _>>().map_err(|e| TrainError::io(path, "cannot read", e))?;
    let mut out = Vec::with_capacity(lines.len());
    for (i, line) in lines.iter().enumerate() {
        if line.trim().is_empty() {
            continue;
        }
        match serde_json::from_str::<Record>(line) {
            Ok(r) => out.push(r),
            Err(_) if i + 1 == lines.len() => {}
            Err(e) => {
                return Err(TrainError::json(format!("{} line {}: not a metrics record", path.display(), i + 1), e))
            }
        }
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rec(step: u64, loss: f64) -> Record {
        Record::Train(StepRecord {
            step,
            sequence: 0,
            frame: 1,
            loss,
            cross_entropy: 0.1,
            lovasz: 0.2,
            impurity: 0.3,
            fragmentation: 0.9,
            lr: 0.01,
            points: 10,
            objects: 2,
            clipped: 0,
            seconds: 0.5,
        })
    }

    #[test]
    fn log_round_trips_exactly_and_truncates_on_resume() {
        let dir = kitti::TempDir::new("metrics").unwrap();
        let mut log = MetricsLog::open(&dir, None).unwrap();
        let x = 0.1f64 + 0.2; // not representable in few digits
        for s in 1..=5 {
            log.append(&rec(s, x * s as f64)).unwrap();
        }
        drop(log);
        let path = dir.join(METRICS_FILE);
        let mut text = std::fs::read_to_string(&path).unwrap();
        text.push_str("{\"kind\":\"train\",\"st");
        std::fs::write(&path, text).unwrap();
        let back = read_log(&path).unwrap();
        assert_eq!(back, (1..=5).map(|s| rec(s, x * s as f64)).collect::<Vec<_>>());
        let mut log = MetricsLog::open(&dir, Some(3)).unwrap();
        log.append(&rec(4, 1.0)).unwrap();
        let back = read_log(&path).unwrap();
        assert_eq!(back.len(), 4);
        assert_eq!(back[3], rec(4, 1.0));
    }
}
