//! Fitted models and the file container they are stored in.

pub mod cascade;
pub mod face_model_file;
pub mod file;
pub mod scdm;
pub mod validate;
