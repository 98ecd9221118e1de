//! `facefit image`: one landmark file to a mesh, pose and coefficients.

use super::{output, CameraArgs, ModelArgs};
use anyhow::{Context, Result};
use clap::Args;
use facecap::fit::fit_single_image;
use std::path::PathBuf;

#[derive(Args, Debug)]
pub struct ImageArgs {
    /// Landmarks (.pts, 1-based iBUG format) in the model's landmark scheme.
    #[arg(long)]
    pub pts: PathBuf,
    #[command(flatten)]
    pub camera: CameraArgs,
    #[command(flatten)]
    pub model: ModelArgs,
    /// Also fit the identity to this one face (pose and expression, the identity with them fixed,
    /// both again; Eq. 3.18-3.19). Off by default: one view constrains few identity directions,
    /// and on synthetic faces the one-image identity was on average further from the truth than
    /// the mean face (docs/fitting.md), though the landmarks fit closer.
    #[arg(long)]
    pub fit_identity: bool,
    /// Output folder (created if missing).
    #[arg(long)]
    pub out: PathBuf,
}

pub fn run(args: &ImageArgs) -> Result<()> {
    let params = args.model.params()?;
    let camera = args.camera.camera()?;
    let shape = facecap::io::read_pts(&args.pts)
        .with_context(|| format!("reading landmarks {}", args.pts.display()))?;
    let fitter = args.model.fitter(&params)?;
    if !facecap::progress::quiet_requested() {
        eprintln!(
            "facefit image: {params:?}; camera {camera:?}; synth seed {}",
            args.model.synth_seed
        );
    }
    let fit = if args.fit_identity {
        fit_single_image(&fitter, &shape, &camera)
    } else {
        fitter.fit_frame(&shape, &camera, None, None)
    }
    .with_context(|| format!("fitting {}", args.pts.display()))?;
    facecap::io::create_dir_all(&args.out).with_context(|| format!("creating {}", args.out.display()))?;
    let stem = args
        .pts
        .file_stem()
        .and_then(|s| s.to_str())
        .unwrap_or("fit")
        .to_string();
    output::write_frame(&args.out, &stem, &args.pts, &fitter, &fit)?;
    println!(
        "{}: mean residual {:.3} px, {} LM steps, converged {}",
        args.pts.display(),
        fit.mean_residual(),
        fit.iterations,
        fit.converged
    );
    Ok(())
}
