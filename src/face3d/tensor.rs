//! A dense third-order tensor with mode-n unfolding and mode-n products (Kolda & Bader
//! conventions, modes numbered 0, 1, 2 here; the thesis's modes 2 and 3 are our 1 and 2).

use crate::{Error, Result};
use faer::linalg::matmul::matmul;
use faer::{Accum, Mat, MatMut, MatRef, Par};
use nalgebra::DMatrix;

/// Dimensions `[n0, n1, n2]`; element `(i0, i1, i2)` lives at `i0 + n0 * (i1 + n1 * i2)`, so a
/// mode-0 fibre (one face mesh of the data tensor) is contiguous.
#[derive(Clone, Debug, PartialEq)]
pub struct Tensor3 {
    dims: [usize; 3],
    data: Vec<f32>,
}

impl Tensor3 {
    pub fn zeros(dims: [usize; 3]) -> Self {
        Tensor3 {
            dims,
            data: vec![0.0; dims[0] * dims[1] * dims[2]],
        }
    }

    /// Wraps `data` laid out as described on the type; fails when the length disagrees.
    pub fn from_vec(dims: [usize; 3], data: Vec<f32>) -> Result<Self> {
        let expected = dims[0] * dims[1] * dims[2];
        if data.len() != expected {
            return Err(Error::Dimension {
                context: format!("Tensor3 of dims {dims:?}"),
                expected,
                got: data.len(),
            });
        }
        Ok(Tensor3 { dims, data })
    }

    pub fn dims(&self) -> [usize; 3] {
        self.dims
    }

    pub fn data(&self) -> &[f32] {
        &self.data
    }

    pub fn data_mut(&mut self) -> &mut [f32] {
        &mut self.data
    }

    pub fn into_vec(self) -> Vec<f32> {
        self.data
    }

    fn offset(&self, i0: usize, i1: usize, i2: usize) -> usize {
        debug_assert!(i0 < self.dims[0] && i1 < self.dims[1] && i2 < self.dims[2]);
        i0 + self.dims[0] * (i1 + self.dims[1] * i2)
    }

    pub fn get(&self, i0: usize, i1: usize, i2: usize) -> f32 {
        self.data[self.offset(i0, i1, i2)]
    }

    pub fn set(&mut self, i0: usize, i1: usize, i2: usize, value: f32) {
        let k = self.offset(i0, i1, i2);
        self.data[k] = value;
    }

    /// The contiguous mode-0 fibre `T[:, i1, i2]`.
    pub fn fibre(&self, i1: usize, i2: usize) -> &[f32] {
        let n0 = self.dims[0];
        let start = n0 * (i1 + self.dims[1] * i2);
        &self.data[start..start + n0]
    }

    pub fn fibre_mut(&mut self, i1: usize, i2: usize) -> &mut [f32] {
        let n0 = self.dims[0];
        let start = n0 * (i1 + self.dims[1] * i2);
        &mut self.data[start..start + n0]
    }

    /// Frobenius norm, accumulated in f64.
    pub fn norm(&self) -> f64 {
        self.data
            .iter()
            .map(|&v| (v as f64) * (v as f64))
            .sum::<f64>()
            .sqrt()
    }

    /// Mode-n unfolding `X_(n)` (`n_mode` rows), with the remaining indices ordered as in
    /// Kolda & Bader: the lower remaining mode varies fastest along the columns.
    pub fn unfold(&self, mode: usize) -> DMatrix<f32> {
        let [n0, n1, n2] = self.dims;
        match mode {
            0 => DMatrix::from_fn(n0, n1 * n2, |i0, c| self.get(i0, c % n1, c / n1)),
            1 => DMatrix::from_fn(n1, n0 * n2, |i1, c| self.get(c % n0, i1, c / n0)),
            _ => DMatrix::from_fn(n2, n0 * n1, |i2, c| self.get(c % n0, c / n0, i2)),
        }
    }

    /// The mode-n product `X ×_n M` with `M` of shape `J × n_mode`: the result has `J` in place
    /// of `n_mode`. Panics when `M`'s column count differs from the mode's size (a programming
    /// error, not an input error).
    pub fn mode_product(&self, mode: usize, m: &DMatrix<f32>) -> Tensor3 {
        assert!(mode < 3, "Tensor3 has modes 0, 1, 2");
        assert_eq!(
            m.ncols(),
            self.dims[mode],
            "mode-{mode} product: matrix columns must equal the mode size"
        );
        let [n0, n1, n2] = self.dims;
        let j = m.nrows();
        let mut dims = self.dims;
        dims[mode] = j;
        let mut out = Tensor3::zeros(dims);
        // nalgebra stores column-major, like faer, so the matrix can be viewed without copying.
        let mref = MatRef::from_column_major_slice(m.as_slice(), j, m.ncols());
        // Sequential: callers parallelise over meshes / identities, and nested pools oversubscribe.
        let par = Par::Seq;
        match mode {
            0 => {
                let x = MatRef::from_column_major_slice(&self.data, n0, n1 * n2);
                let y = MatMut::from_column_major_slice_mut(&mut out.data, j, n1 * n2);
                matmul(y, Accum::Replace, mref, x, 1.0f32, par);
            }
            1 => {
                for i2 in 0..n2 {
                    let x =
                        MatRef::from_column_major_slice(&self.data[i2 * n0 * n1..(i2 + 1) * n0 * n1], n0, n1);
                    let y = MatMut::from_column_major_slice_mut(
                        &mut out.data[i2 * n0 * j..(i2 + 1) * n0 * j],
                        n0,
                        j,
                    );
                    matmul(y, Accum::Replace, x, mref.transpose(), 1.0f32, par);
                }
            }
            _ => {
                let x = MatRef::from_column_major_slice(&self.data, n0 * n1, n2);
                let y = MatMut::from_column_major_slice_mut(&mut out.data, n0 * n1, j);
                matmul(y, Accum::Replace, x, mref.transpose(), 1.0f32, par);
            }
        }
        out
    }

    /// The Gram matrix `X_(n) X_(n)^T` of a mode's unfolding, without materialising the
    /// unfolding. Products run in f32 (the tensor's precision) and are returned as f64 for the
    /// eigensolver.
    pub fn gram(&self, mode: usize) -> Mat<f64> {
        let [n0, n1, n2] = self.dims;
        let n = self.dims[mode];
        let mut g = Mat::<f32>::zeros(n, n);
        let par = Par::Seq;
        match mode {
            0 => {
                let x = MatRef::from_column_major_slice(&self.data, n0, n1 * n2);
                matmul(g.as_mut(), Accum::Replace, x, x.transpose(), 1.0f32, par);
            }
            1 => {
                for i2 in 0..n2 {
                    let x =
                        MatRef::from_column_major_slice(&self.data[i2 * n0 * n1..(i2 + 1) * n0 * n1], n0, n1);
                    matmul(g.as_mut(), Accum::Add, x.transpose(), x, 1.0f32, par);
                }
            }
            _ => {
                let x = MatRef::from_column_major_slice(&self.data, n0 * n1, n2);
                matmul(g.as_mut(), Accum::Replace, x.transpose(), x, 1.0f32, par);
            }
        }
        Mat::from_fn(n, n, |i, j| g[(i, j)] as f64)
    }
}
