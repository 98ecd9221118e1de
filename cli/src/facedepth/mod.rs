//! `facedepth`: depth maps of a tracked video, one per expression cluster (thesis Sec. 5.3).

use anyhow::{bail, Context, Result};
use facecap::depth::video::{reconstruct_video, write_video_depth, Backend};
use facecap::depth::{DepthParams, SearchMode};
use std::path::{Path, PathBuf};

#[derive(clap::Args, Debug)]
pub struct Args {
    /// The video: a folder of frames, a .y4m file, or any file ffmpeg reads.
    #[arg(long)]
    pub video: PathBuf,
    /// The facetrack output folder of that video (its track.jsonl).
    #[arg(long)]
    pub track: PathBuf,
    /// Output folder: cluster_NNN/ (depth.png, depth.json, points.ply, views) and summary.json.
    #[arg(long)]
    pub out: PathBuf,
    /// Options as TOML (the fields of `DepthParams`; see configs/depth.toml).
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Generic DTAM instead of the face prior (the baseline: full range, no rules).
    #[arg(long)]
    pub dtam: bool,
    /// Use the tracked relative poses as they are, without the photometric refinement
    /// (`align.enabled = false`; the thesis's setting).
    #[arg(long)]
    pub tracked_poses: bool,
    /// A stored face model; without it the procedural model of the video folder's
    /// facesynth.toml, or of --synth-seed, is built (as facetrack does).
    #[arg(long)]
    pub face_model: Option<PathBuf>,
    #[arg(long, default_value_t = facecap_synth::config::DEFAULT_MODEL_SEED)]
    pub synth_seed: u64,
    /// Where the solver runs: cpu, gpu (WGSL kernels; needs a build with --features gpu), or
    /// auto (the GPU when there is one).
    #[arg(long, default_value = "cpu")]
    pub backend: String,
    /// Yaw of the two novel views, degrees (left and right of the reference view).
    #[arg(long, default_value_t = 25.0)]
    pub novel_yaw: f32,
}

pub fn depth_params(config: Option<&Path>, dtam: bool, tracked_poses: bool) -> Result<DepthParams> {
    let mut p = match config {
        Some(path) => {
            let text =
                std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
            DepthParams::from_toml(&text, &path.display().to_string())?
        }
        None => DepthParams::default(),
    };
    if dtam {
        p.mode = SearchMode::Dtam;
    }
    if tracked_poses {
        p.align.enabled = false;
    }
    Ok(p)
}

pub fn run(args: &Args) -> Result<()> {
    let spec = depth_params(args.config.as_deref(), args.dtam, args.tracked_poses)?
        .check()
        .context("depth options")?;
    let backend = match args.backend.as_str() {
        "cpu" => Backend::Cpu,
        "gpu" => Backend::Gpu,
        "auto" => Backend::Auto,
        other => bail!("--backend {other}: expected cpu, gpu or auto"),
    };
    let face = crate::facetrain::scdm::face_model_for_video(
        &args.video,
        args.face_model.as_deref(),
        args.synth_seed,
    )?;
    let vd = reconstruct_video(&args.video, &args.track, &face, &spec, backend).with_context(|| {
        format!(
            "reconstructing {} from the track in {}",
            args.video.display(),
            args.track.display()
        )
    })?;
    for s in &vd.skipped {
        eprintln!("facedepth: skipped {s}");
    }
    write_video_depth(&args.out, &vd, args.novel_yaw)
        .with_context(|| format!("writing {}", args.out.display()))?;
    for c in &vd.clusters {
        let s = &c.sidecar;
        eprintln!(
            "cluster {}: reference {}, {} measurements, parallax {:.1} deg, {} known pixels, solve {:.0} ms ({})",
            s.cluster,
            s.reference_frame,
            s.measurement_frames.len(),
            s.max_parallax_deg,
            s.known_pixels,
            s.solve_ms,
            s.backend
        );
    }
    Ok(())
}
