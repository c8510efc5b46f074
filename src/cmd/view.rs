//! `panoster view`: a bird's-eye PNG and/or a coloured PLY of one scan, coloured by class or instance.

use crate::error::{CliError, Result};
use crate::render::{point_colors, render_bev, write_ply, write_png, BevOptions, ColorBy};
use clap::Args;
use kitti::{read_labels, read_scan};
use std::path::PathBuf;

/// Arguments of `panoster view`.
#[derive(Args, Debug)]
pub struct ViewArgs {
    /// The scan (`velodyne/NNNNNN.bin`).
    pub scan: PathBuf,
    /// Its labels or predictions (`labels/NNNNNN.label`); without them every point is grey.
    #[arg(long)]
    pub labels: Option<PathBuf>,
    /// Colour by `class` (SemanticKITTI colours) or `instance` (one colour per object).
    #[arg(long, default_value = "class")]
    pub by: ColorBy,
    /// Bird's-eye-view PNG to write.
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Coloured point cloud (PLY) to write.
    #[arg(long)]
    pub ply: Option<PathBuf>,
    /// Write the PLY as text instead of binary.
    #[arg(long)]
    pub ascii: bool,
    /// Metres shown on each side of the sensor.
    #[arg(long, default_value_t = 50.0)]
    pub range: f32,
    /// Size of the map in pixels (square).
    #[arg(long, default_value_t = 1000)]
    pub pixels: usize,
    /// Leave out the legend panel.
    #[arg(long)]
    pub no_legend: bool,
}

/// Runs `panoster view`.
pub fn run(args: ViewArgs) -> Result<()> {
    if args.out.is_none() && args.ply.is_none() {
        return Err(CliError::Usage("nothing to write: give --out x.png and/or --ply x.ply".into()));
    }
    let scan = read_scan(&args.scan)?;
    let labels = match &args.labels {
        Some(p) => Some(read_labels(p, Some(scan.len()))?),
        None => {
            let sibling = args
                .scan
                .parent()
                .and_then(|d| d.parent())
                .zip(args.scan.file_stem())
                .map(|(d, s)| d.join("labels").join(s).with_extension("label"));
            if let Some(s) = sibling.filter(|s| s.is_file()) {
                eprintln!("note: no --labels given; {} exists", s.display());
            }
            None
        }
    };
    if let Some(out) = &args.out {
        let opts = BevOptions {
            half_extent: args.range,
            pixels: args.pixels,
            legend: !args.no_legend,
            title: args.scan.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default(),
        };
        let img = render_bev(&scan, labels.as_deref(), args.by, &opts)
            .map_err(|e| CliError::within(args.scan.display().to_string(), e))?;
        write_png(out, &img)?;
        println!("wrote {} ({}x{} px, {} points)", out.display(), img.width, img.height, scan.len());
    }
    if let Some(ply) = &args.ply {
        let colors = point_colors(scan.len(), labels.as_deref(), args.by);
        write_ply(ply, &scan, &colors, labels.as_deref(), args.ascii)?;
        println!("wrote {} ({} points)", ply.display(), scan.len());
    }
    Ok(())
}
