//! From cropped training faces to a `CascadeModel`: the mean shape, the perturbed initial
//! shapes, the HOG feature function and the cascade trainer put together.

use crate::features::FaceCrop;
use crate::features::{HogParams, ShapeIndexedHog};
pub use crate::metrics::normalising_distance;
use crate::model::cascade::CascadeModel;
use crate::scheme::LandmarkScheme;
use crate::shape::Shape;
use crate::train::cascade::{CascadeSpec, CascadeTrainer, TrainingReport, TrainingSample};
use crate::train::data::{CropFace, HogFeatures};
use crate::train::partition::PartitionKind;
use crate::train::perturb::{mean_shape_in_box, PerturbParams};
use crate::Result;

/// Everything needed besides the faces.
#[derive(Clone, Debug)]
pub struct PipelineSpec {
    pub scheme: LandmarkScheme,
    pub hog: HogParams,
    pub crop: FaceCrop,
    pub cascade: CascadeSpec,
    pub perturb: PerturbParams,
}

pub fn kind_name(kind: PartitionKind) -> &'static str {
    match kind {
        PartitionKind::None => "sdm",
        PartitionKind::Pca => "gsdm-pca",
        PartitionKind::SignCorrelation => "gsdm-sc",
    }
}

/// Trains a detector on cropped faces; `info` is stored in the model beside the stage logs.
pub fn train_on_faces(
    faces: &[CropFace],
    spec: &PipelineSpec,
    info: serde_json::Value,
) -> Result<(CascadeModel, TrainingReport)> {
    let pairs: Vec<(&Shape, crate::BBox)> = faces.iter().map(|f| (&f.truth, f.bbox)).collect();
    let mean_in_box = mean_shape_in_box(&pairs)?;
    let hog = ShapeIndexedHog::new(spec.hog.check()?, &mean_in_box)?;
    let seed = spec.cascade.params.seed;
    let samples: Vec<TrainingSample> = faces
        .iter()
        .enumerate()
        .flat_map(|(i, f)| {
            let norm = normalising_distance(&spec.scheme, &f.truth);
            spec.perturb
                .initial_shapes(&mean_in_box, &f.bbox, i, seed)
                .into_iter()
                .map(move |start| TrainingSample {
                    image: i,
                    truth: f.truth.clone(),
                    start,
                    norm,
                })
        })
        .collect();
    let features = HogFeatures { hog: &hog, faces };
    let trainer = CascadeTrainer::new(spec.cascade.clone());
    let (cascade, report) = trainer.fit(&features, hog.canonical_mean(), &samples)?;
    let stages: Vec<serde_json::Value> = report
        .stages
        .iter()
        .map(|s| serde_json::to_value(s.summary()).unwrap_or_default())
        .collect();
    let info = serde_json::json!({
        "training": info,
        "faces": faces.len(),
        "samples": samples.len(),
        "initial_nme": report.initial_nme.mean,
        "stages": stages,
        "seconds": report.seconds,
    });
    let model = CascadeModel {
        kind: kind_name(spec.cascade.params.partition.kind).into(),
        scheme: spec.scheme.clone(),
        mean_in_box,
        hog: spec.hog.clone(),
        crop: spec.crop,
        cascade,
        info,
    };
    Ok((model, report))
}
