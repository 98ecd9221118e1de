//! `facesynth video`: one identity's frame sequence with per-frame ground truth.

use anyhow::Context;
use facecap_synth::config::SynthConfig;
use facecap_synth::video::{generate, VideoSpec};
use std::path::PathBuf;

#[derive(clap::Args)]
pub struct Args {
    /// TOML config (see configs/synth-video.toml).
    #[arg(long)]
    pub config: PathBuf,
    /// Output folder for the frames.
    #[arg(long)]
    pub out: PathBuf,
    /// Overrides `video.frames`.
    #[arg(long)]
    pub frames: Option<usize>,
    /// Overrides `video.seed`.
    #[arg(long)]
    pub seed: Option<u64>,
    /// Overrides `dataset.size` (square frames, pixels).
    #[arg(long)]
    pub size: Option<u32>,
    /// No progress bar.
    #[arg(long)]
    pub quiet: bool,
}

pub fn run(args: Args) -> anyhow::Result<()> {
    facecap::progress::set_quiet(args.quiet);
    let mut cfg = SynthConfig::load(&args.config).context("reading the config")?;
    if let Some(n) = args.frames {
        cfg.video.frames = n;
    }
    if let Some(s) = args.seed {
        cfg.video.seed = s;
    }
    if let Some(s) = args.size {
        cfg.dataset.size = s;
    }
    let ranges = cfg.check(&args.config).context("checking the config")?;
    let face = super::face::build(&cfg.dataset).context("building the face model")?;
    facecap::io::atomic::create_dir_all(&args.out)?;
    let resolved = toml::to_string(&cfg).context("encoding the resolved config")?;
    facecap::io::atomic::write_atomic_bytes(args.out.join("facesynth.toml"), resolved.as_bytes())?;
    let v = &cfg.video;
    eprintln!(
        "facesynth video: {} frames at {} px, seed {}, glasses {}, fringe {} -> {}",
        v.frames,
        cfg.dataset.size,
        v.seed,
        v.glasses,
        v.fringe,
        args.out.display()
    );
    let spec = VideoSpec {
        out: args.out.clone(),
        frames: v.frames,
        fps: v.fps,
        seed: v.seed,
        ranges,
        yaw_amplitude: v.yaw_amplitude,
        pitch_amplitude: v.pitch_amplitude,
        roll_amplitude: v.roll_amplitude,
        expression_amplitude: v.expression_amplitude,
        expressions: v.expressions,
        cycles_per_100_frames: v.cycles_per_100_frames,
        glasses: v.glasses,
        fringe: v.fringe,
        depth: v.depth,
    };
    let n = generate(face.as_ref(), &spec).context("rendering the video")?;
    eprintln!("wrote {n} frames");
    Ok(())
}
