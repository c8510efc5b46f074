//! The crate picture of docs/architecture.md stays true: read from `cargo metadata`, every dependency of a
//! workspace crate points to a crate below it, the data crates (kitti, eval, sim) know no autograd, neither
//! directly nor through another crate, and nothing but the root binary depends on bench.

use std::collections::{BTreeMap, BTreeSet};
use std::process::Command;

/// Each workspace crate and its layer: a crate may depend only on crates of lower layers. Two stacks meet
/// in `train`: the networks (autograd <- ops <- model) and the data (kitti <- eval, sim); the leaf
/// utilities (splitmix, progress) sit below both.
const LAYERS: [(&str, u32); 11] = [
    ("splitmix", 0),
    ("progress", 0),
    ("autograd", 1),
    ("kitti", 1),
    ("ops", 2),
    ("eval", 2),
    ("sim", 2),
    ("model", 3),
    ("train", 4),
    ("bench", 5),
    ("panoster", 6),
];

/// The crates of the data stack, which must not reach the network stack.
const DATA_CRATES: [&str; 3] = ["kitti", "eval", "sim"];

/// The network stack's crates, which the data crates must not reach.
const NETWORK_CRATES: [&str; 3] = ["autograd", "ops", "model"];

/// The dependency edges between the workspace's own crates: (crate, dependency, kind), where kind is
/// `normal`, `build` or `dev`.
type Edges = Vec<(String, String, String)>;

/// The workspace's crates and their edges as `cargo metadata --no-deps` lists them.
fn workspace() -> (Vec<String>, Edges) {
    let out = Command::new(env!("CARGO"))
        .args(["metadata", "--format-version", "1", "--no-deps"])
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .output()
        .expect("cargo metadata runs");
    assert!(out.status.success(), "cargo metadata: {}", String::from_utf8_lossy(&out.stderr));
    let meta: serde_json::Value = serde_json::from_slice(&out.stdout).expect("cargo metadata prints JSON");
    let packages = meta["packages"].as_array().expect("cargo metadata lists packages");
    let members: BTreeSet<&str> = packages.iter().filter_map(|p| p["name"].as_str()).collect();
    let mut edges = Edges::new();
    for p in packages {
        let name = p["name"].as_str().unwrap_or_default();
        for d in p["dependencies"].as_array().into_iter().flatten() {
            let dep = d["name"].as_str().unwrap_or_default();
            if members.contains(dep) {
                let kind = d["kind"].as_str().unwrap_or("normal");
                edges.push((name.to_string(), dep.to_string(), kind.to_string()));
            }
        }
    }
    (members.into_iter().map(String::from).collect(), edges)
}

/// Every way the crates `members` and their `edges` break the picture, one message per offending edge
/// or path.
fn violations(members: &[String], edges: &Edges) -> Vec<String> {
    let layer: BTreeMap<&str, u32> = LAYERS.into_iter().collect();
    let mut out = Vec::new();
    for c in members.iter().filter(|c| !layer.contains_key(c.as_str())) {
        out.push(format!(
            "workspace crate `{c}` has no layer: give it its place in tests/layering.rs and docs/architecture.md"
        ));
    }
    // What each crate builds on (normal and build dependencies; dev-dependencies only serve its tests).
    let mut deps: BTreeMap<&str, Vec<&str>> = BTreeMap::new();
    for (from, to, kind) in edges {
        let (Some(&lf), Some(&lt)) = (layer.get(from.as_str()), layer.get(to.as_str())) else { continue };
        match kind.as_str() {
            "dev" if to == "bench" || to == "panoster" => out.push(format!(
                "`{from}` -> `{to}` (dev-dependency): nothing but the root binary depends on bench, and nothing on the binary"
            )),
            "dev" => {}
            _ => {
                deps.entry(from).or_default().push(to);
                if lt >= lf {
                    out.push(format!(
                        "`{from}` -> `{to}` ({kind} dependency): `{from}` (layer {lf}) may depend only on crates below it, \
                         and `{to}` is at layer {lt}"
                    ));
                }
            }
        }
    }
    for data in DATA_CRATES {
        // Depth-first over what `data` builds on, keeping the path that reached each crate.
        let mut stack = vec![vec![data]];
        let mut seen = BTreeSet::from([data]);
        while let Some(path) = stack.pop() {
            let last = *path.last().unwrap_or(&data);
            if NETWORK_CRATES.contains(&last) {
                out.push(format!(
                    "`{data}` reaches `{last}` ({}): the data crates know no autograd, not even through another crate",
                    path.join(" -> ")
                ));
                continue;
            }
            for &next in deps.get(last).into_iter().flatten() {
                if seen.insert(next) {
                    stack.push([path.clone(), vec![next]].concat());
                }
            }
        }
    }
    out
}

#[test]
fn every_crate_depends_only_on_crates_below_it() {
    let (members, edges) = workspace();
    assert!(members.len() >= LAYERS.len(), "cargo metadata lists the workspace: {members:?}");
    let bad = violations(&members, &edges);
    assert!(bad.is_empty(), "the crate picture is broken:\n  {}", bad.join("\n  "));
}

#[test]
fn the_check_names_every_offending_edge() {
    let e = |from: &str, to: &str, kind: &str| (from.to_string(), to.to_string(), kind.to_string());
    let edges = vec![
        e("ops", "autograd", "normal"),
        e("ops", "sim", "dev"),
        e("sim", "kitti", "normal"),
        e("kitti", "train", "normal"),
        e("train", "model", "normal"),
        e("sim", "splitmix", "normal"),
        e("splitmix", "ops", "build"),
        e("model", "bench", "dev"),
        e("newcrate", "kitti", "normal"),
    ];
    let members: Vec<String> =
        ["ops", "sim", "kitti", "train", "splitmix", "model", "newcrate"].map(String::from).into();
    let bad = violations(&members, &edges);
    let has = |part: &str| bad.iter().any(|m| m.contains(part));
    assert!(has("`kitti` -> `train` (normal dependency)"), "{bad:#?}");
    assert!(has("`splitmix` -> `ops` (build dependency)"), "{bad:#?}");
    assert!(has("`model` -> `bench` (dev-dependency)"), "{bad:#?}");
    assert!(has("`sim` reaches `ops` (sim -> splitmix -> ops)"), "{bad:#?}");
    assert!(has("`kitti` reaches `model` (kitti -> train -> model)"), "{bad:#?}");
    assert!(has("workspace crate `newcrate` has no layer"), "{bad:#?}");
    assert!(!has("`ops` -> `autograd`") && !has("`ops` -> `sim`"), "allowed edges pass: {bad:#?}");
}
