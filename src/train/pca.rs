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
            let eig = cov
                .self_adjoint_eigen(Side::Lower)
                .map_err(|e| Error::numerical("PCA covariance eigen", format!("{e:?}")))?;
            let (u, s) = (eig.U(), eig.S().column_vector());
            for c in 0..k {
                // Eigenvalues come in nondecreasing order.
                let col = dim - 1 - c;
                variances[c] = s[col].max(0.0);
                for j in 0..dim {
                    components[c * dim + j] = u[(j, col)];
                }
            }
        } else {
            let mut g = Mat::<f64>::zeros(rows, rows);
            for c0 in (0..dim).step_by(PCA_BLOCK) {
                let b = cols_block(c0, (c0 + PCA_BLOCK).min(dim));
                matmul(g.as_mut(), Accum::Add, b.as_ref(), b.transpose(), scale, Par::Seq);
            }
            let eig = g
                .self_adjoint_eigen(Side::Lower)
                .map_err(|e| Error::numerical("PCA Gram eigen", format!("{e:?}")))?;
            let (u, s) = (eig.U(), eig.S().column_vector());
            // The top k eigenvectors, largest first; component c = X^T u_c / ||X^T u_c||.
            let top = Mat::from_fn(rows, k, |i, c| u[(i, rows - 1 - c)]);
            for c in 0..k {
                variances[c] = s[rows - 1 - c].max(0.0);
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
                    assert!((ip - want).abs() < 1e-9, "{rows}x{dim}: <{a},{b}> = {ip}");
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
        for (a, b) in cov.components.iter().zip(&gram.components) {
            assert!((a - b).abs() < 1e-8, "{a} vs {b}");
        }
        // The variance of the scores equals the eigenvalue.
        for c in 0..3 {
            let scores: Vec<f64> = d.chunks_exact(10).map(|r| cov.project(r)[c]).collect();
            let mean = scores.iter().sum::<f64>() / 30.0;
            let var = scores.iter().map(|s| (s - mean).powi(2)).sum::<f64>() / 29.0;
            assert!((var - cov.variances[c]).abs() < 1e-8 * (1.0 + var));
            assert!((gram.variances[c] - cov.variances[c]).abs() < 1e-8 * (1.0 + var));
        }
    }
}
