//! The evaluator (300-W protocol, thesis Table 3.2 and Fig. 3.4): normalised landmark errors,
//! statistics and CED per method and subset, tables, plots and report folders.
//!
//! Protocol, as the field reports it:
//! - per image, NME = mean point-to-point Euclidean distance / normalising distance of the
//!   ground truth ([`Normalisation`]: inter-pupil (default; pupils = mean of the scheme's eye
//!   points, iBUG 36-41 and 42-47), outer eye corners (36, 45), or landmark-box diagonal);
//! - per method and subset ([`ErrorStats`]): mean, median and population std over predicted
//!   images; failure rate = share with NME > threshold (default 0.08), a missing or non-finite
//!   prediction counting as a failure; AUC = area under the CED on [0, threshold] / threshold,
//!   exact for the step function;
//! - subsets: the dataset's tags (`full`, `common`, `challenging` first), plus `all` when no
//!   tag covers every image.
//!
//! Entry points: [`job::run_job`] (a dataset, prediction folders and model files -> a report
//! folder; `faceeval ced` and `faceeval report`), [`mesh::evaluate_meshes`] (the Table 3.3
//! analogue; `faceeval mesh`).
//!
//! Pipeline: [`MethodPredictions`] (from [`load_prediction_folder`] or a model run) ->
//! [`evaluate`] -> [`Evaluation`] -> [`table`] / [`plot`] / [`report::write_report`].
//! A report folder holds `summary.md`, `overview.{md,csv,json}` (method x subset mean NME %),
//! `table_<subset>.{md,csv,json}`, `ced.{png,svg,csv}` for the main subset and
//! `ced_<subset>.*` for the others, `per_image.csv` and `per_landmark.csv`.

pub mod benchmark;
pub mod ced;
pub mod dense;
pub mod depth;
pub mod face_detect;
mod glyphs;
pub mod job;
pub mod mesh;
pub mod metrics;
pub mod plot;
pub mod predictions;
pub mod report;
pub mod series_plot;
pub mod stats;
pub mod table;
pub mod track;
pub mod yaw;

pub use benchmark::{evaluate, EvalOptions, EvalSpec, Evaluation, MethodEval, MethodPredictions, Subset};
pub use ced::Ced;
pub use metrics::{
    per_sample_errors, LandmarkError, LandmarkNme, MeshVertexError, Normalisation, RotationError,
    SampleMetric,
};
pub use predictions::{load_prediction_folder, write_prediction_folder, PredictionLoad};
pub use stats::ErrorStats;
pub use table::{Cell, Table};
