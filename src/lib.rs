//! facecap: learned models of monocular 3D facial performance capture.
//!
//! Data flows one way through the modules:
//! dataset (`io`) -> features (`features`) -> trainer (`train`) -> model file (`model`)
//! -> runtime (`runtime`) -> predictions -> evaluator (`eval`) -> report.
//! `shape`, `scheme`, `metrics` (the landmark error), `stats`, `face3d` and `error` are the shared
//! vocabulary below all of them; `fit`
//! (the 3D bilinear-model fitter) sits beside `face3d` and serves both training and the runtime.

pub mod depth;
pub mod error;
pub mod eval;
pub mod face3d;
pub mod features;
pub mod fit;
pub mod gradient;
pub mod io;
pub mod metrics;
pub mod model;
pub mod progress;
pub mod render;
pub mod runtime;
pub mod scheme;
pub mod shape;
pub mod stats;
pub mod train;

pub use error::{Error, Result};
pub use scheme::LandmarkScheme;
pub use shape::{BBox, Shape, Similarity2};
