//! `facefit sequence`: a folder of per-frame landmark files, fitted with a shared identity
//! (and optionally focal length) as in Algorithm 1.

use super::{output, CameraArgs, ModelArgs};
use anyhow::{Context, Result};
use clap::Args;
use serde::Serialize;
use std::path::PathBuf;

#[derive(Args, Debug)]
pub struct SequenceArgs {
    /// Folder of .pts files, one per frame, in file-name order.
    #[arg(long)]
    pub pts_dir: PathBuf,
    #[command(flatten)]
    pub camera: CameraArgs,
    #[command(flatten)]
    pub model: ModelArgs,
    /// Solve the focal length from all frames (Eq. 4.14 / 4.19), starting from --focal.
    #[arg(long)]
    pub solve_focal: bool,
    /// DCT smoothing strength of pose and expression tracks (Eq. 5.7); 0 is off.
    #[arg(long, allow_negative_numbers = true, value_parser = crate::numbers::non_negative)]
    pub smoothing: Option<f64>,
    /// Output folder (created if missing).
    #[arg(long)]
    pub out: PathBuf,
}

#[derive(Serialize)]
struct SequenceRecord<'a> {
    frames: usize,
    fitted: usize,
    identity: &'a [f64],
    focal: f64,
    identity_frames: Vec<String>,
}

pub fn run(args: &SequenceArgs) -> Result<()> {
    let mut params = args.model.params()?;
    params.solve_focal |= args.solve_focal;
    if let Some(s) = args.smoothing {
        params.smoothing = s;
    }
    params.check().context("fitting options")?;
    let camera = args.camera.camera()?;
    let mut files: Vec<PathBuf> = std::fs::read_dir(&args.pts_dir)
        .with_context(|| format!("listing {}", args.pts_dir.display()))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x.eq_ignore_ascii_case("pts")))
        .collect();
    files.sort();
    anyhow::ensure!(!files.is_empty(), "{}: no .pts files", args.pts_dir.display());
    let shapes = files
        .iter()
        .map(|p| facecap::io::read_pts(p).with_context(|| format!("reading landmarks {}", p.display())))
        .collect::<Result<Vec<_>>>()?;
    let fitter = args.model.fitter(&params)?;
    if !facecap::progress::quiet_requested() {
        eprintln!(
            "facefit sequence: {} frames; {params:?}; camera {camera:?}; synth seed {}",
            files.len(),
            args.model.synth_seed
        );
    }
    let seq = fitter
        .fit_sequence(&shapes, &camera)
        .context("fitting the sequence")?;
    facecap::io::create_dir_all(&args.out).with_context(|| format!("creating {}", args.out.display()))?;
    let bar = facecap::progress::bar(files.len() as u64, "writing frames");
    let mut fitted = 0;
    for (path, fit) in files.iter().zip(&seq.frames) {
        bar.inc(1);
        let Some(fit) = fit else {
            eprintln!("{}: could not be fitted, skipped", path.display());
            continue;
        };
        fitted += 1;
        let stem = path
            .file_stem()
            .and_then(|s| s.to_str())
            .unwrap_or("frame")
            .to_string();
        output::write_frame(&args.out, &stem, path, &fitter, fit)?;
    }
    bar.finish_and_clear();
    let record = SequenceRecord {
        frames: files.len(),
        fitted,
        identity: &seq.identity,
        focal: seq.camera.fx,
        identity_frames: seq
            .identity_frames
            .iter()
            .map(|&i| files[i].display().to_string())
            .collect(),
    };
    output::write_json(&args.out.join("sequence.json"), &record)?;
    println!(
        "{} of {} frames fitted; identity from {} frames; focal {:.1} px",
        fitted,
        files.len(),
        seq.identity_frames.len(),
        seq.camera.fx
    );
    Ok(())
}
