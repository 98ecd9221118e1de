//! The identity shared by several frames (Eq. 4.13 / 4.18), solved jointly with every frame's
//! pose and expression.
//!
//! Eq. 4.13 as printed solves the identity with the frames' poses and expressions fixed, and
//! Algorithm 1 alternates it with the per-frame fits. That alternation converges slowly: with the
//! mean identity, each frame's expression absorbs part of the person's shape, and a fixed-pose
//! identity step only takes back a fraction of it per round (on 30 synthetic frames the neutral
//! mesh error still fell from 2.2 to 0.9 mm between round 3 and round 30, docs/fitting.md).
//! Here one LM solve moves `u`, every `(R_f, t_f)` and every `e_f` together. The normal matrix
//! is block-arrow shaped: each frame's `(6 + k)` block couples only to itself and to `u`, so the
//! step eliminates the frame blocks (a Schur complement onto the identity) and costs
//! `O(F (6 + k)^3 + n_id^3)` instead of a dense `(n_id + F (6 + k))^3` solve.

use super::camera::PinholeCamera;
use super::coeffs::{basis_times, CoefficientBox, CoefficientPrior, LinearFrame};
use super::core::LandmarkCore;
use super::huber::huber_loss;
use super::lm::{
    marquardt, minimise, LeastSquares, LmOutcome, LmSettings, Normal, NormalAccumulator, NormalSystem,
};
use super::rigid::Rigid;
use crate::{Error, Result};
use nalgebra::{DMatrix, DVector, Vector2, Vector3};
use rayon::prelude::*;

/// One frame of the identity solve: its landmarks and the model vertex each is associated with.
pub struct IdentityFrame<'a> {
    pub targets: &'a [Vector2<f64>],
    /// Local (landmark-candidate) vertex index of each landmark, see [`LandmarkCore::local`].
    pub locals: &'a [usize],
    pub camera: PinholeCamera,
}

/// The identity and, per frame, the pose and expression coefficients.
#[derive(Clone, Debug)]
pub struct MultiFrameState {
    pub identity: DVector<f64>,
    pub frames: Vec<(Rigid, DVector<f64>)>,
}

pub struct MultiFrameProblem<'a> {
    pub core: &'a LandmarkCore,
    pub frames: &'a [IdentityFrame<'a>],
    pub identity_box: &'a CoefficientBox,
    pub expression_box: &'a CoefficientBox,
    pub delta: f64,
    pub identity_prior: Option<&'a CoefficientPrior>,
    /// The same pull toward neutral on every frame's expression.
    pub expression_prior: Option<&'a CoefficientPrior>,
}

/// The block-arrow normal equations. Variables are ordered `[u | (w_0, t_0, e_0) | ...]`.
pub struct MultiFrameNormal {
    cost: f64,
    gradient: DVector<f64>,
    /// `n_id x n_id`, summed over frames, prior included.
    h_uu: DMatrix<f64>,
    /// Per frame, its `(6 + k) x (6 + k)` block.
    h_ff: Vec<DMatrix<f64>>,
    /// Per frame, its `(6 + k) x n_id` coupling to the identity.
    h_fu: Vec<DMatrix<f64>>,
}

impl MultiFrameNormal {
    /// The same system as one dense `H` and `g` (what the elimination in `damped_step` avoids
    /// forming; for checking it).
    pub fn to_dense(&self) -> Normal {
        let n_id = self.h_uu.nrows();
        let n = self.gradient.len();
        let mut h = DMatrix::zeros(n, n);
        h.view_mut((0, 0), (n_id, n_id)).copy_from(&self.h_uu);
        let mut offset = n_id;
        for (ff, fu) in self.h_ff.iter().zip(&self.h_fu) {
            let m = ff.nrows();
            h.view_mut((offset, offset), (m, m)).copy_from(ff);
            h.view_mut((offset, 0), (m, n_id)).copy_from(fu);
            h.view_mut((0, offset), (n_id, m)).copy_from(&fu.transpose());
            offset += m;
        }
        Normal {
            cost: self.cost,
            hessian: h,
            gradient: self.gradient.clone(),
        }
    }
}

impl NormalSystem for MultiFrameNormal {
    fn cost(&self) -> f64 {
        self.cost
    }

    fn gradient(&self) -> &DVector<f64> {
        &self.gradient
    }

    fn damped_step(&self, lambda: f64) -> Option<DVector<f64>> {
        let n_id = self.h_uu.nrows();
        let scale = self
            .h_ff
            .iter()
            .map(|h| h.diagonal().amax())
            .fold(self.h_uu.diagonal().amax(), f64::max)
            .max(1e-300);
        let damp = |h: &DMatrix<f64>| {
            let mut d = h.clone();
            for i in 0..d.nrows() {
                d[(i, i)] += lambda * marquardt(h[(i, i)], scale);
            }
            d
        };
        // per frame: X_f = A_f^-1 H_fu, y_f = A_f^-1 g_f, with A_f the damped frame block
        let mut s = damp(&self.h_uu);
        let mut r = self.gradient.rows(0, n_id).into_owned();
        let mut solved = Vec::with_capacity(self.h_ff.len());
        let mut offset = n_id;
        for (h_ff, h_fu) in self.h_ff.iter().zip(&self.h_fu) {
            let m = h_ff.nrows();
            let chol = damp(h_ff).cholesky()?;
            let x = chol.solve(h_fu);
            let y = chol.solve(&self.gradient.rows(offset, m));
            // the Schur complement onto u: S = H_uu - sum H_uf X_f, r = g_u - sum H_uf y_f
            s -= h_fu.transpose() * &x;
            r -= h_fu.transpose() * &y;
            solved.push((x, y));
            offset += m;
        }
        let du = -s.cholesky()?.solve(&r);
        let mut step = DVector::zeros(self.gradient.len());
        step.rows_mut(0, n_id).copy_from(&du);
        let mut offset = n_id;
        for (x, y) in solved {
            let m = y.nrows();
            // back-substitution: d_f = -(y_f + X_f d_u)
            step.rows_mut(offset, m).copy_from(&-(y + x * &du));
            offset += m;
        }
        Some(step)
    }
}

impl MultiFrameProblem<'_> {
    fn check(&self, state: &MultiFrameState) -> Result<()> {
        let (n_id, k) = (self.core.n_id(), self.core.n_exp());
        if self.frames.is_empty() {
            return Err(Error::numerical("identity fit", "no frames to fit"));
        }
        if state.identity.len() != n_id || self.identity_box.len() != n_id {
            return Err(Error::Dimension {
                context: "identity coefficients (state, box)".into(),
                expected: n_id,
                got: state.identity.len().min(self.identity_box.len()),
            });
        }
        if state.frames.len() != self.frames.len() {
            return Err(Error::Dimension {
                context: "per-frame poses and expressions".into(),
                expected: self.frames.len(),
                got: state.frames.len(),
            });
        }
        if self.expression_box.len() != k || state.frames.iter().any(|(_, e)| e.len() != k) {
            return Err(Error::Dimension {
                context: "expression coefficients (state, box)".into(),
                expected: k,
                got: self.expression_box.len(),
            });
        }
        for (name, p, n) in [
            ("identity prior", self.identity_prior, n_id),
            ("expression prior", self.expression_prior, k),
        ] {
            if let Some(p) = p.filter(|p| p.mean.len() != n || p.weights.len() != n) {
                return Err(Error::Dimension {
                    context: format!("{name} (mean, weights)"),
                    expected: n,
                    got: p.mean.len().min(p.weights.len()),
                });
            }
        }
        for f in self.frames {
            if f.locals.len() != f.targets.len() {
                return Err(Error::Dimension {
                    context: "identity frame (vertex per landmark)".into(),
                    expected: f.targets.len(),
                    got: f.locals.len(),
                });
            }
            if let Some(&l) = f.locals.iter().find(|&&l| l >= self.core.n_local()) {
                return Err(Error::invalid(
                    "landmark vertex",
                    l,
                    "not among the landmark candidates",
                ));
            }
        }
        Ok(())
    }

    fn prior_cost(&self, state: &MultiFrameState) -> f64 {
        let id = self
            .identity_prior
            .map_or(0.0, |p| p.cost(state.identity.as_slice()));
        let ex = self.expression_prior.map_or(0.0, |p| {
            state.frames.iter().map(|(_, e)| p.cost(e.as_slice())).sum()
        });
        id + ex
    }

    /// Frame `f`'s share of the normal equations (expression prior included, its box held).
    fn frame_system(&self, f: &IdentityFrame<'_>, u: &[f64], pose: &Rigid, e: &[f64]) -> Option<FrameSystem> {
        let (n_id, k) = (self.core.n_id(), self.core.n_exp());
        // the point is bilinear: d/de = C x2 u (Eq. 4.9), d/du = C x3 e (Eq. 4.13)
        let by_e = self.core.expression_basis(u, f.locals);
        let by_u = self.core.identity_basis(e, f.locals);
        let points = to_points(&basis_times(&by_e, e));
        let rows = by_e.nrows();
        let mut basis = DMatrix::zeros(rows, k + n_id);
        basis.as_mut_slice()[..rows * k].copy_from_slice(by_e.as_slice());
        basis.as_mut_slice()[rows * k..].copy_from_slice(by_u.as_slice());
        let zeros = vec![Vector3::zeros(); points.len()];
        let frame = LinearFrame {
            base: &zeros,
            basis: &basis,
            pose: *pose,
            camera: f.camera,
            targets: f.targets,
        };
        let mut acc = NormalAccumulator::new(6 + k + n_id);
        let mut cost = frame.accumulate_at(&points, self.delta, true, &mut acc)?;
        if let Some(p) = self.expression_prior {
            cost += p.cost(e);
            p.accumulate(e, 6, &mut acc);
        }
        let (mut h, mut g) = acc.finish();
        self.expression_box.hold_active(e, 6, &mut h, &mut g);
        let m = 6 + k;
        Some(FrameSystem {
            cost,
            h_ff: h.view((0, 0), (m, m)).into_owned(),
            h_fu: h.view((0, m), (m, n_id)).into_owned(),
            h_uu: h.view((m, m), (n_id, n_id)).into_owned(),
            g_f: g.rows(0, m).into_owned(),
            g_u: g.rows(m, n_id).into_owned(),
        })
    }
}

/// One frame's pose-and-expression block, its coupling to `u`, its share of `H_uu`, the matching
/// gradient parts and its cost.
struct FrameSystem {
    cost: f64,
    h_ff: DMatrix<f64>,
    h_fu: DMatrix<f64>,
    h_uu: DMatrix<f64>,
    g_f: DVector<f64>,
    g_u: DVector<f64>,
}

fn to_points(flat: &[f64]) -> Vec<Vector3<f64>> {
    flat.chunks_exact(3)
        .map(|p| Vector3::new(p[0], p[1], p[2]))
        .collect()
}

impl LeastSquares for MultiFrameProblem<'_> {
    type State = MultiFrameState;
    type Normal = MultiFrameNormal;

    fn normal_equations(&self, state: &MultiFrameState) -> Result<MultiFrameNormal> {
        let n_id = self.core.n_id();
        let u = state.identity.as_slice();
        let systems: Vec<_> = self
            .frames
            .par_iter()
            .zip(&state.frames)
            .map(|(f, (pose, e))| self.frame_system(f, u, pose, e.as_slice()))
            .collect::<Option<_>>()
            .ok_or_else(|| Error::numerical("identity fit", "a landmark lies behind the camera"))?;
        let m = 6 + self.core.n_exp();
        let mut cost = self.identity_prior.map_or(0.0, |p| p.cost(u));
        let mut h_uu = DMatrix::zeros(n_id, n_id);
        let mut gradient = DVector::zeros(n_id + m * self.frames.len());
        let (mut h_ff, mut h_fu) = (Vec::new(), Vec::new());
        for (i, f) in systems.into_iter().enumerate() {
            cost += f.cost;
            h_uu += f.h_uu;
            let mut gu = gradient.rows_mut(0, n_id);
            gu += f.g_u;
            gradient.rows_mut(n_id + i * m, m).copy_from(&f.g_f);
            h_ff.push(f.h_ff);
            h_fu.push(f.h_fu);
        }
        if let Some(p) = self.identity_prior {
            let mut acc = NormalAccumulator::new(n_id);
            p.accumulate(u, 0, &mut acc);
            let (h, g) = acc.finish();
            h_uu += h;
            let mut gu = gradient.rows_mut(0, n_id);
            gu += g;
        }
        let mut g_u = gradient.rows(0, n_id).into_owned();
        for q in self.identity_box.hold_active(u, 0, &mut h_uu, &mut g_u) {
            for fu in &mut h_fu {
                fu.column_mut(q).fill(0.0);
            }
        }
        gradient.rows_mut(0, n_id).copy_from(&g_u);
        Ok(MultiFrameNormal {
            cost,
            gradient,
            h_uu,
            h_ff,
            h_fu,
        })
    }

    fn cost(&self, state: &MultiFrameState) -> f64 {
        let u = state.identity.as_slice();
        let data: Option<f64> = self
            .frames
            .par_iter()
            .zip(&state.frames)
            .map(|(f, (pose, e))| {
                let by_e = self.core.expression_basis(u, f.locals);
                to_points(&basis_times(&by_e, e.as_slice()))
                    .iter()
                    .zip(f.targets)
                    .map(|(p, t)| {
                        f.camera
                            .project(&pose.apply(p))
                            .map(|px| huber_loss((px - t).norm(), self.delta))
                    })
                    .sum::<Option<f64>>()
            })
            .sum();
        data.map_or(f64::INFINITY, |d| d + self.prior_cost(state))
    }

    fn retract(&self, state: &MultiFrameState, delta: &DVector<f64>) -> MultiFrameState {
        let n_id = state.identity.len();
        let m = 6 + self.core.n_exp();
        let moved = &state.identity + delta.rows(0, n_id);
        let frames = state
            .frames
            .iter()
            .enumerate()
            .map(|(i, (pose, e))| {
                let d = delta.rows(n_id + i * m, m);
                let w = Vector3::new(d[0], d[1], d[2]);
                let t = Vector3::new(d[3], d[4], d[5]);
                let e = e + d.rows(6, m - 6);
                (
                    pose.perturbed(&w, &t),
                    DVector::from_vec(self.expression_box.project(e.as_slice())),
                )
            })
            .collect();
        MultiFrameState {
            identity: DVector::from_vec(self.identity_box.project(moved.as_slice())),
            frames,
        }
    }
}

/// Solve the identity shared by `problem.frames` together with their poses and expressions,
/// from `init` (projected into the boxes first).
pub fn solve_multiframe(
    problem: &MultiFrameProblem<'_>,
    init: MultiFrameState,
    settings: &LmSettings,
) -> Result<LmOutcome<MultiFrameState>> {
    problem.check(&init)?;
    let init = MultiFrameState {
        identity: DVector::from_vec(problem.identity_box.project(init.identity.as_slice())),
        frames: init
            .frames
            .into_iter()
            .map(|(pose, e)| {
                (
                    pose,
                    DVector::from_vec(problem.expression_box.project(e.as_slice())),
                )
            })
            .collect(),
    };
    minimise(problem, init, settings)
}
