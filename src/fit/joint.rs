//! Pose and expression solved jointly by LM (Sec. 5.2.1: "all parameters are solved jointly"),
//! the refinement after the pose / expression alternation: coordinate descent crawls along
//! directions where the two are coupled (a jaw drop against a pitch), the joint step does not.

use super::coeffs::{CoefficientBox, CoefficientPrior, CoefficientProblem, LinearFrame};
use super::lm::{minimise, LeastSquares, LmOutcome, LmSettings, Normal, NormalAccumulator};
use super::rigid::Rigid;
use crate::{Error, Result};
use nalgebra::{DVector, Vector3};

/// One frame's landmarks as `base + B c` (`B` the person-specific blendshapes of Eq. 4.9),
/// with the pose `(w, t)` and the coefficients `c` (kept in their box by projection) in one state.
pub struct JointProblem<'a> {
    pub frame: &'a LinearFrame<'a>,
    pub bounds: &'a CoefficientBox,
    pub delta: f64,
    pub prior: Option<&'a CoefficientPrior>,
}

impl JointProblem<'_> {
    fn with_pose<'b>(&'b self, pose: Rigid, frames: &'b [LinearFrame<'b>]) -> CoefficientProblem<'b> {
        debug_assert_eq!(frames[0].pose, pose);
        CoefficientProblem {
            frames,
            bounds: self.bounds,
            delta: self.delta,
            prior: self.prior,
        }
    }

    fn frame_at(&self, pose: Rigid) -> LinearFrame<'_> {
        LinearFrame { pose, ..*self.frame }
    }
}

impl LeastSquares for JointProblem<'_> {
    type State = (Rigid, DVector<f64>);
    type Normal = Normal;

    fn normal_equations(&self, (pose, c): &Self::State) -> Result<Normal> {
        let c = c.as_slice();
        let mut acc = NormalAccumulator::new(6 + c.len());
        let mut cost = self
            .frame_at(*pose)
            .accumulate(c, self.delta, true, &mut acc)
            .ok_or_else(|| {
                Error::numerical("pose and expression fit", "a landmark lies behind the camera")
            })?;
        if let Some(p) = self.prior {
            cost += p.cost(c);
            p.accumulate(c, 6, &mut acc);
        }
        let (mut hessian, mut gradient) = acc.finish();
        self.bounds.hold_active(c, 6, &mut hessian, &mut gradient);
        Ok(Normal {
            cost,
            hessian,
            gradient,
        })
    }

    fn cost(&self, (pose, c): &Self::State) -> f64 {
        let frames = [self.frame_at(*pose)];
        self.with_pose(*pose, &frames).cost(c)
    }

    fn retract(&self, (pose, c): &Self::State, delta: &DVector<f64>) -> Self::State {
        let w = Vector3::new(delta[0], delta[1], delta[2]);
        let t = Vector3::new(delta[3], delta[4], delta[5]);
        let moved = c + delta.rows(6, c.len());
        (
            pose.perturbed(&w, &t),
            DVector::from_vec(self.bounds.project(moved.as_slice())),
        )
    }
}

/// Refine pose and coefficients of `frame` together, starting from `frame.pose` and `init`.
pub fn refine_pose_and_coefficients(
    frame: &LinearFrame<'_>,
    bounds: &CoefficientBox,
    init: &[f64],
    delta: f64,
    prior: Option<&CoefficientPrior>,
    settings: &LmSettings,
) -> Result<LmOutcome<(Rigid, Vec<f64>)>> {
    if init.len() != bounds.len() {
        return Err(Error::Dimension {
            context: "initial coefficients".into(),
            expected: bounds.len(),
            got: init.len(),
        });
    }
    frame.check(bounds.len())?;
    let problem = JointProblem {
        frame,
        bounds,
        delta,
        prior,
    };
    let init = DVector::from_vec(bounds.project(init));
    let out = minimise(&problem, (frame.pose, init), settings)?;
    Ok(LmOutcome {
        state: (out.state.0, out.state.1.data.into()),
        cost: out.cost,
        iterations: out.iterations,
        converged: out.converged,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::fit::camera::PinholeCamera;
    use crate::fit::coeffs::tests::random_model;
    use crate::fit::huber::huber_weight;
    use crate::fit::pose::PoseProblem;
    use nalgebra::{DMatrix, Vector2};
    use rand::{Rng, SeedableRng};

    #[test]
    fn joint_jacobian_matches_central_differences() {
        let n = 7;
        let (base, basis) = random_model(n, 3, 21);
        let targets = vec![Vector2::new(120.0, 130.0); n];
        let camera = PinholeCamera {
            k1: -0.15,
            k2: 0.03,
            ..PinholeCamera::centred(500.0, 256, 256)
        };
        let pose = Rigid::from_euler(0.3, -0.6, 0.2, Vector3::new(2.0, 1.0, 480.0));
        let frame = LinearFrame {
            base: &base,
            basis: &basis,
            pose,
            camera,
            targets: &targets,
        };
        let bounds = CoefficientBox::uniform(3, -1.0, 1.0).unwrap();
        // delta large: every weight is 1, so J^T J and J^T r are plain and J can be read off
        let problem = JointProblem {
            frame: &frame,
            bounds: &bounds,
            delta: 1e9,
            prior: None,
        };
        let state = (pose, DVector::from_vec(vec![0.2, -0.3, 0.5]));
        let ne = problem.normal_equations(&state).unwrap();
        // the gradient of the cost equals J^T r: compare to central differences of the cost
        let h = 1e-6;
        for k in 0..9 {
            let mut d = DVector::zeros(9);
            d[k] = h;
            let hi = problem.cost(&problem.retract(&state, &d));
            d[k] = -h;
            let lo = problem.cost(&problem.retract(&state, &d));
            let num = (hi - lo) / (2.0 * h);
            assert!(
                (num - ne.gradient[k]).abs() < 1e-4 * (1.0 + num.abs()),
                "k={k}: {num} vs {}",
                ne.gradient[k]
            );
        }
    }

    #[test]
    fn accumulated_normal_equations_equal_the_explicit_weighted_jacobian_products() {
        let (n, k) = (9, 4);
        let (base, basis) = random_model(n, k, 33);
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(34);
        let camera = PinholeCamera {
            k1: -0.12,
            k2: 0.02,
            ..PinholeCamera::centred(500.0, 256, 256)
        };
        let pose = Rigid::from_euler(-0.2, 0.5, 0.1, Vector3::new(-3.0, 2.0, 520.0));
        // targets scattered so that some landmarks fall outside delta and get IRLS weights < 1
        let targets: Vec<Vector2<f64>> = (0..n)
            .map(|_| Vector2::new(rng.gen_range(60.0..200.0), rng.gen_range(60.0..200.0)))
            .collect();
        let frame = LinearFrame {
            base: &base,
            basis: &basis,
            pose,
            camera,
            targets: &targets,
        };
        let bounds = CoefficientBox::new(vec![-1.0, -0.5, 0.0, -2.0], vec![1.0, 0.5, 1.0, 1.0]).unwrap();
        let prior = CoefficientPrior {
            mean: vec![0.1, 0.0, 0.5, -0.5],
            weights: vec![3.0, 0.5, 1.0, 2.0],
        };
        let delta = 40.0;
        let problem = JointProblem {
            frame: &frame,
            bounds: &bounds,
            delta,
            prior: Some(&prior),
        };
        let cvals = [0.3, -0.2, 0.7, 0.4];
        let x = DVector::from_column_slice(&cvals);
        let ne = problem.normal_equations(&(pose, x.clone())).unwrap();

        // the explicit 2n x (6 + k) Jacobian, then J^T W J and J^T W r
        let frames = [LinearFrame { pose, ..frame }];
        let coeff = CoefficientProblem {
            frames: &frames,
            bounds: &bounds,
            delta,
            prior: None,
        };
        let (r, jc) = coeff.residuals_and_jacobian(&cvals).unwrap();
        let points: Vec<Vector3<f64>> = (0..n).map(|j| frame.point(j, &cvals)).collect();
        let pp = PoseProblem {
            points: &points,
            targets: &targets,
            camera: &camera,
            delta,
        };
        let mut jac = DMatrix::zeros(2 * n, 6 + k);
        let mut w = DMatrix::zeros(2 * n, 2 * n);
        let mut n_down = 0;
        for j in 0..n {
            let (_, jp) = pp.landmark_jacobian(&pose, j).unwrap();
            let wj = huber_weight((r[2 * j]).hypot(r[2 * j + 1]), delta);
            n_down += usize::from(wj < 1.0);
            for row in 0..2 {
                w[(2 * j + row, 2 * j + row)] = wj;
                for col in 0..6 {
                    jac[(2 * j + row, col)] = jp[(row, col)];
                }
                for col in 0..k {
                    jac[(2 * j + row, 6 + col)] = jc[(2 * j + row, col)];
                }
            }
        }
        assert!(n_down > 0 && n_down < n, "{n_down} landmarks down-weighted");
        let mut h = jac.transpose() * &w * &jac;
        let mut g = jac.transpose() * &w * &r;
        for i in 0..k {
            h[(6 + i, 6 + i)] += prior.weights[i];
            g[6 + i] += prior.weights[i] * (cvals[i] - prior.mean[i]);
        }
        assert!(
            (&ne.hessian - &h).amax() < 1e-10 * h.amax(),
            "{} vs {h}",
            ne.hessian
        );
        assert!((&ne.gradient - &g).amax() < 1e-10 * (1.0 + g.amax()));
        assert!((ne.cost - problem.cost(&(pose, x))).abs() < 1e-9 * ne.cost);
    }
}
