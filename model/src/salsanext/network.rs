//! PanosterS: SalsaNext's encoder shared by a semantic and an instance decoder (same shape), a 1x1
//! semantic head to the classes and a 1x1 instance head on concat(semantic decoder output, detached;
//! instance decoder output) to the N clusters. With `panoptic = false` it is semantic-only SalsaNext.

use super::blocks::{ResBlock, ResContextBlock, UpBlock};
use super::config::{SalsaNextConfig, XYZ_CHANNELS};
use super::layers::{Conv, Dropout};
use crate::config::InstanceCoordinates;
use crate::network::panoster::scaled_coordinates;
use crate::network::Outputs;
use crate::network::{INSTANCE_DECODER, INSTANCE_HEAD};
use crate::nn::context::BufferUpdates;
use crate::nn::{Context, Mode};
use crate::params::{Bound, ParamStore};
use autograd::{concat, Error, Float, Result, Tape, Tensor, Var};
use ops::image::Conv2dSpec;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

/// Semantic logits, instance logits (PanosterS only) and the batch-norm updates of a forward pass.
pub(crate) type BoundOutputs<T> = (Var<T>, Option<Var<T>>, BufferUpdates<T>);

/// The encoder: three context blocks and five residual blocks.
#[derive(Clone, Debug)]
struct Encoder {
    context: Vec<ResContextBlock>,
    res: Vec<ResBlock>,
}

/// A decoder: four up blocks.
#[derive(Clone, Debug)]
struct Decoder {
    up: Vec<UpBlock>,
}

/// SalsaNext / PanosterS.
#[derive(Clone, Debug)]
pub struct PanosterS<T: Float> {
    cfg: SalsaNextConfig,
    store: ParamStore<T>,
    encoder: Encoder,
    sem_decoder: Decoder,
    sem_head: Conv,
    instance: Option<(Decoder, Conv)>,
}

impl Encoder {
    fn new<T: Float>(s: &mut ParamStore<T>, r: &mut ChaCha8Rng, cfg: &SalsaNextConfig) -> Result<Self> {
        let (b, m) = (cfg.base_channels, cfg.bn_momentum);
        let mut context = Vec::new();
        for (i, cin) in [cfg.in_channels, b, b].into_iter().enumerate() {
            context.push(ResContextBlock::new(s, r, &format!("encoder.context{}", i + 1), cin, b, m)?);
        }
        // (in, out, pooling, dropout) of resBlock1..5.
        let plan = [
            (b, 2 * b, true, false),
            (2 * b, 4 * b, true, true),
            (4 * b, 8 * b, true, true),
            (8 * b, 8 * b, true, true),
            (8 * b, 8 * b, false, true),
        ];
        let mut res = Vec::new();
        for (i, (cin, cout, pool, drop)) in plan.into_iter().enumerate() {
            res.push(ResBlock::new(s, r, &format!("encoder.res{}", i + 1), (cin, cout), (pool, drop), m)?);
        }
        Ok(Encoder { context, res })
    }

    /// The bottleneck and the four skips (finest first).
    fn forward<T: Float>(&self, ctx: &Context<T>, drop: &Dropout, x: &Var<T>) -> Result<(Var<T>, Vec<Var<T>>)> {
        let mut h = x.clone();
        for blk in &self.context {
            h = blk.forward(ctx, &h)?;
        }
        let mut skips = Vec::new();
        for (i, blk) in self.res.iter().enumerate() {
            let out = blk.forward(ctx, drop, &h)?;
            if i + 1 < self.res.len() {
                skips.push(out.skip);
            }
            h = out.next;
        }
        Ok((h, skips))
    }
}

impl Decoder {
    fn new<T: Float>(s: &mut ParamStore<T>, r: &mut ChaCha8Rng, prefix: &str, cfg: &SalsaNextConfig) -> Result<Self> {
        let (b, m) = (cfg.base_channels, cfg.bn_momentum);
        let plan = [(8 * b, 4 * b, true), (4 * b, 4 * b, true), (4 * b, 2 * b, true), (2 * b, b, false)];
        let up = plan
            .into_iter()
            .enumerate()
            .map(|(i, (cin, cout, drop))| UpBlock::new(s, r, &format!("{prefix}.up{}", i + 1), (cin, cout), drop, m))
            .collect::<Result<_>>()?;
        Ok(Decoder { up })
    }

    fn forward<T: Float>(&self, ctx: &Context<T>, drop: &Dropout, bottom: &Var<T>, skips: &[Var<T>]) -> Result<Var<T>> {
        let mut h = bottom.clone();
        for (blk, skip) in self.up.iter().zip(skips.iter().rev()) {
            h = blk.forward(ctx, drop, &h, skip)?;
        }
        Ok(h)
    }
}

impl<T: Float> PanosterS<T> {
    /// A freshly initialised network (seeded).
    pub fn new(cfg: &SalsaNextConfig, seed: u64) -> Result<Self> {
        cfg.validate()?;
        if !cfg.base_channels.is_multiple_of(2) {
            return Err(Error::new(
                "PanosterS",
                format!("base_channels {} must be even (pixel shuffle)", cfg.base_channels),
            ));
        }
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let mut store = ParamStore::new();
        let encoder = Encoder::new(&mut store, &mut rng, cfg)?;
        let sem_decoder = Decoder::new(&mut store, &mut rng, "sem_decoder", cfg)?;
        let b = cfg.base_channels;
        let point = Conv2dSpec::square(1, 0, 1);
        let sem_head = Conv::new(&mut store, &mut rng, "sem_head", b, cfg.classes, point)?;
        let instance = if cfg.panoptic {
            let dec = Decoder::new(&mut store, &mut rng, INSTANCE_DECODER, cfg)?;
            let head_in = 2 * b + cfg.instance_coordinate_channels();
            let head = Conv::new(&mut store, &mut rng, INSTANCE_HEAD, head_in, cfg.clusters, point)?;
            Some((dec, head))
        } else {
            None
        };
        Ok(PanosterS { cfg: cfg.clone(), store, encoder, sem_decoder, sem_head, instance })
    }

    /// The configuration.
    pub fn config(&self) -> &SalsaNextConfig {
        &self.cfg
    }

    /// Forward pass over a range image `[H, W, in_channels]`: logits per pixel, row-major
    /// (`[H W, classes]`, `[H W, clusters]`). `dropout_seed` switches Dropout2d on in training mode.
    pub fn forward(
        &self,
        tape: Option<&Tape<T>>,
        image: &Tensor<T>,
        mode: Mode,
        dropout_seed: Option<u64>,
    ) -> Result<Outputs<T>> {
        let params = self.store.bind(tape);
        let (sem_logits, inst_logits, buffer_updates) =
            self.forward_bound(&params, &Var::constant(image.clone()), mode, dropout_seed)?;
        let inst_logits =
            inst_logits.ok_or_else(|| Error::new("PanosterS::forward", "semantic-only network: no instance logits"))?;
        Ok(Outputs { sem_logits, inst_logits, params, buffer_updates })
    }

    /// Forward pass with explicit parameter values: semantic logits, instance logits (PanosterS only) and
    /// the batch-norm updates.
    pub(crate) fn forward_bound(
        &self,
        params: &Bound<T>,
        image: &Var<T>,
        mode: Mode,
        dropout_seed: Option<u64>,
    ) -> Result<BoundOutputs<T>> {
        let c = &self.cfg;
        if image.shape() != [c.height, c.width, c.in_channels] {
            return Err(Error::new(
                "PanosterS::forward",
                format!(
                    "range image of shape {:?}, expected [{}, {}, {}]",
                    image.shape(),
                    c.height,
                    c.width,
                    c.in_channels
                ),
            ));
        }
        let ctx = Context::new(params, mode);
        let drop = Dropout::new(mode, dropout_seed, c.dropout);
        let (bottom, skips) = self.encoder.forward(&ctx, &drop, image)?;
        let sem = self.sem_decoder.forward(&ctx, &drop, &bottom, &skips)?;
        let pixels = c.height * c.width;
        let sem_logits = self.sem_head.forward(&ctx, &sem)?.reshape(&[pixels, c.classes])?;
        let inst_logits = match &self.instance {
            Some((dec, head)) => {
                let inst = dec.forward(&ctx, &drop, &bottom, &skips)?;
                let skip = if c.detach_semantic_skip { sem.detach() } else { sem };
                let head_in = match c.instance_coordinates {
                    InstanceCoordinates::None => concat(&[&skip, &inst], 2)?,
                    _ => concat(&[&skip, &inst, &Var::constant(self.head_coordinates(image.value())?)], 2)?,
                };
                Some(head.forward(&ctx, &head_in)?.reshape(&[pixels, c.clusters])?)
            }
            None => None,
        };
        Ok((sem_logits, inst_logits, ctx.into_updates()))
    }
}

impl<T: Float> PanosterS<T> {
    /// The instance head's coordinate input `[H, W, 3 + 6 octaves]`: the image's x, y, z channels and their
    /// octaves, constants (no gradient flows into the image through them).
    fn head_coordinates(&self, image: &Tensor<T>) -> Result<Tensor<T>> {
        let (c, octaves) = (self.cfg.in_channels, self.cfg.instance_coordinate_octaves);
        let xyz = image.data().chunks(c).map(|px| {
            let p = &px[XYZ_CHANNELS];
            [p[0], p[1], p[2]]
        });
        let xyz: Vec<[T; 3]> = xyz.collect();
        let t = scaled_coordinates(&xyz, 1.0, octaves)?;
        t.reshape(&[self.cfg.height, self.cfg.width, self.cfg.instance_coordinate_channels()])
    }
}

crate::network::store::network_over_store!(PanosterS);

#[cfg(test)]
mod tests {
    use super::*;
    use crate::network::Network;
    use autograd::gradcheck::uniform;

    #[test]
    fn salsanext_has_its_published_parameter_count() {
        let net = PanosterS::<f32>::new(&SalsaNextConfig::salsanext_semantic(), 0).unwrap();
        assert_eq!(net.num_parameters(), 6_711_572);
        assert_eq!(SalsaNextConfig::salsanext_semantic().parameter_count(), 6_711_572);
    }

    #[test]
    fn the_plan_counts_the_parameters_the_network_makes() {
        for cfg in [
            SalsaNextConfig::paper(),
            SalsaNextConfig { base_channels: 6, in_channels: 3, classes: 7, clusters: 9, ..SalsaNextConfig::paper() },
            SalsaNextConfig {
                base_channels: 4,
                instance_coordinates: InstanceCoordinates::Absolute,
                instance_coordinate_octaves: 2,
                ..SalsaNextConfig::paper()
            },
        ] {
            let net = PanosterS::<f32>::new(&cfg, 0).unwrap();
            assert_eq!(cfg.parameter_count(), net.num_parameters(), "{cfg:?}");
        }
    }

    #[test]
    fn panoster_s_forward_shapes_and_modes() {
        let cfg = SalsaNextConfig { base_channels: 4, height: 16, width: 32, ..SalsaNextConfig::paper() };
        let net = PanosterS::<f32>::new(&cfg, 1).unwrap();
        let image = uniform(&[16, 32, 5], -1.0, 1.0, 2).cast();
        let tape = Tape::new();
        let out = net.forward(Some(&tape), &image, Mode::Train, Some(3)).unwrap();
        assert_eq!(out.sem_logits.shape(), &[512, 19]);
        assert_eq!(out.inst_logits.shape(), &[512, 60]);
        assert!(!out.buffer_updates.is_empty());
        // Dropout makes the training pass depend on its seed; evaluation is deterministic and seed-free.
        let other = net.forward(None, &image, Mode::Train, Some(4)).unwrap();
        assert_ne!(other.sem_logits.value(), out.sem_logits.value());
        let e1 = net.forward(None, &image, Mode::Eval, Some(3)).unwrap();
        let e2 = net.forward(None, &image, Mode::Eval, None).unwrap();
        assert_eq!(e1.sem_logits.value(), e2.sem_logits.value());
        let bad = net.forward(None, &Tensor::zeros(&[16, 16, 5]), Mode::Eval, None).unwrap_err();
        assert!(bad.to_string().contains("[16, 32, 5]"), "{bad}");
    }

    #[test]
    fn the_instance_head_can_see_the_images_coordinates_and_their_octaves() {
        let plain = SalsaNextConfig { base_channels: 4, height: 16, width: 32, ..SalsaNextConfig::paper() };
        let cfg = SalsaNextConfig {
            instance_coordinates: InstanceCoordinates::Absolute,
            instance_coordinate_octaves: 2,
            ..plain.clone()
        };
        let (a, b) = (PanosterS::<f64>::new(&plain, 1).unwrap(), PanosterS::<f64>::new(&cfg, 1).unwrap());
        // 3 coordinates + 2 octaves x 3 x (sin, cos) more inputs for each of the 60 clusters.
        assert_eq!(b.num_parameters() - a.num_parameters(), 15 * 60);
        let image = uniform(&[16, 32, 5], -1.0, 1.0, 2);
        let xyz = b.head_coordinates(&image).unwrap();
        assert_eq!(xyz.shape(), &[16, 32, 15]);
        let px = 37;
        let want = scaled_coordinates(
            &[[image.data()[px * 5 + 1], image.data()[px * 5 + 2], image.data()[px * 5 + 3]]],
            1.0,
            2,
        )
        .unwrap();
        assert_eq!(&xyz.data()[px * 15..(px + 1) * 15], want.data());
        assert_eq!(b.forward(None, &image, Mode::Eval, None).unwrap().inst_logits.shape(), &[512, 60]);
        // The coordinates change the instance head alone: its weights are drawn last, so the semantic logits
        // of the same seed are those without them.
        let (sa, sb) =
            (a.forward(None, &image, Mode::Eval, None).unwrap(), b.forward(None, &image, Mode::Eval, None).unwrap());
        assert_eq!(sa.sem_logits.value(), sb.sem_logits.value());
        for bad in [
            SalsaNextConfig { instance_coordinates: InstanceCoordinates::Sensor, ..cfg.clone() },
            SalsaNextConfig { in_channels: 3, ..cfg.clone() },
            SalsaNextConfig { instance_coordinate_octaves: 17, ..cfg.clone() },
        ] {
            assert!(PanosterS::<f32>::new(&bad, 0).unwrap_err().to_string().contains("instance_coordinate"));
        }
    }

    #[test]
    fn detached_skip_keeps_instance_gradients_out_of_the_semantic_decoder() {
        let cfg = SalsaNextConfig { base_channels: 2, height: 16, width: 32, dropout: 0.0, ..SalsaNextConfig::paper() };
        let net = PanosterS::<f64>::new(&cfg, 5).unwrap();
        let image = uniform(&[16, 32, 5], -1.0, 1.0, 6);
        let tape = Tape::new();
        let out = net.forward(Some(&tape), &image, Mode::Train, None).unwrap();
        let grads = tape.backward(&out.inst_logits.sum()).unwrap();
        let named = out.params.gradients(net.params(), &grads);
        let has = |prefix: &str| {
            named.iter().any(|(id, g)| net.params().get(*id).name.starts_with(prefix) && g.max_abs() > 0.0)
        };
        assert!(has("inst_decoder") && has("encoder") && has("inst_head"));
        assert!(!has("sem_decoder") && !has("sem_head"));
    }
}
