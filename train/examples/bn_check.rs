use train::data::loader::eval_sample;
fn main() {
    let ck = std::path::PathBuf::from(std::env::args().nth(1).unwrap());
    let data = std::path::PathBuf::from(std::env::args().nth(2).unwrap());
    let (model, cfg, stats, step) = train::state::load_for_inference(&ck).unwrap();
    let (scans, _) = train::data::labeled_scans(&data, &cfg.data.valid_split).unwrap();
    let pyr = cfg.model.pyramid_config(stats.neighbor_limits.clone());
    for s in scans.iter().take(2) {
        let (sample, _) = eval_sample(s, &cfg, &pyr, true).unwrap();
        for mode in [model::Mode::Train, model::Mode::Eval] {
            let _g = autograd::no_grad();
            let out = model.forward(None, &sample.pyramid, &sample.features, mode).unwrap();
            let p = model::panoptic_fusion(out.sem_logits.value(), out.inst_logits.value()).unwrap();
            let (mut ok, mut n) = (0, 0);
            for (a, &b) in p.semantic.iter().zip(&sample.train_ids) {
                if b > 0 {
                    n += 1;
                    ok += (*a == b) as usize;
                }
            }
            println!("step {step} scan {} {:?}: accuracy {:.3}", s.frame, mode, ok as f64 / n as f64);
        }
    }
}
