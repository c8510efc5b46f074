//! The run folder's lifecycle: where it is (`runs/<preset>-<UTC date-time>` by default), the checks that
//! keep a new run from overwriting an old one and a resumed run from starting over, and every file the run
//! writes there besides the checkpoints and the metrics log: `config.toml` (the resolved config),
//! `run.json` (the data root), `scores.json` (the final validation in `panoster eval --json`'s format) and
//! `curves.svg`. Every file is written to a temporary file and renamed.

use crate::config::TrainConfig;
use crate::curves::{render_svg, CURVES_FILE};
use crate::error::{Result, TrainError};
use crate::metrics::{read_log, METRICS_FILE};
use crate::state::{BEST, LAST};
use kitti::write_atomic;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// File of the data root in the run folder.
pub(crate) const RUN_FILE: &str = "run.json";
/// File of the resolved config in the run folder.
pub(crate) const CONFIG_FILE: &str = "config.toml";
/// File of the final validation's scores in the run folder.
pub(crate) const SCORES_FILE: &str = "scores.json";
/// What `--resume` without `--out` is told.
pub(crate) const NEEDS_OUT: &str = "--resume needs --out RUN_DIR (the run to continue)";

/// What the run folder remembers besides the config.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub(crate) struct RunInfo {
    /// Dataset root trained on.
    pub(crate) data: PathBuf,
    /// True when it is the built-in synthetic dataset.
    pub(crate) synthetic: bool,
}

/// A run folder (it exists once [`RunFolder::create`] has run on rank 0).
#[derive(Clone, Debug)]
pub(crate) struct RunFolder {
    dir: PathBuf,
}

/// (year, month, day, hour, minute, second) in UTC of `secs` seconds since 1970.
fn civil(secs: u64) -> (i64, i64, i64, u64, u64, u64) {
    let (days, rem) = ((secs / 86_400) as i64, secs % 86_400);
    // Civil date from days since 1970-01-01 (H. Hinnant's algorithm).
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z - era * 146_097;
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = doy - (153 * mp + 2) / 5 + 1;
    let m = if mp < 10 { mp + 3 } else { mp - 9 };
    let y = yoe + era * 400 + (m <= 2) as i64;
    (y, m, d, rem / 3600, rem / 60 % 60, rem % 60)
}

/// `YYYYmmdd-HHMMSS` in UTC, for default run folder names.
fn utc_stamp() -> String {
    let secs = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map_or(0, |d| d.as_secs());
    let (y, m, d, hh, mm, ss) = civil(secs);
    format!("{y:04}{m:02}{d:02}-{hh:02}{mm:02}{ss:02}")
}

/// `YYYY-mm-dd HH:MM:SS UTC` of `secs` seconds since 1970.
pub(crate) fn utc_time(secs: u64) -> String {
    let (y, m, d, hh, mm, ss) = civil(secs);
    format!("{y:04}-{m:02}-{d:02} {hh:02}:{mm:02}:{ss:02} UTC")
}

/// `value` as pretty JSON for the run folder's file `name`.
fn to_json(value: &impl Serialize, name: &str) -> Result<String> {
    serde_json::to_string_pretty(value).map_err(|e| TrainError::json(format!("{name}: cannot write"), e))
}

impl RunFolder {
    /// The folder `out`, or `runs/<preset>-<UTC date-time>`; a resumed run must find a checkpoint there.
    pub(crate) fn choose(out: Option<&Path>, preset: &str, resume: bool) -> Result<RunFolder> {
        let dir =
            out.map_or_else(|| PathBuf::from("runs").join(format!("{preset}-{}", utc_stamp())), Path::to_path_buf);
        let folder = RunFolder { dir };
        let last = folder.last();
        if resume && !last.exists() {
            return Err(TrainError::file(last, "no checkpoint to resume from"));
        }
        Ok(folder)
    }

    /// Refuses to start a new run over the checkpoint of another (once the folder's lock is held, so that a
    /// run still training there is named as the holder instead).
    pub(crate) fn check_new(&self, resume: bool) -> Result<()> {
        if !resume && self.last().exists() {
            return Err(TrainError::file(
                &self.dir,
                "already holds a run: pass --resume to continue it, or choose another --out",
            ));
        }
        Ok(())
    }

    /// The folder at `dir` as it is (no checks).
    pub(crate) fn at(dir: PathBuf) -> RunFolder {
        RunFolder { dir }
    }

    /// Creates the folder.
    pub(crate) fn create(&self) -> Result<()> {
        std::fs::create_dir_all(&self.dir).map_err(|e| TrainError::io(&self.dir, "cannot create", e))
    }

    /// Removes the folder if it is empty (a run refused before it wrote anything); never its contents.
    pub(crate) fn remove_if_empty(&self) {
        // `remove_dir` refuses a folder that holds anything, which is the point: an error here is no loss.
        let _ = std::fs::remove_dir(&self.dir);
    }

    /// Removes the temporary checkpoint files a killed run left behind (`.last.safetensors.tmp<pid>`),
    /// once this run holds the folder's lock; the checkpoints themselves are never partial, since they are
    /// renamed into place only once complete.
    pub(crate) fn remove_temporaries(&self) -> Result<()> {
        let Ok(entries) = std::fs::read_dir(&self.dir) else { return Ok(()) };
        for e in entries.filter_map(|e| e.ok()) {
            let name = e.file_name().to_string_lossy().into_owned();
            if name.starts_with('.') && name.contains(".safetensors.tmp") {
                let _ = std::fs::remove_file(e.path());
            }
        }
        Ok(())
    }

    /// The folder's path.
    pub(crate) fn dir(&self) -> &Path {
        &self.dir
    }

    /// The checkpoint written regularly, at the end and on Ctrl-C.
    pub(crate) fn last(&self) -> PathBuf {
        self.dir.join(LAST)
    }

    /// The checkpoint of the best validation PQ.
    pub(crate) fn best(&self) -> PathBuf {
        self.dir.join(BEST)
    }

    /// The saved config of the run (what `--resume` continues with).
    pub(crate) fn config_path(&self) -> PathBuf {
        self.dir.join(CONFIG_FILE)
    }

    /// The `run.json` of the folder: `None` when there is none (a new run), an error naming the file when
    /// it cannot be read or parsed (never treated as absent).
    pub(crate) fn saved_run_info(&self) -> Result<Option<RunInfo>> {
        let path = self.dir.join(RUN_FILE);
        let text = match std::fs::read_to_string(&path) {
            Ok(t) => t,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(None),
            Err(e) => return Err(TrainError::io(path, "cannot read", e)),
        };
        serde_json::from_str(&text)
            .map(Some)
            .map_err(|e| TrainError::json(format!("{}: not a valid run file", path.display()), e))
    }

    /// Writes `config.toml` and `run.json`.
    pub(crate) fn write_setup(&self, cfg: &TrainConfig, info: &RunInfo) -> Result<()> {
        write_atomic(self.config_path(), cfg.to_toml()?.as_bytes())?;
        write_atomic(self.dir.join(RUN_FILE), to_json(info, RUN_FILE)?.as_bytes())?;
        Ok(())
    }

    /// Writes `scores.json`.
    pub(crate) fn write_scores(&self, scores: &serde_json::Value) -> Result<()> {
        Ok(write_atomic(self.dir.join(SCORES_FILE), to_json(scores, SCORES_FILE)?.as_bytes())?)
    }

    /// Draws `curves.svg` from the metrics log, when the log can be read (the curves are a view of it, so
    /// a failure to draw them never fails the run).
    pub(crate) fn write_curves(&self) {
        if let Ok(records) = read_log(&self.dir.join(METRICS_FILE)) {
            let _ = write_atomic(self.dir.join(CURVES_FILE), render_svg(&records).as_bytes());
        }
    }
}
