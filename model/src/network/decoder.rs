//! A decoder: from the last layer down to layer 0, nearest upsample, concat `[upsampled, skip]`, unary.
//! PanosterK has two of these (`sem_decoder`, `inst_decoder`) with their own weights and the same skips.

use super::encoder::Encoded;
use crate::blocks::{Geometry, Unary};
use crate::config::PanosterConfig;
use crate::nn::linear::RebuildInput;
use crate::nn::{Context, LEAKY_SLOPE};
use crate::params::ParamStore;
use autograd::linalg::{gemm, Gemm, Operand};
use autograd::{concat, Error, Float, Result, Tensor, Var};
use rand::Rng;
use std::sync::Arc;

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

    /// [`Decoder::forward`] off the tape, in evaluation mode, with the same f32 bits and less work. Each
    /// step's product is split where the concat joins: the upsampled part is multiplied on the coarse
    /// points, before the gather (a nearest upsample copies rows, so the rows are those of the product
    /// on the fine points), and the skip's product continues each element's multiply-add chain in place
    /// (the engine's products are one chain per element in reduction order), so no concat is made. With
    /// `last_rows`, the last step runs on those layer-0 points alone (`[last_rows.len(), out]`).
    pub(crate) fn forward_inference<T: Float>(
        &self,
        ctx: &Context<T>,
        geo: &Geometry<T>,
        enc: &Encoded<T>,
        last_rows: Option<&Arc<[u32]>>,
    ) -> Result<Tensor<T>> {
        let mut h = enc.features.value().clone();
        for (j, (l, unary)) in self.steps.iter().enumerate() {
            let rows = if j + 1 == self.steps.len() { last_rows } else { None };
            let w = ctx.param(unary.linear.weight).value();
            let (c_in, c_out) = w.rows_cols();
            let (n_coarse, c_up) = h.rows_cols();
            let skip = match rows {
                None => enc.skips[*l].clone(),
                Some(r) => enc.skips[*l].gather_rows(r)?,
            };
            let (n, c_skip) = skip.value().rows_cols();
            if c_up + c_skip != c_in {
                return Err(Error::new(
                    "decoder (inference)",
                    format!("{c_up} upsampled + {c_skip} skip channels into a [{c_in}, {c_out}] weight"),
                ));
            }
            let (w_up, w_skip) = w.data().split_at(c_up * c_out);
            let mut coarse = vec![T::ZERO; n_coarse * c_out];
            gemm(Gemm::new([n_coarse, c_out, c_up], Operand::plain(h.data()), Operand::plain(w_up)), &mut coarse);
            let coarse = Tensor::new(coarse, &[n_coarse, c_out])?;
            let mut y = geo.upsample_rows(*l, &coarse, rows.map(|r| &r[..]))?;
            let product = Gemm::new([n, c_out, c_skip], Operand::plain(skip.value().data()), Operand::plain(w_skip));
            gemm(product.accumulate(true), y.data_mut());
            let slope = unary.activation.then_some(LEAKY_SLOPE);
            h = unary.bn.forward_act(ctx, &Var::constant(y), slope)?.value().clone();
        }
        Ok(h)
    }
}
