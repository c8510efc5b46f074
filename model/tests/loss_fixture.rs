//! Cross-check of the four loss terms and their gradients against the independent PyTorch f64 reference
//! in `../shared/fixtures/losses` (`PANOSTER_LOSS_FIXTURE`; ignored without it, run by `.ci/run`).

use autograd::{Tape, Tensor, Var};
use model::loss::{
    class_counts, class_weights_from_counts, column_max_rows, fragment_cells, fragmentation, impurity, lovasz_softmax,
    panoster_loss, soft_confusion, weighted_cross_entropy, FragmentDivision, LossConfig, ScanTargets,
    SmallInstanceRule,
};
use std::path::{Path, PathBuf};

struct Fixture {
    dir: PathBuf,
}

impl Fixture {
    /// An `.npy` of the fixture, read with `npyz`: its elements and shape.
    fn read<T: npyz::Deserialize>(&self, name: &str) -> (Vec<T>, Vec<usize>) {
        let path = self.dir.join(format!("{name}.npy"));
        let file = std::fs::File::open(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
        let npy =
            npyz::NpyFile::new(std::io::BufReader::new(file)).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
        let shape = npy.shape().iter().map(|&d| d as usize).collect();
        (npy.into_vec().unwrap_or_else(|e| panic!("{}: {e}", path.display())), shape)
    }
    fn f64(&self, name: &str) -> (Vec<f64>, Vec<usize>) {
        self.read(name)
    }
    fn i64(&self, name: &str) -> Vec<i64> {
        self.read(name).0
    }
    fn tensor(&self, name: &str) -> Tensor<f64> {
        let (v, s) = self.f64(name);
        Tensor::new(v, &s).unwrap()
    }
}

/// Largest elementwise difference over the largest reference magnitude.
fn rel(a: &[f64], b: &[f64]) -> f64 {
    assert_eq!(a.len(), b.len());
    let scale = b.iter().fold(0.0f64, |m, v| m.max(v.abs())).max(1e-300);
    a.iter().zip(b).fold(0.0f64, |m, (x, y)| m.max((x - y).abs())) / scale
}

/// The value of a loss term and its gradient with respect to `logits`.
fn value_and_grad(logits: &Tensor<f64>, f: impl Fn(&Var<f64>) -> Var<f64>) -> (f64, Vec<f64>) {
    let tape = Tape::new();
    let z = tape.leaf(logits.clone());
    let y = f(&z);
    let g = tape.backward(&y).unwrap();
    (y.value().data()[0], g.get_or_zeros(&z).data().to_vec())
}

const TOL: f64 = 1e-11;

#[test]
#[ignore = "needs PANOSTER_LOSS_FIXTURE (the PyTorch loss fixtures; .ci/run sets it)"]
fn losses_match_the_pytorch_reference() {
    let dir =
        std::env::var_os("PANOSTER_LOSS_FIXTURE").expect("set PANOSTER_LOSS_FIXTURE to ../shared/fixtures/losses");
    let fx = Fixture { dir: Path::new(&dir).to_path_buf() };
    let manifest = std::fs::read_to_string(fx.dir.join("manifest.json")).unwrap();
    assert!(manifest.contains("panoster-loss-fixture-v1"));
    let sem = fx.tensor("sem_logits");
    let inst = fx.tensor("inst_logits");
    let ids: Vec<u32> = fx.i64("sem_train_id").iter().map(|&v| v as u32).collect();
    let labels: Vec<u32> = fx.i64("instance_label").iter().map(|&v| v as u32).collect();
    let (class_w, _) = fx.f64("class_weights");

    // Class weights from the fixture's own label counts.
    let ours = class_weights_from_counts(&class_counts(&ids).unwrap()).unwrap();
    let r = rel(&ours, &class_w);
    println!("class weights: max rel diff {r:.2e}");
    assert!(r < TOL);

    // Targets: objects, sizes and per-point weights.
    let t = ScanTargets::new(&ids, &labels, &class_w, SmallInstanceRule::default()).unwrap();
    assert_eq!(t.objects.index_per_point(ids.len()), fx.i64("object_index"));
    let sizes: Vec<i64> = t.objects.sizes.iter().map(|&s| s as i64).collect();
    assert_eq!(sizes, fx.i64("object_size"));
    let obj_labels: Vec<i64> = t.objects.labels.iter().map(|&s| s as i64).collect();
    assert_eq!(obj_labels, fx.i64("object_label"));
    let r = rel(&t.ce_weights, &fx.f64("point_weights").0);
    println!("point weights: max rel diff {r:.2e}");
    assert!(r < TOL);

    let value = |key: &str| -> f64 {
        let at = manifest.find(&format!("\"{key}\": ")).unwrap() + key.len() + 4;
        let end = manifest[at..].find([',', '\n']).unwrap();
        manifest[at..at + end].trim().parse().unwrap()
    };
    let check = |name: &str, v: f64, g: &[f64], want_v: f64, grad_file: &str| {
        let rv = (v - want_v).abs() / want_v.abs();
        let rg = rel(g, &fx.f64(grad_file).0);
        println!("{name}: value {v:.17} (reference {want_v:.17}, rel diff {rv:.2e}), gradient rel diff {rg:.2e}");
        assert!(rv < TOL && rg < TOL, "{name} differs from the reference");
    };

    let (v, g) = value_and_grad(&sem, |z| weighted_cross_entropy(z, &t.train_ids, &t.ce_weights).unwrap());
    check("wce", v, &g, value("wce"), "grad_wce");
    let (v, g) = value_and_grad(&sem, |z| lovasz_softmax(z, &t.train_ids).unwrap());
    check("lovasz", v, &g, value("lovasz"), "grad_lovasz");

    // Soft confusion matrix and the selections it implies.
    let s = soft_confusion(&Var::constant(inst.clone()), &t.objects).unwrap();
    let (g_obj, k) = (s.shape()[0], s.shape()[1]);
    let r = rel(s.value().data(), &fx.f64("soft_confusion").0);
    println!("soft confusion: max rel diff {r:.2e}");
    assert!(r < TOL);
    let rows: Vec<i64> = column_max_rows(s.value().data(), g_obj, k).iter().map(|&r| r as i64).collect();
    assert_eq!(rows, fx.i64("colmax_row"));
    let mut mask = vec![0i64; k];
    for (_, j) in fragment_cells(s.value(), None).unwrap() {
        mask[j] = 1;
    }
    assert_eq!(mask, fx.i64("fragment_mask"));

    let (v, g) = value_and_grad(&inst, |z| impurity(&soft_confusion(z, &t.objects).unwrap()).unwrap());
    check("impurity", v, &g, value("impurity"), "grad_impurity");
    let (v, g) = value_and_grad(&inst, |z| {
        let s = soft_confusion(z, &t.objects).unwrap();
        fragmentation(&s, None, FragmentDivision::StopGradient).unwrap()
    });
    check("fragmentation", v, &g, value("fragmentation"), "grad_fragmentation");

    let terms = panoster_loss(&Var::constant(sem), &Var::constant(inst), &t, &LossConfig::default()).unwrap();
    let total = terms.total.value().data()[0];
    let want = value("total");
    println!("total: {total:.17} (reference {want:.17})");
    assert!((total - want).abs() / want < TOL);
}
