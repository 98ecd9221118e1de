//! `facetrain scdm --config FILE`: the supervised coordinate descent method with the 3D
//! bilinear model (thesis Sec. 3.2.1). Reads and checks the config, builds or loads the face
//! model, derives the training targets `P*` (synthetic ground truth or a fit to the 2D
//! annotations), trains and saves.

use anyhow::{bail, Context, Result};
use facecap::face3d::{FaceModel, LandmarkModel};
use facecap::fit::{FitParams, LandmarkFitter};
use facecap::model::scdm::{FaceParams, ScdmGeometry};
use facecap::train::config::{ResolvedScdm, ScdmConfig, ScdmTargets};
use facecap::train::data::crop_faces;
use facecap::train::scdm::{nominal_focal, targets_by_fitting, targets_from_truth, ScdmTrainer};
use rayon::prelude::*;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// Every second contour-row vertex: halves the core rows stored in the model (under 10 MB).
pub const CONTOUR_ROW_STRIDE: usize = 2;

#[derive(Debug, clap::Args)]
pub struct ScdmArgs {
    /// SCDM training config (TOML).
    #[arg(long)]
    pub config: PathBuf,
    /// Override the config's seed.
    #[arg(long)]
    pub seed: Option<u64>,
    /// Override the config's output model path.
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Override the config's `dataset.path` (where your LFPW / 300-W copy is).
    #[arg(long)]
    pub dataset: Option<PathBuf>,
}

pub fn run(args: &ScdmArgs) -> Result<()> {
    let mut cfg = ScdmConfig::read(&args.config)
        .with_context(|| format!("reading config {}", args.config.display()))?;
    if let Some(s) = args.seed {
        cfg.seed = s;
    }
    if let Some(o) = &args.out {
        cfg.output = o.clone();
    }
    if let Some(d) = &args.dataset {
        cfg.dataset.path = d.clone();
    }
    let resolved = cfg.resolve(&args.config)?;
    eprintln!(
        "# resolved config (scdm)\n{}",
        toml::to_string_pretty(&resolved.config).unwrap_or_default()
    );
    train(&resolved)
}

/// [`facecap_synth::morphable::face_model_for`] with the file named in the error.
pub fn face_model_for(explicit: Option<&Path>, dataset_root: &Path) -> Result<FaceModel> {
    facecap_synth::morphable::face_model_for(explicit, dataset_root).with_context(|| match explicit {
        Some(p) => format!("loading the face model {}", p.display()),
        None => format!("building the face model of {}", dataset_root.display()),
    })
}

/// The face model of a video (a frame folder or a file): the file `explicit` names, else the
/// one its `facesynth.toml` was rendered with, else the procedural model of `synth_seed`.
pub fn face_model_for_video(video: &Path, explicit: Option<&Path>, synth_seed: u64) -> Result<FaceModel> {
    let dir = if video.is_dir() {
        video.to_path_buf()
    } else {
        video
            .parent()
            .map_or_else(|| PathBuf::from("."), Path::to_path_buf)
    };
    if explicit.is_some() || dir.join("facesynth.toml").is_file() {
        face_model_for(explicit, &dir)
    } else {
        facecap_synth::morphable::face_model(50, 25, synth_seed)
            .with_context(|| format!("building the procedural face model (seed {synth_seed})"))
    }
}

fn train(resolved: &ResolvedScdm) -> Result<()> {
    let t0 = Instant::now();
    let cfg = &resolved.config;
    let (ds, idx) = cfg
        .dataset
        .training_samples()
        .context("opening the training set")?;
    let samples: Vec<_> = idx.iter().map(|&i| &ds.samples[i]).collect();
    // The targets' source is settled before the face model is built or any face is cropped:
    // `auto` takes the truth of every face whose sidecar has synthetic `params` (rendered or
    // profiled faces) and fits the rest (real photos), so a mixed set keeps its exact targets.
    let truth_of = |s: &facecap::io::Sample| s.meta.as_ref().is_some_and(|m| m.get("params").is_some());
    let n_truth = samples.iter().filter(|s| truth_of(s)).count();
    if cfg.targets == ScdmTargets::GroundTruth && n_truth < samples.len() {
        bail!(
            "{}: targets = \"ground-truth\" but {} of {} sidecars have no synthetic `params`",
            resolved.source.display(),
            samples.len() - n_truth,
            samples.len()
        );
    }
    let use_truth: Vec<bool> = samples
        .iter()
        .map(|s| cfg.targets != ScdmTargets::Fit && truth_of(s))
        .collect();
    let mode = match (cfg.targets, n_truth) {
        (ScdmTargets::Fit, _) | (ScdmTargets::Auto, 0) => "fitting".to_string(),
        (_, n) if n == samples.len() => "ground truth".to_string(),
        (_, n) => format!("ground truth for {n} faces, fitting for {}", samples.len() - n),
    };
    let face = face_model_for(cfg.face_model.as_deref(), &ds.root)?;
    let crop = cfg.crop;
    let faces = crop_faces(&samples, &crop, None).context("cropping faces")?;
    let geometry = ScdmGeometry {
        landmarks: LandmarkModel::with_row_stride(&face, CONTOUR_ROW_STRIDE),
        focal: nominal_focal(resolved.focal, &crop, &samples),
        side: crop.side(),
    };
    if geometry.n_landmarks() != ds.scheme.n_points {
        bail!(
            "the face model has {} landmarks, the dataset {} ({})",
            geometry.n_landmarks(),
            ds.scheme.n_points,
            ds.scheme.name
        );
    }
    eprintln!(
        "{} training faces from {}; nominal focal {:.1} crop px; targets by {}",
        faces.len(),
        ds.root.display(),
        geometry.focal,
        mode
    );
    let bar = facecap::progress::bar(faces.len() as u64, "SCDM targets");
    let fitter = use_truth
        .iter()
        .any(|&t| !t)
        .then(|| LandmarkFitter::new(face.clone(), &FitParams::new()))
        .transpose()
        .context("setting up the landmark fitter")?;
    let targets: Vec<FaceParams> = faces
        .par_iter()
        .map(|f| {
            bar.inc(1);
            let s = samples[f.source];
            match (&fitter, use_truth[f.source], s.meta.as_ref()) {
                (_, true, Some(meta)) => {
                    targets_from_truth(&geometry, meta, &crop.image_to_crop(&s.bbox), &f.truth)
                        .with_context(|| format!("ground-truth targets of {}", s.key))
                }
                (Some(fitter), _, _) => targets_by_fitting(&geometry, fitter, &f.truth)
                    .with_context(|| format!("fitting the bilinear model to {}", s.key)),
                _ => bail!("no targets for {}", s.key),
            }
        })
        .collect::<Result<_>>()?;
    bar.finish_and_clear();
    let mean_d: f64 = targets
        .iter()
        .map(|t| {
            t.displacement
                .chunks_exact(2)
                .map(|d| d[0].hypot(d[1]) as f64)
                .sum::<f64>()
                / (t.displacement.len() / 2) as f64
        })
        .sum::<f64>()
        / targets.len() as f64;
    eprintln!(
        "targets ready in {:.1} s; mean |D*| {:.2} crop px",
        t0.elapsed().as_secs_f64(),
        mean_d
    );
    let trainer = ScdmTrainer::new(resolved.spec.clone());
    let (mut model, report) = trainer.fit(&faces, &targets, geometry, &ds.scheme, &cfg.features, crop)?;
    model.info = serde_json::json!({
        "training": {
            "config": facecap::train::pipeline::reproducible_config(cfg),
            "dataset": ds.root.display().to_string(),
            "images": samples.len(),
            "scheme": ds.scheme.name,
            "targets": mode,
            "mean_displacement_px": mean_d,
        },
        "faces": faces.len(),
        "report": serde_json::to_value(&report).unwrap_or_default(),
    });
    if let Some(dir) = cfg.output.parent().filter(|d| !d.as_os_str().is_empty()) {
        facecap::io::create_dir_all(dir)?;
    }
    let bytes = model.write(&cfg.output, cfg.full_precision)?;
    facecap::model::run_facts::write(
        &cfg.output,
        &serde_json::json!({
            "seconds": report.seconds,
            "step_seconds": report.steps.iter().map(|s| s.seconds).collect::<Vec<_>>(),
            "total_seconds": t0.elapsed().as_secs_f64(),
            "output": cfg.output.display().to_string(),
            "config_file": resolved.source.display().to_string(),
        }),
    )?;
    println!(
        "wrote {} (scdm, {:.2} MB); trained in {:.1} s (total {:.1} s); final training NME mean {:.2} %",
        cfg.output.display(),
        bytes as f64 / 1e6,
        report.seconds,
        t0.elapsed().as_secs_f64(),
        100.0 * report.steps.last().map_or(report.initial_nme, |s| s.nme)
    );
    Ok(())
}
