//! The training input pipeline end to end: the background loader yields exactly the samples a direct call
//! makes, independently of the thread count; dataset statistics are cached; real SemanticKITTI scans go
//! through the same path (switched on by `PANOSTER_SAMPLE_DATA`).

use model::PanosterK;
use std::path::PathBuf;
use std::sync::Arc;
use train::config::TrainConfig;
use train::data::{labeled_scans, stats, Loader};
use train::kpconv::{eval_sample, train_sample};

fn temp(name: &str) -> kitti::TempDir {
    kitti::TempDir::new(&format!("data-{name}")).unwrap()
}

fn small_config() -> TrainConfig {
    let mut c = TrainConfig::preset("tiny").unwrap();
    c.model.kpconv_mut().unwrap().first_dl = 0.3;
    c.data.crop_radius = 25.0;
    c.data.max_points = 5000;
    c.data.calibration_scans = 0;
    c
}

#[test]
fn loader_yields_the_direct_samples_whatever_the_threads() {
    let root = temp("loader");
    let synth = sim::SynthConfig {
        seed: 9,
        sequences: vec![sim::SequenceSpec { sequence: 0, scans: 3 }],
        scene: Default::default(),
    };
    sim::generate_dataset(&synth, &root, false).unwrap();
    let cfg = small_config();
    let (scans, skipped) = labeled_scans(&root, "00").unwrap();
    assert!(scans.len() == 3 && skipped.is_none(), "{skipped:?}");
    let run = root.join("run");
    std::fs::create_dir_all(&run).unwrap();
    let (st, computed) = stats::load_or_compute::<PanosterK<f32>>(&run, &root, &scans, &cfg, false).unwrap();
    assert!(computed && st.neighbor_limits.len() == 5 && st.neighbor_limits.iter().all(|&h| h >= 1));
    assert!(st.mean_points <= 5000.0 && st.class_weights.len() == 19);
    let (again, computed) = stats::load_or_compute::<PanosterK<f32>>(&run, &root, &scans, &cfg, false).unwrap();
    assert!(!computed && again == st, "statistics are read back from the cache");
    let pyr = cfg.kpconv().unwrap().pyramid_config(st.neighbor_limits.clone());
    let one = rayon::ThreadPoolBuilder::new().num_threads(1).build().unwrap();
    let (s, c, p) = (Arc::new(scans.clone()), Arc::new(cfg.clone()), pyr.clone());
    let ahead = cfg.data.prefetch;
    let mut loader = Loader::from_fn(move |i| train_sample(&s, &c, &p, i), ahead, 2..6);
    for step in 2..6 {
        let a = loader.next_sample().unwrap();
        let b = one.install(|| train_sample(&scans, &cfg, &pyr, step)).unwrap();
        assert_eq!(a.geometry, b.geometry, "step {step}");
        assert_eq!(a.features, b.features);
        assert_eq!((a.train_ids.clone(), a.labels.clone()), (b.train_ids.clone(), b.labels.clone()));
        assert!(a.len() <= 5000);
        assert_ne!(a.geometry.points(0).unwrap(), a.sensor_points(), "augmented");
        // Instance ids are 1..=G over the distinct thing labels of the scan.
        let mut ids: Vec<u32> = a.instance_ids.iter().copied().filter(|&i| i > 0).collect();
        ids.sort_unstable();
        ids.dedup();
        assert_eq!(ids, (1..=ids.len() as u32).collect::<Vec<_>>());
    }
    assert!(loader.next_sample().is_err(), "no step planned after 5");
    drop(loader);
    // A different step of the same epoch is another scan or another augmentation.
    let (s0, s1) = (train_sample(&scans, &cfg, &pyr, 0).unwrap(), train_sample(&scans, &cfg, &pyr, 1).unwrap());
    assert_ne!(s0.geometry.points(0).unwrap(), s1.geometry.points(0).unwrap());
    let (e, raw) = eval_sample(&scans[0], &cfg, &pyr, true).unwrap();
    assert_eq!(e.geometry.points(0).unwrap(), e.sensor_points(), "no augmentation for evaluation");
    assert_eq!(raw.labels.len(), raw.xyz.len());
}

#[test]
#[ignore = "needs PANOSTER_SAMPLE_DATA (the real sample scans; .ci/run sets it)"]
fn real_sample_scans() {
    let root = std::env::var("PANOSTER_SAMPLE_DATA").expect("set PANOSTER_SAMPLE_DATA to the real sample scans");
    let root = PathBuf::from(root);
    let cfg = TrainConfig::preset("paper").unwrap();
    let (scans, skipped) = labeled_scans(&root, "00").unwrap();
    assert_eq!((scans.len(), skipped.unlabeled), (3, 3), "3 labelled scans and 3 without labels in the sample");
    assert!(skipped.empty.is_empty());
    let pyr = cfg.kpconv().unwrap().pyramid_config(ops::pyramid::DEFAULT_LIMITS.to_vec());
    for step in 0..3 {
        let s = train_sample(&scans, &cfg, &pyr, step).unwrap();
        assert!((60_000..=80_000).contains(&s.len()), "{} points at dl 0.06 within 50 m, capped at 80k", s.len());
        assert!(s.sensor_points().iter().all(|p| p.iter().map(|v| v * v).sum::<f32>() < 2500.0));
        let cars = s.instance_ids.iter().zip(&s.train_ids).filter(|(_, &t)| t == 1).map(|(&i, _)| i);
        let mut car_ids: Vec<u32> = cars.collect();
        assert!(car_ids.iter().all(|&i| i > 0), "every car point belongs to an object");
        car_ids.sort_unstable();
        car_ids.dedup();
        assert!(car_ids.len() >= 3, "several cars per scan, got {}", car_ids.len());
        for class in [9u32, 13, 15] {
            assert!(s.train_ids.contains(&class), "class {class} present");
        }
        assert_eq!(s.features.shape(), &[s.len(), 2]);
    }
}
