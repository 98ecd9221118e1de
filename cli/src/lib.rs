//! Shared helpers of the facecap command-line tools.

pub mod exit;
pub mod facedepth;
pub mod faceeval;
pub mod facefit;
pub mod facesynth;
pub mod facetrack;
pub mod facetrain;
pub mod memory;
pub mod numbers;
pub mod selection;
