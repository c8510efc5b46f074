//! Linear layer `y = x W (+ b)` on rows of points. Weights are stored `[in, out]` so the product needs
//! no transpose; without bias the following batch norm supplies the shift (KPConv's unary layers). The
//! bias, used by the heads only, starts at zero as in KPConv (its `BatchNormBlock` without BN is a zero
//! bias).

use super::context::Context;
use super::init::kaiming_uniform;
use crate::params::{ParamId, ParamStore, Role};
use autograd::linalg::{gemm, Gemm, Operand};
use autograd::op_profile::section;
use autograd::parallel::for_each_row;
use autograd::parallel::{column_sums_by, STAT_BLOCK_ROWS};
use autograd::{record_with, Error, Float, Result, Tensor, Var};
use rand::Rng;

/// A linear layer.
#[derive(Clone, Debug)]
pub(crate) struct Linear {
    /// `[in, out]` weights, named `<prefix>.weight`.
    pub(crate) weight: ParamId,
    /// `[out]` bias, named `<prefix>.bias`, if any (initialised to zeros).
    pub(crate) bias: Option<ParamId>,
    /// Input channels.
    pub(crate) in_dim: usize,
    name: String,
}

impl Linear {
    /// Adds the layer's tensors under `prefix`: weights like PyTorch's `nn.Linear`, bias zeros.
    pub(crate) fn new<T: Float>(
        store: &mut ParamStore<T>,
        rng: &mut impl Rng,
        prefix: &str,
        in_dim: usize,
        out_dim: usize,
        bias: bool,
    ) -> Result<Self> {
        let w = kaiming_uniform(&[in_dim, out_dim], in_dim, rng);
        let weight = store.add(format!("{prefix}.weight"), w, Role::Trainable)?;
        let bias = if bias {
            let b = Tensor::zeros(&[out_dim]);
            Some(store.add(format!("{prefix}.bias"), b, Role::Trainable)?)
        } else {
            None
        };
        Ok(Linear { weight, bias, in_dim, name: prefix.to_string() })
    }

    /// `x [N, in] -> [N, out]`.
    pub(crate) fn forward<T: Float>(&self, ctx: &Context<T>, x: &Var<T>) -> Result<Var<T>> {
        self.forward_rebuilding(ctx, x, None)
    }

    /// [`Linear::forward`]; with `rebuild`, the backward makes `x` again with it instead of keeping it
    /// (see [`linear_rebuilding_input`]).
    pub(crate) fn forward_rebuilding<T: Float>(
        &self,
        ctx: &Context<T>,
        x: &Var<T>,
        rebuild: Option<RebuildInput<T>>,
    ) -> Result<Var<T>> {
        if !matches!(x.shape(), [_, c] if *c == self.in_dim) {
            return Err(Error::new(
                format!("linear {}", self.name),
                format!("input of shape {:?}, expected [N, {}]", x.shape(), self.in_dim),
            ));
        }
        linear_rebuilding_input(x, ctx.param(self.weight), self.bias.map(|b| ctx.param(b)), rebuild)
    }
}

/// [`linear_rebuilding_input`] without `rebuild`.
#[cfg(test)]
pub(crate) fn linear<T: Float>(x: &Var<T>, w: &Var<T>, b: Option<&Var<T>>) -> Result<Var<T>> {
    linear_rebuilding_input(x, w, b, None)
}

/// How a backward gets the input `X` that `dW = X^T dY` needs: rebuilt by a closure instead of kept.
pub(crate) type RebuildInput<T> = Box<dyn Fn() -> Tensor<T>>;

/// `x [N, in] @ w [in, out] (+ b [out])` as one tape op: the GEMMs of forward and backward are followed
/// by a bias broadcast, and the bias gradient is a column sum. Given `rebuild`, the backward calls it for
/// the input instead of keeping it alive from the forward to the backward: for an input that is cheap to
/// make again from tensors the tape keeps anyway (the decoder's `[upsampled, skip]` concat), so it is not
/// held for the whole step and the step's peak memory is lower. `rebuild` must return exactly `x`'s value:
/// the gradients are then the same bits as without it.
pub(crate) fn linear_rebuilding_input<T: Float>(
    x: &Var<T>,
    w: &Var<T>,
    b: Option<&Var<T>>,
    rebuild: Option<RebuildInput<T>>,
) -> Result<Var<T>> {
    const OP: &str = "linear";
    let (n, i, o) = match (x.shape(), w.shape()) {
        ([n, i], [i2, o]) if i == i2 => (*n, *i, *o),
        (xs, ws) => {
            return Err(Error::new(OP, format!("input {xs:?} and weight {ws:?} (expected [N, in], [in, out])")))
        }
    };
    if let Some(b) = b {
        if b.shape() != [o] {
            return Err(Error::new(OP, format!("bias of shape {:?}, expected [{o}]", b.shape())));
        }
    }
    let mut y = vec![T::ZERO; n * o];
    gemm(Gemm::new([n, o, i], Operand::plain(x.value().data()), Operand::plain(w.value().data())), &mut y);
    if let Some(b) = b {
        let bd = b.value().data();
        for_each_row(&mut y, o, |_, row| row.iter_mut().zip(bd).for_each(|(v, &c)| *v += c));
    }
    let y = Tensor::new(y, &[n, o])?;
    let inputs: Vec<&Var<T>> = match b {
        Some(b) => vec![x, w, b],
        None => vec![x, w],
    };
    record_with(OP, &inputs, y, |_| {
        // Save each operand only if the other one needs a gradient.
        let x_shape = x.shape().to_vec();
        let xv = match (w.requires_grad(), rebuild) {
            (false, _) => None,
            (true, None) => {
                let kept = x.value().clone();
                Some(Box::new(move || kept.clone()) as RebuildInput<T>)
            }
            (true, Some(r)) => Some(r),
        };
        let wv = x.requires_grad().then(|| w.value().clone());
        move |g, needs| {
            let gd = g.data();
            let dx = needs[0].then(|| {
                section("linear dX", || {
                    let mut d = vec![T::ZERO; n * i];
                    gemm(
                        Gemm::new(
                            [n, i, o],
                            Operand::plain(gd),
                            Operand::transposed(wv.as_ref().expect("saved").data()),
                        ),
                        &mut d,
                    );
                    Tensor::new(d, &[n, i]).expect("shape")
                })
            });
            let dw = needs[1].then(|| {
                section("linear dW", || {
                    let xt = xv.as_ref().expect("saved")();
                    assert_eq!(xt.shape(), x_shape.as_slice(), "linear: the rebuilt input differs in shape");
                    let mut d = vec![T::ZERO; i * o];
                    gemm(Gemm::new([i, o, n], Operand::transposed(xt.data()), Operand::plain(gd)), &mut d);
                    Tensor::new(d, &[i, o]).expect("shape")
                })
            });
            let mut out = vec![dx, dw];
            if needs.len() == 3 {
                out.push(needs[2].then(|| {
                    let s = column_sums_by(n, o, STAT_BLOCK_ROWS, |r, acc: &mut [f64]| {
                        acc.iter_mut().zip(&gd[r * o..(r + 1) * o]).for_each(|(a, v)| *a += v.to_f64())
                    });
                    Tensor::new(s.into_iter().map(T::from_f64).collect(), &[o]).expect("shape")
                }));
            }
            out
        }
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::nn::Mode;
    use autograd::check_op;
    use autograd::gradcheck::uniform;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    #[test]
    fn linear_with_and_without_bias() {
        for bias in [false, true] {
            let mut store = ParamStore::<f64>::new();
            let mut rng = ChaCha8Rng::seed_from_u64(1);
            let lin = Linear::new(&mut store, &mut rng, "head.mlp", 5, 3, bias).unwrap();
            let w = store.value(lin.weight).clone();
            assert!(w.max_abs() <= 1.0 / 5f64.sqrt());
            // A non-zero bias so the check sees it.
            let b = lin.bias.map(|_| uniform(&[3], -1.0, 1.0, 3));
            let n_params = store.len();
            let mut inputs = vec![uniform(&[7, 5], -1.0, 1.0, 2), w];
            inputs.extend(b);
            check_op!("linear", inputs, |v| {
                let st = store.cast();
                let bound = crate::Bound::from_vars(&st, v[1..1 + n_params].to_vec())?;
                lin.forward(&Context::new(&bound, Mode::Train), &v[0])
            })
            .unwrap();
        }
    }

    #[test]
    fn rebuilding_the_input_gives_the_same_gradients_and_keeps_nothing() {
        // Gradient check of the rebuilding variant (the rebuild reads the leaf's value as the forward saw it).
        let inputs = vec![uniform(&[9, 4], -1.0, 1.0, 5), uniform(&[4, 3], -1.0, 1.0, 6), uniform(&[3], -1.0, 1.0, 7)];
        check_op!("linear_rebuilding_input", inputs, |v| {
            let kept = v[0].value().clone();
            linear_rebuilding_input(&v[0], &v[1], Some(&v[2]), Some(Box::new(move || kept.clone())))
        })
        .unwrap();
        // The same bits as `linear` in f32, and the tape holds no reference to the input's storage.
        let grads = |rebuild: bool| {
            let tape = autograd::Tape::<f32>::new();
            let x = tape.leaf(uniform(&[300, 40], -1.0, 1.0, 8).cast::<f32>());
            let w = tape.leaf(uniform(&[40, 24], -1.0, 1.0, 9).cast::<f32>());
            let y = if rebuild {
                let copy = Tensor::new(x.value().data().to_vec(), x.shape()).unwrap();
                linear_rebuilding_input(&x, &w, None, Some(Box::new(move || copy.clone()))).unwrap()
            } else {
                linear(&x, &w, None).unwrap()
            };
            let kept_by_tape = !x.value().is_unique();
            let g = tape.backward(&y.mul(&y).unwrap().sum()).unwrap();
            (g.get(&x).unwrap().clone(), g.get(&w).unwrap().clone(), kept_by_tape)
        };
        let (kept, rebuilt) = (grads(false), grads(true));
        assert!(kept.2, "plain linear keeps its input for dW");
        assert!(!rebuilt.2, "the rebuilding linear must not keep its input");
        assert_eq!(kept.0, rebuilt.0);
        assert_eq!(kept.1, rebuilt.1);
    }

    #[test]
    fn wrong_input_width_names_the_layer() {
        let mut store = ParamStore::<f32>::new();
        let lin = Linear::new(&mut store, &mut ChaCha8Rng::seed_from_u64(0), "dec.0", 4, 2, false).unwrap();
        let b = store.bind(None);
        let e =
            lin.forward(&Context::new(&b, Mode::Eval), &Var::constant(Tensor::zeros(&[3, 5]))).unwrap_err().to_string();
        assert!(e.contains("dec.0") && e.contains("[3, 5]"), "{e}");
    }
}
