//! The constructed cases of the paper's figures (perfect, merged, split clusterings), one descent step
//! on the logits lowering each loss, and the gradient of the total loss.

use autograd::gradcheck::{gradcheck, uniform, Options};
use autograd::{Tape, Tensor, Var};
use model::loss::{
    fragment_cells, fragmentation, fragmentation_frozen, impurity, lovasz_softmax, panoster_loss, panoster_loss_batch,
    soft_confusion, weighted_cross_entropy, FragmentColumns, FragmentDivision, LossConfig, Objects, ScanTargets,
    SmallInstanceRule, NUM_CLASSES,
};

const CLUSTERS: usize = 60;

/// A scan of `objects` cars (object o = label `10 | (o + 1) << 16`) of `points_per_object` points and
/// `stuff` road points; `cluster(o, p)` is the cluster that point p of object o is assigned to (logit 20
/// there, 0 elsewhere) and road points prefer cluster 59.
fn scan(
    objects: usize,
    points_per_object: usize,
    stuff: usize,
    cluster: impl Fn(usize, usize) -> usize,
) -> (Tensor<f64>, ScanTargets) {
    let (mut ids, mut labels, mut z) = (Vec::new(), Vec::new(), Vec::new());
    for o in 0..objects {
        for p in 0..points_per_object {
            ids.push(1);
            labels.push(10 | ((o as u32 + 1) << 16));
            let mut row = vec![0.0; CLUSTERS];
            row[cluster(o, p)] = 20.0;
            z.extend(row);
        }
    }
    for _ in 0..stuff {
        ids.push(9);
        labels.push(40);
        let mut row = vec![0.0; CLUSTERS];
        row[59] = 20.0;
        z.extend(row);
    }
    let n = ids.len();
    let t = ScanTargets::new(&ids, &labels, &[1.0; NUM_CLASSES], SmallInstanceRule::default()).unwrap();
    (Tensor::new(z, &[n, CLUSTERS]).unwrap(), t)
}

fn terms(z: &Tensor<f64>, objects: &Objects, columns: FragmentColumns) -> (f64, f64) {
    let zv = Var::constant(z.clone());
    let s = soft_confusion(&zv, objects).unwrap();
    let active = (columns == FragmentColumns::Active).then(|| model::loss::active_columns(&zv, objects).unwrap());
    let fr = fragmentation(&s, active.as_deref(), FragmentDivision::StopGradient).unwrap();
    (impurity(&s).unwrap().value().data()[0], fr.value().data()[0])
}

#[test]
fn perfect_clustering_has_no_impurity_and_only_the_unavoidable_fragments() {
    let (z, t) = scan(4, 10, 5, |o, _| o);
    let (imp, fr) = terms(&z, &t.objects, FragmentColumns::All);
    assert!(imp < 1e-6, "impurity {imp}");
    // All 60 columns take part: the 56 unused clusters' maxima sit in some row beside its own cluster.
    assert!((fr - 56.0 / 60.0).abs() < 1e-15, "fragmentation {fr}");
    let (_, fr_active) = terms(&z, &t.objects, FragmentColumns::Active);
    assert_eq!(fr_active, 0.0);
}

#[test]
fn merged_objects_raise_the_impurity() {
    // Objects 0 and 1 share cluster 0.
    let (z, t) = scan(4, 10, 5, |o, _| if o == 1 { 0 } else { o });
    let (imp, _) = terms(&z, &t.objects, FragmentColumns::All);
    assert!((imp - 0.25).abs() < 1e-6, "one of four unit rows is outside the column maxima: {imp}");
}

#[test]
fn a_split_object_raises_the_fragmentation() {
    // Object 0 split over clusters 0 and 4 (6 and 4 points).
    let (z, t) = scan(4, 10, 5, |o, p| if o == 0 && p >= 6 { 4 } else { o });
    let zv = Var::constant(z.clone());
    let s = soft_confusion(&zv, &t.objects).unwrap();
    let cells = fragment_cells(s.value(), None).unwrap();
    assert!(cells.contains(&(0, 4)), "the split-off cluster is a fragment");
    assert!(!cells.contains(&(0, 0)), "the object's main cluster is not");
    let (_, fr_active) = terms(&z, &t.objects, FragmentColumns::Active);
    assert_eq!(fr_active, 1.0 / 60.0);
    // Over all columns the value cannot tell (docs/decisions.md item 8): still (60 - 4) / 60.
    let (_, fr_all) = terms(&z, &t.objects, FragmentColumns::All);
    assert!((fr_all - 56.0 / 60.0).abs() < 1e-15);
}

/// Value and gradient of `f` at `z`.
fn grad(z: &Tensor<f64>, f: &dyn Fn(&Var<f64>) -> Var<f64>) -> (f64, Tensor<f64>) {
    let tape = Tape::new();
    let x = tape.leaf(z.clone());
    let y = f(&x);
    let g = tape.backward(&y).unwrap();
    (y.value().data()[0], g.get_or_zeros(&x))
}

fn step(z: &Tensor<f64>, g: &Tensor<f64>, lr: f64) -> Tensor<f64> {
    z.zip_map(g, |a, b| a - lr * b)
}

#[test]
fn one_descent_step_lowers_each_loss() {
    let n = 200;
    let ids: Vec<u32> = (0..n).map(|i| [1, 1, 2, 9, 9, 13, 0, 6][i % 8]).collect();
    let labels: Vec<u32> = (0..n).map(|i| (ids[i] * 10) | (((i % 5) as u32) << 16)).collect();
    let t = ScanTargets::new(&ids, &labels, &[1.0; NUM_CLASSES], SmallInstanceRule::default()).unwrap();
    let sem = uniform(&[n, NUM_CLASSES], -2.0, 2.0, 1);
    let inst = uniform(&[n, CLUSTERS], -2.0, 2.0, 2);
    let objects = t.objects.clone();
    type Case<'a> = (&'a str, &'a Tensor<f64>, Box<dyn Fn(&Var<f64>) -> Var<f64> + 'a>);
    let cases: Vec<Case> = vec![
        ("wce", &sem, Box::new(|z: &Var<f64>| weighted_cross_entropy(z, &t.train_ids, &t.ce_weights).unwrap())),
        ("lovasz", &sem, Box::new(|z: &Var<f64>| lovasz_softmax(z, &t.train_ids).unwrap())),
        ("impurity", &inst, Box::new(|z: &Var<f64>| impurity(&soft_confusion(z, &objects).unwrap()).unwrap())),
    ];
    for (name, z, f) in &cases {
        let (v0, g) = grad(z, f.as_ref());
        let (v1, _) = grad(&step(z, &g, 0.5), f.as_ref());
        assert!(v1 < v0, "{name}: {v0} -> {v1}");
    }
    // Fragmentation is a count: a small step lowers the function its gradient belongs to (cells and
    // denominators frozen), i.e. it shrinks the fragment cells.
    let s0 = soft_confusion(&Var::constant(inst.clone()), &objects).unwrap();
    let cells = fragment_cells(s0.value(), None).unwrap();
    let k = CLUSTERS;
    let denom: Vec<f64> = cells.iter().map(|&(i, j)| s0.value().data()[i * k + j]).collect();
    let frozen = |z: &Var<f64>| fragmentation_frozen(&soft_confusion(z, &objects).unwrap(), &cells, &denom, k).unwrap();
    let stop = |z: &Var<f64>| {
        fragmentation(&soft_confusion(z, &objects).unwrap(), None, FragmentDivision::StopGradient).unwrap()
    };
    let (f0, g) = grad(&inst, &stop);
    let (f1, _) = grad(&step(&inst, &g, 0.5), &frozen);
    assert!(f1 < f0, "fragment cells shrink: {f0} -> {f1}");
}

#[test]
fn descent_on_the_fragmentation_removes_a_split() {
    // Object 0: 6 points lean to cluster 0, 4 to cluster 4 (soft: logit 2 against 1), so cluster 4 is a
    // fragment of object 0. Descent on L_fr (active columns) merges the split.
    let (mut z, t) = scan(3, 10, 0, |o, _| o);
    for p in 0..10 {
        let row = &mut z.data_mut()[p * CLUSTERS..(p + 1) * CLUSTERS];
        row.iter_mut().for_each(|v| *v = 0.0);
        row[0] = if p < 6 { 2.0 } else { 1.0 };
        row[4] = if p < 6 { 1.0 } else { 2.0 };
    }
    let objects = t.objects.clone();
    let loss = |z: &Var<f64>| {
        let s = soft_confusion(z, &objects).unwrap();
        let active = model::loss::active_columns(z, &objects).unwrap();
        fragmentation(&s, Some(&active), FragmentDivision::StopGradient).unwrap()
    };
    let (v0, _) = grad(&z, &loss);
    assert_eq!(v0, 1.0 / 60.0);
    let mut steps = 0;
    loop {
        let (v, g) = grad(&z, &loss);
        if v == 0.0 {
            break;
        }
        z = step(&z, &g, 200.0);
        steps += 1;
        assert!(steps < 300, "the split survived {steps} descent steps");
    }
}

#[test]
fn total_loss_gradients() {
    // Total with the literal division (piecewise constant fragmentation: finite differences see it as 0).
    let n = 60;
    let ids: Vec<u32> = (0..n).map(|i| [1, 2, 9, 11, 0, 1][i % 6]).collect();
    let labels: Vec<u32> = (0..n).map(|i| (ids[i] * 10) | (((i % 4) as u32) << 16)).collect();
    let mut w = vec![1.0; NUM_CLASSES];
    w[1] = 2.5;
    let t = ScanTargets::new(&ids, &labels, &w, SmallInstanceRule { min_points: 8, factor: 3.0 }).unwrap();
    let literal = LossConfig { fragment_division: FragmentDivision::Literal, ..LossConfig::default() };
    let inputs = [uniform(&[n, NUM_CLASSES], -2.0, 2.0, 3), uniform(&[n, 12], -2.0, 2.0, 4)];
    let tr = &t;
    let f = |cfg: LossConfig| move |v: &[Var<f64>]| Ok(panoster_loss(&v[0], &v[1], tr, &cfg)?.total);
    let opts = Options { fast: Some(true), projections: 8, ..Options::default() };
    gradcheck("panoster_loss (literal)", f(literal), &inputs, &opts).unwrap();
    // The stop-gradient total adds exactly 0.05 times the frozen fragmentation's gradient.
    let vjp = |cfg: LossConfig| {
        let tape = Tape::new();
        let (a, b) = (tape.leaf(inputs[0].clone()), tape.leaf(inputs[1].clone()));
        let l = panoster_loss(&a, &b, &t, &cfg).unwrap();
        let g = tape.backward(&l.total).unwrap();
        (l, g.get_or_zeros(&b))
    };
    let (ls, gs) = vjp(LossConfig::default());
    let (ll, gl) = vjp(literal);
    assert_eq!(ls.total.value().data(), ll.total.value().data());
    assert!(ls.fragmentation > 0.0 && ls.objects == t.objects.len());
    let s0 = soft_confusion(&Var::constant(inputs[1].clone()), &t.objects).unwrap();
    let cells = fragment_cells(s0.value(), None).unwrap();
    let denom: Vec<f64> = cells.iter().map(|&(i, j)| s0.value().data()[i * 12 + j]).collect();
    let (_, gf) = grad(&inputs[1], &|z| {
        fragmentation_frozen(&soft_confusion(z, &t.objects).unwrap(), &cells, &denom, 12).unwrap().mul_scalar(0.05)
    });
    let diff = gs.zip_map(&gl, |a, b| a - b);
    let err = diff.zip_map(&gf, |a, b| (a - b).abs()).max_abs();
    assert!(err < 1e-15, "{err}");
    // A scan without objects: instance terms are 0 and the instance logits get no gradient.
    let stuff = ScanTargets::new(&[9, 10, 0], &[40, 44, 0], &w, SmallInstanceRule::default()).unwrap();
    let tape = Tape::new();
    let (a, b) = (tape.leaf(uniform(&[3, NUM_CLASSES], -1.0, 1.0, 5)), tape.leaf(uniform(&[3, 12], -1.0, 1.0, 6)));
    let l = panoster_loss(&a, &b, &stuff, &LossConfig::default()).unwrap();
    assert_eq!((l.impurity, l.fragmentation, l.objects), (0.0, 0.0, 0));
    let g = tape.backward(&l.total).unwrap();
    assert!(g.get(&b).is_none() && g.get(&a).is_some());
}

#[test]
fn a_batch_is_the_mean_of_its_scans() {
    let mk = |n: usize, seed: u32| {
        let ids: Vec<u32> = (0..n).map(|i| [1, 2, 9, 11, 0, 1][(i + seed as usize) % 6]).collect();
        let labels: Vec<u32> = (0..n).map(|i| (ids[i] * 10) | (((i % 3) as u32 + seed) << 16)).collect();
        ScanTargets::new(&ids, &labels, &[1.0; NUM_CLASSES], SmallInstanceRule::default()).unwrap()
    };
    let scans = [mk(30, 0), mk(20, 1)];
    let sem = uniform(&[50, NUM_CLASSES], -2.0, 2.0, 7);
    let inst = uniform(&[50, 12], -2.0, 2.0, 8);
    let cfg = LossConfig::default();
    let (s, i) = (Var::constant(sem.clone()), Var::constant(inst.clone()));
    let b = panoster_loss_batch(&s, &i, &scans, &cfg).unwrap();
    let a0 = panoster_loss(&s.narrow(0, 0, 30).unwrap(), &i.narrow(0, 0, 30).unwrap(), &scans[0], &cfg).unwrap();
    let a1 = panoster_loss(&s.narrow(0, 30, 20).unwrap(), &i.narrow(0, 30, 20).unwrap(), &scans[1], &cfg).unwrap();
    let want = 0.5 * (a0.total.value().data()[0] + a1.total.value().data()[0]);
    assert!((b.total.value().data()[0] - want).abs() < 1e-15);
    assert!((b.impurity - 0.5 * (a0.impurity + a1.impurity)).abs() < 1e-15);
    assert_eq!(b.objects, a0.objects + a1.objects);
    assert!(panoster_loss_batch(&s, &i, &scans[..1], &cfg).is_err());
}
