//! One KPConv benchmark case: a first-layer cloud with its neighbours and kernel, and random features,
//! weights and upstream gradient; from a real scan or from the clouds the PyTorch reference saved
//! (`kpconv_torch_bench.py --save-inputs`, `.npz`) so that both sides of the race run on the same
//! neighbour lists.

use crate::error::{BenchError, Result};
use ops::{
    conv_kernel_points, grid_subsample_points, kernel_disposition, radius_neighbors, DispositionConfig, KpConvGeometry,
    NeighborList,
};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::path::Path;

/// One KPConv benchmark case: cloud, neighbours, kernel and random features, weights and upstream gradient.
pub(crate) struct KpConvCase {
    /// Query = support points (a first-layer conv).
    pub(crate) points: Vec<[f32; 3]>,
    /// Neighbours `[N, H]`.
    pub(crate) neighbors: NeighborList,
    /// Kernel points `[K, 3]`.
    pub(crate) kernel_points: Vec<[f32; 3]>,
    /// Influence extent.
    pub(crate) sigma: f32,
    /// Features `[N, Cin]`.
    pub(crate) features: Vec<f32>,
    /// Weights `[K, Cin, Cout]`.
    pub(crate) weights: Vec<f32>,
    /// Upstream gradient `[N, Cout]`.
    pub(crate) grad_out: Vec<f32>,
}

impl KpConvCase {
    /// The geometry view for the kernels.
    pub(crate) fn geometry(&self) -> KpConvGeometry<'_, f32> {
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
        KpConvCase { points, neighbors, kernel_points, sigma, features, weights, grad_out }
    }

    /// A first-layer case from a real scan: grid-subsampled at `dl`, the `n` points nearest the sensor (in
    /// voxel order), neighbours within `2.5 dl` capped at `h`, an optimised 15-point kernel at radius
    /// `2.5 dl`, sigma `1.2 dl`.
    pub(crate) fn from_scan(raw: &[[f32; 3]], dl: f32, n: usize, h: usize, cin: usize, cout: usize) -> Result<Self> {
        let sub = grid_subsample_points(raw, dl)?;
        if sub.len() < n {
            return Err(BenchError::Case {
                case: "kpconv",
                what: format!("the scan has {} points after subsampling, fewer than n = {n}", sub.len()),
            });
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
    pub(crate) fn from_torch_npz(path: &Path, cin: usize, cout: usize) -> Result<Self> {
        let mut npz = TorchInputs::open(path)?;
        let sigma = npz.f64s("sigma")?.0[0] as f32;
        let to_points = |(v, _): (Vec<f64>, Vec<u64>)| -> Vec<[f32; 3]> {
            v.chunks_exact(3).map(|c| [c[0] as f32, c[1] as f32, c[2] as f32]).collect()
        };
        let points = to_points(npz.f64s("points")?);
        let kernel_points = to_points(npz.f64s("kernel_points")?);
        let (nb, shape) = npz.i64s("neighbors")?;
        let &[rows, cols] = shape.as_slice() else {
            return Err(npz.bad("neighbors", format!("shape {shape:?}, expected [N, H]")));
        };
        let neighbors = NeighborList::from_i64(&nb, rows as usize, points.len(), cols as usize)?;
        Ok(Self::with_cloud(points, neighbors, kernel_points, sigma, cin, cout))
    }
}

/// An open `.npz` of the PyTorch reference, read with `npyz`; floats and integers of either width.
struct TorchInputs<'p> {
    path: &'p Path,
    archive: npyz::npz::NpzArchive<std::io::BufReader<std::fs::File>>,
}

impl<'p> TorchInputs<'p> {
    fn open(path: &'p Path) -> Result<Self> {
        let archive = npyz::npz::NpzArchive::open(path).map_err(|source| self::npz_io(path, source))?;
        Ok(TorchInputs { path, archive })
    }

    fn bad(&self, array: &str, what: String) -> BenchError {
        npz_bad(self.path, array, what)
    }

    fn array(&mut self, name: &str) -> Result<(npyz::NpyFile<impl std::io::Read + '_>, String, Vec<u64>)> {
        let path = self.path;
        match self.archive.by_name(name).map_err(|source| npz_io(path, source))? {
            Some(a) => {
                let (descr, shape) = (a.dtype().descr().trim_matches('\'').to_string(), a.shape().to_vec());
                Ok((a, descr, shape))
            }
            None => Err(npz_bad(path, name, "no such array".into())),
        }
    }

    fn f64s(&mut self, name: &str) -> Result<(Vec<f64>, Vec<u64>)> {
        let path = self.path;
        let (a, descr, shape) = self.array(name)?;
        let v = match descr.as_str() {
            "<f8" => a.into_vec::<f64>(),
            "<f4" => a.into_vec::<f32>().map(|v| v.into_iter().map(f64::from).collect()),
            _ => return Err(npz_bad(path, name, format!("dtype {descr} is not a float"))),
        };
        Ok((v.map_err(|source| npz_io(path, source))?, shape))
    }

    fn i64s(&mut self, name: &str) -> Result<(Vec<i64>, Vec<u64>)> {
        let path = self.path;
        let (a, descr, shape) = self.array(name)?;
        let v = match descr.as_str() {
            "<i8" => a.into_vec::<i64>(),
            "<i4" => a.into_vec::<i32>().map(|v| v.into_iter().map(i64::from).collect()),
            _ => return Err(npz_bad(path, name, format!("dtype {descr} is not an integer"))),
        };
        Ok((v.map_err(|source| npz_io(path, source))?, shape))
    }
}

fn npz_bad(path: &Path, array: &str, what: String) -> BenchError {
    BenchError::NpzArray { path: path.to_path_buf(), array: array.to_string(), what }
}

fn npz_io(path: &Path, source: std::io::Error) -> BenchError {
    BenchError::Npz { path: path.to_path_buf(), source }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_garbage_npz_is_an_error_naming_the_file() {
        let dir = kitti::TempDir::new("bench-npz").unwrap();
        let path = dir.join("garbage.npz");
        std::fs::write(&path, b"not a zip").unwrap();
        let e = KpConvCase::from_torch_npz(&path, 4, 4).err().unwrap().to_string();
        assert!(e.contains(&path.display().to_string()), "{e}");
    }

    #[test]
    fn a_torch_npz_round_trips() {
        let dir = kitti::TempDir::new("bench-npz").unwrap();
        let path = dir.join("round-trip.npz");
        let points: Vec<f64> = (0..12).map(|i| i as f64 * 0.01).collect();
        let neighbors: Vec<i64> = vec![0, 1, 1, 0, 2, 4, 3, 2];
        let kp: Vec<f32> = vec![0.0, 0.0, 0.0, 0.01, 0.0, 0.0];
        {
            use npyz::WriterBuilder;
            let mut w = npyz::npz::NpzWriter::create(&path).unwrap();
            let mut put_f64 = |name: &str, v: &[f64], shape: &[u64]| {
                let mut a =
                    w.array::<f64>(name, Default::default()).unwrap().default_dtype().shape(shape).begin_nd().unwrap();
                a.extend(v.iter().copied()).unwrap();
                a.finish().unwrap();
            };
            put_f64("points", &points, &[4, 3]);
            put_f64("sigma", &[0.05], &[]);
            let mut a = w
                .array::<f32>("kernel_points", Default::default())
                .unwrap()
                .default_dtype()
                .shape(&[2, 3])
                .begin_nd()
                .unwrap();
            a.extend(kp.iter().copied()).unwrap();
            a.finish().unwrap();
            let mut a = w
                .array::<i64>("neighbors", Default::default())
                .unwrap()
                .default_dtype()
                .shape(&[4, 2])
                .begin_nd()
                .unwrap();
            a.extend(neighbors.iter().copied()).unwrap();
            a.finish().unwrap();
        }
        let case = KpConvCase::from_torch_npz(&path, 2, 3).unwrap();
        assert_eq!(case.points.len(), 4);
        assert_eq!(case.points[3], [0.09, 0.1, 0.11]);
        assert_eq!(case.kernel_points, vec![[0.0, 0.0, 0.0], [0.01, 0.0, 0.0]]);
        assert_eq!(case.sigma, 0.05);
        assert_eq!((case.features.len(), case.weights.len(), case.grad_out.len()), (8, 12, 12));
    }
}
