//! cuBLAS through a small hand-written FFI over the dynamically loaded libcudart and libcublas (built only
//! with the `cuda` feature). Nothing is linked at build time, so the build needs no CUDA toolkit, and a
//! machine without a driver gets an error from [`init`], never a panic.
//!
//! Row-major GEMMs map onto column-major cuBLAS by swapping the operands: the column-major view of a
//! row-major `C = op(A) op(B)` is `C^T = op(B)^T op(A)^T`. TF32 stays off (cuBLAS's default math mode),
//! so f32 results match the CPU within f32 rounding.

use crate::device::DeviceError;
use libloading::Library;
use std::ffi::{c_int, c_void};
use std::sync::{Arc, Mutex, OnceLock};

type CudaMalloc = unsafe extern "C" fn(*mut *mut c_void, usize) -> c_int;
type CudaFree = unsafe extern "C" fn(*mut c_void) -> c_int;
type CudaMemcpy = unsafe extern "C" fn(*mut c_void, *const c_void, usize, c_int) -> c_int;
type CudaGetDeviceCount = unsafe extern "C" fn(*mut c_int) -> c_int;
type CublasCreate = unsafe extern "C" fn(*mut *mut c_void) -> c_int;
type CublasSgemm = unsafe extern "C" fn(
    *mut c_void,
    c_int,
    c_int,
    c_int,
    c_int,
    c_int,
    *const f32,
    *const f32,
    c_int,
    *const f32,
    c_int,
    *const f32,
    *mut f32,
    c_int,
) -> c_int;
type CublasDgemm = unsafe extern "C" fn(
    *mut c_void,
    c_int,
    c_int,
    c_int,
    c_int,
    c_int,
    *const f64,
    *const f64,
    c_int,
    *const f64,
    c_int,
    *const f64,
    *mut f64,
    c_int,
) -> c_int;

const H2D: c_int = 1;
const D2H: c_int = 2;
const OP_N: c_int = 0;
const OP_T: c_int = 1;

/// The loaded CUDA entry points and the cuBLAS handle.
pub(crate) struct Api {
    _cudart: Library,
    _cublas: Library,
    malloc: CudaMalloc,
    free: CudaFree,
    memcpy: CudaMemcpy,
    sgemm: CublasSgemm,
    dgemm: CublasDgemm,
    handle: *mut c_void,
}

// SAFETY: the handle and the device buffers are only used under the `STATE` mutex.
unsafe impl Send for Api {}

/// Grow-only device buffers for the three operands, reused across calls.
struct State {
    api: Api,
    bufs: [(*mut c_void, usize); 3],
}

unsafe impl Send for State {}

static STATE: OnceLock<Result<Mutex<State>, DeviceError>> = OnceLock::new();

/// The first of `names` that loads; else the loader's error for the last, naming the first.
fn open(names: &[&'static str]) -> Result<Library, DeviceError> {
    let mut last = None;
    for n in names {
        // SAFETY: loading the CUDA runtime runs its initialisers, which is what using it requires.
        match unsafe { Library::new(*n) } {
            Ok(l) => return Ok(l),
            Err(e) => last = Some(e),
        }
    }
    let source: crate::error::Cause = match last {
        Some(e) => Arc::new(e),
        None => Arc::new(std::io::Error::other("no file names to try")),
    };
    Err(DeviceError::Load { library: names[0], source })
}

fn load() -> Result<State, DeviceError> {
    let cudart = open(&["libcudart.so", "libcudart.so.13", "libcudart.so.12", "libcudart.so.11.0"])?;
    let cublas = open(&["libcublas.so", "libcublas.so.13", "libcublas.so.12", "libcublas.so.11"])?;
    // SAFETY: the symbol types are those of the CUDA runtime and cuBLAS v2 C APIs.
    unsafe {
        macro_rules! sym {
            ($lib:expr, $name:literal) => {
                *$lib.get($name).map_err(|e| DeviceError::Symbol {
                    symbol: String::from_utf8_lossy(&$name[..$name.len() - 1]).into_owned(),
                    source: Arc::new(e),
                })?
            };
        }
        let count: CudaGetDeviceCount = sym!(cudart, b"cudaGetDeviceCount\0");
        let mut n: c_int = 0;
        let rc = count(&mut n);
        if rc != 0 || n == 0 {
            return Err(DeviceError::NoGpu { status: rc, count: n });
        }
        let create: CublasCreate = sym!(cublas, b"cublasCreate_v2\0");
        let mut handle = std::ptr::null_mut();
        let rc = create(&mut handle);
        if rc != 0 {
            return Err(DeviceError::Call { call: "cublasCreate".into(), status: rc });
        }
        let api = Api {
            malloc: sym!(cudart, b"cudaMalloc\0"),
            free: sym!(cudart, b"cudaFree\0"),
            memcpy: sym!(cudart, b"cudaMemcpy\0"),
            sgemm: sym!(cublas, b"cublasSgemm_v2\0"),
            dgemm: sym!(cublas, b"cublasDgemm_v2\0"),
            handle,
            _cudart: cudart,
            _cublas: cublas,
        };
        Ok(State { api, bufs: [(std::ptr::null_mut(), 0); 3] })
    }
}

/// Loads the libraries and opens GPU 0 once; returns a description or why CUDA cannot be used.
pub(crate) fn init() -> Result<String, DeviceError> {
    match STATE.get_or_init(|| load().map(Mutex::new)) {
        Ok(_) => Ok("CUDA GPU 0 via cuBLAS".into()),
        Err(e) => Err(e.clone()),
    }
}

impl State {
    /// A device buffer of at least `bytes` for operand slot `i`.
    fn buffer(&mut self, i: usize, bytes: usize) -> Result<*mut c_void, DeviceError> {
        if self.bufs[i].1 < bytes {
            // SAFETY: freeing our own earlier allocation (or null), then allocating a new one.
            unsafe {
                if !self.bufs[i].0.is_null() {
                    (self.api.free)(self.bufs[i].0);
                }
                let mut p = std::ptr::null_mut();
                let rc = (self.api.malloc)(&mut p, bytes);
                if rc != 0 {
                    self.bufs[i] = (std::ptr::null_mut(), 0);
                    return Err(DeviceError::Call { call: format!("cudaMalloc of {bytes} bytes"), status: rc });
                }
                self.bufs[i] = (p, bytes);
            }
        }
        Ok(self.bufs[i].0)
    }
}

/// Element types cuBLAS multiplies.
pub(crate) trait CublasFloat: Copy {
    /// Runs the typed cuBLAS GEMM.
    ///
    /// # Safety
    /// The pointers must be device buffers holding the operands for the given sizes and leading dimensions.
    #[allow(clippy::too_many_arguments)]
    unsafe fn call(
        api: &Api,
        tb: c_int,
        ta: c_int,
        n: c_int,
        m: c_int,
        k: c_int,
        alpha: Self,
        b: *const Self,
        ldb: c_int,
        a: *const Self,
        lda: c_int,
        beta: Self,
        c: *mut Self,
        ldc: c_int,
    ) -> c_int;
    /// Zero and one.
    fn consts() -> (Self, Self);
}

impl CublasFloat for f32 {
    unsafe fn call(
        api: &Api,
        tb: c_int,
        ta: c_int,
        n: c_int,
        m: c_int,
        k: c_int,
        alpha: f32,
        b: *const f32,
        ldb: c_int,
        a: *const f32,
        lda: c_int,
        beta: f32,
        c: *mut f32,
        ldc: c_int,
    ) -> c_int {
        unsafe { (api.sgemm)(api.handle, tb, ta, n, m, k, &alpha, b, ldb, a, lda, &beta, c, ldc) }
    }
    fn consts() -> (f32, f32) {
        (0.0, 1.0)
    }
}

impl CublasFloat for f64 {
    unsafe fn call(
        api: &Api,
        tb: c_int,
        ta: c_int,
        n: c_int,
        m: c_int,
        k: c_int,
        alpha: f64,
        b: *const f64,
        ldb: c_int,
        a: *const f64,
        lda: c_int,
        beta: f64,
        c: *mut f64,
        ldc: c_int,
    ) -> c_int {
        unsafe { (api.dgemm)(api.handle, tb, ta, n, m, k, &alpha, b, ldb, a, lda, &beta, c, ldc) }
    }
    fn consts() -> (f64, f64) {
        (0.0, 1.0)
    }
}

/// Row-major `C = alpha op(A) op(B) (+ C)` on the GPU (copies in, cuBLAS, copies out). On an error C is
/// unchanged when accumulating (and undefined otherwise), so the caller can rerun the product on the CPU.
pub(crate) fn gemm<T: CublasFloat>(g: crate::linalg::Gemm<'_, T>, c: &mut [T]) -> Result<(), DeviceError> {
    let crate::linalg::Gemm { m, n, k, alpha, accumulate, .. } = g;
    let (a, ta, b, tb) = (g.a.data, g.a.transposed, g.b.data, g.b.transposed);
    let Some(Ok(state)) = STATE.get() else { return Err(DeviceError::NotInitialised) };
    let mut st = state.lock().map_err(|_| DeviceError::Poisoned)?;
    let (da, db, dc) = (
        st.buffer(0, std::mem::size_of_val(a))?,
        st.buffer(1, std::mem::size_of_val(b))?,
        st.buffer(2, std::mem::size_of_val(c))?,
    );
    let (zero, one) = T::consts();
    let to_int = |v: usize| c_int::try_from(v).map_err(|_| DeviceError::TooLarge(v));
    let (mi, ni, ki) = (to_int(m)?, to_int(n)?, to_int(k)?);
    // SAFETY: the buffers hold at least the copied sizes; the pointers come from cudaMalloc.
    unsafe {
        let api = &st.api;
        let check = |rc: c_int, call: &str| {
            if rc == 0 {
                Ok(())
            } else {
                Err(DeviceError::Call { call: call.to_string(), status: rc })
            }
        };
        check((api.memcpy)(da, a.as_ptr() as *const c_void, std::mem::size_of_val(a), H2D), "cudaMemcpy A")?;
        check((api.memcpy)(db, b.as_ptr() as *const c_void, std::mem::size_of_val(b), H2D), "cudaMemcpy B")?;
        if accumulate {
            check((api.memcpy)(dc, c.as_ptr() as *const c_void, std::mem::size_of_val(c), H2D), "cudaMemcpy C")?;
        }
        let (opb, ldb) = if tb { (OP_T, ki) } else { (OP_N, ni) };
        let (opa, lda) = if ta { (OP_T, mi) } else { (OP_N, ki) };
        let beta = if accumulate { one } else { zero };
        let rc =
            T::call(api, opb, opa, ni, mi, ki, alpha, db as *const T, ldb, da as *const T, lda, beta, dc as *mut T, ni);
        check(rc, "cublas gemm")?;
        if accumulate {
            // The product went in on top of C: copy it back through a staging buffer, so that a failed
            // copy leaves C as it was and the caller's CPU rerun adds into the original C exactly once.
            let mut staged: Vec<T> = c.to_vec();
            let bytes = std::mem::size_of_val(c);
            check((api.memcpy)(staged.as_mut_ptr() as *mut c_void, dc, bytes, D2H), "cudaMemcpy C back")?;
            c.copy_from_slice(&staged);
        } else {
            // C is overwritten (beta = 0): a partial copy is harmless, the CPU rerun replaces all of C.
            check((api.memcpy)(c.as_mut_ptr() as *mut c_void, dc, std::mem::size_of_val(c), D2H), "cudaMemcpy C back")?;
        }
    }
    Ok(())
}
