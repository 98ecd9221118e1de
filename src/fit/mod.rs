//! Fitting the 3D bilinear face model to 2D landmarks (thesis Sec. 3.2, 4.1.1, 4.2.2, 5.2.1).
//!
//! The pipeline of one frame: a calibrated DLT gives the initial pose ([`dlt`]), LM on the Huber
//! reprojection loss refines it ([`pose`]), then the expression coefficients are solved with the
//! identity fixed inside their box ([`coeffs`]), alternating with the pose, with the contour
//! landmarks re-associated to mesh vertices at every outer iteration ([`contour`]). Over a
//! sequence, the identity and the focal length are solved jointly from well-fitting frames
//! (Algorithm 1, [`fitter`]), and pose and expression can be smoothed in time ([`smooth`]).

pub mod camera;
pub mod coeffs;
pub mod core;
pub mod dlt;
pub mod fitter;
pub mod focal;
pub mod huber;
pub mod joint;
pub mod lm;
pub mod multiframe;
pub mod one_image;
pub mod params;
pub mod pose;
pub mod rigid;
pub mod smooth;

pub use camera::PinholeCamera;
pub use coeffs::{CoefficientBox, CoefficientPrior, LinearFrame};
pub use core::LandmarkCore;
pub use dlt::dlt_pose;
pub use fitter::{FitResult, FocalProfile, FocalSearch, IdentityFit, LandmarkFitter, SequenceFit};
pub use lm::LmSettings;
pub use one_image::fit_single_image;
pub use params::{FitParams, FitSpec};
pub use pose::refine_pose;
pub use rigid::Rigid;
