//! Shared helpers of the facecap command-line tools.

pub mod faceeval;
pub mod facefit;
pub mod facesynth;
pub mod facetrack;
pub mod facetrain;
pub mod selection;
