//! The PanosterK network: its parameters (one [`ParamStore`]), construction from a
//! [`PanosterConfig`] and a seed, and the forward pass over a point pyramid.

use super::decoder::Decoder;
use super::encoder::Encoder;
use super::head::Head;
use super::store::{INSTANCE_DECODER, INSTANCE_HEAD};
use crate::blocks::Geometry;
use crate::config::{InstanceCoordinates, PanosterConfig};
use crate::nn::context::BufferUpdates;
use crate::nn::{Context, Mode};
use crate::params::{Bound, ParamStore};
use autograd::{concat, Error, Float, Result, Tape, Tensor, Var};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

/// The instance head's coordinate input `[N, 3 + 6 octaves]`: each point divided by `scale`, then
/// `sin(pi 2^k c), cos(pi 2^k c)` of each scaled coordinate c for k in 0..octaves (PanosterS's head takes
/// the same channels of its image's x, y, z).
pub(crate) fn scaled_coordinates<T: Float>(points: &[[T; 3]], scale: f64, octaves: usize) -> Result<Tensor<T>> {
    let inv = 1.0 / scale;
    let channels = InstanceCoordinates::Absolute.channels_with_octaves(octaves);
    let mut data = Vec::with_capacity(points.len() * channels);
    for p in points {
        let c = p.map(|v| v.to_f64() * inv);
        data.extend(c.iter().map(|&v| T::from_f64(v)));
        for k in 0..octaves {
            let f = std::f64::consts::PI * (1u64 << k) as f64;
            for v in c {
                let (s, co) = (f * v).sin_cos();
                data.extend([T::from_f64(s), T::from_f64(co)]);
            }
        }
    }
    Tensor::new(data, &[points.len(), channels])
}

/// PanosterK: shared encoder, semantic and instance decoders, semantic and instance heads.
#[derive(Clone, Debug)]
pub struct PanosterK<T: Float> {
    pub(super) cfg: PanosterConfig,
    pub(super) store: ParamStore<T>,
    pub(super) encoder: Encoder,
    pub(super) sem_decoder: Decoder,
    pub(super) inst_decoder: Decoder,
    pub(super) sem_head: Head,
    pub(super) inst_head: Head,
}

/// What a forward pass returns.
#[derive(Debug)]
pub struct Outputs<T: Float> {
    /// Semantic logits `[N_0, classes]` (column c-1 = training class c).
    pub sem_logits: Var<T>,
    /// Instance logits `[N_0, clusters]`.
    pub inst_logits: Var<T>,
    /// The parameter values used: leaves of the tape when one was given (read their gradients with
    /// [`Bound::gradients`]).
    pub params: Bound<T>,
    /// New batch-norm running statistics (training mode): apply with [`super::Network::apply_buffer_updates`]
    /// after the step.
    pub buffer_updates: BufferUpdates<T>,
}

impl<T: Float> PanosterK<T> {
    /// A freshly initialised network (seeded: the same config and seed give the same tensors).
    pub fn new(cfg: &PanosterConfig, seed: u64) -> Result<Self> {
        cfg.validate()?;
        let unit = super::disposition::unit_disposition(cfg.kernel_points)?;
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let mut store = ParamStore::new();
        let encoder = Encoder::new(&mut store, &mut rng, cfg, &unit)?;
        let sem_decoder = Decoder::new(&mut store, &mut rng, "sem_decoder", cfg)?;
        let inst_decoder = Decoder::new(&mut store, &mut rng, INSTANCE_DECODER, cfg)?;
        let (d, h) = (cfg.decoder_out_dim(), cfg.head_features);
        let sem_head = Head::new(&mut store, &mut rng, "sem_head", d, h, cfg.classes)?;
        let inst_head = Head::new(&mut store, &mut rng, INSTANCE_HEAD, cfg.instance_head_in_dim(), h, cfg.clusters)?;
        Ok(PanosterK { cfg: cfg.clone(), store, encoder, sem_decoder, inst_decoder, sem_head, inst_head })
    }

    /// The same network with its tensors converted to another float type.
    pub fn cast<U: Float>(&self) -> PanosterK<U> {
        PanosterK {
            cfg: self.cfg.clone(),
            store: self.store.cast(),
            encoder: self.encoder.clone(),
            sem_decoder: self.sem_decoder.clone(),
            inst_decoder: self.inst_decoder.clone(),
            sem_head: self.sem_head.clone(),
            inst_head: self.inst_head.clone(),
        }
    }

    /// Forward pass over a sample's geometry with input features `[N_0, in_features]`. With a tape the parameters
    /// are its leaves (training); without one nothing is recorded (use inside `autograd::no_grad()` for
    /// inference). `mode` selects batch statistics (train) or running statistics (eval) in batch norm.
    pub fn forward(
        &self,
        tape: Option<&Tape<T>>,
        geo: &Geometry<T>,
        features: &Tensor<T>,
        mode: Mode,
    ) -> Result<Outputs<T>> {
        let params = self.store.bind(tape);
        let x = Var::constant(features.clone());
        let (sem_logits, inst_logits, buffer_updates) = self.forward_bound(&params, geo, &x, mode)?;
        Ok(Outputs { sem_logits, inst_logits, params, buffer_updates })
    }

    /// Forward pass with explicit parameter values (e.g. the leaves of a gradient check) and features:
    /// semantic logits, instance logits, buffer updates.
    pub fn forward_bound(
        &self,
        params: &Bound<T>,
        geo: &Geometry<T>,
        features: &Var<T>,
        mode: Mode,
    ) -> Result<(Var<T>, Var<T>, BufferUpdates<T>)> {
        self.check_input(geo, features.shape())?;
        let ctx = Context::new(params, mode);
        let enc = self.encoder.forward(&ctx, geo, features)?;
        let sem = self.sem_decoder.forward(&ctx, geo, &enc)?;
        let inst = self.inst_decoder.forward(&ctx, geo, &enc)?;
        let sem_logits = self.sem_head.forward(&ctx, &sem)?;
        // The paper's dashed line: instance losses do not train the semantic decoder through this skip.
        let sem_skip = if self.cfg.detach_semantic_skip { sem.detach() } else { sem };
        let head_in = self.instance_head_input(geo, &sem_skip, &inst, None)?;
        let inst_logits = self.inst_head.forward(&ctx, &head_in)?;
        Ok((sem_logits, inst_logits, ctx.into_updates()))
    }

    /// Errors unless `geo` has this network's layers and the features are `[N_0, in_features]`.
    pub(super) fn check_input(&self, geo: &Geometry<T>, features: &[usize]) -> Result<()> {
        geo.check_layers("PanosterK::forward", self.cfg.layers())?;
        let n0 = geo.layer_len(0)?;
        if features != [n0, self.cfg.in_features] {
            return Err(Error::new(
                "PanosterK::forward",
                format!(
                    "features of shape {features:?}, expected [{n0}, {}] (layer-0 points, in_features)",
                    self.cfg.in_features
                ),
            ));
        }
        Ok(())
    }

    /// The instance head's input: the semantic skip, the instance decoder's features and, where the config
    /// asks for them, the points' scaled coordinates; of the layer-0 rows `rows` alone where given (the
    /// skip and the features already are).
    pub(super) fn instance_head_input(
        &self,
        geo: &Geometry<T>,
        sem_skip: &Var<T>,
        inst: &Var<T>,
        rows: Option<&[u32]>,
    ) -> Result<Var<T>> {
        let points = match self.cfg.instance_coordinates {
            InstanceCoordinates::None => return concat(&[sem_skip, inst], 1),
            InstanceCoordinates::Absolute => geo.points(0)?,
            InstanceCoordinates::Sensor => geo.sensor_points(),
        };
        let (scale, octaves) = (self.cfg.instance_coordinate_scale, self.cfg.instance_coordinate_octaves);
        let xyz = match rows {
            None => scaled_coordinates::<T>(points, scale, octaves)?,
            Some(r) => {
                let picked: Vec<[T; 3]> = r.iter().map(|&i| points[i as usize]).collect();
                scaled_coordinates::<T>(&picked, scale, octaves)?
            }
        };
        concat(&[sem_skip, inst, &Var::constant(xyz)], 1)
    }
}

crate::network::store::network_over_store!(PanosterK);

#[cfg(test)]
mod tests {
    use super::scaled_coordinates;

    #[test]
    fn coordinate_octaves_are_sines_and_cosines_of_the_scaled_point() {
        let t = scaled_coordinates::<f64>(&[[5.0, -2.5, 0.0]], 10.0, 2).unwrap();
        assert_eq!(t.shape(), &[1, 15]);
        let want =
            [0.5, -0.25, 0.0, 1.0, 0.0, -(0.5f64.sqrt()), 0.5f64.sqrt(), 0.0, 1.0, 0.0, -1.0, -1.0, 0.0, 0.0, 1.0];
        for (i, (g, w)) in t.data().iter().zip(want).enumerate() {
            assert!((g - w).abs() < 1e-12, "channel {i}: {g} against {w}");
        }
        assert_eq!(scaled_coordinates::<f64>(&[[5.0, -2.5, 0.0]], 10.0, 0).unwrap().data(), &[0.5, -0.25, 0.0]);
    }
}
