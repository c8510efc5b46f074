//! A decoder: from the last layer down to layer 0, nearest upsample, concat `[upsampled, skip]`, unary.
//! PanosterK has two of these (`sem_decoder`, `inst_decoder`) with their own weights and the same skips.

use super::encoder::Encoded;
use crate::blocks::{Geometry, Unary};
use crate::config::PanosterConfig;
use crate::nn::linear::RebuildInput;
use crate::nn::Context;
use crate::params::ParamStore;
use autograd::{concat, Float, Result, Var};
use rand::Rng;

/// A decoder, blocks named `<prefix>.<j>.unary` (j = 0 for the coarsest step).
#[derive(Clone, Debug)]
pub(crate) struct Decoder {
    /// `(layer, unary)`: the unary of each step and the layer it outputs on.
    pub(crate) steps: Vec<(usize, Unary)>,
}

impl Decoder {
    /// Adds a decoder's tensors under `prefix`.
    pub(crate) fn new<T: Float>(
        store: &mut ParamStore<T>,
        rng: &mut impl Rng,
        prefix: &str,
        cfg: &PanosterConfig,
    ) -> Result<Self> {
        let steps = cfg
            .decoder_plan()
            .iter()
            .enumerate()
            .map(|(j, &(l, i, o))| Ok((l, Unary::new(store, rng, &format!("{prefix}.{j}.unary"), i, o, true)?)))
            .collect::<Result<_>>()?;
        Ok(Decoder { steps })
    }

    /// Layer-0 features `[N_0, decoder_out_dim]` from the encoder's output.
    pub(crate) fn forward<T: Float>(&self, ctx: &Context<T>, geo: &Geometry<T>, enc: &Encoded<T>) -> Result<Var<T>> {
        let mut h = enc.features.clone();
        for (l, unary) in &self.steps {
            let skip = &enc.skips[*l];
            let x = concat(&[&geo.upsample(*l, &h)?, skip], 1)?;
            // The concat is the largest tensor of each step (up to 144 MB) and only the unary's weight
            // gradient reads it; `h` and the skip are kept by other ops' backwards anyway, so the backward
            // makes the concat again from them instead of holding it for the whole step.
            let (coarse, fine, geo, layer) = (h.value().clone(), skip.value().clone(), geo.clone(), *l);
            let rebuild: RebuildInput<T> = Box::new(move || {
                let up = geo.upsample(layer, &Var::constant(coarse.clone())).expect("upsampled in the forward");
                let x = concat(&[&up, &Var::constant(fine.clone())], 1).expect("concatenated in the forward");
                x.value().clone()
            });
            h = unary.forward_rebuilding(ctx, &x, Some(rebuild))?;
        }
        Ok(h)
    }
}
