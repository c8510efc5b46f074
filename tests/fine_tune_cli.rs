//! End-to-end tests of the `tiny-real` preset, a fine-tune from a simulator run's checkpoint on a user's
//! few scans: a folder with an unlabelled scan and no validation sequence trains (the skipped scan and
//! the missing validation said), mixes simulator scans in and writes its checkpoint; a validation split the
//! user names must exist; on the real sample scans the preset trains on the labelled ones.

mod common;

use common::*;
use std::path::{Path, PathBuf};

/// `tiny-real` cut down as `FAST_CONFIG` cuts `tiny`, with a rehearsal dataset of 2 + 1 simulator scans.
fn real_config(dir: &Path) -> PathBuf {
    let mut text = String::from("preset = \"tiny-real\"\n");
    for (k, v) in FAST_CONFIG {
        text.push_str(&format!("{k} = {v}\n"));
    }
    text.push_str("synthetic.train_scans = 2\nsynthetic.valid_scans = 1\n");
    let p = dir.join("real.toml");
    std::fs::write(&p, text).unwrap();
    p
}

/// A `tiny` checkpoint of 2 steps on the test dataset: the simulator model a fine-tune starts from.
fn simulator_checkpoint(dir: &Path) -> PathBuf {
    let cfg = config(dir, &[]);
    let run = dir.join("sim-run");
    let o = train(&["--config", cfg.to_str().unwrap(), "--out", run.to_str().unwrap(), "--steps", "2"]);
    assert!(o.status.success(), "{}", text(&o));
    run.join("last.safetensors")
}

/// `panoster train` of `tiny-real` from `init` on `data` with `args`, the rehearsal data made in `dir`.
fn fine_tune(dir: &Path, init: &Path, data: &Path, args: &[&str]) -> std::process::Output {
    let cfg = real_config(dir);
    panoster()
        .args(["train", "--threads", "1", "--quiet", "--steps", "2"])
        .arg("--config")
        .arg(cfg)
        .arg("--init-from")
        .arg(init)
        .arg("--data")
        .arg(data)
        .arg("--cache")
        .arg(dir.join("cache"))
        .args(args)
        .output()
        .unwrap()
}

#[test]
fn a_few_scans_without_validation_train_and_say_what_was_skipped() {
    let dir = temp_dir("fine-tune");
    let init = simulator_checkpoint(&dir);
    // The user's folder: two scans in sequence 00, one of them labelled; no sequence 08.
    let user = dir.join("user");
    let from = kitti::sequence_dir(dataset(), 0);
    let to = kitti::sequence_dir(&user, 0);
    for sub in ["velodyne", "labels"] {
        std::fs::create_dir_all(to.join(sub)).unwrap();
    }
    for f in ["000000.bin", "000001.bin"] {
        std::fs::copy(from.join("velodyne").join(f), to.join("velodyne").join(f)).unwrap();
    }
    std::fs::copy(from.join("labels/000000.label"), to.join("labels/000000.label")).unwrap();
    // A wrong folder is refused by name before rehearsal's simulator scans are made.
    let o = fine_tune(&dir, &init, &dir.join("no-such-folder"), &["--out", dir.join("run0").to_str().unwrap()]);
    let t = text(&o);
    assert!(!o.status.success() && t.contains("no-such-folder: no scans found"), "{t}");
    assert!(!dir.join("cache").exists() && !dir.join("run0").exists(), "nothing made for a refused run");
    let run = dir.join("run");
    let o = fine_tune(&dir, &init, &user, &["--out", run.to_str().unwrap()]);
    let t = text(&o);
    assert!(o.status.success(), "{t}");
    assert!(t.contains("training on 1 scans") && t.contains("skipped (1 in training, 0 in validation)"), "{t}");
    assert!(t.contains("validation off: split 'valid' holds no labelled scan"), "{t}");
    assert!(t.contains("rehearsal: 50% of the training samples") && t.contains("from the 2 simulator scans"), "{t}");
    assert!(t.contains("done: 2 steps") && t.contains("without validation"), "{t}");
    assert!(!run.join("best.safetensors").exists() && !run.join("scores.json").exists(), "nothing validated");
    // The checkpoint is the fine-tuned network: it starts from the simulator's and moved.
    let (a, b) =
        (train::checkpoint::load(&init).unwrap(), train::checkpoint::load(&run.join("last.safetensors")).unwrap());
    assert_eq!(b.meta("step").unwrap(), "2");
    let name = "encoder.0.kpconv.weights";
    let (wa, wb) = (a.tensor(name).unwrap().data(), b.tensor(name).unwrap().data());
    let moved = wa.iter().zip(wb).map(|(x, y)| (x - y).abs()).fold(0.0f32, f32::max);
    let scale = wa.iter().map(|x| x.abs()).fold(0.0f32, f32::max);
    assert!(moved > 0.0 && moved < 0.5 * scale, "{name} moved by {moved} (weights up to {scale})");
    // A validation split the user names must hold labelled scans.
    let o = fine_tune(&dir, &init, &user, &["--out", dir.join("run2").to_str().unwrap(), "--valid-split", "08"]);
    let t = text(&o);
    assert!(!o.status.success() && t.contains("no scans found in sequences [08]"), "{t}");
    // A step draws from both pools: with rehearsal, one labelled scan is enough for a batch of 2 ...
    let o = fine_tune(&dir, &init, &user, &["--out", dir.join("run3").to_str().unwrap(), "--batch-scans", "2"]);
    let t = text(&o);
    assert!(o.status.success() && t.contains("2 steps of 2 scan(s)"), "{t}");
    // ... and a batch beyond the 1 + 2 scans is refused, counting both.
    let o = fine_tune(&dir, &init, &user, &["--out", dir.join("run4").to_str().unwrap(), "--batch-scans", "4"]);
    let t = text(&o);
    let want = "optim.batch_scans = 4 is more than the 3 scans a step draws from (1 of the training split";
    assert!(!o.status.success() && t.contains(want) && t.contains("and 2 rehearsal scans"), "{t}");
    assert!(!dir.join("run4").exists(), "a refused run leaves no empty folder");
}

#[test]
fn a_checkpoint_of_the_other_network_is_refused_by_name() {
    let dir = temp_dir("fine-tune-other");
    // A PanosterS checkpoint (tiny-s at width 2, 16 x 128 images, 1 step).
    let s = dir.join("s.toml");
    std::fs::write(
        &s,
        "preset = \"tiny-s\"\nmodel.base_channels = 2\nmodel.height = 16\nmodel.width = 128\nrun.validate_every = 0\n",
    )
    .unwrap();
    let run = dir.join("s-run");
    let o = train(&["--config", s.to_str().unwrap(), "--out", run.to_str().unwrap(), "--steps", "1"]);
    assert!(o.status.success(), "{}", text(&o));
    let o = fine_tune(&dir, &run.join("last.safetensors"), dataset(), &["--out", dir.join("k").to_str().unwrap()]);
    let t = text(&o);
    assert!(!o.status.success(), "{t}");
    assert!(
        t.contains("--init-from") && t.contains("a checkpoint of PanosterS") && t.contains("trains PanosterK"),
        "{t}"
    );
}

/// The real sample scans (00: 6 scans, 3 labelled) in the preset's place: the labelled ones train, the
/// others are skipped and counted, and without a sequence 08 the run says it does not validate.
#[test]
#[ignore = "needs PANOSTER_SAMPLE_DATA"]
fn the_real_sample_scans_fine_tune_on_their_labelled_ones() {
    let data = PathBuf::from(std::env::var("PANOSTER_SAMPLE_DATA").expect("PANOSTER_SAMPLE_DATA"));
    let dir = temp_dir("fine-tune-real");
    let init = simulator_checkpoint(&dir);
    let run = dir.join("run");
    let o = fine_tune(&dir, &init, &data, &["--out", run.to_str().unwrap()]);
    let t = text(&o);
    assert!(o.status.success(), "{t}");
    assert!(t.contains("training on 3 scans") && t.contains("skipped (3 in training, 0 in validation)"), "{t}");
    assert!(t.contains("validation off"), "{t}");
    assert!(run.join("last.safetensors").is_file());
}
