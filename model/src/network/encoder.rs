//! The shared encoder: the block plan of [`PanosterConfig::encoder_plan`], saving the input of every
//! strided block as the skip of its layer.

use crate::blocks::{BlockInit, Geometry, ResnetB, Simple};
use crate::config::{BlockKind, PanosterConfig};
use crate::nn::Context;
use crate::params::ParamStore;
use autograd::{Float, Result, Var};
use rand::Rng;

/// One encoder block.
#[derive(Clone, Debug)]
pub(crate) enum EncoderBlock {
    /// The first block.
    Simple(Simple),
    /// A bottleneck block, strided or not.
    ResnetB(Box<ResnetB>),
}

/// The encoder, blocks named `encoder.<i>`.
#[derive(Clone, Debug)]
pub(crate) struct Encoder {
    /// The blocks in order.
    pub(crate) blocks: Vec<EncoderBlock>,
}

/// The encoder's output: the last layer's features and the skip of every other layer.
pub(crate) struct Encoded<T: autograd::Float> {
    /// Features of the last layer.
    pub(crate) features: Var<T>,
    /// `skips[l]`: features of layer l before its strided block.
    pub(crate) skips: Vec<Var<T>>,
}

impl Encoder {
    /// Adds the encoder's tensors.
    pub(crate) fn new<T: Float>(
        store: &mut ParamStore<T>,
        rng: &mut impl Rng,
        cfg: &PanosterConfig,
        unit: &[[f64; 3]],
    ) -> Result<Self> {
        let mut init = BlockInit { store, rng, cfg, unit };
        let blocks = cfg
            .encoder_plan()
            .iter()
            .enumerate()
            .map(|(i, b)| {
                let p = format!("encoder.{i}");
                Ok(match b.kind {
                    BlockKind::Simple => EncoderBlock::Simple(Simple::new(&mut init, &p, b)?),
                    _ => EncoderBlock::ResnetB(Box::new(ResnetB::new(&mut init, &p, b)?)),
                })
            })
            .collect::<Result<_>>()?;
        Ok(Encoder { blocks })
    }

    /// Runs the blocks on input features `[N_0, in_features]`.
    pub(crate) fn forward<T: Float>(&self, ctx: &Context<T>, geo: &Geometry<T>, x: &Var<T>) -> Result<Encoded<T>> {
        let (mut h, mut skips) = (x.clone(), Vec::new());
        for b in &self.blocks {
            h = match b {
                EncoderBlock::Simple(s) => s.forward(ctx, geo, &h)?,
                EncoderBlock::ResnetB(r) => {
                    if r.strided {
                        skips.push(h.clone());
                    }
                    r.forward(ctx, geo, &h)?
                }
            };
        }
        Ok(Encoded { features: h, skips })
    }
}
