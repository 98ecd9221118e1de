//! Shared helpers of the facecap command-line tools.

pub mod faceeval;
pub mod facefit;
pub mod facesynth;
pub mod facetrain;
pub mod selection;
