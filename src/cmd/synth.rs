//! `panoster synth` (not built yet: its issue is open).

use clap::Args;

/// Arguments of `panoster synth`.
#[derive(Args, Debug)]
pub struct SynthArgs {}

/// Runs `panoster synth`.
pub fn run(_args: SynthArgs) -> Result<(), String> {
    Err("panoster synth is not implemented yet".into())
}
