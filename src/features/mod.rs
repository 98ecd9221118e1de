//! Shape-indexed multi-scale HOG features (thesis 3.1 and 3.2: "HOG is adopted as our feature
//! function" h(I, s)).
//!
//! The face is first brought to a canonical size and orientation by the similarity that takes
//! the current shape onto the mean shape, then a HOG descriptor (Dalal-Triggs gradients, soft
//! orientation binning into cells, L2-Hys block normalisation) is computed on a patch around
//! every landmark at every scale. The descriptors are therefore independent of image
//! resolution, in-plane rotation and face size.
//!
//! - [`params`]: user-facing [`HogParams`], validated once into a [`HogSpec`].
//! - [`pyramid`]: [`PreparedImage`], the grayscale image and its anti-aliased 2x pyramid.
//! - [`hog`]: the per-patch kernel (gradients, binning, block normalisation).
//! - [`shape_indexed`]: [`ShapeIndexedHog`], patch sampling around every landmark.

pub mod hog;
pub mod params;
pub mod pyramid;
pub mod shape_indexed;

pub use hog::PatchHog;
pub use params::{HogParams, HogSpec};
pub use pyramid::{Plane, PreparedImage};
pub use shape_indexed::{FeatureScratch, ShapeIndexedHog};
