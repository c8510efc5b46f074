//! The GPU backend against the CPU (built with `--features cuda`; run on a GPU host with
//! `cargo test --release --features cuda -p autograd --test cuda_backend -- --ignored`).
#![cfg(feature = "cuda")]

use autograd::gradcheck::{check_f32_matches_f64, gradcheck, uniform, Options};
use autograd::linalg::Operand;
use autograd::{device, linalg, Device, Tensor, Var};
use std::sync::Mutex;

/// The device is process-wide: tests that switch it run one at a time.
static DEVICE_LOCK: Mutex<()> = Mutex::new(());

fn on_gpu() {
    device::set(Device::Cuda).expect("these tests need a CUDA GPU with libcudart and libcublas");
}

/// Sizes at or above the GPU threshold (2^21 multiply-adds), so the products really run in cuBLAS.
const M: usize = 160;
const K: usize = 128;
const N: usize = 112;

#[test]
#[ignore = "needs a CUDA GPU"]
fn gpu_gemm_matches_cpu_for_every_transpose() {
    let _one_at_a_time = DEVICE_LOCK.lock().unwrap();
    let a = uniform(&[M, K], -1.0, 1.0, 1);
    let b = uniform(&[K, N], -1.0, 1.0, 2);
    for (ta, tb) in [(false, false), (true, false), (false, true), (true, true)] {
        let at = if ta {
            Tensor::new((0..M * K).map(|i| a.data()[(i % M) * K + i / M]).collect(), &[K, M]).unwrap()
        } else {
            a.clone()
        };
        let bt = if tb {
            Tensor::new((0..K * N).map(|i| b.data()[(i % K) * N + i / K]).collect(), &[N, K]).unwrap()
        } else {
            b.clone()
        };
        let run = |d: Device| {
            device::set(d).unwrap();
            let mut c = vec![0.25f64; M * N];
            linalg::gemm(
                linalg::Gemm::new([M, N, K], Operand::new(at.data(), ta), Operand::new(bt.data(), tb))
                    .alpha(1.5)
                    .accumulate(true),
                &mut c,
            );
            c
        };
        let (cpu, gpu) = (run(Device::Cpu), run(Device::Cuda));
        let worst = cpu.iter().zip(&gpu).fold(0.0f64, |m, (x, y)| m.max((x - y).abs()));
        assert!(worst < 1e-10, "ta={ta} tb={tb}: f64 GPU vs CPU differ by {worst}");
    }
    device::set(Device::Cpu).unwrap();
}

#[test]
#[ignore = "needs a CUDA GPU"]
fn gradcheck_and_f32_vs_f64_on_the_gpu() {
    let _one_at_a_time = DEVICE_LOCK.lock().unwrap();
    on_gpu();
    let inputs = vec![uniform(&[M, K], -1.0, 1.0, 3), uniform(&[K, N], -1.0, 1.0, 4)];
    let fast = Options { fast: Some(true), ..Options::default() };
    gradcheck("matmul (cuda)", |v: &[Var<f64>]| v[0].matmul(&v[1]), &inputs, &fast).unwrap();
    gradcheck("matmul_t (cuda)", |v: &[Var<f64>]| v[1].matmul_t(true, &v[0], true), &inputs, &fast).unwrap();
    check_f32_matches_f64(
        "matmul (cuda)",
        |v: &[Var<f64>]| v[0].matmul(&v[1]),
        |v: &[Var<f32>]| v[0].matmul(&v[1]),
        &inputs,
        1e-4,
    )
    .unwrap();
    device::set(Device::Cpu).unwrap();
}

/// Asking for CUDA either switches to it (a GPU host) or is an error that says why (which library or
/// device is missing) and leaves the CPU in force.
#[test]
fn cuda_is_used_when_it_answers_and_a_clean_error_otherwise() {
    let _one_at_a_time = DEVICE_LOCK.lock().unwrap();
    device::set(Device::Cpu).unwrap();
    match device::cuda_available() {
        Ok(gpu) => {
            assert!(!gpu.is_empty(), "no description of GPU 0");
            device::set(Device::Cuda).unwrap();
            assert_eq!(device::current(), Device::Cuda);
            device::set(Device::Cpu).unwrap();
        }
        Err(why) => {
            let e = device::set(Device::Cuda).unwrap_err().to_string();
            assert_eq!(e, why.to_string(), "set(Cuda) reports why CUDA is not available");
            let e = e.to_lowercase();
            assert!(e.contains("cuda") || e.contains("cublas"), "the error names what is missing: {e}");
            assert_eq!(device::current(), Device::Cpu);
        }
    }
}
