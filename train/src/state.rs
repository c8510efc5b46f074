//! The state of a training run and its checkpoint file: the network's tensors under their own names
//! (`encoder.3.kpconv.weights`, `encoder.0.bn.running_mean`), the optimiser state under
//! `optim.<kind>.<parameter name>`, and metadata (format, step, seed, resolved config, dataset statistics,
//! best PQ, scores). The data pipeline's randomness is a function of (seed, step) (see `data::loader`), so
//! the step *is* the generator state: `data_rng` in the metadata records that.

use crate::checkpoint::{self, Checkpoint};
use crate::config::{OptimizerKind, TrainConfig};
use crate::data::DatasetStats;
use crate::error::{Context, Result, TrainError};
use crate::network::{with_network, NetworkJob, TrainNetwork};
use crate::optim::{clip_grad_values, Adam, Optimizer, Sgd};
use autograd::Tensor;
use model::config::Arch;
use model::network::{in_encoder, in_instance_branch};
use model::{PanosterK, ParamId, ParamStore};
use std::path::Path;

/// Name of the checkpoint written regularly, at the end and on Ctrl-C.
pub const LAST: &str = "last.safetensors";
/// Name of the checkpoint with the best validation PQ so far.
pub(crate) const BEST: &str = "best.safetensors";

/// Everything that changes during training (of PanosterK unless said otherwise).
pub struct TrainState<M: TrainNetwork = PanosterK<f32>> {
    /// The network (weights and batch-norm statistics).
    pub model: M,
    /// The optimiser and its per-parameter state.
    pub optimizer: Box<dyn Optimizer + Send + Sync>,
    /// Steps completed.
    pub step: u64,
    /// Best validation PQ so far and the step it was reached at.
    pub(crate) best: Option<(f64, u64)>,
}

/// A fresh optimiser of the configured kind for the trainable tensors of `params`.
pub(crate) fn new_optimizer(cfg: &TrainConfig, params: &ParamStore<f32>) -> Box<dyn Optimizer + Send + Sync> {
    let ids = params.trainable();
    let (instance_scale, encoder_scale) = (cfg.optim.instance_lr_scale as f32, cfg.optim.encoder_lr_scale as f32);
    let scale_of = |name: &str| match name {
        n if in_instance_branch(n) => instance_scale,
        n if in_encoder(n) => encoder_scale,
        _ => 1.0,
    };
    let scales: Vec<f32> = ids.iter().map(|&id| scale_of(&params.get(id).name)).collect();
    match cfg.optim.optimizer {
        OptimizerKind::Sgd => {
            Box::new(Sgd::new(ids.len(), cfg.optim.momentum, cfg.optim.weight_decay).with_lr_scales(scales))
        }
        OptimizerKind::Adam => {
            let shapes: Vec<Vec<usize>> = ids.iter().map(|&id| params.value(id).shape().to_vec()).collect();
            Box::new(Adam::new(&shapes, cfg.optim.weight_decay).with_lr_scales(scales))
        }
    }
}

impl<M: TrainNetwork> TrainState<M> {
    /// A freshly initialised network (seeded by `cfg.run.seed`) and optimiser at step 0.
    pub fn new(cfg: &TrainConfig) -> Result<Self> {
        let model = M::from_config(cfg)?;
        let optimizer = new_optimizer(cfg, model.params());
        Ok(TrainState { model, optimizer, step: 0, best: None })
    }

    /// The checkpoint of this state.
    pub fn to_checkpoint(
        &self,
        cfg: &TrainConfig,
        stats: &DatasetStats,
        scores: Option<&serde_json::Value>,
    ) -> Result<Checkpoint> {
        let mut c = Checkpoint::default();
        for (name, t) in self.model.params().named_tensors() {
            c.tensors.insert(name.to_string(), t.clone());
        }
        let names = trainable_names(&self.model);
        for (kind, tensors) in self.optimizer.state() {
            for (i, t) in tensors.into_iter().enumerate() {
                let key = optim_key(&kind, &names, i, self.optimizer_len(&kind));
                c.tensors.insert(key, t);
            }
        }
        let m = &mut c.metadata;
        m.insert("format".into(), M::FORMAT.into());
        m.insert("step".into(), self.step.to_string());
        m.insert("seed".into(), cfg.run.seed.to_string());
        m.insert("data_rng".into(), "ChaCha8 seeded by (seed, step): see train::data::loader".into());
        m.insert("config".into(), cfg.to_toml()?);
        m.insert(
            "dataset_stats".into(),
            serde_json::to_string(stats).map_err(|e| TrainError::json("dataset_stats metadata", e))?,
        );
        if let Some((pq, step)) = self.best {
            m.insert("best_pq".into(), format!("{pq}"));
            m.insert("best_step".into(), step.to_string());
        }
        if let Some(s) = scores {
            m.insert("scores".into(), s.to_string());
        }
        m.insert("parameters".into(), self.model.num_parameters().to_string());
        Ok(c)
    }

    fn optimizer_len(&self, kind: &str) -> usize {
        self.optimizer.state().into_iter().find(|(k, _)| k == kind).map_or(0, |(_, v)| v.len())
    }

    /// Writes the checkpoint of this state to `path` atomically.
    pub(crate) fn save(
        &self,
        path: &Path,
        cfg: &TrainConfig,
        stats: &DatasetStats,
        scores: Option<&serde_json::Value>,
    ) -> Result<()> {
        checkpoint::save(path, &self.to_checkpoint(cfg, stats, scores)?)
    }

    /// Restores a state saved by `TrainState::save` for the run configured by `cfg` (same architecture and
    /// optimiser). Errors name the file and the tensor.
    pub fn load(path: &Path, cfg: &TrainConfig) -> Result<(Self, DatasetStats)> {
        let c = checkpoint::load(path)?;
        let file = path.display();
        check_format(&c, path, M::FORMAT)?;
        let mut state = TrainState::<M>::new(cfg)?;
        let (model_tensors, optim_tensors): (Vec<_>, Vec<_>) =
            c.tensors.iter().map(|(k, t)| (k.clone(), t.clone())).partition(|(k, _)| !k.starts_with("optim."));
        state.model.params_mut().load_named(model_tensors).with_context(|| file.to_string())?;
        let names = trainable_names(&state.model);
        let mut restored = Vec::new();
        for (kind, tensors) in state.optimizer.state() {
            let n = tensors.len();
            let mut v = Vec::with_capacity(n);
            for i in 0..n {
                let key = optim_key(&kind, &names, i, n);
                let t = optim_tensors.iter().find(|(k, _)| *k == key).map(|(_, t)| t.clone()).ok_or_else(|| {
                    TrainError::file(path, format!("no optimiser tensor '{key}' (saved with another optimiser?)"))
                })?;
                v.push(t);
            }
            restored.push((kind, v));
        }
        state.optimizer.load_state(restored).with_context(|| file.to_string())?;
        state.step = step_of(&c, path)?;
        if let (Ok(pq), Ok(step)) = (c.meta("best_pq"), c.meta("best_step")) {
            let pq: f64 = pq.parse().map_err(|e| TrainError::parse(format!("{file}: bad best_pq"), e))?;
            let step: u64 = step.parse().map_err(|e| TrainError::parse(format!("{file}: bad best_step"), e))?;
            state.best = Some((pq, step));
        }
        let stats = stats_of(&c, path)?;
        Ok((state, stats))
    }

    /// Values of the trainable tensors, in the order of `ParamStore::trainable`.
    pub fn trainable_values(&self) -> Vec<(ParamId, Tensor<f32>)> {
        trainable_values(self.model.params())
    }
}

/// The trainable tensors of `store` with their ids, in the order the optimiser sees them.
pub(crate) fn trainable_values(store: &ParamStore<f32>) -> Vec<(ParamId, Tensor<f32>)> {
    store.trainable().into_iter().map(|id| (id, store.value(id).clone())).collect()
}

/// The update every architecture shares: gradient values clipped to `optim.grad_clip`, one optimiser step
/// at the learning rate of `steps_done` (steps completed before this one), the new values written into
/// `store`. Returns the number of clipped values and the learning rate used.
pub(crate) fn apply_gradients(
    store: &mut ParamStore<f32>,
    optimizer: &mut (dyn Optimizer + Send + Sync),
    grads: &mut [Tensor<f32>],
    cfg: &TrainConfig,
    steps_done: u64,
) -> Result<(usize, f64)> {
    let clipped = clip_grad_values(grads, cfg.optim.grad_clip as f32);
    let lr = cfg.lr_at(steps_done);
    // The values are moved out of the store, not cloned: a clone shares the storage, and the optimiser's
    // writes would then copy every parameter (copy on write) at every step.
    let ids = store.trainable();
    let mut values: Vec<Tensor<f32>> =
        ids.iter().map(|&id| std::mem::replace(store.value_mut(id), Tensor::zeros(&[0]))).collect();
    let stepped = optimizer.step(lr, &mut values, grads);
    for (&id, v) in ids.iter().zip(values) {
        *store.value_mut(id) = v;
    }
    stepped?;
    Ok((clipped, lr))
}

/// Loads the network tensors of the training checkpoint at `path` (of the same architecture as `model`)
/// into `model`; optimiser state and metadata are ignored.
pub(crate) fn init_weights_from<M: TrainNetwork>(path: &Path, model: &mut M) -> Result<()> {
    let c = checkpoint::load(path)?;
    if let Some(other) = c.metadata.get("format").filter(|f| *f != M::FORMAT) {
        let name = network_of_format(other).unwrap_or("another network");
        return Err(TrainError::file(
            path,
            format!(
                "a checkpoint of {name} (format '{other}'), and this run trains {}: --init-from needs a \
                 checkpoint of the same network (a run of a {} preset)",
                M::NAME,
                M::NAME
            ),
        )
        .within("--init-from"));
    }
    check_format(&c, path, M::FORMAT).context("--init-from")?;
    let tensors: Vec<(String, Tensor<f32>)> = c.tensors.into_iter().filter(|(k, _)| !k.starts_with("optim.")).collect();
    for (name, t) in &tensors {
        let Some(id) = model.params().id(name) else { continue };
        let want = model.params().value(id).shape();
        if t.shape() == want {
            continue;
        }
        let why = if name.starts_with(SEMANTIC_HEAD) {
            format!("a network of another class count (this run has {})", model::loss::NUM_CLASSES)
        } else {
            "a network of another size (another preset or [model] table)".into()
        };
        return Err(TrainError::file(
            path,
            format!("tensor '{name}' has shape {:?} where this network's has {want:?}: {why}", t.shape()),
        )
        .within("--init-from"));
    }
    model.params_mut().load_named(tensors).with_context(|| format!("--init-from {}", path.display()))
}

/// Name prefix of the semantic head's tensors (the class count is its output size), in both networks.
const SEMANTIC_HEAD: &str = "sem_head.";

/// The network whose checkpoints have `format` (`PanosterK`, `PanosterS`), if any.
fn network_of_format(format: &str) -> Option<&'static str> {
    struct Named;
    impl NetworkJob for Named {
        type Output = (&'static str, &'static str);
        fn run<M: TrainNetwork>(self) -> Self::Output {
            (M::NAME, M::FORMAT)
        }
    }
    [Arch::Kpconv, Arch::Salsanext]
        .into_iter()
        .map(|a| with_network(a, Named))
        .find(|(_, f)| *f == format)
        .map(|(n, _)| n)
}

/// The `format` metadata of checkpoint `c` (read from `path`): an error naming the file unless `expected`.
fn check_format(c: &Checkpoint, path: &Path, expected: &str) -> Result<()> {
    match c.metadata.get("format").map(String::as_str) {
        Some(f) if f == expected => Ok(()),
        Some(f) => Err(TrainError::file(path, format!("checkpoint format '{f}', expected '{expected}'"))),
        None => Err(TrainError::file(path, "not a panoster training checkpoint (no 'format' metadata)")),
    }
}

fn stats_of(c: &Checkpoint, path: &Path) -> Result<DatasetStats> {
    serde_json::from_str(c.meta("dataset_stats")?)
        .map_err(|e| TrainError::json(format!("{}: bad dataset_stats metadata", path.display()), e))
}

fn trainable_names<M: TrainNetwork>(model: &M) -> Vec<String> {
    let p = model.params();
    p.trainable().into_iter().map(|id| p.get(id).name.clone()).collect()
}

/// `optim.<kind>.<parameter name>` for per-parameter state, `optim.<kind>.<i>` for anything else.
fn optim_key(kind: &str, names: &[String], i: usize, len: usize) -> String {
    if len == names.len() {
        format!("optim.{kind}.{}", names[i])
    } else {
        format!("optim.{kind}.{i}")
    }
}

/// The training config saved in checkpoint `c` (read from `path`).
pub(crate) fn config_of(c: &Checkpoint, path: &Path) -> Result<TrainConfig> {
    TrainConfig::from_toml(c.meta("config").with_context(|| path.display().to_string())?, path)
}

/// A trained network read from checkpoint `c` (loaded from `path`) for inference: the network, the config
/// it was trained with, the dataset statistics (PanosterK's pyramid needs its neighbour limits) and the step.
pub(crate) fn load_for_inference<M: TrainNetwork>(
    c: Checkpoint,
    path: &Path,
) -> Result<(M, TrainConfig, DatasetStats, u64)> {
    check_format(&c, path, M::FORMAT)?;
    let cfg = config_of(&c, path)?;
    let stats = stats_of(&c, path)?;
    let step = step_of(&c, path)?;
    let mut model = M::from_config(&cfg)?;
    let tensors = c.tensors.into_iter().filter(|(k, _)| !k.starts_with("optim."));
    model.params_mut().load_named(tensors).with_context(|| path.display().to_string())?;
    Ok((model, cfg, stats, step))
}

/// The `step` metadata of a checkpoint: missing or unparsable is an error naming the file (never step 0).
fn step_of(c: &Checkpoint, path: &Path) -> Result<u64> {
    let text = c.meta("step").with_context(|| path.display().to_string())?;
    text.parse().map_err(|e| TrainError::parse(format!("{}: bad step metadata {text:?}", path.display()), e))
}

#[cfg(test)]
mod tests {
    use super::*;
    use model::{Network, PanosterS};

    /// The optimiser writes into the store's own buffers: a copy on write would move every parameter.
    #[test]
    fn the_update_changes_the_parameters_in_place() {
        let cfg = TrainConfig::preset("tiny").unwrap();
        let mut state: TrainState = TrainState::new(&cfg).unwrap();
        let store = state.model.params_mut();
        let ids = store.trainable();
        let before: Vec<(*const f32, f32)> =
            ids.iter().map(|&id| (store.value(id).data().as_ptr(), store.value(id).data()[0])).collect();
        let mut grads: Vec<Tensor<f32>> = ids.iter().map(|&id| Tensor::ones(store.value(id).shape())).collect();
        for step in 0..2 {
            apply_gradients(store, state.optimizer.as_mut(), &mut grads, &cfg, step).unwrap();
        }
        for (&id, (ptr, v0)) in ids.iter().zip(before) {
            let t = store.value(id);
            assert_eq!(t.data().as_ptr(), ptr, "{} was copied, not updated in place", store.get(id).name);
            assert_ne!(t.data()[0], v0, "{} did not move", store.get(id).name);
        }
    }

    /// `optim.instance_lr_scale` moves the instance decoder and head only: one step at scale 0.5 against
    /// one at 1 leaves every other tensor on the same bits and every instance tensor elsewhere.
    #[test]
    fn the_instance_lr_scale_applies_to_the_instance_branch_only() {
        let step_once = |scale: f64| {
            let mut cfg = TrainConfig::preset("tiny").unwrap();
            cfg.optim.instance_lr_scale = scale;
            let mut state: TrainState = TrainState::new(&cfg).unwrap();
            let store = state.model.params_mut();
            let mut grads: Vec<Tensor<f32>> =
                store.trainable().iter().map(|&id| Tensor::ones(store.value(id).shape())).collect();
            apply_gradients(store, state.optimizer.as_mut(), &mut grads, &cfg, 0).unwrap();
            store
                .trainable()
                .iter()
                .map(|&id| (store.get(id).name.clone(), store.value(id).clone()))
                .collect::<Vec<_>>()
        };
        let (one, half) = (step_once(1.0), step_once(0.5));
        let mut instance = 0;
        for ((name, a), (_, b)) in one.iter().zip(&half) {
            if in_instance_branch(name) {
                instance += 1;
                assert_ne!(a.data(), b.data(), "{name} took the same step at half the rate");
            } else {
                assert_eq!(a.data(), b.data(), "{name} is not in the instance branch but moved differently");
            }
        }
        assert!(instance > 4 && instance < one.len() / 2, "{instance} of {} tensors in the instance branch", one.len());
    }

    /// `optim.encoder_lr_scale = 0` freezes the encoder's weights and nothing else: after one step every
    /// `encoder.*` tensor keeps its bits and every other tensor moved.
    #[test]
    fn an_encoder_lr_scale_of_0_freezes_the_encoder_only() {
        let mut cfg = TrainConfig::preset("tiny").unwrap();
        cfg.optim.encoder_lr_scale = 0.0;
        let mut state: TrainState = TrainState::new(&cfg).unwrap();
        let store = state.model.params_mut();
        let before: Vec<(String, Tensor<f32>)> =
            store.trainable().iter().map(|&id| (store.get(id).name.clone(), store.value(id).clone())).collect();
        let mut grads: Vec<Tensor<f32>> =
            store.trainable().iter().map(|&id| Tensor::ones(store.value(id).shape())).collect();
        apply_gradients(store, state.optimizer.as_mut(), &mut grads, &cfg, 0).unwrap();
        let mut frozen = 0;
        for (&id, (name, b)) in store.trainable().iter().zip(&before) {
            if in_encoder(name) {
                frozen += 1;
                assert_eq!(store.value(id).data(), b.data(), "{name} is in the encoder but moved");
            } else {
                assert_ne!(store.value(id).data(), b.data(), "{name} is not in the encoder but did not move");
            }
        }
        assert!(frozen > 4 && frozen < before.len(), "{frozen} of {} tensors in the encoder", before.len());
    }

    /// `--init-from` refuses a checkpoint whose semantic head has another class count, naming the tensor,
    /// and a checkpoint of the other network, naming both networks.
    #[test]
    fn init_from_refuses_another_class_count_or_network_by_name() {
        let dir = kitti::TempDir::new("state-init-from").unwrap();
        let cfg = TrainConfig::preset("tiny").unwrap();
        let stats = DatasetStats::uniform(vec![8; cfg.kpconv().unwrap().layers()], 1.0);
        let mut model = TrainState::<PanosterK<f32>>::new(&cfg).unwrap().model;
        let mut c = TrainState::<PanosterK<f32>>::new(&cfg).unwrap().to_checkpoint(&cfg, &stats, None).unwrap();
        let good = dir.join("good.safetensors");
        checkpoint::save(&good, &c).unwrap();
        init_weights_from(&good, &mut model).unwrap();
        let head = c.tensors["sem_head.out.weight"].shape().to_vec();
        let classes = head[1] + 1;
        c.tensors.insert("sem_head.out.weight".into(), Tensor::zeros(&[head[0], classes]));
        c.tensors.insert("sem_head.out.bias".into(), Tensor::zeros(&[classes]));
        let other_classes = dir.join("classes.safetensors");
        checkpoint::save(&other_classes, &c).unwrap();
        let e = init_weights_from(&other_classes, &mut model).unwrap_err().to_string();
        assert!(e.starts_with("--init-from") && e.contains("classes.safetensors"), "{e}");
        assert!(e.contains("'sem_head.out.") && e.contains("another class count (this run has 19)"), "{e}");
        let s_cfg = TrainConfig::preset("tiny-s").unwrap();
        let s = TrainState::<PanosterS<f32>>::new(&s_cfg).unwrap().to_checkpoint(&s_cfg, &stats, None).unwrap();
        let other_network = dir.join("s.safetensors");
        checkpoint::save(&other_network, &s).unwrap();
        let e = init_weights_from(&other_network, &mut model).unwrap_err().to_string();
        assert!(e.contains("s.safetensors") && e.contains("a checkpoint of PanosterS"), "{e}");
        assert!(e.contains("this run trains PanosterK"), "{e}");
    }

    #[test]
    fn an_unparsable_or_missing_step_is_an_error_naming_the_file() {
        let dir = kitti::TempDir::new("state-step").unwrap();
        let path = dir.join("bad.safetensors");
        let cfg = TrainConfig::preset("tiny").unwrap();
        let stats = DatasetStats::uniform(vec![8; cfg.kpconv().unwrap().layers()], 1.0);
        let mut c = TrainState::<PanosterK<f32>>::new(&cfg).unwrap().to_checkpoint(&cfg, &stats, None).unwrap();
        c.metadata.insert("step".into(), "12x".into());
        checkpoint::save(&path, &c).unwrap();
        let infer =
            |p: &Path| load_for_inference::<PanosterK<f32>>(checkpoint::load(p).unwrap(), p).err().unwrap().to_string();
        for e in [infer(&path), TrainState::<PanosterK<f32>>::load(&path, &cfg).err().unwrap().to_string()] {
            assert!(e.contains("bad.safetensors") && e.contains("12x"), "{e}");
        }
        c.metadata.remove("step");
        checkpoint::save(&path, &c).unwrap();
        let e = infer(&path);
        assert!(e.contains("bad.safetensors") && e.contains("step"), "{e}");
    }
}
