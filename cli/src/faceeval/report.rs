//! `faceeval report --config FILE`: a benchmark report into `<reports>/<name>/`.
//!
//! Config (TOML; paths relative to the config file's folder):
//! ```toml
//! name = "lfpw-baselines"      # report folder name
//! title = "LFPW baselines"     # optional
//! dataset = "../shared/data/lfpw/trainset"
//! split = "all"                # train | test | all
//! norm = "inter-pupil"         # inter-pupil | inter-ocular | bbox
//! threshold = 0.08
//! ced_max = 0.1                # optional
//! skip_bad = false
//! holdout = { fraction = 0.8, seed = 7 }  # optional: score the 20 % a model did not train on
//! [[method]]
//! name = "SDM"
//! pred = "preds/sdm"           # a folder of .pts predictions
//! [[method]]
//! name = "GSDM-SC"
//! model = "models/gsdm-sc.bin" # or a model file, run on the dataset's face boxes
//! ```

use super::{resolve, run_job, EvalJob, MethodSource};
use anyhow::{Context, Result};
use clap::Args;
use facecap::eval::{EvalOptions, Normalisation};
use facecap::io::{DatasetOptions, SplitFilter};
use facecap::Error;
use serde::Deserialize;
use std::path::{Path, PathBuf};

#[derive(Args, Debug)]
pub struct ReportArgs {
    /// The report's TOML config.
    #[arg(long)]
    pub config: PathBuf,
    /// Folder that holds the reports.
    #[arg(long, default_value = "reports")]
    pub reports: PathBuf,
    /// Hide progress bars.
    #[arg(long)]
    pub quiet: bool,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ReportConfig {
    pub name: String,
    pub title: Option<String>,
    pub dataset: PathBuf,
    #[serde(default = "default_split")]
    pub split: String,
    #[serde(default = "default_norm")]
    pub norm: String,
    #[serde(default = "default_threshold")]
    pub threshold: f64,
    pub ced_max: Option<f64>,
    #[serde(default)]
    pub skip_bad: bool,
    /// Score only the held-out part of `split_seeded(fraction, seed)`.
    pub holdout: Option<HoldoutConfig>,
    #[serde(default)]
    pub method: Vec<MethodConfig>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct HoldoutConfig {
    /// Share of the dataset used for training.
    pub fraction: f64,
    pub seed: u64,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MethodConfig {
    pub name: String,
    /// A folder of `.pts` predictions ...
    pub pred: Option<PathBuf>,
    /// ... or a model file run on the dataset's face boxes (exactly one of the two).
    pub model: Option<PathBuf>,
    /// With `model`: also run it on each face's mirror image and average (test-time mirroring).
    #[serde(default)]
    pub test_mirror: bool,
}

fn default_split() -> String {
    "all".into()
}

fn default_norm() -> String {
    "inter-pupil".into()
}

fn default_threshold() -> f64 {
    0.08
}

fn config_error(path: &Path, key: &str, msg: impl std::fmt::Display) -> Error {
    Error::Config {
        path: path.to_path_buf(),
        key: key.to_string(),
        msg: msg.to_string(),
    }
}

impl ReportConfig {
    pub fn load(path: &Path) -> Result<ReportConfig, Error> {
        let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
        toml::from_str(&text).map_err(|e| {
            let line = e
                .span()
                .map(|s| {
                    1 + text.as_bytes()[..s.start.min(text.len())]
                        .iter()
                        .filter(|&&b| b == b'\n')
                        .count()
                })
                .unwrap_or(0);
            Error::parse(path, line, e.message().to_string())
        })
    }

    /// Resolves paths against the config's folder and validates every value.
    pub fn resolve(&self, path: &Path, reports: &Path) -> Result<EvalJob, Error> {
        let base = path.parent().unwrap_or(Path::new("."));
        if self.name.is_empty() || self.name.contains(['/', '\\']) || self.name.starts_with('.') {
            return Err(config_error(
                path,
                "name",
                format!("`{}` is not a plain folder name", self.name),
            ));
        }
        let split: SplitFilter = self.split.parse().map_err(|e| config_error(path, "split", e))?;
        let norm: Normalisation = self.norm.parse().map_err(|e| config_error(path, "norm", e))?;
        let mut options = EvalOptions::new().norm(norm).threshold(self.threshold);
        options.ced_max = self.ced_max;
        let spec = options.check().map_err(|e| config_error(path, "threshold", e))?;
        if self.method.is_empty() {
            return Err(config_error(path, "method", "no [[method]] entries"));
        }
        let methods = self
            .method
            .iter()
            .map(|m| match (&m.pred, &m.model) {
                (Some(_), None) if m.test_mirror => Err(config_error(
                    path,
                    "method.test_mirror",
                    format!(
                        "method `{}`: test_mirror runs a `model`, not `pred` folders",
                        m.name
                    ),
                )),
                (Some(dir), None) => Ok(MethodSource::Predictions {
                    name: m.name.clone(),
                    dir: resolve(base, dir),
                }),
                (None, Some(file)) => Ok(MethodSource::Model {
                    name: m.name.clone(),
                    path: resolve(base, file),
                    test_mirror: m.test_mirror,
                }),
                _ => Err(config_error(
                    path,
                    "method.pred",
                    format!("method `{}` needs exactly one of `pred` and `model`", m.name),
                )),
            })
            .collect::<Result<Vec<_>, Error>>()?;
        Ok(EvalJob {
            title: self.title.clone().unwrap_or_else(|| self.name.clone()),
            dataset: resolve(base, &self.dataset),
            options: DatasetOptions::new().split(split).skip_bad(self.skip_bad),
            holdout: self.holdout.as_ref().map(|h| (h.fraction, h.seed)),
            methods,
            spec,
            out: reports.join(&self.name),
        })
    }
}

pub fn run(args: &ReportArgs) -> Result<()> {
    facecap::progress::set_quiet(args.quiet);
    let config = ReportConfig::load(&args.config)?;
    let job = config.resolve(&args.config, &args.reports)?;
    eprintln!(
        "report `{}`: dataset {}, split {}, norm {}, threshold {}, {} methods -> {}",
        config.name,
        job.dataset.display(),
        job.options.split.name(),
        job.spec.norm.name(),
        job.spec.threshold,
        job.methods.len(),
        job.out.display()
    );
    run_job(&job).with_context(|| format!("report from {}", args.config.display()))?;
    Ok(())
}
