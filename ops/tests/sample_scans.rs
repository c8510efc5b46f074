//! Real SemanticKITTI sample scans (`PANOSTER_SAMPLE_DATA`; ignored without it): subsampling, the pyramid and
//! the neighbour-limit calibration on what the network will actually see.

use ops::{calibrate_neighbor_limits, grid_subsample, Pyramid, PyramidConfig};
use std::path::{Path, PathBuf};

/// The xyz of a velodyne `.bin`, read by the kitti crate's scan reader.
fn read_xyz(path: &Path) -> Vec<[f32; 3]> {
    kitti::read_scan(path).unwrap_or_else(|e| panic!("{e}")).xyz
}

fn scans() -> Vec<PathBuf> {
    let root = std::env::var_os("PANOSTER_SAMPLE_DATA").expect("set PANOSTER_SAMPLE_DATA to the real sample scans");
    let dir = Path::new(&root).join("sequences/00/velodyne");
    let mut v: Vec<PathBuf> = std::fs::read_dir(&dir)
        .unwrap_or_else(|e| panic!("{}: {e}", dir.display()))
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|x| x == "bin"))
        .collect();
    v.sort();
    assert!(!v.is_empty(), "no scans in {}", dir.display());
    v
}

#[test]
#[ignore = "needs PANOSTER_SAMPLE_DATA (the real sample scans; .ci/run sets it)"]
fn real_scan_pyramid_and_neighbor_limits() {
    let paths = scans();
    let cfg = PyramidConfig::default();
    let clouds: Vec<Vec<[f32; 3]>> = paths
        .iter()
        .map(|p| {
            let raw = read_xyz(p);
            let s = grid_subsample(&raw, &[], 0, None, cfg.first_dl).unwrap();
            println!("{}: {} raw points -> {} at dl = {}", p.display(), raw.len(), s.points.len(), cfg.first_dl);
            assert!(s.points.len() > 20_000 && s.points.len() < raw.len());
            s.points
        })
        .collect();
    let limits = calibrate_neighbor_limits(&clouds, &cfg, 0.9).unwrap();
    println!("calibrated neighbour limits (p90) over {} scans: {limits:?}", clouds.len());
    // The defaults were calibrated on these scans.
    assert_eq!(limits, cfg.neighbor_limits, "PyramidConfig::default() limits are stale");
    let pyr = Pyramid::build(clouds[0].clone(), &cfg).unwrap();
    let sizes = pyr.sizes();
    println!("pyramid of {}: points per layer {sizes:?}", paths[0].display());
    for l in 0..sizes.len() {
        println!(
            "  layer {l}: neighbours fill {:.1}% of {} slots",
            100.0 * pyr.neighbors[l].fill_fraction(),
            pyr.neighbors[l].h()
        );
    }
    assert!(sizes.windows(2).all(|w| w[1] < w[0]));
    assert!(pyr.upsamples.iter().all(|u| u.fill_fraction() == 1.0), "every point has a coarse nearest point");
}
