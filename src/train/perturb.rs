//! Initial shapes: the mean shape placed in the face box, and seeded random perturbations of it
//! in scale, translation and rotation (as SDM samples its training initialisations).

use crate::shape::{BBox, Shape, Similarity2};
use crate::{Error, Result};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;

pub use crate::features::{box_frame, initial_shape};

/// The mean of the training shapes expressed in their boxes' frames.
pub fn mean_shape_in_box(shapes: &[(&Shape, BBox)]) -> Result<Shape> {
    let first = shapes
        .first()
        .ok_or_else(|| Error::numerical("mean shape", "no training shapes"))?;
    let n = first.0.len();
    let mut acc = vec![0.0f64; 2 * n];
    for (s, b) in shapes {
        if s.len() != n {
            return Err(Error::Dimension {
                context: "training shapes".into(),
                expected: n,
                got: s.len(),
            });
        }
        let to_box = box_frame(b).inverse();
        for (a, p) in acc.chunks_exact_mut(2).zip(s.points()) {
            let q = to_box.apply(p);
            a[0] += q[0] as f64;
            a[1] += q[1] as f64;
        }
    }
    let k = shapes.len() as f64;
    Shape::from_flat(acc.iter().map(|v| (v / k) as f32).collect())
        .ok_or_else(|| Error::numerical("mean shape", "odd coordinate count"))
}

/// Spread of the training perturbations (standard deviations, truncated at `truncate` sigma).
#[derive(Clone, Debug, PartialEq)]
pub struct PerturbParams {
    /// Initial shapes per training image.
    pub count: usize,
    /// Relative scale change, e.g. 0.08 = 8 %.
    pub scale_std: f64,
    /// Translation as a fraction of the box size.
    pub translation_std: f64,
    /// Rotation in degrees.
    pub rotation_std_deg: f64,
    pub truncate: f64,
}

impl Default for PerturbParams {
    fn default() -> Self {
        PerturbParams {
            count: 10,
            scale_std: 0.08,
            translation_std: 0.06,
            rotation_std_deg: 6.0,
            truncate: 2.5,
        }
    }
}

impl PerturbParams {
    pub fn check(&self) -> Result<PerturbParams> {
        if self.count == 0 || self.count > 1000 {
            return Err(Error::invalid(
                "perturbations.count",
                self.count,
                "must be in 1..=1000",
            ));
        }
        let ranges = [
            ("perturbations.scale_std", self.scale_std, 0.5),
            ("perturbations.translation_std", self.translation_std, 0.5),
            ("perturbations.rotation_std_deg", self.rotation_std_deg, 45.0),
            ("perturbations.truncate", self.truncate, 10.0),
        ];
        for (name, v, hi) in ranges {
            if !(v.is_finite() && (0.0..=hi).contains(&v)) {
                return Err(Error::invalid(name, v, format!("must be in [0, {hi}]")));
            }
        }
        Ok(self.clone())
    }

    /// The `count` initial shapes of image `image`, reproducible for `seed` whatever the order
    /// images are processed in.
    pub fn initial_shapes(&self, mean_in_box: &Shape, bbox: &BBox, image: usize, seed: u64) -> Vec<Shape> {
        let mut rng = ChaCha8Rng::seed_from_u64(seed ^ (image as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15));
        let t = self.truncate;
        let draw = |rng: &mut ChaCha8Rng| -> f64 {
            let v: f64 = rng.sample(StandardNormal);
            v.clamp(-t, t)
        };
        let frame = box_frame(bbox);
        let size = frame.scale() as f64;
        (0..self.count)
            .map(|_| {
                let s = (1.0 + self.scale_std * draw(&mut rng)).max(0.2);
                let angle = (self.rotation_std_deg * draw(&mut rng)).to_radians();
                let tx = self.translation_std * size * draw(&mut rng);
                let ty = self.translation_std * size * draw(&mut rng);
                // Perturb about the box centre: scale and rotate in the box frame, then shift.
                let local = Similarity2::from_parts(s as f32, angle as f32, 0.0, 0.0);
                let shift = Similarity2::from_parts(1.0, 0.0, tx as f32, ty as f32);
                mean_in_box.transformed(&local.then(&frame).then(&shift))
            })
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn mean_in_box_round_trips_through_the_box_frame() {
        let s = Shape::from_points(&[[10.0, 10.0], [30.0, 10.0], [20.0, 30.0]]);
        let b = s.bbox();
        let m = mean_shape_in_box(&[(&s, b)]).unwrap();
        let back = initial_shape(&m, &b);
        for (p, q) in back.points().zip(s.points()) {
            assert!((p[0] - q[0]).abs() < 1e-4 && (p[1] - q[1]).abs() < 1e-4);
        }
    }

    #[test]
    fn perturbations_are_seeded_and_spread_as_asked() {
        let m = Shape::from_points(&[[-0.3, -0.2], [0.3, -0.2], [0.0, 0.3]]);
        let b = BBox::new(100.0, 50.0, 200.0, 200.0);
        let p = PerturbParams {
            count: 400,
            ..PerturbParams::default()
        };
        let a = p.initial_shapes(&m, &b, 7, 42);
        assert_eq!(a, p.initial_shapes(&m, &b, 7, 42));
        assert_ne!(a, p.initial_shapes(&m, &b, 8, 42));
        let base = initial_shape(&m, &b);
        let (mut ss, mut tt) = (0.0f64, 0.0f64);
        for s in &a {
            let t = Similarity2::fit(&base, s);
            ss += ((t.scale() - 1.0) as f64).powi(2);
            let c = s.centroid();
            let c0 = base.centroid();
            tt += (((c[0] - c0[0]) / 200.0) as f64).powi(2);
        }
        let (sd_s, sd_t) = ((ss / 400.0).sqrt(), (tt / 400.0).sqrt());
        assert!((sd_s - 0.08).abs() < 0.015, "{sd_s}");
        // The centroid moves by the translation plus the rotation/scale of its offset from the
        // box centre, so allow a little more than the 0.06 asked.
        assert!((sd_t - 0.06).abs() < 0.02, "{sd_t}");
    }

    #[test]
    fn out_of_range_spread_is_rejected_by_name() {
        let e = PerturbParams {
            scale_std: 2.0,
            ..PerturbParams::default()
        }
        .check()
        .unwrap_err();
        assert!(e.to_string().contains("perturbations.scale_std"));
    }
}
