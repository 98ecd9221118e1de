//! The face box used when a dataset gives none (real LFPW has no boxes).
//!
//! Rule (deterministic, detector-like): take the tight box of the landmarks, centre a square of
//! side `scale * max(w, h)` on it, then jitter it the way a face detector's output varies: the
//! centre moves by up to `shift_jitter * side` in x and in y, and the side is multiplied by
//! `1 + scale_jitter * u` with `u` in [-1, 1]. The three jitter numbers come from a 64-bit FNV-1a
//! hash of the image's file name (not its folder), stretched with SplitMix64, so a face gets the
//! same box on every machine and run, whatever folder the dataset is opened from.

use crate::{BBox, Error, Result, Shape};
use serde::{Deserialize, Serialize};

#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DerivedBoxRule {
    /// Side of the square box relative to the longer side of the landmark box.
    pub scale: f32,
    /// Largest centre shift, as a fraction of the side.
    pub shift_jitter: f32,
    /// Largest relative change of the side.
    pub scale_jitter: f32,
}

impl Default for DerivedBoxRule {
    fn default() -> Self {
        DerivedBoxRule {
            scale: 1.05,
            shift_jitter: 0.05,
            scale_jitter: 0.05,
        }
    }
}

impl DerivedBoxRule {
    pub fn new() -> Self {
        Self::default()
    }

    /// Box side relative to the landmark box's longer side.
    pub fn scale(mut self, scale: f32) -> Self {
        self.scale = scale;
        self
    }

    /// Largest centre shift as a fraction of the side.
    pub fn shift_jitter(mut self, f: f32) -> Self {
        self.shift_jitter = f;
        self
    }

    /// Largest relative change of the side.
    pub fn scale_jitter(mut self, f: f32) -> Self {
        self.scale_jitter = f;
        self
    }

    /// Validates the rule (all finite, `scale > 0`, jitters in [0, 1)).
    pub fn check(&self) -> Result<DerivedBoxRule> {
        if !(self.scale.is_finite() && self.scale > 0.0) {
            return Err(Error::invalid("derived_box.scale", self.scale, "must be > 0"));
        }
        if !(0.0..1.0).contains(&self.shift_jitter) {
            return Err(Error::invalid(
                "derived_box.shift_jitter",
                self.shift_jitter,
                "must be in [0, 1)",
            ));
        }
        if !(0.0..1.0).contains(&self.scale_jitter) {
            return Err(Error::invalid(
                "derived_box.scale_jitter",
                self.scale_jitter,
                "must be in [0, 1)",
            ));
        }
        Ok(*self)
    }

    /// The box for `shape` in the image called `file_name`.
    pub fn derive(&self, shape: &Shape, file_name: &str) -> BBox {
        let tight = shape.bbox();
        let [cx, cy] = tight.centre();
        let [u, v, w] = jitter_numbers(file_name);
        let side = self.scale * tight.width.max(tight.height).max(1.0) * (1.0 + self.scale_jitter * w);
        let (cx, cy) = (
            cx + self.shift_jitter * side * u,
            cy + self.shift_jitter * side * v,
        );
        BBox::new(cx - 0.5 * side, cy - 0.5 * side, side, side)
    }
}

/// 64-bit FNV-1a.
pub fn fnv1a64(bytes: &[u8]) -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for &b in bytes {
        h ^= b as u64;
        h = h.wrapping_mul(0x0000_0100_0000_01b3);
    }
    h
}

fn splitmix64(state: &mut u64) -> u64 {
    *state = state.wrapping_add(0x9e37_79b9_7f4a_7c15);
    let mut z = *state;
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}

/// Three numbers in [-1, 1] fixed by the file name.
fn jitter_numbers(file_name: &str) -> [f32; 3] {
    let mut state = fnv1a64(file_name.as_bytes());
    let mut next = || {
        // Top 24 bits give an exactly representable f32 in [0, 1).
        let u = (splitmix64(&mut state) >> 40) as f32 / (1u64 << 24) as f32;
        2.0 * u - 1.0
    };
    [next(), next(), next()]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fnv1a_matches_published_vectors() {
        // Test vectors from the FNV reference (isthe.com/chongo/tech/comp/fnv).
        assert_eq!(fnv1a64(b""), 0xcbf29ce484222325);
        assert_eq!(fnv1a64(b"a"), 0xaf63dc4c8601ec8c);
        assert_eq!(fnv1a64(b"foobar"), 0x85944171f73967e8);
    }

    #[test]
    fn derived_box_is_deterministic_and_within_jitter_bounds() {
        let shape = Shape::from_points(&[[10.0, 20.0], [110.0, 20.0], [60.0, 100.0]]);
        let rule = DerivedBoxRule::default();
        let a = rule.derive(&shape, "image_0001.jpg");
        assert_eq!(a, rule.derive(&shape, "image_0001.jpg"));
        assert_ne!(a, rule.derive(&shape, "image_0002.jpg"));
        let side0 = 1.05 * 100.0;
        assert!((a.width - a.height).abs() < 1e-4);
        assert!(a.width >= side0 * 0.95 - 1e-3 && a.width <= side0 * 1.05 + 1e-3);
        let c = a.centre();
        assert!((c[0] - 60.0).abs() <= 0.05 * a.width + 1e-3);
        assert!((c[1] - 60.0).abs() <= 0.05 * a.width + 1e-3);
        let still = DerivedBoxRule::new()
            .shift_jitter(0.0)
            .scale_jitter(0.0)
            .scale(1.0);
        assert_eq!(still.derive(&shape, "x.png"), BBox::new(10.0, 10.0, 100.0, 100.0));
    }

    #[test]
    fn check_rejects_bad_values() {
        assert!(DerivedBoxRule::new().scale(0.0).check().is_err());
        assert!(DerivedBoxRule::new().shift_jitter(1.5).check().is_err());
        assert!(DerivedBoxRule::new().scale_jitter(f32::NAN).check().is_err());
        assert!(DerivedBoxRule::new().check().is_ok());
    }
}
