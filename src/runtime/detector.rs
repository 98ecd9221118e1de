//! The landmark detector: a loaded cascade model applied to a face box.
//!
//! The face is resampled into the model's normalised crop, the mean shape is placed in the box,
//! and each stage moves the shape by its descent domain's map (thesis Eq. 3.3); the result is
//! mapped back to image pixels.

use crate::features::transform_box;
use crate::features::{PreparedImage, ShapeIndexedHog, StageFeatures};
use crate::model::cascade::{apply_canonical_increment, Cascade, CascadeModel};
use crate::model::linear::{HalfProjection, Projection};
use crate::runtime::descent::{descend, half_bases, DescentModel, DescentTrace, StepScratch};
use crate::runtime::folded::FoldedStage;
use crate::shape::{BBox, Shape, Similarity2};
use crate::{Error, Result};
use image::GrayImage;
use rayon::prelude::*;
use std::path::Path;

/// Every stage's shape (initial first) and the domain each stage chose, in image pixels.
#[derive(Clone, Debug, PartialEq)]
pub struct Detection {
    pub shapes: Vec<Shape>,
    pub domains: Vec<usize>,
}

impl Detection {
    /// An empty record for a cascade of `stages` stages.
    fn for_stages(stages: usize) -> Detection {
        Detection {
            shapes: Vec::with_capacity(stages + 1),
            domains: Vec::with_capacity(stages),
        }
    }

    /// The final shape.
    pub fn shape(&self) -> &Shape {
        &self.shapes[self.shapes.len() - 1]
    }
}

#[derive(Clone, Debug)]
pub struct LandmarkDetector {
    model: CascadeModel,
    hog: StageFeatures,
    /// Per stage, the basis kept in f16 where it came from an f16 model file and the stage is
    /// not folded.
    half: Vec<Option<HalfProjection>>,
    /// Per stage, the basis multiplied into its rule and maps where that applies.
    folded: Vec<Option<FoldedStage>>,
    /// Test-time mirroring: the cascade also runs on the horizontally flipped crop and the two
    /// shapes are averaged; the value is the annotations' offset right of the pixel centre
    /// (image pixels, the training config's `annotation_dx`), which the flip keeps.
    mirror: Option<f32>,
}

impl LandmarkDetector {
    pub fn new(model: CascadeModel) -> Result<Self> {
        Self::with_folding(model, true)
    }

    /// As [`new`](Self::new) with the stage bases kept apart from the maps: the plain per-stage
    /// arithmetic, for comparisons with the folded detector.
    pub fn unfolded(model: CascadeModel) -> Result<Self> {
        Self::with_folding(model, false)
    }

    fn with_folding(model: CascadeModel, fold: bool) -> Result<Self> {
        let hog = StageFeatures::new(&model.hog, model.cascade.stages.len(), &model.mean_in_box)?;
        if let Some(bad) = model.cascade.phi_star.iter().find(|p| p.len() != hog.dim()) {
            return Err(Error::Dimension {
                context: "model features (phi_star) against its HOG parameters".into(),
                expected: hog.dim(),
                got: bad.len(),
            });
        }
        if hog.count() != model.cascade.phi_star.len() {
            return Err(Error::Dimension {
                context: "mean features (phi_star) against the stages' feature sets".into(),
                expected: hog.count(),
                got: model.cascade.phi_star.len(),
            });
        }
        Ok(Self::assemble(model, hog, fold))
    }

    fn assemble(model: CascadeModel, hog: StageFeatures, fold: bool) -> Self {
        let folded: Vec<Option<FoldedStage>> = model
            .cascade
            .stages
            .iter()
            .map(|st| fold.then(|| FoldedStage::fold(st)).flatten())
            .collect();
        let half = half_bases(
            model
                .cascade
                .stages
                .iter()
                .zip(&folded)
                .map(|(st, f)| st.projection.as_ref().filter(|_| f.is_none())),
        );
        LandmarkDetector {
            model,
            hog,
            half,
            folded,
            mirror: None,
        }
    }

    /// Turns test-time mirroring on or off: every detection also runs the cascade on the
    /// mirror image of the face's crop (the flip the trainer's `mirror` applies, with the model's
    /// recorded `annotation_dx`) and returns the mean of the two shapes, for twice the time.
    pub fn with_test_mirror(mut self, on: bool) -> Self {
        self.mirror = on.then(|| self.model.annotation_dx());
        self
    }

    pub fn test_mirror(&self) -> bool {
        self.mirror.is_some()
    }

    /// Loads a model file written by `facetrain`.
    pub fn load(path: impl AsRef<Path>) -> Result<Self> {
        Self::new(crate::model::cascade::read_model(path.as_ref())?)
    }

    pub fn model(&self) -> &CascadeModel {
        &self.model
    }

    /// The features stage `k` reads.
    pub fn features(&self, k: usize) -> &ShapeIndexedHog {
        self.hog.stage(k)
    }

    fn check_box(&self, image: &GrayImage, bbox: &BBox) -> Result<()> {
        if !bbox.is_valid() {
            return Err(Error::invalid(
                "face box",
                format!("{bbox:?}"),
                "must be finite with positive size",
            ));
        }
        if image.width() == 0 || image.height() == 0 {
            return Err(Error::invalid(
                "image",
                "0 pixels",
                "cannot detect in an empty image",
            ));
        }
        Ok(())
    }

    /// The final shape for one face box.
    pub fn detect(&self, image: &GrayImage, bbox: &BBox) -> Result<Shape> {
        let (prepared, box_in_crop, to_crop) = self.prepare(image, bbox)?;
        let shape = self.run_mirrored(&prepared, &box_in_crop, &to_crop, None)?;
        Ok(shape.transformed(&to_crop.inverse()))
    }

    /// [`LandmarkDetector::detect`] and how unlike a face the crop looks under the final
    /// landmarks: the relative distance of the shape-indexed HOG there to the model's mean
    /// feature at the truth (`phi_star`, Eq. 3.2), on the same crop the cascade read. The
    /// tracker's fit residual misses a cascade that slid onto background or a clamped image
    /// border, because it still returns a face-like shape there; the features do not look like
    /// a face. `None` for the score when `phi_star` is zero.
    pub fn detect_with_appearance(&self, image: &GrayImage, bbox: &BBox) -> Result<(Shape, Option<f64>)> {
        let (prepared, box_in_crop, to_crop) = self.prepare(image, bbox)?;
        let shape = self.run_mirrored(&prepared, &box_in_crop, &to_crop, None)?;
        // The last stage's features: the finest where the stages sample coarse to fine.
        let last = self.model.cascade.stages.len().saturating_sub(1);
        let mut phi = vec![0.0f32; self.hog.dim()];
        self.hog.stage(last).extract(&prepared, &shape, &mut phi)?;
        let star = self.model.cascade.phi_star(last);
        let (mut num, mut den) = (0.0f64, 0.0f64);
        for (a, b) in phi.iter().zip(star) {
            num += ((a - b) as f64).powi(2);
            den += (*b as f64).powi(2);
        }
        let score = (den > 0.0).then(|| (num / den).sqrt());
        Ok((shape.transformed(&to_crop.inverse()), score))
    }

    /// Every stage's shape and domain (for per-stage error plots and the partition table).
    pub fn detect_with_history(&self, image: &GrayImage, bbox: &BBox) -> Result<Detection> {
        let (prepared, box_in_crop, to_crop) = self.prepare(image, bbox)?;
        let mut det = Detection::for_stages(self.model.cascade.stages.len());
        self.run_mirrored(&prepared, &box_in_crop, &to_crop, Some(&mut det))?;
        let back = to_crop.inverse();
        for s in &mut det.shapes {
            *s = s.transformed(&back);
        }
        Ok(det)
    }

    /// The face's crop with its pyramid, the box in crop pixels and the image -> crop map.
    fn prepare(&self, image: &GrayImage, bbox: &BBox) -> Result<(PreparedImage, BBox, Similarity2)> {
        self.check_box(image, bbox)?;
        let (data, to_crop) = self.model.crop.sample(image, bbox);
        let side = self.model.crop.side();
        // A crop of an 8-bit image: side x side (side >= 8) values in [0, 1], so the finiteness
        // scan of `from_gray` (2 % of a detection) has nothing to find.
        let prepared = PreparedImage::from_checked_gray(side, side, data, usize::MAX);
        Ok((prepared, transform_box(bbox, &to_crop), to_crop))
    }

    /// The cascade on an already prepared crop, with the face box in crop pixels; shapes are
    /// returned in crop pixels.
    pub fn run_prepared(&self, crop: &PreparedImage, box_in_crop: &BBox) -> Result<Detection> {
        let mut det = Detection::for_stages(self.model.cascade.stages.len());
        self.run(crop, box_in_crop, Some(&mut det))?;
        Ok(det)
    }

    /// [`Self::run`], and with test-time mirroring the mean of it and the cascade's shapes on
    /// the flipped crop (every stage's, where `history` is given; the domains stay the unflipped
    /// run's). `to_crop` gives the crop's scale for the annotation offset.
    fn run_mirrored(
        &self,
        crop: &PreparedImage,
        box_in_crop: &BBox,
        to_crop: &Similarity2,
        history: Option<&mut Detection>,
    ) -> Result<Shape> {
        let Some(dx) = self.mirror else {
            return self.run(crop, box_in_crop, history);
        };
        let side = self.model.crop.side();
        // The trainer's flip (`train::data::flip`): labels `dx` right of their content stay so.
        let axis = side as f32 - 1.0 + 2.0 * dx * to_crop.scale();
        let flipped = PreparedImage::from_checked_gray(
            side,
            side,
            crate::features::crop::flip_rows(crop.level(0).data(), side),
            usize::MAX,
        );
        let flipped_box = box_in_crop.mirrored(axis);
        let perm = &self.model.scheme.mirror;
        let mean = |a: &Shape, b: &Shape| -> Shape {
            let mut out = a.clone();
            for (o, y) in out.as_flat_mut().iter_mut().zip(b.mirrored(axis, perm).as_flat()) {
                *o = 0.5 * (*o + y);
            }
            out
        };
        match history {
            None => {
                let a = self.run(crop, box_in_crop, None)?;
                let b = self.run(&flipped, &flipped_box, None)?;
                Ok(mean(&a, &b))
            }
            Some(h) => {
                let mut other = Detection::for_stages(self.model.cascade.stages.len());
                let a = self.run(crop, box_in_crop, Some(&mut *h))?;
                let b = self.run(&flipped, &flipped_box, Some(&mut other))?;
                for (s, t) in h.shapes.iter_mut().zip(&other.shapes) {
                    *s = mean(s, t);
                }
                Ok(mean(&a, &b))
            }
        }
    }

    /// The final shape in crop pixels; every stage's shape and domain go to `history` if given.
    fn run(
        &self,
        crop: &PreparedImage,
        box_in_crop: &BBox,
        history: Option<&mut Detection>,
    ) -> Result<Shape> {
        let mut shape = crate::features::initial_shape(&self.model.mean_in_box, box_in_crop);
        let cascade = DetectionCascade {
            cascade: &self.model.cascade,
            folded: &self.folded,
        };
        let Some(h) = history else {
            return descend(&cascade, &self.hog, &self.half, crop, &mut shape, None);
        };
        let mut trace = DescentTrace {
            shapes: std::mem::take(&mut h.shapes),
            domains: std::mem::take(&mut h.domains),
        };
        let out = descend(
            &cascade,
            &self.hog,
            &self.half,
            crop,
            &mut shape,
            Some(&mut trace),
        );
        h.shapes = trace.shapes;
        h.domains = trace.domains;
        out
    }

    /// The descent domain chosen at each stage.
    pub fn domain_of(&self, image: &GrayImage, bbox: &BBox) -> Result<Vec<usize>> {
        Ok(self.detect_with_history(image, bbox)?.domains)
    }

    /// Many faces in parallel; one result per face, in order.
    pub fn detect_batch(&self, faces: &[(&GrayImage, BBox)]) -> Vec<Result<Shape>> {
        faces.par_iter().map(|(img, b)| self.detect(img, b)).collect()
    }
}

/// A cascade and, per stage, its folded form where it has one.
struct DetectionCascade<'a> {
    cascade: &'a Cascade,
    folded: &'a [Option<FoldedStage>],
}

/// SDM, GSDM-PCA and GSDM-SC in the detection loop: one step per stage, the shape increment of
/// the domain the stage's rule picks from the features, mapped back to the image (Eq. 3.3).
impl DescentModel for DetectionCascade<'_> {
    type State = Shape;

    fn phi_star(&self, stage: usize) -> &[f32] {
        self.cascade.phi_star(stage)
    }

    fn stages(&self) -> usize {
        self.cascade.stages.len()
    }

    fn steps(&self) -> usize {
        1
    }

    fn projection(&self, stage: usize) -> Option<&Projection> {
        match self.folded[stage] {
            // A folded stage's maps take the raw residual.
            Some(_) => None,
            None => self.cascade.stages[stage].projection.as_ref(),
        }
    }

    fn landmarks(&self, shape: &Shape) -> Shape {
        shape.clone()
    }

    fn stage_domain(&self, _stage: usize, _shape: &Shape) -> usize {
        0
    }

    fn step(
        &self,
        stage: usize,
        _step: usize,
        _stage_domain: usize,
        z: &[f32],
        to_canonical: &Similarity2,
        shape: &mut Shape,
        scratch: &mut StepScratch,
    ) -> usize {
        let d = match &self.folded[stage] {
            Some(f) => f.increment(z, &mut scratch.delta, &mut scratch.estimate),
            None => {
                self.cascade.stages[stage].increment_reduced(z, &mut scratch.delta, &mut scratch.estimate)
            }
        };
        apply_canonical_increment(shape, &scratch.delta, to_canonical);
        d
    }
}
