//! Hyperparameters of video tracking, validated once into a [`TrackSpec`].

use crate::{Error, Result};
use serde::{Deserialize, Serialize};

/// How pose and expression are smoothed in time (Eq. 5.7-5.8 over a short window).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum SmoothingMode {
    /// No smoothing: every frame reports its own fit.
    Off,
    /// The window ends at the current frame: no latency, for live use.
    Causal,
    /// The window is centred on the frame: half a window of latency, for offline runs.
    TwoSided,
}

/// Tracking, or the per-frame baseline it is measured against.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum TrackMode {
    /// Frame to frame: previous shape, warm-started fit, adaptation, smoothing.
    Track,
    /// Every frame on its own: a face box, the landmark model, a cold fit with the mean
    /// identity; nothing carried between frames.
    PerFrame,
}

/// Which 2D landmarks a tracked frame reports.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum LandmarkOutput {
    /// The landmark model's own output on this frame.
    Detector,
    /// The fitted (and smoothed) 3D face projected into the frame.
    Fit,
}

/// How the box of the next frame is made from the last tracked landmarks.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum TrackBox {
    /// The training boxes' rule: a square of `box_scale` times the landmark box's longer side
    /// on its centre. The model sees boxes made the way its training boxes were.
    LandmarkBox,
    /// The box whose frame best places the model's mean shape on the landmarks (least squares
    /// over scale and translation).
    MeanShape,
}

/// Online user adaptation (Algorithm 1): identity and focal length from distinctive frames.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct AdaptParams {
    /// Re-estimate identity (and focal length) during the video at all.
    pub enabled: bool,
    /// Solve for the focal length too (a profile search over the selected frames). Off by
    /// default: from ground-truth landmarks of a synthetic video it comes within 2.5 % of the
    /// truth, but the landmark model's errors (about 7 % NME) bias it by +40-75 % there.
    pub solve_focal: bool,
    /// Weight of the identity's pull toward the model's mean identity in the online estimate
    /// (the fit config's `identity_prior` is for fitting given landmarks). Tracked landmarks
    /// carry the landmark model's errors, which are biased and shared across frames, so the
    /// estimate needs a stronger prior than the fit of clean landmarks: 0.3 was chosen on the
    /// depth benchmark videos (docs/tracking.md) and checked on the tracking videos.
    pub identity_prior: f64,
    /// A good frame joins the base when the base reconstructs its parameters (rotation,
    /// expression, aligned landmarks) with a relative error above this (Sec. 4.1.2).
    pub novelty: f64,
    /// Re-estimate after this many frames joined the base since the last estimate.
    pub new_frames: usize,
    /// At most this many frames in the base (the oldest non-founding ones leave first).
    pub max_frames: usize,
    /// The identity is frozen once an estimate moves the neutral mesh by less than this
    /// (mean vertex distance, model units: mm) and the focal length by less than
    /// `freeze_focal_share`, twice in a row.
    pub freeze_mesh_change: f64,
    pub freeze_focal_share: f64,
}

impl Default for AdaptParams {
    fn default() -> Self {
        AdaptParams {
            enabled: true,
            solve_focal: false,
            identity_prior: 0.3,
            novelty: 0.05,
            new_frames: 8,
            max_frames: 32,
            freeze_mesh_change: 0.3,
            freeze_focal_share: 0.01,
        }
    }
}

/// User-facing tracking options; [`TrackParams::check`] validates them.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TrackParams {
    pub mode: TrackMode,
    /// Focal length in pixels at the start; `None`: the frame width (Sec. 4.2.2).
    pub initial_focal: Option<f64>,
    /// A frame is blurry when the standard deviation of its Laplacian over the face box is
    /// below this share of the running median over the tracked frames (Sec. 4.2.2).
    pub blur_ratio: f64,
    /// Frames of history behind the running blur median.
    pub blur_history: usize,
    /// A frame has failed when its failure score (the robust fit residual per face size,
    /// see `quality::failure_score`) exceeds this.
    pub failure_threshold: f64,
    /// A frame has failed when the HOG at its landmarks is further than this from the model's
    /// mean face feature, relative to that feature's norm (`LandmarkDetector::detect_with_appearance`;
    /// cascades only).
    pub appearance_threshold: f64,
    /// A face with fewer than this share of its landmarks inside the frame is lost.
    pub min_inside_share: f64,
    /// After a lost frame, retry from the last good box for this many frames when the face
    /// detector finds nothing (re-detection from the last good pose).
    pub retry_last_box: usize,
    /// Run the face detector every this many frames even while tracking (0: only when lost):
    /// when its box and the tracked box overlap by less than `reanchor_iou`, the frame is also
    /// fitted from the detector's box and the better of the two (failure score) is kept. This
    /// ends drift that the failure score does not see.
    pub redetect_every: usize,
    /// Intersection over union below which a detection re-anchors the track.
    pub reanchor_iou: f64,
    pub track_box: TrackBox,
    /// Move the next box by the last frame-to-frame motion of the landmarks (constant velocity).
    pub predict_motion: bool,
    /// After a detection or re-detection, run the face detector on this many more frames (the
    /// re-anchoring test of `redetect_every`) until the motion is known.
    pub check_after_detection: usize,
    /// The landmark-box rule's scale. Training boxes use 1.1 (facesynth, the peers' rule on
    /// 300-W), but the landmark box of detected landmarks is larger than the true one (noise
    /// pushes the extremes out), and 1.05 measured best on the benchmark videos.
    pub box_scale: f64,
    pub smoothing: SmoothingMode,
    /// DCT smoothing strength (Eq. 5.7) over the window.
    pub smoothing_strength: f64,
    /// Frames in the smoothing window (Sec. 5.2.2 uses 10).
    pub smoothing_window: usize,
    pub landmarks: LandmarkOutput,
    pub adapt: AdaptParams,
}

impl Default for TrackParams {
    fn default() -> Self {
        TrackParams {
            mode: TrackMode::Track,
            initial_focal: None,
            blur_ratio: 0.5,
            blur_history: 30,
            failure_threshold: 0.06,
            appearance_threshold: 0.65,
            min_inside_share: 0.5,
            retry_last_box: 3,
            redetect_every: 10,
            reanchor_iou: 0.8,
            track_box: TrackBox::LandmarkBox,
            box_scale: 1.05,
            predict_motion: true,
            check_after_detection: 2,
            smoothing: SmoothingMode::Causal,
            smoothing_strength: 2.0,
            smoothing_window: 10,
            landmarks: LandmarkOutput::Fit,
            adapt: AdaptParams::default(),
        }
    }
}

/// Validated tracking options.
#[derive(Clone, Debug, PartialEq)]
pub struct TrackSpec {
    pub params: TrackParams,
}

fn check_share(key: &'static str, v: f64, lo_open: bool) -> Result<()> {
    let ok = v.is_finite() && v <= 1.0 && if lo_open { v > 0.0 } else { v >= 0.0 };
    if ok {
        Ok(())
    } else {
        Err(Error::invalid(key, v, "must be a share in (0, 1]"))
    }
}

impl TrackParams {
    /// Reads `[track]` options from TOML text; `origin` names the file in errors.
    pub fn from_toml(text: &str, origin: &str) -> Result<TrackParams> {
        toml::from_str(text).map_err(|e| {
            let line = e
                .span()
                .map_or(0, |r| text[..r.start.min(text.len())].matches('\n').count() + 1);
            Error::parse(origin, line, e.message().to_string())
        })
    }

    pub fn check(&self) -> Result<TrackSpec> {
        if let Some(f) = self.initial_focal {
            if !(f.is_finite() && f > 0.0) {
                return Err(Error::invalid(
                    "initial_focal",
                    f,
                    "must be a positive number of pixels",
                ));
            }
        }
        check_share("blur_ratio", self.blur_ratio, false)?;
        if self.blur_history == 0 {
            return Err(Error::invalid("blur_history", 0, "must be at least 1 frame"));
        }
        if !(self.failure_threshold.is_finite() && self.failure_threshold > 0.0) {
            return Err(Error::invalid(
                "failure_threshold",
                self.failure_threshold,
                "must be positive",
            ));
        }
        if !(self.appearance_threshold.is_finite() && self.appearance_threshold > 0.0) {
            return Err(Error::invalid(
                "appearance_threshold",
                self.appearance_threshold,
                "must be positive",
            ));
        }
        check_share("min_inside_share", self.min_inside_share, true)?;
        check_share("reanchor_iou", self.reanchor_iou, false)?;
        if !(self.box_scale.is_finite() && (0.5..=3.0).contains(&self.box_scale)) {
            return Err(Error::invalid(
                "box_scale",
                self.box_scale,
                "must be between 0.5 and 3 (the box side over the landmark box's longer side)",
            ));
        }
        if !(self.smoothing_strength.is_finite() && self.smoothing_strength >= 0.0) {
            return Err(Error::invalid(
                "smoothing_strength",
                self.smoothing_strength,
                "must be finite and >= 0",
            ));
        }
        if self.smoothing != SmoothingMode::Off && self.smoothing_window < 2 {
            return Err(Error::invalid(
                "smoothing_window",
                self.smoothing_window,
                "must be at least 2 frames when smoothing is on",
            ));
        }
        let a = &self.adapt;
        if !(a.novelty.is_finite() && a.novelty >= 0.0) {
            return Err(Error::invalid(
                "adapt.novelty",
                a.novelty,
                "must be finite and >= 0",
            ));
        }
        if a.new_frames == 0 {
            return Err(Error::invalid("adapt.new_frames", 0, "must be at least 1"));
        }
        if a.max_frames < a.new_frames.max(2) {
            return Err(Error::invalid(
                "adapt.max_frames",
                a.max_frames,
                "must be at least adapt.new_frames and 2",
            ));
        }
        if !(a.freeze_mesh_change.is_finite() && a.freeze_mesh_change >= 0.0) {
            return Err(Error::invalid(
                "adapt.freeze_mesh_change",
                a.freeze_mesh_change,
                "must be finite and >= 0",
            ));
        }
        check_share("adapt.freeze_focal_share", a.freeze_focal_share, false)?;
        if !(a.identity_prior.is_finite() && a.identity_prior >= 0.0) {
            return Err(Error::invalid(
                "adapt.identity_prior",
                a.identity_prior,
                "must be finite and >= 0",
            ));
        }
        Ok(TrackSpec { params: self.clone() })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_documented_config_is_the_default() {
        let text = include_str!("../../../configs/track.toml");
        assert_eq!(
            TrackParams::from_toml(text, "configs/track.toml").unwrap(),
            TrackParams::default()
        );
    }

    #[test]
    fn defaults_check_and_bad_values_name_their_key() {
        assert!(TrackParams::default().check().is_ok());
        let bad = TrackParams {
            failure_threshold: -1.0,
            ..TrackParams::default()
        };
        assert!(bad.check().unwrap_err().to_string().contains("failure_threshold"));
        let mut bad = TrackParams::default();
        bad.adapt.max_frames = 1;
        assert!(bad.check().unwrap_err().to_string().contains("adapt.max_frames"));
        let mut bad = TrackParams::default();
        bad.adapt.identity_prior = -0.3;
        assert!(bad
            .check()
            .unwrap_err()
            .to_string()
            .contains("adapt.identity_prior"));
        let err = TrackParams::from_toml("smoothing = \"sideways\"", "t.toml").unwrap_err();
        assert!(err.to_string().contains("t.toml"), "{err}");
        let err = TrackParams::from_toml("blur_ration = 0.3", "t.toml").unwrap_err();
        assert!(err.to_string().contains("blur_ration"), "{err}");
        let p = TrackParams::from_toml(
            "smoothing = \"two-sided\"\n[adapt]\nsolve_focal = false",
            "t.toml",
        )
        .unwrap();
        assert_eq!(p.smoothing, SmoothingMode::TwoSided);
        assert!(!p.adapt.solve_focal);
    }
}
