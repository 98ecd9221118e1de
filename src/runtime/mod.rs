//! Inference: fitted landmark models applied to images (the 3D fitter they share with training is `crate::fit`).

pub mod any;
pub mod descent;
pub mod detector;
pub mod scdm;
