//! Re-estimating the batch-norm statistics on one scan makes evaluation mode on that scan reproduce the
//! training-mode (batch statistics) outputs, which the running averages of a fresh network do not.

use train::config::TrainConfig;
use train::data::labeled_scans;
use train::kpconv::eval_sample;
use train::kpconv::stats::kpconv_stats;

#[test]
fn recalibrated_statistics_reproduce_batch_statistics() {
    let root = kitti::TempDir::new("bn").unwrap();
    let synth = sim::SynthConfig {
        seed: 3,
        sequences: vec![sim::SequenceSpec { sequence: 0, scans: 1 }],
        scene: Default::default(),
    };
    sim::generate_dataset(&synth, &root, false).unwrap();
    let mut cfg = TrainConfig::preset("tiny").unwrap();
    cfg.model.kpconv_mut().unwrap().first_dl = 0.3;
    cfg.data.crop_radius = 25.0;
    let (scans, _) = labeled_scans(&root, "00").unwrap();
    let st = kpconv_stats(&root, &scans, &cfg, false).unwrap();
    let mut state = train::state::TrainState::new(&cfg).unwrap();
    // A few steps, so that the weights are no longer at their initial values.
    let pyr = cfg.kpconv().unwrap().pyramid_config(st.neighbor_limits.clone());
    for step in 0..3 {
        let s = train::kpconv::train_sample(&scans, &cfg, &pyr, step).unwrap();
        train::step::train_step(&mut state, &s, &cfg, &st).unwrap();
    }
    let (sample, _) = eval_sample(&scans[0], &cfg, &pyr, false).unwrap();
    let logits = |m: &model::PanosterK<f32>, mode| {
        let _g = autograd::no_grad();
        m.forward(None, &sample.geometry, &sample.features, mode).unwrap().sem_logits.value().clone()
    };
    let batch = logits(&state.model, model::Mode::Train);
    let gap =
        |a: &autograd::Tensor<f32>| a.data().iter().zip(batch.data()).map(|(x, y)| (x - y).abs()).fold(0f32, f32::max);
    let before = gap(&logits(&state.model, model::Mode::Eval));
    train::bn_recalibration::recalibrate(&mut state.model, &cfg, &st, &scans).unwrap();
    let after = gap(&logits(&state.model, model::Mode::Eval));
    eprintln!("max |eval - batch-statistics logit|: {before:.4} before, {after:.5} after recalibration");
    assert!(after < 0.05 && after < 0.1 * before, "before {before}, after {after}");
    // Training losses do not depend on the running statistics: the batch-statistics outputs are unchanged.
    assert_eq!(logits(&state.model, model::Mode::Train), batch);
}
