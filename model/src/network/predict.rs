//! PanosterK's inference straight to panoptic labels, with the work the labels do not need left out:
//! the decoders make no concat and multiply the upsampled half on the coarse points
//! ([`super::decoder::Decoder::forward_inference`]), and the instance branch's last step and head run
//! on the points whose class is a thing alone (a stuff point's instance id is 0 whatever its logits).

use super::fusion::{argmax_rows, semantic_ids, Panoptic};
use super::panoster::PanosterK;
use crate::blocks::Geometry;
use crate::loss::is_thing;
use crate::nn::{Context, Mode};
use autograd::{no_grad, Float, Result, Tensor, Var};
use std::sync::Arc;

impl<T: Float> PanosterK<T> {
    /// Panoptic labels of the layer-0 points: [`super::panoptic_fusion`] of [`PanosterK::forward`] in
    /// evaluation mode without a tape, the same labels (in f32 the same logits bit for bit, the engine's
    /// products being one chain per element), in less time.
    pub fn predict_panoptic(&self, geo: &Geometry<T>, features: &Tensor<T>) -> Result<Panoptic> {
        let _guard = no_grad();
        self.check_input(geo, features.shape())?;
        let params = self.store.bind(None);
        let ctx = Context::new(&params, Mode::Eval);
        let enc = self.encoder.forward(&ctx, geo, &Var::constant(features.clone()))?;
        let sem = Var::constant(self.sem_decoder.forward_inference(&ctx, geo, &enc, None)?);
        let semantic = semantic_ids(self.sem_head.forward(&ctx, &sem)?.value());
        let things: Arc<[u32]> = (0..semantic.len() as u32).filter(|&i| is_thing(semantic[i as usize])).collect();
        let inst = Var::constant(self.inst_decoder.forward_inference(&ctx, geo, &enc, Some(&things))?);
        let sem_skip = sem.gather_rows(&things)?;
        let head_in = self.instance_head_input(geo, &sem_skip, &inst, Some(&things))?;
        let clusters = argmax_rows(self.inst_head.forward(&ctx, &head_in)?.value());
        let mut instance = vec![0u32; semantic.len()];
        for (&i, k) in things.iter().zip(clusters) {
            instance[i as usize] = k as u32 + 1;
        }
        Ok(Panoptic { semantic, instance })
    }
}

#[cfg(test)]
mod tests {
    use crate::blocks::Geometry;
    use crate::config::{InstanceCoordinates, PanosterConfig};
    use crate::network::{panoptic_fusion, Network, PanosterK};
    use crate::nn::Mode;
    use autograd::{no_grad, Tensor};
    use rand::{Rng, SeedableRng};

    /// A street-sized cloud (a ground plane with boxes on it), subsampled at `cfg`'s grid, as a pyramid.
    fn pyramid(cfg: &PanosterConfig, seed: u64) -> ops::Pyramid {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        let raw: Vec<[f32; 3]> = (0..6000)
            .map(|_| {
                let (x, y) = (rng.random_range(-8.0f32..8.0), rng.random_range(-8.0f32..8.0));
                [x, y, if rng.random_bool(0.3) { rng.random_range(0.0f32..2.0) } else { 0.0 }]
            })
            .collect();
        let pts = ops::grid_subsample_points(&raw, cfg.first_dl as f32).unwrap();
        ops::Pyramid::build(pts, &cfg.pyramid_config(vec![20; cfg.layers()])).unwrap()
    }

    #[test]
    fn predictions_match_the_forward_and_its_fusion_bit_for_bit() {
        for (coords, seed) in
            [(InstanceCoordinates::Absolute, 1), (InstanceCoordinates::None, 2), (InstanceCoordinates::Sensor, 3)]
        {
            let cfg = PanosterConfig {
                first_features: 8,
                resnet_blocks: vec![1, 1, 1, 1],
                first_dl: 0.25,
                clusters: 12,
                head_features: 8,
                instance_coordinates: coords,
                instance_coordinate_octaves: 2,
                ..PanosterConfig::paper()
            };
            let pyr = pyramid(&cfg, seed);
            let geo = Geometry::<f32>::new(pyr.clone()).unwrap();
            let n0 = geo.layer_len(0).unwrap();
            let net = PanosterK::<f32>::new(&cfg, seed).unwrap();
            let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
            let feats: Vec<f32> = (0..n0 * cfg.in_features).map(|_| rng.random_range(-1.0..1.0)).collect();
            let feats = Tensor::new(feats, &[n0, cfg.in_features]).unwrap();
            let out = {
                let _g = no_grad();
                net.forward(None, &geo, &feats, Mode::Eval).unwrap()
            };
            let want = panoptic_fusion(out.sem_logits.value(), out.inst_logits.value()).unwrap();
            let got = net.predict_panoptic(&geo, &feats).unwrap();
            assert_eq!(got, want, "{coords:?}");
            let things = got.instance.iter().filter(|&&i| i > 0).count();
            assert!(things > 0 && things < n0, "{coords:?}: {things} thing points of {n0}: both kinds exercised");
            // The f64 network agrees to rounding (its products run through faer).
            let got64 = net.cast::<f64>().predict_panoptic(&Geometry::new(pyr).unwrap(), &feats.cast()).unwrap();
            let same = got64.semantic.iter().zip(&want.semantic).filter(|(a, b)| a == b).count();
            assert!(same as f64 >= 0.99 * n0 as f64, "{coords:?}: f64 semantic agrees on {same} of {n0}");
            let e = net.predict_panoptic(&geo, &Tensor::zeros(&[n0, cfg.in_features + 1])).unwrap_err();
            assert!(e.to_string().contains("expected ["), "{e}");
            // A scan without a thing point: the instance branch's last step runs on no row.
            let mut road = net.clone();
            let bias = road.params().id("sem_head.out.bias").unwrap();
            let mut b = vec![0.0f32; cfg.classes];
            b[8] = 1e6;
            road.params_mut().set(bias, Tensor::new(b, &[cfg.classes]).unwrap()).unwrap();
            let p = road.predict_panoptic(&geo, &feats).unwrap();
            assert!(p.semantic.iter().all(|&c| c == 9) && p.instance.iter().all(|&i| i == 0));
        }
    }
}
