//! `panoster view` (not built yet: its issue is open).

use clap::Args;

/// Arguments of `panoster view`.
#[derive(Args, Debug)]
pub struct ViewArgs {}

/// Runs `panoster view`.
pub fn run(_args: ViewArgs) -> Result<(), String> {
    Err("panoster view is not implemented yet".into())
}
