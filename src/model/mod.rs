//! Fitted models and the file container they are stored in.

pub mod cascade;
pub mod file;
