//! `panoster bench` entries of the `autograd` crate: the shared case list of `bench_cases::autograd_cases`
//! (matmul: the KPConv weight GEMM and its two backward shapes; linear-gemm: the three GEMMs of the
//! paper network's 1x1 layers; elementwise; softmax; gather/scatter-add
//! at point-cloud sizes), the same list the criterion bench `cargo bench -p autograd` runs.

use super::{time_it, Ctx, Entry, Measurement};
use crate::error::Result;
use bench_cases::autograd_cases::{autograd_cases, Param, Size, Work};
use serde_json::{json, Map, Value};

/// This crate's entries: one per group of the shared case list.
pub fn entries() -> Vec<Entry> {
    vec![
        Entry { name: "matmul", group: "matmul", run: |ctx| run_group(ctx, "matmul") },
        Entry { name: "linear-gemm", group: "linear-gemm", run: |ctx| run_group(ctx, "linear-gemm") },
        Entry { name: "elementwise", group: "elementwise", run: |ctx| run_group(ctx, "elementwise") },
        Entry { name: "softmax", group: "softmax", run: |ctx| run_group(ctx, "softmax") },
        Entry { name: "gather", group: "gather", run: |ctx| run_group(ctx, "gather") },
    ]
}

/// Times every case of `group` at full size.
fn run_group(ctx: &Ctx, group: &str) -> Result<Vec<Measurement>> {
    let mut out = Vec::new();
    for case in autograd_cases().into_iter().filter(|c| c.group == group) {
        for mut p in (case.prepare)(Size::Full) {
            let mut failed = None;
            let t = time_it(ctx, || (p.run)().map_err(|e| failed = Some(e)).ok());
            if let Some(e) = failed {
                return Err(e.into());
            }
            let params: Map<String, Value> = p
                .params
                .iter()
                .map(|(k, v)| {
                    let v = match v {
                        Param::Count(n) => json!(n),
                        Param::Text(s) => json!(s),
                    };
                    (k.to_string(), v)
                })
                .collect();
            let m = Measurement::new(p.op, Value::Object(params), ctx.threads, t);
            out.push(match p.work {
                Work::Flops(f) => m.flops(f),
                Work::Bytes(b) => m.bytes(b),
            });
        }
    }
    Ok(out)
}
