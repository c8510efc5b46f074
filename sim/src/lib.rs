//! sim: the built-in LiDAR simulator. Procedural street scenes ray-cast with an HDL-64E-like sensor, written
//! as a SemanticKITTI dataset (`panoster synth`, and the built-in dataset `panoster train` uses when no
//! `--data` is given), and the statistics that compare its scans with real ones ([`stats`]).
//!
//! A scene is made of analytic primitives (yawed boxes, vertical cylinders, yawed ellipsoids) over a ground
//! plane whose material map holds the road, parking strips and lane markings. Rays start at the sensor, so the
//! acceleration structure bins primitives by the azimuth interval they cover (see `accel.rs`). Every scan is an
//! independent scene drawn from its own seed ([`scan_seed`]): scans of one sequence are not consecutive frames.
//!
//! Public surface (what `train`, `bench`, the binary and the tests use):
//! - [`ensure_dataset`]`(&SynthConfig::default(), dir, true)` makes the default dataset (40 scans in sequence 00,
//!   8 in the validation sequence 08) on first use and reuses it afterwards (`dir/synth.json` records what was
//!   made); [`generate_dataset`] always remakes it. Both take a [`SynthConfig`] ([`SequenceSpec`]s, a
//!   [`SceneConfig`]) and return a [`Summary`].
//! - [`simulate_scan`]`(seed, &SceneConfig::default())` gives one scan and its labels in memory;
//!   [`generate_scene`] and [`scan_scene`] are its two halves, a [`Scene`] (with its [`Primitive`]s and the
//!   [`Hit`]s of a ray cast) and the sensor ([`SensorConfig`]) over it.
//! - [`stats`]: [`ScanStatistics`] of a simulation or a dataset, and the table that compares them.
//! - [`scan_seed`], and `splitmix`'s seed mixer re-exported ([`mix_seed`], [`SplitMix64`]); [`SimError`].
//!
//! Labels follow SemanticKITTI: raw id in the low 16 bits, instance in the high 16 for things (numbered from 1
//! per training class within a scan), 0 for stuff. Street clutter is labelled other-object (99) and
//! other-structure (52), which training and evaluation ignore, as in the real data.

mod accel;
mod builder;
pub mod dataset;
mod error;
mod frontage;
mod ground;
mod pose;
mod roughness;
mod scene;
mod sensor;
mod shape;
pub mod simulate;
pub mod stats;
mod street;
mod stuff;
mod things;
mod traffic;

pub use dataset::{ensure_dataset, generate_dataset, scan_seed, SequenceSpec, Summary, SynthConfig};
pub use error::{Result, SimError};
pub use scene::{Hit, Primitive, Scene, Surface};
pub use sensor::SensorConfig;
pub use shape::{Aabb, Shape};
pub use simulate::{scan_scene, simulate_scan};
pub use splitmix::{mix_seed, splitmix64, SplitMix64};
pub use stats::ScanStatistics;

use rand::{Rng, SeedableRng};
use serde::{Deserialize, Serialize};

/// The random generator of scenes and sensor noise (seeded per scan, so results do not depend on threads).
pub(crate) type SceneRng = rand_chacha::ChaCha8Rng;

/// A uniform draw from [lo, hi), or `lo` when the interval is empty.
pub(crate) fn uniform(rng: &mut SceneRng, lo: f64, hi: f64) -> f64 {
    if hi > lo {
        rng.random_range(lo..hi)
    } else {
        lo
    }
}

/// What a simulated scan depends on besides its seed.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct SceneConfig {
    /// The sensor model.
    pub sensor: SensorConfig,
}

/// Draws the scene of one scan: street, sidewalks, frontage, furniture and things, in the sensor frame.
pub fn generate_scene(seed: u64, cfg: &SceneConfig) -> Scene {
    let mut rng = SceneRng::seed_from_u64(seed);
    let st = street::Street::random(&mut rng);
    let ground = st.ground(&mut rng);
    let mut b = builder::SceneBuilder::new();
    st.slabs(&mut b, &mut rng);
    frontage::build(&mut b, &mut rng, &st);
    traffic::build(&mut b, &mut rng, &st);
    let yaw = if rng.random_bool(0.8) { rng.random_range(-0.06..0.06) } else { rng.random_range(-0.35..0.35) };
    let t = cfg.sensor.max_tilt_deg.to_radians();
    let (pitch, roll) = (uniform(&mut rng, -t, t), uniform(&mut rng, -t, t));
    let j = cfg.sensor.height_jitter;
    let height = cfg.sensor.height + uniform(&mut rng, -j, j);
    b.finish(ground, yaw, height, cfg.sensor.max_range).tilted(scene::tilt(pitch, roll))
}
