//! The parameter store: every tensor of a model under a stable, descriptive name
//! (`encoder.3.kpconv.weights`, `sem_head.mlp.bias`, `encoder.0.bn.running_mean`), in creation order.
//!
//! Trainable tensors become tape leaves at each step ([`ParamStore::bind`]); buffers (batch-norm
//! running statistics, kernel points) are saved and loaded with the weights but never get a gradient.
//! Checkpoints (safetensors, in `train`) are written from [`ParamStore::named_tensors`] and read back with
//! [`ParamStore::load_named`], which refuses missing, unknown or mis-shaped tensors.

use autograd::{Error, Float, Gradients, Result, Tape, Tensor, Var};
use std::collections::HashMap;

/// Whether a stored tensor is optimised or only carried along.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Role {
    /// Gets a gradient and an optimiser update.
    Trainable,
    /// Saved and loaded, never differentiated (running statistics, kernel points).
    Buffer,
}

/// The index of a tensor in its [`ParamStore`].
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct ParamId(pub(crate) usize);

/// One stored tensor.
#[derive(Clone, Debug)]
pub struct Param<T: Float> {
    /// Its unique name.
    pub name: String,
    /// Its value.
    pub value: Tensor<T>,
    /// Trainable or buffer.
    pub role: Role,
}

/// All tensors of a model, by name and by [`ParamId`].
#[derive(Clone, Debug, Default)]
pub struct ParamStore<T: Float> {
    params: Vec<Param<T>>,
    index: HashMap<String, usize>,
}

impl<T: Float> ParamStore<T> {
    /// An empty store.
    pub(crate) fn new() -> Self {
        ParamStore { params: Vec::new(), index: HashMap::new() }
    }

    /// Adds a tensor; a name used twice is an error.
    pub(crate) fn add(&mut self, name: impl Into<String>, value: Tensor<T>, role: Role) -> Result<ParamId> {
        let name = name.into();
        if self.index.contains_key(&name) {
            return Err(Error::new("ParamStore::add", format!("duplicate name {name}")));
        }
        self.index.insert(name.clone(), self.params.len());
        self.params.push(Param { name, value, role });
        Ok(ParamId(self.params.len() - 1))
    }

    /// Number of stored tensors (trainable and buffers).
    pub(crate) fn len(&self) -> usize {
        self.params.len()
    }

    /// The id of the tensor called `name`.
    pub fn id(&self, name: &str) -> Option<ParamId> {
        self.index.get(name).map(|&i| ParamId(i))
    }

    /// The stored tensor `id`.
    pub fn get(&self, id: ParamId) -> &Param<T> {
        &self.params[id.0]
    }

    /// The value of `id`.
    pub fn value(&self, id: ParamId) -> &Tensor<T> {
        &self.params[id.0].value
    }

    /// The value of `id`, to update in place (the optimiser); keep its shape.
    pub fn value_mut(&mut self, id: ParamId) -> &mut Tensor<T> {
        &mut self.params[id.0].value
    }

    /// All tensors in creation order, with their ids.
    pub fn iter(&self) -> impl Iterator<Item = (ParamId, &Param<T>)> {
        self.params.iter().enumerate().map(|(i, p)| (ParamId(i), p))
    }

    /// Ids of the trainable tensors, in creation order.
    pub fn trainable(&self) -> Vec<ParamId> {
        self.iter().filter(|(_, p)| p.role == Role::Trainable).map(|(id, _)| id).collect()
    }

    /// Replaces the value of `id` by a tensor of the same shape.
    pub fn set(&mut self, id: ParamId, value: Tensor<T>) -> Result<()> {
        let p = &mut self.params[id.0];
        if p.value.shape() != value.shape() {
            return Err(Error::new(
                format!("ParamStore::set {}", p.name),
                format!("shape {:?} does not match the stored {:?}", value.shape(), p.value.shape()),
            ));
        }
        p.value = value;
        Ok(())
    }

    /// Number of trainable scalars (the model's parameter count).
    pub(crate) fn num_trainable(&self) -> usize {
        self.count(Role::Trainable)
    }

    /// Number of buffer scalars.
    pub fn num_buffer(&self) -> usize {
        self.count(Role::Buffer)
    }

    fn count(&self, role: Role) -> usize {
        self.params.iter().filter(|p| p.role == role).map(|p| p.value.numel()).sum()
    }

    /// Every tensor (trainable and buffers) with its name, in creation order: what a checkpoint saves.
    pub fn named_tensors(&self) -> Vec<(&str, &Tensor<T>)> {
        self.params.iter().map(|p| (p.name.as_str(), &p.value)).collect()
    }

    /// Replaces every tensor from `(name, tensor)` pairs: each stored name exactly once, with its shape.
    /// On error nothing is changed; the message names the tensor.
    pub fn load_named(&mut self, tensors: impl IntoIterator<Item = (String, Tensor<T>)>) -> Result<()> {
        const OP: &str = "ParamStore::load_named";
        let mut new: Vec<Option<Tensor<T>>> = vec![None; self.params.len()];
        for (name, t) in tensors {
            let Some(&i) = self.index.get(&name) else {
                return Err(Error::new(OP, format!("unknown tensor {name}")));
            };
            if t.shape() != self.params[i].value.shape() {
                return Err(Error::new(
                    OP,
                    format!("{name} has shape {:?}, the model expects {:?}", t.shape(), self.params[i].value.shape()),
                ));
            }
            if new[i].replace(t).is_some() {
                return Err(Error::new(OP, format!("tensor {name} given twice")));
            }
        }
        if let Some(i) = new.iter().position(Option::is_none) {
            return Err(Error::new(OP, format!("missing tensor {}", self.params[i].name)));
        }
        for (p, t) in self.params.iter_mut().zip(new) {
            p.value = t.expect("checked above");
        }
        Ok(())
    }

    /// The same store with the elements converted to another float type.
    pub(crate) fn cast<U: Float>(&self) -> ParamStore<U> {
        ParamStore {
            params: self
                .params
                .iter()
                .map(|p| Param { name: p.name.clone(), value: p.value.cast(), role: p.role })
                .collect(),
            index: self.index.clone(),
        }
    }

    /// Values for one forward pass: trainable tensors become leaves of `tape` (constants without a
    /// tape), buffers are always constants.
    pub fn bind(&self, tape: Option<&Tape<T>>) -> Bound<T> {
        Bound {
            vars: self
                .params
                .iter()
                .map(|p| match (tape, p.role) {
                    (Some(t), Role::Trainable) => t.leaf(p.value.clone()),
                    _ => Var::constant(p.value.clone()),
                })
                .collect(),
        }
    }
}

/// The values of a store's tensors for one forward pass, by [`ParamId`].
#[derive(Clone, Debug)]
pub struct Bound<T: Float> {
    vars: Vec<Var<T>>,
}

impl<T: Float> Bound<T> {
    /// Values given explicitly (e.g. leaves of a gradient check); one per stored tensor, same shapes.
    pub fn from_vars(store: &ParamStore<T>, vars: Vec<Var<T>>) -> Result<Self> {
        if vars.len() != store.len() {
            return Err(Error::new(
                "Bound::from_vars",
                format!("{} values for {} stored tensors", vars.len(), store.len()),
            ));
        }
        for ((_, p), v) in store.iter().zip(&vars) {
            if v.shape() != p.value.shape() {
                return Err(Error::shapes(&format!("Bound::from_vars {}", p.name), p.value.shape(), v.shape()));
            }
        }
        Ok(Bound { vars })
    }

    /// The value of `id`.
    pub(crate) fn get(&self, id: ParamId) -> &Var<T> {
        &self.vars[id.0]
    }

    /// The gradient of each trainable tensor after `backward` (zeros where none reached it), in the
    /// order of [`ParamStore::trainable`].
    pub fn gradients(&self, store: &ParamStore<T>, grads: &Gradients<T>) -> Vec<(ParamId, Tensor<T>)> {
        store.trainable().into_iter().map(|id| (id, grads.get_or_zeros(&self.vars[id.0]))).collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn store() -> ParamStore<f32> {
        let mut s = ParamStore::new();
        s.add("a.weight", Tensor::ones(&[2, 3]), Role::Trainable).unwrap();
        s.add("a.bn.running_mean", Tensor::zeros(&[3]), Role::Buffer).unwrap();
        s
    }

    #[test]
    fn names_counts_and_binding() {
        let mut s = store();
        assert!(s.add("a.weight", Tensor::ones(&[1]), Role::Trainable).is_err());
        assert_eq!((s.num_trainable(), s.num_buffer()), (6, 3));
        let tape = Tape::new();
        let b = s.bind(Some(&tape));
        let (w, m) = (s.id("a.weight").unwrap(), s.id("a.bn.running_mean").unwrap());
        assert!(b.get(w).requires_grad() && !b.get(m).requires_grad());
        let loss = b.get(w).sum();
        let g = tape.backward(&loss).unwrap();
        let grads = b.gradients(&s, &g);
        assert_eq!(grads.len(), 1);
        assert_eq!(grads[0].1.data(), &[1.0; 6]);
        assert!(s.set(w, Tensor::zeros(&[3, 2])).unwrap_err().to_string().contains("a.weight"));
    }

    #[test]
    fn load_round_trip_and_errors() {
        let mut s = store();
        let saved: Vec<(String, Tensor<f32>)> =
            s.named_tensors().into_iter().map(|(n, t)| (n.to_string(), t.map(|v| v + 1.0))).collect();
        s.load_named(saved.clone()).unwrap();
        assert_eq!(s.value(ParamId(1)).data(), &[1.0; 3]);
        let e = s.load_named(saved[..1].to_vec()).unwrap_err().to_string();
        assert!(e.contains("missing tensor a.bn.running_mean"), "{e}");
        let mut bad = saved.clone();
        bad[0].1 = Tensor::zeros(&[6]);
        let e = s.load_named(bad).unwrap_err().to_string();
        assert!(e.contains("a.weight") && e.contains("[6]"), "{e}");
        let mut unknown = saved;
        unknown.push(("b".into(), Tensor::zeros(&[1])));
        assert!(s.load_named(unknown).unwrap_err().to_string().contains("unknown tensor b"));
    }
}
