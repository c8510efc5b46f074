//! `panoster infer` (not built yet: its issue is open).

use clap::Args;

/// Arguments of `panoster infer`.
#[derive(Args, Debug)]
pub struct InferArgs {}

/// Runs `panoster infer`.
pub fn run(_args: InferArgs) -> Result<(), String> {
    Err("panoster infer is not implemented yet".into())
}
