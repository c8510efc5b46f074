//! Reading and writing SemanticKITTI scan (`.bin`) and label (`.label`) files, with errors that name the file.

use std::fmt;
use std::fs;
use std::io::Write;
use std::path::{Path, PathBuf};

/// An I/O or format error, naming the file and what is wrong with it.
#[derive(Debug)]
pub struct FileError {
    /// The file concerned.
    pub(crate) path: PathBuf,
    /// What is wrong.
    pub(crate) what: String,
}

impl FileError {
    /// Builds an error for `path`.
    pub fn new(path: impl AsRef<Path>, what: impl Into<String>) -> Self {
        FileError { path: path.as_ref().to_path_buf(), what: what.into() }
    }
}

impl fmt::Display for FileError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}: {}", self.path.display(), self.what)
    }
}

impl std::error::Error for FileError {}

/// One LiDAR scan: points as x, y, z, remission.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Scan {
    /// Point coordinates in the sensor frame (metres).
    pub xyz: Vec<[f32; 3]>,
    /// Remission per point.
    pub remission: Vec<f32>,
}

impl Scan {
    /// Number of points.
    pub fn len(&self) -> usize {
        self.xyz.len()
    }

    /// True when the scan has no points.
    pub fn is_empty(&self) -> bool {
        self.xyz.is_empty()
    }
}

fn read_bytes(path: &Path) -> Result<Vec<u8>, FileError> {
    fs::read(path).map_err(|e| FileError::new(path, format!("cannot read: {e}")))
}

/// Reads a `velodyne/NNNNNN.bin` scan (little-endian f32 x, y, z, remission per point).
///
/// Errors on a size that is not a multiple of 16 bytes, on an empty file and on any non-finite
/// coordinate (we refuse rather than drop: dropping would silently misalign the label file).
pub fn read_scan(path: impl AsRef<Path>) -> Result<Scan, FileError> {
    let path = path.as_ref();
    parse_scan(&read_bytes(path)?, path)
}

/// Parses the bytes of a `.bin` scan read from `path` (named in errors), with [`read_scan`]'s checks.
pub fn parse_scan(bytes: &[u8], path: &Path) -> Result<Scan, FileError> {
    if !bytes.len().is_multiple_of(16) {
        return Err(FileError::new(
            path,
            format!("size {} bytes is not a multiple of 16 (4 f32 per point): truncated or not a scan", bytes.len()),
        ));
    }
    if bytes.is_empty() {
        return Err(FileError::new(path, "empty scan (0 points)"));
    }
    let n = bytes.len() / 16;
    let mut scan = Scan { xyz: Vec::with_capacity(n), remission: Vec::with_capacity(n) };
    for (i, rec) in bytes.chunks_exact(16).enumerate() {
        let f = |k: usize| f32::from_le_bytes(rec[4 * k..4 * k + 4].try_into().unwrap());
        let p = [f(0), f(1), f(2)];
        if !p.iter().all(|v| v.is_finite()) {
            return Err(FileError::new(path, format!("point {i} has a non-finite coordinate {p:?}")));
        }
        scan.xyz.push(p);
        scan.remission.push(f(3));
    }
    Ok(scan)
}

/// Reads a `labels/NNNNNN.label` file (little-endian u32 per point); `expected` is the scan's point count.
pub fn read_labels(path: impl AsRef<Path>, expected: Option<usize>) -> Result<Vec<u32>, FileError> {
    let path = path.as_ref();
    parse_labels(&read_bytes(path)?, path, expected)
}

/// Parses the bytes of a `.label` file read from `path` (named in errors), with [`read_labels`]'s checks.
pub fn parse_labels(bytes: &[u8], path: &Path, expected: Option<usize>) -> Result<Vec<u32>, FileError> {
    if !bytes.len().is_multiple_of(4) {
        return Err(FileError::new(path, format!("size {} bytes is not a multiple of 4 (u32 per point)", bytes.len())));
    }
    let labels: Vec<u32> = bytes.chunks_exact(4).map(|b| u32::from_le_bytes(b.try_into().unwrap())).collect();
    if let Some(n) = expected {
        if labels.len() != n {
            return Err(FileError::new(path, format!("has {} labels but its scan has {} points", labels.len(), n)));
        }
    }
    Ok(labels)
}

/// Writes `bytes` to `path` atomically: a temporary file in the same folder, fsync, then rename.
pub fn write_atomic(path: impl AsRef<Path>, bytes: &[u8]) -> Result<(), FileError> {
    let path = path.as_ref();
    let dir = path.parent().filter(|d| !d.as_os_str().is_empty()).unwrap_or(Path::new("."));
    fs::create_dir_all(dir).map_err(|e| FileError::new(dir, format!("cannot create folder: {e}")))?;
    let name = path.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
    let tmp = dir.join(format!(".{name}.tmp{}", std::process::id()));
    let result = (|| {
        let mut f = fs::File::create(&tmp)?;
        f.write_all(bytes)?;
        f.sync_all()?;
        fs::rename(&tmp, path)
    })();
    result.map_err(|e| {
        let _ = fs::remove_file(&tmp);
        FileError::new(path, format!("cannot write: {e}"))
    })
}

/// Writes a scan in the `.bin` format, atomically.
pub fn write_scan(path: impl AsRef<Path>, scan: &Scan) -> Result<(), FileError> {
    let mut bytes = Vec::with_capacity(scan.len() * 16);
    for (p, r) in scan.xyz.iter().zip(&scan.remission) {
        for v in [p[0], p[1], p[2], *r] {
            bytes.extend_from_slice(&v.to_le_bytes());
        }
    }
    write_atomic(path, &bytes)
}

/// Writes a `.label` file (raw ids, instance in the high 16 bits), atomically.
pub fn write_labels(path: impl AsRef<Path>, labels: &[u32]) -> Result<(), FileError> {
    let bytes: Vec<u8> = labels.iter().flat_map(|l| l.to_le_bytes()).collect();
    write_atomic(path, &bytes)
}
