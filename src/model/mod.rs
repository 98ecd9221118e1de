//! Fitted models and the file container they are stored in.
//!
//! * [`linear`]: the descent maps, stage bases and their f32 / f16 kernels.
//! * [`domain`]: the descent-domain rules of a (G)SDM stage.
//! * [`cascade`]: the (G)SDM cascade and its file layout; [`scdm`]: SCDM's parameters, stages
//!   and file layout; [`face_model_file`]: the bilinear face model's file.
//! * [`file`]: the versioned, checksummed container (`docs/model-format.md`); [`run_facts`]: the
//!   wall times and paths of a training run, beside the model and out of its checksum.

pub mod cascade;
pub mod domain;
pub mod face_model_file;
pub mod file;
pub mod linear;
pub mod run_facts;
pub mod scdm;
pub mod validate;
