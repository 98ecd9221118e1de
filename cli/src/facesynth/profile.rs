//! `facesynth profile`: annotated real photos re-posed into a 300-W-style dataset (face
//! profiling, the 300W-LP idea; see `facecap_synth::profile`).

use anyhow::Context;
use facecap_synth::profile::config::ProfileConfig;
use facecap_synth::profile::{profile_dataset, Profiler};
use std::path::PathBuf;

#[derive(clap::Args)]
pub struct Args {
    /// A 300-W-layout folder of annotated photos (images beside 68-point `.pts`), or its
    /// manifest.csv.
    #[arg(long)]
    pub dataset: PathBuf,
    /// TOML config (see configs/profile-lfpw.toml).
    #[arg(long)]
    pub config: PathBuf,
    /// Output folder.
    #[arg(long)]
    pub out: PathBuf,
    /// Profile at most this many photos (overrides `source.limit`).
    #[arg(long)]
    pub limit: Option<usize>,
    /// Overrides `views.count`.
    #[arg(long)]
    pub views: Option<usize>,
    /// No progress bar.
    #[arg(long)]
    pub quiet: bool,
}

pub fn run(args: Args) -> anyhow::Result<()> {
    facecap::progress::set_quiet(args.quiet);
    let mut cfg = ProfileConfig::load(&args.config).context("reading the config")?;
    if let Some(n) = args.limit {
        cfg.source.limit = n;
    }
    if let Some(n) = args.views {
        cfg.views.count = n;
    }
    let spec = cfg.check(&args.config).context("checking the config")?;
    if !facecap::progress::quiet_requested() {
        eprintln!(
            "facesynth profile: {} -> {}, {} views per photo, yaw {:?}{}, config {}",
            args.dataset.display(),
            args.out.display(),
            spec.config.views.count,
            spec.config.views.yaw,
            if spec.config.views.both_sides {
                " (either side)"
            } else {
                ""
            },
            args.config.display()
        );
    }
    let profiler = Profiler::new(spec).context("building the face model and fitter")?;
    let s = profile_dataset(&profiler, &args.dataset, &args.out).context("profiling the dataset")?;
    let done = s.photos - s.photos_dropped;
    eprintln!(
        "profiled {} of {} photos ({} dropped) into {} images ({} views dropped) in {:.1} s: \
         {:.2} photos/s, {:.2} images/s",
        done,
        s.photos,
        s.photos_dropped,
        s.views_written,
        s.views_dropped,
        s.seconds,
        s.photos as f64 / s.seconds.max(1e-9),
        s.views_written as f64 / s.seconds.max(1e-9),
    );
    Ok(())
}
