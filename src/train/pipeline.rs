//! From cropped training faces to a `CascadeModel`: the mean shape, the perturbed initial
//! shapes, the HOG feature function and the cascade trainer put together.

use crate::features::FaceCrop;
use crate::features::{HogParams, StageFeatures};
pub use crate::metrics::normalising_distance;
use crate::model::cascade::CascadeModel;
use crate::scheme::LandmarkScheme;
use crate::shape::Shape;
use crate::train::cascade::{CascadeSpec, CascadeTrainer, TrainingReport, TrainingSample};
use crate::train::config::ResolvedConfig;
use crate::train::data::{crop_faces, Mirroring};
use crate::train::data::{CropFace, HogFeatures};
use crate::train::perturb::{mean_shape_in_box, PerturbParams};
use crate::Result;
use std::path::PathBuf;
use std::time::Instant;

/// Everything needed besides the faces.
#[derive(Clone, Debug)]
pub struct PipelineSpec {
    pub scheme: LandmarkScheme,
    pub hog: HogParams,
    pub crop: FaceCrop,
    pub cascade: CascadeSpec,
    pub perturb: PerturbParams,
}

/// Trains a detector on cropped faces; `info` is stored in the model beside the stage logs.
pub fn train_on_faces(
    faces: &[CropFace],
    spec: &PipelineSpec,
    info: serde_json::Value,
) -> Result<(CascadeModel, TrainingReport)> {
    let pairs: Vec<(&Shape, crate::BBox)> = faces.iter().map(|f| (&f.truth, f.bbox)).collect();
    let mean_in_box = mean_shape_in_box(&pairs)?;
    let hog = StageFeatures::new(&spec.hog, spec.cascade.params.stages, &mean_in_box)?;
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
    let mut cascade = spec.cascade.clone();
    cascade.params.partition.mirror = spec.scheme.mirror.clone();
    let trainer = CascadeTrainer::new(cascade);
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
    });
    let model = CascadeModel {
        kind: spec.cascade.params.partition.kind.model_kind().into(),
        scheme: spec.scheme.clone(),
        mean_in_box,
        hog: spec.hog.clone(),
        crop: spec.crop,
        cascade,
        info,
    };
    Ok((model, report))
}

/// A cascade trained from a config, with what the run saw.
pub struct TrainedCascade {
    pub model: CascadeModel,
    pub report: TrainingReport,
    /// Training faces (mirrors included) and the images they came from.
    pub faces: usize,
    pub images: usize,
    pub dataset: PathBuf,
    /// Opening and cropping the training set, seconds.
    pub load_seconds: f64,
}

/// Trains the (G)SDM a resolved config describes: opens the training set, crops (and mirrors)
/// the faces, trains; the model's `info` records the config, its file and the data.
pub fn train_from_config(resolved: &ResolvedConfig) -> Result<TrainedCascade> {
    let t0 = Instant::now();
    let cfg = &resolved.config;
    let (ds, idx) = resolved.config.dataset.training_samples_with(false)?;
    let samples: Vec<_> = idx.iter().map(|&i| &ds.samples[i]).collect();
    let mirroring = Mirroring {
        scheme: &ds.scheme,
        annotation_dx: cfg.dataset.annotation_dx,
    };
    let faces = crop_faces(&samples, &cfg.crop, cfg.dataset.mirror.then_some(mirroring))?;
    let load_seconds = t0.elapsed().as_secs_f64();
    if resolved.cascade.params.verbose {
        eprintln!(
            "{} training faces ({} images{}) from {}; {} perturbations each; loaded in {:.1} s",
            faces.len(),
            samples.len(),
            if cfg.dataset.mirror { " + mirrors" } else { "" },
            ds.root.display(),
            resolved.perturb.count,
            load_seconds
        );
    }
    let spec = PipelineSpec {
        scheme: ds.scheme.clone(),
        hog: cfg.features.clone(),
        crop: cfg.crop,
        cascade: resolved.cascade.clone(),
        perturb: resolved.perturb.clone(),
    };
    let info = serde_json::json!({
        "config": reproducible_config(cfg),
        "dataset": ds.root.display().to_string(),
        "images": samples.len(),
        "scheme": ds.scheme.name,
    });
    let (model, report) = train_on_faces(&faces, &spec, info)?;
    Ok(TrainedCascade {
        model,
        report,
        faces: faces.len(),
        images: samples.len(),
        dataset: ds.root.clone(),
        load_seconds,
    })
}

/// A config as the model stores it: without `output`, a run fact (where the model went), so
/// the model's bytes do not depend on it.
pub fn reproducible_config(cfg: &impl serde::Serialize) -> serde_json::Value {
    let mut v = serde_json::to_value(cfg).unwrap_or_default();
    if let Some(o) = v.as_object_mut() {
        o.remove("output");
    }
    v
}
