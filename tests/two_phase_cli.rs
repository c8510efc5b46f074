//! PanosterS trained the paper's way in one run: `optim.semantic_warmup_steps` steps of semantic
//! pre-training (the instance losses weighted 0), then panoptic fine-tuning from those weights. The test
//! runs both phases end to end on the small test scene and checks that the fine-tune starts from the
//! pre-trained weights: the run's checkpoint at the end of the warm-up is, bit for bit, that of a
//! semantic-only run of the same length, and from there on the instance losses change the training.

mod common;

use common::*;
use std::path::{Path, PathBuf};

/// A PanosterS small enough for a test (width 2 on 16 x 128 images), no periodic validation, with `extra`
/// lines.
fn s_config(dir: &Path, name: &str, extra: &str) -> PathBuf {
    let text = format!(
        "preset = \"tiny-s\"\n\
         model.base_channels = 2\n\
         model.height = 16\n\
         model.width = 128\n\
         run.checkpoint_every = 2\n\
         run.validate_every = 0\n\
         {extra}"
    );
    let p = dir.join(name);
    std::fs::write(&p, text).unwrap();
    p
}

fn tensors(run: &Path) -> std::collections::BTreeMap<String, autograd::Tensor<f32>> {
    let c = train::checkpoint::load(&run.join("last.safetensors")).unwrap();
    c.tensors.into_iter().filter(|(k, _)| !k.starts_with("optim.")).collect()
}

#[test]
fn the_panoptic_phase_starts_from_the_semantic_pre_training() {
    let dir = temp_dir("two-phase");
    let two_phase = s_config(&dir, "two.toml", "optim.semantic_warmup_steps = 2\n");
    let semantic = s_config(&dir, "sem.toml", "loss.impurity = 0.0\nloss.fragmentation = 0.0\n");
    let (t, s) = (dir.join("two"), dir.join("sem"));
    for (cfg, out) in [(&two_phase, &t), (&semantic, &s)] {
        let o = train(&["--config", cfg.to_str().unwrap(), "--out", out.to_str().unwrap(), "--steps", "2"]);
        assert!(o.status.success(), "{}", text(&o));
    }
    assert_eq!(tensors(&t), tensors(&s), "the warm-up is not the semantic pre-training");
    // The panoptic phase: the same weights trained on with the instance losses on, against the semantic run
    // going on without them.
    for out in [&t, &s] {
        let o = train(&["--resume", "--out", out.to_str().unwrap(), "--steps", "4"]);
        assert!(o.status.success() && text(&o).contains("resuming from"), "{}", text(&o));
    }
    let (lt, ls) = (train_losses(&t), train_losses(&s));
    assert_eq!(lt.len(), 4);
    assert_eq!(lt[..2], ls[..2], "the two runs differ in the pre-training");
    assert_ne!(lt[2].1, ls[2].1, "the instance losses did not enter the loss after the warm-up");
    let (a, b) = (tensors(&t), tensors(&s));
    let inst = |m: &std::collections::BTreeMap<String, autograd::Tensor<f32>>| {
        m.iter().filter(|(k, _)| k.starts_with("inst")).map(|(_, v)| v.data().to_vec()).collect::<Vec<_>>()
    };
    assert!(!inst(&a).is_empty(), "no instance tensors in {:?}", a.keys().collect::<Vec<_>>());
    assert_ne!(inst(&a), inst(&b), "the panoptic phase did not train the instance branch");
}
