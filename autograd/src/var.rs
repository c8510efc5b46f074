//! `Var`: a tensor value plus, when it needs a gradient, its node on a tape; and `record`, the one
//! entry point through which every op (built-in or custom) puts itself on the tape.

use crate::element::Float;
use crate::error::{Error, Result};
use crate::grad_mode::is_grad_enabled;
use crate::tape::{Node, Tape};
use crate::tensor::Tensor;

pub(crate) struct NodeRef<T: Float> {
    pub(crate) tape: Tape<T>,
    pub(crate) id: usize,
    pub(crate) generation: u64,
}

impl<T: Float> Clone for NodeRef<T> {
    fn clone(&self) -> Self {
        NodeRef { tape: self.tape.clone(), id: self.id, generation: self.generation }
    }
}

/// A value in a computation: a [`Tensor`] and, if it depends on a leaf that wants a gradient, the
/// tape node that will receive its gradient. Cloning is cheap (shared storage).
pub struct Var<T: Float> {
    value: Tensor<T>,
    pub(crate) node: Option<NodeRef<T>>,
}

impl<T: Float> Clone for Var<T> {
    fn clone(&self) -> Self {
        Var { value: self.value.clone(), node: self.node.clone() }
    }
}

impl<T: Float> std::fmt::Debug for Var<T> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "Var(shape {:?}, tracked {})", self.shape(), self.node.is_some())
    }
}

impl<T: Float> From<Tensor<T>> for Var<T> {
    fn from(t: Tensor<T>) -> Self {
        Var::constant(t)
    }
}

impl<T: Float> Var<T> {
    /// A value that needs no gradient (data, or a frozen parameter).
    pub fn constant(value: Tensor<T>) -> Self {
        Var { value, node: None }
    }

    pub(crate) fn with_node(value: Tensor<T>, tape: Tape<T>, id: usize, generation: u64) -> Self {
        Var { value, node: Some(NodeRef { tape, id, generation }) }
    }

    /// The value.
    pub fn value(&self) -> &Tensor<T> {
        &self.value
    }

    /// The shape of the value.
    pub fn shape(&self) -> &[usize] {
        self.value.shape()
    }

    /// True when a gradient will flow into this value.
    pub fn requires_grad(&self) -> bool {
        self.node.is_some()
    }

    /// The same value with the gradient stopped (the result is a constant).
    pub fn detach(&self) -> Var<T> {
        Var::constant(self.value.clone())
    }
}

/// True when an op over `inputs` would be recorded (grad mode on and some input needs a gradient).
/// Custom ops can skip preparing saved state when this is false.
pub fn is_recording<T: Float>(inputs: &[&Var<T>]) -> bool {
    is_grad_enabled() && inputs.iter().any(|v| v.node.is_some())
}

/// Records an op on the tape of its inputs and returns its output.
///
/// `value` is the op's forward result; `backward(grad_out, needs)` must return one entry per input: the
/// gradient with respect to that input (its shape), or `None` where `needs[i]` is false or the gradient is
/// zero. The closure should capture only what it needs (e.g. the output for `exp`, nothing for `add`).
/// When no input needs a gradient, or in no-grad mode, nothing is recorded and `backward` is dropped.
///
/// ```
/// use autograd::{record, Tape, Tensor, Var};
/// // y = 3x as a custom op.
/// fn triple(x: &Var<f64>) -> Var<f64> {
///     let y = x.value().map(|v| 3.0 * v);
///     record("triple", &[x], y, |g, _needs| vec![Some(g.map(|v| 3.0 * v))]).unwrap()
/// }
/// let tape = Tape::new();
/// let x = tape.leaf(Tensor::new(vec![1.0, 2.0], &[2]).unwrap());
/// let loss = triple(&x).sum();
/// let grads = tape.backward(&loss).unwrap();
/// assert_eq!(grads.get(&x).unwrap().data(), &[3.0, 3.0]);
/// ```
pub fn record<T, F>(op: &'static str, inputs: &[&Var<T>], value: Tensor<T>, backward: F) -> Result<Var<T>>
where
    T: Float,
    F: FnOnce(&Tensor<T>, &[bool]) -> Vec<Option<Tensor<T>>> + 'static,
{
    record_with(op, inputs, value, |_| backward)
}

/// The result of an op that is not recorded (no-grad mode or constant inputs), still charged to the
/// per-op timer so that an inference forward has a profile too.
fn untaped<T: Float>(op: &'static str, value: Tensor<T>) -> Var<T> {
    if crate::op_profile::enabled() {
        crate::op_profile::forward_recorded(op);
    }
    Var::constant(value)
}

/// [`record`] with the backward built by `make_backward(&value)` only when the op is recorded: whatever
/// the backward saves (inputs, the output, intermediate tensors) is prepared inside `make_backward`, so
/// no-grad mode and constant inputs cost nothing beyond the forward, by construction.
pub fn record_with<T, F, M>(op: &'static str, inputs: &[&Var<T>], value: Tensor<T>, make_backward: M) -> Result<Var<T>>
where
    T: Float,
    F: FnOnce(&Tensor<T>, &[bool]) -> Vec<Option<Tensor<T>>> + 'static,
    M: FnOnce(&Tensor<T>) -> F,
{
    if !is_grad_enabled() {
        return Ok(untaped(op, value));
    }
    let mut tape: Option<&Tape<T>> = None;
    for v in inputs {
        if let Some(r) = &v.node {
            if r.generation != r.tape.generation() {
                return Err(Error::new(op, "an input belongs to a finished step (its tape was consumed by backward)"));
            }
            match tape {
                None => tape = Some(&r.tape),
                Some(t) if !t.same(&r.tape) => return Err(Error::new(op, "inputs were recorded on different tapes")),
                Some(_) => {}
            }
        }
    }
    let Some(tape) = tape else {
        return Ok(untaped(op, value));
    };
    let node = Node {
        op,
        inputs: inputs.iter().map(|v| v.node.as_ref().map(|r| r.id)).collect(),
        backward: Some(Box::new(make_backward(&value))),
        shape: value.shape().to_vec(),
        is_leaf: false,
    };
    let tape = tape.clone();
    let id = tape.push(node);
    if crate::op_profile::enabled() {
        crate::op_profile::forward_recorded(op);
    }
    let generation = tape.generation();
    Ok(Var::with_node(value, tape, id, generation))
}
