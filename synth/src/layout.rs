//! The landmark layout of the procedural face against annotated faces: the mean shape of
//! frontal, neutral procedural faces and of an annotated set, each shape first aligned on its
//! eye centres (image-left pupil at (-0.5, 0), image-right at (0.5, 0), so one unit is the
//! inter-pupil distance). Where the means differ, a detector trained on procedural faces learns
//! other points than the annotators marked (reports/synth-to-real/procedural.md).

use crate::landmarks::ibug68_landmark_map;
use crate::mesh::MeanFace;
use crate::morphable::{IdentityParams, MorphableModel};
use facecap::scheme::LandmarkScheme;
use facecap::shape::{Shape, Similarity2};
use rand::SeedableRng;

/// `shape` moved, turned and scaled so its pupils sit at (-0.5, 0) and (0.5, 0).
pub fn eye_aligned(shape: &Shape, scheme: &LandmarkScheme) -> Shape {
    let pupils = Shape::from_points(&[shape.mean_of(&scheme.left_eye), shape.mean_of(&scheme.right_eye)]);
    let unit = Shape::from_points(&[[-0.5, 0.0], [0.5, 0.0]]);
    shape.transformed(&Similarity2::fit(&pupils, &unit))
}

/// The point-wise mean of eye-aligned shapes (all of `n_points` points).
pub fn mean_eye_aligned<'a>(shapes: impl IntoIterator<Item = &'a Shape>, scheme: &LandmarkScheme) -> Shape {
    let mut sum = vec![0.0f64; 2 * scheme.n_points];
    let mut n = 0usize;
    for s in shapes {
        for (acc, &v) in sum.iter_mut().zip(eye_aligned(s, scheme).as_flat()) {
            *acc += v as f64;
        }
        n += 1;
    }
    Shape::from_flat(sum.iter().map(|&v| (v / n.max(1) as f64) as f32).collect()).expect("even length")
}

/// The mean eye-aligned iBUG-68 shape of `n` frontal, neutral procedural faces (identities drawn
/// from `seed`) about `mean_face`, projected orthographically: model x and y are the image axes
/// of a face looking at the camera.
pub fn procedural_mean(mean_face: MeanFace, model_seed: u64, n: usize, seed: u64) -> Shape {
    let model = MorphableModel::with_mean_face(model_seed, mean_face);
    let map = ibug68_landmark_map(&model.topology);
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let shapes: Vec<Shape> = (0..n)
        .map(|_| {
            let verts = model.neutral(&IdentityParams::sample(&mut rng));
            let lm = map.vertices_for(|v| [verts[v][0], verts[v][1]]);
            Shape::from_points(&lm.iter().map(|&v| [verts[v][0], verts[v][1]]).collect::<Vec<_>>())
        })
        .collect();
    mean_eye_aligned(&shapes, &LandmarkScheme::ibug68())
}

/// Mean distance between the points of two aligned shapes over `range`, in inter-pupil units.
pub fn mean_distance(a: &Shape, b: &Shape, range: std::ops::Range<usize>) -> f32 {
    let n = range.len().max(1) as f32;
    range
        .map(|k| {
            let (p, q) = (a.point(k), b.point(k));
            ((p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2)).sqrt()
        })
        .sum::<f32>()
        / n
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn alignment_puts_the_pupils_on_the_unit_and_keeps_the_shape() {
        // A shape whose eyes are turned 30 degrees and 40 px apart: after alignment the pupils
        // are at (-0.5, 0) and (0.5, 0) and every distance is divided by 40.
        let scheme = LandmarkScheme::ibug68();
        let (c, s) = (30f32.to_radians().cos(), 30f32.to_radians().sin());
        let pts: Vec<[f32; 2]> = (0..68)
            .map(|k| {
                let (x, y) = match k {
                    36..=41 => (-20.0, 0.0),
                    42..=47 => (20.0, 0.0),
                    _ => (k as f32, 50.0 - k as f32),
                };
                [100.0 + c * x - s * y, 80.0 + s * x + c * y]
            })
            .collect();
        let a = eye_aligned(&Shape::from_points(&pts), &scheme);
        let close = |p: [f32; 2], q: [f32; 2]| (p[0] - q[0]).abs() < 1e-5 && (p[1] - q[1]).abs() < 1e-5;
        assert!(close(a.point(36), [-0.5, 0.0]) && close(a.point(45), [0.5, 0.0]));
        assert!(
            close(a.point(10), [10.0 / 40.0, 40.0 / 40.0]),
            "{:?}",
            a.point(10)
        );
    }

    #[test]
    fn the_300w_mean_face_moves_the_points_it_was_calibrated_on() {
        // Jaw top lower than the eyes on the template, near eye level on the calibrated face;
        // the mouth lower and the brows lower; the eyes where they were.
        let t = procedural_mean(MeanFace::Template, 7, 40, 3);
        let c = procedural_mean(MeanFace::Annotated300W, 7, 40, 3);
        assert!(
            t.point(0)[1] > 0.15 && c.point(0)[1].abs() < 0.08,
            "{:?} {:?}",
            t.point(0),
            c.point(0)
        );
        assert!(c.point(51)[1] > t.point(51)[1] + 0.03 && c.point(19)[1] > t.point(19)[1] + 0.03);
        assert!(mean_distance(&t, &c, 36..48) < 0.01);
    }
}
