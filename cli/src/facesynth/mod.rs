//! The `facesynth` subcommands.

pub mod dataset;
pub mod face;
pub mod profile;
pub mod sheet;
pub mod video;
