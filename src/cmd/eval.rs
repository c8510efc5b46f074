//! `panoster eval` (not built yet: its issue is open).

use clap::Args;

/// Arguments of `panoster eval`.
#[derive(Args, Debug)]
pub struct EvalArgs {}

/// Runs `panoster eval`.
pub fn run(_args: EvalArgs) -> Result<(), String> {
    Err("panoster eval is not implemented yet".into())
}
