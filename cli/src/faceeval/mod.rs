//! The faceeval tool: one module per subcommand, sharing the evaluation pipeline below.

pub mod ced;
pub mod detect;
pub mod mesh;
pub mod partition;
pub mod report;
pub mod track;

use anyhow::{bail, Context, Result};
use facecap::eval::report::{file_part, write_report, ReportContext};
use facecap::eval::{
    evaluate, load_prediction_folder, table, EvalSpec, Evaluation, MethodPredictions, Table,
};
use facecap::io::{BBoxSource, Dataset, DatasetOptions, SplitFilter};
use facecap::runtime::any::AnyDetector;
use facecap::Shape;
use rayon::prelude::*;
use std::io::Write;
use std::path::{Path, PathBuf};

/// Where a method's predictions come from.
#[derive(Clone, Debug, PartialEq)]
pub enum MethodSource {
    /// A folder of `.pts` files.
    Predictions { name: String, dir: PathBuf },
    /// A landmark model file run through the runtime detector on each sample's face box.
    Model { name: String, path: PathBuf },
}

impl MethodSource {
    pub fn name(&self) -> &str {
        match self {
            MethodSource::Predictions { name, .. } | MethodSource::Model { name, .. } => name,
        }
    }

    fn describe(&self) -> String {
        match self {
            MethodSource::Predictions { dir, .. } => format!("predictions in `{}`", dir.display()),
            MethodSource::Model { path, .. } => {
                format!("model `{}` run on the dataset's face boxes", path.display())
            }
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

/// Parses `--model` as `NAME=FILE`, or `FILE` (named after its stem).
pub fn parse_model_arg(arg: &str) -> Result<MethodSource> {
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
    Ok(MethodSource::Model { name, path })
}

/// Runs a model on every sample's face box, in parallel. An image that cannot be read is an
/// error; a detection that fails leaves that sample without a prediction (a failure), reported.
fn run_model(
    name: &str,
    path: &Path,
    dataset: &Dataset,
    spec: &EvalSpec,
    notes: &mut Vec<String>,
    extra: &mut Vec<(String, Table)>,
    facts: &mut Vec<ModelFacts>,
) -> Result<MethodPredictions> {
    let detector =
        AnyDetector::load(path).with_context(|| format!("loading model `{name}` from {}", path.display()))?;
    facts.push(model_facts(name, path, &detector, dataset)?);
    let bar = facecap::progress::bar(dataset.len() as u64, &format!("running {name}"));
    let start = std::time::Instant::now();
    type Run = (Option<Vec<Shape>>, Option<String>);
    let results: Vec<Result<Run>> = dataset
        .samples
        .par_iter()
        .map(|s| {
            let image = facecap::io::load_gray(&s.image_path)?;
            let out = match detector.detect_stages(&image, &s.bbox) {
                Ok(shapes) => {
                    let n = shapes.last().map_or(0, Shape::len);
                    if n != dataset.n_points() {
                        bail!(
                            "model `{name}` predicts {n} points but dataset {} has {}",
                            dataset.root.display(),
                            dataset.n_points()
                        );
                    }
                    (Some(shapes), None)
                }
                Err(e) => (None, Some(format!("{}: {e}", s.key))),
            };
            bar.inc(1);
            Ok(out)
        })
        .collect();
    bar.finish_and_clear();
    let secs = start.elapsed().as_secs_f64();
    let mut histories = Vec::with_capacity(results.len());
    let mut failed = Vec::new();
    for r in results {
        let (h, f) = r?;
        histories.push(h);
        failed.extend(f);
    }
    for f in &failed {
        eprintln!("warning: model `{name}`: detection failed on {f}");
    }
    notes.push(format!(
        "model `{name}`: {} faces in {secs:.2} s including image loading ({:.1} faces/s); {} detections failed",
        dataset.len(),
        dataset.len() as f64 / secs.max(1e-9),
        failed.len()
    ));
    // Every stage's shape scored like a method of its own: the error per cascade stage.
    let n_stages = histories.iter().flatten().map(Vec::len).max().unwrap_or(0);
    let stages: Vec<MethodPredictions> = (0..n_stages)
        .map(|k| MethodPredictions {
            name: if k == 0 {
                "initial".to_string()
            } else {
                format!("stage {k}")
            },
            preds: histories
                .iter()
                .map(|h| h.as_ref().and_then(|h| h.get(k).cloned()))
                .collect(),
        })
        .collect();
    if n_stages > 1 {
        let by_stage = evaluate(dataset, &stages, spec).context("scoring cascade stages")?;
        let mut t = table::subset_table(&by_stage, by_stage.main_subset());
        t.title = format!("error per cascade stage of `{name}`: {}", t.title);
        t.columns[0] = "stage".into();
        extra.push((format!("stages_{}", file_part(name)), t));
    }
    Ok(MethodPredictions {
        name: name.to_string(),
        preds: histories
            .into_iter()
            .map(|h| h.and_then(|mut h| h.pop()))
            .collect(),
    })
}

/// Everything one evaluation run needs, resolved.
pub struct EvalJob {
    pub title: String,
    pub dataset: PathBuf,
    pub options: DatasetOptions,
    /// Score only the held-out part of `Dataset::split_seeded(fraction, seed)` (the images a
    /// model trained with `split = { fraction, seed }` did not see).
    pub holdout: Option<(f64, u64)>,
    pub methods: Vec<MethodSource>,
    pub spec: EvalSpec,
    pub out: PathBuf,
}

/// Opens the dataset, loads every method, scores, writes the report and prints the tables.
pub fn run_job(job: &EvalJob) -> Result<Evaluation> {
    if job.methods.is_empty() {
        bail!("no methods to evaluate: give at least one --pred NAME=DIR or --model FILE");
    }
    if job.holdout.is_some() && job.options.split != SplitFilter::All {
        // facetrain's `split = { fraction, seed }` splits the whole folder; so must we.
        bail!("a held-out split is drawn from the whole dataset: leave the split at `all`");
    }
    let mut dataset = Dataset::open(&job.dataset, &job.options)
        .with_context(|| format!("opening dataset {}", job.dataset.display()))?;
    let mut split_name = job.options.split.name().to_string();
    if let Some((fraction, seed)) = job.holdout {
        let (_, held_out) = dataset
            .split_seeded(fraction, seed)
            .context("--holdout-fraction")?;
        dataset = dataset.select(&held_out)?;
        split_name = format!(
            "{split_name}, held-out {:.0} % of split_seeded({fraction}, {seed})",
            100.0 * (1.0 - fraction)
        );
    }
    for s in &dataset.skipped {
        eprintln!("warning: skipped {}: {}", s.path.display(), s.reason);
    }
    let mut preds: Vec<MethodPredictions> = Vec::new();
    let mut notes = Vec::new();
    let mut extra = Vec::new();
    let mut facts = Vec::new();
    let count = |src: BBoxSource| dataset.samples.iter().filter(|s| s.bbox_source == src).count();
    let rule = &job.options.derived_box;
    notes.push(format!(
        "face boxes (used by models): {} from the manifest, {} from sidecars, {} derived from the landmarks \
         (square of {} x the landmark box's longer side, jittered by up to {} of the side in x and y and {} in size \
         by a hash of the file name; see facecap::io::bbox_rule)",
        count(BBoxSource::Manifest),
        count(BBoxSource::Sidecar),
        count(BBoxSource::Derived),
        rule.scale,
        rule.shift_jitter,
        rule.scale_jitter
    ));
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
            MethodSource::Model { name, path } => preds.push(run_model(
                name, path, &dataset, &job.spec, &mut notes, &mut extra, &mut facts,
            )?),
        }
    }
    if !facts.is_empty() {
        extra.insert(0, ("models".to_string(), facts_table(&facts)));
    }
    notes.push(format!("machine: {}", machine_description()));
    let eval = evaluate(&dataset, &preds, &job.spec).context("scoring predictions")?;
    let ctx = ReportContext {
        title: job.title.clone(),
        dataset: job.dataset.display().to_string(),
        split: split_name,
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
        extra_tables: extra,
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

/// `base.join(p)` unless `p` is absolute.
pub fn resolve(base: &Path, p: &Path) -> PathBuf {
    if p.is_absolute() {
        p.to_path_buf()
    } else {
        base.join(p)
    }
}

/// What a user weighs besides accuracy: model size, training time and speed per face.
pub struct ModelFacts {
    pub name: String,
    pub kind: String,
    pub bytes: u64,
    pub training_seconds: Option<f64>,
    /// Median single-thread detection time per face (image decoding excluded).
    pub median_ms_per_face: f64,
    pub timed_faces: usize,
}

/// Faces timed for the single-thread speed figure.
const TIMED_FACES: usize = 100;

fn model_facts(name: &str, path: &Path, detector: &AnyDetector, dataset: &Dataset) -> Result<ModelFacts> {
    let bytes = std::fs::metadata(path)
        .with_context(|| format!("reading the size of {}", path.display()))?
        .len();
    let training_seconds = detector.info().get("seconds").and_then(|v| v.as_f64());
    // Decode first, then time detection alone on one thread: what a per-face budget means.
    let faces: Vec<_> = dataset
        .samples
        .iter()
        .take(TIMED_FACES)
        .map(|s| facecap::io::load_gray(&s.image_path).map(|img| (img, s.bbox)))
        .collect::<Result<_, _>>()?;
    let mut times: Vec<f64> = faces
        .iter()
        .map(|(img, bbox)| {
            let start = std::time::Instant::now();
            let _ = std::hint::black_box(detector.detect(img, bbox));
            start.elapsed().as_secs_f64() * 1e3
        })
        .collect();
    times.sort_by(f64::total_cmp);
    let median = if times.is_empty() {
        f64::NAN
    } else if times.len() % 2 == 1 {
        times[times.len() / 2]
    } else {
        0.5 * (times[times.len() / 2 - 1] + times[times.len() / 2])
    };
    Ok(ModelFacts {
        name: name.to_string(),
        kind: detector.kind().to_string(),
        bytes,
        training_seconds,
        median_ms_per_face: median,
        timed_faces: times.len(),
    })
}

fn facts_table(facts: &[ModelFacts]) -> Table {
    use facecap::eval::table::Cell;
    let mut t = Table::new(
        "models: size, training time and single-thread detection time per face (median, decoding excluded)",
        [
            "method",
            "kind",
            "size (MB)",
            "training (s)",
            "ms per face",
            "faces timed",
        ]
        .iter()
        .map(|c| c.to_string())
        .collect(),
    );
    for f in facts {
        t.push(vec![
            Cell::Text(f.name.clone()),
            Cell::Text(f.kind.clone()),
            Cell::Number {
                value: f.bytes as f64 / 1e6,
                decimals: 2,
            },
            Cell::Number {
                value: f.training_seconds.unwrap_or(f64::NAN),
                decimals: 1,
            },
            Cell::Number {
                value: f.median_ms_per_face,
                decimals: 3,
            },
            Cell::Count(f.timed_faces),
        ]);
    }
    t
}

/// CPU model, logical cores and OS, for reports: timings mean little without the machine.
pub fn machine_description() -> String {
    let cpu = std::fs::read_to_string("/proc/cpuinfo")
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with("model name"))
                .and_then(|l| l.split_once(':'))
                .map(|(_, v)| v.trim().to_string())
        })
        .unwrap_or_else(|| "unknown CPU".to_string());
    let cores = std::thread::available_parallelism().map(|n| n.get()).unwrap_or(1);
    format!(
        "{cpu}, {cores} logical cores available, {} {}",
        std::env::consts::OS,
        std::env::consts::ARCH
    )
}
