//! Where the dense products run: the CPU (faer) or, in builds with the `cuda` feature, a GPU through
//! cuBLAS. Tensors always live in host memory; on `Cuda`, each GEMM copies its operands to the device,
//! runs cuBLAS and copies the result back (elementwise, gather/scatter and KPConv's gather stay on the
//! CPU). The setting is process-wide.

use std::sync::atomic::{AtomicU8, Ordering};

/// A compute device for the GEMMs.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Device {
    /// faer on the CPU cores (always available).
    Cpu,
    /// cuBLAS on GPU 0 (needs the `cuda` feature and a CUDA driver with libcudart/libcublas at run time).
    Cuda,
}

static CURRENT: AtomicU8 = AtomicU8::new(0);

impl std::str::FromStr for Device {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "cpu" => Ok(Device::Cpu),
            "cuda" | "gpu" => Ok(Device::Cuda),
            _ => Err(format!("unknown device '{s}': expected cpu or cuda")),
        }
    }
}

/// The device GEMMs run on now.
pub fn current() -> Device {
    if CURRENT.load(Ordering::Relaxed) == 1 {
        Device::Cuda
    } else {
        Device::Cpu
    }
}

/// Selects the device for all later GEMMs. Choosing `Cuda` loads the CUDA libraries and opens GPU 0
/// first, and fails with one clear line (no panic) when this build has no `cuda` feature or the machine
/// has no usable GPU/driver.
pub fn set(device: Device) -> Result<(), String> {
    if device == Device::Cuda {
        cuda_available()?;
    }
    CURRENT.store(if device == Device::Cuda { 1 } else { 0 }, Ordering::Relaxed);
    Ok(())
}

/// `Ok` with a description of GPU 0 when cuBLAS can be used, else why not.
pub fn cuda_available() -> Result<String, String> {
    #[cfg(feature = "cuda")]
    {
        crate::cuda::init()
    }
    #[cfg(not(feature = "cuda"))]
    {
        Err("this panoster was built without CUDA support (rebuild with `--features cuda`)".into())
    }
}

/// For `--device auto`: CUDA when available, else the CPU with a one-line notice on stderr.
pub fn set_auto() -> Device {
    match set(Device::Cuda) {
        Ok(()) => Device::Cuda,
        Err(why) => {
            if cfg!(feature = "cuda") {
                eprintln!("note: no usable CUDA GPU ({why}); running on the CPU");
            }
            Device::Cpu
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parse_and_refuse_cleanly_without_a_gpu() {
        assert_eq!("cpu".parse::<Device>(), Ok(Device::Cpu));
        assert!("tpu".parse::<Device>().unwrap_err().contains("tpu"));
        if cuda_available().is_err() {
            // No feature or no GPU: asking for CUDA is an error, and the device stays the CPU.
            assert!(set(Device::Cuda).is_err());
            assert_eq!(current(), Device::Cpu);
        }
    }
}
