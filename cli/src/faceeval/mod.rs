//! The faceeval tool: one module per subcommand, sharing the evaluation pipeline below.

pub mod ced;
pub mod report;

use anyhow::{bail, Context, Result};
use facecap::eval::report::{write_report, ReportContext};
use facecap::eval::{evaluate, load_prediction_folder, table, EvalSpec, Evaluation, MethodPredictions};
use facecap::io::{Dataset, DatasetOptions};
use std::io::Write;
use std::path::{Path, PathBuf};

/// Where a method's predictions come from.
#[derive(Clone, Debug, PartialEq)]
pub enum MethodSource {
    /// A folder of `.pts` files.
    Predictions { name: String, dir: PathBuf },
}

impl MethodSource {
    pub fn name(&self) -> &str {
        match self {
            MethodSource::Predictions { name, .. } => name,
        }
    }

    fn describe(&self) -> String {
        match self {
            MethodSource::Predictions { dir, .. } => format!("predictions in `{}`", dir.display()),
        }
    }
}

/// Parses `NAME=DIR`.
pub fn parse_pred_arg(arg: &str) -> Result<MethodSource> {
    let Some((name, dir)) = arg.split_once('=') else {
        bail!("--pred `{arg}`: expected NAME=DIR");
    };
    let name = name.trim();
    if name.is_empty() || dir.is_empty() {
        bail!("--pred `{arg}`: both NAME and DIR must be given");
    }
    Ok(MethodSource::Predictions {
        name: name.to_string(),
        dir: PathBuf::from(dir),
    })
}

/// Everything one evaluation run needs, resolved.
pub struct EvalJob {
    pub title: String,
    pub dataset: PathBuf,
    pub options: DatasetOptions,
    pub methods: Vec<MethodSource>,
    pub spec: EvalSpec,
    pub out: PathBuf,
}

/// Opens the dataset, loads every method, scores, writes the report and prints the tables.
pub fn run_job(job: &EvalJob) -> Result<Evaluation> {
    if job.methods.is_empty() {
        bail!("no methods to evaluate: give at least one --pred NAME=DIR");
    }
    let dataset = Dataset::open(&job.dataset, &job.options)
        .with_context(|| format!("opening dataset {}", job.dataset.display()))?;
    for s in &dataset.skipped {
        eprintln!("warning: skipped {}: {}", s.path.display(), s.reason);
    }
    let mut preds: Vec<MethodPredictions> = Vec::new();
    let mut notes = Vec::new();
    for m in &job.methods {
        match m {
            MethodSource::Predictions { name, dir } => {
                let (p, load) = load_prediction_folder(name, dir, &dataset).with_context(|| {
                    format!("loading predictions of method `{name}` from {}", dir.display())
                })?;
                let missing = p.preds.iter().filter(|p| p.is_none()).count();
                if missing > 0 {
                    eprintln!("warning: method `{name}`: {missing} of {} images have no prediction (counted as failures)", dataset.len());
                }
                if !load.unmatched.is_empty() {
                    notes.push(format!(
                        "method `{name}`: {} prediction files match no dataset image (first: {})",
                        load.unmatched.len(),
                        load.unmatched[0].display()
                    ));
                }
                preds.push(p);
            }
        }
    }
    let eval = evaluate(&dataset, &preds, &job.spec).context("scoring predictions")?;
    let ctx = ReportContext {
        title: job.title.clone(),
        dataset: job.dataset.display().to_string(),
        split: job.options.split.name().to_string(),
        sources: job
            .methods
            .iter()
            .map(|m| (m.name().to_string(), m.describe()))
            .collect(),
        skipped: dataset
            .skipped
            .iter()
            .map(|s| format!("{}: {}", s.path.display(), s.reason))
            .collect(),
        notes,
    };
    let summary = write_report(&job.out, &eval, &ctx)
        .with_context(|| format!("writing report to {}", job.out.display()))?;
    print_tables(&eval);
    eprintln!("report: {}", summary.display());
    Ok(eval)
}

/// Prints each subset's table to standard output; a closed pipe ends printing quietly.
fn print_tables(eval: &Evaluation) {
    let stdout = std::io::stdout();
    let mut out = stdout.lock();
    for subset in &eval.subsets {
        let t = table::subset_table(eval, subset);
        if writeln!(out, "{}\n\n{}", t.title, t.to_markdown()).is_err() {
            return;
        }
    }
}

/// Prints the error with its whole cause chain and exits non-zero; exits 0 on success.
pub fn exit_with(result: Result<()>) -> ! {
    match result {
        Ok(()) => std::process::exit(0),
        Err(e) => {
            eprintln!("error: {e}");
            for cause in e.chain().skip(1) {
                eprintln!("  caused by: {cause}");
            }
            std::process::exit(1)
        }
    }
}

/// `base.join(p)` unless `p` is absolute.
pub fn resolve(base: &Path, p: &Path) -> PathBuf {
    if p.is_absolute() {
        p.to_path_buf()
    } else {
        base.join(p)
    }
}
