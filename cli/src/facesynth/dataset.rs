//! `facesynth dataset`: a 300-W-style synthetic dataset.

use anyhow::Context;
use facecap_synth::config::SynthConfig;
use facecap_synth::dataset::{generate, DatasetSpec};
use std::path::PathBuf;

#[derive(clap::Args)]
pub struct Args {
    /// TOML config (see configs/synth-small.toml).
    #[arg(long)]
    pub config: PathBuf,
    /// Output folder.
    #[arg(long)]
    pub out: PathBuf,
    /// Total image count, split between train and test in the config's proportion.
    #[arg(long)]
    pub count: Option<usize>,
    /// Overrides `dataset.seed`.
    #[arg(long)]
    pub seed: Option<u64>,
    /// Overrides `dataset.size` (square images, pixels).
    #[arg(long)]
    pub size: Option<u32>,
    /// No progress bar.
    #[arg(long)]
    pub quiet: bool,
}

/// The config with the command-line flags layered over it.
pub fn resolve(args: &Args) -> anyhow::Result<SynthConfig> {
    let mut cfg = SynthConfig::load(&args.config).context("reading the config")?;
    if let Some(n) = args.count {
        let total = (cfg.dataset.train + cfg.dataset.test).max(1);
        let train = ((n as f64) * cfg.dataset.train as f64 / total as f64).round() as usize;
        cfg.dataset.train = train.min(n);
        cfg.dataset.test = n - cfg.dataset.train;
    }
    if let Some(s) = args.seed {
        cfg.dataset.seed = s;
    }
    if let Some(s) = args.size {
        cfg.dataset.size = s;
    }
    Ok(cfg)
}

pub fn run(args: Args) -> anyhow::Result<()> {
    facecap::progress::set_quiet(args.quiet);
    let cfg = resolve(&args)?;
    let mut ranges = cfg.check(&args.config).context("checking the config")?;
    ranges.backdrops = cfg
        .backdrops(&args.config)
        .context("reading the background photos")?;
    let face = super::face::build(&cfg.dataset).context("building the face model")?;
    facecap::io::atomic::create_dir_all(&args.out)?;
    let resolved = toml::to_string(&cfg).context("encoding the resolved config")?;
    facecap::io::atomic::write_atomic_bytes(args.out.join("facesynth.toml"), resolved.as_bytes())?;
    eprintln!(
        "facesynth dataset: {} train + {} test at {} px, seed {}, face {:?} -> {}",
        cfg.dataset.train,
        cfg.dataset.test,
        cfg.dataset.size,
        cfg.dataset.seed,
        cfg.dataset.face,
        args.out.display()
    );
    if let Some(b) = ranges.backdrops.get() {
        eprintln!(
            "background photos: {} from {} behind {:.0} % of the faces (best of {} placements)",
            b.len(),
            cfg.background
                .photos
                .as_deref()
                .unwrap_or(std::path::Path::new(""))
                .display(),
            100.0 * b.probability,
            b.candidates
        );
    }
    let spec = DatasetSpec {
        out: args.out.clone(),
        train: cfg.dataset.train,
        test: cfg.dataset.test,
        seed: cfg.dataset.seed,
        ranges,
        bbox_jitter: cfg.dataset.bbox_jitter,
    };
    let t = std::time::Instant::now();
    let s = generate(face.as_ref(), &spec).context("rendering the dataset")?;
    let secs = t.elapsed().as_secs_f64();
    eprintln!(
        "wrote {} images in {secs:.1} s ({:.1} images/s): {} common, {} challenging \
         (the tags overlap: {} are both, {} neither)",
        s.train + s.test,
        (s.train + s.test) as f64 / secs.max(1e-9),
        s.common,
        s.challenging,
        s.both,
        s.neither
    );
    Ok(())
}
