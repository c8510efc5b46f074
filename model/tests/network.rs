//! The whole network: parameter counts and names, a gradient check of the two-branch network end to end
//! (f64, fast mode) through KPConv, batch norm, pooling, upsampling, both heads and the total loss, and
//! the properties a training loop relies on (f32 vs f64, thread independence, the detached skip,
//! running statistics).

use autograd::gradcheck::{gradcheck, Options};
use autograd::{Tape, Tensor, Var};
use model::config::InstanceCoordinates;
use model::loss::{
    fragment_cells, fragmentation_frozen, panoster_loss, soft_confusion, FragmentDivision, LossConfig, ScanTargets,
    SmallInstanceRule, NUM_CLASSES,
};
use model::Network;
use model::{Bound, Geometry, Mode, PanosterConfig, PanosterK, Role};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// A small network: 3 layers, 8 channels at layer 0, 6 clusters.
fn small_config() -> PanosterConfig {
    PanosterConfig {
        first_features: 8,
        resnet_blocks: vec![1, 1, 1],
        head_features: 8,
        clusters: 6,
        first_dl: 0.1,
        instance_coordinates: InstanceCoordinates::Absolute,
        instance_coordinate_octaves: 3,
        ..PanosterConfig::paper()
    }
}

/// A cloud of `n` random points on a ground plane and two boxes, subsampled at the config's grid,
/// with its pyramid, input features `[1, z]` and labels (road, two cars, a person, some unlabeled).
fn scene(cfg: &PanosterConfig, n: usize, seed: u64) -> (ops::Pyramid, Tensor<f64>, ScanTargets) {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let raw: Vec<[f32; 3]> = (0..n)
        .map(|i| {
            let (x, y) = (rng.random_range(0.0..2.0f32), rng.random_range(0.0..2.0f32));
            let z = match i % 4 {
                0 | 1 => 0.0,
                _ => rng.random_range(0.0..0.6f32),
            };
            [x, y, z]
        })
        .collect();
    let pts = ops::grid_subsample_points(&raw, cfg.first_dl as f32).unwrap();
    let pyr = ops::Pyramid::build(pts, &cfg.pyramid_config(vec![16; cfg.layers()])).unwrap();
    let p0 = &pyr.points[0];
    let feats = Tensor::new(p0.iter().flat_map(|p| [1.0, p[2] as f64]).collect(), &[p0.len(), 2]).unwrap();
    let (mut ids, mut labels) = (Vec::new(), Vec::new());
    for p in p0 {
        let (id, inst) = if p[2] < 0.05 {
            (9, 0)
        } else if p[0] < 0.7 {
            (1, 1)
        } else if p[0] < 1.4 {
            (if p[1] < 1.0 { 1 } else { 6 }, 2)
        } else {
            (0, 0)
        };
        ids.push(id);
        labels.push((id * 10) | (inst << 16));
    }
    let t = ScanTargets::new(&ids, &labels, &[1.0; NUM_CLASSES], SmallInstanceRule::default()).unwrap();
    (pyr, feats, t)
}

#[test]
fn paper_preset_size_and_names() {
    let cfg = PanosterConfig::paper();
    let net = PanosterK::<f32>::new(&cfg, 0).unwrap();
    assert_eq!(net.num_parameters(), 22_562_767);
    assert_eq!(net.num_parameters(), cfg.parameter_count());
    let store = net.params();
    for name in [
        "encoder.0.kpconv.weights",
        "encoder.0.bn.running_mean",
        "encoder.3.kpconv.weights",
        "encoder.3.kpconv.kernel_points",
        "encoder.3.unary1.weight",
        "encoder.3.shortcut.bn.bias",
        "encoder.12.unary2.bn.running_var",
        "sem_decoder.0.unary.weight",
        "inst_decoder.3.unary.bn.weight",
        "sem_head.mlp.bias",
        "inst_head.out.weight",
    ] {
        assert!(store.id(name).is_some(), "missing {name}");
    }
    let w = store.value(store.id("encoder.3.kpconv.weights").unwrap());
    assert_eq!(w.shape(), &[15, 64, 64]);
    assert_eq!(store.value(store.id("inst_head.mlp.weight").unwrap()).shape(), &[256, 128]);
    assert_eq!(store.get(store.id("encoder.3.kpconv.kernel_points").unwrap()).role, Role::Buffer);
    // A small network with coordinates and octaves in its instance head (the training's `tiny` preset).
    let small = PanosterConfig {
        first_features: 16,
        resnet_blocks: vec![1; 5],
        head_features: 32,
        instance_coordinates: InstanceCoordinates::Absolute,
        instance_coordinate_octaves: 3,
        ..PanosterConfig::paper()
    };
    let tiny = PanosterK::<f32>::new(&small, 0).unwrap();
    assert_eq!(tiny.num_parameters(), small.parameter_count());
    println!("parameters: paper {}, small {}", net.num_parameters(), tiny.num_parameters());
}

/// The total loss as a function of (all trainable parameters flattened, input features): the default
/// stop-gradient total at the base point is `literal total + 0.05 * fragmentation with frozen cells`.
///
/// Two deliberate settings: the semantic skip is *not* detached here (a finite difference sees the
/// forward value change through a detached link, which the gradient by design ignores; the switch is
/// tested on its own below), and the step is 1e-7 instead of 1e-6: a random direction over all
/// parameters moves ~1e5 unit-scale pre-activations, and at 1e-6 one or two of them cross a leaky-ReLU
/// or max-pool kink (the check then misses by ~0.3 %, at 1e-7 it agrees to ~1e-7).
#[test]
fn whole_network_gradient_check() {
    let cfg = PanosterConfig { detach_semantic_skip: false, ..small_config() };
    let (pyr, feats, targets) = scene(&cfg, 2500, 1);
    let geo = Geometry::new(pyr.clone()).unwrap();
    println!("layer sizes {:?}, {} objects", pyr.sizes(), targets.objects.len());
    assert!(targets.objects.len() >= 2 && pyr.sizes()[2] >= 4);
    let net = PanosterK::<f64>::new(&cfg, 3).unwrap();
    let store = net.params().clone();
    let trainable = store.trainable();
    let flat: Vec<f64> = trainable.iter().flat_map(|&id| store.value(id).data().to_vec()).collect();
    let n_flat = flat.len();
    let bind = |v: &Var<f64>| -> autograd::Result<Bound<f64>> {
        let mut at = 0;
        let mut vars = Vec::new();
        for (_, p) in store.iter() {
            if p.role == Role::Trainable {
                let n = p.value.numel();
                vars.push(v.narrow(0, at, n)?.reshape(p.value.shape())?);
                at += n;
            } else {
                vars.push(Var::constant(p.value.clone()));
            }
        }
        Bound::from_vars(&store, vars)
    };
    // The fragmentation enters once, through the frozen function (same value, its gradient).
    let literal =
        LossConfig { fragment_division: FragmentDivision::Literal, fragmentation: 0.0, ..LossConfig::default() };
    // Fragment cells and denominators at the base point.
    let (_, inst0, _) = net.forward_bound(&store.bind(None), &geo, &Var::constant(feats.clone()), Mode::Train).unwrap();
    let s0 = soft_confusion(&inst0, &targets.objects).unwrap();
    let cells = fragment_cells(s0.value(), None).unwrap();
    let k = cfg.clusters;
    let denom: Vec<f64> = cells.iter().map(|&(i, j)| s0.value().data()[i * k + j]).collect();
    assert!(!cells.is_empty());
    let f = |v: &[Var<f64>]| -> autograd::Result<Var<f64>> {
        let bound = bind(&v[0])?;
        let (sem, inst, _) = net.forward_bound(&bound, &geo, &v[1], Mode::Train)?;
        let l = panoster_loss(&sem, &inst, &targets, &literal)?;
        let s = soft_confusion(&inst, &targets.objects)?;
        l.total.add(&fragmentation_frozen(&s, &cells, &denom, k)?.mul_scalar(0.05))
    };
    let opts = Options { fast: Some(true), projections: 6, eps: 1e-7, ..Options::default() };
    let inputs = [Tensor::new(flat, &[n_flat]).unwrap(), feats.clone()];
    let report = gradcheck("PanosterK + total loss", f, &inputs, &opts).unwrap();
    println!("{n_flat} parameters, {} projections, max |a - n| {:.2e}", report.compared, report.max_abs_err);
    // And the network's own gradient (stop-gradient loss, parameters as leaves) is the one checked.
    let tape = Tape::new();
    let out = net.forward(Some(&tape), &geo, &feats, Mode::Train).unwrap();
    let loss = panoster_loss(&out.sem_logits, &out.inst_logits, &targets, &LossConfig::default()).unwrap();
    let grads = tape.backward(&loss.total).unwrap();
    let g_net: Vec<f64> = out.params.gradients(&store, &grads).iter().flat_map(|(_, g)| g.data().to_vec()).collect();
    let tape = Tape::new();
    let x = tape.leaf(inputs[0].clone());
    let y = f(&[x.clone(), Var::constant(feats)]).unwrap();
    assert_eq!(y.value().data(), loss.total.value().data());
    let g_fn = tape.backward(&y).unwrap().get_or_zeros(&x);
    let err = g_net.iter().zip(g_fn.data()).fold(0.0f64, |m, (a, b)| m.max((a - b).abs()));
    assert!(err < 1e-14, "{err}");
}

/// Gradients a training loop reads, with the semantic skip detached or not.
fn instance_only_gradients(detach: bool) -> Vec<(String, f64)> {
    let cfg = PanosterConfig { detach_semantic_skip: detach, ..small_config() };
    let (pyr, feats, _) = scene(&cfg, 2500, 2);
    let geo = Geometry::new(pyr.clone()).unwrap();
    let net = PanosterK::<f64>::new(&cfg, 4).unwrap();
    let tape = Tape::new();
    let out = net.forward(Some(&tape), &geo, &feats, Mode::Train).unwrap();
    let r = Var::constant(autograd::gradcheck::uniform(out.inst_logits.shape(), -1.0, 1.0, 3));
    let loss = out.inst_logits.mul(&r).unwrap().sum();
    let grads = tape.backward(&loss).unwrap();
    out.params
        .gradients(net.params(), &grads)
        .into_iter()
        .map(|(id, g)| (net.params().get(id).name.clone(), g.max_abs()))
        .collect()
}

#[test]
fn the_detached_skip_keeps_instance_gradients_out_of_the_semantic_decoder() {
    let max_of = |g: &[(String, f64)], prefix: &str| {
        g.iter().filter(|(n, _)| n.starts_with(prefix)).fold(0.0f64, |m, (_, v)| m.max(*v))
    };
    let detached = instance_only_gradients(true);
    assert_eq!(max_of(&detached, "sem_decoder."), 0.0);
    assert_eq!(max_of(&detached, "sem_head."), 0.0);
    assert!(max_of(&detached, "encoder.") > 0.0 && max_of(&detached, "inst_decoder.") > 0.0);
    let attached = instance_only_gradients(false);
    assert!(max_of(&attached, "sem_decoder.") > 0.0);
    assert_eq!(max_of(&attached, "sem_head."), 0.0);
}

#[test]
fn f32_matches_f64_and_threads_do_not_change_the_bits() {
    let cfg = small_config();
    let (pyr, feats, targets) = scene(&cfg, 2500, 3);
    let geo = Geometry::new(pyr.clone()).unwrap();
    let net64 = PanosterK::<f64>::new(&cfg, 5).unwrap();
    let net32: PanosterK<f32> = net64.cast();
    let step64 = || {
        let tape = Tape::new();
        let out = net64.forward(Some(&tape), &geo, &feats, Mode::Train).unwrap();
        let loss = panoster_loss(&out.sem_logits, &out.inst_logits, &targets, &LossConfig::default()).unwrap();
        let g = tape.backward(&loss.total).unwrap();
        let grads: Vec<f64> =
            out.params.gradients(net64.params(), &g).iter().flat_map(|(_, t)| t.data().to_vec()).collect();
        (out.sem_logits.value().data().to_vec(), loss.total.value().data()[0], grads)
    };
    let (logits64, loss64, grads64) = step64();
    let tape = Tape::new();
    let out = net32.forward(Some(&tape), &Geometry::new(pyr.clone()).unwrap(), &feats.cast(), Mode::Train).unwrap();
    let loss = panoster_loss(&out.sem_logits, &out.inst_logits, &targets, &LossConfig::default()).unwrap();
    let g = tape.backward(&loss.total).unwrap();
    let grads32: Vec<f64> = out
        .params
        .gradients(net32.params(), &g)
        .iter()
        .flat_map(|(_, t)| t.data().iter().map(|&v| v as f64).collect::<Vec<_>>())
        .collect();
    let rel = |a: &[f64], b: &[f64]| {
        let scale = b.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        a.iter().zip(b).fold(0.0f64, |m, (x, y)| m.max((x - y).abs())) / scale
    };
    let l32: Vec<f64> = out.sem_logits.value().data().iter().map(|&v| v as f64).collect();
    let (rl, rg) = (rel(&l32, &logits64), rel(&grads32, &grads64));
    println!("f32 vs f64: logits {rl:.1e}, gradients {rg:.1e}, loss {} vs {loss64}", loss.total.value().data()[0]);
    assert!(rl < 1e-4 && rg < 1e-3, "logits {rl:.2e}, gradients {rg:.2e}");
    // One vs two threads: identical bits.
    let run = |threads: usize| rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap().install(step64);
    let (a, b) = (run(1), run(2));
    assert_eq!(a.1.to_bits(), b.1.to_bits());
    assert!(a.0.iter().zip(&b.0).all(|(x, y)| x.to_bits() == y.to_bits()));
    assert!(a.2.iter().zip(&b.2).all(|(x, y)| x.to_bits() == y.to_bits()));
}

#[test]
fn running_statistics_eval_mode_and_inference_without_a_tape() {
    let cfg = small_config();
    let (pyr, feats, _) = scene(&cfg, 2500, 4);
    let geo = Geometry::new(pyr.clone()).unwrap();
    let mut net = PanosterK::<f32>::new(&cfg, 6).unwrap();
    let feats = feats.cast::<f32>();
    let rm = net.params().id("encoder.0.bn.running_mean").unwrap();
    assert_eq!(net.params().value(rm).max_abs(), 0.0);
    let out = net.forward(None, &geo, &feats, Mode::Train).unwrap();
    let n_bn = net.params().iter().filter(|(_, p)| p.name.ends_with(".running_mean")).count();
    assert_eq!(out.buffer_updates.len(), 2 * n_bn);
    net.apply_buffer_updates(out.buffer_updates).unwrap();
    assert!(net.params().value(rm).max_abs() > 0.0);
    let _g = autograd::no_grad();
    let tape = Tape::new();
    let eval = net.forward(Some(&tape), &geo, &feats, Mode::Eval).unwrap();
    // Only the parameter leaves are on the tape: no op was recorded.
    assert!(eval.buffer_updates.is_empty());
    assert_eq!(tape.len(), net.params().trainable().len(), "no-grad inference records no op");
    assert!(eval.sem_logits.value().all_finite() && eval.inst_logits.value().all_finite());
    let p = model::panoptic_fusion(eval.sem_logits.value(), eval.inst_logits.value()).unwrap();
    assert_eq!(p.semantic.len(), pyr.points[0].len());
    assert!(p.semantic.iter().zip(&p.instance).all(|(&c, &i)| (c <= 8) == (i > 0) && i as usize <= cfg.clusters));
    // Wrong inputs are errors that say what is wrong.
    let e = net.forward(None, &geo, &Tensor::zeros(&[3, 2]), Mode::Eval).unwrap_err().to_string();
    assert!(e.contains("features of shape [3, 2]"), "{e}");
    let other = PanosterK::<f32>::new(&PanosterConfig { resnet_blocks: vec![1, 1], ..small_config() }, 0).unwrap();
    assert!(other
        .forward(None, &Geometry::new(pyr.clone()).unwrap(), &feats, Mode::Eval)
        .unwrap_err()
        .to_string()
        .contains("2 layers"));
}

#[test]
fn sensor_coordinates_reach_only_the_instance_head() {
    use model::InstanceCoordinates;
    let absolute = PanosterConfig { instance_coordinates: InstanceCoordinates::Absolute, ..small_config() };
    let sensor = PanosterConfig { instance_coordinates: InstanceCoordinates::Sensor, ..small_config() };
    let (pyr, feats, _) = scene(&absolute, 2500, 4);
    let feats = feats.cast::<f32>();
    let (a, s) = (PanosterK::<f32>::new(&absolute, 6).unwrap(), PanosterK::<f32>::new(&sensor, 6).unwrap());
    let geo = Geometry::<f32>::new(pyr.clone()).unwrap();
    let run = |net: &PanosterK<f32>, geo: &Geometry<f32>| {
        let o = net.forward(None, geo, &feats, Mode::Eval).unwrap();
        (o.sem_logits.value().clone(), o.inst_logits.value().clone())
    };
    // Without augmentation the two frames are one: the same seed gives the same logits.
    assert_eq!(run(&a, &geo), run(&s, &geo));
    // Sensor-frame points 3 m away: only `sensor`'s instance logits move, its semantics do not.
    let moved: Vec<[f32; 3]> = pyr.points[0].iter().map(|p| [p[0] + 3.0, p[1], p[2]]).collect();
    let told = geo.clone().with_sensor_points(&moved).unwrap();
    assert_eq!(run(&a, &told), run(&a, &geo), "absolute reads the network's frame");
    let (sem, inst) = run(&s, &told);
    assert_eq!(sem, run(&s, &geo).0);
    let before = run(&s, &geo).1;
    let moved_most = inst.data().iter().zip(before.data()).map(|(x, y)| (x - y).abs()).fold(0.0, f32::max);
    assert!(moved_most > 1e-3, "sensor reads the sensor frame ({moved_most})");
}
