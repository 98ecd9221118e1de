//! HOG hyperparameters and their validation into a spec with the derived sizes.

use crate::{Error, Result};
use serde::{Deserialize, Serialize};

/// User-facing HOG hyperparameters (a `[features]` table in a training config).
///
/// All lengths are in pixels of the canonical frame, where the mean shape's larger
/// bounding-box side measures `canonical_face_size`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct HogParams {
    /// Larger side of the mean shape's bounding box in the canonical frame.
    pub canonical_face_size: f32,
    /// Samples per patch side (at scale 1 one sample per canonical pixel).
    pub patch_size: usize,
    /// Samples per cell side; must divide `patch_size`.
    pub cell_size: usize,
    /// Unsigned orientation bins over 0-180 degrees.
    pub n_bins: usize,
    /// Cells per block side; blocks slide by one cell.
    pub block_size: usize,
    /// Patch scale multipliers: at scale `s` the samples are `s` canonical pixels apart.
    pub scales: Vec<f32>,
    /// Per cascade stage, a factor on every scale: coarse-to-fine sampling (wide patches while
    /// the shape is far off, fine ones once it is close) at the same feature length. Empty:
    /// every stage samples at `scales`. Otherwise one factor per stage.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub stage_scales: Vec<f32>,
    /// L2-Hys clipping threshold applied after the first L2 normalisation.
    pub clip: f32,
    /// Spread each gradient bilinearly over the four nearest cell centres (Dalal-Triggs).
    pub spatial_interpolation: bool,
}

impl Default for HogParams {
    fn default() -> Self {
        HogParams::new()
    }
}

impl HogParams {
    /// The defaults: an 80 px canonical face, 16-sample patches of 2x2 cells of 8 samples,
    /// one 2x2 block, 8 bins, scales 1 and 2 -> 64 values per landmark (4352 for 68 points).
    pub fn new() -> Self {
        HogParams {
            canonical_face_size: 80.0,
            patch_size: 16,
            cell_size: 8,
            n_bins: 8,
            block_size: 2,
            scales: vec![1.0, 2.0],
            stage_scales: vec![],
            clip: 0.2,
            spatial_interpolation: true,
        }
    }

    /// Set the canonical face size (pixels).
    pub fn canonical_face_size(mut self, v: f32) -> Self {
        self.canonical_face_size = v;
        self
    }

    /// Set the samples per patch side.
    pub fn patch_size(mut self, v: usize) -> Self {
        self.patch_size = v;
        self
    }

    /// Set the samples per cell side.
    pub fn cell_size(mut self, v: usize) -> Self {
        self.cell_size = v;
        self
    }

    /// Set the number of orientation bins.
    pub fn n_bins(mut self, v: usize) -> Self {
        self.n_bins = v;
        self
    }

    /// Set the cells per block side.
    pub fn block_size(mut self, v: usize) -> Self {
        self.block_size = v;
        self
    }

    /// Set the patch scale multipliers.
    pub fn scales(mut self, v: Vec<f32>) -> Self {
        self.scales = v;
        self
    }

    /// Set the per-stage scale factors (empty: the same scales at every stage).
    pub fn stage_scales(mut self, v: Vec<f32>) -> Self {
        self.stage_scales = v;
        self
    }

    /// The parameters stage `k` samples with: `scales` times the stage's factor, without
    /// per-stage factors of their own.
    pub fn at_stage(&self, k: usize) -> HogParams {
        let f = self.stage_scales.get(k).copied().unwrap_or(1.0);
        HogParams {
            scales: self.scales.iter().map(|s| s * f).collect(),
            stage_scales: vec![],
            ..self.clone()
        }
    }

    /// Checks that there is one per-stage scale factor per stage, or none.
    pub fn check_stages(&self, stages: usize) -> Result<()> {
        if !self.stage_scales.is_empty() && self.stage_scales.len() != stages {
            return Err(Error::invalid(
                "stage_scales",
                format!("{:?}", self.stage_scales),
                format!("needs one factor per cascade stage ({stages}) or none"),
            ));
        }
        Ok(())
    }

    /// Set the L2-Hys clip threshold.
    pub fn clip(mut self, v: f32) -> Self {
        self.clip = v;
        self
    }

    /// Turn spatial (bilinear) cell interpolation on or off.
    pub fn spatial_interpolation(mut self, v: bool) -> Self {
        self.spatial_interpolation = v;
        self
    }

    /// Validate into a [`HogSpec`], naming the first bad value.
    pub fn check(&self) -> Result<HogSpec> {
        let p = self;
        if !(p.canonical_face_size.is_finite() && p.canonical_face_size >= 4.0) {
            return Err(Error::invalid(
                "canonical_face_size",
                p.canonical_face_size,
                "must be a finite number of pixels >= 4",
            ));
        }
        if !(2..=256).contains(&p.patch_size) {
            return Err(Error::invalid("patch_size", p.patch_size, "must be in 2..=256"));
        }
        if p.cell_size == 0 || !p.patch_size.is_multiple_of(p.cell_size) {
            return Err(Error::invalid(
                "cell_size",
                p.cell_size,
                format!("must be positive and divide patch_size = {}", p.patch_size),
            ));
        }
        if !(2..=64).contains(&p.n_bins) {
            return Err(Error::invalid("n_bins", p.n_bins, "must be in 2..=64"));
        }
        let cells = p.patch_size / p.cell_size;
        if p.block_size == 0 || p.block_size > cells {
            return Err(Error::invalid(
                "block_size",
                p.block_size,
                format!("must be in 1..={cells} (cells per patch side)"),
            ));
        }
        if p.scales.is_empty() {
            return Err(Error::invalid("scales", "[]", "at least one scale is needed"));
        }
        if let Some(s) = p
            .scales
            .iter()
            .find(|s| !(s.is_finite() && **s > 0.0 && **s <= 64.0))
        {
            return Err(Error::invalid("scales", s, "every scale must be in (0, 64]"));
        }
        let widest = p.scales.iter().fold(0.0f32, |a, b| a.max(*b));
        if let Some(f) = p
            .stage_scales
            .iter()
            .find(|f| !(f.is_finite() && **f > 0.0 && **f * widest <= 64.0))
        {
            return Err(Error::invalid(
                "stage_scales",
                f,
                "every factor must be positive and keep every scale in (0, 64]",
            ));
        }
        if !(p.clip.is_finite() && p.clip > 0.0 && p.clip <= 1.0) {
            return Err(Error::invalid("clip", p.clip, "must be in (0, 1]"));
        }
        let blocks = cells - p.block_size + 1;
        let block_len = p.block_size * p.block_size * p.n_bins;
        let per_scale_len = blocks * blocks * block_len;
        Ok(HogSpec {
            params: p.clone(),
            cells_per_side: cells,
            blocks_per_side: blocks,
            block_len,
            per_scale_len,
            per_landmark_len: per_scale_len * p.scales.len(),
        })
    }
}

/// Validated HOG parameters with the derived sizes; code holding one may assume it is valid.
#[derive(Clone, Debug, PartialEq)]
pub struct HogSpec {
    params: HogParams,
    /// Cells per patch side.
    pub cells_per_side: usize,
    /// Block positions per patch side (blocks slide by one cell).
    pub blocks_per_side: usize,
    /// Values per block: `block_size^2 * n_bins`.
    pub block_len: usize,
    /// Values per landmark and scale.
    pub per_scale_len: usize,
    /// Values per landmark over all scales.
    pub per_landmark_len: usize,
}

impl HogSpec {
    pub fn params(&self) -> &HogParams {
        &self.params
    }

    /// Total descriptor length for a shape of `n_landmarks` points.
    pub fn dim(&self, n_landmarks: usize) -> usize {
        self.per_landmark_len * n_landmarks
    }

    /// Samples per side of the sampled patch, including the one-sample border the central
    /// differences need.
    pub fn sampled_side(&self) -> usize {
        self.params.patch_size + 2
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn default_sizes() {
        let spec = HogParams::default().check().unwrap();
        assert_eq!(spec.cells_per_side, 2);
        assert_eq!(spec.blocks_per_side, 1);
        assert_eq!(spec.block_len, 32);
        assert_eq!(spec.per_landmark_len, 64);
        assert_eq!(spec.dim(68), 4352);
    }

    #[test]
    fn overlapping_blocks_count() {
        let spec = HogParams::new()
            .patch_size(24)
            .cell_size(4)
            .block_size(2)
            .n_bins(9)
            .scales(vec![1.0])
            .check()
            .unwrap();
        // 6x6 cells, 5x5 block positions, 36 values per block.
        assert_eq!(spec.per_landmark_len, 25 * 36);
    }

    #[test]
    fn bad_values_are_named() {
        let cases: Vec<(HogParams, &str)> = vec![
            (HogParams::new().cell_size(5), "cell_size"),
            (HogParams::new().patch_size(1), "patch_size"),
            (HogParams::new().n_bins(1), "n_bins"),
            (HogParams::new().block_size(3), "block_size"),
            (HogParams::new().scales(vec![]), "scales"),
            (HogParams::new().scales(vec![1.0, f32::NAN]), "scales"),
            (HogParams::new().clip(0.0), "clip"),
            (HogParams::new().stage_scales(vec![1.0, 0.0]), "stage_scales"),
            (HogParams::new().stage_scales(vec![40.0]), "stage_scales"),
            (HogParams::new().canonical_face_size(-1.0), "canonical_face_size"),
        ];
        for (p, name) in cases {
            match p.check() {
                Err(Error::InvalidParam { name: n, .. }) => assert_eq!(n, name),
                other => panic!("{name}: expected InvalidParam, got {other:?}"),
            }
        }
    }

    #[test]
    fn toml_round_trip_and_unknown_key() {
        let p = HogParams::new().scales(vec![1.0, 1.5, 2.5]);
        let text = toml::to_string(&p).unwrap();
        let back: HogParams = toml::from_str(&text).unwrap();
        assert_eq!(back, p);
        let partial: HogParams = toml::from_str("n_bins = 9").unwrap();
        assert_eq!(partial.n_bins, 9);
        assert_eq!(partial.patch_size, HogParams::new().patch_size);
        assert!(toml::from_str::<HogParams>("n_binz = 9").is_err());
        // No per-stage factors: the key is left out, so existing model files keep their bytes.
        assert!(!toml::to_string(&HogParams::new())
            .unwrap()
            .contains("stage_scales"));
    }

    #[test]
    fn stage_factors_scale_every_scale() {
        let p = HogParams::new()
            .scales(vec![1.0, 2.0])
            .stage_scales(vec![1.5, 0.5]);
        assert_eq!(p.at_stage(0).scales, vec![1.5, 3.0]);
        assert_eq!(p.at_stage(1).scales, vec![0.5, 1.0]);
        assert!(p.at_stage(1).stage_scales.is_empty());
        assert_eq!(HogParams::new().at_stage(3), HogParams::new());
        assert!(p.check_stages(2).is_ok());
        assert!(p.check_stages(3).is_err());
        assert!(HogParams::new().check_stages(3).is_ok());
    }
}
