//! The reverse-mode tape: nodes in creation order, each with the boxed backward of the op that made it.
//!
//! Creation order is a topological order (an op's inputs exist before it), so `backward` walks the
//! nodes from the loss down to 0, handing each node's upstream gradient to its backward and
//! *accumulating* (never overwriting) into its inputs' gradients. A node's gradient is freed as soon as
//! its backward has run; only leaves keep theirs. `backward` consumes the nodes, so after a step the tape
//! holds nothing and its saved tensors are freed.

use crate::element::Float;
use crate::error::{Error, Result};
use crate::op_profile;
use crate::tensor::Tensor;
use crate::var::Var;
use std::cell::RefCell;
use std::collections::HashMap;
use std::rc::Rc;

/// The backward of one op: given the gradient of its output and which inputs need a gradient, returns
/// one gradient per input (same shapes as the inputs; `None` where not needed or zero).
pub(crate) type BackwardFn<T> = Box<dyn FnOnce(&Tensor<T>, &[bool]) -> Vec<Option<Tensor<T>>>>;

pub(crate) struct Node<T: Float> {
    pub(crate) op: &'static str,
    /// Node id of each input, `None` for constants.
    pub(crate) inputs: Vec<Option<usize>>,
    pub(crate) backward: Option<BackwardFn<T>>,
    pub(crate) shape: Vec<usize>,
    pub(crate) is_leaf: bool,
}

pub(crate) struct TapeInner<T: Float> {
    pub(crate) nodes: Vec<Node<T>>,
    pub(crate) generation: u64,
}

/// A tape for one training step. Cheap to clone (shared handle); not `Send` (one thread builds it).
pub struct Tape<T: Float> {
    pub(crate) inner: Rc<RefCell<TapeInner<T>>>,
}

impl<T: Float> Clone for Tape<T> {
    fn clone(&self) -> Self {
        Tape { inner: self.inner.clone() }
    }
}

impl<T: Float> Default for Tape<T> {
    fn default() -> Self {
        Self::new()
    }
}

/// The gradients `backward` returns: one per leaf that received any.
pub struct Gradients<T: Float> {
    by_node: HashMap<usize, Tensor<T>>,
    generation: u64,
}

impl<T: Float> Gradients<T> {
    /// The gradient of `leaf`, if it received one (a leaf the loss does not depend on gets none).
    pub fn get(&self, leaf: &Var<T>) -> Option<&Tensor<T>> {
        let r = leaf.node.as_ref()?;
        if r.generation != self.generation {
            return None;
        }
        self.by_node.get(&r.id)
    }

    /// The gradient of `leaf`, or zeros of its shape when it received none.
    pub fn get_or_zeros(&self, leaf: &Var<T>) -> Tensor<T> {
        self.get(leaf).cloned().unwrap_or_else(|| Tensor::zeros(leaf.shape()))
    }

    /// Number of leaves with a gradient.
    pub fn len(&self) -> usize {
        self.by_node.len()
    }

    /// True when no leaf received a gradient.
    pub fn is_empty(&self) -> bool {
        self.by_node.is_empty()
    }
}

impl<T: Float> Tape<T> {
    /// An empty tape.
    pub fn new() -> Self {
        Tape { inner: Rc::new(RefCell::new(TapeInner { nodes: Vec::new(), generation: 0 })) }
    }

    /// A leaf that asks for its gradient (a parameter or an input under test).
    pub fn leaf(&self, value: Tensor<T>) -> Var<T> {
        let id = self.push(Node {
            op: "leaf",
            inputs: Vec::new(),
            backward: None,
            shape: value.shape().to_vec(),
            is_leaf: true,
        });
        Var::with_node(value, self.clone(), id, self.generation())
    }

    /// Number of nodes currently recorded.
    pub fn len(&self) -> usize {
        self.inner.borrow().nodes.len()
    }

    /// True when nothing is recorded.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    pub(crate) fn generation(&self) -> u64 {
        self.inner.borrow().generation
    }

    pub(crate) fn push(&self, node: Node<T>) -> usize {
        let mut inner = self.inner.borrow_mut();
        inner.nodes.push(node);
        inner.nodes.len() - 1
    }

    pub(crate) fn same(&self, other: &Tape<T>) -> bool {
        Rc::ptr_eq(&self.inner, &other.inner)
    }

    /// Backpropagates from a scalar `loss` (seed gradient 1).
    pub fn backward(&self, loss: &Var<T>) -> Result<Gradients<T>> {
        if loss.value().numel() != 1 {
            return Err(Error::new(
                "backward",
                format!("loss must have one element, got shape {:?} (use backward_with for a seed)", loss.shape()),
            ));
        }
        self.backward_with(loss, Tensor::full(loss.shape(), T::ONE))
    }

    /// Backpropagates from `output` with the upstream gradient `seed` (same shape as `output`).
    /// Consumes the tape: afterwards it is empty and the vars recorded on it are stale.
    pub fn backward_with(&self, output: &Var<T>, seed: Tensor<T>) -> Result<Gradients<T>> {
        if seed.shape() != output.shape() {
            return Err(Error::shapes("backward_with (output vs seed)", output.shape(), seed.shape()));
        }
        let (mut nodes, generation) = {
            let mut inner = self.inner.borrow_mut();
            let nodes = std::mem::take(&mut inner.nodes);
            let g = inner.generation;
            inner.generation += 1;
            (nodes, g)
        };
        let mut by_node = HashMap::new();
        let Some(r) = output.node.as_ref() else {
            return Ok(Gradients { by_node, generation });
        };
        if !r.tape.same(self) || r.generation != generation {
            return Err(Error::new(
                "backward",
                "the output was not recorded on this tape (or the tape was already used)",
            ));
        }
        let mut grads: Vec<Option<Tensor<T>>> = (0..nodes.len()).map(|_| None).collect();
        grads[r.id] = Some(seed);
        for id in (0..=r.id).rev() {
            let Some(g) = grads[id].take() else { continue };
            let node = &mut nodes[id];
            if node.is_leaf {
                by_node.insert(id, g);
                continue;
            }
            let Some(backward) = node.backward.take() else {
                continue;
            };
            let needs: Vec<bool> = node.inputs.iter().map(|i| i.is_some()).collect();
            let started = op_profile::backward_started();
            let input_grads = backward(&g, &needs);
            drop(g);
            let (op, inputs) = (node.op, std::mem::take(&mut node.inputs));
            assert_eq!(input_grads.len(), inputs.len(), "backward of `{op}` returned a wrong number of gradients");
            for (input, ig) in inputs.iter().zip(input_grads) {
                let (Some(i), Some(ig)) = (input, ig) else {
                    continue;
                };
                assert_eq!(
                    ig.shape(),
                    nodes[*i].shape.as_slice(),
                    "backward of `{op}` returned a gradient of the wrong shape (a bug in that op)"
                );
                match &mut grads[*i] {
                    // `acc + ig` and `ig + acc` are the same bits; add into whichever needs no copy.
                    Some(acc) if !acc.is_unique() && ig.is_unique() => op_profile::section("tape accumulate", || {
                        let shared = std::mem::replace(acc, ig);
                        acc.add_assign(&shared);
                    }),
                    Some(acc) => op_profile::section("tape accumulate", || acc.add_assign(&ig)),
                    slot @ None => *slot = Some(ig),
                }
            }
            if let Some(t) = started {
                op_profile::backward_ran(op, t);
            }
        }
        drop(nodes);
        Ok(Gradients { by_node, generation })
    }
}
