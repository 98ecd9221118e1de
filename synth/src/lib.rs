//! facecap-synth: a procedural morphable face model (FaceWarehouse-like) and a CPU renderer
//! that makes synthetic 300-W-style datasets and videos with full ground truth.

pub mod landmarks;
pub mod mesh;
pub mod morphable;
