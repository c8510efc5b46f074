//! Inputs for the benchmarks (criterion and `panoster bench`): real SemanticKITTI scans, KPConv cases built
//! from them, and the clouds saved by the PyTorch reference (`kpconv_torch_bench.py --save-inputs`, `.npz`)
//! so that both sides of the race run on the very same neighbour lists.

use crate::error::{OpsError, Result};
use crate::grid_subsample::grid_subsample_points;
use crate::kernel_points::{conv_kernel_points, kernel_disposition, DispositionConfig};
use crate::kpconv::KpConvGeometry;
use crate::neighbors::{radius_neighbors, NeighborList};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::collections::HashMap;
use std::path::{Path, PathBuf};

const OP: &str = "bench_inputs";

/// The xyz columns of a SemanticKITTI velodyne `.bin` (f32 x 4 per point, little-endian).
pub fn read_velodyne_xyz(path: &Path) -> Result<Vec<[f32; 3]>> {
    let bytes = std::fs::read(path).map_err(|e| OpsError::new(OP, format!("{}: {e}", path.display())))?;
    if bytes.len() % 16 != 0 {
        return Err(OpsError::new(
            OP,
            format!("{}: {} bytes is not a whole number of 16-byte points", path.display(), bytes.len()),
        ));
    }
    Ok(bytes
        .chunks_exact(16)
        .map(|c| std::array::from_fn(|d| f32::from_le_bytes([c[4 * d], c[4 * d + 1], c[4 * d + 2], c[4 * d + 3]])))
        .collect())
}

/// The velodyne scan `sequences/00/velodyne/000000.bin` under a dataset root.
pub fn first_sample_scan(root: &Path) -> PathBuf {
    root.join("sequences/00/velodyne/000000.bin")
}

/// One KPConv benchmark case: cloud, neighbours, kernel and random features, weights and upstream gradient.
pub struct KpConvCase {
    /// Query = support points (a first-layer conv).
    pub points: Vec<[f32; 3]>,
    /// Neighbours `[N, H]`.
    pub neighbors: NeighborList,
    /// Kernel points `[K, 3]`.
    pub kernel_points: Vec<[f32; 3]>,
    /// Influence extent.
    pub sigma: f32,
    /// Features `[N, Cin]`.
    pub features: Vec<f32>,
    /// Weights `[K, Cin, Cout]`.
    pub weights: Vec<f32>,
    /// Upstream gradient `[N, Cout]`.
    pub grad_out: Vec<f32>,
    /// Input channels.
    pub cin: usize,
    /// Output channels.
    pub cout: usize,
}

impl KpConvCase {
    /// The geometry view for the kernels.
    pub fn geometry(&self) -> KpConvGeometry<'_, f32> {
        KpConvGeometry {
            query_points: &self.points,
            support_points: &self.points,
            neighbors: &self.neighbors,
            kernel_points: &self.kernel_points,
            sigma: self.sigma,
        }
    }

    fn with_cloud(
        points: Vec<[f32; 3]>,
        neighbors: NeighborList,
        kernel_points: Vec<[f32; 3]>,
        sigma: f32,
        cin: usize,
        cout: usize,
    ) -> Self {
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        let n = points.len();
        let k = kernel_points.len();
        let mut gauss =
            |scale: f32| (rng.random::<f32>() + rng.random::<f32>() + rng.random::<f32>() - 1.5) * 2.0 * scale;
        let features = (0..n * cin).map(|_| gauss(1.0)).collect();
        let wscale = 1.0 / ((k * cin) as f32).sqrt();
        let weights = (0..k * cin * cout).map(|_| gauss(wscale)).collect();
        let grad_out = (0..n * cout).map(|_| gauss(1.0)).collect();
        KpConvCase { points, neighbors, kernel_points, sigma, features, weights, grad_out, cin, cout }
    }

    /// A first-layer case from a real scan: grid-subsampled at `dl`, the `n` points nearest the sensor (in
    /// voxel order), neighbours within `2.5 dl` capped at `h`, an optimised 15-point kernel at radius
    /// `2.5 dl`, sigma `1.2 dl`.
    pub fn from_scan(raw: &[[f32; 3]], dl: f32, n: usize, h: usize, cin: usize, cout: usize) -> Result<Self> {
        let sub = grid_subsample_points(raw, dl)?;
        if sub.len() < n {
            return Err(OpsError::new(
                OP,
                format!("the scan has {} points after subsampling, fewer than n = {n}", sub.len()),
            ));
        }
        let mut order: Vec<(f32, u32)> =
            sub.iter().enumerate().map(|(i, p)| (p[0] * p[0] + p[1] * p[1], i as u32)).collect();
        order.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
        let mut keep: Vec<u32> = order[..n].iter().map(|&(_, i)| i).collect();
        keep.sort_unstable();
        let points: Vec<[f32; 3]> = keep.iter().map(|&i| sub[i as usize]).collect();
        let radius = 2.5 * dl;
        let neighbors = radius_neighbors(&points, &points, radius, h)?;
        let unit = kernel_disposition(15, 0, &DispositionConfig { candidates: 8, ..Default::default() })?;
        let kp = conv_kernel_points::<f32>(&unit, radius as f64, 0.01, &mut ChaCha8Rng::seed_from_u64(1));
        Ok(Self::with_cloud(points, neighbors, kp, 1.2 * dl, cin, cout))
    }

    /// The cloud the PyTorch reference saved (`--save-inputs`: `points`, `neighbors`, `kernel_points`,
    /// `sigma`), with fresh random tensors.
    pub fn from_torch_npz(path: &Path, cin: usize, cout: usize) -> Result<Self> {
        let arrays = read_npz(path)?;
        let get = |name: &str| {
            arrays.get(name).ok_or_else(|| OpsError::new(OP, format!("{}: no array {name}", path.display())))
        };
        let pts = get("points")?;
        let nb = get("neighbors")?;
        let kp = get("kernel_points")?;
        let sigma = get("sigma")?.as_f64()?[0] as f32;
        let to_points = |a: &NpyArray| -> Result<Vec<[f32; 3]>> {
            Ok(a.as_f64()?.chunks_exact(3).map(|c| [c[0] as f32, c[1] as f32, c[2] as f32]).collect())
        };
        let points = to_points(pts)?;
        if nb.shape.len() != 2 {
            return Err(OpsError::new(OP, format!("{}: neighbors has shape {:?}", path.display(), nb.shape)));
        }
        let neighbors = NeighborList::from_i64(&nb.as_i64()?, nb.shape[0], points.len(), nb.shape[1])?;
        Ok(Self::with_cloud(points, neighbors, to_points(kp)?, sigma, cin, cout))
    }
}

/// One array of an `.npy` file: its shape and raw little-endian payload with the dtype string.
pub struct NpyArray {
    /// Shape (empty for a scalar).
    pub shape: Vec<usize>,
    descr: String,
    data: Vec<u8>,
}

impl NpyArray {
    /// The values as f64 (`<f8` or `<f4`).
    pub fn as_f64(&self) -> Result<Vec<f64>> {
        match self.descr.as_str() {
            "<f8" => Ok(self.data.chunks_exact(8).map(|c| f64::from_le_bytes(c.try_into().unwrap())).collect()),
            "<f4" => Ok(self.data.chunks_exact(4).map(|c| f32::from_le_bytes(c.try_into().unwrap()) as f64).collect()),
            d => Err(OpsError::new(OP, format!("npy dtype {d} is not a float"))),
        }
    }

    /// The values as i64 (`<i8` or `<i4`).
    pub fn as_i64(&self) -> Result<Vec<i64>> {
        match self.descr.as_str() {
            "<i8" => Ok(self.data.chunks_exact(8).map(|c| i64::from_le_bytes(c.try_into().unwrap())).collect()),
            "<i4" => Ok(self.data.chunks_exact(4).map(|c| i32::from_le_bytes(c.try_into().unwrap()) as i64).collect()),
            d => Err(OpsError::new(OP, format!("npy dtype {d} is not an integer"))),
        }
    }
}

fn u16_at(b: &[u8], o: usize) -> usize {
    u16::from_le_bytes([b[o], b[o + 1]]) as usize
}

fn u32_at(b: &[u8], o: usize) -> usize {
    u32::from_le_bytes(b[o..o + 4].try_into().unwrap()) as usize
}

/// Reads an uncompressed `.npz` (what `numpy.savez` writes): a zip of stored `.npy` members.
pub fn read_npz(path: &Path) -> Result<HashMap<String, NpyArray>> {
    let bad = |m: String| OpsError::new(OP, format!("{}: {m}", path.display()));
    let b = std::fs::read(path).map_err(|e| bad(e.to_string()))?;
    let mut out = HashMap::new();
    let mut o = 0;
    while o + 30 <= b.len() && b[o..o + 4] == [0x50, 0x4b, 0x03, 0x04] {
        let (flags, method) = (u16_at(&b, o + 6), u16_at(&b, o + 8));
        let (mut csize, name_len, extra_len) = (u32_at(&b, o + 18), u16_at(&b, o + 26), u16_at(&b, o + 28));
        let name_end = o + 30 + name_len;
        let data = name_end + extra_len;
        if data > b.len() || method != 0 || flags & 8 != 0 {
            return Err(bad(format!(
                "zip member at byte {o}: only stored members with sizes in the header are supported"
            )));
        }
        if csize == u32::MAX as usize {
            // Zip64: the sizes are in extra field 0x0001 (uncompressed u64, then compressed u64).
            let mut e = name_end;
            while e + 4 <= data {
                let (id, len) = (u16_at(&b, e), u16_at(&b, e + 2));
                if id == 1 && len >= 16 {
                    csize = u64::from_le_bytes(b[e + 12..e + 20].try_into().unwrap()) as usize;
                }
                e += 4 + len;
            }
        }
        let end =
            data.checked_add(csize).filter(|&x| x <= b.len()).ok_or_else(|| bad("truncated zip member".into()))?;
        let name = String::from_utf8_lossy(&b[o + 30..name_end]).trim_end_matches(".npy").to_string();
        out.insert(name, parse_npy(&b[data..end]).map_err(|m| bad(m.message().to_string()))?);
        o = end;
    }
    if out.is_empty() {
        return Err(bad("no .npy members found".into()));
    }
    Ok(out)
}

fn parse_npy(b: &[u8]) -> Result<NpyArray> {
    if b.len() < 10 || &b[..6] != b"\x93NUMPY" {
        return Err(OpsError::new(OP, "not an .npy member"));
    }
    let (hlen, start) = if b[6] == 1 { (u16_at(b, 8), 10) } else { (u32_at(b, 8), 12) };
    let header =
        std::str::from_utf8(&b[start..start + hlen]).map_err(|_| OpsError::new(OP, "npy header is not text"))?;
    let field = |key: &str| header.split(key).nth(1).map(str::trim_start);
    let descr = field("'descr':")
        .and_then(|s| s.split('\'').nth(1))
        .ok_or_else(|| OpsError::new(OP, "npy header without descr"))?;
    if field("'fortran_order':").is_some_and(|s| s.starts_with("True")) {
        return Err(OpsError::new(OP, "Fortran-order npy arrays are not supported"));
    }
    let shape_txt = field("'shape':")
        .and_then(|s| s.strip_prefix('('))
        .and_then(|s| s.split(')').next())
        .ok_or_else(|| OpsError::new(OP, "npy header without shape"))?;
    let shape: Vec<usize> = shape_txt
        .split(',')
        .map(str::trim)
        .filter(|s| !s.is_empty())
        .map(|s| s.parse().map_err(|_| OpsError::new(OP, format!("bad npy shape {shape_txt}"))))
        .collect::<Result<_>>()?;
    let width: usize = descr[2..].parse().map_err(|_| OpsError::new(OP, format!("npy dtype {descr}")))?;
    let data = b[start + hlen..].to_vec();
    if data.len() != shape.iter().product::<usize>() * width {
        return Err(OpsError::new(
            OP,
            format!("npy payload of {} bytes does not match shape {shape:?} of {descr}", data.len()),
        ));
    }
    Ok(NpyArray { shape, descr: descr.to_string(), data })
}

/// A synthetic LiDAR-like scan (for machines without the sample data): 64 rings of 2,400 beams over a
/// ground plane with relief and walls, 153,600 points, about 85k after subsampling at 0.06 m (a real
/// HDL-64 scan: 124k raw, 84k subsampled).
pub fn synthetic_scan(seed: u64) -> Vec<[f32; 3]> {
    const BEAMS: usize = 2400;
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut pts = Vec::with_capacity(64 * BEAMS);
    for ring in 0..64 {
        let elev = (-24.8f32 + ring as f32 * 0.42).to_radians();
        for b in 0..BEAMS {
            let az = b as f32 / BEAMS as f32 * std::f32::consts::TAU + rng.random::<f32>() * 1e-3;
            let (s, c) = az.sin_cos();
            // Distance to the ground from a sensor 1.73 m high, else to a wall ring at 6-30 m.
            let wall = 6.0 + 24.0 * (0.5 + 0.5 * (3.0 * az).sin());
            let ground = if elev < 0.0 { 1.73 / (-elev).tan() } else { f32::INFINITY };
            let d = ground.min(wall / elev.cos().max(1e-3)).min(80.0);
            let n = 0.01 * (rng.random::<f32>() - 0.5);
            pts.push([d * elev.cos() * c + n, d * elev.cos() * s + n, d * elev.sin() + 0.05 * (0.3 * d * c).sin()]);
        }
    }
    pts
}

/// The raw xyz of the first sample scan under `root`, or the synthetic scan when `root` is `None`;
/// with a label saying which.
pub fn scan_or_synthetic(root: Option<&Path>) -> Result<(Vec<[f32; 3]>, String)> {
    match root {
        Some(r) => {
            let p = first_sample_scan(r);
            Ok((read_velodyne_xyz(&p)?, p.display().to_string()))
        }
        None => Ok((synthetic_scan(0), "synthetic".to_string())),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::grid_subsample::grid_subsample_points;

    #[test]
    fn synthetic_scan_is_big_enough_for_the_kpconv_benches() {
        let sub = grid_subsample_points(&synthetic_scan(0), 0.06).unwrap();
        assert!(sub.len() >= 80_000, "{} points after subsampling", sub.len());
    }

    #[test]
    fn npz_reader_rejects_garbage() {
        let dir = std::env::temp_dir().join(format!("ops-npz-{}", std::process::id()));
        std::fs::write(&dir, b"not a zip").unwrap();
        let e = read_npz(&dir).err().unwrap();
        std::fs::remove_file(&dir).unwrap();
        assert!(e.message().contains("no .npy members"), "{e}");
    }
}
