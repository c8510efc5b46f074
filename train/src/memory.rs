//! The memory a training step needs, estimated from the config before anything large is allocated, and
//! the memory this machine has for it; `panoster train` refuses a run whose estimate exceeds what is
//! available (docs/memory.md says how the estimate is made and how close it is).
//!
//! A step holds the parameters, their gradients (the tape's and the step's running sum), the optimiser's
//! state, the tape of one scan (scans of a batch are run one after another and dropped) and the samples:
//! the one trained on and the `data.prefetch` the loader prepares ahead.

use crate::config::{OptimizerKind, TrainConfig};
use crate::data::DatasetStats;
use crate::error::{Result, TrainError};
use crate::network::TrainNetwork;
use std::path::Path;

/// Bytes of an f32.
const F32: f64 = 4.0;
/// Bytes in a GiB.
const GIB: f64 = (1u64 << 30) as f64;
/// What the process holds beyond its live heap, as a share of it: the buffer pool keeps freed blocks
/// mapped up to a quarter above the live peak (`autograd::buffer_pool`), so the resident set runs about
/// that much above the heap (1.16x to 1.55x on the four presets, docs/memory.md).
pub(crate) const RESIDENT_SLACK: f64 = 0.25;

/// What one training scan costs, from the network's own formula.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ScanBytes {
    /// What the tape was counted at: points (or pixels) per scan.
    pub(crate) points: f64,
    /// What they are (`points`, `pixels`).
    pub(crate) unit: &'static str,
    /// The tape of the forward, the loss and the backward's transients, bytes.
    pub(crate) tape: f64,
    /// One prepared sample (points, features, labels, and PanosterK's pyramid), bytes.
    pub(crate) sample: f64,
}

/// The estimated peak memory of one training step, by part (bytes).
#[derive(Clone, Debug, PartialEq)]
pub struct MemoryEstimate {
    /// Trainable scalars, counted from the network's plan.
    pub(crate) parameter_count: usize,
    /// The parameters.
    pub parameters: f64,
    /// The gradients: the tape's and the step's running sum.
    pub gradients: f64,
    /// The optimiser's state (SGD momentum: one copy; Adam: two).
    pub optimiser: f64,
    /// What the tape was counted at, and what it counts (`points`, `pixels`).
    pub points: (f64, &'static str),
    /// The tape of one scan.
    pub tape: f64,
    /// The scan trained on and the `prefetch` prepared ahead.
    pub samples: f64,
    /// Samples prepared ahead (`data.prefetch`).
    pub(crate) prefetch: usize,
}

impl MemoryEstimate {
    /// The estimate of `cfg` for a network of `parameter_count` trainable scalars whose scan costs `scan`.
    pub(crate) fn new(cfg: &TrainConfig, parameter_count: usize, scan: ScanBytes) -> Self {
        let p = parameter_count as f64 * F32;
        let copies = match cfg.optim.optimizer {
            OptimizerKind::Sgd => 1.0,
            OptimizerKind::Adam => 2.0,
        };
        let prefetch = cfg.data.prefetch;
        MemoryEstimate {
            parameter_count,
            parameters: p,
            gradients: 2.0 * p,
            optimiser: copies * p,
            points: (scan.points, scan.unit),
            tape: scan.tape,
            samples: (prefetch as f64 + 1.0) * scan.sample,
            prefetch,
        }
    }

    /// The parameters, gradients and optimiser state alone: what is allocated before any scan is read.
    pub(crate) fn state_bytes(&self) -> f64 {
        self.parameters + self.gradients + self.optimiser
    }

    /// The live heap at the step's peak: the state, the tape and the samples.
    pub fn heap(&self) -> f64 {
        self.state_bytes() + self.tape + self.samples
    }

    /// What the resident set holds beyond the heap (`RESIDENT_SLACK`).
    pub fn slack(&self) -> f64 {
        RESIDENT_SLACK * self.heap()
    }

    /// The whole step: the peak resident set, which is what the machine must have.
    pub fn total(&self) -> f64 {
        self.heap() + self.slack()
    }

    /// One line per part, for `--dry-run` and the start of a run.
    pub(crate) fn lines(&self) -> Vec<String> {
        let (n, what) = self.points;
        vec![
            format!("memory estimate of a step: {} in all", size(self.total())),
            format!("  parameters: {} ({} trainable scalars)", size(self.parameters), self.parameter_count),
            format!("  gradients (the tape's and the step's sum): {}", size(self.gradients)),
            format!("  optimiser state: {}", size(self.optimiser)),
            format!("  tape of one scan at {n:.0} {what}: {}", size(self.tape)),
            format!(
                "  samples (the one trained on and data.prefetch = {} ahead): {}",
                self.prefetch,
                size(self.samples)
            ),
            format!("  allocator slack (the buffer pool keeps up to a quarter more mapped): {}", size(self.slack())),
        ]
    }
}

/// The estimate of a step of network `M` under `cfg`, at the dataset's statistics when they are known
/// (see [`TrainNetwork::scan_bytes`]).
pub fn estimate<M: TrainNetwork>(cfg: &TrainConfig, stats: Option<&DatasetStats>) -> Result<MemoryEstimate> {
    Ok(MemoryEstimate::new(cfg, M::planned_parameters(cfg), M::scan_bytes(cfg, stats)?))
}

/// `bytes` as TiB, GiB or MiB.
pub(crate) fn size(bytes: f64) -> String {
    if bytes >= 1024.0 * GIB {
        format!("{:.1} TiB", bytes / GIB / 1024.0)
    } else if bytes >= GIB {
        format!("{:.1} GiB", bytes / GIB)
    } else {
        format!("{:.0} MiB", bytes / (1u64 << 20) as f64)
    }
}

/// The memory this process may still use, and where the figure comes from.
#[derive(Clone, Debug, PartialEq)]
pub(crate) struct Available {
    /// Bytes.
    pub(crate) bytes: f64,
    /// Where it was read (`MemAvailable in /proc/meminfo`, `cgroup limit ...`).
    pub(crate) source: String,
}

/// A number in a file of the kernel's (`max` or a huge value: no limit).
fn read_number(path: &Path) -> Option<f64> {
    let text = std::fs::read_to_string(path).ok()?;
    let v: f64 = text.trim().parse().ok()?;
    // cgroup v1 writes "no limit" as the largest page-aligned i64.
    (v < 1e18).then_some(v)
}

/// The cgroup memory limit of this process and its current use: cgroup v2's `memory.max` and
/// `memory.current`, else cgroup v1's `memory.limit_in_bytes` and `memory.usage_in_bytes`.
fn cgroup_room() -> Option<Available> {
    let own = std::fs::read_to_string("/proc/self/cgroup").unwrap_or_default();
    let v2 = own.lines().find_map(|l| l.strip_prefix("0::")).unwrap_or("/");
    let v1 = own.lines().find_map(|l| l.split_once(":memory:").map(|(_, p)| p)).unwrap_or("/");
    let root = Path::new("/sys/fs/cgroup");
    let candidates = [
        (root.join(v2.trim_start_matches('/')), "memory.max", "memory.current"),
        (root.to_path_buf(), "memory.max", "memory.current"),
        (root.join("memory").join(v1.trim_start_matches('/')), "memory.limit_in_bytes", "memory.usage_in_bytes"),
        (root.join("memory"), "memory.limit_in_bytes", "memory.usage_in_bytes"),
    ];
    candidates.iter().find_map(|(dir, limit, used)| {
        let l = read_number(&dir.join(limit))?;
        let u = read_number(&dir.join(used)).unwrap_or(0.0);
        Some(Available {
            bytes: (l - u).max(0.0),
            source: format!("cgroup limit {} less {} in use ({})", size(l), size(u), dir.join(limit).display()),
        })
    })
}

/// `MemAvailable` of `/proc/meminfo`.
fn mem_available() -> Option<Available> {
    let text = std::fs::read_to_string("/proc/meminfo").ok()?;
    let kb: f64 =
        text.lines().find_map(|l| l.strip_prefix("MemAvailable:"))?.split_whitespace().next()?.parse().ok()?;
    Some(Available { bytes: kb * 1024.0, source: "MemAvailable in /proc/meminfo".into() })
}

/// The memory available to this process: the smaller of its cgroup's room and `MemAvailable`; `None`
/// where neither can be read (not Linux).
pub(crate) fn available() -> Option<Available> {
    match (cgroup_room(), mem_available()) {
        (Some(c), Some(m)) => Some(if c.bytes < m.bytes { c } else { m }),
        (c, m) => c.or(m),
    }
}

/// The option that turns the refusal into a warning.
pub(crate) const SKIP_FLAG: &str = "--skip-memory-check";

/// Refuses `needed` bytes (what `what` needs) over `available`; with `skip`, the refusal becomes the
/// warning returned. Nothing is refused where the available memory is unknown.
pub(crate) fn check(needed: f64, what: &str, available: Option<&Available>, skip: bool) -> Result<Option<String>> {
    let Some(a) = available else { return Ok(None) };
    if needed <= a.bytes {
        return Ok(None);
    }
    let m = format!(
        "{what} needs about {} ({:.0} GB); this machine has {} available ({})",
        size(needed),
        needed / 1e9,
        size(a.bytes),
        a.source
    );
    if skip {
        return Ok(Some(format!("warning: {m}; going on ({SKIP_FLAG})")));
    }
    Err(TrainError::Memory(format!(
        "{m}. Lower the sizes in the config (model widths, data.max_points, data.prefetch, the image size), or \
         pass {SKIP_FLAG} if you know better"
    )))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn estimate(prefetch: usize) -> MemoryEstimate {
        let mut cfg = TrainConfig::preset("tiny").unwrap();
        cfg.data.prefetch = prefetch;
        MemoryEstimate::new(&cfg, 1000, ScanBytes { points: 500.0, unit: "points", tape: 1e6, sample: 1e5 })
    }

    #[test]
    fn the_estimate_adds_its_parts() {
        let e = estimate(2);
        assert_eq!(e.parameters, 4000.0);
        assert_eq!(e.state_bytes(), 4000.0 * 4.0, "weights, two gradient copies, SGD momentum");
        assert_eq!(e.samples, 3e5, "the sample trained on and two ahead");
        assert_eq!(e.heap(), 16_000.0 + 1e6 + 3e5);
        assert_eq!(e.total(), e.heap() * (1.0 + RESIDENT_SLACK));
        assert!(e.lines().iter().any(|l| l.contains("500 points")));
    }

    #[test]
    fn an_estimate_over_the_memory_is_refused_naming_both_unless_skipped() {
        let a = Available { bytes: 2.0 * GIB, source: "test".into() };
        assert_eq!(check(GIB, "this run", Some(&a), false).unwrap(), None);
        let e = check(500e9, "this model's parameters", Some(&a), false).unwrap_err().to_string();
        assert!(
            e.contains("needs about 465.7 GiB (500 GB)")
                && size(5e15).ends_with("TiB")
                && e.contains("2.0 GiB available (test)"),
            "{e}"
        );
        assert!(e.contains(SKIP_FLAG), "{e}");
        let w = check(500e9, "this run", Some(&a), true).unwrap().unwrap();
        assert!(w.starts_with("warning:") && w.contains(SKIP_FLAG), "{w}");
        assert_eq!(check(500e9, "this run", None, false).unwrap(), None);
    }

    #[test]
    fn the_plans_count_the_parameters_the_networks_make() {
        struct Count<'a>(&'a TrainConfig);
        impl crate::network::NetworkJob for Count<'_> {
            type Output = (usize, usize);
            fn run<M: TrainNetwork>(self) -> (usize, usize) {
                (M::planned_parameters(self.0), M::from_config(self.0).unwrap().num_parameters())
            }
        }
        for preset in ["tiny", "paper", "tiny-s", "paper-s"] {
            let cfg = TrainConfig::preset(preset).unwrap();
            let (planned, made) = crate::network::with_network(cfg.model.arch(), Count(&cfg));
            assert_eq!(planned, made, "{preset}");
            let e = estimate_for(&cfg);
            assert!(e.total() > e.heap() && e.tape > e.state_bytes(), "{preset}: {e:?}");
        }
    }

    /// The estimate of `cfg` without dataset statistics.
    fn estimate_for(cfg: &TrainConfig) -> MemoryEstimate {
        struct Estimate<'a>(&'a TrainConfig);
        impl crate::network::NetworkJob for Estimate<'_> {
            type Output = MemoryEstimate;
            fn run<M: TrainNetwork>(self) -> MemoryEstimate {
                super::estimate::<M>(self.0, None).unwrap()
            }
        }
        crate::network::with_network(cfg.model.arch(), Estimate(cfg))
    }

    #[test]
    fn widths_from_a_config_are_bounded_and_counted_without_wrapping() {
        let mut cfg = TrainConfig::preset("tiny").unwrap();
        cfg.model.kpconv_mut().unwrap().first_features = 1_000_000;
        cfg.validate().unwrap();
        let e = estimate_for(&cfg);
        assert!(e.parameters > 1e15, "{e:?}");
        cfg.model.kpconv_mut().unwrap().first_features = 1 << 40;
        let m = cfg.validate().unwrap_err().to_string();
        assert!(m.contains("first_features") && m.contains("at most"), "{m}");
        let mut cfg = TrainConfig::preset("tiny-s").unwrap();
        cfg.model.salsanext_mut().unwrap().base_channels = 1 << 40;
        assert!(estimate_for(&cfg).parameters > 1e19, "a huge width saturates, it does not wrap");
    }

    #[test]
    fn this_machine_reports_its_memory() {
        let a = available().expect("Linux reports MemAvailable");
        assert!(a.bytes > 0.0 && !a.source.is_empty(), "{a:?}");
    }
}
