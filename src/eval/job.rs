//! One evaluation run as a library entry point: a dataset, methods given as prediction folders
//! or model files (run on each sample's face box, every cascade stage scored too), scored with
//! [`evaluate`] and written as a report folder. `faceeval ced` and `faceeval report` call it.

use super::report::{file_part, write_report, ReportContext};
use super::table::{self, Cell, Table};
use super::{evaluate, load_prediction_folder, EvalSpec, Evaluation, MethodPredictions};
use crate::io::{BBoxSource, Dataset, DatasetOptions, SplitFilter};
use crate::runtime::any::AnyDetector;
use crate::{Error, Result, Shape};
use rayon::prelude::*;
use std::path::{Path, PathBuf};

/// Where a method's predictions come from.
#[derive(Clone, Debug, PartialEq)]
pub enum MethodSource {
    /// A folder of `.pts` files.
    Predictions { name: String, dir: PathBuf },
    /// A landmark model file run through the runtime detector on each sample's face box, with
    /// test-time mirroring where asked ([`crate::runtime::LandmarkDetector::with_test_mirror`]).
    Model {
        name: String,
        path: PathBuf,
        test_mirror: bool,
    },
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
            MethodSource::Model {
                path, test_mirror, ..
            } => format!(
                "model `{}` run on the dataset's face boxes{}",
                path.display(),
                if *test_mirror {
                    " and their mirror images (test-time mirroring)"
                } else {
                    ""
                }
            ),
        }
    }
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

/// What a run produced besides the scores: the report's summary file and the warnings a user
/// should see (skipped files, missing predictions, failed detections).
pub struct JobOutcome {
    pub evaluation: Evaluation,
    pub summary: PathBuf,
    pub warnings: Vec<String>,
}

/// Opens the dataset, loads or runs every method, scores and writes the report.
pub fn run_job(job: &EvalJob) -> Result<JobOutcome> {
    if job.methods.is_empty() {
        return Err(Error::invalid(
            "methods",
            "none",
            "give at least one prediction folder or model file",
        ));
    }
    if job.holdout.is_some() && job.options.split != SplitFilter::All {
        // facetrain's `split = { fraction, seed }` splits the whole folder; so must we.
        return Err(Error::invalid(
            "split",
            job.options.split.name(),
            "a held-out split is drawn from the whole dataset: leave the split at `all`",
        ));
    }
    let mut dataset = Dataset::open(&job.dataset, &job.options)?;
    let mut split_name = job.options.split.name().to_string();
    if let Some((fraction, seed)) = job.holdout {
        let (_, held_out) = dataset.split_seeded(fraction, seed)?;
        dataset = dataset.select(&held_out)?;
        split_name = format!(
            "{split_name}, held-out {:.0} % of split_seeded({fraction}, {seed})",
            100.0 * (1.0 - fraction)
        );
    }
    let mut warnings: Vec<String> = dataset
        .skipped
        .iter()
        .map(|s| format!("skipped {}: {}", s.path.display(), s.reason))
        .collect();
    let mut preds: Vec<MethodPredictions> = Vec::new();
    let mut notes = Vec::new();
    let mut extra = Vec::new();
    let mut facts = Vec::new();
    let count = |src: BBoxSource| dataset.samples.iter().filter(|s| s.bbox_source == src).count();
    let rule = &job.options.derived_box;
    notes.push(format!(
        "face boxes (used by models): {} from the manifest, {} from sidecars, {} derived from the landmarks \
         ({}; see facecap::io::bbox_rule)",
        count(BBoxSource::Manifest),
        count(BBoxSource::Sidecar),
        count(BBoxSource::Derived),
        rule.describe()
    ));
    for m in &job.methods {
        match m {
            MethodSource::Predictions { name, dir } => {
                let (p, load) = load_prediction_folder(name, dir, &dataset)?;
                let missing = p.preds.iter().filter(|p| p.is_none()).count();
                if missing > 0 {
                    warnings.push(format!(
                        "method `{name}`: {missing} of {} images have no prediction (counted as failures)",
                        dataset.len()
                    ));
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
            MethodSource::Model {
                name,
                path,
                test_mirror,
            } => {
                let detector = AnyDetector::load(path)?.with_test_mirror(*test_mirror)?;
                facts.push(model_facts(name, path, &detector, &dataset)?);
                let run = run_model(name, &detector, &dataset)?;
                warnings.extend(
                    run.failed
                        .iter()
                        .map(|f| format!("model `{name}`: detection failed on {f}")),
                );
                notes.push(format!(
                    "model `{name}`: {} faces in {:.2} s including image loading ({:.1} faces/s); {} detections failed",
                    dataset.len(),
                    run.seconds,
                    dataset.len() as f64 / run.seconds.max(1e-9),
                    run.failed.len()
                ));
                if let Some(t) = stage_table(name, &run.stages, &dataset, &job.spec)? {
                    extra.push((format!("stages_{}", file_part(name)), t));
                }
                preds.push(run.final_predictions(name));
            }
        }
    }
    if !facts.is_empty() {
        extra.insert(0, ("models".to_string(), facts_table(&facts)));
    }
    notes.push(format!("machine: {}", machine_description()));
    let evaluation = evaluate(&dataset, &preds, &job.spec)?;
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
    let summary = write_report(&job.out, &evaluation, &ctx)?;
    Ok(JobOutcome {
        evaluation,
        summary,
        warnings,
    })
}

/// A model run over a dataset: every sample's shapes per stage (initial first; `None` where
/// the detection failed), the failures and the wall time.
pub struct ModelRun {
    pub stages: Vec<Option<Vec<Shape>>>,
    pub failed: Vec<String>,
    pub seconds: f64,
}

impl ModelRun {
    /// The final shape of every sample, as one method's predictions.
    pub fn final_predictions(self, name: &str) -> MethodPredictions {
        MethodPredictions {
            name: name.to_string(),
            preds: self
                .stages
                .into_iter()
                .map(|h| h.and_then(|mut h| h.pop()))
                .collect(),
        }
    }
}

/// Runs a detector on every sample's face box, in parallel. An image that cannot be read, or a
/// model whose point count differs from the dataset's, is an error; a detection that fails
/// leaves that sample without a prediction (a failure), listed in `failed`.
pub fn run_model(name: &str, detector: &AnyDetector, dataset: &Dataset) -> Result<ModelRun> {
    let bar = crate::progress::bar(dataset.len() as u64, &format!("running {name}"));
    let start = std::time::Instant::now();
    type Run = (Option<Vec<Shape>>, Option<String>);
    let results: Vec<Result<Run>> = dataset
        .samples
        .par_iter()
        .map(|s| {
            let image = crate::io::load_gray(&s.image_path)?;
            let out = match detector.detect_stages(&image, &s.bbox) {
                Ok(shapes) => {
                    let n = shapes.last().map_or(0, Shape::len);
                    if n != dataset.n_points() {
                        return Err(Error::Dimension {
                            context: format!(
                                "points of model `{name}` against dataset {}",
                                dataset.root.display()
                            ),
                            expected: dataset.n_points(),
                            got: n,
                        });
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
    let seconds = start.elapsed().as_secs_f64();
    let mut stages = Vec::with_capacity(results.len());
    let mut failed = Vec::new();
    for r in results {
        let (h, f) = r?;
        stages.push(h);
        failed.extend(f);
    }
    Ok(ModelRun {
        stages,
        failed,
        seconds,
    })
}

/// Every cascade stage's shape scored like a method of its own: the error per stage (`None`
/// for a model with one shape per face).
fn stage_table(
    name: &str,
    histories: &[Option<Vec<Shape>>],
    dataset: &Dataset,
    spec: &EvalSpec,
) -> Result<Option<Table>> {
    let n_stages = histories.iter().flatten().map(Vec::len).max().unwrap_or(0);
    if n_stages <= 1 {
        return Ok(None);
    }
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
    let by_stage = evaluate(dataset, &stages, spec)?;
    let mut t = table::subset_table(&by_stage, by_stage.main_subset());
    t.title = format!("error per cascade stage of `{name}`: {}", t.title);
    t.columns[0] = "stage".into();
    Ok(Some(t))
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

/// Size, recorded training time and the median single-thread detection time of a model on the
/// first faces of `dataset`.
pub fn model_facts(name: &str, path: &Path, detector: &AnyDetector, dataset: &Dataset) -> Result<ModelFacts> {
    let bytes = std::fs::metadata(path).map_err(|e| Error::io(path, e))?.len();
    let training_seconds = crate::model::run_facts::training_seconds(path, detector.info());
    // Decode first, then time detection alone on one thread: what a per-face budget means.
    let faces: Vec<_> = dataset
        .samples
        .iter()
        .take(TIMED_FACES)
        .map(|s| crate::io::load_gray(&s.image_path).map(|img| (img, s.bbox)))
        .collect::<Result<_>>()?;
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
