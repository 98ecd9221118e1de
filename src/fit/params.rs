//! Hyperparameters of landmark fitting, validated once into a [`FitSpec`].

use super::lm::LmSettings;
use crate::{Error, Result};
use serde::{Deserialize, Serialize};

/// User-facing fitting options; [`FitParams::check`] validates them.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct FitParams {
    /// Huber threshold of Eq. 4.7 on a landmark's reprojection distance, pixels; `inf` is plain
    /// least squares.
    pub huber_delta: f64,
    /// LM steps of each pose solve.
    pub max_iterations: usize,
    /// LM steps of each expression solve (early stopping, Sec. 4.2.2).
    pub expression_iterations: usize,
    /// LM steps of each joint identity solve.
    pub identity_iterations: usize,
    /// Relative cost decrease below which a solve stops.
    pub tolerance: f64,
    /// Initial LM damping relative to the normal-matrix diagonal.
    pub lm_lambda0: f64,
    /// One `[lower, upper]` for every expression coefficient; `None` takes the model's
    /// per-knob range over its training expressions (Sec. 5.2.1).
    pub expression_bounds: Option<[f64; 2]>,
    /// Pose / expression alternations per frame before the joint refinement (default 1; 0 goes
    /// from the cold-start stage straight to the joint solves, faster but less robust to outlier
    /// landmarks, docs/fitting.md).
    pub n_alternations: usize,
    /// After the alternation, refine pose and expression jointly (Sec. 5.2.1), re-associating
    /// the contour between rounds until it is stable (at most 3 rounds).
    pub joint_refinement: bool,
    /// Re-associate contour landmarks to the silhouette at every outer iteration.
    pub contour_reassociation: bool,
    /// Between the joint rounds, move each contour landmark from its arc-length position on the
    /// silhouette (Fig. 4.1) to the silhouette point nearest its target, within one landmark
    /// spacing. Off by default: it helps large poses and coarse meshes, but lets outlier
    /// contour landmarks pull the silhouette (docs/fitting.md).
    pub contour_snap: bool,
    /// Identity / focal-length rounds of a sequence fit (Algorithm 1).
    pub identity_rounds: usize,
    /// Frames whose RMS residual exceeds median + this x 1.4826 MAD are left out of the
    /// identity and focal solves (Sec. 4.2.2: exclude inaccurate frames).
    pub outlier_mad_factor: f64,
    /// At most this many distinctive frames enter the identity solve.
    pub max_identity_frames: usize,
    /// Weight of the pull of the identity toward the model's mean identity, per pixel^2.
    pub identity_prior: f64,
    /// Weight of the pull of the expression toward neutral, per pixel^2.
    pub expression_prior: f64,
    /// Solve the focal length over the sequence (Eq. 4.14 / 4.19).
    pub solve_focal: bool,
    /// DCT smoothing strength of pose and expression tracks (Eq. 5.7); 0 switches it off.
    pub smoothing: f64,
}

impl Default for FitParams {
    fn default() -> Self {
        FitParams {
            huber_delta: 3.0,
            max_iterations: 30,
            expression_iterations: 10,
            identity_iterations: 20,
            tolerance: 1e-6,
            lm_lambda0: 1e-3,
            expression_bounds: None,
            n_alternations: 1,
            joint_refinement: true,
            contour_reassociation: true,
            contour_snap: false,
            identity_rounds: 3,
            outlier_mad_factor: 3.0,
            max_identity_frames: 40,
            identity_prior: 1e-2,
            expression_prior: 1e-2,
            solve_focal: false,
            smoothing: 0.0,
        }
    }
}

impl FitParams {
    pub fn new() -> Self {
        Self::default()
    }

    /// Huber threshold in pixels (`f64::INFINITY` for least squares).
    pub fn huber_delta(mut self, v: f64) -> Self {
        self.huber_delta = v;
        self
    }

    /// LM steps per pose solve.
    pub fn max_iterations(mut self, v: usize) -> Self {
        self.max_iterations = v;
        self
    }

    /// LM steps per expression solve.
    pub fn expression_iterations(mut self, v: usize) -> Self {
        self.expression_iterations = v;
        self
    }

    /// Relative decrease that ends a solve.
    pub fn tolerance(mut self, v: f64) -> Self {
        self.tolerance = v;
        self
    }

    /// One box for all expression coefficients.
    pub fn expression_bounds(mut self, v: Option<[f64; 2]>) -> Self {
        self.expression_bounds = v;
        self
    }

    /// Pose / expression alternations (0 allowed: cold start, then joint solves only).
    pub fn n_alternations(mut self, v: usize) -> Self {
        self.n_alternations = v;
        self
    }

    /// Joint pose + expression refinement on or off.
    pub fn joint_refinement(mut self, v: bool) -> Self {
        self.joint_refinement = v;
        self
    }

    /// Contour re-association on or off.
    pub fn contour_reassociation(mut self, v: bool) -> Self {
        self.contour_reassociation = v;
        self
    }

    /// Contour landmarks snapped to the silhouette point nearest their target between joint rounds.
    pub fn contour_snap(mut self, v: bool) -> Self {
        self.contour_snap = v;
        self
    }

    /// Solve the focal length in sequence fits.
    pub fn solve_focal(mut self, v: bool) -> Self {
        self.solve_focal = v;
        self
    }

    /// DCT smoothing strength.
    pub fn smoothing(mut self, v: f64) -> Self {
        self.smoothing = v;
        self
    }

    /// Validate into the spec the fitter runs on.
    pub fn check(&self) -> Result<FitSpec> {
        if self.huber_delta.is_nan() || self.huber_delta <= 0.0 {
            return Err(Error::invalid(
                "huber_delta",
                self.huber_delta,
                "must be > 0 (inf for least squares)",
            ));
        }
        for (name, v) in [
            ("max_iterations", self.max_iterations),
            ("expression_iterations", self.expression_iterations),
            ("identity_iterations", self.identity_iterations),
            ("max_identity_frames", self.max_identity_frames),
        ] {
            if v == 0 {
                return Err(Error::invalid(name, v, "must be at least 1"));
            }
        }
        if !(self.tolerance.is_finite() && self.tolerance > 0.0 && self.tolerance < 1.0) {
            return Err(Error::invalid("tolerance", self.tolerance, "must lie in (0, 1)"));
        }
        if !(self.lm_lambda0.is_finite() && self.lm_lambda0 > 0.0) {
            return Err(Error::invalid(
                "lm_lambda0",
                self.lm_lambda0,
                "must be finite and > 0",
            ));
        }
        if let Some([l, u]) = self.expression_bounds {
            if !(l.is_finite() && u.is_finite() && l < u) {
                return Err(Error::invalid(
                    "expression_bounds",
                    format!("[{l}, {u}]"),
                    "need finite lower < upper",
                ));
            }
        }
        if !(self.outlier_mad_factor.is_finite() && self.outlier_mad_factor > 0.0) {
            return Err(Error::invalid(
                "outlier_mad_factor",
                self.outlier_mad_factor,
                "must be finite and > 0",
            ));
        }
        for (name, v) in [
            ("identity_prior", self.identity_prior),
            ("expression_prior", self.expression_prior),
            ("smoothing", self.smoothing),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(Error::invalid(name, v, "must be finite and >= 0"));
            }
        }
        let lm = |max_iterations| LmSettings {
            max_iterations,
            tolerance: self.tolerance,
            lambda0: self.lm_lambda0,
        };
        Ok(FitSpec {
            params: self.clone(),
            pose_lm: lm(self.max_iterations),
            expression_lm: lm(self.expression_iterations),
            identity_lm: lm(self.identity_iterations),
        })
    }
}

/// Validated fitting settings with the derived LM settings of each solve.
#[derive(Clone, Debug, PartialEq)]
pub struct FitSpec {
    pub params: FitParams,
    pub pose_lm: LmSettings,
    pub expression_lm: LmSettings,
    pub identity_lm: LmSettings,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_check_and_bad_values_name_the_parameter() {
        assert!(FitParams::default().check().is_ok());
        assert!(FitParams::new().huber_delta(f64::INFINITY).check().is_ok());
        let cases = [
            (FitParams::new().huber_delta(0.0), "huber_delta"),
            (FitParams::new().huber_delta(f64::NAN), "huber_delta"),
            (FitParams::new().max_iterations(0), "max_iterations"),
            (FitParams::new().tolerance(2.0), "tolerance"),
            (
                FitParams::new().expression_bounds(Some([1.0, 0.0])),
                "expression_bounds",
            ),
            (FitParams::new().smoothing(-1.0), "smoothing"),
        ];
        for (p, name) in cases {
            match p.check() {
                Err(Error::InvalidParam { name: n, .. }) => assert_eq!(n, name),
                other => panic!("{name}: expected an InvalidParam error, got {other:?}"),
            }
        }
    }
}
