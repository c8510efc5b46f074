//! The dataset layout (`sequences/SS/{velodyne,labels,predictions}/NNNNNN.*`) and the standard split.

use super::files::FileError;
use crate::IoError;
use std::path::{Path, PathBuf};

/// Sequences of the standard training split.
pub(crate) const TRAIN_SEQUENCES: [u32; 10] = [0, 1, 2, 3, 4, 5, 6, 7, 9, 10];
/// Sequences of the standard validation split.
pub(crate) const VALID_SEQUENCES: [u32; 1] = [8];
/// Sequences of the standard test split.
pub(crate) const TEST_SEQUENCES: [u32; 11] = [11, 12, 13, 14, 15, 16, 17, 18, 19, 20, 21];

/// Parses a split name (`train`, `valid`, `test`) or a comma-separated list of sequence numbers.
pub fn parse_split(s: &str) -> Result<Vec<u32>, crate::KittiError> {
    match s {
        "train" => Ok(TRAIN_SEQUENCES.to_vec()),
        "valid" | "val" => Ok(VALID_SEQUENCES.to_vec()),
        "test" => Ok(TEST_SEQUENCES.to_vec()),
        _ => s
            .split(',')
            .map(|t| {
                t.trim().parse::<u32>().map_err(|_| {
                    crate::KittiError::invalid(
                        "split",
                        format!("bad split '{s}': expected train, valid, test or sequence numbers like 08,09"),
                    )
                })
            })
            .collect(),
    }
}

/// Folder of one sequence, `ROOT/sequences/SS`.
pub fn sequence_dir(root: &Path, seq: u32) -> PathBuf {
    root.join("sequences").join(format!("{seq:02}"))
}

/// One scan of a dataset: its sequence, frame number and files.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct ScanRef {
    /// Sequence number.
    pub sequence: u32,
    /// Frame number (the file stem).
    pub frame: u32,
    /// `velodyne/NNNNNN.bin`.
    pub velodyne: PathBuf,
    /// `labels/NNNNNN.label` (may not exist).
    pub labels: PathBuf,
}

impl ScanRef {
    /// The prediction file of this scan under `pred_root` (`PRED/sequences/SS/predictions/NNNNNN.label`).
    pub fn prediction(&self, pred_root: &Path) -> PathBuf {
        sequence_dir(pred_root, self.sequence).join("predictions").join(format!("{:06}.label", self.frame))
    }

    /// Whether the scan holds no point (its `.bin` has 0 bytes): training skips such a scan and inference
    /// gives it an empty prediction, where reading it would fail the whole command.
    pub fn has_no_points(&self) -> Result<bool, IoError> {
        let m = std::fs::metadata(&self.velodyne).map_err(|e| IoError::new(&self.velodyne, "cannot read", e))?;
        Ok(m.len() == 0)
    }
}

/// Lists the scans of the given sequences, sorted by sequence then frame. Sequences without a
/// `velodyne/` folder are skipped; an error is returned when none of them has any scan.
pub fn list_scans(root: &Path, sequences: &[u32]) -> Result<Vec<ScanRef>, FileError> {
    let mut out = Vec::new();
    for &seq in sequences {
        let dir = sequence_dir(root, seq);
        let vel = dir.join("velodyne");
        let Ok(entries) = std::fs::read_dir(&vel) else {
            continue;
        };
        let mut frames: Vec<u32> = entries
            .filter_map(|e| e.ok())
            .filter_map(|e| {
                let name = e.file_name().to_string_lossy().into_owned();
                name.strip_suffix(".bin").and_then(|s| s.parse::<u32>().ok())
            })
            .collect();
        frames.sort_unstable();
        for frame in frames {
            out.push(ScanRef {
                sequence: seq,
                frame,
                velodyne: vel.join(format!("{frame:06}.bin")),
                labels: dir.join("labels").join(format!("{frame:06}.label")),
            });
        }
    }
    if out.is_empty() {
        let seqs: Vec<String> = sequences.iter().map(|s| format!("{s:02}")).collect();
        return Err(FileError::new(
            root,
            format!(
                "no scans found in sequences [{}] (expected ROOT/sequences/SS/velodyne/NNNNNN.bin)",
                seqs.join(", ")
            ),
        ));
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_zero_byte_scan_has_no_points_and_a_missing_one_is_an_error_naming_it() {
        let root = crate::TempDir::new("layout-empty").unwrap();
        let vel = sequence_dir(&root, 0).join("velodyne");
        std::fs::create_dir_all(&vel).unwrap();
        std::fs::write(vel.join("000000.bin"), b"").unwrap();
        std::fs::write(vel.join("000001.bin"), [0u8; 16]).unwrap();
        let scans = list_scans(&root, &[0]).unwrap();
        assert_eq!(scans.iter().map(|s| s.has_no_points().unwrap()).collect::<Vec<_>>(), vec![true, false]);
        let gone = ScanRef { velodyne: vel.join("000002.bin"), ..scans[0].clone() };
        let e = gone.has_no_points().unwrap_err().to_string();
        assert!(e.contains("000002.bin") && e.contains("cannot read"), "{e}");
    }
}
