//! Coloured point clouds as PLY (binary little-endian or ASCII), with remission and the raw label.

use super::error::{RenderError, Result};
use kitti::{write_atomic, Scan};
use std::fmt::Write as _;
use std::path::Path;

/// Writes `scan` with one colour per point (and its label, when given) as PLY, atomically.
pub fn write_ply(
    path: impl AsRef<Path>,
    scan: &Scan,
    colors: &[[u8; 3]],
    labels: Option<&[u32]>,
    ascii: bool,
) -> Result<()> {
    let path = path.as_ref();
    let n = scan.len();
    if colors.len() != n || labels.is_some_and(|l| l.len() != n) || scan.remission.len() != n {
        return Err(RenderError::invalid(
            "write_ply",
            format!(
                "{}: {} points, {} colours, {} labels, {} remissions: counts differ",
                path.display(),
                n,
                colors.len(),
                labels.map_or(n, |l| l.len()),
                scan.remission.len()
            ),
        ));
    }
    let format = if ascii { "ascii" } else { "binary_little_endian" };
    let mut header = format!(
        "ply\nformat {format} 1.0\ncomment panoster view\nelement vertex {n}\n\
         property float x\nproperty float y\nproperty float z\n\
         property uchar red\nproperty uchar green\nproperty uchar blue\nproperty float intensity\n"
    );
    if labels.is_some() {
        header.push_str("property uint label\n");
    }
    header.push_str("end_header\n");
    let mut bytes = header.into_bytes();
    if ascii {
        let mut text = String::with_capacity(n * 48);
        for i in 0..n {
            let (p, c) = (scan.xyz[i], colors[i]);
            let _ = write!(text, "{} {} {} {} {} {} {}", p[0], p[1], p[2], c[0], c[1], c[2], scan.remission[i]);
            if let Some(l) = labels {
                let _ = write!(text, " {}", l[i]);
            }
            text.push('\n');
        }
        bytes.extend_from_slice(text.as_bytes());
    } else {
        bytes.reserve(n * 23);
        for i in 0..n {
            for v in scan.xyz[i] {
                bytes.extend_from_slice(&v.to_le_bytes());
            }
            bytes.extend_from_slice(&colors[i]);
            bytes.extend_from_slice(&scan.remission[i].to_le_bytes());
            if let Some(l) = labels {
                bytes.extend_from_slice(&l[i].to_le_bytes());
            }
        }
    }
    Ok(write_atomic(path, &bytes)?)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn binary_and_ascii_ply_have_the_right_size_and_rows() {
        let dir = kitti::TempDir::new("ply").unwrap();
        let scan = Scan { xyz: vec![[1.0, 2.0, 3.0], [4.0, 5.0, 6.0]], remission: vec![0.5, 0.25] };
        let colors = [[255, 0, 0], [0, 255, 0]];
        let bin = dir.join("a.ply");
        write_ply(&bin, &scan, &colors, Some(&[40, 10]), false).unwrap();
        let bytes = std::fs::read(&bin).unwrap();
        let text = String::from_utf8_lossy(&bytes);
        let header_end = text.find("end_header\n").unwrap() + "end_header\n".len();
        assert_eq!(bytes.len() - header_end, 2 * (12 + 3 + 4 + 4));
        let asc = dir.join("b.ply");
        write_ply(&asc, &scan, &colors, None, true).unwrap();
        let text = std::fs::read_to_string(&asc).unwrap();
        assert!(text.ends_with("4 5 6 0 255 0 0.25\n"), "{text}");
        assert!(write_ply(&asc, &scan, &colors[..1], None, true).is_err());
    }
}
