//! Principal component analysis of row-major sample matrices.
//!
//! The eigenproblem is solved on the smaller side: the `d x d` covariance when samples outnumber
//! dimensions, else the `s x s` Gram matrix (whose eigenvectors map to the same components).

use crate::{Error, Result};
use faer::linalg::matmul::matmul;
use faer::{Accum, Mat, Par, Side};

/// Rows (covariance side) or columns (Gram side) of the centred data converted to f64 at a time.
const PCA_BLOCK: usize = 256;

/// A fitted PCA: mean, unit components (largest variance first) and their variances.
#[derive(Clone, Debug)]
pub struct Pca {
    pub dim: usize,
    pub mean: Vec<f64>,
    /// Row-major `k x dim`.
    pub components: Vec<f64>,
    pub variances: Vec<f64>,
}

impl Pca {
    /// Fits `k` components to `rows` samples of dimension `dim` stored row-major in `data`.
    pub fn fit(data: &[f32], rows: usize, dim: usize, k: usize) -> Result<Pca> {
        Self::fit_on_side(data, rows, dim, k, rows < dim)
    }

    fn fit_on_side(data: &[f32], rows: usize, dim: usize, k: usize, gram: bool) -> Result<Pca> {
        if rows < 2 {
            return Err(Error::numerical(
                "PCA",
                format!("needs at least 2 samples, got {rows}"),
            ));
        }
        if data.len() != rows * dim {
            return Err(Error::Dimension {
                context: "PCA data".into(),
                expected: rows * dim,
                got: data.len(),
            });
        }
        let k = k.min(dim).min(rows - 1).max(1);
        let mean = column_means(data, rows, dim);
        // The centred data is never held in f64 at once (it was the training's peak memory):
        // the products are summed over blocks of it, converted as they are needed.
        let rows_block = |r0: usize, r1: usize| {
            Mat::from_fn(r1 - r0, dim, |i, j| data[(r0 + i) * dim + j] as f64 - mean[j])
        };
        let cols_block = |c0: usize, c1: usize| {
            Mat::from_fn(rows, c1 - c0, |i, j| data[i * dim + c0 + j] as f64 - mean[c0 + j])
        };
        let scale = 1.0 / (rows as f64 - 1.0);
        let mut components = vec![0.0f64; k * dim];
        let mut variances = vec![0.0f64; k];
        if !gram {
            let mut cov = Mat::<f64>::zeros(dim, dim);
            for r0 in (0..rows).step_by(PCA_BLOCK) {
                let b = rows_block(r0, (r0 + PCA_BLOCK).min(rows));
                matmul(
                    cov.as_mut(),
                    Accum::Add,
                    b.transpose(),
                    b.as_ref(),
                    scale,
                    Par::Seq,
                );
            }
            let eig = eigen_f32(cov, "PCA covariance eigen")?;
            let (u, s) = (eig.U(), eig.S().column_vector());
            for c in 0..k {
                // Eigenvalues come in nondecreasing order.
                let col = dim - 1 - c;
                variances[c] = (s[col] as f64).max(0.0);
                for j in 0..dim {
                    components[c * dim + j] = u[(j, col)] as f64;
                }
            }
        } else {
            let mut g = Mat::<f64>::zeros(rows, rows);
            for c0 in (0..dim).step_by(PCA_BLOCK) {
                let b = cols_block(c0, (c0 + PCA_BLOCK).min(dim));
                matmul(g.as_mut(), Accum::Add, b.as_ref(), b.transpose(), scale, Par::Seq);
            }
            let eig = eigen_f32(g, "PCA Gram eigen")?;
            let (u, s) = (eig.U(), eig.S().column_vector());
            // The top k eigenvectors, largest first; component c = X^T u_c / ||X^T u_c||.
            let top = Mat::from_fn(rows, k, |i, c| u[(i, rows - 1 - c)] as f64);
            for c in 0..k {
                variances[c] = (s[rows - 1 - c] as f64).max(0.0);
            }
            for c0 in (0..dim).step_by(PCA_BLOCK) {
                let c1 = (c0 + PCA_BLOCK).min(dim);
                let b = cols_block(c0, c1);
                let mut v = Mat::<f64>::zeros(k, c1 - c0);
                matmul(
                    v.as_mut(),
                    Accum::Replace,
                    top.transpose(),
                    b.as_ref(),
                    1.0,
                    Par::Seq,
                );
                for c in 0..k {
                    for j in 0..c1 - c0 {
                        components[c * dim + c0 + j] = v[(c, j)];
                    }
                }
            }
            for c in 0..k {
                let v = &mut components[c * dim..(c + 1) * dim];
                let norm = v.iter().map(|x| x * x).sum::<f64>().sqrt().max(1e-300);
                v.iter_mut().for_each(|x| *x /= norm);
            }
        }
        for c in 0..k {
            fix_sign(&mut components[c * dim..(c + 1) * dim]);
        }
        Ok(Pca {
            dim,
            mean,
            components,
            variances,
        })
    }

    pub fn k(&self) -> usize {
        self.variances.len()
    }

    pub fn component(&self, c: usize) -> &[f64] {
        &self.components[c * self.dim..(c + 1) * self.dim]
    }

    /// Scores of one sample.
    pub fn project(&self, x: &[f32]) -> Vec<f64> {
        (0..self.k())
            .map(|c| {
                self.component(c)
                    .iter()
                    .zip(x.iter().zip(&self.mean))
                    .map(|(p, (v, m))| p * (*v as f64 - m))
                    .sum()
            })
            .collect()
    }
}

/// The eigendecomposition of a symmetric matrix summed in f64, solved in f32: the solver's
/// workspace is three times the matrix, so in f64 the Gram matrix of a stage's 1,500 PCA samples
/// and its solve were 96 MB, training's peak memory. The components only need the top of the
/// spectrum, where f32's relative error (6e-8 of the largest eigenvalue) is far below the gaps
/// that decide which directions are kept, and they are stored in f32 (or f16) anyway.
fn eigen_f32(m: Mat<f64>, context: &str) -> Result<faer::linalg::solvers::SelfAdjointEigen<f32>> {
    let m32 = Mat::<f32>::from_fn(m.nrows(), m.ncols(), |i, j| m[(i, j)] as f32);
    drop(m);
    m32.self_adjoint_eigen(Side::Lower)
        .map_err(|e| Error::numerical(context, format!("{e:?}")))
}

/// The mean of each column of `rows x dim` row-major samples, summed in f64.
pub(crate) fn column_means(data: &[f32], rows: usize, dim: usize) -> Vec<f64> {
    let mut mean = vec![0.0f64; dim];
    for r in data.chunks_exact(dim) {
        for (m, v) in mean.iter_mut().zip(r) {
            *m += *v as f64;
        }
    }
    mean.iter_mut().for_each(|m| *m /= rows as f64);
    mean
}

/// Deterministic sign: the entry of largest magnitude is positive.
pub fn fix_sign(v: &mut [f64]) {
    let big = v
        .iter()
        .copied()
        .fold(0.0f64, |b, x| if x.abs() > b.abs() { x } else { b });
    if big < 0.0 {
        v.iter_mut().for_each(|x| *x = -*x);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    fn elongated(rows: usize, dim: usize, seed: u64) -> Vec<f32> {
        // Variance 9 along (1, 1, 0, ...)/sqrt 2, 1 along e_2, 0.01 elsewhere.
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let mut d = vec![0.0f32; rows * dim];
        for i in 0..rows {
            let a: f32 = rng.gen_range(-1.0..1.0) * 3.0 * 3f32.sqrt();
            let b: f32 = rng.gen_range(-1.0..1.0) * 3f32.sqrt();
            for j in 0..dim {
                d[i * dim + j] = 0.1 * rng.gen_range(-1.0f32..1.0) + 5.0;
            }
            d[i * dim] += a / 2f32.sqrt();
            d[i * dim + 1] += a / 2f32.sqrt();
            d[i * dim + 2] += b;
        }
        d
    }

    #[test]
    fn components_are_orthonormal_and_find_the_planted_axis() {
        for (rows, dim) in [(500, 6), (5, 40)] {
            let d = elongated(rows, dim, 3);
            let p = Pca::fit(&d, rows, dim, 2).unwrap();
            for a in 0..p.k() {
                for b in 0..p.k() {
                    let ip: f64 = p
                        .component(a)
                        .iter()
                        .zip(p.component(b))
                        .map(|(x, y)| x * y)
                        .sum();
                    let want = if a == b { 1.0 } else { 0.0 };
                    // f32 eigenvectors (`eigen_f32`): orthonormal to f32's precision.
                    assert!((ip - want).abs() < 1e-6, "{rows}x{dim}: <{a},{b}> = {ip}");
                }
            }
            assert!(p.variances[0] >= p.variances[1]);
            let c0 = p.component(0);
            if rows > dim {
                assert!((c0[0] - c0[1]).abs() < 0.05 && c0[0] > 0.65, "{c0:?}");
                assert!((p.variances[0] - 9.0).abs() < 1.5, "{}", p.variances[0]);
            }
        }
    }

    #[test]
    fn gram_and_covariance_sides_agree() {
        let d = elongated(30, 10, 5);
        let cov = Pca::fit_on_side(&d, 30, 10, 3, false).unwrap();
        let gram = Pca::fit_on_side(&d, 30, 10, 3, true).unwrap();
        // Both sides solve their eigenproblem in f32 (`eigen_f32`): an eigenvector is fixed to
        // f32's precision times the largest eigenvalue over its gap to the next, 9 / 8 and 1 / 1
        // for the planted axes, 9 / 0.007 for the third (variance 0.01 over noise of 0.003).
        for (c, tol) in [2e-6, 2e-6, 2e-4].into_iter().enumerate() {
            for (a, b) in cov.component(c).iter().zip(gram.component(c)) {
                assert!((a - b).abs() < tol, "component {c}: {a} vs {b}");
            }
        }
        // The variance of the scores equals the eigenvalue.
        for c in 0..3 {
            let scores: Vec<f64> = d.chunks_exact(10).map(|r| cov.project(r)[c]).collect();
            let mean = scores.iter().sum::<f64>() / 30.0;
            let var = scores.iter().map(|s| (s - mean).powi(2)).sum::<f64>() / 29.0;
            assert!(
                (var - cov.variances[c]).abs() < 1e-6 * (1.0 + var),
                "{var} vs {}",
                cov.variances[c]
            );
            assert!((gram.variances[c] - cov.variances[c]).abs() < 1e-6 * (1.0 + var));
        }
    }
}
