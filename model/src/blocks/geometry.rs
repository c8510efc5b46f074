//! The point geometry of one forward pass, and the three geometric tape ops of `ops` (KPConv, max-pool,
//! nearest upsample) applied on its layers.
//!
//! The tape's backward closures outlive a forward pass, so the points (converted to the float type of the
//! network) and the neighbour lists are held here behind `Arc`s. The geometry is built once per sample
//! (the data loader hands it over ready) and each forward pass borrows it; nothing is copied per pass.

use autograd::{Error, Float, Result, Tensor, Var};
use ops::{NeighborList, Pyramid, SharedKpConvGeometry};
use std::sync::Arc;

/// Which neighbour list a KPConv of layer l reads.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum Support {
    /// Layer-l queries over `neighbors[l]`.
    Same,
    /// Layer-(l+1) queries over `pools[l]` (a strided block).
    Pool,
}

/// Points and neighbour lists of every layer, ready for the tape ops.
#[derive(Clone, Debug, PartialEq)]
pub struct Geometry<T: Float> {
    points: Vec<Arc<[[T; 3]]>>,
    neighbors: Vec<Arc<NeighborList>>,
    pools: Vec<Arc<NeighborList>>,
    upsamples: Vec<Arc<NeighborList>>,
    /// The layer-0 points in the sensor's frame when the pyramid was built on augmented ones.
    sensor_points: Option<Arc<[[T; 3]]>>,
}

impl<T: Float> Geometry<T> {
    /// The geometry of `pyramid`, taken over without copying its neighbour lists (the points are
    /// converted to `T` once). Errors when the lists do not match the point layers.
    pub fn new(pyramid: Pyramid) -> Result<Self> {
        let l = pyramid.layers();
        if l == 0 || pyramid.neighbors.len() != l || pyramid.pools.len() + 1 != l || pyramid.upsamples.len() + 1 != l {
            return Err(Error::new(
                "Geometry",
                format!(
                    "the pyramid has {l} point layers, {} neighbour, {} pool and {} upsample lists",
                    pyramid.neighbors.len(),
                    pyramid.pools.len(),
                    pyramid.upsamples.len()
                ),
            ));
        }
        let conv = |p: Vec<[f32; 3]>| p.iter().map(|q| q.map(|v| T::from_f64(v as f64))).collect();
        let arcs = |v: Vec<NeighborList>| v.into_iter().map(Arc::new).collect();
        Ok(Geometry {
            points: pyramid.points.into_iter().map(conv).collect(),
            neighbors: arcs(pyramid.neighbors),
            pools: arcs(pyramid.pools),
            upsamples: arcs(pyramid.upsamples),
            sensor_points: None,
        })
    }

    /// The same geometry, told where its layer-0 points were before augmentation (`sensor[i]` is point i of
    /// layer 0 in the sensor's frame). Errors when the counts differ.
    pub fn with_sensor_points(mut self, sensor: &[[f32; 3]]) -> Result<Self> {
        let n0 = self.layer_len(0)?;
        if sensor.len() != n0 {
            return Err(Error::new(
                "Geometry",
                format!("{} sensor-frame points for {n0} layer-0 points", sensor.len()),
            ));
        }
        self.sensor_points = Some(sensor.iter().map(|q| q.map(|v| T::from_f64(v as f64))).collect());
        Ok(self)
    }

    /// The layer-0 points in the sensor's frame: those given to [`Self::with_sensor_points`], else layer 0
    /// itself (a pyramid built on unaugmented points is in the sensor's frame; [`Self::new`] rejects a
    /// pyramid without layers, so layer 0 is always there).
    pub fn sensor_points(&self) -> &[[T; 3]] {
        self.sensor_points.as_deref().unwrap_or(&self.points[0])
    }

    /// Number of point layers.
    pub(crate) fn layers(&self) -> usize {
        self.points.len()
    }

    /// Errors unless the geometry has `layers` layers (what the network `who` expects).
    pub(crate) fn check_layers(&self, who: &str, layers: usize) -> Result<()> {
        if self.layers() == layers {
            return Ok(());
        }
        Err(Error::new(who, format!("the network has {layers} layers; the geometry has {}", self.layers())))
    }

    /// Number of points per layer.
    pub fn sizes(&self) -> Vec<usize> {
        self.points.iter().map(|p| p.len()).collect()
    }

    /// The points of layer `l` (in `T`, as the network sees them).
    pub fn points(&self, l: usize) -> Result<&[[T; 3]]> {
        Ok(&**Self::get("Geometry", "points", &self.points, l)?)
    }

    /// Number of points of layer `l`.
    pub(crate) fn layer_len(&self, l: usize) -> Result<usize> {
        self.points
            .get(l)
            .map(|p| p.len())
            .ok_or_else(|| Error::new("Geometry", format!("layer {l} out of range ({} layers)", self.points.len())))
    }

    fn get<'a, V>(op: &str, what: &str, v: &'a [V], l: usize) -> Result<&'a V> {
        v.get(l).ok_or_else(|| Error::new(op, format!("no {what} for layer {l} ({} in the pyramid)", v.len())))
    }

    /// KPConv of features `x [N_l, Cin]` with weights `w [K, Cin, Cout]` and kernel points `[K, 3]` (the
    /// layer's own tensor, shared, not copied), onto the layer-l queries (`Same`) or the layer-(l+1) queries
    /// (`Pool`).
    pub(crate) fn kpconv(
        &self,
        layer: usize,
        support: Support,
        kernel_points: &Tensor<T>,
        sigma: T,
        x: &Var<T>,
        w: &Var<T>,
    ) -> Result<Var<T>> {
        const OP: &str = "kpconv";
        let s = Self::get(OP, "points", &self.points, layer)?;
        let (q, nb) = match support {
            Support::Same => (s, Self::get(OP, "neighbour list", &self.neighbors, layer)?),
            Support::Pool => {
                (Self::get(OP, "points", &self.points, layer + 1)?, Self::get(OP, "pool list", &self.pools, layer)?)
            }
        };
        let shared = SharedKpConvGeometry {
            query_points: q.clone(),
            support_points: s.clone(),
            neighbors: nb.clone(),
            kernel_points: kernel_points.clone(),
            sigma,
        };
        ops::kpconv(&shared, x, w)
    }

    /// Max-pool of layer-l features `[N_l, C]` onto layer l+1 over `pools[l]` (shadow slots read as 0).
    pub(crate) fn max_pool(&self, layer: usize, x: &Var<T>) -> Result<Var<T>> {
        ops::max_pool(x, Self::get("max_pool", "pool list", &self.pools, layer)?)
    }

    /// Nearest upsample of layer-(l+1) features `[N_(l+1), C]` onto layer l over `upsamples[l]`.
    pub(crate) fn upsample(&self, layer: usize, x: &Var<T>) -> Result<Var<T>> {
        ops::nearest_upsample(x, Self::get("nearest_upsample", "upsample list", &self.upsamples, layer)?)
    }

    /// [`Self::upsample`] off the tape, of the layer-l points `rows` alone when given.
    pub(crate) fn upsample_rows(&self, layer: usize, x: &Tensor<T>, rows: Option<&[u32]>) -> Result<Tensor<T>> {
        ops::nearest_upsample_rows(x, Self::get("nearest_upsample", "upsample list", &self.upsamples, layer)?, rows)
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
                let geo = Geometry::new(pyr.clone())?;
                geo.kpconv(0, support, &kp.cast(), autograd::Float::from_f64(0.12), &v[0], &v[1])
            })
            .unwrap();
        }
        check_op!("max_pool", vec![uniform(&[n0, 5], -1.0, 1.0, 5)], |v| Geometry::new(pyr.clone())?
            .max_pool(0, &v[0]))
        .unwrap();
        check_op!("nearest_upsample", vec![uniform(&[n1, 5], -1.0, 1.0, 6)], |v| Geometry::new(pyr.clone())?
            .upsample(0, &v[0]))
        .unwrap();
        let geo = Geometry::<f32>::new(pyr.clone()).unwrap();
        let x = Var::constant(Tensor::zeros(&[n0 + 1, 3]));
        let w = Var::constant(Tensor::zeros(&[15, 3, 4]));
        assert!(geo.kpconv(0, Support::Same, &kp.cast(), 0.12, &x, &w).is_err());
        assert!(geo.check_layers("net", 3).unwrap_err().to_string().contains("the network has 3 layers"));
        assert_eq!(geo.sizes(), vec![n0, n1]);
        let mut cut = pyr.clone();
        cut.pools.clear();
        assert!(Geometry::<f32>::new(cut).unwrap_err().to_string().contains("0 pool"));
        // Sensor-frame points: layer 0 itself until given, then the given ones; a wrong count is an error.
        assert_eq!(geo.sensor_points(), geo.points(0).unwrap());
        let moved: Vec<[f32; 3]> = pyr.points[0].iter().map(|p| [p[0] + 1.0, p[1], p[2]]).collect();
        let with = geo.clone().with_sensor_points(&moved).unwrap();
        assert_eq!(with.sensor_points(), &moved[..]);
        assert_eq!(with.points(0).unwrap(), geo.points(0).unwrap());
        let e = geo.with_sensor_points(&moved[1..]).unwrap_err().to_string();
        assert!(e.contains(&format!("{} sensor-frame points for {n0}", n0 - 1)), "{e}");
    }
}
