//! The landmark fitter: one frame (DLT, then pose / expression alternation with contour
//! re-association) and a sequence (Algorithm 1: identity and focal length over well-fitting,
//! distinctive frames, then the per-frame fits again).

use super::camera::PinholeCamera;
use super::coeffs::{solve_coefficients, CoefficientBox, CoefficientPrior, LinearFrame};
use super::core::{LandmarkCore, PersonBlendshapes};
use super::dlt::dlt_pose;
use super::focal::{solve_focal, FocalObservation};
use super::huber::huber_weight;
use super::joint::refine_pose_and_coefficients;
use super::multiframe::{solve_multiframe, IdentityFrame, MultiFrameProblem, MultiFrameState};
use super::params::{FitParams, FitSpec};
use super::pose::refine_pose;
use super::rigid::{exp_so3, Rigid};
use super::smooth::dct_smooth;
use crate::face3d::{sample_contour, FaceModel, Pose};
use crate::stats::median;
use crate::{Error, Result, Shape};
use nalgebra::{DVector, Rotation3, Vector2, Vector3};
use rayon::prelude::*;

/// Joint pose + expression solves at most, each followed by a contour re-association; the loop
/// ends early once the association no longer changes. With one alternation before them, a third
/// round settles the contour that the second still moved at large yaw; more rounds chased the
/// contour of outlier-heavy frames and cost accuracy (docs/fitting.md).
const JOINT_ROUNDS: usize = 3;

/// The fitted parameters of one frame.
#[derive(Clone, Debug, PartialEq)]
pub struct FitResult {
    pub pose: Rigid,
    pub expression: Vec<f64>,
    pub identity: Vec<f64>,
    /// The camera used (its `fx` is the focal length).
    pub camera: PinholeCamera,
    /// The mesh vertex each landmark was associated with at the end.
    pub landmark_vertices: Vec<usize>,
    /// Reprojection distance of every landmark, pixels.
    pub residuals: Vec<f64>,
    /// LM steps taken over all solves.
    pub iterations: usize,
    /// Every solve of the last alternation stopped on its tolerance.
    pub converged: bool,
}

impl FitResult {
    pub fn focal(&self) -> f64 {
        self.camera.fx
    }

    pub fn mean_residual(&self) -> f64 {
        self.residuals.iter().sum::<f64>() / self.residuals.len().max(1) as f64
    }

    pub fn rms_residual(&self) -> f64 {
        (self.residuals.iter().map(|r| r * r).sum::<f64>() / self.residuals.len().max(1) as f64).sqrt()
    }

    /// The pose in face3d's vocabulary (for mesh output and Euler angles).
    pub fn face3d_pose(&self) -> Pose {
        let r = self.pose.rotation.map(|v| v as f32);
        let t = self.pose.translation.map(|v| v as f32);
        Pose::new(Rotation3::from_matrix_unchecked(r), t)
    }
}

/// The identity shared by several frames and each frame's jointly refined pose and expression.
#[derive(Clone, Debug)]
pub struct IdentityFit {
    pub identity: Vec<f64>,
    pub frames: Vec<(Rigid, Vec<f64>)>,
    /// The robust multi-frame cost at the solution (Huber reprojection plus priors).
    pub cost: f64,
}

/// The focal length chosen by [`LandmarkFitter::solve_focal_profile`], with the identity fit
/// at that focal length and every focal length tried with its cost.
#[derive(Clone, Debug)]
pub struct FocalProfile {
    pub focal: f64,
    pub fit: IdentityFit,
    /// (focal length, joint cost), in the order tried.
    pub samples: Vec<(f64, f64)>,
}

/// Focal lengths tried: a log-spaced grid over `[lower, upper]` x the starting focal length,
/// then golden-section steps around the best grid point.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FocalSearch {
    pub lower: f64,
    pub upper: f64,
    pub grid: usize,
    pub refinements: usize,
}

impl Default for FocalSearch {
    fn default() -> Self {
        // a 45 degree start covers fields of view from about 16 to 100 degrees
        FocalSearch {
            lower: 0.4,
            upper: 3.0,
            grid: 9,
            refinements: 8,
        }
    }
}

/// The result of a sequence fit.
#[derive(Clone, Debug)]
pub struct SequenceFit {
    /// Per input frame; `None` where the frame could not be fitted.
    pub frames: Vec<Option<FitResult>>,
    pub identity: Vec<f64>,
    pub camera: PinholeCamera,
    /// Frames that entered the last identity solve.
    pub identity_frames: Vec<usize>,
}

/// Fits a face model to 2D landmarks; holds the model and a validated spec, only predicts.
pub struct LandmarkFitter {
    model: FaceModel,
    core: LandmarkCore,
    expression_box: CoefficientBox,
    /// Landmark vertices of the mean face seen frontally: the fixed contour used when
    /// re-association is off.
    frontal_vertices: Vec<usize>,
    spec: FitSpec,
}

impl LandmarkFitter {
    pub fn new(model: FaceModel, params: &FitParams) -> Result<Self> {
        let spec = params.check()?;
        let core = LandmarkCore::from_model(&model)?;
        let expression_box = match spec.params.expression_bounds {
            Some([l, u]) => CoefficientBox::uniform(core.n_exp(), l, u)?,
            None => core.expression_box.clone(),
        };
        if model.landmarks.inner.len() < 6 {
            return Err(Error::invalid(
                "landmark map",
                model.landmarks.inner.len(),
                "needs at least 6 inner (fixed-vertex) landmarks for the DLT",
            ));
        }
        let frontal = Rigid {
            rotation: nalgebra::Matrix3::identity(),
            translation: Vector3::new(0.0, 0.0, 1000.0),
        };
        let mut fitter = LandmarkFitter {
            model,
            core,
            expression_box,
            frontal_vertices: Vec::new(),
            spec,
        };
        let camera = PinholeCamera {
            fx: 1000.0,
            fy: 1000.0,
            cx: 0.0,
            cy: 0.0,
            k1: 0.0,
            k2: 0.0,
        };
        fitter.frontal_vertices = fitter.associate(
            &frontal,
            &fitter.core.mean_identity,
            &fitter.core.neutral_expression,
            &camera,
        );
        Ok(fitter)
    }

    /// The same fitter with another identity prior weight (checked like the fit config's).
    pub fn with_identity_prior(mut self, weight: f64) -> Result<Self> {
        let params = FitParams {
            identity_prior: weight,
            ..self.spec.params.clone()
        };
        self.spec = params.check()?;
        Ok(self)
    }

    pub fn model(&self) -> &FaceModel {
        &self.model
    }

    pub fn spec(&self) -> &FitSpec {
        &self.spec
    }

    pub fn core(&self) -> &LandmarkCore {
        &self.core
    }

    pub fn n_landmarks(&self) -> usize {
        self.model.landmarks.n_landmarks
    }

    pub fn expression_box(&self) -> &CoefficientBox {
        &self.expression_box
    }

    fn targets(&self, shape: &Shape) -> Result<Vec<Vector2<f64>>> {
        if shape.len() != self.n_landmarks() {
            return Err(Error::Dimension {
                context: "landmarks to fit (the model's landmark scheme)".into(),
                expected: self.n_landmarks(),
                got: shape.len(),
            });
        }
        if !shape.is_finite() {
            return Err(Error::numerical(
                "landmark fit",
                "landmarks contain NaN or infinity",
            ));
        }
        Ok(shape
            .points()
            .map(|p| Vector2::new(p[0] as f64, p[1] as f64))
            .collect())
    }

    fn locals(&self, vertices: &[usize]) -> Result<Vec<usize>> {
        vertices
            .iter()
            .map(|&v| {
                self.core
                    .local(v)
                    .ok_or_else(|| Error::invalid("landmark vertex", v, "not among the landmark candidates"))
            })
            .collect()
    }

    /// Landmark -> mesh vertex for the current parameters: the inner landmarks are fixed, the
    /// contour ones follow the convex hull of the projected contour rows (Fig. 4.1).
    pub fn associate(&self, pose: &Rigid, u: &[f64], e: &[f64], camera: &PinholeCamera) -> Vec<usize> {
        self.associate_person(pose, &self.core.person(u), e, camera)
    }

    fn associate_person(
        &self,
        pose: &Rigid,
        person: &PersonBlendshapes,
        e: &[f64],
        camera: &PinholeCamera,
    ) -> Vec<usize> {
        let px = self.candidate_pixels(pose, person, e, camera);
        self.model.landmarks.vertices_for(|v| self.pixel_of(&px, v))
    }

    /// The pixel of every landmark candidate (local vertex order) for the current parameters;
    /// NaN where a vertex cannot be projected, all NaN for a caller's mismatched expression.
    fn candidate_pixels(
        &self,
        pose: &Rigid,
        person: &PersonBlendshapes,
        e: &[f64],
        camera: &PinholeCamera,
    ) -> Vec<[f32; 2]> {
        if e.len() != person.basis.ncols() {
            return vec![[f32::NAN; 2]; self.core.n_local()];
        }
        person
            .points(e)
            .as_slice()
            .chunks_exact(3)
            .map(|p| {
                camera
                    .project(&pose.apply(&Vector3::new(p[0], p[1], p[2])))
                    .map_or([f32::NAN; 2], |q| [q.x as f32, q.y as f32])
            })
            .collect()
    }

    fn pixel_of(&self, px: &[[f32; 2]], v: usize) -> [f32; 2] {
        self.core
            .local(v)
            .and_then(|l| px.get(l).copied())
            .unwrap_or([f32::NAN; 2])
    }

    /// [`associate_person`](Self::associate_person), then each contour landmark moved to the
    /// silhouette point nearest its target within about one landmark spacing of its arc-length
    /// position (on an 8x denser hull sampling).
    fn associate_to_targets(
        &self,
        pose: &Rigid,
        person: &PersonBlendshapes,
        e: &[f64],
        camera: &PinholeCamera,
        targets: &[Vector2<f64>],
    ) -> Vec<usize> {
        const DENSE: usize = 8;
        let px = self.candidate_pixels(pose, person, e, camera);
        let lm = &self.model.landmarks;
        let mut out = lm.vertices_for(|v| self.pixel_of(&px, v));
        let n = lm.contour_landmarks.len();
        if n < 2 {
            return out;
        }
        let dense = sample_contour(&lm.contour_rows, |v| self.pixel_of(&px, v), DENSE * (n - 1) + 1);
        for (k, &l) in lm.contour_landmarks.iter().enumerate() {
            let (lo, hi) = (
                (DENSE * k).saturating_sub(DENSE),
                (DENSE * k + DENSE).min(dense.len().saturating_sub(1)),
            );
            let t = [targets[l].x as f32, targets[l].y as f32];
            let best = dense
                .get(lo..=hi)
                .unwrap_or(&[])
                .iter()
                .map(|&v| (v, self.pixel_of(&px, v)))
                .filter(|(_, p)| p[0].is_finite() && p[1].is_finite())
                .min_by(|a, b| dist2(a.1, t).total_cmp(&dist2(b.1, t)));
            if let Some((v, _)) = best {
                out[l] = v;
            }
        }
        out
    }

    fn prior(
        &self,
        mean: &[f64],
        bounds: &CoefficientBox,
        weight: f64,
        n_residuals: usize,
    ) -> Option<CoefficientPrior> {
        // per knob, normalised by its half-range so the weight means "pixels^2 per full swing"
        (weight > 0.0).then(|| CoefficientPrior {
            mean: mean.to_vec(),
            weights: bounds
                .lower()
                .iter()
                .zip(bounds.upper())
                .map(|(l, u)| weight * n_residuals as f64 / (0.5 * (u - l)).powi(2))
                .collect(),
        })
    }

    /// Fit pose and expression to one frame with the identity fixed (`None`: the mean identity).
    /// `init` warm-starts from a previous frame's result (tracking).
    pub fn fit_frame(
        &self,
        landmarks: &Shape,
        camera: &PinholeCamera,
        identity: Option<&[f64]>,
        init: Option<&FitResult>,
    ) -> Result<FitResult> {
        let u: Vec<f64> = identity.map_or_else(|| self.core.mean_identity.clone(), <[f64]>::to_vec);
        if u.len() != self.core.n_id() {
            return Err(Error::Dimension {
                context: "identity coefficients".into(),
                expected: self.core.n_id(),
                got: u.len(),
            });
        }
        let person = self.core.person(&u);
        self.fit_frame_person(landmarks, camera, &u, &person, init)
    }

    /// `fit_frame` with the person's blendshapes `C ×2 u` computed once by
    /// [`LandmarkCore::person`] (tracking a known person: the per-frame cost).
    pub fn fit_frame_person(
        &self,
        landmarks: &Shape,
        camera: &PinholeCamera,
        identity: &[f64],
        person: &PersonBlendshapes,
        init: Option<&FitResult>,
    ) -> Result<FitResult> {
        let targets = self.targets(landmarks)?;
        let (rows, cols) = person.basis.shape();
        if rows != 3 * self.core.n_local() || cols != self.core.n_exp() {
            return Err(Error::Dimension {
                context: "person blendshapes (3 x landmark candidates rows, expression columns)".into(),
                expected: 3 * self.core.n_local(),
                got: rows,
            });
        }
        if let Some(r) = init.filter(|r| r.expression.len() != self.core.n_exp()) {
            return Err(Error::Dimension {
                context: "warm-start expression coefficients".into(),
                expected: self.core.n_exp(),
                got: r.expression.len(),
            });
        }
        let p = &self.spec.params;
        let delta = p.huber_delta;
        let u = identity.to_vec();
        let mut e = init.map_or_else(|| self.core.neutral_expression.clone(), |r| r.expression.clone());
        let prior = self.prior(
            &self.core.neutral_expression,
            &self.expression_box,
            p.expression_prior,
            targets.len(),
        );
        let mut iterations = 0;
        let mut pose = match init {
            Some(r) => r.pose,
            None => {
                // cold start on the fixed-vertex landmarks only: a contour associated at a poor
                // pose slides along the hull and can hold the fit in a wrong minimum
                let inner = &self.model.landmarks.inner;
                let locals = self.locals(&inner.iter().map(|&(_, v)| v).collect::<Vec<_>>())?;
                let px: Vec<Vector2<f64>> = inner.iter().map(|&(l, _)| targets[l]).collect();
                let points = landmark_points(person, &e, &locals);
                let pose0 = dlt_pose(&points, &px, camera)?;
                let basis = person.rows(&locals);
                let base = vec![Vector3::zeros(); px.len()];
                let frame = LinearFrame {
                    base: &base,
                    basis: &basis,
                    pose: pose0,
                    camera: *camera,
                    targets: &px,
                };
                let fit = refine_pose_and_coefficients(
                    &frame,
                    &self.expression_box,
                    &e,
                    delta,
                    prior.as_ref(),
                    &self.spec.pose_lm,
                )?;
                iterations += fit.iterations;
                e = fit.state.1;
                fit.state.0
            }
        };
        let mut vertices = if p.contour_reassociation {
            self.associate_person(&pose, person, &e, camera)
        } else {
            self.frontal_vertices.clone()
        };
        // without alternation or joint rounds, the final pose step alone decides
        let mut converged = true;
        let zeros = vec![Vector3::zeros(); targets.len()];
        for _ in 0..p.n_alternations {
            let pts = landmark_points(person, &e, &self.locals(&vertices)?);
            let fit = refine_pose(&pts, &targets, camera, pose, delta, &self.spec.pose_lm)?;
            pose = fit.state;
            iterations += fit.iterations;
            if p.contour_reassociation {
                vertices = self.associate_person(&pose, person, &e, camera);
            }
            let basis = person.rows(&self.locals(&vertices)?);
            let frame = [LinearFrame {
                base: &zeros,
                basis: &basis,
                pose,
                camera: *camera,
                targets: &targets,
            }];
            let ex = solve_coefficients(
                &frame,
                &self.expression_box,
                &e,
                delta,
                prior.as_ref(),
                &self.spec.expression_lm,
            )?;
            e = ex.state;
            iterations += ex.iterations;
            converged = fit.converged && ex.converged;
            if p.contour_reassociation {
                vertices = self.associate_person(&pose, person, &e, camera);
            }
        }
        if p.joint_refinement {
            // refit until the contour found after a joint step is the one it was fitted with
            for _ in 0..JOINT_ROUNDS {
                let basis = person.rows(&self.locals(&vertices)?);
                let frame = LinearFrame {
                    base: &zeros,
                    basis: &basis,
                    pose,
                    camera: *camera,
                    targets: &targets,
                };
                let fit = refine_pose_and_coefficients(
                    &frame,
                    &self.expression_box,
                    &e,
                    delta,
                    prior.as_ref(),
                    &self.spec.pose_lm,
                )?;
                (pose, e) = fit.state;
                iterations += fit.iterations;
                converged = fit.converged;
                if !p.contour_reassociation {
                    break;
                }
                let next = if p.contour_snap {
                    self.associate_to_targets(&pose, person, &e, camera, &targets)
                } else {
                    self.associate_person(&pose, person, &e, camera)
                };
                if next == vertices {
                    break;
                }
                vertices = next;
            }
        } else {
            // a last pose step so the pose matches the final expression and contour
            let pts = landmark_points(person, &e, &self.locals(&vertices)?);
            let fit = refine_pose(&pts, &targets, camera, pose, delta, &self.spec.pose_lm)?;
            pose = fit.state;
            iterations += fit.iterations;
            converged &= fit.converged;
        }
        let residuals = self.residuals(&pose, person, &e, &vertices, camera, &targets)?;
        Ok(FitResult {
            pose,
            expression: e,
            identity: u,
            camera: *camera,
            landmark_vertices: vertices,
            residuals,
            iterations,
            converged,
        })
    }

    fn residuals(
        &self,
        pose: &Rigid,
        person: &PersonBlendshapes,
        e: &[f64],
        vertices: &[usize],
        camera: &PinholeCamera,
        targets: &[Vector2<f64>],
    ) -> Result<Vec<f64>> {
        landmark_points(person, e, &self.locals(vertices)?)
            .iter()
            .zip(targets)
            .map(|(p, t)| {
                camera
                    .project(&pose.apply(p))
                    .map(|px| (px - t).norm())
                    .ok_or_else(|| {
                        Error::numerical("landmark fit", "a fitted landmark lies behind the camera")
                    })
            })
            .collect()
    }

    /// The landmarks of a fitted face at `pose` / `expression` under `camera` (the landmark
    /// vertices re-associated there, so the contour follows the silhouette): what a tracker
    /// reports after smoothing the fitted parameters.
    pub fn project_landmarks(
        &self,
        person: &PersonBlendshapes,
        pose: &Rigid,
        expression: &[f64],
        camera: &PinholeCamera,
    ) -> Result<Shape> {
        let vertices = self.associate_person(pose, person, expression, camera);
        let points = landmark_points(person, expression, &self.locals(&vertices)?);
        let mut flat = Vec::with_capacity(2 * points.len());
        for p in &points {
            let px = camera.project(&pose.apply(p)).ok_or_else(|| {
                Error::numerical("landmark projection", "a landmark lies behind the camera")
            })?;
            flat.push(px.x as f32);
            flat.push(px.y as f32);
        }
        Shape::from_flat(flat).ok_or_else(|| Error::numerical("landmark projection", "odd coordinate count"))
    }

    /// Eq. 4.13 / 4.18: the identity shared by `frames`, solved together with their poses and
    /// expressions (started from the fits; contour associations kept), see [`super::multiframe`].
    pub fn solve_identity(&self, frames: &[(&FitResult, &Shape)], init: &[f64]) -> Result<Vec<f64>> {
        Ok(self.solve_identity_jointly(frames, init)?.identity)
    }

    /// [`LandmarkFitter::solve_identity`] that also returns each frame's refined pose and
    /// expression.
    pub fn solve_identity_jointly(
        &self,
        frames: &[(&FitResult, &Shape)],
        init: &[f64],
    ) -> Result<IdentityFit> {
        let p = &self.spec.params;
        let mut data = Vec::with_capacity(frames.len());
        for (r, shape) in frames {
            data.push((self.targets(shape)?, self.locals(&r.landmark_vertices)?));
        }
        let views: Vec<IdentityFrame<'_>> = data
            .iter()
            .zip(frames)
            .map(|((targets, locals), (r, _))| IdentityFrame {
                targets,
                locals,
                camera: r.camera,
            })
            .collect();
        let identity_prior = self.prior(
            &self.core.mean_identity,
            &self.core.identity_box,
            p.identity_prior,
            self.n_landmarks() * frames.len(),
        );
        let expression_prior = self.prior(
            &self.core.neutral_expression,
            &self.expression_box,
            p.expression_prior,
            self.n_landmarks(),
        );
        let problem = MultiFrameProblem {
            core: &self.core,
            frames: &views,
            identity_box: &self.core.identity_box,
            expression_box: &self.expression_box,
            delta: p.huber_delta,
            identity_prior: identity_prior.as_ref(),
            expression_prior: expression_prior.as_ref(),
        };
        let init = MultiFrameState {
            identity: DVector::from_column_slice(init),
            frames: frames
                .iter()
                .map(|(r, _)| (r.pose, DVector::from_column_slice(&r.expression)))
                .collect(),
        };
        let out = solve_multiframe(&problem, init, &self.spec.identity_lm)?;
        Ok(IdentityFit {
            cost: out.cost,
            identity: out.state.identity.as_slice().to_vec(),
            frames: out
                .state
                .frames
                .into_iter()
                .map(|(pose, e)| (pose, e.as_slice().to_vec()))
                .collect(),
        })
    }

    /// Eq. 4.13 / 4.18 as printed: the identity shared by `frames` with their poses and
    /// expressions fixed (one Huber LM over `u` alone).
    pub fn solve_identity_fixed_pose(
        &self,
        frames: &[(&FitResult, &Shape)],
        init: &[f64],
    ) -> Result<Vec<f64>> {
        let p = &self.spec.params;
        let mut data = Vec::with_capacity(frames.len());
        for (r, shape) in frames {
            let targets = self.targets(shape)?;
            let basis = self
                .core
                .identity_basis(&r.expression, &self.locals(&r.landmark_vertices)?);
            data.push((targets, basis, r.pose, r.camera));
        }
        let zeros = vec![Vector3::zeros(); self.n_landmarks()];
        let linear: Vec<LinearFrame<'_>> = data
            .iter()
            .map(|(targets, basis, pose, camera)| LinearFrame {
                base: &zeros,
                basis,
                pose: *pose,
                camera: *camera,
                targets,
            })
            .collect();
        let n_residuals = self.n_landmarks() * frames.len();
        let prior = self.prior(
            &self.core.mean_identity,
            &self.core.identity_box,
            p.identity_prior,
            n_residuals,
        );
        let out = solve_coefficients(
            &linear,
            &self.core.identity_box,
            init,
            p.huber_delta,
            prior.as_ref(),
            &self.spec.identity_lm,
        )?;
        Ok(out.state)
    }

    /// Eq. 4.14 / 4.19: the focal length over the given frames, IRLS-weighted by their residuals.
    pub fn solve_focal(&self, frames: &[(&FitResult, &Shape)], camera: &PinholeCamera) -> Result<f64> {
        let mut data = Vec::with_capacity(frames.len());
        for (r, shape) in frames {
            let targets = self.targets(shape)?;
            let points: Vec<Vector3<f64>> = self
                .locals(&r.landmark_vertices)?
                .iter()
                .map(|&l| r.pose.apply(&self.core.point(l, &r.identity, &r.expression)))
                .collect();
            let weights: Vec<f64> = r
                .residuals
                .iter()
                .map(|&a| huber_weight(a, self.spec.params.huber_delta))
                .collect();
            data.push((points, targets, weights));
        }
        let obs: Vec<FocalObservation<'_>> = data
            .iter()
            .map(|(points, targets, weights)| FocalObservation {
                points,
                targets,
                weights,
            })
            .collect();
        solve_focal(&obs, camera)
    }

    /// The focal length as a profile-likelihood search: at each focal length tried, the
    /// identity, poses and expressions of `frames` are re-solved jointly (Eq. 4.18 with the
    /// camera of Eq. 4.15), and the focal length with the lowest joint robust cost wins. The
    /// closed form of Eq. 4.19 with the poses held cannot move the focal length, because the
    /// depth of each pose absorbs it; re-solving the poses lets the perspective foreshortening
    /// of the face decide.
    pub fn solve_focal_profile(
        &self,
        frames: &[(&FitResult, &Shape)],
        identity: &[f64],
        camera: &PinholeCamera,
        search: &FocalSearch,
    ) -> Result<FocalProfile> {
        if frames.is_empty() {
            return Err(Error::numerical("focal length", "no frames to estimate it from"));
        }
        if !(search.lower > 0.0 && search.upper > search.lower && search.grid >= 3) {
            return Err(Error::invalid(
                "focal search",
                format!("{search:?}"),
                "needs 0 < lower < upper and a grid of at least 3",
            ));
        }
        let f0 = camera.fx;
        let aspect = camera.fy / camera.fx;
        let eval = |f: f64| -> Result<IdentityFit> {
            let k = f / f0;
            let cam = PinholeCamera {
                fx: f,
                fy: f * aspect,
                ..*camera
            };
            // the translation scaled with the focal length keeps every face's projected centre
            // and size, so each re-solve starts next to its optimum
            let moved: Vec<FitResult> = frames
                .iter()
                .map(|(r, _)| FitResult {
                    pose: Rigid {
                        rotation: r.pose.rotation,
                        translation: r.pose.translation * k,
                    },
                    camera: cam,
                    ..(*r).clone()
                })
                .collect();
            let pairs: Vec<(&FitResult, &Shape)> =
                moved.iter().zip(frames).map(|(r, (_, s))| (r, *s)).collect();
            self.solve_identity_jointly(&pairs, identity)
        };
        let (lo, hi) = ((f0 * search.lower).ln(), (f0 * search.upper).ln());
        let grid: Vec<f64> = (0..search.grid)
            .map(|i| lo + (hi - lo) * i as f64 / (search.grid - 1) as f64)
            .collect();
        let fits: Vec<Result<IdentityFit>> = grid.par_iter().map(|&g| eval(g.exp())).collect();
        let mut samples = Vec::new();
        let mut best: Option<(f64, IdentityFit)> = None;
        let mut grid_cost = Vec::with_capacity(grid.len());
        for (&g, fit) in grid.iter().zip(fits) {
            let c = fit.as_ref().map_or(f64::INFINITY, |r| r.cost);
            samples.push((g.exp(), c));
            grid_cost.push(c);
            if let Ok(fit) = fit {
                if best.as_ref().is_none_or(|(_, b)| fit.cost < b.cost) {
                    best = Some((g, fit));
                }
            }
        }
        let Some((mut best_g, mut best_fit)) = best else {
            return Err(Error::numerical(
                "focal length",
                "no focal length could be fitted",
            ));
        };
        // golden-section search on log focal between the best grid point's neighbours
        let k = grid.iter().position(|&g| g == best_g).unwrap_or(0);
        let (mut a, mut b) = (grid[k.saturating_sub(1)], grid[(k + 1).min(grid.len() - 1)]);
        let phi = 0.5 * (5f64.sqrt() - 1.0);
        for _ in 0..search.refinements {
            let (x1, x2) = (b - phi * (b - a), a + phi * (b - a));
            let (r1, r2) = rayon::join(|| eval(x1.exp()), || eval(x2.exp()));
            let c1 = r1.as_ref().map_or(f64::INFINITY, |r| r.cost);
            let c2 = r2.as_ref().map_or(f64::INFINITY, |r| r.cost);
            samples.push((x1.exp(), c1));
            samples.push((x2.exp(), c2));
            for (x, r) in [(x1, r1), (x2, r2)] {
                if let Ok(r) = r {
                    if r.cost < best_fit.cost {
                        best_g = x;
                        best_fit = r;
                    }
                }
            }
            if c1 <= c2 {
                b = x2;
            } else {
                a = x1;
            }
        }
        Ok(FocalProfile {
            focal: best_g.exp(),
            fit: best_fit,
            samples,
        })
    }

    /// Algorithm 1 over a whole sequence: per-frame pose and expression with the current
    /// identity, then identity (and focal length) from the well-fitting distinctive frames, repeated.
    pub fn fit_sequence(&self, landmarks: &[Shape], camera: &PinholeCamera) -> Result<SequenceFit> {
        if landmarks.is_empty() {
            return Err(Error::numerical("sequence fit", "no frames"));
        }
        let p = &self.spec.params;
        let mut u = self.core.mean_identity.clone();
        let mut cam = *camera;
        let person = self.core.person(&u);
        let mut frames: Vec<Option<FitResult>> = landmarks
            .par_iter()
            .map(|s| self.fit_frame_person(s, &cam, &u, &person, None).ok())
            .collect();
        let mut identity_frames = Vec::new();
        for _ in 0..p.identity_rounds {
            identity_frames = self.select_identity_frames(&frames);
            if identity_frames.is_empty() {
                return Err(Error::numerical("sequence fit", "no frame could be fitted"));
            }
            // `select_identity_frames` only returns fitted frames
            let chosen: Vec<(&FitResult, &Shape)> = identity_frames
                .iter()
                .filter_map(|&i| frames[i].as_ref().map(|r| (r, &landmarks[i])))
                .collect();
            let IdentityFit {
                identity,
                frames: refined,
                ..
            } = if p.solve_focal {
                let profile = self.solve_focal_profile(&chosen, &u, &cam, &FocalSearch::default())?;
                let aspect = cam.fy / cam.fx;
                cam.fx = profile.focal;
                cam.fy = profile.focal * aspect;
                profile.fit
            } else {
                self.solve_identity_jointly(&chosen, &u)?
            };
            u = identity;
            // the chosen frames carry the jointly refined pose and expression from here on
            let with_u: Vec<FitResult> = chosen
                .iter()
                .zip(refined)
                .map(|((r, _), (pose, expression))| FitResult {
                    identity: u.clone(),
                    pose,
                    expression,
                    camera: cam,
                    ..(*r).clone()
                })
                .collect();
            for (&i, r) in identity_frames.iter().zip(with_u) {
                frames[i] = Some(r);
            }
            let person = self.core.person(&u);
            frames = landmarks
                .par_iter()
                .zip(frames.par_iter())
                .map(|(s, prev)| {
                    // warm start keeps the contour association close to the previous round's
                    self.fit_frame_person(s, &cam, &u, &person, prev.as_ref())
                        .or_else(|_| self.fit_frame_person(s, &cam, &u, &person, None))
                        .ok()
                })
                .collect();
        }
        if p.smoothing > 0.0 {
            self.smooth(&mut frames, landmarks)?;
        }
        Ok(SequenceFit {
            frames,
            identity: u,
            camera: cam,
            identity_frames,
        })
    }

    /// Frames that fit well (RMS below median + k MAD), thinned to the most distinctive ones by
    /// farthest-point sampling on rotation and expression.
    fn select_identity_frames(&self, frames: &[Option<FitResult>]) -> Vec<usize> {
        let p = &self.spec.params;
        let fitted: Vec<(usize, f64)> = frames
            .iter()
            .enumerate()
            .filter_map(|(i, r)| r.as_ref().map(|r| (i, r.rms_residual())))
            .collect();
        if fitted.is_empty() {
            return Vec::new();
        }
        let rms: Vec<f64> = fitted.iter().map(|f| f.1).collect();
        let mid = median(rms.iter().copied()).unwrap_or(0.0);
        let dev: Vec<f64> = fitted.iter().map(|f| (f.1 - mid).abs()).collect();
        let mad = median(dev.iter().copied()).unwrap_or(0.0);
        let threshold = mid + p.outlier_mad_factor * 1.4826 * mad.max(1e-6 * mid.max(1e-12));
        let good: Vec<usize> = fitted.iter().filter(|f| f.1 <= threshold).map(|f| f.0).collect();
        if good.len() <= p.max_identity_frames {
            return good;
        }
        let feature = |i: usize| -> Vec<f64> {
            let r = frames[i]
                .as_ref()
                .map(|r| (r.pose.rotation_vector(), r.expression.clone()));
            r.map_or_else(Vec::new, |(w, e)| w.iter().copied().chain(e).collect())
        };
        let feats: Vec<Vec<f64>> = good.iter().map(|&i| feature(i)).collect();
        let dist = |a: &[f64], b: &[f64]| a.iter().zip(b).map(|(x, y)| (x - y) * (x - y)).sum::<f64>();
        let mut chosen = vec![0usize];
        let mut nearest: Vec<f64> = feats.iter().map(|f| dist(f, &feats[0])).collect();
        while chosen.len() < p.max_identity_frames {
            let (k, _) = nearest
                .iter()
                .enumerate()
                .max_by(|a, b| a.1.total_cmp(b.1))
                .unwrap_or((0, &0.0));
            chosen.push(k);
            for (n, f) in nearest.iter_mut().zip(&feats) {
                *n = n.min(dist(f, &feats[k]));
            }
        }
        chosen.sort_unstable();
        chosen.dedup();
        chosen.into_iter().map(|k| good[k]).collect()
    }

    /// DCT-smooth rotation (as a rotation vector about the mean), translation and expression
    /// tracks over runs of consecutive fitted frames (Eq. 5.7-5.8), then refresh the residuals.
    fn smooth(&self, frames: &mut [Option<FitResult>], landmarks: &[Shape]) -> Result<()> {
        let s = self.spec.params.smoothing;
        let mut start = 0;
        while start < frames.len() {
            if frames[start].is_none() {
                start += 1;
                continue;
            }
            let mut end = start;
            while end < frames.len() && frames[end].is_some() {
                end += 1;
            }
            let run: Vec<FitResult> = frames[start..end].iter().flatten().cloned().collect();
            let reference = run[run.len() / 2].pose.rotation;
            let n_exp = self.core.n_exp();
            // rows: 3 rotation, 3 translation, n_exp expression
            let mut tracks = vec![Vec::with_capacity(run.len()); 6 + n_exp];
            for r in &run {
                let w = super::rigid::log_so3(&(reference.transpose() * r.pose.rotation));
                for k in 0..3 {
                    tracks[k].push(w[k]);
                    tracks[3 + k].push(r.pose.translation[k]);
                }
                for (k, v) in r.expression.iter().enumerate() {
                    tracks[6 + k].push(*v);
                }
            }
            let smoothed: Vec<Vec<f64>> = tracks.iter().map(|t| dct_smooth(t, s)).collect::<Result<_>>()?;
            for (k, slot) in frames[start..end].iter_mut().enumerate() {
                let Some(r) = slot.as_mut() else { continue };
                let w = Vector3::new(smoothed[0][k], smoothed[1][k], smoothed[2][k]);
                r.pose.rotation = reference * exp_so3(&w);
                r.pose.translation = Vector3::new(smoothed[3][k], smoothed[4][k], smoothed[5][k]);
                let lo = self.expression_box.lower();
                let hi = self.expression_box.upper();
                for j in 0..n_exp {
                    r.expression[j] = smoothed[6 + j][k].clamp(lo[j], hi[j]);
                }
                let targets = self.targets(&landmarks[start + k])?;
                r.residuals = self.residuals(
                    &r.pose,
                    &self.core.person(&r.identity),
                    &r.expression,
                    &r.landmark_vertices,
                    &r.camera,
                    &targets,
                )?;
            }
            start = end;
        }
        Ok(())
    }
}

/// The listed local vertices of `C x2 u x3 e` (dimensions checked by the caller).
fn landmark_points(person: &PersonBlendshapes, e: &[f64], locals: &[usize]) -> Vec<Vector3<f64>> {
    let all = person.points(e);
    locals
        .iter()
        .map(|&l| Vector3::new(all[3 * l], all[3 * l + 1], all[3 * l + 2]))
        .collect()
}

fn dist2(a: [f32; 2], b: [f32; 2]) -> f32 {
    (a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2)
}
