//! `facesynth video`: one identity's frame sequence with per-frame ground truth.

use anyhow::Context;
use facecap_synth::config::SynthConfig;
use facecap_synth::video::generate;
use std::path::PathBuf;

#[derive(clap::Args)]
pub struct Args {
    /// TOML config (see configs/synth-video.toml, configs/track-video-*.toml).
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
    /// Overrides `dataset.size` (square frames, pixels, unless `video.width`/`height` are set).
    #[arg(long)]
    pub size: Option<u32>,
    /// Overrides `video.width` (pixels).
    #[arg(long)]
    pub width: Option<u32>,
    /// Overrides `video.height` (pixels).
    #[arg(long)]
    pub height: Option<u32>,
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
    if args.width.is_some() {
        cfg.video.width = args.width;
    }
    if args.height.is_some() {
        cfg.video.height = args.height;
    }
    let spec = cfg
        .video_spec(&args.config, args.out.clone())
        .context("checking the config")?;
    let face = super::face::build(&cfg.dataset).context("building the face model")?;
    facecap::io::atomic::create_dir_all(&args.out)?;
    let resolved = toml::to_string(&cfg).context("encoding the resolved config")?;
    facecap::io::atomic::write_atomic_bytes(args.out.join("facesynth.toml"), resolved.as_bytes())?;
    let v = &cfg.video;
    eprintln!(
        "facesynth video: {} frames at {}x{} px, seed {}, glasses {}, fringe {}, hair volume {} mm, talking {} -> {}",
        v.frames,
        spec.ranges.width,
        spec.ranges.height,
        v.seed,
        v.glasses,
        v.fringe,
        v.hair_volume,
        v.talking.enabled,
        args.out.display()
    );
    let n = generate(face.as_ref(), &spec).context("rendering the video")?;
    eprintln!("wrote {n} frames");
    Ok(())
}
