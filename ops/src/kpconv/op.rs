//! KPConv on the tape: `kpconv(q, s, neighbors, features, weights, kernel_points, sigma)`.
//!
//! The forward runs the fused kernel and saves nothing but shared handles (the points, the neighbour list
//! with its inverse index, and the input tensors, all `Arc`s); the backward recomputes the gathers: the
//! feature gradient needs the weights, the weight gradient needs the features, each saved only when the
//! other input needs a gradient.

use super::backward::{grad_features_unchecked, grad_weights_unchecked};
use super::forward::forward_unchecked;
use super::KpConvGeometry;
use crate::neighbors::NeighborList;
use autograd::op_profile::section;
use autograd::{record_with, Error, Float, Result, Tensor, Var};
use std::sync::Arc;

const OP: &str = "kpconv";

/// Rigid KPConv (linear influence, sum aggregation) as a differentiable op: `features` `[Ns, Cin]`,
/// `weights` `[K, Cin, Cout]` -> `[N, Cout]`. Gradients flow to `features` and `weights`; the points,
/// neighbours, kernel points and `sigma` are constants.
pub fn kpconv<T: Float>(
    query_points: &Arc<[[T; 3]]>,
    support_points: &Arc<[[T; 3]]>,
    neighbors: &Arc<NeighborList>,
    features: &Var<T>,
    weights: &Var<T>,
    kernel_points: &Arc<[[T; 3]]>,
    sigma: T,
) -> Result<Var<T>> {
    let (ns, cin) = match features.shape() {
        [r, c] => (*r, *c),
        s => return Err(Error::new(OP, format!("features must be [Ns, Cin], got shape {s:?}"))),
    };
    let cout = match weights.shape() {
        [k, c, o] if *k == kernel_points.len() && *c == cin => *o,
        s => {
            return Err(Error::new(
                OP,
                format!(
                    "weights must be [K, Cin, Cout] = [{}, {cin}, Cout] (K kernel points, Cin of features {:?}), \
                     got shape {s:?}",
                    kernel_points.len(),
                    features.shape()
                ),
            ))
        }
    };
    let geometry = KpConvGeometry { query_points, support_points, neighbors, kernel_points, sigma };
    geometry.validate(OP)?;
    if ns != support_points.len() {
        return Err(Error::new(OP, format!("features has {ns} rows but support_points has {}", support_points.len())));
    }
    let n = query_points.len();
    let out = forward_unchecked(&geometry, features.value().data(), weights.value().data(), cin, cout);
    let out = Tensor::new(out, &[n, cout])?;
    record_with(OP, &[features, weights], out, |_| {
        let x = weights.requires_grad().then(|| features.value().clone());
        let w = features.requires_grad().then(|| weights.value().clone());
        let (q, s, nb, kp) = (query_points.clone(), support_points.clone(), neighbors.clone(), kernel_points.clone());
        let (x_shape, w_shape) = (features.shape().to_vec(), weights.shape().to_vec());
        move |g, needs| {
            let geometry =
                KpConvGeometry { query_points: &q, support_points: &s, neighbors: &nb, kernel_points: &kp, sigma };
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

    #[test]
    fn kpconv_gradients_small_full_check() {
        // 60 queries over 90 supports (a pooling-like case), 8 slots with padding and truncation.
        let c = case(90, 60, 8, 31);
        let nb = Arc::new(c.nb.clone());
        let (cin, cout) = (3, 2);
        let inputs = vec![uniform(&[90, cin], -1.0, 1.0, 1), uniform(&[15, cin, cout], -1.0, 1.0, 2)];
        let report = autograd::check_op!("kpconv", inputs, |v| kpconv(
            &pts(&c.q),
            &pts(&c.s),
            &nb,
            &v[0],
            &v[1],
            &pts(&c.kp),
            Float::from_f64(c.sigma)
        ))
        .unwrap();
        assert!(!report.fast && report.compared == 90 * cin + 15 * cin * cout);
    }

    #[test]
    fn kpconv_gradients_large_fast_check_and_f32() {
        let c = case(3000, 3000, 20, 32);
        let nb = Arc::new(c.nb.clone());
        let (cin, cout) = (8, 16);
        let (q, s, kp) = (pts::<f64>(&c.q), pts::<f64>(&c.s), pts::<f64>(&c.kp));
        let f = |v: &[Var<f64>]| kpconv(&q, &s, &nb, &v[0], &v[1], &kp, c.sigma);
        let inputs = vec![uniform(&[3000, cin], -1.0, 1.0, 3), uniform(&[15, cin, cout], -1.0, 1.0, 4)];
        let opts = Options { fast: Some(true), projections: 6, ..Options::default() };
        let r = gradcheck("kpconv (fast)", f, &inputs, &opts).unwrap();
        assert!(r.fast && r.compared == 12);
        let (q32, s32, kp32) = (pts::<f32>(&c.q), pts::<f32>(&c.s), pts::<f32>(&c.kp));
        let f32fn = |v: &[Var<f32>]| kpconv(&q32, &s32, &nb, &v[0], &v[1], &kp32, c.sigma as f32);
        let worst = check_f32_matches_f64("kpconv", f, f32fn, &inputs, 1e-4).unwrap();
        assert!(worst > 0.0, "f32 and f64 cannot agree exactly");
    }

    #[test]
    fn kpconv_op_rejects_bad_shapes_and_skips_the_tape_for_constants() {
        let c = case(50, 40, 6, 33);
        let nb = Arc::new(c.nb.clone());
        let (q, s, kp) = (pts::<f64>(&c.q), pts::<f64>(&c.s), pts::<f64>(&c.kp));
        let x = Var::constant(uniform(&[50, 3], -1.0, 1.0, 1));
        let w = Var::constant(uniform(&[15, 4, 2], -1.0, 1.0, 2));
        let e = kpconv(&q, &s, &nb, &x, &w, &kp, c.sigma).unwrap_err();
        assert!(e.to_string().contains("weights must be [K, Cin, Cout] = [15, 3, Cout]"), "{e}");
        let x49 = Var::constant(uniform(&[49, 3], -1.0, 1.0, 1));
        let w = Var::constant(uniform(&[15, 3, 2], -1.0, 1.0, 2));
        let e = kpconv(&q, &s, &nb, &x49, &w, &kp, c.sigma).unwrap_err();
        assert!(e.to_string().contains("features has 49 rows"), "{e}");
        let e = kpconv(&s, &s, &nb, &x, &w, &kp, c.sigma).unwrap_err();
        assert!(e.to_string().contains("query_points has 50 rows but neighbors is [40, 6]"), "{e}");
        let y = kpconv(&q, &s, &nb, &x, &w, &kp, c.sigma).unwrap();
        assert_eq!(y.shape(), &[40, 2]);
        assert!(!y.requires_grad());
    }
}
