//! A minimal reader of NumPy `.npy` files: little-endian f64 or i64, C order (what the project's
//! cross-check fixtures use). Anything else is a clear error naming the file.

use autograd::{Error, Result};
use std::path::Path;

/// The elements of an array, by dtype.
#[derive(Clone, Debug, PartialEq)]
pub enum NpyData {
    /// `<f8`.
    F64(Vec<f64>),
    /// `<i8`.
    I64(Vec<i64>),
}

/// A loaded array: its shape (empty for a scalar) and its elements in C order.
#[derive(Clone, Debug, PartialEq)]
pub struct NpyArray {
    /// The shape.
    pub shape: Vec<usize>,
    /// The elements.
    pub data: NpyData,
}

impl NpyArray {
    /// The elements as f64 (errors for an integer array, naming `what`).
    pub fn into_f64(self, what: &str) -> Result<Vec<f64>> {
        match self.data {
            NpyData::F64(v) => Ok(v),
            NpyData::I64(_) => Err(Error::new(what, "expected an f64 array, found i64")),
        }
    }

    /// The elements as i64 (errors for a float array, naming `what`).
    pub fn into_i64(self, what: &str) -> Result<Vec<i64>> {
        match self.data {
            NpyData::I64(v) => Ok(v),
            NpyData::F64(_) => Err(Error::new(what, "expected an i64 array, found f64")),
        }
    }
}

/// Reads an `.npy` file.
pub fn read_npy(path: &Path) -> Result<NpyArray> {
    let name = format!("npy {}", path.display());
    let bytes = std::fs::read(path).map_err(|e| Error::new(&name, e.to_string()))?;
    parse_npy(&bytes).map_err(|msg| Error::new(&name, msg))
}

/// Parses the bytes of an `.npy` file.
pub fn parse_npy(bytes: &[u8]) -> std::result::Result<NpyArray, String> {
    if bytes.len() < 10 || &bytes[..6] != b"\x93NUMPY" {
        return Err("not an .npy file (bad magic)".into());
    }
    let major = bytes[6];
    let (header_len, start) = match major {
        1 => (u16::from_le_bytes([bytes[8], bytes[9]]) as usize, 10),
        2 | 3 => {
            if bytes.len() < 12 {
                return Err("truncated header".into());
            }
            let n = u32::from_le_bytes([bytes[8], bytes[9], bytes[10], bytes[11]]) as usize;
            (n, 12)
        }
        v => return Err(format!("unsupported .npy version {v}")),
    };
    let header = bytes.get(start..start + header_len).ok_or("truncated header")?;
    let header = std::str::from_utf8(header).map_err(|_| "header is not text")?;
    let descr = dict_value(header, "descr").ok_or("header has no 'descr'")?;
    let fortran = dict_value(header, "fortran_order").ok_or("header has no 'fortran_order'")?;
    if !fortran.starts_with("False") {
        return Err("Fortran-order arrays are not supported".into());
    }
    let shape = parse_shape(dict_value(header, "shape").ok_or("header has no 'shape'")?)?;
    let dtype = descr.trim_matches(|c| c == '\'' || c == '"');
    if dtype != "<f8" && dtype != "<i8" {
        return Err(format!("unsupported dtype {dtype} (only <f8 and <i8)"));
    }
    let n: usize = shape.iter().product();
    let body = &bytes[start + header_len..];
    if body.len() != 8 * n {
        return Err(format!("body has {} bytes, shape {shape:?} needs {}", body.len(), 8 * n));
    }
    let words = body.chunks_exact(8).map(|c| {
        let mut b = [0u8; 8];
        b.copy_from_slice(c);
        b
    });
    let data = if dtype == "<f8" {
        NpyData::F64(words.map(f64::from_le_bytes).collect())
    } else {
        NpyData::I64(words.map(i64::from_le_bytes).collect())
    };
    Ok(NpyArray { shape, data })
}

/// The text after `'key':` up to the next top-level comma or closing brace.
fn dict_value<'a>(header: &'a str, key: &str) -> Option<&'a str> {
    let at = header.find(&format!("'{key}'"))? + key.len() + 2;
    let rest = header[at..].trim_start().strip_prefix(':')?.trim_start();
    let mut depth = 0;
    for (i, c) in rest.char_indices() {
        match c {
            '(' => depth += 1,
            ')' => depth -= 1,
            ',' | '}' if depth == 0 => return Some(rest[..i].trim()),
            _ => {}
        }
    }
    None
}

fn parse_shape(s: &str) -> std::result::Result<Vec<usize>, String> {
    let inner = s.strip_prefix('(').and_then(|s| s.strip_suffix(')')).ok_or_else(|| format!("bad shape {s}"))?;
    inner
        .split(',')
        .map(str::trim)
        .filter(|t| !t.is_empty())
        .map(|t| t.parse().map_err(|_| format!("bad shape entry {t:?}")))
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn npy(descr: &str, shape: &str, body: &[u8]) -> Vec<u8> {
        let mut h = format!("{{'descr': '{descr}', 'fortran_order': False, 'shape': {shape}, }}");
        while (10 + h.len() + 1) % 64 != 0 {
            h.push(' ');
        }
        h.push('\n');
        let mut b = b"\x93NUMPY\x01\x00".to_vec();
        b.extend((h.len() as u16).to_le_bytes());
        b.extend(h.as_bytes());
        b.extend(body);
        b
    }

    #[test]
    fn reads_f64_and_i64() {
        let body: Vec<u8> = [1.5f64, -2.0, 3.25, 0.0, 1e300, -0.5].iter().flat_map(|v| v.to_le_bytes()).collect();
        let a = parse_npy(&npy("<f8", "(2, 3)", &body)).unwrap();
        assert_eq!(a.shape, vec![2, 3]);
        assert_eq!(a.data, NpyData::F64(vec![1.5, -2.0, 3.25, 0.0, 1e300, -0.5]));
        let body: Vec<u8> = [7i64, -1].iter().flat_map(|v| v.to_le_bytes()).collect();
        let a = parse_npy(&npy("<i8", "(2,)", &body)).unwrap();
        assert_eq!(a.shape, vec![2]);
        assert_eq!(a.into_i64("x").unwrap(), vec![7, -1]);
    }

    #[test]
    fn bad_files_are_errors() {
        assert!(parse_npy(b"hello").unwrap_err().contains("magic"));
        let body = 1.0f64.to_le_bytes();
        let e = parse_npy(&npy("<f8", "(2,)", &body)).unwrap_err();
        assert!(e.contains("8 bytes") && e.contains("16"), "{e}");
        assert!(parse_npy(&npy("<f4", "(2,)", &body)).unwrap_err().contains("<f4"));
        let e = read_npy(Path::new("/nonexistent/x.npy")).unwrap_err().to_string();
        assert!(e.contains("/nonexistent/x.npy"), "{e}");
    }
}
