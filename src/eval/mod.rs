//! The evaluator (300-W protocol, thesis Table 3.2 and Fig. 3.4): normalised landmark errors,
//! statistics and CED per method and subset, tables, plots and report folders.

pub mod benchmark;
pub mod ced;
pub mod metrics;
pub mod plot;
pub mod predictions;
pub mod report;
pub mod stats;
pub mod table;

pub use benchmark::{evaluate, EvalOptions, EvalSpec, Evaluation, MethodEval, MethodPredictions, Subset};
pub use ced::Ced;
pub use metrics::{LandmarkError, LandmarkNme, Normalisation, SampleMetric};
pub use predictions::{load_prediction_folder, PredictionLoad};
pub use stats::ErrorStats;
pub use table::{Cell, Table};
