//! Shared helpers of the facecap command-line tools.

pub mod faceeval;
pub mod facesynth;
