//! See the module's files.
pub mod fit;
