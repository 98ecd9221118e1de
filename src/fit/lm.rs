//! A small dense Levenberg-Marquardt driver shared by the pose, expression and identity solves.
//! The robust loss enters through IRLS: each linearisation reweights the residuals by the Huber
//! weight at the current estimate, so the normal equations carry the Huber gradient while the
//! acceptance test uses the Huber cost itself.

use crate::{Error, Result};
use faer::linalg::matmul::matmul;
use faer::{Accum, MatMut, MatRef, Par};
use nalgebra::{DMatrix, DVector};

/// Iteration limits and tolerances of one LM solve.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LmSettings {
    /// Accepted steps at most (the early stop of Sec. 4.2.2 when small).
    pub max_iterations: usize,
    /// Stop when an accepted step lowers the cost by less than this fraction.
    pub tolerance: f64,
    /// Initial damping, relative to the diagonal of the normal matrix.
    pub lambda0: f64,
}

/// The Gauss-Newton normal equations `H = J^T W J`, `g = J^T W r` at a state, and its cost.
pub struct Normal {
    pub cost: f64,
    pub hessian: DMatrix<f64>,
    pub gradient: DVector<f64>,
}

/// A linearisation as the LM driver sees it: the cost there, its gradient, and the damped
/// Gauss-Newton step. Dense problems use [`Normal`]; a problem with block structure (many
/// frames sharing an identity) solves its step by elimination instead.
pub trait NormalSystem {
    fn cost(&self) -> f64;
    fn gradient(&self) -> &DVector<f64>;
    /// `-(H + lambda D)^-1 g` with the Marquardt diagonal `D_ii = max(H_ii, 1e-9 max_k H_kk)`
    /// (floored so unobservable directions stay solvable); `None` when the damped system is not
    /// positive definite.
    fn damped_step(&self, lambda: f64) -> Option<DVector<f64>>;
}

/// The Marquardt damping of one diagonal entry, given the largest diagonal entry `scale`.
pub(crate) fn marquardt(h_ii: f64, scale: f64) -> f64 {
    h_ii.max(1e-9 * scale)
}

impl NormalSystem for Normal {
    fn cost(&self) -> f64 {
        self.cost
    }

    fn gradient(&self) -> &DVector<f64> {
        &self.gradient
    }

    fn damped_step(&self, lambda: f64) -> Option<DVector<f64>> {
        let scale = self.hessian.diagonal().amax().max(1e-300);
        let mut damped = self.hessian.clone();
        for i in 0..damped.nrows() {
            damped[(i, i)] += lambda * marquardt(self.hessian[(i, i)], scale);
        }
        damped.cholesky().map(|chol| -chol.solve(&self.gradient))
    }
}

/// A robust least-squares problem on a state that may live on a manifold (a rotation).
pub trait LeastSquares {
    type State: Clone;
    type Normal: NormalSystem;
    /// The normal equations at `state`; an error when the state cannot be evaluated.
    fn normal_equations(&self, state: &Self::State) -> Result<Self::Normal>;
    /// The robust cost at `state`; infinite when it cannot be evaluated (behind the camera).
    fn cost(&self, state: &Self::State) -> f64;
    /// The state moved by the increment `delta`.
    fn retract(&self, state: &Self::State, delta: &DVector<f64>) -> Self::State;
}

#[derive(Clone, Debug)]
pub struct LmOutcome<S> {
    pub state: S,
    pub cost: f64,
    pub iterations: usize,
    pub converged: bool,
}

const LAMBDA_MAX: f64 = 1e12;

/// Dot product of two equal-length slices with four accumulators (so it vectorises).
fn dot(a: &[f64], b: &[f64]) -> f64 {
    let mut acc = [0.0; 4];
    let (ca, cb) = (a.chunks_exact(4), b.chunks_exact(4));
    let (ra, rb) = (ca.remainder(), cb.remainder());
    for (x, y) in ca.zip(cb) {
        for k in 0..4 {
            acc[k] += x[k] * y[k];
        }
    }
    let tail: f64 = ra.iter().zip(rb).map(|(x, y)| x * y).sum();
    acc[0] + acc[1] + acc[2] + acc[3] + tail
}

/// `(J^T J, J^T r)` from the column-major `J`: column dot products, upper triangle mirrored
/// (nalgebra's generic `tr_mul` was a quarter of the frame-fit time).
pub fn gauss_newton(jac: &DMatrix<f64>, r: &DVector<f64>) -> (DMatrix<f64>, DVector<f64>) {
    let (m, n) = jac.shape();
    let data = jac.as_slice();
    let col = |i: usize| &data[i * m..(i + 1) * m];
    let mut h = DMatrix::zeros(n, n);
    for i in 0..n {
        for j in i..n {
            let v = dot(col(i), col(j));
            h[(i, j)] = v;
            h[(j, i)] = v;
        }
    }
    let g = DVector::from_iterator(n, (0..n).map(|i| dot(col(i), r.as_slice())));
    (h, g)
}

/// Collects the 2-row landmark blocks `A_j` of the weighted Jacobian (already scaled by the
/// square root of the IRLS weight) and their residuals, then forms `H = sum_j A_j^T A_j`,
/// `g = sum_j A_j^T r_j` in one product. The rows are gathered row-major, i.e. `J^T` column-major,
/// so faer's SIMD kernel (dispatched at run time; the build targets baseline x86-64) does the
/// `p x 2n x p` product: per-landmark rank-2 updates in plain Rust ran at a quarter of its speed.
pub(crate) struct NormalAccumulator {
    n: usize,
    rows: Vec<f64>,
    residuals: Vec<f64>,
    diagonal: Vec<(usize, f64, f64)>,
}

impl NormalAccumulator {
    pub fn new(n: usize) -> Self {
        NormalAccumulator {
            n,
            rows: Vec::with_capacity(n * 160),
            residuals: Vec::with_capacity(160),
            diagonal: Vec::new(),
        }
    }

    /// Variables per row.
    pub fn n(&self) -> usize {
        self.n
    }

    /// One landmark's two Jacobian rows `a`, `b` (length `n`) and residuals `ra`, `rb`.
    #[cfg(test)]
    pub fn add_rows(&mut self, a: &[f64], b: &[f64], ra: f64, rb: f64) {
        debug_assert!(
            a.len() == self.n && b.len() == self.n,
            "Jacobian rows of length n"
        );
        self.rows.extend_from_slice(&a[..self.n]);
        self.rows.extend_from_slice(&b[..self.n]);
        self.residuals.push(ra);
        self.residuals.push(rb);
    }

    /// `m` new zeroed Jacobian rows (row-major, `n` each) and their residuals, to be filled in
    /// place.
    pub fn push_rows(&mut self, m: usize) -> (&mut [f64], &mut [f64]) {
        let (r0, e0) = (self.rows.len(), self.residuals.len());
        self.rows.resize(r0 + m * self.n, 0.0);
        self.residuals.resize(e0 + m, 0.0);
        (&mut self.rows[r0..], &mut self.residuals[e0..])
    }

    /// Adds `v` to `H[i][i]` and `d` to `g[i]` (a quadratic prior on one variable).
    pub fn add_diagonal(&mut self, i: usize, v: f64, d: f64) {
        self.diagonal.push((i, v, d));
    }

    /// The symmetric `H` and `g`.
    pub fn finish(self) -> (DMatrix<f64>, DVector<f64>) {
        let (n, m) = (self.n, self.residuals.len());
        let mut h = DMatrix::zeros(n, n);
        let mut g = DVector::zeros(n);
        if m > 0 && n > 0 {
            let jt = MatRef::from_column_major_slice(&self.rows, n, m);
            let r = MatRef::from_column_major_slice(&self.residuals, m, 1);
            matmul(
                MatMut::from_column_major_slice_mut(h.as_mut_slice(), n, n),
                Accum::Replace,
                jt,
                jt.transpose(),
                1.0,
                Par::Seq,
            );
            matmul(
                MatMut::from_column_major_slice_mut(g.as_mut_slice(), n, 1),
                Accum::Replace,
                jt,
                r,
                1.0,
                Par::Seq,
            );
            // exactly symmetric, whatever order the kernel summed the two triangles in
            for i in 0..n {
                for j in i + 1..n {
                    h[(j, i)] = h[(i, j)];
                }
            }
        }
        for (i, v, d) in self.diagonal {
            h[(i, i)] += v;
            g[i] += d;
        }
        (h, g)
    }
}

/// Minimise `problem` from `init`; every accepted step lowers the cost.
pub fn minimise<P: LeastSquares>(
    problem: &P,
    init: P::State,
    settings: &LmSettings,
) -> Result<LmOutcome<P::State>> {
    let mut state = init;
    let mut normal = problem.normal_equations(&state)?;
    if !normal.cost().is_finite() {
        return Err(Error::numerical(
            "Levenberg-Marquardt",
            "the initial estimate has a non-finite cost",
        ));
    }
    let mut lambda = settings.lambda0;
    let mut iterations = 0;
    while iterations < settings.max_iterations {
        let current = normal.cost();
        if normal.gradient().amax() <= 1e-14 * current.max(1e-300) || current == 0.0 {
            return Ok(LmOutcome {
                state,
                cost: current,
                iterations,
                converged: true,
            });
        }
        let mut accepted = None;
        while lambda <= LAMBDA_MAX {
            let Some(delta) = normal.damped_step(lambda) else {
                lambda *= 10.0;
                continue;
            };
            let candidate = problem.retract(&state, &delta);
            let cost = problem.cost(&candidate);
            if cost.is_finite() && cost < current {
                accepted = Some((candidate, cost));
                lambda = (lambda * 0.1).max(1e-12);
                break;
            }
            lambda *= 10.0;
        }
        let Some((candidate, cost)) = accepted else {
            // no damping lowers the cost: a (local) minimum to working precision
            return Ok(LmOutcome {
                state,
                cost: current,
                iterations,
                converged: true,
            });
        };
        iterations += 1;
        let decrease = (current - cost) / current.max(1e-300);
        if decrease < settings.tolerance {
            // no linearisation at the final state: nothing would use it
            return Ok(LmOutcome {
                state: candidate,
                cost,
                iterations,
                converged: true,
            });
        }
        state = candidate;
        normal = problem.normal_equations(&state)?;
    }
    Ok(LmOutcome {
        state,
        cost: normal.cost(),
        iterations,
        converged: false,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Rosenbrock as residuals r = (10 (y - x^2), 1 - x): minimum 0 at (1, 1).
    struct Rosenbrock;

    impl LeastSquares for Rosenbrock {
        type State = DVector<f64>;
        type Normal = Normal;
        fn normal_equations(&self, s: &DVector<f64>) -> Result<Normal> {
            let (x, y) = (s[0], s[1]);
            let r = DVector::from_vec(vec![10.0 * (y - x * x), 1.0 - x]);
            let j = DMatrix::from_row_slice(2, 2, &[-20.0 * x, 10.0, -1.0, 0.0]);
            Ok(Normal {
                cost: 0.5 * r.norm_squared(),
                hessian: j.tr_mul(&j),
                gradient: j.tr_mul(&r),
            })
        }
        fn cost(&self, s: &DVector<f64>) -> f64 {
            0.5 * ((10.0 * (s[1] - s[0] * s[0])).powi(2) + (1.0 - s[0]).powi(2))
        }
        fn retract(&self, s: &DVector<f64>, d: &DVector<f64>) -> DVector<f64> {
            s + d
        }
    }

    #[test]
    fn gauss_newton_matches_the_plain_products() {
        let j = DMatrix::from_fn(13, 6, |r, c| ((r * 7 + c * 3) % 11) as f64 - 4.5);
        let r = DVector::from_fn(13, |i, _| (i as f64).sin());
        let (h, g) = gauss_newton(&j, &r);
        assert!((h - j.transpose() * &j).amax() < 1e-12);
        assert!((g - j.transpose() * &r).amax() < 1e-12);
    }

    #[test]
    fn accumulated_normal_equations_match_the_explicit_products() {
        let j = DMatrix::from_fn(14, 5, |r, c| ((r * 5 + c * 7) % 13) as f64 - 6.0 + 0.1 * c as f64);
        let r = DVector::from_fn(14, |i, _| (1.3 * i as f64).cos());
        let mut acc = NormalAccumulator::new(5);
        for l in 0..7 {
            let a: Vec<f64> = j.row(2 * l).iter().copied().collect();
            let b: Vec<f64> = j.row(2 * l + 1).iter().copied().collect();
            acc.add_rows(&a, &b, r[2 * l], r[2 * l + 1]);
        }
        acc.add_diagonal(2, 0.5, -0.25);
        let (h, g) = acc.finish();
        let mut h_ref = j.transpose() * &j;
        h_ref[(2, 2)] += 0.5;
        let mut g_ref = j.transpose() * &r;
        g_ref[2] -= 0.25;
        assert!((&h - &h_ref).amax() < 1e-12 * h_ref.amax(), "{h} vs {h_ref}");
        assert!((g - g_ref).amax() < 1e-12 * (1.0 + h_ref.amax()));
        assert_eq!(h, h.transpose());
    }

    #[test]
    fn lm_solves_rosenbrock_and_never_increases_the_cost() {
        let settings = LmSettings {
            max_iterations: 200,
            tolerance: 1e-15,
            lambda0: 1e-3,
        };
        let init = DVector::from_vec(vec![-1.2, 1.0]);
        let start = Rosenbrock.cost(&init);
        let out = minimise(&Rosenbrock, init, &settings).unwrap();
        assert!(out.cost < start);
        assert!(
            (out.state[0] - 1.0).abs() < 1e-6 && (out.state[1] - 1.0).abs() < 1e-6,
            "{}",
            out.state
        );
        assert!(out.converged);
    }
}
