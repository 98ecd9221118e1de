//! A landmark model file of either family, chosen by the kind the file records: what the
//! command-line tools load when a user names a model without saying which family it is.

use super::detector::LandmarkDetector;
use super::scdm::ScdmDetector;
use crate::model::file::ModelFile;
use crate::model::scdm::SCDM_KIND;
use crate::{BBox, Result, Shape};
use image::GrayImage;
use std::path::Path;

/// A 2D-landmark cascade (SDM, GSDM-PCA, GSDM-SC) or an SCDM model.
pub enum AnyDetector {
    Cascade(Box<LandmarkDetector>),
    Scdm(Box<ScdmDetector>),
}

impl AnyDetector {
    /// Loads `path` with the reader its kind asks for; an unknown kind is the cascade reader's
    /// error (which names the kinds it accepts).
    pub fn load(path: impl AsRef<Path>) -> Result<AnyDetector> {
        let path = path.as_ref();
        if ModelFile::read(path)?.kind() == SCDM_KIND {
            Ok(AnyDetector::Scdm(Box::new(ScdmDetector::load(path)?)))
        } else {
            Ok(AnyDetector::Cascade(Box::new(LandmarkDetector::load(path)?)))
        }
    }

    /// [`LandmarkDetector::with_test_mirror`] for a cascade; SCDM has no mirrored run (its
    /// targets are 3D parameters), so asking for one is an error.
    pub fn with_test_mirror(self, on: bool) -> Result<AnyDetector> {
        match self {
            AnyDetector::Cascade(d) => Ok(AnyDetector::Cascade(Box::new(d.with_test_mirror(on)))),
            AnyDetector::Scdm(_) if on => Err(crate::Error::invalid(
                "test-time mirroring",
                SCDM_KIND,
                "is for the 2D cascades (SDM, GSDM-PCA, GSDM-SC), not SCDM",
            )),
            d => Ok(d),
        }
    }

    /// The model file's kind (`sdm`, `gsdm-pca`, `gsdm-sc`, `scdm`).
    pub fn kind(&self) -> &str {
        match self {
            AnyDetector::Cascade(d) => &d.model().kind,
            AnyDetector::Scdm(_) => SCDM_KIND,
        }
    }

    /// What the trainer recorded (training time, NME per stage, ...).
    pub fn info(&self) -> &serde_json::Value {
        match self {
            AnyDetector::Cascade(d) => &d.model().info,
            AnyDetector::Scdm(d) => &d.model().info,
        }
    }

    /// The final landmarks for one face box, in image pixels.
    pub fn detect(&self, image: &GrayImage, bbox: &BBox) -> Result<Shape> {
        match self {
            AnyDetector::Cascade(d) => d.detect(image, bbox),
            AnyDetector::Scdm(d) => Ok(d.detect(image, bbox)?.shape),
        }
    }

    /// The final landmarks and, for a cascade, its appearance score
    /// ([`LandmarkDetector::detect_with_appearance`]); SCDM does not expose its features.
    pub fn detect_with_appearance(&self, image: &GrayImage, bbox: &BBox) -> Result<(Shape, Option<f64>)> {
        match self {
            AnyDetector::Cascade(d) => d.detect_with_appearance(image, bbox),
            AnyDetector::Scdm(d) => Ok((d.detect(image, bbox)?.shape, None)),
        }
    }

    /// The initial shape and every stage's for a cascade; SCDM gives its final landmarks only
    /// (its stages move parameters, four blocks each, not one shape).
    pub fn detect_stages(&self, image: &GrayImage, bbox: &BBox) -> Result<Vec<Shape>> {
        match self {
            AnyDetector::Cascade(d) => Ok(d.detect_with_history(image, bbox)?.shapes),
            AnyDetector::Scdm(d) => Ok(vec![d.detect(image, bbox)?.shape]),
        }
    }
}
