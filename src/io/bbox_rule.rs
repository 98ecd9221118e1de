//! The face box used when a dataset gives none (real LFPW has no boxes).
//!
//! Rule (deterministic, detector-like): take the tight box of the landmarks, centre a square of
//! side `scale * max(w, h)` on it (or, with `square = false`, the landmark box itself scaled by
//! `scale` about its centre: the peers' rule, [`DerivedBoxRule::landmark_box`]), then jitter it the way a face detector's output varies: the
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
    /// A square of the longer side (the project's rule); `false` keeps the landmark box's
    /// aspect (the rule the published baselines are given: the tight box x1.10).
    pub square: bool,
}

impl Default for DerivedBoxRule {
    fn default() -> Self {
        DerivedBoxRule {
            scale: 1.05,
            shift_jitter: 0.05,
            scale_jitter: 0.05,
            square: true,
        }
    }
}

impl DerivedBoxRule {
    pub fn new() -> Self {
        Self::default()
    }

    /// The tight landmark box scaled by `scale` about its centre, not squared, not jittered:
    /// what dlib's, OpenCV's and menpofit's published LFPW numbers are given (`scale = 1.10`).
    pub fn landmark_box(scale: f32) -> Self {
        DerivedBoxRule {
            scale,
            shift_jitter: 0.0,
            scale_jitter: 0.0,
            square: false,
        }
    }

    /// Parses a rule name: `derived` (the default rule) or `landmark-box-xS` (for example
    /// `landmark-box-x1.10`, [`landmark_box`](Self::landmark_box) with `scale = S`).
    pub fn from_name(name: &str) -> Result<Self> {
        if name == "derived" {
            return Ok(Self::default());
        }
        let scale = name
            .strip_prefix("landmark-box-x")
            .and_then(|s| s.parse::<f32>().ok())
            .ok_or_else(|| {
                Error::invalid(
                    "box rule",
                    name,
                    "expected `derived` or `landmark-box-xS` (e.g. landmark-box-x1.10)",
                )
            })?;
        Self::landmark_box(scale).check()
    }

    /// A short description for reports.
    pub fn describe(&self) -> String {
        if self.square {
            format!(
                "square of {} x the landmark box's longer side, jittered by up to {} of the side in x and y and {} in size by a hash of the file name",
                self.scale, self.shift_jitter, self.scale_jitter
            )
        } else {
            format!(
                "the tight landmark box scaled by {} about its centre, jittered by up to {} of its size in x and y and {} in size by a hash of the file name",
                self.scale, self.shift_jitter, self.scale_jitter
            )
        }
    }

    /// Whether the box is a square of the landmark box's longer side.
    pub fn square(mut self, square: bool) -> Self {
        self.square = square;
        self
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
        let grow = self.scale * (1.0 + self.scale_jitter * w);
        let (bw, bh) = if self.square {
            let side = grow * tight.width.max(tight.height).max(1.0);
            (side, side)
        } else {
            (grow * tight.width.max(1.0), grow * tight.height.max(1.0))
        };
        let (cx, cy) = (cx + self.shift_jitter * bw * u, cy + self.shift_jitter * bh * v);
        BBox::new(cx - 0.5 * bw, cy - 0.5 * bh, bw, bh)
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
    fn landmark_box_rule_scales_the_tight_box_about_its_centre() {
        let shape = Shape::from_points(&[[10.0, 20.0], [110.0, 20.0], [60.0, 70.0]]);
        let rule = DerivedBoxRule::from_name("landmark-box-x1.10").unwrap();
        assert_eq!(rule, DerivedBoxRule::landmark_box(1.10));
        let b = rule.derive(&shape, "image_0001.jpg");
        // Tight box 100 x 50 centred on (60, 45): 110 x 55, same centre, for every file name.
        assert!(
            (b.width - 110.0).abs() < 1e-4 && (b.height - 55.0).abs() < 1e-4,
            "{b:?}"
        );
        assert!((b.centre()[0] - 60.0).abs() < 1e-4 && (b.centre()[1] - 45.0).abs() < 1e-4);
        assert_eq!(b, rule.derive(&shape, "other.jpg"));
        assert_eq!(
            DerivedBoxRule::from_name("derived").unwrap(),
            DerivedBoxRule::default()
        );
        for bad in ["landmark-box-x", "landmark-box-x-1", "tight", "landmark-box-xNaN"] {
            assert!(DerivedBoxRule::from_name(bad).is_err(), "{bad}");
        }
    }

    #[test]
    fn check_rejects_bad_values() {
        assert!(DerivedBoxRule::new().scale(0.0).check().is_err());
        assert!(DerivedBoxRule::new().shift_jitter(1.5).check().is_err());
        assert!(DerivedBoxRule::new().scale_jitter(f32::NAN).check().is_err());
        assert!(DerivedBoxRule::new().check().is_ok());
    }
}
