//! Ridge regression from streamed normal equations.
//!
//! Samples are added in blocks; only `X^T X`, `X^T Y`, the column sums and `tr(Y^T Y)` are kept
//! (f64), so memory is independent of the sample count. The penalty is relative to the mean
//! feature variance, `lambda * mean(diag(Cov x)) * n`, so one value suits features of any scale.

use crate::model::linear::LinearMap;
use crate::{Error, Result};
use faer::linalg::matmul::matmul;
use faer::{Accum, Mat, Par, Side};

/// The ridge penalty: a fixed relative value or chosen on a held-out part of the samples.
#[derive(Clone, Debug, PartialEq)]
pub enum Lambda {
    Fixed(f64),
    Auto,
}

#[derive(Clone, Debug, PartialEq)]
pub struct RidgeParams {
    pub lambda: Lambda,
    /// Relative penalties tried when `lambda` is `Auto`.
    pub grid: Vec<f64>,
}

impl Default for RidgeParams {
    fn default() -> Self {
        RidgeParams {
            lambda: Lambda::Auto,
            grid: vec![1e-4, 1e-3, 3e-3, 1e-2, 3e-2, 0.1, 0.3, 1.0],
        }
    }
}

impl RidgeParams {
    pub fn new() -> Self {
        Self::default()
    }

    /// A fixed relative penalty.
    pub fn lambda(mut self, lambda: f64) -> Self {
        self.lambda = Lambda::Fixed(lambda);
        self
    }

    pub fn check(&self) -> Result<RidgeSpec> {
        let ok = |v: f64| v.is_finite() && v >= 0.0;
        if let Lambda::Fixed(l) = self.lambda {
            if !ok(l) {
                return Err(Error::invalid("lambda", l, "must be finite and >= 0"));
            }
        }
        if self.lambda == Lambda::Auto && self.grid.is_empty() {
            return Err(Error::invalid(
                "lambda_grid",
                "[]",
                "needs at least one value for auto",
            ));
        }
        if let Some(&bad) = self.grid.iter().find(|&&v| !ok(v)) {
            return Err(Error::invalid("lambda_grid", bad, "must be finite and >= 0"));
        }
        Ok(RidgeSpec {
            lambda: self.lambda.clone(),
            grid: self.grid.clone(),
        })
    }
}

/// Validated ridge settings.
#[derive(Clone, Debug, PartialEq)]
pub struct RidgeSpec {
    pub lambda: Lambda,
    pub grid: Vec<f64>,
}

/// Sufficient statistics of a least-squares problem `Y ~ X W^T + b`.
#[derive(Clone, Debug)]
pub struct NormalEquations {
    pub d_in: usize,
    pub d_out: usize,
    pub n: f64,
    sx: Vec<f64>,
    sy: Vec<f64>,
    xtx: Mat<f64>,
    xty: Mat<f64>,
    yty: f64,
}

impl NormalEquations {
    pub fn new(d_in: usize, d_out: usize) -> Self {
        NormalEquations {
            d_in,
            d_out,
            n: 0.0,
            sx: vec![0.0; d_in],
            sy: vec![0.0; d_out],
            xtx: Mat::zeros(d_in, d_in),
            xty: Mat::zeros(d_in, d_out),
            yty: 0.0,
        }
    }

    /// Adds `rows` samples given row-major (`x`: rows x d_in, `y`: rows x d_out).
    pub fn add_rows(&mut self, x: &[f32], y: &[f32], rows: usize) {
        debug_assert_eq!(x.len(), rows * self.d_in);
        debug_assert_eq!(y.len(), rows * self.d_out);
        if rows == 0 {
            return;
        }
        let (di, dout) = (self.d_in, self.d_out);
        let xm = Mat::from_fn(rows, di, |i, j| x[i * di + j] as f64);
        let ym = Mat::from_fn(rows, dout, |i, j| y[i * dout + j] as f64);
        matmul(
            self.xtx.as_mut(),
            Accum::Add,
            xm.transpose(),
            xm.as_ref(),
            1.0,
            Par::Seq,
        );
        matmul(
            self.xty.as_mut(),
            Accum::Add,
            xm.transpose(),
            ym.as_ref(),
            1.0,
            Par::Seq,
        );
        for r in 0..rows {
            for j in 0..di {
                self.sx[j] += x[r * di + j] as f64;
            }
            for j in 0..dout {
                let v = y[r * dout + j] as f64;
                self.sy[j] += v;
                self.yty += v * v;
            }
        }
        self.n += rows as f64;
    }

    /// Adds another set of statistics (blocks accumulated in parallel).
    pub fn merge(&mut self, other: &NormalEquations) {
        self.n += other.n;
        for (a, b) in self.sx.iter_mut().zip(&other.sx) {
            *a += b;
        }
        for (a, b) in self.sy.iter_mut().zip(&other.sy) {
            *a += b;
        }
        self.xtx += &other.xtx;
        self.xty += &other.xty;
        self.yty += other.yty;
    }

    /// Mean of the diagonal of the feature covariance (the scale of the relative penalty).
    pub fn mean_variance(&self) -> f64 {
        if self.n < 1.0 {
            return 0.0;
        }
        let n = self.n;
        let v: f64 = (0..self.d_in)
            .map(|j| self.xtx[(j, j)] / n - (self.sx[j] / n).powi(2))
            .sum();
        (v / self.d_in.max(1) as f64).max(0.0)
    }

    /// The covariance of `x` (divided by n), for PCA and CCA.
    pub fn x_covariance(&self) -> Mat<f64> {
        let n = self.n.max(1.0);
        Mat::from_fn(self.d_in, self.d_in, |i, j| {
            self.xtx[(i, j)] / n - self.sx[i] * self.sx[j] / (n * n)
        })
    }

    pub fn x_mean(&self) -> Vec<f64> {
        let n = self.n.max(1.0);
        self.sx.iter().map(|v| v / n).collect()
    }

    /// Solves `(Sxx_c + lambda penalty_scale n I) W^T = Sxy_c` (centred sums) by Cholesky; the
    /// caller passes the scale so a held-out search and the final fit penalise alike.
    pub fn solve(&self, lambda: f64, penalty_scale: f64) -> Result<LinearMap> {
        if self.n < 1.0 {
            return Err(Error::numerical("ridge", "no samples"));
        }
        let n = self.n;
        let (di, dout) = (self.d_in, self.d_out);
        let mx: Vec<f64> = self.sx.iter().map(|v| v / n).collect();
        let my: Vec<f64> = self.sy.iter().map(|v| v / n).collect();
        // Regularise: a zero-variance feature would leave the centred system singular.
        let ridge = lambda * penalty_scale.max(1e-12) * n + 1e-12 * n;
        let a = Mat::from_fn(di, di, |i, j| {
            let c = self.xtx[(i, j)] - n * mx[i] * mx[j];
            if i == j {
                c + ridge
            } else {
                c
            }
        });
        let mut rhs = Mat::from_fn(di, dout, |i, j| self.xty[(i, j)] - n * mx[i] * my[j]);
        let llt = a
            .llt(Side::Lower)
            .map_err(|e| Error::numerical("ridge Cholesky", format!("{e:?} (lambda {lambda})")))?;
        faer::linalg::solvers::Solve::solve_in_place(&llt, rhs.as_mut());
        let mut w = vec![0.0f32; di * dout];
        let mut b = vec![0.0f32; dout];
        for o in 0..dout {
            let mut bo = my[o];
            for i in 0..di {
                let wi = rhs[(i, o)];
                w[o * di + i] = wi as f32;
                bo -= wi * mx[i];
            }
            b[o] = bo as f32;
        }
        LinearMap::new(di, dout, w, b)
    }

    /// Sum of squared residuals of `map` on these samples, from the statistics alone:
    /// `tr(Y^T Y) - 2 tr(W Sxy) - 2 b.sy + tr(W Sxx W^T) + 2 b.(W sx) + n b.b`.
    pub fn residual_sse(&self, map: &LinearMap) -> f64 {
        let (di, dout) = (self.d_in, self.d_out);
        let wm = Mat::from_fn(di, dout, |i, o| map.w[o * di + i] as f64);
        let sxx_w = &self.xtx * &wm;
        let mut sse = self.yty;
        for o in 0..dout {
            let b = map.b[o] as f64;
            let mut wsxy = 0.0;
            let mut wsxxw = 0.0;
            let mut wsx = 0.0;
            for i in 0..di {
                wsxy += wm[(i, o)] * self.xty[(i, o)];
                wsxxw += wm[(i, o)] * sxx_w[(i, o)];
                wsx += wm[(i, o)] * self.sx[i];
            }
            sse += -2.0 * wsxy - 2.0 * b * self.sy[o] + wsxxw + 2.0 * b * wsx + self.n * b * b;
        }
        sse.max(0.0)
    }
}

/// Accumulates a ridge problem, keeping a held-out part apart when the penalty is chosen.
#[derive(Clone, Debug)]
pub struct RidgeTrainer {
    spec: RidgeSpec,
    fit: NormalEquations,
    held_out: NormalEquations,
}

/// A fitted ridge map with the penalty it used.
#[derive(Clone, Debug)]
pub struct RidgeFit {
    pub map: LinearMap,
    pub lambda: f64,
    /// Held-out mean squared residual per sample for each grid value (empty when fixed).
    pub validation: Vec<(f64, f64)>,
}

impl RidgeTrainer {
    pub fn new(spec: &RidgeSpec, d_in: usize, d_out: usize) -> Self {
        RidgeTrainer {
            spec: spec.clone(),
            fit: NormalEquations::new(d_in, d_out),
            held_out: NormalEquations::new(d_in, d_out),
        }
    }

    /// Adds samples; `held_out` ones only choose the penalty (then join the final fit).
    pub fn add_rows(&mut self, x: &[f32], y: &[f32], rows: usize, held_out: bool) {
        if held_out && self.spec.lambda == Lambda::Auto {
            self.held_out.add_rows(x, y, rows);
        } else {
            self.fit.add_rows(x, y, rows);
        }
    }

    pub fn merge(&mut self, other: &RidgeTrainer) {
        self.fit.merge(&other.fit);
        self.held_out.merge(&other.held_out);
    }

    pub fn samples(&self) -> f64 {
        self.fit.n + self.held_out.n
    }

    /// All statistics together (for a global map over several domains).
    pub fn statistics(&self) -> NormalEquations {
        let mut all = self.fit.clone();
        all.merge(&self.held_out);
        all
    }

    pub fn fit(&self) -> Result<RidgeFit> {
        let all = self.statistics();
        let scale = all.mean_variance();
        match self.spec.lambda {
            Lambda::Fixed(l) => Ok(RidgeFit {
                map: all.solve(l, scale)?,
                lambda: l,
                validation: vec![],
            }),
            Lambda::Auto => {
                let mut validation = vec![];
                // Too few held-out samples to choose: take the middle of the grid.
                let chosen = if self.held_out.n < 2.0 || self.fit.n < 2.0 {
                    self.spec.grid[self.spec.grid.len() / 2]
                } else {
                    let mut best = (f64::INFINITY, self.spec.grid[0]);
                    for &l in &self.spec.grid {
                        let map = self.fit.solve(l, scale)?;
                        let mse = self.held_out.residual_sse(&map) / self.held_out.n;
                        validation.push((l, mse));
                        if mse < best.0 {
                            best = (mse, l);
                        }
                    }
                    best.1
                };
                Ok(RidgeFit {
                    map: all.solve(chosen, scale)?,
                    lambda: chosen,
                    validation,
                })
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    fn planted(n: usize, seed: u64) -> (Vec<f32>, Vec<f32>) {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let mut x = vec![0.0f32; n * 3];
        let mut y = vec![0.0f32; n * 2];
        for i in 0..n {
            let xi: [f32; 3] = [
                rng.gen_range(-1.0..1.0),
                rng.gen_range(-1.0..1.0),
                rng.gen_range(-1.0..1.0),
            ];
            x[i * 3..i * 3 + 3].copy_from_slice(&xi);
            let noise: f32 = rng.gen_range(-0.01..0.01);
            y[i * 2] = 2.0 * xi[0] - xi[1] + 0.5 + noise;
            y[i * 2 + 1] = 3.0 * xi[2] - 1.0;
        }
        (x, y)
    }

    #[test]
    fn zero_penalty_matches_the_hand_solved_normal_equation() {
        // x = [0, 1, 2, 3], y = [1, 3, 2, 5]: slope = Sxy/Sxx = 5.5/5 = 1.1, b = 2.75 - 1.1*1.5.
        let x = [0.0, 1.0, 2.0, 3.0];
        let y = [1.0, 3.0, 2.0, 5.0];
        let mut ne = NormalEquations::new(1, 1);
        ne.add_rows(&x, &y, 4);
        let m = ne.solve(0.0, 1.0).unwrap();
        assert!((m.w[0] - 1.1).abs() < 1e-6);
        assert!((m.b[0] - (2.75 - 1.65)).abs() < 1e-6);
        // The closed-form residual against the residual summed directly (f32 weights).
        let direct: f64 = x
            .iter()
            .zip(&y)
            .map(|(xi, yi)| ((yi - (m.w[0] * xi + m.b[0])) as f64).powi(2))
            .sum();
        assert!(
            (ne.residual_sse(&m) - direct).abs() < 1e-5,
            "{} vs {direct}",
            ne.residual_sse(&m)
        );
    }

    #[test]
    fn penalty_shrinks_the_slope_as_the_closed_form_says() {
        // One centred feature: w = Sxy / (Sxx + lambda var n); var = Sxx/n, so w = w0 / (1 + lambda).
        let x = [0.0, 1.0, 2.0, 3.0];
        let y = [1.0, 3.0, 2.0, 5.0];
        let mut ne = NormalEquations::new(1, 1);
        ne.add_rows(&x, &y, 4);
        let scale = ne.mean_variance();
        assert!((scale - 1.25).abs() < 1e-12);
        let m = ne.solve(0.5, scale).unwrap();
        assert!((m.w[0] - 1.1 / 1.5).abs() < 1e-5);
    }

    #[test]
    fn blocks_and_merges_give_the_same_statistics_as_one_pass() {
        let (x, y) = planted(40, 1);
        let mut one = NormalEquations::new(3, 2);
        one.add_rows(&x, &y, 40);
        let mut a = NormalEquations::new(3, 2);
        a.add_rows(&x[..30], &y[..20], 10);
        let mut b = NormalEquations::new(3, 2);
        b.add_rows(&x[30..], &y[20..], 30);
        a.merge(&b);
        let (m1, m2) = (one.solve(0.01, 1.0).unwrap(), a.solve(0.01, 1.0).unwrap());
        for (p, q) in m1.w.iter().zip(&m2.w) {
            assert!((p - q).abs() < 1e-5);
        }
    }

    #[test]
    fn auto_penalty_recovers_a_planted_linear_map() {
        let (x, y) = planted(400, 2);
        let spec = RidgeParams::new().check().unwrap();
        let mut t = RidgeTrainer::new(&spec, 3, 2);
        for i in 0..400 {
            t.add_rows(&x[i * 3..i * 3 + 3], &y[i * 2..i * 2 + 2], 1, i % 5 == 0);
        }
        let fit = t.fit().unwrap();
        assert_eq!(fit.validation.len(), spec.grid.len());
        // Nearly noise-free data: the smallest penalties validate best.
        assert!(fit.lambda <= 1e-2, "chose {}", fit.lambda);
        let want = [2.0, -1.0, 0.0, 0.0, 0.0, 3.0];
        for (w, e) in fit.map.w.iter().zip(want) {
            assert!((w - e).abs() < 0.02, "{w} vs {e}");
        }
        assert!((fit.map.b[0] - 0.5).abs() < 0.02 && (fit.map.b[1] + 1.0).abs() < 0.02);
    }

    #[test]
    fn negative_lambda_is_rejected_naming_the_key() {
        let e = RidgeParams::new().lambda(-1.0).check().unwrap_err();
        assert!(e.to_string().contains("lambda"));
    }
}
