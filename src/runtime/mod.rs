//! Inference: fitted landmark models applied to images (the 3D fitter they share with training
//! is `crate::fit`).
//!
//! * [`descent`]: the cascade at detection time, written once ([`descent::DescentModel`]).
//! * [`detector`]: SDM / GSDM ([`detector::LandmarkDetector`]), whose stages run folded
//!   ([`folded`]: the feature basis multiplied into the rule and maps at load); [`scdm`]: SCDM
//!   ([`scdm::ScdmDetector`]).
//! * [`family`]: [`family::AnyDetector`], either family loaded by the kind its file records.
//! * [`face_detect`]: the face detector that starts a track; [`track`]: the video tracker.

pub mod dense;
pub mod descent;
pub mod detector;
pub mod face_detect;
pub mod family;
pub mod folded;
pub mod scdm;
pub mod track;

/// The former path of [`family`], kept so callers of `runtime::any::AnyDetector` keep building.
pub use family as any;
