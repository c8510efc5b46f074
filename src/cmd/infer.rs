//! `panoster infer`: whole-scan panoptic predictions in the official SemanticKITTI layout.

use crate::error::Result;
use clap::Args;
use std::path::PathBuf;

/// Arguments of `panoster infer`.
#[derive(Args, Debug)]
pub struct InferArgs {
    /// A training checkpoint (`RUN/best.safetensors` or `RUN/last.safetensors`).
    #[arg(long)]
    pub checkpoint: PathBuf,
    /// Dataset root in the SemanticKITTI layout.
    #[arg(long)]
    pub data: PathBuf,
    /// Split (`valid`, `train`, `test`) or sequence numbers (`08,09`).
    #[arg(long, default_value = "valid")]
    pub split: String,
    /// Predictions root: writes OUT/sequences/SS/predictions/NNNNNN.label.
    #[arg(long)]
    pub out: PathBuf,
    /// Apply the paper's post-processing (post_cyclists, post_splitter, post_merger).
    #[arg(long)]
    pub post: bool,
    /// Where the GEMMs run: cpu, cuda, or auto (cuda when this build has the `cuda` feature and a GPU
    /// answers, else cpu with a one-line notice).
    #[arg(long, default_value = "auto")]
    pub device: String,
    /// Worker threads (default: all cores).
    #[arg(long)]
    pub threads: Option<usize>,
}

/// Runs `panoster infer`.
pub fn run(args: InferArgs) -> Result<()> {
    crate::cmd::select_device(&args.device)?;
    let pool = crate::cmd::thread_pool(args.threads)?;
    let opts = train::infer::InferOptions {
        checkpoint: args.checkpoint,
        data: args.data,
        split: args.split,
        out: args.out.clone(),
        post: args.post,
        progress: true,
    };
    let o = pool.install(|| train::infer::run(&opts))?;
    // Scans without points run no forward, so they are left out of the forward rate.
    let forwarded = o.scans - o.empty;
    let forward_rate = if forwarded > 0 && o.stages.forward_s > 0.0 {
        format!(", forward passes {:.2} scans/s", forwarded as f64 / o.stages.forward_s)
    } else {
        String::new()
    };
    println!(
        "wrote {} scans ({} points) to {}: {:.2} scans/s overall{forward_rate}",
        o.scans,
        o.points,
        args.out.join("sequences").display(),
        o.scans_per_second(),
    );
    if forwarded > 0 {
        println!("  ms per scan: {}", o.stages.per_scan_line(forwarded));
    }
    if o.empty > 0 {
        println!("  of them {} scan(s) without points, each with an empty prediction file", o.empty);
    }
    if args.post {
        println!(
            "post-processing: {} bicyclists relabelled, {} instances split off, {} merged",
            o.post.cyclists_relabelled, o.post.instances_split_off, o.post.instances_merged
        );
    }
    Ok(())
}
