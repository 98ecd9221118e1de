//! Hyperparameters of the dense stage (`facetrack --dense`, `configs/dense.toml`), validated
//! once into a [`DenseSpec`].

use crate::{Error, Result};
use serde::{Deserialize, Serialize};

/// The occlusion test (Algorithm 2, lines 4-7; Eq. 4.21-4.24).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct OcclusionParams {
    pub enabled: bool,
    /// Lucas-Kanade window radius (pixels), pyramid levels and steps per level.
    pub window_radius: usize,
    pub levels: usize,
    pub iterations: usize,
    /// A vertex is occluded when its forward-backward flow difference (Eq. 4.24) exceeds this
    /// (pixels) ...
    pub max_forward_backward: f64,
    /// ... or its forward flow is longer than this (pixels): the prior says the face is close.
    pub max_flow: f64,
    /// ... or the window's mean absolute grey-level difference between rendering (gain and
    /// bias applied) and frame, after the flow, exceeds this.
    pub max_patch_difference: f64,
    /// After the first pass, a vertex's limit is instead its own median window difference
    /// over the video plus this (grey levels): persistent misfit (shading, highlights) is not
    /// occlusion, a sudden rise is. 0 keeps the fixed limit throughout.
    pub patch_excess: f64,
    /// The region rule: the residual image |rendering - frame| over the face, averaged over a
    /// (2 r + 1)^2 box (`region_blur` = r), above `region_threshold` grey levels, opened with
    /// radius `region_open` (thin misfit at edges out) and closed with `region_close` (the
    /// smooth inside of an occluder whose outline showed in). A vertex in the region is
    /// occluded. 0 turns the rule off.
    pub region_threshold: f64,
    pub region_blur: u32,
    pub region_open: u8,
    pub region_close: u8,
    /// The visible face is one piece: after the closing, a connected part of the unflagged
    /// face smaller than this share of the largest is flagged too (the inside of a hand whose
    /// grey level matches the skin). 0 keeps every part.
    pub region_keep: f64,
    /// Vertices whose flow is shorter than this (pixels) are settled: left out of the second and
    /// later inner solves (the negligible-displacement rule). 0 keeps every vertex.
    pub min_displacement: f64,
    /// The inner loop stops when the median flow is shorter than this (pixels) ...
    pub flow_threshold: f64,
    /// ... or after this many solves.
    pub inner_iterations: usize,
}

impl Default for OcclusionParams {
    fn default() -> Self {
        OcclusionParams {
            enabled: false,
            window_radius: 3,
            levels: 2,
            iterations: 8,
            max_forward_backward: 1.0,
            max_flow: 4.0,
            max_patch_difference: 14.0,
            patch_excess: 8.0,
            region_threshold: 0.0,
            region_blur: 2,
            region_open: 0,
            region_close: 6,
            region_keep: 0.0,
            min_displacement: 0.02,
            flow_threshold: 0.3,
            inner_iterations: 2,
        }
    }
}

/// User-facing dense-stage options; [`DenseParams::check`] validates them.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DenseParams {
    /// Algorithm 2's outer iterations: 1 (texture = running mean of the landmark track), 2 (then
    /// texture = median of the dense pass's good frames, and track again).
    pub dense_iterations: usize,
    /// Algorithm 3's iterations (texture, smooth, track, shrink) per outer iteration.
    pub photometric_iterations: usize,
    /// Algorithm 3 stops early when the mean energy changes by less than this share.
    pub min_energy_change: f64,
    /// At most this many frontal vertices in the solve (the thesis uses 5,760).
    pub max_vertices: usize,
    /// UV texture map side, texels.
    pub texture_size: usize,
    /// Texels seen in fewer frames stay unknown.
    pub texture_min_count: u32,
    /// Visibility test of a texel or vertex: depth within this of the rendered depth (mm) ...
    pub depth_tolerance: f64,
    /// ... and the cosine between surface normal and view ray at least this (grazing angles out).
    pub min_cos_view: f64,
    /// ... and every pixel within this many pixels of it shows the same surface, no depth step
    /// above `edge_depth_jump` (mm): at a silhouette the bilinear sample and the Sobel gradient
    /// mix in the background and pull the pose towards the outline. 0 turns the test off.
    pub edge_margin: usize,
    pub edge_depth_jump: f64,
    /// Huber threshold of Eq. 5.3, grey levels.
    pub huber: f64,
    pub pose_steps: usize,
    pub expression_steps: usize,
    /// The first inner solve runs on the frame blurred by this Gaussian (pixels) before the
    /// sharp frame (coarse to fine); 0 skips it.
    pub coarse_sigma: f64,
    /// Smoothness weight `beta` of Eq. 5.6 at the start, and its shrink factor per iteration.
    pub beta: f64,
    pub beta_shrink: f64,
    /// Weight of a pull towards the landmark stage's fit of the frame, on the same scales as
    /// `beta` and not shrunk: the photometric minimum of smooth, shaded skin drifts, and the
    /// landmarks are the only absolute anchor (not in the thesis; 0 turns it off).
    pub landmark_anchor: f64,
    /// The pull's scales (grey levels squared per radian^2, per mm^2, per expression unit^2).
    pub prior_rotation: f64,
    pub prior_translation: f64,
    pub prior_expression: f64,
    /// DCT smoothing strength (Eq. 5.7-5.8) and window (Sec. 5.2.2: 10 frames) of the smooth step.
    pub smoothing_strength: f64,
    pub smoothing_window: usize,
    /// Levenberg damping (share of the normal equations' diagonal).
    pub damping: f64,
    /// The per-frame shading term (a directional light relative to the texture's baked one,
    /// `photometric.rs`) and the weight of its prior `|light|^2` (grey levels squared per
    /// unit: a light of 0.1 changes the shading by 10 %).
    pub shading: bool,
    pub light_prior: f64,
    pub occlusion: OcclusionParams,
}

impl Default for DenseParams {
    fn default() -> Self {
        DenseParams {
            dense_iterations: 1,
            photometric_iterations: 3,
            min_energy_change: 0.002,
            max_vertices: 5760,
            texture_size: 512,
            texture_min_count: 2,
            depth_tolerance: 3.0,
            min_cos_view: 0.3,
            edge_margin: 2,
            edge_depth_jump: 10.0,
            huber: 12.0,
            pose_steps: 6,
            expression_steps: 4,
            coarse_sigma: 0.0,
            beta: 1.0,
            beta_shrink: 0.9,
            landmark_anchor: 3.0,
            prior_rotation: 2.0e4,
            prior_translation: 0.5,
            prior_expression: 20.0,
            smoothing_strength: 2.0,
            smoothing_window: 10,
            damping: 1e-3,
            shading: true,
            light_prior: 500.0,
            occlusion: OcclusionParams::default(),
        }
    }
}

/// Validated [`DenseParams`].
#[derive(Clone, Debug, PartialEq)]
pub struct DenseSpec(DenseParams);

impl std::ops::Deref for DenseSpec {
    type Target = DenseParams;
    fn deref(&self) -> &DenseParams {
        &self.0
    }
}

fn positive(key: &'static str, v: f64) -> Result<()> {
    if v.is_finite() && v > 0.0 {
        Ok(())
    } else {
        Err(Error::invalid(key, v, "must be positive"))
    }
}

fn non_negative(key: &'static str, v: f64) -> Result<()> {
    if v.is_finite() && v >= 0.0 {
        Ok(())
    } else {
        Err(Error::invalid(key, v, "must be finite and >= 0"))
    }
}

impl DenseParams {
    /// Reads options from TOML text; `origin` names the file in errors.
    pub fn from_toml(text: &str, origin: &str) -> Result<DenseParams> {
        toml::from_str(text).map_err(|e| {
            let line = e
                .span()
                .map_or(0, |r| text[..r.start.min(text.len())].matches('\n').count() + 1);
            Error::parse(origin, line, e.message().to_string())
        })
    }

    pub fn check(&self) -> Result<DenseSpec> {
        if !(1..=4).contains(&self.dense_iterations) {
            return Err(Error::invalid(
                "dense_iterations",
                self.dense_iterations,
                "must be 1..=4",
            ));
        }
        if self.photometric_iterations == 0 {
            return Err(Error::invalid("photometric_iterations", 0, "must be at least 1"));
        }
        if self.max_vertices < 50 {
            return Err(Error::invalid(
                "max_vertices",
                self.max_vertices,
                "must be at least 50",
            ));
        }
        if !(16..=4096).contains(&self.texture_size) {
            return Err(Error::invalid(
                "texture_size",
                self.texture_size,
                "must be 16..=4096 texels",
            ));
        }
        non_negative("min_energy_change", self.min_energy_change)?;
        positive("depth_tolerance", self.depth_tolerance)?;
        if !(self.min_cos_view.is_finite() && (0.0..1.0).contains(&self.min_cos_view)) {
            return Err(Error::invalid(
                "min_cos_view",
                self.min_cos_view,
                "must be in [0, 1)",
            ));
        }
        if self.edge_margin > 8 {
            return Err(Error::invalid(
                "edge_margin",
                self.edge_margin,
                "must be 0..=8 pixels",
            ));
        }
        positive("edge_depth_jump", self.edge_depth_jump)?;
        positive("huber", self.huber)?;
        non_negative("coarse_sigma", self.coarse_sigma)?;
        non_negative("beta", self.beta)?;
        non_negative("landmark_anchor", self.landmark_anchor)?;
        if !(self.beta_shrink.is_finite() && self.beta_shrink > 0.0 && self.beta_shrink <= 1.0) {
            return Err(Error::invalid(
                "beta_shrink",
                self.beta_shrink,
                "must be in (0, 1]",
            ));
        }
        non_negative("prior_rotation", self.prior_rotation)?;
        non_negative("prior_translation", self.prior_translation)?;
        non_negative("prior_expression", self.prior_expression)?;
        non_negative("smoothing_strength", self.smoothing_strength)?;
        if self.smoothing_window < 2 {
            return Err(Error::invalid(
                "smoothing_window",
                self.smoothing_window,
                "must be at least 2",
            ));
        }
        non_negative("damping", self.damping)?;
        positive("light_prior", self.light_prior)?;
        let o = &self.occlusion;
        if o.window_radius == 0 || o.window_radius > 10 {
            return Err(Error::invalid(
                "occlusion.window_radius",
                o.window_radius,
                "must be 1..=10",
            ));
        }
        if !(1..=5).contains(&o.levels) {
            return Err(Error::invalid("occlusion.levels", o.levels, "must be 1..=5"));
        }
        if o.iterations == 0 {
            return Err(Error::invalid("occlusion.iterations", 0, "must be at least 1"));
        }
        positive("occlusion.max_forward_backward", o.max_forward_backward)?;
        positive("occlusion.max_flow", o.max_flow)?;
        positive("occlusion.max_patch_difference", o.max_patch_difference)?;
        non_negative("occlusion.patch_excess", o.patch_excess)?;
        if !(0.0..255.0).contains(&o.region_threshold) {
            return Err(Error::invalid(
                "occlusion.region_threshold",
                o.region_threshold,
                "must be in [0, 255) grey levels (0: the region rule off)",
            ));
        }
        if !(0.0..=1.0).contains(&o.region_keep) {
            return Err(Error::invalid(
                "occlusion.region_keep",
                o.region_keep,
                "must be in [0, 1]",
            ));
        }
        if o.region_blur > 10 {
            return Err(Error::invalid(
                "occlusion.region_blur",
                o.region_blur,
                "must be 0..=10",
            ));
        }
        if o.region_open > 20 || o.region_close > 20 {
            return Err(Error::invalid(
                "occlusion.region_open / region_close",
                o.region_open.max(o.region_close),
                "must be 0..=20",
            ));
        }
        non_negative("occlusion.min_displacement", o.min_displacement)?;
        non_negative("occlusion.flow_threshold", o.flow_threshold)?;
        if o.inner_iterations == 0 {
            return Err(Error::invalid(
                "occlusion.inner_iterations",
                0,
                "must be at least 1",
            ));
        }
        Ok(DenseSpec(self.clone()))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_shipped_config_is_the_default() {
        let text = include_str!("../../../configs/dense.toml");
        assert_eq!(
            DenseParams::from_toml(text, "configs/dense.toml").expect("parses"),
            DenseParams::default()
        );
    }

    #[test]
    fn the_occlusion_config_turns_only_the_test_on() {
        let text = include_str!("../../../configs/dense-occlusion.toml");
        let p = DenseParams::from_toml(text, "configs/dense-occlusion.toml").expect("parses");
        let mut expected = DenseParams::default();
        expected.occlusion.enabled = true;
        assert_eq!(p, expected);
    }

    #[test]
    fn bad_values_name_their_key() {
        assert!(DenseParams::default().check().is_ok());
        let mut p = DenseParams::default();
        p.occlusion.max_flow = -1.0;
        assert!(p.check().unwrap_err().to_string().contains("occlusion.max_flow"));
        let p = DenseParams {
            dense_iterations: 0,
            ..DenseParams::default()
        };
        assert!(p.check().unwrap_err().to_string().contains("dense_iterations"));
        let err = DenseParams::from_toml("hubr = 3.0", "d.toml")
            .unwrap_err()
            .to_string();
        assert!(err.contains("d.toml") && err.contains("hubr"), "{err}");
    }
}
