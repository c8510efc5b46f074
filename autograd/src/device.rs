//! Where the dense products run: the CPU (faer) or, in builds with the `cuda` feature, a GPU through
//! cuBLAS. Tensors always live in host memory; on `Cuda`, each GEMM copies its operands to the device,
//! runs cuBLAS and copies the result back (elementwise, gather/scatter and KPConv's gather stay on the
//! CPU). The setting is process-wide.

use crate::error::{Cause, Error, Result};
use std::sync::atomic::{AtomicU8, Ordering};

/// A compute device for the GEMMs.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Device {
    /// faer on the CPU cores (always available).
    Cpu,
    /// cuBLAS on GPU 0 (needs the `cuda` feature and a CUDA driver with libcudart/libcublas at run time).
    Cuda,
}

/// Why a device cannot be chosen, or why a GPU call failed; each names the device, library or call.
#[derive(Clone, Debug, thiserror::Error)]
pub enum DeviceError {
    /// A device name that is neither `cpu` nor `cuda`.
    #[error("unknown device '{0}': expected cpu or cuda")]
    Unknown(String),
    /// This build has no `cuda` feature.
    #[error("this panoster was built without CUDA support (rebuild with `--features cuda`)")]
    NotBuilt,
    /// None of a library's file names could be loaded (the cause is the loader's error for the last).
    #[error("cannot load {library} ({source})")]
    Load {
        /// The library's first file name (`libcudart.so`).
        library: &'static str,
        /// The dynamic loader's error.
        #[source]
        source: Cause,
    },
    /// A loaded library lacks an entry point.
    #[error("missing {symbol}: {source}")]
    Symbol {
        /// The entry point (`cudaMalloc`).
        symbol: String,
        /// The dynamic loader's error.
        #[source]
        source: Cause,
    },
    /// The driver answers but reports no GPU.
    #[error("no CUDA device (cudaGetDeviceCount returned {status}, {count} devices)")]
    NoGpu {
        /// `cudaGetDeviceCount`'s status.
        status: i32,
        /// Devices it reported.
        count: i32,
    },
    /// A CUDA runtime or cuBLAS call returned a non-zero status.
    #[error("{call} failed ({status})")]
    Call {
        /// The call and what it was for (`cudaMemcpy A`, `cudaMalloc of 1024 bytes`).
        call: String,
        /// Its status code.
        status: i32,
    },
    /// A GEMM was sent to the GPU before CUDA was initialised.
    #[error("CUDA is not initialised")]
    NotInitialised,
    /// A thread panicked while it held the GPU state.
    #[error("CUDA state poisoned")]
    Poisoned,
    /// A GEMM dimension beyond cuBLAS's 32-bit int.
    #[error("GEMM dimension {0} exceeds cuBLAS's int range")]
    TooLarge(usize),
}

static CURRENT: AtomicU8 = AtomicU8::new(0);

impl std::str::FromStr for Device {
    type Err = Error;
    fn from_str(s: &str) -> Result<Self> {
        match s {
            "cpu" => Ok(Device::Cpu),
            "cuda" | "gpu" => Ok(Device::Cuda),
            _ => Err(DeviceError::Unknown(s.to_string()).into()),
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
pub fn set(device: Device) -> Result<()> {
    if device == Device::Cuda {
        cuda_available()?;
    }
    CURRENT.store(if device == Device::Cuda { 1 } else { 0 }, Ordering::Relaxed);
    Ok(())
}

/// `Ok` with a description of GPU 0 when cuBLAS can be used, else why not.
pub fn cuda_available() -> Result<String> {
    #[cfg(feature = "cuda")]
    {
        Ok(crate::cuda::init()?)
    }
    #[cfg(not(feature = "cuda"))]
    {
        Err(DeviceError::NotBuilt.into())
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
        assert_eq!("cpu".parse::<Device>().unwrap(), Device::Cpu);
        let e = "tpu".parse::<Device>().unwrap_err();
        assert!(matches!(&e, Error::Device(DeviceError::Unknown(s)) if s == "tpu"), "{e:?}");
        assert_eq!(e.to_string(), "unknown device 'tpu': expected cpu or cuda");
        if let Err(why) = cuda_available() {
            // No feature or no GPU: asking for CUDA is an error naming why, and the device stays the CPU.
            let e = set(Device::Cuda).unwrap_err();
            assert!(matches!(e, Error::Device(_)), "{e:?}");
            assert_eq!(e.to_string(), why.to_string());
            assert_eq!(current(), Device::Cpu);
        }
        #[cfg(not(feature = "cuda"))]
        assert!(cuda_available().unwrap_err().to_string().contains("--features cuda"));
    }
}
