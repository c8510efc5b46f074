//! `panoster bench` entries of the shared case list `crate::all_cases` (autograd: matmul, linear-gemm,
//! elementwise, softmax, gather; ops: grid subsampling, the pyramid, KPConv, PanosterS's image ops), the
//! same list the criterion benches `cargo bench -p autograd` and `cargo bench -p ops` run.
//!
//! The scan is the first of `--data` (`sequences/00/velodyne/000000.bin`), or a synthetic one. With the
//! environment variable `PANOSTER_TORCH_INPUTS=.../cloud_N80000_H25.npz` (from `kpconv_torch_bench.py
//! --save-inputs DIR`) the KPConv entries also run on exactly the PyTorch reference's neighbour lists.

use crate::error::Result;
use crate::harness::{time_it, Ctx, Entry, Measurement, Run};
use crate::{all_cases, Param, Prepared, Setup, Size, Work};
use serde_json::{json, Map, Value};

/// One entry per case of the shared list.
pub(crate) fn entries() -> Vec<Entry> {
    all_cases().into_iter().map(|c| Entry { name: c.name, group: c.group, run: Run::Cases(c.prepare) }).collect()
}

/// Prepares a case at full size and times each of its inputs.
pub(crate) fn run_case(ctx: &Ctx, prepare: fn(&Setup) -> crate::Result<Vec<Prepared>>) -> Result<Vec<Measurement>> {
    let setup = Setup {
        size: Size::Full,
        scan_root: ctx.data.clone(),
        torch_inputs: std::env::var_os("PANOSTER_TORCH_INPUTS").map(Into::into),
    };
    let mut out = Vec::new();
    for mut p in prepare(&setup)? {
        let mut failed = None;
        let t = time_it(ctx, || (p.run)().map_err(|e| failed = Some(e)).ok());
        if let Some(e) = failed {
            return Err(e);
        }
        let params: Map<String, Value> = p.params.iter().map(|(k, v)| (k.to_string(), param_json(v))).collect();
        let m = Measurement::new(p.op, Value::Object(params), ctx.threads, t);
        out.push(match p.work {
            Work::Flops(f) => m.flops(f),
            Work::Bytes(b) => m.bytes(b),
            Work::Items(n, unit) => m.items(n, unit),
        });
    }
    Ok(out)
}

fn param_json(p: &Param) -> Value {
    match p {
        Param::Count(n) => json!(n),
        Param::Counts(v) => json!(v),
        Param::Real(x) => json!(x),
        Param::Text(s) => json!(s),
    }
}
