//! Shape-indexed multi-scale HOG features (thesis 3.1 and 3.2: "HOG is adopted as our feature
//! function" h(I, s)).
//!
//! The face is first brought to a canonical size and orientation by the similarity that takes
//! the current shape onto the mean shape, then a HOG descriptor (Dalal-Triggs gradients, soft
//! orientation binning into cells, L2-Hys block normalisation) is computed on a patch around
//! every landmark at every scale. The descriptors are therefore independent of image
//! resolution, in-plane rotation and face size.
//!
//! - [`crop`]: [`FaceCrop`], the normalised face crop every feature is computed on, and its
//!   resampler.
//! - [`params`]: user-facing [`HogParams`], validated once into a [`HogSpec`].
//! - [`pyramid`]: [`PreparedImage`], the grayscale image and its anti-aliased 2x pyramid.
//! - [`hog`]: the per-patch kernel (gradients, binning, block normalisation).
//! - [`shape_indexed`]: [`ShapeIndexedHog`], patch sampling around every landmark.
//!
//! Descriptor layout: landmark-major, then scale, then block, cell, bin
//! ([`ShapeIndexedHog::offset`]). With the default [`HogParams`] a landmark has 64 values
//! (2 scales x 2x2 cells x 8 bins, one L2-Hys block per scale): 4352 for the 68-point scheme.
//! The hot paths have AVX2 and AVX-512 versions chosen at run time ([`set_simd`] turns them
//! off, [`set_avx512`] the AVX-512 ones alone), and the portable code is the same arithmetic.

pub mod crop;
pub mod hog;
pub mod params;
pub mod pyramid;
pub mod shape_indexed;

use std::sync::atomic::{AtomicBool, Ordering};

pub use crop::{box_frame, initial_shape, transform_box, FaceCrop};
pub use hog::PatchHog;
pub use params::{HogParams, HogSpec};
pub use pyramid::{Plane, PreparedImage};
pub use shape_indexed::{FeatureScratch, ShapeIndexedHog, StageFeatures};

static SIMD_ALLOWED: AtomicBool = AtomicBool::new(true);
static AVX512_ALLOWED: AtomicBool = AtomicBool::new(true);

/// Allow (the default) or forbid the AVX2 and AVX-512 kernels, which are used only when the CPU
/// has the instructions.
/// The portable code computes the same values; this switch exists so tests and benchmarks can
/// exercise and time both.
pub fn set_simd(allowed: bool) {
    SIMD_ALLOWED.store(allowed, Ordering::Relaxed);
}

/// Whether the AVX2 kernels run on this CPU now.
pub fn simd_active() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        SIMD_ALLOWED.load(Ordering::Relaxed) && std::arch::is_x86_feature_detected!("avx2")
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        false
    }
}

/// Allow (the default) or forbid the AVX-512 kernels alone, so that a CPU which has them also
/// tests and times the AVX2 ones that CPUs without them run.
pub fn set_avx512(allowed: bool) {
    AVX512_ALLOWED.store(allowed, Ordering::Relaxed);
}

/// Whether the AVX-512 kernels run on this CPU now (only where the AVX2 ones do too).
pub fn avx512_active() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        simd_active()
            && AVX512_ALLOWED.load(Ordering::Relaxed)
            && std::arch::is_x86_feature_detected!("avx512f")
            && std::arch::is_x86_feature_detected!("avx512vl")
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        false
    }
}
