//! The kernel level: which instruction set the f32 GEMM tiles use. Detected once from the CPU, or forced
//! by `PANOSTER_CPU=avx512|avx2|portable` (so any host can test every path it can run). Every level gives
//! the same bits: only the tile shapes differ, never the order of a sum (see [`super::engine`]).

use std::sync::OnceLock;

/// The environment variable that forces a kernel level.
pub const CPU_ENV: &str = "PANOSTER_CPU";

/// An instruction-set level of the f32 GEMM tiles.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum KernelLevel {
    /// Plain Rust (`f32::mul_add`), what every target gets; on x86-64 hosts with FMA it is compiled
    /// with FMA enabled so that a forced portable run is not dominated by libm calls.
    Portable,
    /// 256-bit AVX2 + FMA tiles (6 x 16).
    Avx2,
    /// 512-bit AVX-512F tiles (12 x 32).
    Avx512,
}

impl KernelLevel {
    /// Every level, lowest first.
    pub(crate) const ALL: [KernelLevel; 3] = [KernelLevel::Portable, KernelLevel::Avx2, KernelLevel::Avx512];

    /// The name `PANOSTER_CPU` takes and reports print.
    pub fn name(self) -> &'static str {
        match self {
            KernelLevel::Portable => "portable",
            KernelLevel::Avx2 => "avx2",
            KernelLevel::Avx512 => "avx512",
        }
    }

    /// True when this CPU can run the level.
    pub(crate) fn is_supported(self) -> bool {
        match self {
            KernelLevel::Portable => true,
            #[cfg(target_arch = "x86_64")]
            KernelLevel::Avx2 => {
                std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma")
            }
            #[cfg(target_arch = "x86_64")]
            KernelLevel::Avx512 => std::arch::is_x86_feature_detected!("avx512f"),
            #[cfg(not(target_arch = "x86_64"))]
            KernelLevel::Avx2 | KernelLevel::Avx512 => false,
        }
    }

    /// The highest level this CPU runs.
    pub(crate) fn best_supported() -> KernelLevel {
        Self::ALL.into_iter().rev().find(|l| l.is_supported()).unwrap_or(KernelLevel::Portable)
    }

    /// Every level this CPU runs, lowest first.
    pub fn supported() -> Vec<KernelLevel> {
        Self::ALL.into_iter().filter(|l| l.is_supported()).collect()
    }

    /// Parses a `PANOSTER_CPU` value and checks that this CPU runs it.
    pub(crate) fn parse_forced(value: &str) -> crate::Result<KernelLevel> {
        let level = Self::ALL.into_iter().find(|l| l.name() == value.trim()).ok_or_else(|| {
            crate::Error::new(CPU_ENV, format!("{value:?} is not a kernel level (avx512, avx2 or portable)"))
        })?;
        if !level.is_supported() {
            return Err(crate::Error::new(
                CPU_ENV,
                format!(
                    "{}: this CPU cannot run that level (it runs: {})",
                    level.name(),
                    Self::supported().iter().map(|l| l.name()).collect::<Vec<_>>().join(", ")
                ),
            ));
        }
        Ok(level)
    }

    /// The level from `PANOSTER_CPU` when set, else the best this CPU runs.
    pub(crate) fn from_env() -> crate::Result<KernelLevel> {
        match std::env::var(CPU_ENV) {
            Ok(v) => Self::parse_forced(&v),
            Err(std::env::VarError::NotPresent) => Ok(Self::best_supported()),
            Err(e) => Err(crate::Error::new(CPU_ENV, e.to_string())),
        }
    }
}

impl std::fmt::Display for KernelLevel {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

static LEVEL: OnceLock<crate::Result<KernelLevel>> = OnceLock::new();

/// Reads `PANOSTER_CPU` (once per process) and returns the level in force, or why the variable is
/// refused. The binary calls this before any work so that a bad value is a clean error.
pub fn init_kernel_level() -> crate::Result<KernelLevel> {
    LEVEL.get_or_init(KernelLevel::from_env).clone()
}

/// The level in force. A refused `PANOSTER_CPU` stops the process here with its message: a library
/// caller that wants an error instead calls [`init_kernel_level`] first, as the binary does.
pub fn kernel_level() -> KernelLevel {
    match init_kernel_level() {
        Ok(l) => l,
        Err(e) => panic!("{e}"),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_round_trip_and_unknown_names_are_refused() {
        for l in KernelLevel::supported() {
            assert_eq!(KernelLevel::parse_forced(l.name()).unwrap(), l);
        }
        let e = KernelLevel::parse_forced("sse9").unwrap_err().to_string();
        assert!(e.contains("PANOSTER_CPU") && e.contains("sse9"), "{e}");
    }

    #[test]
    fn a_level_the_cpu_lacks_is_refused_by_name() {
        assert!(KernelLevel::Portable.is_supported());
        for l in KernelLevel::ALL.into_iter().filter(|l| !l.is_supported()) {
            let e = KernelLevel::parse_forced(l.name()).unwrap_err().to_string();
            assert!(e.contains(l.name()) && e.contains("cannot run"), "{e}");
        }
        assert!(KernelLevel::best_supported().is_supported());
    }
}
