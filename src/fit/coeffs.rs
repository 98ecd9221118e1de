//! Box-constrained linear coefficients (expression with identity fixed, Eq. 4.9-4.11 / 4.16-4.17;
//! identity over several frames, Eq. 4.13 / 4.18), solved by LM on the Huber loss.
//!
//! The box is kept by projection (the "projected steps", in place of the tanh
//! reparametrisation of Eq. 5.4-5.5): the state is the coefficient vector itself, every step is
//! clamped into `[l, u]`, and a coefficient that sits on a bound while the gradient pushes it out
//! is held there for that linearisation (an active set). The Gauss-Newton model stays linear in
//! `c`, so a coefficient on its bound neither needs a huge step in a flat free variable to move
//! (the tanh slope is near 0 there) nor overshoots to the opposite bound (docs/fitting.md).

use super::camera::PinholeCamera;
use super::huber::{huber_loss, huber_weight};
use super::lm::{minimise, LeastSquares, LmOutcome, LmSettings, Normal, NormalAccumulator};
use super::rigid::{skew, Rigid};
use crate::{Error, Result};
use nalgebra::{DMatrix, DVector, Vector2, Vector3};

/// Per-coefficient lower and upper bounds, `lower < upper` everywhere.
#[derive(Clone, Debug, PartialEq)]
pub struct CoefficientBox {
    lower: Vec<f64>,
    upper: Vec<f64>,
}

impl CoefficientBox {
    pub fn new(lower: Vec<f64>, upper: Vec<f64>) -> Result<Self> {
        if lower.len() != upper.len() {
            return Err(Error::Dimension {
                context: "coefficient box".into(),
                expected: lower.len(),
                got: upper.len(),
            });
        }
        for (i, (l, u)) in lower.iter().zip(&upper).enumerate() {
            if !(l.is_finite() && u.is_finite() && l < u) {
                return Err(Error::invalid(
                    "coefficient bounds",
                    format!("[{l}, {u}] at {i}"),
                    "need finite lower < upper",
                ));
            }
        }
        Ok(CoefficientBox { lower, upper })
    }

    /// The same interval for every coefficient.
    pub fn uniform(n: usize, lower: f64, upper: f64) -> Result<Self> {
        Self::new(vec![lower; n], vec![upper; n])
    }

    pub fn len(&self) -> usize {
        self.lower.len()
    }

    pub fn is_empty(&self) -> bool {
        self.lower.is_empty()
    }

    pub fn lower(&self) -> &[f64] {
        &self.lower
    }

    pub fn upper(&self) -> &[f64] {
        &self.upper
    }

    pub fn contains(&self, c: &[f64]) -> bool {
        c.len() == self.len()
            && c.iter()
                .zip(self.lower.iter().zip(&self.upper))
                .all(|(v, (l, u))| *l <= *v && *v <= *u)
    }

    /// `c` clamped into the box.
    pub fn project(&self, c: &[f64]) -> Vec<f64> {
        c.iter()
            .zip(self.lower.iter().zip(&self.upper))
            .map(|(v, (l, u))| v.clamp(*l, *u))
            .collect()
    }

    /// Holds the coefficients that sit on a bound with the descent direction `-g` pointing out of
    /// the box: their rows and columns of `H` become the identity's and their gradient 0, so the
    /// step leaves them where they are. Coefficient `i` is variable `offset + i` of the system;
    /// returns the variables held.
    pub(crate) fn hold_active(
        &self,
        c: &[f64],
        offset: usize,
        hessian: &mut DMatrix<f64>,
        gradient: &mut DVector<f64>,
    ) -> Vec<usize> {
        let n = gradient.len();
        let mut held = Vec::new();
        for (i, (v, (l, u))) in c.iter().zip(self.lower.iter().zip(&self.upper)).enumerate() {
            let q = offset + i;
            let g = gradient[q];
            let at_lower = *v <= *l && g > 0.0;
            let at_upper = *v >= *u && g < 0.0;
            if at_lower || at_upper {
                for r in 0..n {
                    hessian[(r, q)] = 0.0;
                    hessian[(q, r)] = 0.0;
                }
                hessian[(q, q)] = 1.0;
                gradient[q] = 0.0;
                held.push(q);
            }
        }
        held
    }
}

/// One frame of a linear coefficient solve: landmark `j` sits at `base_j + B_j c` in model space
/// (`B_j` = rows `3j..3j+3` of `basis`) and is seen through `pose` and `camera`.
pub struct LinearFrame<'a> {
    pub base: &'a [Vector3<f64>],
    pub basis: &'a DMatrix<f64>,
    pub pose: Rigid,
    pub camera: PinholeCamera,
    pub targets: &'a [Vector2<f64>],
}

impl LinearFrame<'_> {
    pub(crate) fn check(&self, k: usize) -> Result<()> {
        let n = self.targets.len();
        if self.base.len() != n || self.basis.nrows() != 3 * n || self.basis.ncols() != k {
            return Err(Error::Dimension {
                context: "linear coefficient frame (base, 3 x landmarks basis rows, coefficient columns)"
                    .into(),
                expected: 3 * n,
                got: self.basis.nrows(),
            });
        }
        Ok(())
    }

    /// Landmark `j` in model space for coefficients `c`.
    pub fn point(&self, j: usize, c: &[f64]) -> Vector3<f64> {
        let mut p = self.base[j];
        for (k, ck) in c.iter().enumerate() {
            p.x += self.basis[(3 * j, k)] * ck;
            p.y += self.basis[(3 * j + 1, k)] * ck;
            p.z += self.basis[(3 * j + 2, k)] * ck;
        }
        p
    }

    /// Every landmark in model space, `base + B c`, as one matrix-vector product (the strided
    /// per-landmark sums of [`LinearFrame::point`] dominated the cost evaluations).
    pub fn points(&self, c: &[f64]) -> Vec<Vector3<f64>> {
        let bc = basis_times(self.basis, c);
        self.base
            .iter()
            .zip(bc.chunks_exact(3))
            .map(|(b, p)| b + Vector3::new(p[0], p[1], p[2]))
            .collect()
    }

    /// Adds this frame's Huber-IRLS normal equations at coefficients `c` to `acc` and returns
    /// its Huber cost; `None` when a landmark is behind the camera.
    pub(crate) fn accumulate(
        &self,
        c: &[f64],
        delta: f64,
        pose: bool,
        acc: &mut NormalAccumulator,
    ) -> Option<f64> {
        self.accumulate_at(&self.points(c), delta, pose, acc)
    }

    /// [`LinearFrame::accumulate`] with the model-space landmark points given (a frame whose
    /// basis holds the derivatives of a point that is not `base + B c`, as in the multi-frame
    /// identity solve). With `pose`, columns 0..6 are the increments `(w, t)` of Eq. 4.5
    /// (`-Jproj R [X]x`, `Jproj`); then one column per basis column, `Jproj R B_j`
    /// (Eq. 4.11 / 4.17).
    pub(crate) fn accumulate_at(
        &self,
        points: &[Vector3<f64>],
        delta: f64,
        pose: bool,
        acc: &mut NormalAccumulator,
    ) -> Option<f64> {
        let off = if pose { 6 } else { 0 };
        let n = off + self.basis.ncols();
        debug_assert_eq!(n, acc.n(), "accumulator width");
        let rows = self.basis.nrows();
        let (jac, res) = acc.push_rows(2 * points.len());
        // per landmark: the weighted 2x3 `sqrt(w) Jproj R` and the pose columns
        let mut ms = Vec::with_capacity(points.len());
        let mut cost = 0.0;
        for (j, p) in points.iter().enumerate() {
            let (pixel, jp) = self.camera.project_with_jacobian(&self.pose.apply(p))?;
            let r = pixel - self.targets[j];
            let dist = r.norm();
            cost += huber_loss(dist, delta);
            let sw = huber_weight(dist, delta).sqrt();
            let jps = jp * sw;
            let m = jps * self.pose.rotation;
            if pose {
                let d_rot = -(m * skew(p));
                let (a, b) = jac[2 * j * n..(2 * j + 2) * n].split_at_mut(n);
                for q in 0..3 {
                    a[q] = d_rot[(0, q)];
                    b[q] = d_rot[(1, q)];
                    a[3 + q] = jps[(0, q)];
                    b[3 + q] = jps[(1, q)];
                }
            }
            res[2 * j] = sw * r.x;
            res[2 * j + 1] = sw * r.y;
            ms.push(m);
        }
        if rows > 0 {
            // coefficient columns: each basis column read once, contiguously
            for (col, bcol) in self.basis.as_slice().chunks_exact(rows).enumerate() {
                for (j, (m, bj)) in ms.iter().zip(bcol.chunks_exact(3)).enumerate() {
                    let x = m[(0, 0)] * bj[0] + m[(0, 1)] * bj[1] + m[(0, 2)] * bj[2];
                    let y = m[(1, 0)] * bj[0] + m[(1, 1)] * bj[1] + m[(1, 2)] * bj[2];
                    jac[2 * j * n + off + col] = x;
                    jac[(2 * j + 1) * n + off + col] = y;
                }
            }
        }
        Some(cost)
    }
}

/// `B c` for a column-major `B`, one contiguous axpy per column (nalgebra's generic product
/// took the matrix-matrix path here); columns beyond `c` are left out.
pub(crate) fn basis_times(basis: &DMatrix<f64>, c: &[f64]) -> Vec<f64> {
    let rows = basis.nrows();
    let mut out = vec![0.0; rows];
    if rows == 0 {
        return out;
    }
    for (col, ck) in basis.as_slice().chunks_exact(rows).zip(c) {
        for (o, b) in out.iter_mut().zip(col) {
            *o += ck * b;
        }
    }
    out
}

/// A quadratic pull `sum_i weights_i / 2 (c_i - mean_i)^2` (regularises directions the landmarks
/// barely see).
#[derive(Clone, Debug)]
pub struct CoefficientPrior {
    pub mean: Vec<f64>,
    pub weights: Vec<f64>,
}

pub struct CoefficientProblem<'a> {
    pub frames: &'a [LinearFrame<'a>],
    pub bounds: &'a CoefficientBox,
    pub delta: f64,
    pub prior: Option<&'a CoefficientPrior>,
}

impl CoefficientPrior {
    pub(crate) fn cost(&self, c: &[f64]) -> f64 {
        0.5 * c
            .iter()
            .zip(&self.mean)
            .zip(&self.weights)
            .map(|((a, b), w)| w * (a - b) * (a - b))
            .sum::<f64>()
    }

    /// Its Hessian and gradient, coefficient `i` being variable `offset + i`.
    pub(crate) fn accumulate(&self, c: &[f64], offset: usize, acc: &mut NormalAccumulator) {
        for (i, ((ci, m), w)) in c.iter().zip(&self.mean).zip(&self.weights).enumerate() {
            acc.add_diagonal(offset + i, *w, w * (ci - m));
        }
    }
}

impl CoefficientProblem<'_> {
    fn prior_cost(&self, c: &[f64]) -> f64 {
        self.prior.map_or(0.0, |p| p.cost(c))
    }

    /// Residuals and the Jacobian with respect to the coefficients `c`.
    pub fn residuals_and_jacobian(&self, c: &[f64]) -> Option<(DVector<f64>, DMatrix<f64>)> {
        let k = self.bounds.len();
        let rows: usize = self.frames.iter().map(|f| 2 * f.targets.len()).sum();
        let mut r = DVector::zeros(rows);
        let mut jac = DMatrix::zeros(rows, k);
        let mut row = 0;
        for f in self.frames {
            for j in 0..f.targets.len() {
                let (pixel, jp) = f.camera.project_with_jacobian(&f.pose.apply(&f.point(j, c)))?;
                // Eq. 4.11 / 4.17: d pixel / d c = Jproj R B_j
                let jr = jp * f.pose.rotation;
                let b = f.basis.fixed_rows::<3>(3 * j);
                for col in 0..k {
                    let (b0, b1, b2) = (b[(0, col)], b[(1, col)], b[(2, col)]);
                    jac[(row, col)] = jr[(0, 0)] * b0 + jr[(0, 1)] * b1 + jr[(0, 2)] * b2;
                    jac[(row + 1, col)] = jr[(1, 0)] * b0 + jr[(1, 1)] * b1 + jr[(1, 2)] * b2;
                }
                r[row] = pixel.x - f.targets[j].x;
                r[row + 1] = pixel.y - f.targets[j].y;
                row += 2;
            }
        }
        Some((r, jac))
    }
}

impl LeastSquares for CoefficientProblem<'_> {
    type State = DVector<f64>;
    type Normal = Normal;

    fn normal_equations(&self, c: &DVector<f64>) -> Result<Normal> {
        let c = c.as_slice();
        let mut acc = NormalAccumulator::new(c.len());
        let mut cost = self.prior_cost(c);
        for f in self.frames {
            cost += f
                .accumulate(c, self.delta, false, &mut acc)
                .ok_or_else(|| Error::numerical("coefficient fit", "a landmark lies behind the camera"))?;
        }
        if let Some(p) = self.prior {
            p.accumulate(c, 0, &mut acc);
        }
        let (mut hessian, mut gradient) = acc.finish();
        self.bounds.hold_active(c, 0, &mut hessian, &mut gradient);
        Ok(Normal {
            cost,
            hessian,
            gradient,
        })
    }

    fn cost(&self, c: &DVector<f64>) -> f64 {
        let c = c.as_slice();
        let mut cost = self.prior_cost(c);
        for f in self.frames {
            for (p, l) in f.points(c).iter().zip(f.targets) {
                match f.camera.project(&f.pose.apply(p)) {
                    Some(px) => cost += huber_loss((px - l).norm(), self.delta),
                    None => return f64::INFINITY,
                }
            }
        }
        cost
    }

    fn retract(&self, c: &DVector<f64>, delta: &DVector<f64>) -> DVector<f64> {
        DVector::from_vec(self.bounds.project((c + delta).as_slice()))
    }
}

/// Solve the coefficients shared by `frames` inside `bounds`, starting from `init`.
pub fn solve_coefficients(
    frames: &[LinearFrame<'_>],
    bounds: &CoefficientBox,
    init: &[f64],
    delta: f64,
    prior: Option<&CoefficientPrior>,
    settings: &LmSettings,
) -> Result<LmOutcome<Vec<f64>>> {
    let k = bounds.len();
    if init.len() != k {
        return Err(Error::Dimension {
            context: "initial coefficients".into(),
            expected: k,
            got: init.len(),
        });
    }
    if let Some(p) = prior {
        if p.mean.len() != k || p.weights.len() != k {
            return Err(Error::Dimension {
                context: "coefficient prior (mean, weights)".into(),
                expected: k,
                got: p.mean.len().min(p.weights.len()),
            });
        }
    }
    if frames.is_empty() {
        return Err(Error::numerical("coefficient fit", "no frames to fit"));
    }
    for f in frames {
        f.check(k)?;
    }
    let problem = CoefficientProblem {
        frames,
        bounds,
        delta,
        prior,
    };
    let out = minimise(&problem, DVector::from_vec(bounds.project(init)), settings)?;
    Ok(LmOutcome {
        state: out.state.data.into(),
        cost: out.cost,
        iterations: out.iterations,
        converged: out.converged,
    })
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};

    /// `n` random model points and a random `3n x k` basis (shared with the joint tests).
    pub(crate) fn random_model(n: usize, k: usize, seed: u64) -> (Vec<Vector3<f64>>, DMatrix<f64>) {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        let base = (0..n)
            .map(|_| {
                Vector3::new(
                    rng.gen_range(-70.0..70.0),
                    rng.gen_range(-90.0..90.0),
                    rng.gen_range(-40.0..40.0),
                )
            })
            .collect();
        let basis = DMatrix::from_fn(3 * n, k, |_, _| rng.gen_range(-10.0..10.0));
        (base, basis)
    }

    fn project_all(
        base: &[Vector3<f64>],
        basis: &DMatrix<f64>,
        c: &[f64],
        pose: &Rigid,
        cam: &PinholeCamera,
    ) -> Vec<Vector2<f64>> {
        let frame = LinearFrame {
            base,
            basis,
            pose: *pose,
            camera: *cam,
            targets: &vec![Vector2::zeros(); base.len()],
        };
        (0..base.len())
            .map(|j| cam.project(&pose.apply(&frame.point(j, c))).unwrap())
            .collect()
    }

    #[test]
    fn projection_clamps_and_only_outward_pushed_bound_coefficients_are_held() {
        let b = CoefficientBox::new(vec![0.0, -2.0, -1.0, 0.0], vec![1.0, 3.0, 1.0, 2.0]).unwrap();
        assert_eq!(b.project(&[1.5, -2.5, 0.25, 2.0]), vec![1.0, -2.0, 0.25, 2.0]);
        assert!(CoefficientBox::new(vec![1.0], vec![1.0]).is_err());
        // 0: on the upper bound, pushed up (g < 0) -> held; 1: on the lower bound, pulled inward
        // (g < 0) -> free; 2: interior -> free; 3: on the lower bound, pushed down (g > 0) -> held
        let c = [1.0, -2.0, 0.3, 0.0];
        let mut h = DMatrix::from_fn(4, 4, |r, q| if r == q { 4.0 } else { 0.5 + (r + q) as f64 });
        h = &h + h.transpose();
        let mut g = DVector::from_vec(vec![-1.0, -3.0, 2.0, 0.5]);
        let (h0, g0) = (h.clone(), g.clone());
        assert_eq!(b.hold_active(&c, 0, &mut h, &mut g), vec![0, 3]);
        for q in [0, 3] {
            assert_eq!(g[q], 0.0);
            for r in 0..4 {
                assert_eq!(h[(r, q)], f64::from(r == q));
                assert_eq!(h[(q, r)], f64::from(r == q));
            }
        }
        for (r, q) in [(1, 1), (1, 2), (2, 1), (2, 2)] {
            assert_eq!(h[(r, q)], h0[(r, q)]);
        }
        assert_eq!((g[1], g[2]), (g0[1], g0[2]));
        // the damped step then leaves the held coefficients exactly on their bounds
        let step = -(h.cholesky().unwrap().solve(&g));
        assert_eq!((step[0], step[3]), (0.0, 0.0));
        // with an offset the coefficient block starts after the pose variables
        let mut h6 = DMatrix::identity(10, 10) * 2.0;
        let mut g6 = DVector::from_element(10, -1.0);
        assert_eq!(b.hold_active(&c, 6, &mut h6, &mut g6), vec![6]);
        assert_eq!((g6[5], g6[6]), (-1.0, 0.0));
    }

    #[test]
    fn coefficient_jacobian_matches_central_differences_with_and_without_distortion() {
        let (base, basis) = random_model(6, 4, 2);
        let pose = Rigid::from_euler(0.2, 0.7, -0.1, Vector3::new(3.0, -2.0, 450.0));
        let plain = PinholeCamera::centred(500.0, 256, 256);
        let distorted = PinholeCamera {
            k1: -0.2,
            k2: 0.05,
            ..plain
        };
        let targets = vec![Vector2::new(128.0, 128.0); 6];
        let bounds = CoefficientBox::uniform(4, -1.0, 1.0).unwrap();
        for camera in [plain, distorted] {
            let frames = [LinearFrame {
                base: &base,
                basis: &basis,
                pose,
                camera,
                targets: &targets,
            }];
            let problem = CoefficientProblem {
                frames: &frames,
                bounds: &bounds,
                delta: 1.0,
                prior: None,
            };
            let c = [0.1, -0.4, 0.6, 0.2];
            let (_, jac) = problem.residuals_and_jacobian(&c).unwrap();
            let h = 1e-6;
            for k in 0..4 {
                let mut hi = c;
                let mut lo = c;
                hi[k] += h;
                lo[k] -= h;
                let num = (problem.residuals_and_jacobian(&hi).unwrap().0
                    - problem.residuals_and_jacobian(&lo).unwrap().0)
                    / (2.0 * h);
                assert!((num - jac.column(k)).amax() < 1e-5 * (1.0 + jac.column(k).amax()));
            }
        }
    }

    #[test]
    fn noise_free_coefficients_are_recovered_exactly() {
        let (base, basis) = random_model(20, 5, 4);
        let pose = Rigid::from_euler(-0.2, 0.9, 0.1, Vector3::new(0.0, 5.0, 500.0));
        let camera = PinholeCamera::centred(500.0, 256, 256);
        let truth = [0.3, -0.5, 0.8, 0.0, -0.9];
        let targets = project_all(&base, &basis, &truth, &pose, &camera);
        let frames = [LinearFrame {
            base: &base,
            basis: &basis,
            pose,
            camera,
            targets: &targets,
        }];
        let bounds = CoefficientBox::uniform(5, -1.0, 1.0).unwrap();
        let settings = LmSettings {
            max_iterations: 100,
            tolerance: 1e-16,
            lambda0: 1e-3,
        };
        let out = solve_coefficients(&frames, &bounds, &[0.0; 5], 2.0, None, &settings).unwrap();
        for (a, b) in out.state.iter().zip(&truth) {
            assert!((a - b).abs() < 1e-6, "{:?}", out.state);
        }
    }

    #[test]
    fn box_constraints_hold_on_adversarial_targets() {
        let (base, basis) = random_model(20, 5, 6);
        let pose = Rigid::from_euler(0.1, -0.4, 0.0, Vector3::new(0.0, 0.0, 500.0));
        let camera = PinholeCamera::centred(500.0, 256, 256);
        // targets made by coefficients far outside the box, plus a wild offset
        let targets: Vec<_> = project_all(&base, &basis, &[6.0, -9.0, 4.0, 12.0, -7.0], &pose, &camera)
            .into_iter()
            .map(|p| p + Vector2::new(40.0, -25.0))
            .collect();
        let frames = [LinearFrame {
            base: &base,
            basis: &basis,
            pose,
            camera,
            targets: &targets,
        }];
        let bounds =
            CoefficientBox::new(vec![0.0, -0.5, 0.0, -1.0, 0.2], vec![1.0, 0.5, 0.3, 1.0, 0.4]).unwrap();
        let settings = LmSettings {
            max_iterations: 200,
            tolerance: 1e-14,
            lambda0: 1e-3,
        };
        let init = [0.5, 0.0, 0.15, 0.0, 0.3];
        let out = solve_coefficients(&frames, &bounds, &init, 2.0, None, &settings).unwrap();
        assert!(bounds.contains(&out.state), "{:?}", out.state);
        let problem = CoefficientProblem {
            frames: &frames,
            bounds: &bounds,
            delta: 2.0,
            prior: None,
        };
        assert!(out.cost < problem.cost(&DVector::from_column_slice(&init)));
    }

    #[test]
    fn accumulated_normal_equations_equal_the_explicit_weighted_jacobian_products() {
        let (base, basis) = random_model(8, 3, 12);
        let (base2, basis2) = random_model(8, 3, 13);
        let camera = PinholeCamera::centred(500.0, 256, 256);
        let poses = [
            Rigid::from_euler(0.2, -0.3, 0.0, Vector3::new(1.0, 0.0, 480.0)),
            Rigid::from_euler(-0.1, 0.6, 0.1, Vector3::new(0.0, -4.0, 530.0)),
        ];
        let targets: Vec<Vector2<f64>> = (0..8)
            .map(|j| Vector2::new(80.0 + 13.0 * j as f64, 170.0 - 9.0 * j as f64))
            .collect();
        let frames = [
            LinearFrame {
                base: &base,
                basis: &basis,
                pose: poses[0],
                camera,
                targets: &targets,
            },
            LinearFrame {
                base: &base2,
                basis: &basis2,
                pose: poses[1],
                camera,
                targets: &targets,
            },
        ];
        let bounds = CoefficientBox::uniform(3, -1.0, 1.0).unwrap();
        let delta = 30.0;
        let problem = CoefficientProblem {
            frames: &frames,
            bounds: &bounds,
            delta,
            prior: None,
        };
        let c = [0.2, -0.6, 0.4];
        let x = DVector::from_column_slice(&c);
        let ne = problem.normal_equations(&x).unwrap();
        let (r, jac) = problem.residuals_and_jacobian(&c).unwrap();
        let w = DVector::from_fn(r.len(), |i, _| {
            let l = i / 2;
            huber_weight(r[2 * l].hypot(r[2 * l + 1]), delta)
        });
        assert!(w.min() < 1.0 && w.max() == 1.0, "weights {w}");
        let wm = DMatrix::from_diagonal(&w);
        let h = jac.transpose() * &wm * &jac;
        let g = jac.transpose() * &wm * &r;
        assert!((&ne.hessian - &h).amax() < 1e-10 * h.amax());
        assert!((&ne.gradient - &g).amax() < 1e-10 * (1.0 + g.amax()));
        assert!((ne.cost - problem.cost(&x)).abs() < 1e-9 * ne.cost);
    }
}
