//! Cross-check against PyTorch: every KPConv fixture manifest (`*.json` + its `.bin`) in the directory named
//! by `PANOSTER_KPCONV_FIXTURE` (forward output, feature gradient and weight gradient, f64, 1e-9 relative).

use ops::{kpconv_forward, kpconv_grad_features, kpconv_grad_weights, KpConvGeometry, NeighborList};
use serde_json::Value;
use std::collections::HashMap;
use std::path::{Path, PathBuf};

/// The tensors of one fixture, by name: shape and values (i64 tensors converted exactly to f64 are not
/// needed; neighbours are kept as i64).
struct Fixture {
    params: Value,
    f64s: HashMap<String, (Vec<usize>, Vec<f64>)>,
    i64s: HashMap<String, (Vec<usize>, Vec<i64>)>,
}

fn load(manifest: &Path) -> Result<Fixture, String> {
    let ctx = |m: String| format!("{}: {m}", manifest.display());
    let text = std::fs::read_to_string(manifest).map_err(|e| ctx(e.to_string()))?;
    let v: Value = serde_json::from_str(&text).map_err(|e| ctx(format!("not JSON: {e}")))?;
    let bin_name = v["binary"].as_str().ok_or_else(|| ctx("no \"binary\" field".into()))?;
    let bin_path = manifest.with_file_name(bin_name);
    let bytes = std::fs::read(&bin_path).map_err(|e| format!("{}: {e}", bin_path.display()))?;
    let mut f64s = HashMap::new();
    let mut i64s = HashMap::new();
    for t in v["tensors"].as_array().ok_or_else(|| ctx("no \"tensors\" list".into()))? {
        let name = t["name"].as_str().ok_or_else(|| ctx("tensor without a name".into()))?;
        let shape: Vec<usize> = t["shape"]
            .as_array()
            .ok_or_else(|| ctx(format!("{name}: no shape")))?
            .iter()
            .map(|d| d.as_u64().map(|d| d as usize))
            .collect::<Option<_>>()
            .ok_or_else(|| ctx(format!("{name}: bad shape")))?;
        let (off, nb) =
            (t["offset"].as_u64().unwrap_or(u64::MAX) as usize, t["nbytes"].as_u64().unwrap_or(u64::MAX) as usize);
        let count: usize = shape.iter().product();
        if nb != count * 8 || off.checked_add(nb).is_none_or(|e| e > bytes.len()) {
            return Err(ctx(format!(
                "{name}: {nb} bytes at {off} for shape {shape:?} does not fit the {}-byte {}",
                bytes.len(),
                bin_path.display()
            )));
        }
        let raw = &bytes[off..off + nb];
        let words = raw.chunks_exact(8).map(|c| <[u8; 8]>::try_from(c).unwrap());
        let (sum, abs_sum) = match t["dtype"].as_str() {
            Some("f64") => {
                let vals: Vec<f64> = words.map(f64::from_le_bytes).collect();
                let s = (vals.iter().sum::<f64>(), vals.iter().map(|x| x.abs()).sum::<f64>());
                f64s.insert(name.to_string(), (shape, vals));
                s
            }
            Some("i64") => {
                let vals: Vec<i64> = words.map(i64::from_le_bytes).collect();
                let s =
                    (vals.iter().map(|&x| x as f64).sum::<f64>(), vals.iter().map(|&x| (x as f64).abs()).sum::<f64>());
                i64s.insert(name.to_string(), (shape, vals));
                s
            }
            other => return Err(ctx(format!("{name}: unknown dtype {other:?}"))),
        };
        for (what, got, key) in [("sum", sum, "sum"), ("abs_sum", abs_sum, "abs_sum")] {
            if let Some(want) = t[key].as_f64() {
                if (got - want).abs() > 1e-9 * want.abs().max(1.0) {
                    return Err(ctx(format!("{name}: {what} {got} but the manifest says {want}")));
                }
            }
        }
    }
    Ok(Fixture { params: v["params"].clone(), f64s, i64s })
}

impl Fixture {
    fn f(&self, name: &str) -> &(Vec<usize>, Vec<f64>) {
        self.f64s.get(name).unwrap_or_else(|| panic!("fixture lacks f64 tensor {name}"))
    }

    fn points(&self, name: &str) -> Vec<[f64; 3]> {
        let (shape, v) = self.f(name);
        assert_eq!(shape.len(), 2, "{name} shape {shape:?}");
        assert_eq!(shape[1], 3, "{name} shape {shape:?}");
        v.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect()
    }
}

/// max |got - want| / max |want| (the README's per-tensor relative difference).
fn rel_diff(got: &[f64], want: &[f64]) -> f64 {
    assert_eq!(got.len(), want.len());
    let scale = want.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    got.iter().zip(want).fold(0.0f64, |d, (a, b)| d.max((a - b).abs())) / scale.max(f64::MIN_POSITIVE)
}

fn check_fixture(manifest: &Path) -> usize {
    let fx = load(manifest).unwrap_or_else(|e| panic!("{e}"));
    let (q, s) = (fx.points("q_pts"), fx.points("s_pts"));
    let kp = fx.points("kernel_points");
    let (nb_shape, nb) = fx.i64s.get("neighbors").expect("fixture lacks i64 tensor neighbors");
    let (x_shape, x) = fx.f("x");
    let (w_shape, w) = fx.f("weights");
    let (_, r) = fx.f("grad_out");
    let sigma = fx.params["sigma"].as_f64().expect("params.sigma");
    let (cin, cout) = (x_shape[1], w_shape[2]);
    assert_eq!(w_shape, &vec![kp.len(), cin, cout], "weights shape");
    let list = NeighborList::from_i64(nb, nb_shape[0], s.len(), nb_shape[1]).unwrap();
    let g = KpConvGeometry { query_points: &q, support_points: &s, neighbors: &list, kernel_points: &kp, sigma };
    let out = kpconv_forward(&g, x, w, cin, cout).unwrap();
    let gx = kpconv_grad_features(&g, w, r, cin, cout).unwrap();
    let gw = kpconv_grad_weights(&g, x, r, cin, cout).unwrap();
    let mut compared = 0;
    for (name, got) in [("out", &out), ("grad_x", &gx), ("grad_weights", &gw)] {
        let want = &fx.f(name).1;
        let d = rel_diff(got, want);
        println!("  {name}: {} values, relative difference {d:.3e}", want.len());
        assert!(d <= 1e-9, "{}: {name} differs by {d:e} (relative)", manifest.display());
        compared += want.len();
    }
    compared
}

fn manifests(dir: &Path) -> Vec<PathBuf> {
    let mut v: Vec<PathBuf> = std::fs::read_dir(dir)
        .unwrap_or_else(|e| panic!("PANOSTER_KPCONV_FIXTURE={}: {e}", dir.display()))
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.is_file() && p.extension().is_some_and(|x| x == "json"))
        .collect();
    v.sort();
    v
}

#[test]
#[ignore = "needs PANOSTER_KPCONV_FIXTURE (the PyTorch fixtures folder; .ci/run sets it)"]
fn kpconv_matches_every_pytorch_fixture() {
    let dir = std::env::var_os("PANOSTER_KPCONV_FIXTURE").expect("set PANOSTER_KPCONV_FIXTURE to the fixtures folder");
    let list = manifests(Path::new(&dir));
    assert!(!list.is_empty(), "no *.json fixture manifest in {dir:?}");
    for m in &list {
        let name = m.file_stem().unwrap().to_string_lossy().into_owned();
        println!("fixture {name}:");
        let n = check_fixture(m);
        println!("fixture {name}: compared {n} values");
    }
}
