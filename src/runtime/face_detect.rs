//! Face detection to start and restart tracking (thesis 4.2.2: coarse detection): SeetaFace's
//! funnel-structured cascade (FuSt; frontal, LAB boosted stages then SURF-MLP stages) through
//! the `rustface` crate, and [`BoxMapping`], which moves a detector box to the box convention a
//! landmark model was trained with.
//!
//! The model (`seeta_fd_frontal_v1.0.bin`, BSD-2-Clause, shipped inside the `rustface` package)
//! is embedded at compile time by `build.rs` from cargo's copy of that package; see there.

use crate::stats::median;
use crate::{BBox, Error, Result};
use image::GrayImage;
use serde::{Deserialize, Serialize};
use std::path::Path;

/// The detector's settings (rustface's, with SeetaFace's names).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct FaceDetectorParams {
    /// Smallest face side searched, pixels (at least 20, the cascade's window).
    pub min_face_size: u32,
    /// Largest face side searched, pixels (`None`: the image's shorter side).
    pub max_face_size: Option<u32>,
    /// Detections scoring below this are dropped (SeetaFace suggests 0.95, 2.0, 2.8 or 4.5).
    pub score_threshold: f64,
    /// Size ratio between pyramid levels, in (0.1, 0.99).
    pub pyramid_scale: f32,
    /// Sliding-window step in pixels, both directions.
    pub window_step: u32,
    /// In-plane angles (degrees, clockwise) searched besides upright, for rolled heads: the
    /// image is rotated about its centre by each and searched again (one more search each).
    pub extra_rolls_deg: Vec<f32>,
}

impl Default for FaceDetectorParams {
    fn default() -> Self {
        FaceDetectorParams {
            min_face_size: 40,
            max_face_size: None,
            score_threshold: 2.0,
            pyramid_scale: 0.8,
            window_step: 4,
            extra_rolls_deg: Vec::new(),
        }
    }
}

impl FaceDetectorParams {
    pub fn new() -> Self {
        Self::default()
    }

    /// Smallest face side searched, pixels.
    pub fn min_face_size(mut self, px: u32) -> Self {
        self.min_face_size = px;
        self
    }

    /// Largest face side searched, pixels.
    pub fn max_face_size(mut self, px: Option<u32>) -> Self {
        self.max_face_size = px;
        self
    }

    /// Score below which detections are dropped.
    pub fn score_threshold(mut self, t: f64) -> Self {
        self.score_threshold = t;
        self
    }

    /// Size ratio between pyramid levels.
    pub fn pyramid_scale(mut self, s: f32) -> Self {
        self.pyramid_scale = s;
        self
    }

    /// Sliding-window step, pixels.
    pub fn window_step(mut self, px: u32) -> Self {
        self.window_step = px;
        self
    }

    /// In-plane angles searched besides upright, degrees.
    pub fn extra_rolls_deg(mut self, angles: Vec<f32>) -> Self {
        self.extra_rolls_deg = angles;
        self
    }

    /// Validates the ranges rustface would otherwise panic on.
    pub fn check(&self) -> Result<FaceDetectorParams> {
        if self.min_face_size < 20 {
            return Err(Error::invalid(
                "face_detector.min_face_size",
                self.min_face_size,
                "must be >= 20 (the cascade's window)",
            ));
        }
        if let Some(max) = self.max_face_size {
            if max < self.min_face_size {
                return Err(Error::invalid(
                    "face_detector.max_face_size",
                    max,
                    "must be >= min_face_size",
                ));
            }
        }
        if !(self.score_threshold.is_finite() && self.score_threshold > 0.0) {
            return Err(Error::invalid(
                "face_detector.score_threshold",
                self.score_threshold,
                "must be > 0",
            ));
        }
        if !(self.pyramid_scale > 0.1 && self.pyramid_scale < 0.99) {
            return Err(Error::invalid(
                "face_detector.pyramid_scale",
                self.pyramid_scale,
                "must be in (0.1, 0.99)",
            ));
        }
        if !(1..=64).contains(&self.window_step) {
            return Err(Error::invalid(
                "face_detector.window_step",
                self.window_step,
                "must be in 1..=64",
            ));
        }
        if let Some(a) = self
            .extra_rolls_deg
            .iter()
            .find(|a| !(a.is_finite() && a.abs() <= 90.0 && **a != 0.0))
        {
            return Err(Error::invalid(
                "face_detector.extra_rolls_deg",
                a,
                "angles must be non-zero, within +-90 degrees",
            ));
        }
        Ok(self.clone())
    }
}

/// One detected face: its box (0-based pixels, as the cascade's window), score, and the
/// in-plane angle of the search that found it (0 upright; with `extra_rolls_deg`, the face's
/// roll is about minus this).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct FaceCandidate {
    pub bbox: BBox,
    pub score: f64,
    pub search_roll_deg: f32,
}

/// Overlap above which the weaker of two detections is the same face.
const SAME_FACE_IOU: f64 = 0.3;

/// The SeetaFace frontal detector with fixed settings.
#[derive(Clone)]
pub struct FaceDetector {
    params: FaceDetectorParams,
    model: rustface::Model,
}

#[cfg(facecap_seeta_embedded)]
fn embedded_model() -> Option<&'static [u8]> {
    Some(include_bytes!(env!("FACECAP_SEETA_MODEL_PATH")))
}

#[cfg(not(facecap_seeta_embedded))]
fn embedded_model() -> Option<&'static [u8]> {
    None
}

impl FaceDetector {
    /// The detector with the embedded SeetaFace model.
    pub fn new(params: &FaceDetectorParams) -> Result<FaceDetector> {
        let bytes = embedded_model().ok_or_else(|| Error::ModelFile {
            path: "seeta_fd_frontal_v1.0.bin".into(),
            msg: "facecap was built without the SeetaFace model: rebuild with FACECAP_SEETA_MODEL set \
                  to the path of the rustface package's model/seeta_fd_frontal_v1.0.bin, or use \
                  FaceDetector::from_model_file"
                .into(),
        })?;
        Self::from_model_bytes(params, bytes, Path::new("<embedded seeta_fd_frontal_v1.0.bin>"))
    }

    /// The detector with a SeetaFace model read from `path`.
    pub fn from_model_file(params: &FaceDetectorParams, path: &Path) -> Result<FaceDetector> {
        let bytes = std::fs::read(path).map_err(|e| Error::io(path, e))?;
        Self::from_model_bytes(params, &bytes, path)
    }

    fn from_model_bytes(params: &FaceDetectorParams, bytes: &[u8], label: &Path) -> Result<FaceDetector> {
        let params = params.check()?;
        // The reader indexes into what it read, so a corrupt file can panic instead of failing.
        let model = std::panic::catch_unwind(|| rustface::read_model(std::io::Cursor::new(bytes)))
            .map_err(|_| Error::ModelFile {
                path: label.to_path_buf(),
                msg: "corrupt SeetaFace model".into(),
            })?
            .map_err(|e| Error::ModelFile {
                path: label.to_path_buf(),
                msg: format!("cannot read SeetaFace model: {e}"),
            })?;
        Ok(FaceDetector { params, model })
    }

    pub fn params(&self) -> &FaceDetectorParams {
        &self.params
    }

    /// Faces in `image`, best score first. An image smaller than the smallest face gives none.
    pub fn detect(&self, image: &GrayImage) -> Vec<FaceCandidate> {
        let (w, h) = image.dimensions();
        if w < self.params.min_face_size || h < self.params.min_face_size {
            return Vec::new();
        }
        let mut faces = self.search(image, 0.0);
        if !self.params.extra_rolls_deg.is_empty() {
            use imageproc::geometric_transformations::{warp, Interpolation, Projection};
            let (cx, cy) = (0.5 * w as f32, 0.5 * h as f32);
            let fill = image::Luma([
                (image.as_raw().iter().map(|&v| v as u64).sum::<u64>() / (w as u64 * h as u64)) as u8
            ]);
            for &a in &self.params.extra_rolls_deg {
                // Maps original positions to where the rotated image shows them.
                let p = Projection::translate(cx, cy)
                    * Projection::rotate(a.to_radians())
                    * Projection::translate(-cx, -cy);
                let turned = warp(
                    image,
                    p,
                    Interpolation::Bilinear,
                    imageproc::geometric_transformations::Border::Constant(fill),
                );
                let back = p.invert();
                for mut f in self.search(&turned, a) {
                    let [x, y] = f.bbox.centre();
                    let (ox, oy) = back * (x, y);
                    f.bbox = BBox::new(
                        ox - 0.5 * f.bbox.width,
                        oy - 0.5 * f.bbox.height,
                        f.bbox.width,
                        f.bbox.height,
                    );
                    faces.push(f);
                }
            }
            faces.sort_by(|a, b| b.score.total_cmp(&a.score));
            // Greedy non-maximum suppression across the searches.
            let mut kept: Vec<FaceCandidate> = Vec::with_capacity(faces.len());
            for f in faces {
                if kept.iter().all(|k| iou(&k.bbox, &f.bbox) <= SAME_FACE_IOU) {
                    kept.push(f);
                }
            }
            return kept;
        }
        faces
    }

    /// One upright search of `image`, tagged with the angle it was rotated by.
    fn search(&self, image: &GrayImage, roll_deg: f32) -> Vec<FaceCandidate> {
        let (w, h) = image.dimensions();
        // rustface's detector holds scratch buffers behind a non-Send trait object, so one is
        // made per call from the shared model (a copy of about 1 MB, small beside the search).
        let mut det = rustface::create_detector_with_model(self.model.clone());
        det.set_min_face_size(self.params.min_face_size);
        if let Some(max) = self.params.max_face_size {
            det.set_max_face_size(max);
        }
        det.set_score_thresh(self.params.score_threshold);
        det.set_pyramid_scale_factor(self.params.pyramid_scale);
        det.set_slide_window_step(self.params.window_step, self.params.window_step);
        let data = rustface::ImageData::new(image.as_raw(), w, h);
        let mut faces: Vec<FaceCandidate> = det
            .detect(&data)
            .iter()
            .map(|f| {
                let r = f.bbox();
                FaceCandidate {
                    bbox: BBox::new(r.x() as f32, r.y() as f32, r.width() as f32, r.height() as f32),
                    score: f.score(),
                    search_roll_deg: roll_deg,
                }
            })
            .collect();
        faces.sort_by(|a, b| b.score.total_cmp(&a.score));
        faces
    }
}

/// Intersection over union of two boxes (0 when either is empty).
pub fn iou(a: &BBox, b: &BBox) -> f64 {
    let ix = ((a.x + a.width).min(b.x + b.width) - a.x.max(b.x)).max(0.0) as f64;
    let iy = ((a.y + a.height).min(b.y + b.height) - a.y.max(b.y)).max(0.0) as f64;
    let inter = ix * iy;
    let union = (a.width * a.height) as f64 + (b.width * b.height) as f64 - inter;
    if union > 0.0 {
        inter / union
    } else {
        0.0
    }
}

/// The `kind` key a box-mapping file carries.
pub const BOX_MAPPING_KIND: &str = "facecap-box-mapping";
pub const BOX_MAPPING_VERSION: u32 = 1;

/// Maps a detector box to a landmark model's box convention:
/// centre' = centre + (dx w, dy h), w' = scale_x w, h' = scale_y h.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BoxMapping {
    /// Always [`BOX_MAPPING_KIND`].
    pub kind: String,
    pub version: u32,
    /// The box convention mapped to (for example `dataset` or `landmark-box-x1.10`).
    pub target: String,
    /// Centre shift as fractions of the detector box's width and height.
    pub dx: f64,
    pub dy: f64,
    /// Target width and height over the detector box's.
    pub scale_x: f64,
    pub scale_y: f64,
    /// Pairs the mapping was fitted on (0 for a hand-made one).
    pub pairs: usize,
    /// Median absolute deviations of the four per-pair estimates (dx, dy, scale_x, scale_y):
    /// how far one face's ideal mapping strays from this one.
    pub spread: [f64; 4],
}

impl BoxMapping {
    /// A mapping from its four numbers (not fitted).
    pub fn new(target: &str, dx: f64, dy: f64, scale_x: f64, scale_y: f64) -> BoxMapping {
        BoxMapping {
            kind: BOX_MAPPING_KIND.into(),
            version: BOX_MAPPING_VERSION,
            target: target.into(),
            dx,
            dy,
            scale_x,
            scale_y,
            pairs: 0,
            spread: [0.0; 4],
        }
    }

    /// The mapping that leaves boxes as they are.
    pub fn identity() -> BoxMapping {
        BoxMapping::new("detector", 0.0, 0.0, 1.0, 1.0)
    }

    /// Fits the mapping to `(detector box, target box)` pairs: each pair gives its own exact
    /// offsets and scales, and the mapping takes their medians (robust to up to half the pairs
    /// being mismatched detections).
    pub fn fit(target: &str, pairs: &[(BBox, BBox)]) -> Result<BoxMapping> {
        let good: Vec<&(BBox, BBox)> = pairs
            .iter()
            .filter(|(d, t)| d.is_valid() && t.is_valid())
            .collect();
        if good.is_empty() {
            return Err(Error::numerical(
                "BoxMapping::fit",
                format!("no valid box pairs among {}", pairs.len()),
            ));
        }
        let mut per: [Vec<f64>; 4] = Default::default();
        for (d, t) in good.iter().copied() {
            let (cd, ct) = (d.centre(), t.centre());
            per[0].push(((ct[0] - cd[0]) / d.width) as f64);
            per[1].push(((ct[1] - cd[1]) / d.height) as f64);
            per[2].push((t.width / d.width) as f64);
            per[3].push((t.height / d.height) as f64);
        }
        let med: Vec<f64> = per
            .iter_mut()
            .map(|v| median(v.iter().copied()).unwrap_or(f64::NAN))
            .collect();
        let mut spread = [0.0; 4];
        for k in 0..4 {
            let dev: Vec<f64> = per[k].iter().map(|v| (v - med[k]).abs()).collect();
            spread[k] = median(dev.iter().copied()).unwrap_or(f64::NAN);
        }
        let mut m = BoxMapping::new(target, med[0], med[1], med[2], med[3]);
        m.pairs = good.len();
        m.spread = spread;
        m.validate()
            .map_err(|msg| Error::numerical("BoxMapping::fit", msg))?;
        Ok(m)
    }

    /// The detector box moved to the target convention.
    pub fn apply(&self, det: &BBox) -> BBox {
        let c = det.centre();
        let (w, h) = (self.scale_x as f32 * det.width, self.scale_y as f32 * det.height);
        let cx = c[0] + self.dx as f32 * det.width;
        let cy = c[1] + self.dy as f32 * det.height;
        BBox::new(cx - 0.5 * w, cy - 0.5 * h, w, h)
    }

    /// `Err(key: reason)` for values no real mapping has.
    fn validate(&self) -> std::result::Result<(), String> {
        for (key, v) in [("dx", self.dx), ("dy", self.dy)] {
            if !(v.is_finite() && v.abs() <= 2.0) {
                return Err(format!("{key}: {v} is not a centre shift in [-2, 2] box sizes"));
            }
        }
        for (key, v) in [("scale_x", self.scale_x), ("scale_y", self.scale_y)] {
            if !(v.is_finite() && (0.1..=10.0).contains(&v)) {
                return Err(format!("{key}: {v} is not a scale in [0.1, 10]"));
            }
        }
        if self.spread.iter().any(|s| !(s.is_finite() && *s >= 0.0)) {
            return Err(format!("spread: {:?} must be finite and >= 0", self.spread));
        }
        Ok(())
    }

    /// Reads and checks a mapping file (JSON).
    pub fn load(path: &Path) -> Result<BoxMapping> {
        let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
        let m: BoxMapping =
            serde_json::from_str(&text).map_err(|e| Error::parse(path, e.line(), e.to_string()))?;
        let bad = |key: &str, msg: String| Error::Config {
            path: path.to_path_buf(),
            key: key.into(),
            msg,
        };
        if m.kind != BOX_MAPPING_KIND {
            return Err(bad("kind", format!("`{}` is not `{BOX_MAPPING_KIND}`", m.kind)));
        }
        if m.version != BOX_MAPPING_VERSION {
            return Err(bad(
                "version",
                format!("{} is not the supported version {BOX_MAPPING_VERSION}", m.version),
            ));
        }
        m.validate().map_err(|msg| {
            let key = msg.split(':').next().unwrap_or("mapping").to_string();
            bad(&key, msg)
        })?;
        Ok(m)
    }

    /// Writes the mapping as pretty JSON, atomically.
    pub fn save(&self, path: &Path) -> Result<()> {
        let mut text =
            serde_json::to_string_pretty(self).map_err(|e| Error::parse(path, 0, e.to_string()))?;
        text.push('\n');
        crate::io::write_atomic_bytes(path, text.as_bytes())
    }
}

/// Median of a non-empty slice (sorts it).
#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn iou_of_hand_computed_boxes() {
        let a = BBox::new(0.0, 0.0, 10.0, 10.0);
        assert_eq!(iou(&a, &a), 1.0);
        assert_eq!(iou(&a, &BBox::new(20.0, 0.0, 5.0, 5.0)), 0.0);
        // Overlap 5x10 = 50 of union 150.
        assert!((iou(&a, &BBox::new(5.0, 0.0, 10.0, 10.0)) - 1.0 / 3.0).abs() < 1e-12);
    }

    #[test]
    fn detector_can_be_shared_across_threads() {
        fn shareable<T: Send + Sync>() {}
        shareable::<FaceDetector>();
        shareable::<BoxMapping>();
    }

    #[test]
    fn params_check_rejects_what_rustface_would_panic_on() {
        assert!(FaceDetectorParams::new().check().is_ok());
        assert!(FaceDetectorParams::new().min_face_size(19).check().is_err());
        assert!(FaceDetectorParams::new().score_threshold(0.0).check().is_err());
        assert!(FaceDetectorParams::new().pyramid_scale(1.0).check().is_err());
        assert!(FaceDetectorParams::new().window_step(0).check().is_err());
        assert!(FaceDetectorParams::new().max_face_size(Some(30)).check().is_err());
    }
}
