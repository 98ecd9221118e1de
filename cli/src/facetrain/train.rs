//! `facetrain sdm|gsdm --config FILE`: read and check the config, crop the faces, train, save.

use anyhow::{Context, Result};
use facecap::model::cascade::write_model;
use facecap::train::config::{ResolvedConfig, TrainConfig};
use facecap::train::partition::PartitionKind;
use facecap::train::pipeline::{train_from_config, TrainedCascade};
use std::path::PathBuf;
use std::time::Instant;

/// Options shared by `sdm` and `gsdm`.
#[derive(Debug, clap::Args)]
pub struct TrainArgs {
    /// Training config (TOML).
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
    /// GSDM only: override the config's partition.
    #[arg(long, value_parser = ["pca", "sign-correlation"])]
    pub partition: Option<String>,
}

/// `sdm` forces `partition = "none"`; `gsdm` refuses it.
pub fn run(args: &TrainArgs, sdm: bool) -> Result<()> {
    let mut cfg = TrainConfig::read(&args.config)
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
    if sdm {
        // A conflicting config is an error, not an override.
        if cfg.partition != PartitionKind::None && TrainConfig::declares_partition(&args.config)? {
            anyhow::bail!(
                "{}: key `partition` is \"{}\", but `facetrain sdm` trains partition = \"none\" \
                 (use `facetrain gsdm`, or remove the key)",
                args.config.display(),
                cfg.partition.name()
            );
        }
        if args.partition.is_some() {
            anyhow::bail!("--partition is for `facetrain gsdm`; `facetrain sdm` has no partition");
        }
        cfg.partition = PartitionKind::None;
    }
    if let Some(p) = &args.partition {
        cfg.partition = PartitionKind::parse(p)
            .with_context(|| format!("--partition `{p}`: expected pca or sign-correlation"))?;
    }
    let resolved = cfg.resolve(&args.config)?;
    if !sdm && resolved.cascade.params.partition.kind == PartitionKind::None {
        anyhow::bail!("{}: `facetrain gsdm` needs partition = \"pca\" or \"sign-correlation\" (use `facetrain sdm` for none)", args.config.display());
    }
    if !facecap::progress::quiet_requested() {
        eprintln!("# resolved config ({})\n{}", resolved.kind(), resolved.to_toml());
    }
    train(&resolved)
}

fn train(resolved: &ResolvedConfig) -> Result<()> {
    let t0 = Instant::now();
    let cfg = &resolved.config;
    let TrainedCascade { model, report, .. } = train_from_config(resolved)
        .with_context(|| format!("training from {}", resolved.source.display()))?;
    if let Some(dir) = cfg.output.parent().filter(|d| !d.as_os_str().is_empty()) {
        facecap::io::create_dir_all(dir)?;
    }
    let bytes = write_model(&model, &cfg.output, cfg.full_precision)?;
    facecap::model::run_facts::write(
        &cfg.output,
        &serde_json::json!({
            "seconds": report.seconds,
            "stage_seconds": report.stages.iter().map(|s| s.seconds).collect::<Vec<_>>(),
            "total_seconds": t0.elapsed().as_secs_f64(),
            "output": cfg.output.display().to_string(),
            "config_file": resolved.source.display().to_string(),
        }),
    )?;
    println!(
        "wrote {} ({}, {:.2} MB); trained in {:.1} s (total {:.1} s); final training NME mean {:.2} %",
        cfg.output.display(),
        model.kind,
        bytes as f64 / 1e6,
        report.seconds,
        t0.elapsed().as_secs_f64(),
        100.0
            * report
                .stages
                .last()
                .map_or(report.initial_nme.mean, |s| s.nme.mean)
    );
    Ok(())
}
