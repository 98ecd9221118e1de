//! facecap-synth: a procedural morphable face model (FaceWarehouse-like) and a CPU renderer
//! that makes synthetic 300-W-style datasets and videos with full ground truth.

pub mod config;
pub mod dataset;
pub mod landmarks;
pub mod layout;
pub mod mesh;
pub mod morphable;
pub mod profile;
pub mod render;
pub mod scene;
pub mod sheet;
pub mod source;
pub mod video;
