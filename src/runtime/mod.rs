//! Inference: landmark detection with a fitted cascade (and 3D fitting, in `fit`).

pub mod any;
pub mod detector;
pub mod fit;
pub mod scdm;
