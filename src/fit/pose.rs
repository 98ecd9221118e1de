//! Pose refinement: Levenberg-Marquardt on the Huber loss of the reprojection error
//! (Eq. 4.7-4.8, 5.2-5.3), with the rotation updated as `R = R0 exp([w]x)` (Eq. 4.5).

use super::camera::PinholeCamera;
use super::huber::{huber_loss, huber_weight};
use super::lm::{minimise, LeastSquares, LmOutcome, LmSettings, Normal};
use super::rigid::{skew, Rigid};
use crate::{Error, Result};
use nalgebra::{DMatrix, DVector, Matrix2x3, Matrix2x6, Matrix6, Vector2, Vector3, Vector6};

/// The pose problem on fixed 3D points: residual `project(R X_j + t) - L_j` per landmark.
pub struct PoseProblem<'a> {
    pub points: &'a [Vector3<f64>],
    pub targets: &'a [Vector2<f64>],
    pub camera: &'a PinholeCamera,
    /// Huber threshold in pixels; infinite for plain least squares.
    pub delta: f64,
}

impl PoseProblem<'_> {
    /// The 2x6 Jacobian of landmark `j`'s pixel with respect to `(w, t)` at `w = 0`, and its residual.
    pub fn landmark_jacobian(&self, pose: &Rigid, j: usize) -> Option<(Vector2<f64>, Matrix2x6<f64>)> {
        let x_cam = pose.apply(&self.points[j]);
        let (pixel, jp) = self.camera.project_with_jacobian(&x_cam)?;
        // d(R exp([w]x) X)/dw at w = 0 is -R [X]x
        let d_rot: Matrix2x3<f64> = -(jp * pose.rotation * skew(&self.points[j]));
        let mut jac = Matrix2x6::zeros();
        jac.fixed_view_mut::<2, 3>(0, 0).copy_from(&d_rot);
        jac.fixed_view_mut::<2, 3>(0, 3).copy_from(&jp);
        Some((pixel - self.targets[j], jac))
    }
}

impl LeastSquares for PoseProblem<'_> {
    type State = Rigid;
    type Normal = Normal;

    fn normal_equations(&self, pose: &Rigid) -> Result<Normal> {
        // fixed-size accumulation: the 6x6 system stays on the stack
        let mut hessian = Matrix6::zeros();
        let mut gradient = Vector6::zeros();
        let mut cost = 0.0;
        for j in 0..self.points.len() {
            let (r, jac) = self.landmark_jacobian(pose, j).ok_or_else(|| {
                Error::numerical("pose fit", format!("landmark {j} lies behind the camera"))
            })?;
            let a = r.norm();
            cost += huber_loss(a, self.delta);
            let w = huber_weight(a, self.delta);
            let jw = jac * w;
            hessian += jw.transpose() * jac;
            gradient += jw.transpose() * r;
        }
        Ok(Normal {
            cost,
            hessian: DMatrix::from_column_slice(6, 6, hessian.as_slice()),
            gradient: DVector::from_column_slice(gradient.as_slice()),
        })
    }

    fn cost(&self, pose: &Rigid) -> f64 {
        let mut cost = 0.0;
        for (p, l) in self.points.iter().zip(self.targets) {
            match self.camera.project(&pose.apply(p)) {
                Some(px) => cost += huber_loss((px - l).norm(), self.delta),
                None => return f64::INFINITY,
            }
        }
        cost
    }

    fn retract(&self, pose: &Rigid, delta: &DVector<f64>) -> Rigid {
        pose.perturbed(
            &Vector3::new(delta[0], delta[1], delta[2]),
            &Vector3::new(delta[3], delta[4], delta[5]),
        )
    }
}

/// Refine `init` so the points project onto the targets under the Huber loss with `delta`.
pub fn refine_pose(
    points: &[Vector3<f64>],
    targets: &[Vector2<f64>],
    camera: &PinholeCamera,
    init: Rigid,
    delta: f64,
    settings: &LmSettings,
) -> Result<LmOutcome<Rigid>> {
    if points.len() != targets.len() {
        return Err(Error::Dimension {
            context: "pose fit".into(),
            expected: points.len(),
            got: targets.len(),
        });
    }
    let problem = PoseProblem {
        points,
        targets,
        camera,
        delta,
    };
    minimise(&problem, init, settings)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::fit::rigid::rotation_angle_between;
    use rand::{Rng, SeedableRng};

    fn cloud(n: usize, seed: u64) -> Vec<Vector3<f64>> {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        (0..n)
            .map(|_| {
                Vector3::new(
                    rng.gen_range(-70.0..70.0),
                    rng.gen_range(-90.0..90.0),
                    rng.gen_range(-40.0..40.0),
                )
            })
            .collect()
    }

    #[test]
    fn pose_jacobian_matches_central_differences_with_and_without_distortion() {
        let pts = cloud(5, 9);
        let targets = vec![Vector2::new(100.0, 120.0); 5];
        let plain = PinholeCamera::centred(480.0, 256, 256);
        let distorted = PinholeCamera {
            k1: -0.25,
            k2: 0.1,
            ..plain
        };
        let pose = Rigid::from_euler(-0.3, 0.8, 0.1, Vector3::new(5.0, 3.0, 420.0));
        for camera in [plain, distorted] {
            let problem = PoseProblem {
                points: &pts,
                targets: &targets,
                camera: &camera,
                delta: 1.0,
            };
            for j in 0..pts.len() {
                let (r0, jac) = problem.landmark_jacobian(&pose, j).unwrap();
                let h = 1e-6;
                for k in 0..6 {
                    let mut d = DVector::zeros(6);
                    d[k] = h;
                    let hi = problem
                        .landmark_jacobian(&problem.retract(&pose, &d), j)
                        .unwrap()
                        .0;
                    d[k] = -h;
                    let lo = problem
                        .landmark_jacobian(&problem.retract(&pose, &d), j)
                        .unwrap()
                        .0;
                    let num = (hi - lo) / (2.0 * h);
                    let col = jac.column(k);
                    assert!(
                        (num - col).norm() < 1e-5 * (1.0 + col.norm()),
                        "k={k}: {num} vs {col} (r0 {r0})"
                    );
                }
            }
        }
    }

    #[test]
    fn lm_recovers_the_pose_from_a_perturbed_start() {
        let pts = cloud(30, 11);
        let camera = PinholeCamera {
            k1: 0.05,
            ..PinholeCamera::centred(500.0, 256, 256)
        };
        let truth = Rigid::from_euler(0.4, -1.0, 0.25, Vector3::new(-10.0, 6.0, 600.0));
        let targets: Vec<_> = pts
            .iter()
            .map(|p| camera.project(&truth.apply(p)).unwrap())
            .collect();
        let init = truth.perturbed(&Vector3::new(0.2, -0.15, 0.1), &Vector3::new(15.0, -10.0, 60.0));
        let settings = LmSettings {
            max_iterations: 50,
            tolerance: 1e-14,
            lambda0: 1e-3,
        };
        let out = refine_pose(&pts, &targets, &camera, init, 2.0, &settings).unwrap();
        assert!(rotation_angle_between(&out.state.rotation, &truth.rotation) < 1e-8);
        assert!((out.state.translation - truth.translation).norm() < 1e-5);
    }
}
