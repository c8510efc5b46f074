//! The point geometry of one forward pass, and the three geometric ops on the tape: KPConv, max-pool and
//! nearest upsample, thin `autograd::record` wrappers around the fused kernels of `ops`.
//!
//! The tape's backward closures outlive the borrowed pyramid, so the points (converted to the float type
//! of the network) and the neighbour lists are held here behind `Arc`s, copied once per forward pass.

use crate::simd_state::clear_upper_state;
use autograd::{is_recording, record, Error, Float, Result, Tensor, Var};
use ops::{KpConvGeometry, NeighborList, Pyramid};
use std::sync::Arc;

/// Which neighbour list a KPConv of layer l reads.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Support {
    /// Layer-l queries over `neighbors[l]`.
    Same,
    /// Layer-(l+1) queries over `pools[l]` (a strided block).
    Pool,
}

/// Points and neighbour lists of every layer, ready for the tape ops.
#[derive(Debug)]
pub struct Geometry<T: Float> {
    points: Vec<Arc<Vec<[T; 3]>>>,
    neighbors: Vec<Arc<NeighborList>>,
    pools: Vec<Arc<NeighborList>>,
    upsamples: Vec<Arc<NeighborList>>,
}

fn ops_err(op: &str, e: ops::OpsError) -> Error {
    Error::new(op, e.to_string())
}

impl<T: Float> Geometry<T> {
    /// The geometry of `pyramid`, which must have `layers` layers.
    pub fn new(pyramid: &Pyramid, layers: usize) -> Result<Self> {
        let l = pyramid.layers();
        if l != layers
            || pyramid.neighbors.len() != l
            || pyramid.pools.len() + 1 != l
            || pyramid.upsamples.len() + 1 != l
        {
            return Err(Error::new(
                "Geometry",
                format!(
                    "the network has {layers} layers; the pyramid has {l} point layers, {} neighbour, {} pool and {} upsample lists",
                    pyramid.neighbors.len(),
                    pyramid.pools.len(),
                    pyramid.upsamples.len()
                ),
            ));
        }
        let conv = |p: &Vec<[f32; 3]>| Arc::new(p.iter().map(|q| q.map(|v| T::from_f64(v as f64))).collect());
        let arcs = |v: &[NeighborList]| v.iter().cloned().map(Arc::new).collect();
        Ok(Geometry {
            points: pyramid.points.iter().map(conv).collect(),
            neighbors: arcs(&pyramid.neighbors),
            pools: arcs(&pyramid.pools),
            upsamples: arcs(&pyramid.upsamples),
        })
    }

    /// Number of points of layer `l`.
    pub fn layer_len(&self, l: usize) -> Result<usize> {
        self.points
            .get(l)
            .map(|p| p.len())
            .ok_or_else(|| Error::new("Geometry", format!("layer {l} out of range ({} layers)", self.points.len())))
    }

    fn list(&self, op: &str, lists: &[Arc<NeighborList>], l: usize) -> Result<Arc<NeighborList>> {
        lists.get(l).cloned().ok_or_else(|| Error::new(op, format!("no list for layer {l}")))
    }

    /// KPConv of features `x [N_l, Cin]` with weights `w [K, Cin, Cout]` and kernel points `[K, 3]`,
    /// onto the layer-l queries (`Same`) or the layer-(l+1) queries (`Pool`).
    pub fn kpconv(
        &self,
        layer: usize,
        support: Support,
        kernel_points: &Tensor<T>,
        sigma: T,
        x: &Var<T>,
        w: &Var<T>,
    ) -> Result<Var<T>> {
        const OP: &str = "kpconv";
        let (q, nb) = match support {
            Support::Same => (self.points[layer].clone(), self.list(OP, &self.neighbors, layer)?),
            Support::Pool => (
                self.points.get(layer + 1).cloned().ok_or_else(|| Error::new(OP, "no layer above the last"))?,
                self.list(OP, &self.pools, layer)?,
            ),
        };
        let s = self.points[layer].clone();
        let k = kernel_points.shape()[0];
        let kp: Arc<Vec<[T; 3]>> = Arc::new(kernel_points.data().chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect());
        let (cin, cout) = match (x.shape(), w.shape()) {
            ([_, ci], [kk, ci2, co]) if ci == ci2 && *kk == k => (*ci, *co),
            (xs, ws) => {
                return Err(Error::new(
                    OP,
                    format!("features {xs:?} and weights {ws:?} (expected [N, Cin] and [{k}, Cin, Cout])"),
                ))
            }
        };
        let g = KpConvGeometry { query_points: &q, support_points: &s, neighbors: &nb, kernel_points: &kp, sigma };
        let y = ops::kpconv_forward(&g, x.value().data(), w.value().data(), cin, cout).map_err(|e| ops_err(OP, e));
        clear_upper_state();
        let y = y?;
        let y = Tensor::new(y, &[q.len(), cout])?;
        if !is_recording(&[x, w]) {
            return Ok(Var::constant(y));
        }
        // Save each operand only if the other one needs a gradient.
        let xv = w.requires_grad().then(|| x.value().clone());
        let wv = x.requires_grad().then(|| w.value().clone());
        let (x_shape, w_shape) = (x.shape().to_vec(), w.shape().to_vec());
        record(OP, &[x, w], y, move |grad, needs| {
            let g = KpConvGeometry { query_points: &q, support_points: &s, neighbors: &nb, kernel_points: &kp, sigma };
            let dx = needs[0].then(|| {
                let wv = wv.as_ref().expect("weights saved when features need a gradient");
                let d = ops::kpconv_grad_features(&g, wv.data(), grad.data(), cin, cout)
                    .expect("kpconv: shapes checked in the forward");
                Tensor::new(d, &x_shape).expect("shape")
            });
            let dw = needs[1].then(|| {
                let xv = xv.as_ref().expect("features saved when weights need a gradient");
                let d = ops::kpconv_grad_weights(&g, xv.data(), grad.data(), cin, cout)
                    .expect("kpconv: shapes checked in the forward");
                Tensor::new(d, &w_shape).expect("shape")
            });
            clear_upper_state();
            vec![dx, dw]
        })
    }

    /// Max-pool of layer-l features `[N_l, C]` onto layer l+1 over `pools[l]` (shadow slots read as 0).
    pub fn max_pool(&self, layer: usize, x: &Var<T>) -> Result<Var<T>> {
        const OP: &str = "max_pool";
        let nb = self.list(OP, &self.pools, layer)?;
        let c = *x.shape().get(1).ok_or_else(|| Error::new(OP, format!("features of shape {:?}", x.shape())))?;
        let (y, arg) = ops::max_pool_forward(x.value().data(), c, &nb).map_err(|e| ops_err(OP, e))?;
        let y = Tensor::new(y, &[nb.n_query(), c])?;
        if !is_recording(&[x]) {
            return Ok(Var::constant(y));
        }
        let shape = x.shape().to_vec();
        record(OP, &[x], y, move |g, _| {
            let d = ops::max_pool_backward(g.data(), &arg, c, &nb).expect("max_pool: shapes checked in the forward");
            vec![Some(Tensor::new(d, &shape).expect("shape"))]
        })
    }

    /// Nearest upsample of layer-(l+1) features `[N_(l+1), C]` onto layer l over `upsamples[l]`.
    pub fn upsample(&self, layer: usize, x: &Var<T>) -> Result<Var<T>> {
        const OP: &str = "nearest_upsample";
        let nb = self.list(OP, &self.upsamples, layer)?;
        let c = *x.shape().get(1).ok_or_else(|| Error::new(OP, format!("features of shape {:?}", x.shape())))?;
        let y = ops::nearest_upsample_forward(x.value().data(), c, &nb).map_err(|e| ops_err(OP, e))?;
        let y = Tensor::new(y, &[nb.n_query(), c])?;
        if !is_recording(&[x]) {
            return Ok(Var::constant(y));
        }
        let shape = x.shape().to_vec();
        record(OP, &[x], y, move |g, _| {
            let d = ops::nearest_upsample_backward(g.data(), c, &nb).expect("upsample: shapes checked in the forward");
            vec![Some(Tensor::new(d, &shape).expect("shape"))]
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use autograd::check_op;
    use autograd::gradcheck::uniform;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    /// A two-layer pyramid over random points in a 1 m box (grid 0.1 m).
    fn pyramid() -> Pyramid {
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        let raw: Vec<[f32; 3]> = (0..600).map(|_| std::array::from_fn(|_| rng.random_range(0.0..1.0f32))).collect();
        let pts = ops::grid_subsample_points(&raw, 0.1).unwrap();
        let cfg = ops::PyramidConfig {
            layers: 2,
            first_dl: 0.1,
            conv_radius: 2.5,
            kp_extent: 1.2,
            neighbor_limits: vec![12, 12],
        };
        Pyramid::build(pts, &cfg).unwrap()
    }

    #[test]
    fn tape_ops_gradients() {
        let pyr = pyramid();
        let (n0, n1) = (pyr.points[0].len(), pyr.points[1].len());
        assert!(n1 >= 4 && n1 < n0, "{n0} -> {n1}");
        let unit =
            ops::kernel_disposition(15, 1, &ops::DispositionConfig { candidates: 4, ..Default::default() }).unwrap();
        let kp: Vec<[f64; 3]> = ops::conv_kernel_points(&unit, 0.25, 0.01, &mut ChaCha8Rng::seed_from_u64(2));
        let kp = Tensor::new(kp.iter().flatten().copied().collect(), &[15, 3]).unwrap();
        for support in [Support::Same, Support::Pool] {
            let inputs = vec![uniform(&[n0, 3], -1.0, 1.0, 3), uniform(&[15, 3, 4], -0.5, 0.5, 4)];
            check_op!("kpconv", inputs, |v| {
                let geo = Geometry::new(&pyr, 2)?;
                geo.kpconv(0, support, &kp.cast(), autograd::Float::from_f64(0.12), &v[0], &v[1])
            })
            .unwrap();
        }
        check_op!("max_pool", vec![uniform(&[n0, 5], -1.0, 1.0, 5)], |v| Geometry::new(&pyr, 2)?.max_pool(0, &v[0]))
            .unwrap();
        check_op!("nearest_upsample", vec![uniform(&[n1, 5], -1.0, 1.0, 6)], |v| Geometry::new(&pyr, 2)?
            .upsample(0, &v[0]))
        .unwrap();
        let geo = Geometry::<f32>::new(&pyr, 2).unwrap();
        let x = Var::constant(Tensor::zeros(&[n0 + 1, 3]));
        let w = Var::constant(Tensor::zeros(&[15, 3, 4]));
        assert!(geo.kpconv(0, Support::Same, &kp.cast(), 0.12, &x, &w).is_err());
        assert!(Geometry::<f32>::new(&pyr, 3).unwrap_err().to_string().contains("3 layers"));
    }
}
