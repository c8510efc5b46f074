//! The dense tensor: runtime shape, row-major contiguous storage shared by cheap clones.

use crate::element::Float;
use crate::error::{Error, Result};
use crate::parallel;
use rand::Rng;
use std::sync::Arc;

/// A dense, row-major, contiguous tensor. Cloning shares the storage (an `Arc`); writing through
/// [`Tensor::data_mut`] copies it first if it is shared, so a clone never sees another's writes.
#[derive(Clone, Debug)]
pub struct Tensor<T: Float> {
    data: Arc<Vec<T>>,
    shape: Vec<usize>,
}

impl<T: Float> PartialEq for Tensor<T> {
    fn eq(&self, other: &Self) -> bool {
        self.shape == other.shape && self.data() == other.data()
    }
}

/// Number of elements of a shape (1 for a scalar `[]`).
pub(crate) fn numel(shape: &[usize]) -> usize {
    shape.iter().product()
}

impl<T: Float> Tensor<T> {
    /// A tensor over `data` with `shape`; errors when the lengths disagree.
    pub fn new(data: Vec<T>, shape: &[usize]) -> Result<Self> {
        if data.len() != numel(shape) {
            return Err(Error::new(
                "Tensor::new",
                format!("{} values do not fill shape {shape:?} ({} elements)", data.len(), numel(shape)),
            ));
        }
        Ok(Tensor { data: Arc::new(data), shape: shape.to_vec() })
    }

    /// A tensor from a vector whose length is known to match (internal use by ops).
    pub(crate) fn from_vec(data: Vec<T>, shape: &[usize]) -> Self {
        debug_assert_eq!(data.len(), numel(shape), "from_vec: length vs shape {shape:?}");
        Tensor { data: Arc::new(data), shape: shape.to_vec() }
    }

    /// A scalar (shape `[]`).
    pub fn scalar(v: T) -> Self {
        Tensor::from_vec(vec![v], &[])
    }

    /// All zeros.
    pub fn zeros(shape: &[usize]) -> Self {
        Tensor::full(shape, T::ZERO)
    }

    /// All ones.
    pub fn ones(shape: &[usize]) -> Self {
        Tensor::full(shape, T::ONE)
    }

    /// Every element equal to `v`.
    pub(crate) fn full(shape: &[usize], v: T) -> Self {
        Tensor::from_vec(vec![v; numel(shape)], shape)
    }

    /// Element `i` (row-major flat index) from `f(i)`.
    #[cfg(test)]
    pub(crate) fn from_fn(shape: &[usize], f: impl Fn(usize) -> T + Sync) -> Self {
        Tensor::from_vec(parallel::map_index(numel(shape), f), shape)
    }

    /// Uniform in `[lo, hi)` from `rng`.
    pub fn rand_uniform(shape: &[usize], lo: f64, hi: f64, rng: &mut impl Rng) -> Self {
        let data = (0..numel(shape)).map(|_| T::from_f64(rng.random_range(lo..hi))).collect();
        Tensor::from_vec(data, shape)
    }

    /// Standard normal from `rng` (Box-Muller, so the stream is the same on every platform).
    pub(crate) fn rand_normal(shape: &[usize], rng: &mut impl Rng) -> Self {
        let n = numel(shape);
        let mut data = Vec::with_capacity(n);
        while data.len() < n {
            let u1: f64 = 1.0 - rng.random::<f64>();
            let u2: f64 = rng.random::<f64>();
            let r = (-2.0 * u1.ln()).sqrt();
            data.push(T::from_f64(r * (std::f64::consts::TAU * u2).cos()));
            if data.len() < n {
                data.push(T::from_f64(r * (std::f64::consts::TAU * u2).sin()));
            }
        }
        Tensor::from_vec(data, shape)
    }

    /// The shape.
    pub fn shape(&self) -> &[usize] {
        &self.shape
    }

    /// Number of dimensions.
    pub fn rank(&self) -> usize {
        self.shape.len()
    }

    /// Number of elements.
    pub fn numel(&self) -> usize {
        self.data.len()
    }

    /// The elements, row-major.
    pub fn data(&self) -> &[T] {
        &self.data
    }

    /// Mutable elements (copies the storage first if another clone shares it).
    pub fn data_mut(&mut self) -> &mut [T] {
        Arc::make_mut(&mut self.data).as_mut_slice()
    }

    /// True when no other clone shares the storage (so [`Tensor::data_mut`] writes in place, no copy).
    pub fn is_unique(&self) -> bool {
        Arc::strong_count(&self.data) == 1 && Arc::weak_count(&self.data) == 0
    }

    /// The single value of a one-element tensor.
    pub fn item(&self) -> Result<T> {
        match self.data.len() {
            1 => Ok(self.data[0]),
            n => Err(Error::new("item", format!("tensor of shape {:?} has {n} elements, not 1", self.shape))),
        }
    }

    /// The same storage under another shape with the same number of elements.
    pub fn reshape(&self, shape: &[usize]) -> Result<Self> {
        if numel(shape) != self.numel() {
            return Err(Error::shapes("reshape", &self.shape, shape));
        }
        Ok(Tensor { data: self.data.clone(), shape: shape.to_vec() })
    }

    /// The number of rows (first dimension) and the elements per row, for row-wise ops.
    pub fn rows_cols(&self) -> (usize, usize) {
        match self.shape.first() {
            None => (1, 1),
            Some(&0) => (0, numel(&self.shape[1..])),
            Some(&r) => (r, self.numel() / r),
        }
    }

    /// Converts the elements to another float type.
    pub fn cast<U: Float>(&self) -> Tensor<U> {
        Tensor::from_vec(parallel::map_slice(self.data(), |v| U::from_f64(v.to_f64())), &self.shape)
    }

    /// Elementwise map into a new tensor of the same shape.
    pub fn map(&self, f: impl Fn(T) -> T + Sync) -> Self {
        Tensor::from_vec(parallel::map_slice(self.data(), f), &self.shape)
    }

    /// Elementwise combination with a tensor of the same shape (no broadcasting).
    pub fn zip_map(&self, other: &Self, f: impl Fn(T, T) -> T + Sync) -> Self {
        assert_eq!(self.shape, other.shape, "zip_map: shapes differ");
        Tensor::from_vec(parallel::zip_slices(self.data(), other.data(), f), &self.shape)
    }

    /// `self += other` in place (same shape), copying the storage only if it is shared.
    pub(crate) fn add_assign(&mut self, other: &Self) {
        assert_eq!(self.shape, other.shape, "add_assign: shapes differ");
        parallel::zip_in_place(self.data_mut(), other.data(), |a, b| a + b);
    }

    /// True when every element is finite.
    pub fn all_finite(&self) -> bool {
        self.data.iter().all(|v| v.is_finite())
    }

    /// Largest absolute value (0 for an empty tensor).
    pub fn max_abs(&self) -> T {
        self.data.iter().fold(T::ZERO, |m, v| m.max(v.abs()))
    }
}
