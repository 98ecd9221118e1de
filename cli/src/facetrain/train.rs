//! `facetrain sdm|gsdm --config FILE`: read and check the config, crop the faces, train, save.

use anyhow::{Context, Result};
use facecap::features::FaceCrop;
use facecap::model::cascade::write_model;
use facecap::train::config::{ResolvedConfig, TrainConfig};
use facecap::train::data::crop_faces;
use facecap::train::partition::PartitionKind;
use facecap::train::pipeline::{train_on_faces, PipelineSpec};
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
    /// GSDM only: override the partition ("pca" or "sign-correlation").
    #[arg(long)]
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
    if let Some(p) = &args.partition {
        cfg.partition = p.clone();
    }
    if sdm {
        cfg.partition = "none".into();
    }
    let resolved = cfg.resolve(&args.config)?;
    if !sdm && resolved.cascade.params.partition.kind == PartitionKind::None {
        anyhow::bail!("{}: `facetrain gsdm` needs partition = \"pca\" or \"sign-correlation\" (use `facetrain sdm` for none)", args.config.display());
    }
    eprintln!("# resolved config ({})\n{}", resolved.kind(), resolved.to_toml());
    train(&resolved)
}

fn train(resolved: &ResolvedConfig) -> Result<()> {
    let t0 = Instant::now();
    let cfg = &resolved.config;
    let (ds, idx) = resolved.training_samples().context("opening the training set")?;
    let samples: Vec<_> = idx.iter().map(|&i| &ds.samples[i]).collect();
    let crop: FaceCrop = cfg.crop;
    let faces =
        crop_faces(&samples, &crop, cfg.dataset.mirror.then_some(&ds.scheme)).context("cropping faces")?;
    eprintln!(
        "{} training faces ({} images{}) from {}; {} perturbations each; loaded in {:.1} s",
        faces.len(),
        samples.len(),
        if cfg.dataset.mirror { " + mirrors" } else { "" },
        ds.root.display(),
        resolved.perturb.count,
        t0.elapsed().as_secs_f64()
    );
    let spec = PipelineSpec {
        scheme: ds.scheme.clone(),
        hog: cfg.features.clone(),
        crop,
        cascade: resolved.cascade.clone(),
        perturb: resolved.perturb.clone(),
    };
    let info = serde_json::json!({
        "config": serde_json::to_value(cfg).unwrap_or_default(),
        "config_file": resolved.source.display().to_string(),
        "dataset": ds.root.display().to_string(),
        "images": samples.len(),
        "scheme": ds.scheme.name,
    });
    let (model, report) = train_on_faces(&faces, &spec, info)?;
    if let Some(dir) = cfg.output.parent().filter(|d| !d.as_os_str().is_empty()) {
        facecap::io::create_dir_all(dir)?;
    }
    let bytes = write_model(&model, &cfg.output, cfg.full_precision)?;
    println!(
        "wrote {} ({}, {:.2} MB); trained in {:.1} s (total {:.1} s); final training NME mean {:.4}",
        cfg.output.display(),
        model.kind,
        bytes as f64 / 1e6,
        report.seconds,
        t0.elapsed().as_secs_f64(),
        report
            .stages
            .last()
            .map_or(report.initial_nme.mean, |s| s.nme.mean)
    );
    Ok(())
}
