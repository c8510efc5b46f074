//! KPConv on the tape: `kpconv(geometry, features, weights)`.
//!
//! The forward runs the fused kernel and saves nothing but shared handles (the [`SharedKpConvGeometry`]'s
//! `Arc`s and the input tensors); the backward recomputes the gathers: the
//! feature gradient needs the weights, the weight gradient needs the features, each saved only when the
//! other input needs a gradient.

use super::backward::{grad_features_unchecked, grad_weights_unchecked};
use super::forward::forward_unchecked;
use super::KpConvGeometry;
use crate::neighbors::NeighborList;
use autograd::op_profile::section;
use autograd::{record_with, Error, Float, Result, Tensor, Var};
use std::sync::Arc;

/// The constants of one KPConv on the tape (points, neighbours, kernel points `[K, 3]`, sigma), held by
/// shared handles so that the backward keeps them without a copy; built once per sample (points and
/// lists) and per layer (kernel points).
#[derive(Clone, Debug)]
pub struct SharedKpConvGeometry<T: Float> {
    /// Query points `[N, 3]` (the output rows).
    pub query_points: Arc<[[T; 3]]>,
    /// Support points `[Ns, 3]` (the feature rows).
    pub support_points: Arc<[[T; 3]]>,
    /// Neighbours `[N, H]` of each query among the supports, shadow index `Ns`.
    pub neighbors: Arc<NeighborList>,
    /// Kernel points `[K, 3]`, already rotated and scaled to the layer radius.
    pub kernel_points: Tensor<T>,
    /// Influence extent sigma (KP_extent, metres).
    pub sigma: T,
}

impl<T: Float> SharedKpConvGeometry<T> {
    /// The borrowed view the kernels take; errors when the kernel points are not `[K, 3]`.
    pub(crate) fn view(&self) -> Result<KpConvGeometry<'_, T>> {
        let kp = &self.kernel_points;
        if kp.rank() != 2 || kp.shape()[1] != 3 {
            return Err(Error::new(OP, format!("kernel points of shape {:?}, expected [K, 3]", kp.shape())));
        }
        Ok(KpConvGeometry {
            query_points: &self.query_points,
            support_points: &self.support_points,
            neighbors: &self.neighbors,
            kernel_points: kp.data().as_chunks::<3>().0,
            sigma: self.sigma,
        })
    }
}

const OP: &str = "kpconv";

/// Rigid KPConv (linear influence, sum aggregation) as a differentiable op: `features` `[Ns, Cin]`,
/// `weights` `[K, Cin, Cout]` -> `[N, Cout]`. Gradients flow to `features` and `weights`; the points,
/// neighbours, kernel points and `sigma` are constants.
pub fn kpconv<T: Float>(shared: &SharedKpConvGeometry<T>, features: &Var<T>, weights: &Var<T>) -> Result<Var<T>> {
    let geometry = shared.view()?;
    let (ns, cin) = match features.shape() {
        [r, c] => (*r, *c),
        s => return Err(Error::new(OP, format!("features must be [Ns, Cin], got shape {s:?}"))),
    };
    let cout = match weights.shape() {
        [k, c, o] if *k == geometry.k() && *c == cin => *o,
        s => {
            return Err(Error::new(
                OP,
                format!(
                    "weights must be [K, Cin, Cout] = [{}, {cin}, Cout] (K kernel points, Cin of features {:?}), \
                     got shape {s:?}",
                    geometry.k(),
                    features.shape()
                ),
            ))
        }
    };
    geometry.validate(OP)?;
    if ns != geometry.support_points.len() {
        return Err(Error::new(
            OP,
            format!("features has {ns} rows but support_points has {}", geometry.support_points.len()),
        ));
    }
    let n = geometry.query_points.len();
    let out = forward_unchecked(&geometry, features.value().data(), weights.value().data(), cin, cout);
    let out = Tensor::new(out, &[n, cout])?;
    record_with(OP, &[features, weights], out, |_| {
        let x = weights.requires_grad().then(|| features.value().clone());
        let w = features.requires_grad().then(|| weights.value().clone());
        let shared = shared.clone();
        let (x_shape, w_shape) = (features.shape().to_vec(), weights.shape().to_vec());
        move |g, needs| {
            let geometry = shared.view().expect("kernel points checked in the forward");
            let gd = g.data();
            let gx = needs[0].then(|| {
                let w = w.as_ref().expect("weights saved when features need a gradient");
                let dx = section("kpconv dX", || grad_features_unchecked(&geometry, w.data(), gd, cin, cout));
                Tensor::new(dx, &x_shape).expect("grad_features has the features' shape")
            });
            let gw = needs[1].then(|| {
                let x = x.as_ref().expect("features saved when weights need a gradient");
                let dw = section("kpconv dW", || grad_weights_unchecked(&geometry, x.data(), gd, cin, cout));
                Tensor::new(dw, &w_shape).expect("grad_weights has the weights' shape")
            });
            vec![gx, gw]
        }
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::kpconv::tests::case;
    use autograd::gradcheck::{check_f32_matches_f64, gradcheck, uniform, Options};

    /// Points as `Arc<[[T; 3]]>` of the op's element type.
    fn pts<T: Float>(p: &[[f64; 3]]) -> Arc<[[T; 3]]> {
        p.iter().map(|q| q.map(T::from_f64)).collect()
    }

    /// The op's geometry over queries `q` and supports `s` with the case's kernel points and sigma.
    fn shared<T: Float>(c: &crate::kpconv::tests::Case, q: &[[f64; 3]], s: &[[f64; 3]]) -> SharedKpConvGeometry<T> {
        let kp: Vec<T> = c.kp.iter().flatten().map(|&v| T::from_f64(v)).collect();
        SharedKpConvGeometry {
            query_points: pts(q),
            support_points: pts(s),
            neighbors: Arc::new(c.nb.clone()),
            kernel_points: Tensor::new(kp, &[c.kp.len(), 3]).unwrap(),
            sigma: T::from_f64(c.sigma),
        }
    }

    #[test]
    fn kpconv_gradients_small_full_check() {
        // 60 queries over 90 supports (a pooling-like case), 8 slots with padding and truncation.
        let c = case(90, 60, 8, 31);
        let (cin, cout) = (3, 2);
        let inputs = vec![uniform(&[90, cin], -1.0, 1.0, 1), uniform(&[15, cin, cout], -1.0, 1.0, 2)];
        let report = autograd::check_op!("kpconv", inputs, |v| kpconv(&shared(&c, &c.q, &c.s), &v[0], &v[1])).unwrap();
        assert!(!report.fast && report.compared == 90 * cin + 15 * cin * cout);
    }

    #[test]
    fn kpconv_gradients_large_fast_check_and_f32() {
        let c = case(3000, 3000, 20, 32);
        let (cin, cout) = (8, 16);
        let g64 = shared::<f64>(&c, &c.q, &c.s);
        let f = |v: &[Var<f64>]| kpconv(&g64, &v[0], &v[1]);
        let inputs = vec![uniform(&[3000, cin], -1.0, 1.0, 3), uniform(&[15, cin, cout], -1.0, 1.0, 4)];
        let opts = Options { fast: Some(true), projections: 6, ..Options::default() };
        let r = gradcheck("kpconv (fast)", f, &inputs, &opts).unwrap();
        assert!(r.fast && r.compared == 12);
        let g32 = shared::<f32>(&c, &c.q, &c.s);
        let f32fn = |v: &[Var<f32>]| kpconv(&g32, &v[0], &v[1]);
        let worst = check_f32_matches_f64("kpconv", f, f32fn, &inputs, 1e-4).unwrap();
        assert!(worst > 0.0, "f32 and f64 cannot agree exactly");
    }

    #[test]
    fn kpconv_op_rejects_bad_shapes_and_skips_the_tape_for_constants() {
        let c = case(50, 40, 6, 33);
        let g = shared::<f64>(&c, &c.q, &c.s);
        let x = Var::constant(uniform(&[50, 3], -1.0, 1.0, 1));
        let w = Var::constant(uniform(&[15, 4, 2], -1.0, 1.0, 2));
        let e = kpconv(&g, &x, &w).unwrap_err();
        assert!(e.to_string().contains("weights must be [K, Cin, Cout] = [15, 3, Cout]"), "{e}");
        let x49 = Var::constant(uniform(&[49, 3], -1.0, 1.0, 1));
        let w = Var::constant(uniform(&[15, 3, 2], -1.0, 1.0, 2));
        let e = kpconv(&g, &x49, &w).unwrap_err();
        assert!(e.to_string().contains("features has 49 rows"), "{e}");
        let e = kpconv(&shared(&c, &c.s, &c.s), &x, &w).unwrap_err();
        assert!(e.to_string().contains("query_points has 50 rows but neighbors is [40, 6]"), "{e}");
        let y = kpconv(&g, &x, &w).unwrap();
        assert_eq!(y.shape(), &[40, 2]);
        assert!(!y.requires_grad());
        let flat = SharedKpConvGeometry { kernel_points: Tensor::new(vec![0.0; 45], &[45]).unwrap(), ..g };
        let e = kpconv(&flat, &x, &w).unwrap_err();
        assert!(e.to_string().contains("kernel points of shape [45], expected [K, 3]"), "{e}");
    }
}
