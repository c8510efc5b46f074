//! `panoster train` (not built yet: its issue is open).

use clap::Args;

/// Arguments of `panoster train`.
#[derive(Args, Debug)]
pub struct TrainArgs {}

/// Runs `panoster train`.
pub fn run(_args: TrainArgs) -> Result<(), String> {
    Err("panoster train is not implemented yet".into())
}
