//! The landmark detector: a loaded cascade model applied to a face box.
//!
//! The face is resampled into the model's normalised crop, the mean shape is placed in the box,
//! and each stage moves the shape by its descent domain's map (thesis Eq. 3.3); the result is
//! mapped back to image pixels.

use crate::features::{PreparedImage, ShapeIndexedHog};
use crate::model::cascade::{transform_box, CascadeModel, StageScratch};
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
    /// The final shape.
    pub fn shape(&self) -> &Shape {
        &self.shapes[self.shapes.len() - 1]
    }
}

#[derive(Clone, Debug)]
pub struct LandmarkDetector {
    model: CascadeModel,
    hog: ShapeIndexedHog,
}

impl LandmarkDetector {
    pub fn new(model: CascadeModel) -> Result<Self> {
        let hog = ShapeIndexedHog::new(model.hog.check()?, &model.mean_in_box)?;
        if hog.dim() != model.cascade.phi_star.len() {
            return Err(Error::Dimension {
                context: "model features (phi_star) against its HOG parameters".into(),
                expected: hog.dim(),
                got: model.cascade.phi_star.len(),
            });
        }
        Ok(LandmarkDetector { model, hog })
    }

    /// Loads a model file written by `facetrain`.
    pub fn load(path: impl AsRef<Path>) -> Result<Self> {
        Self::new(crate::model::cascade::read_model(path.as_ref())?)
    }

    pub fn model(&self) -> &CascadeModel {
        &self.model
    }

    pub fn features(&self) -> &ShapeIndexedHog {
        &self.hog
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
        Ok(self
            .detect_with_history(image, bbox)?
            .shapes
            .pop()
            .unwrap_or_else(|| Shape::zeros(0)))
    }

    /// Every stage's shape and domain (for per-stage error plots and the partition table).
    pub fn detect_with_history(&self, image: &GrayImage, bbox: &BBox) -> Result<Detection> {
        self.check_box(image, bbox)?;
        let (data, to_crop) = self.model.crop.sample(image, bbox);
        let side = self.model.crop.side();
        let prepared = PreparedImage::from_gray(side, side, data)?;
        let box_in_crop = transform_box(bbox, &to_crop);
        let mut det = self.run_prepared(&prepared, &box_in_crop)?;
        let back = to_crop.inverse();
        for s in &mut det.shapes {
            *s = s.transformed(&back);
        }
        Ok(det)
    }

    /// The cascade on an already prepared crop, with the face box in crop pixels; shapes are
    /// returned in crop pixels.
    pub fn run_prepared(&self, crop: &PreparedImage, box_in_crop: &BBox) -> Result<Detection> {
        let mut shape = crate::model::cascade::initial_shape(&self.model.mean_in_box, box_in_crop);
        let cascade = &self.model.cascade;
        let mut phi = vec![0.0f32; self.hog.dim()];
        let mut scratch = StageScratch::default();
        let mut shapes = Vec::with_capacity(cascade.stages.len() + 1);
        let mut domains = Vec::with_capacity(cascade.stages.len());
        shapes.push(shape.clone());
        for stage in &cascade.stages {
            let t: Similarity2 = self.hog.extract(crop, &shape, &mut phi)?;
            domains.push(stage.update(&phi, &cascade.phi_star, &t, &mut shape, &mut scratch));
            shapes.push(shape.clone());
        }
        Ok(Detection { shapes, domains })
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
