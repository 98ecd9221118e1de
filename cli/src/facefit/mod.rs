//! The facefit subcommands: `image` (one `.pts` file) and `sequence` (a folder of `.pts` frames).

pub mod image;
pub mod output;
pub mod sequence;

use anyhow::{Context, Result};
use clap::{Args, Subcommand};
use facecap::face3d::{Camera, FaceModel};
use facecap::fit::{FitParams, LandmarkFitter, PinholeCamera};
use std::path::PathBuf;

#[derive(Subcommand)]
pub enum Command {
    /// Fit pose, expression (and the mean identity) to one landmark file.
    Image(image::ImageArgs),
    /// Fit a sequence: per-frame pose and expression, identity (and focal length) jointly.
    Sequence(sequence::SequenceArgs),
}

pub fn run(command: Command) -> Result<()> {
    match command {
        Command::Image(args) => image::run(&args),
        Command::Sequence(args) => sequence::run(&args),
    }
}

/// The face model and fitting options shared by both subcommands.
#[derive(Args, Clone, Debug)]
pub struct ModelArgs {
    /// A stored face model (model-file kind `face-model`); without it the procedural model is
    /// built from --synth-seed.
    #[arg(long)]
    pub model: Option<PathBuf>,
    /// Seed of the procedural face model built on the fly with facecap-synth (the model the
    /// synthetic datasets are rendered from; the default is the facesynth configs' `model_seed`).
    #[arg(long, default_value_t = facecap_synth::config::DEFAULT_MODEL_SEED)]
    pub synth_seed: u64,
    /// Identity knobs of the built model.
    #[arg(long, default_value_t = 50)]
    pub n_id: usize,
    /// Expression knobs of the built model.
    #[arg(long, default_value_t = 25)]
    pub n_exp: usize,
    /// Fitting options as TOML (the fields of `FitParams`); flags below override it.
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Huber threshold in pixels (`inf` for least squares).
    #[arg(long, allow_negative_numbers = true, value_parser = crate::numbers::positive)]
    pub huber_delta: Option<f64>,
}

/// The camera: image size, focal length and radial distortion.
#[derive(Args, Clone, Debug)]
pub struct CameraArgs {
    /// Image width in pixels.
    #[arg(long)]
    pub width: u32,
    /// Image height in pixels.
    #[arg(long)]
    pub height: u32,
    /// Focal length in pixels; default: a 45 degree horizontal field of view.
    #[arg(long, allow_negative_numbers = true, value_parser = crate::numbers::positive)]
    pub focal: Option<f64>,
    /// First radial distortion coefficient (Eq. 4.15).
    #[arg(long, default_value_t = 0.0)]
    pub k1: f64,
    /// Second radial distortion coefficient.
    #[arg(long, default_value_t = 0.0)]
    pub k2: f64,
}

impl CameraArgs {
    pub fn camera(&self) -> Result<PinholeCamera> {
        anyhow::ensure!(
            self.width > 0 && self.height > 0,
            "image size {}x{} must be positive",
            self.width,
            self.height
        );
        let focal = self
            .focal
            .unwrap_or_else(|| Camera::focal_for_fov(self.width, 45.0) as f64);
        anyhow::ensure!(
            focal.is_finite() && focal > 0.0,
            "focal length {focal} must be positive"
        );
        anyhow::ensure!(
            self.k1.is_finite() && self.k2.is_finite(),
            "distortion coefficients must be finite"
        );
        Ok(PinholeCamera {
            k1: self.k1,
            k2: self.k2,
            ..PinholeCamera::centred(focal, self.width, self.height)
        })
    }
}

impl ModelArgs {
    /// The fitting options: TOML file (if any), then flags, validated.
    pub fn params(&self) -> Result<FitParams> {
        let mut params = match &self.config {
            Some(path) => {
                let text =
                    std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
                toml::from_str::<FitParams>(&text)
                    .with_context(|| format!("{}: invalid fitting options", path.display()))?
            }
            None => FitParams::default(),
        };
        if let Some(d) = self.huber_delta {
            params.huber_delta = d;
        }
        params.check().context("fitting options")?;
        Ok(params)
    }

    pub fn model(&self) -> Result<FaceModel> {
        if let Some(path) = &self.model {
            return facecap::model::face_model_file::load_face_model(path)
                .with_context(|| format!("loading the face model {}", path.display()));
        }
        facecap_synth::morphable::face_model(self.n_id, self.n_exp, self.synth_seed)
            .with_context(|| format!("building the procedural face model (seed {})", self.synth_seed))
    }

    pub fn fitter(&self, params: &FitParams) -> Result<LandmarkFitter> {
        LandmarkFitter::new(self.model()?, params).context("setting up the landmark fitter")
    }
}
