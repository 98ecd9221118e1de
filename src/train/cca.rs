//! Regularised canonical correlation analysis, the solver of the sign-correlation problem
//! (thesis Eq. 3.13-3.14).
//!
//! With covariances `Cxx + rx I`, `Cyy + ry I` and cross-covariance `Cxy`, the canonical pairs
//! are `p_j = Cxx^-1/2 a_j`, `q_j = Cyy^-1/2 b_j`, where `a_j, b_j` are the singular vector pairs
//! of the whitened cross-covariance `M = Cxx^-1/2 Cxy Cyy^-1/2` and the singular values are the
//! canonical correlations.

use crate::train::pca::{column_means, fix_sign};
use crate::{Error, Result};
use faer::linalg::matmul::matmul;
use faer::{Accum, Mat, Par, Side};

#[derive(Clone, Debug, PartialEq)]
pub struct CcaParams {
    /// Canonical pairs kept (`r`).
    pub components: usize,
    /// Ridge added to each covariance, relative to its mean variance: samples can be fewer than
    /// dimensions and features are strongly collinear.
    pub regularisation: f64,
}

impl Default for CcaParams {
    fn default() -> Self {
        CcaParams {
            components: 1,
            regularisation: 1e-3,
        }
    }
}

impl CcaParams {
    pub fn check(&self) -> Result<CcaParams> {
        if self.components == 0 || self.components > 8 {
            return Err(Error::invalid("components", self.components, "must be in 1..=8"));
        }
        if !(self.regularisation.is_finite() && self.regularisation >= 0.0) {
            return Err(Error::invalid(
                "cca_regularisation",
                self.regularisation,
                "must be >= 0",
            ));
        }
        Ok(self.clone())
    }
}

/// Fitted canonical directions; `x` and `y` are centred with the stored means before projection.
#[derive(Clone, Debug)]
pub struct Cca {
    pub dim_x: usize,
    pub dim_y: usize,
    pub mean_x: Vec<f64>,
    pub mean_y: Vec<f64>,
    /// Row-major `r x dim_x`: `u = P (x - mean_x)`.
    pub p: Vec<f64>,
    /// Row-major `r x dim_y`: `v = Q (y - mean_y)`.
    pub q: Vec<f64>,
    pub correlations: Vec<f64>,
}

/// Rows of the paired samples converted to f64 at a time.
const CCA_BLOCK: usize = 256;

/// The covariances `Cxx`, `Cyy`, `Cxy` (divided by `rows - 1`) summed over blocks of centred
/// rows: sums over samples, so the samples are never held in f64 (at 300W-LP scale the
/// centred copies alone were 3 GB).
fn covariances(
    x: &[f32],
    y: &[f32],
    rows: usize,
    (dim_x, dim_y): (usize, usize),
    (mean_x, mean_y): (&[f64], &[f64]),
) -> (Mat<f64>, Mat<f64>, Mat<f64>) {
    let scale = 1.0 / (rows as f64 - 1.0);
    let mut cxx = Mat::<f64>::zeros(dim_x, dim_x);
    let mut cyy = Mat::<f64>::zeros(dim_y, dim_y);
    let mut cxy = Mat::<f64>::zeros(dim_x, dim_y);
    for r0 in (0..rows).step_by(CCA_BLOCK) {
        let n = CCA_BLOCK.min(rows - r0);
        let xb = Mat::from_fn(n, dim_x, |i, j| x[(r0 + i) * dim_x + j] as f64 - mean_x[j]);
        let yb = Mat::from_fn(n, dim_y, |i, j| y[(r0 + i) * dim_y + j] as f64 - mean_y[j]);
        matmul(
            cxx.as_mut(),
            Accum::Add,
            xb.transpose(),
            xb.as_ref(),
            scale,
            Par::Seq,
        );
        matmul(
            cyy.as_mut(),
            Accum::Add,
            yb.transpose(),
            yb.as_ref(),
            scale,
            Par::Seq,
        );
        matmul(
            cxy.as_mut(),
            Accum::Add,
            xb.transpose(),
            yb.as_ref(),
            scale,
            Par::Seq,
        );
    }
    (cxx, cyy, cxy)
}

/// `(C + ridge I)^-1/2` and `(C + ridge I)^-1` of a covariance, by eigendecomposition.
fn inverse_roots(c: &Mat<f64>, rel_ridge: f64, what: &str) -> Result<(Mat<f64>, Mat<f64>)> {
    let d = c.nrows();
    let mean_var = (0..d).map(|i| c[(i, i)]).sum::<f64>() / d.max(1) as f64;
    let ridge = rel_ridge * mean_var.max(1e-12) + 1e-12;
    let eig = c
        .self_adjoint_eigen(Side::Lower)
        .map_err(|e| Error::numerical(format!("CCA {what} covariance"), format!("{e:?}")))?;
    let (u, s) = (eig.U(), eig.S().column_vector());
    let lam: Vec<f64> = (0..d).map(|i| s[i].max(0.0) + ridge).collect();
    let half = Mat::from_fn(d, d, |i, j| {
        (0..d).map(|k| u[(i, k)] * u[(j, k)] / lam[k].sqrt()).sum()
    });
    let full = Mat::from_fn(d, d, |i, j| (0..d).map(|k| u[(i, k)] * u[(j, k)] / lam[k]).sum());
    Ok((half, full))
}

impl Cca {
    /// Fits canonical pairs to paired samples `x` (rows x dim_x) and `y` (rows x dim_y).
    pub fn fit(
        x: &[f32],
        y: &[f32],
        rows: usize,
        dim_x: usize,
        dim_y: usize,
        params: &CcaParams,
    ) -> Result<Cca> {
        if rows < 3 {
            return Err(Error::numerical(
                "CCA",
                format!("needs at least 3 samples, got {rows}"),
            ));
        }
        if x.len() != rows * dim_x || y.len() != rows * dim_y {
            return Err(Error::Dimension {
                context: "CCA samples".into(),
                expected: rows * dim_x,
                got: x.len(),
            });
        }
        let r = params.components.min(dim_x).min(dim_y);
        let mean_x = column_means(x, rows, dim_x);
        let mean_y = column_means(y, rows, dim_y);
        let (cxx, cyy, cxy) = covariances(x, y, rows, (dim_x, dim_y), (&mean_x, &mean_y));
        let (wx, _) = inverse_roots(&cxx, params.regularisation, "x")?;
        let (wy, _) = inverse_roots(&cyy, params.regularisation, "y")?;
        let m = &wx * cxy * &wy;
        let svd = m
            .thin_svd()
            .map_err(|e| Error::numerical("CCA whitened cross-covariance SVD", format!("{e:?}")))?;
        let (u, v, s) = (svd.U(), svd.V(), svd.S().column_vector());
        let mut p = vec![0.0f64; r * dim_x];
        let mut q = vec![0.0f64; r * dim_y];
        let mut correlations = vec![0.0f64; r];
        for j in 0..r {
            correlations[j] = s[j];
            let pj = &wx * u.col(j);
            let qj = &wy * v.col(j);
            let mut qv: Vec<f64> = (0..dim_y).map(|i| qj[i]).collect();
            let mut pv: Vec<f64> = (0..dim_x).map(|i| pj[i]).collect();
            // One sign for the pair: fixed on the shape side, so domain labels are reproducible.
            let before = qv.clone();
            fix_sign(&mut qv);
            if qv != before {
                pv.iter_mut().for_each(|a| *a = -*a);
            }
            p[j * dim_x..(j + 1) * dim_x].copy_from_slice(&pv);
            q[j * dim_y..(j + 1) * dim_y].copy_from_slice(&qv);
        }
        Ok(Cca {
            dim_x,
            dim_y,
            mean_x,
            mean_y,
            p,
            q,
            correlations,
        })
    }

    pub fn r(&self) -> usize {
        self.correlations.len()
    }

    /// `u = P (x - mean_x)`.
    pub fn project_x(&self, x: &[f32]) -> Vec<f64> {
        (0..self.r())
            .map(|j| {
                self.p[j * self.dim_x..(j + 1) * self.dim_x]
                    .iter()
                    .zip(x.iter().zip(&self.mean_x))
                    .map(|(a, (v, m))| a * (*v as f64 - m))
                    .sum()
            })
            .collect()
    }

    /// `v = Q (y - mean_y)`.
    pub fn project_y(&self, y: &[f32]) -> Vec<f64> {
        (0..self.r())
            .map(|j| {
                self.q[j * self.dim_y..(j + 1) * self.dim_y]
                    .iter()
                    .zip(y.iter().zip(&self.mean_y))
                    .map(|(a, (v, m))| a * (*v as f64 - m))
                    .sum()
            })
            .collect()
    }
}

/// Centres and scales each column to unit standard deviation in place; returns (mean, 1/std).
/// Constant columns get `1/std = 0`, so they drop out instead of exploding.
pub fn standardise(data: &mut [f32], rows: usize, dim: usize) -> (Vec<f32>, Vec<f32>) {
    let mut mean = vec![0.0f64; dim];
    let mut sq = vec![0.0f64; dim];
    for r in data.chunks_exact(dim) {
        for j in 0..dim {
            mean[j] += r[j] as f64;
            sq[j] += (r[j] as f64).powi(2);
        }
    }
    let n = rows.max(1) as f64;
    let mut inv = vec![0.0f32; dim];
    for j in 0..dim {
        mean[j] /= n;
        let var = (sq[j] / n - mean[j] * mean[j]).max(0.0);
        inv[j] = if var > 1e-20 {
            (1.0 / var.sqrt()) as f32
        } else {
            0.0
        };
    }
    let mean: Vec<f32> = mean.iter().map(|&m| m as f32).collect();
    for r in data.chunks_exact_mut(dim) {
        for j in 0..dim {
            r[j] = (r[j] - mean[j]) * inv[j];
        }
    }
    (mean, inv)
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;
    use rand_distr::{Distribution, Normal};

    /// A latent `t` drives x along `a` and y along `b`; everything else is independent noise.
    fn planted(rows: usize, seed: u64) -> (Vec<f32>, Vec<f32>, Vec<f64>) {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let g = Normal::new(0.0, 1.0).unwrap();
        let (dx, dy) = (6, 4);
        let a = [0.0, 2.0, 0.0, -1.0, 0.0, 0.5];
        let b = [1.0, 0.0, -1.0, 0.0];
        let mut x = vec![0.0f32; rows * dx];
        let mut y = vec![0.0f32; rows * dy];
        let mut t = vec![0.0f64; rows];
        for i in 0..rows {
            t[i] = g.sample(&mut rng);
            for j in 0..dx {
                x[i * dx + j] = (a[j] * t[i] + 0.3 * g.sample(&mut rng) + 1.0) as f32;
            }
            for j in 0..dy {
                y[i * dy + j] = (b[j] * t[i] + 0.3 * g.sample(&mut rng)) as f32;
            }
        }
        (x, y, t)
    }

    fn corr(a: &[f64], b: &[f64]) -> f64 {
        let n = a.len() as f64;
        let (ma, mb) = (a.iter().sum::<f64>() / n, b.iter().sum::<f64>() / n);
        let cov: f64 = a.iter().zip(b).map(|(x, y)| (x - ma) * (y - mb)).sum();
        let va: f64 = a.iter().map(|x| (x - ma).powi(2)).sum();
        let vb: f64 = b.iter().map(|y| (y - mb).powi(2)).sum();
        cov / (va * vb).sqrt()
    }

    #[test]
    fn recovers_the_planted_direction_and_its_signs_agree() {
        let (x, y, t) = planted(2000, 11);
        let params = CcaParams {
            components: 2,
            regularisation: 1e-6,
        };
        let cca = Cca::fit(&x, &y, 2000, 6, 4, &params).unwrap();
        assert!(cca.correlations[0] > 0.9, "{:?}", cca.correlations);
        assert!(cca.correlations[1] < 0.2, "{:?}", cca.correlations);
        let u: Vec<f64> = x.chunks_exact(6).map(|r| cca.project_x(r)[0]).collect();
        let v: Vec<f64> = y.chunks_exact(4).map(|r| cca.project_y(r)[0]).collect();
        assert!(corr(&u, &t).abs() > 0.9);
        // Eq. 3.12: the correlation approximates the share of sign agreements.
        let agree = u.iter().zip(&v).filter(|(a, b)| a.signum() == b.signum()).count() as f64 / 2000.0;
        assert!(agree > 0.85, "{agree}");
        // The sign rule: the largest shape-side loading is positive.
        let q0 = &cca.q[..4];
        let big = q0
            .iter()
            .copied()
            .fold(0.0f64, |b, x| if x.abs() > b.abs() { x } else { b });
        assert!(big > 0.0);
        // Unit variance of the canonical variates (the constraint of Eq. 3.14).
        let var_u = u.iter().map(|a| a * a).sum::<f64>() / 1999.0;
        assert!((var_u - 1.0).abs() < 1e-3, "{var_u}");
    }

    /// The centred samples and their covariance as whole matrices: the reference the blocked
    /// sums of `covariances` are checked against (300 rows cross a block boundary).
    fn centred(data: &[f32], rows: usize, dim: usize) -> (Mat<f64>, Vec<f64>) {
        let mean = column_means(data, rows, dim);
        (
            Mat::from_fn(rows, dim, |i, j| data[i * dim + j] as f64 - mean[j]),
            mean,
        )
    }

    fn covariance(a: &Mat<f64>, b: &Mat<f64>) -> Mat<f64> {
        a.transpose() * b * faer::Scale(1.0 / (a.nrows() as f64 - 1.0))
    }

    #[test]
    fn blocked_covariances_equal_the_whole_products() {
        let (x, y, _) = planted(300, 12);
        let (xc, mx) = centred(&x, 300, 6);
        let (yc, my) = centred(&y, 300, 4);
        let (cxx, cyy, cxy) = covariances(&x, &y, 300, (6, 4), (&mx, &my));
        for (got, want) in [
            (cxx, covariance(&xc, &xc)),
            (cyy, covariance(&yc, &yc)),
            (cxy, covariance(&xc, &yc)),
        ] {
            for i in 0..want.nrows() {
                for j in 0..want.ncols() {
                    assert!((got[(i, j)] - want[(i, j)]).abs() < 1e-12 * (1.0 + want[(i, j)].abs()));
                }
            }
        }
    }

    #[test]
    fn matches_the_generalised_eigenproblem() {
        // Cxx^-1 Cxy Cyy^-1 Cyx p = rho^2 p for every canonical direction p.
        let (x, y, _) = planted(300, 12);
        let params = CcaParams {
            components: 3,
            regularisation: 1e-3,
        };
        let cca = Cca::fit(&x, &y, 300, 6, 4, &params).unwrap();
        let (xc, _) = centred(&x, 300, 6);
        let (yc, _) = centred(&y, 300, 4);
        let (_, ixx) = inverse_roots(&covariance(&xc, &xc), 1e-3, "x").unwrap();
        let (_, iyy) = inverse_roots(&covariance(&yc, &yc), 1e-3, "y").unwrap();
        let cxy = covariance(&xc, &yc);
        let a = &ixx * &cxy * &iyy * cxy.transpose();
        for j in 0..3 {
            let p = Mat::from_fn(6, 1, |i, _| cca.p[j * 6 + i]);
            let ap = &a * &p;
            let rho2 = cca.correlations[j].powi(2);
            for i in 0..6 {
                assert!((ap[(i, 0)] - rho2 * p[(i, 0)]).abs() < 1e-8, "pair {j}, row {i}");
            }
        }
        let mut eig: Vec<f64> = a.eigenvalues().unwrap().iter().map(|c| c.re).collect();
        eig.sort_by(|p, q| q.total_cmp(p));
        assert!((eig[0] - cca.correlations[0].powi(2)).abs() < 1e-9);
    }

    #[test]
    fn standardise_gives_zero_mean_unit_std_and_drops_constants() {
        let mut d = vec![1.0, 5.0, 3.0, 5.0, 5.0, 5.0];
        let (m, inv) = standardise(&mut d, 3, 2);
        assert_eq!(m, vec![3.0, 5.0]);
        assert_eq!(inv[1], 0.0);
        let col0 = [d[0], d[2], d[4]];
        let var = col0.iter().map(|v| v * v).sum::<f32>() / 3.0;
        assert!((var - 1.0).abs() < 1e-5);
    }
}
