//! Which scans a split holds, and reading one scan with its labels (errors name the file).

use crate::error::{Result, TrainError};
use kitti::{list_scans, parse_split, read_labels, read_scan, ScanRef};
use std::path::{Path, PathBuf};

/// One scan as read from disk: sensor-frame points, remission, and the full 32-bit labels when asked for.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct RawScan {
    /// Point coordinates, metres, sensor frame.
    pub xyz: Vec<[f32; 3]>,
    /// Remission per point.
    pub remission: Vec<f32>,
    /// Raw labels (semantic id low 16 bits, instance high 16), one per point; empty when not read.
    pub labels: Vec<u32>,
}

/// The scans of a split that training and validation leave out, and why.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct Skipped {
    /// Scans without a label file.
    pub unlabeled: usize,
    /// Labelled scans without a point (a 0-byte `.bin`), by their `.bin`.
    pub empty: Vec<PathBuf>,
}

impl Skipped {
    /// No scan was left out.
    pub fn is_none(&self) -> bool {
        self.unlabeled == 0 && self.empty.is_empty()
    }
}

/// The scans of `split` (`train`, `valid`, `test` or `00,08`) under `root` that have a label file and at
/// least one point, and those skipped. Errors when the split has no scan or none to train on.
pub fn labeled_scans(root: &Path, split: &str) -> Result<(Vec<ScanRef>, Skipped)> {
    let sequences = parse_split(split)?;
    let all = list_scans(root, &sequences)?;
    let total = all.len();
    let (scans, skipped) = usable(all)?;
    if scans.is_empty() {
        let empty = match skipped.empty.len() {
            0 => String::new(),
            n => format!(" ({n} labelled but without points)"),
        };
        return Err(TrainError::file(
            root,
            format!(
                "none of the {total} scans of split '{split}' has a label file (sequences/SS/labels/NNNNNN.label) \
                 and points{empty}"
            ),
        ));
    }
    Ok((scans, skipped))
}

/// The scans of `all` with a label file and at least one point, and those left out.
fn usable(all: Vec<ScanRef>) -> Result<(Vec<ScanRef>, Skipped)> {
    let (mut scans, mut skipped) = (Vec::new(), Skipped::default());
    for s in all {
        if !s.labels.is_file() {
            skipped.unlabeled += 1;
        } else if s.has_no_points()? {
            skipped.empty.push(s.velodyne);
        } else {
            scans.push(s);
        }
    }
    Ok((scans, skipped))
}

/// As [`labeled_scans`], but a split whose sequences have no velodyne folder, or no labelled scan, is no
/// error: no scans, and those left out counted (a validation split that may be absent). A bad split name
/// still is, and so is a folder that cannot be read.
pub(crate) fn labeled_scans_if_any(root: &Path, split: &str) -> Result<(Vec<ScanRef>, Skipped)> {
    let sequences = parse_split(split)?;
    let has_scans = |&s: &u32| kitti::sequence_dir(root, s).join("velodyne").is_dir();
    if !sequences.iter().any(has_scans) {
        return Ok((Vec::new(), Skipped::default()));
    }
    usable(list_scans(root, &sequences)?)
}

/// Reads a scan and, when `with_labels`, its label file (which must hold one label per point).
pub fn read_raw(scan: &ScanRef, with_labels: bool) -> Result<RawScan> {
    let s = read_scan(&scan.velodyne)?;
    let labels = if with_labels {
        if !scan.labels.is_file() {
            return Err(TrainError::file(
                &scan.labels,
                format!("missing label file for scan {}", scan.velodyne.display()),
            ));
        }
        read_labels(&scan.labels, Some(s.len()))?
    } else {
        Vec::new()
    };
    Ok(RawScan { xyz: s.xyz, remission: s.remission, labels })
}

#[cfg(test)]
mod tests {
    use super::*;
    use kitti::{sequence_dir, write_labels, write_scan, Scan};

    fn dir(name: &str) -> kitti::TempDir {
        kitti::TempDir::new(&format!("source-{name}")).unwrap()
    }

    fn scan(n: usize) -> Scan {
        Scan { xyz: (0..n).map(|i| [i as f32, 1.0, 0.0]).collect(), remission: vec![0.5; n] }
    }

    #[test]
    fn splits_skip_unlabeled_scans_and_errors_name_the_file() {
        let root = dir("split");
        let seq = sequence_dir(&root, 0);
        for f in 0..3 {
            write_scan(seq.join(format!("velodyne/{f:06}.bin")), &scan(4)).unwrap();
        }
        write_labels(seq.join("labels/000000.label"), &[10, 10, 40, 40]).unwrap();
        write_labels(seq.join("labels/000002.label"), &[10, 40]).unwrap();
        std::fs::write(seq.join("velodyne/000003.bin"), b"").unwrap();
        write_labels(seq.join("labels/000003.label"), &[]).unwrap();
        let (scans, skipped) = labeled_scans(&root, "00").unwrap();
        assert_eq!(scans.len(), 2);
        assert_eq!(skipped, Skipped { unlabeled: 1, empty: vec![seq.join("velodyne/000003.bin")] });
        let raw = read_raw(&scans[0], true).unwrap();
        assert_eq!((raw.xyz.len(), raw.labels.len()), (4, 4));
        let e = read_raw(&scans[1], true).unwrap_err().to_string();
        assert!(e.contains("000002.label") && e.contains("2 labels"), "{e}");
        std::fs::write(seq.join("velodyne/000000.bin"), [0u8; 7]).unwrap();
        let e = read_raw(&scans[0], true).unwrap_err().to_string();
        assert!(e.contains("000000.bin") && e.contains("multiple of 16"), "{e}");
        let only_empty = dir("only-empty");
        let seq = sequence_dir(&only_empty, 0);
        std::fs::create_dir_all(seq.join("velodyne")).unwrap();
        std::fs::write(seq.join("velodyne/000000.bin"), b"").unwrap();
        write_labels(seq.join("labels/000000.label"), &[]).unwrap();
        let e = labeled_scans(&only_empty, "00").unwrap_err().to_string();
        assert!(e.contains("none of the 1 scans") && e.contains("1 labelled but without points"), "{e}");
        let e = labeled_scans(&root, "08").unwrap_err().to_string();
        assert!(e.contains("08"), "{e}");
        let e = labeled_scans(&root, "nonsense").unwrap_err().to_string();
        assert!(e.contains("nonsense"), "{e}");
        // A split that may be absent: none, or only unlabelled scans, is no error; a bad name is.
        assert_eq!(labeled_scans_if_any(&root, "08").unwrap(), (Vec::new(), Skipped::default()));
        write_scan(sequence_dir(&root, 8).join("velodyne/000000.bin"), &scan(4)).unwrap();
        let one = Skipped { unlabeled: 1, ..Skipped::default() };
        assert_eq!(labeled_scans_if_any(&root, "08").unwrap(), (Vec::new(), one));
        assert_eq!(labeled_scans_if_any(&root, "00").unwrap().0.len(), 2);
        assert!(labeled_scans_if_any(&root, "nonsense").unwrap_err().to_string().contains("nonsense"));
    }
}
