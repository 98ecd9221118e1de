//! The faceeval tool: one module per subcommand, sharing the evaluation pipeline below.

pub mod ced;
pub mod depth;
pub mod detect;
pub mod mesh;
pub mod partition;
pub mod report;
pub mod track;

use anyhow::{bail, Context, Result};
pub use facecap::eval::job::{EvalJob, MethodSource};
use facecap::eval::{table, Evaluation};
use std::io::Write;
use std::path::{Path, PathBuf};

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

/// Parses `--model` as `NAME=FILE`, or `FILE` (named after its stem).
pub fn parse_model_arg(arg: &str, test_mirror: bool) -> Result<MethodSource> {
    let (name, path) = match arg.split_once('=') {
        Some((n, p)) => (n.trim().to_string(), PathBuf::from(p)),
        None => {
            let p = PathBuf::from(arg);
            let stem = p
                .file_stem()
                .map(|s| s.to_string_lossy().into_owned())
                .unwrap_or_default();
            (stem, p)
        }
    };
    if name.is_empty() || path.as_os_str().is_empty() {
        bail!("--model `{arg}`: expected FILE or NAME=FILE");
    }
    Ok(MethodSource::Model {
        name,
        path,
        test_mirror,
    })
}

/// Runs the library's evaluation job, prints its warnings and tables and where the report is.
pub fn run_job(job: &EvalJob) -> Result<Evaluation> {
    let outcome = facecap::eval::job::run_job(job)
        .with_context(|| format!("evaluating on {}", job.dataset.display()))?;
    for w in &outcome.warnings {
        eprintln!("warning: {w}");
    }
    print_tables(&outcome.evaluation);
    eprintln!("report: {}", outcome.summary.display());
    Ok(outcome.evaluation)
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

/// `base.join(p)` unless `p` is absolute.
pub fn resolve(base: &Path, p: &Path) -> PathBuf {
    if p.is_absolute() {
        p.to_path_buf()
    } else {
        base.join(p)
    }
}
