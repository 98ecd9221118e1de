//! Online user adaptation (Algorithm 1, Sec. 4.1.2): a base of distinctive good frames, and the
//! identity and focal length re-estimated jointly from it until they stop changing.

use super::params::AdaptParams;
use crate::fit::{FitResult, FocalSearch, LandmarkFitter, PinholeCamera};
use crate::{Result, Shape};
use nalgebra::{DMatrix, DVector};
use serde::Serialize;

/// One estimate of the identity (and focal length).
#[derive(Clone, Debug, Serialize)]
pub struct AdaptEvent {
    /// The frame after which it was made.
    pub frame: usize,
    pub version: u32,
    pub frames_used: usize,
    pub focal: f64,
    /// Mean distance the landmark-candidate vertices of the neutral face moved, model units.
    pub mesh_change: f64,
    pub focal_change_share: f64,
    pub frozen: bool,
    pub millis: f64,
}

struct BaseFrame {
    fit: FitResult,
    shape: Shape,
}

/// The adaptation state carried along a video.
pub struct UserAdaptation {
    params: AdaptParams,
    base: Vec<BaseFrame>,
    features: Vec<DVector<f64>>,
    new_since_estimate: usize,
    stable_estimates: usize,
    identity: Vec<f64>,
    camera: PinholeCamera,
    version: u32,
    frozen: bool,
    events: Vec<AdaptEvent>,
}

/// The parameters a base frame is compared by: rotation vector, expression, and the landmarks
/// with translation and scale taken out (Sec. 4.1.2's parameter base).
fn frame_feature(fit: &FitResult, shape: &Shape) -> DVector<f64> {
    let w = fit.pose.rotation_vector();
    let c = shape.centroid();
    let n = shape.len().max(1) as f64;
    let rms = (shape
        .points()
        .map(|p| ((p[0] - c[0]) as f64).powi(2) + ((p[1] - c[1]) as f64).powi(2))
        .sum::<f64>()
        / n)
        .sqrt()
        .max(1e-9);
    let mut v: Vec<f64> = w.iter().copied().chain(fit.expression.iter().copied()).collect();
    for p in shape.points() {
        v.push((p[0] - c[0]) as f64 / rms);
        v.push((p[1] - c[1]) as f64 / rms);
    }
    DVector::from_vec(v)
}

/// Relative error of the best reconstruction of `x` from the columns `base` (least squares).
fn reconstruction_error(base: &[DVector<f64>], x: &DVector<f64>) -> f64 {
    if base.is_empty() {
        return f64::INFINITY;
    }
    let a = DMatrix::from_columns(base);
    let svd = a.clone().svd(true, true);
    let coef = svd.solve(x, 1e-9).unwrap_or_else(|_| DVector::zeros(base.len()));
    (x - a * coef).norm() / x.norm().max(1e-12)
}

impl UserAdaptation {
    pub fn new(params: AdaptParams, identity: Vec<f64>, camera: PinholeCamera) -> Self {
        UserAdaptation {
            params,
            base: Vec::new(),
            features: Vec::new(),
            new_since_estimate: 0,
            stable_estimates: 0,
            identity,
            camera,
            version: 0,
            frozen: false,
            events: Vec::new(),
        }
    }

    pub fn identity(&self) -> &[f64] {
        &self.identity
    }

    pub fn camera(&self) -> &PinholeCamera {
        &self.camera
    }

    /// 0 for the model's mean identity, then one more per estimate.
    pub fn version(&self) -> u32 {
        self.version
    }

    pub fn is_frozen(&self) -> bool {
        self.frozen
    }

    pub fn events(&self) -> &[AdaptEvent] {
        &self.events
    }

    pub fn base_len(&self) -> usize {
        self.base.len()
    }

    /// Offers a good (fitted, not blurry, not failed) frame; returns whether the identity or
    /// camera changed, in which case the caller rebuilds the person's blendshapes.
    pub fn offer(
        &mut self,
        fitter: &LandmarkFitter,
        frame: usize,
        fit: &FitResult,
        shape: &Shape,
    ) -> Result<bool> {
        if !self.params.enabled || self.frozen {
            return Ok(false);
        }
        let feature = frame_feature(fit, shape);
        if reconstruction_error(&self.features, &feature) <= self.params.novelty {
            return Ok(false);
        }
        if self.base.len() == self.params.max_frames {
            // the oldest frame leaves: the base keeps following the video
            self.base.remove(0);
            self.features.remove(0);
        }
        self.base.push(BaseFrame {
            fit: fit.clone(),
            shape: shape.clone(),
        });
        self.features.push(feature);
        self.new_since_estimate += 1;
        if self.new_since_estimate < self.params.new_frames || self.base.len() < 2 {
            return Ok(false);
        }
        self.estimate(fitter, frame)?;
        Ok(true)
    }

    /// Eq. 4.18 (and the focal length) over the base; freezes once two estimates in a row move
    /// neither the face nor the focal length.
    fn estimate(&mut self, fitter: &LandmarkFitter, frame: usize) -> Result<()> {
        let started = std::time::Instant::now();
        self.new_since_estimate = 0;
        let pairs: Vec<(&FitResult, &Shape)> = self.base.iter().map(|b| (&b.fit, &b.shape)).collect();
        let old_f = self.camera.fx;
        let fit = if self.params.solve_focal {
            // the first estimate searches widely; later ones refine about the current value
            let search = if self.version == 0 {
                FocalSearch {
                    lower: 0.4,
                    upper: 3.0,
                    grid: 7,
                    refinements: 6,
                }
            } else {
                FocalSearch {
                    lower: 0.8,
                    upper: 1.25,
                    grid: 5,
                    refinements: 4,
                }
            };
            let profile = fitter.solve_focal_profile(&pairs, &self.identity, &self.camera, &search)?;
            let aspect = self.camera.fy / self.camera.fx;
            self.camera.fx = profile.focal;
            self.camera.fy = profile.focal * aspect;
            profile.fit
        } else {
            fitter.solve_identity_jointly(&pairs, &self.identity)?
        };
        let core = fitter.core();
        let neutral = &core.neutral_expression;
        let n = core.n_local().max(1);
        let mesh_change = (0..core.n_local())
            .map(|l| (core.point(l, &fit.identity, neutral) - core.point(l, &self.identity, neutral)).norm())
            .sum::<f64>()
            / n as f64;
        let focal_change_share = (self.camera.fx - old_f).abs() / old_f;
        self.identity = fit.identity;
        for (b, (pose, e)) in self.base.iter_mut().zip(fit.frames) {
            b.fit.pose = pose;
            b.fit.expression = e;
            b.fit.identity = self.identity.clone();
            b.fit.camera = self.camera;
        }
        self.version += 1;
        let focal_ok = !self.params.solve_focal || focal_change_share < self.params.freeze_focal_share;
        if mesh_change < self.params.freeze_mesh_change && focal_ok {
            self.stable_estimates += 1;
        } else {
            self.stable_estimates = 0;
        }
        self.frozen = self.stable_estimates >= 2;
        self.events.push(AdaptEvent {
            frame,
            version: self.version,
            frames_used: self.base.len(),
            focal: self.camera.fx,
            mesh_change,
            focal_change_share,
            frozen: self.frozen,
            millis: started.elapsed().as_secs_f64() * 1e3,
        });
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reconstruction_error_is_zero_inside_the_span_and_one_orthogonal_to_it() {
        let a = DVector::from_vec(vec![1.0, 0.0, 0.0]);
        let b = DVector::from_vec(vec![0.0, 1.0, 0.0]);
        let inside = DVector::from_vec(vec![2.0, -3.0, 0.0]);
        let outside = DVector::from_vec(vec![0.0, 0.0, 5.0]);
        assert!(reconstruction_error(&[a.clone(), b.clone()], &inside) < 1e-12);
        assert!((reconstruction_error(&[a, b], &outside) - 1.0).abs() < 1e-12);
        assert!(reconstruction_error(&[], &outside).is_infinite());
    }
}
