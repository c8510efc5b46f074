//! Checkpoints as safetensors: named f32 tensors (weights, batch-norm buffers, optimiser state) plus
//! string metadata (step, rng state, resolved config, scores), written atomically (temporary file,
//! fsync, rename), so a killed process never leaves a half-written checkpoint behind.

use crate::error::{Context, Result, TrainError};
use autograd::Tensor;
use safetensors::tensor::{Dtype, TensorView};
use safetensors::SafeTensors;
use std::collections::{BTreeMap, HashMap};
use std::path::Path;

/// The content of one checkpoint file.
#[derive(Clone, Debug, Default)]
pub struct Checkpoint {
    /// Tensors by name, in a stable (sorted) order.
    pub tensors: BTreeMap<String, Tensor<f32>>,
    /// String metadata (stored in the safetensors `__metadata__` header).
    pub(crate) metadata: BTreeMap<String, String>,
}

impl Checkpoint {
    /// The tensor called `name`, or an error naming the file's missing entry.
    pub fn tensor(&self, name: &str) -> Result<&Tensor<f32>> {
        self.tensors.get(name).ok_or_else(|| TrainError::invalid("checkpoint", format!("no tensor '{name}'")))
    }

    /// The metadata entry `key`, or an error.
    pub fn meta(&self, key: &str) -> Result<&str> {
        self.metadata
            .get(key)
            .map(String::as_str)
            .ok_or_else(|| TrainError::invalid("checkpoint", format!("no metadata '{key}'")))
    }
}

/// Writes `ckpt` to `path` atomically.
pub(crate) fn save(path: &Path, ckpt: &Checkpoint) -> Result<()> {
    let bytes: Vec<Vec<u8>> =
        ckpt.tensors.values().map(|t| t.data().iter().flat_map(|v| v.to_le_bytes()).collect()).collect();
    let views = ckpt
        .tensors
        .iter()
        .zip(&bytes)
        .map(|((name, t), b)| {
            TensorView::new(Dtype::F32, t.shape().to_vec(), b)
                .map(|v| (name.clone(), v))
                .map_err(|e| TrainError::safetensors(path, format!("tensor '{name}'"), e))
        })
        .collect::<Result<Vec<_>>>()?;
    let meta: HashMap<String, String> = ckpt.metadata.clone().into_iter().collect();
    let data =
        safetensors::serialize(views, Some(meta)).map_err(|e| TrainError::safetensors(path, "cannot serialise", e))?;
    Ok(kitti::write_atomic(path, &data)?)
}

/// Reads a checkpoint written by `save` (or any f32 safetensors file).
pub fn load(path: &Path) -> Result<Checkpoint> {
    let bytes = std::fs::read(path).map_err(|e| TrainError::io(path, "cannot read checkpoint", e))?;
    let st = SafeTensors::deserialize(&bytes)
        .map_err(|e| TrainError::safetensors(path, "not a valid safetensors checkpoint (truncated or corrupt?)", e))?;
    let (_, header) = SafeTensors::read_metadata(&bytes).map_err(|e| TrainError::safetensors(path, "bad header", e))?;
    let mut ckpt = Checkpoint::default();
    if let Some(m) = header.metadata() {
        ckpt.metadata = m.iter().map(|(k, v)| (k.clone(), v.clone())).collect();
    }
    for (name, view) in st.tensors() {
        if view.dtype() != Dtype::F32 {
            return Err(TrainError::file(path, format!("tensor '{name}' is {:?}, expected F32", view.dtype())));
        }
        let data: Vec<f32> = view.data().chunks_exact(4).map(|b| f32::from_le_bytes(b.try_into().unwrap())).collect();
        let t = Tensor::new(data, view.shape()).with_context(|| format!("{}: tensor '{name}'", path.display()))?;
        ckpt.tensors.insert(name, t);
    }
    Ok(ckpt)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn temp(name: &str) -> kitti::TempDir {
        kitti::TempDir::new(&format!("ckpt-{name}")).unwrap()
    }

    #[test]
    fn round_trip_keeps_names_shapes_values_and_metadata() {
        let mut c = Checkpoint::default();
        c.tensors.insert(
            "encoder.0.kpconv.weights".into(),
            Tensor::new(vec![1.5, -2.0, 3.25, 0.0, 1e-30, -7.0], &[1, 2, 3]).unwrap(),
        );
        c.tensors.insert("sem_head.bias".into(), Tensor::new(vec![0.1], &[1]).unwrap());
        c.metadata.insert("step".into(), "42".into());
        let dir = temp("rt");
        let p = dir.join("x.safetensors");
        save(&p, &c).unwrap();
        let back = load(&p).unwrap();
        assert_eq!(back.tensors.len(), 2);
        assert_eq!(back.tensor("encoder.0.kpconv.weights").unwrap(), c.tensor("encoder.0.kpconv.weights").unwrap());
        assert_eq!(back.meta("step").unwrap(), "42");
        assert!(back.tensor("nope").unwrap_err().to_string().contains("nope"));
    }

    #[test]
    fn truncated_files_are_clear_errors() {
        let mut c = Checkpoint::default();
        c.tensors.insert("w".into(), Tensor::new(vec![1.0; 100], &[10, 10]).unwrap());
        let dir = temp("trunc");
        let p = dir.join("x.safetensors");
        save(&p, &c).unwrap();
        let bytes = std::fs::read(&p).unwrap();
        std::fs::write(&p, &bytes[..bytes.len() - 10]).unwrap();
        let e = load(&p).unwrap_err().to_string();
        assert!(e.contains("x.safetensors") && e.contains("truncated or corrupt"), "{e}");
    }
}
