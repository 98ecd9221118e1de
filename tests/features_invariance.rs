//! The descriptor does not depend on where the face is, how it is rotated in the image plane,
//! or how large it is: render one smooth pattern under two similarities and compare.

use facecap::features::{HogParams, PreparedImage, ShapeIndexedHog};
use facecap::{Shape, Similarity2};

/// A smooth pattern in face coordinates (unit face); low frequencies so bilinear sampling of
/// any rendering is accurate.
fn pattern(u: f64, v: f64) -> f64 {
    0.5 + 0.2 * (5.0 * u + 1.0).sin() * (4.0 * v - 0.5).cos()
        + 0.15 * (7.0 * (u + v)).sin()
        + 0.1 * (9.0 * u - 6.0 * v).cos()
}

/// Render the pattern with face coordinates mapped to the image by `face_to_image`.
fn render(w: usize, h: usize, face_to_image: &Similarity2) -> PreparedImage {
    let inv = face_to_image.inverse();
    let data = (0..w * h)
        .map(|i| {
            let q = inv.apply([(i % w) as f32, (i / w) as f32]);
            pattern(q[0] as f64, q[1] as f64) as f32
        })
        .collect();
    PreparedImage::from_gray(w, h, data).unwrap()
}

fn unit_face() -> Shape {
    Shape::from_points(&[
        [-0.9, -0.3],
        [-0.7, 0.4],
        [0.0, 0.9],
        [0.7, 0.4],
        [0.9, -0.3],
        [-0.4, -0.25],
        [0.4, -0.25],
        [0.0, 0.1],
        [0.0, 0.5],
    ])
}

fn features(hog: &ShapeIndexedHog, t: &Similarity2, w: usize, h: usize) -> (Vec<f32>, Similarity2) {
    let img = render(w, h, t);
    let mut out = vec![0.0; hog.dim()];
    let sim = hog.extract(&img, &unit_face().transformed(t), &mut out).unwrap();
    (out, sim)
}

fn relative_difference(a: &[f32], b: &[f32]) -> f32 {
    let d: f32 = a
        .iter()
        .zip(b)
        .map(|(x, y)| (x - y) * (x - y))
        .sum::<f32>()
        .sqrt();
    let n: f32 = a.iter().map(|x| x * x).sum::<f32>().sqrt();
    d / n
}

#[test]
fn whole_pixel_translation_gives_identical_features() {
    let hog = ShapeIndexedHog::new(HogParams::new().check().unwrap(), &unit_face()).unwrap();
    let t = Similarity2::from_parts(40.0, 0.0, 60.0, 60.0);
    let (a, _) = features(&hog, &t, 140, 140);
    let (b, _) = features(
        &hog,
        &t.then(&Similarity2::from_parts(1.0, 0.0, 13.0, -7.0)),
        140,
        140,
    );
    assert!(relative_difference(&a, &b) < 1e-4);
}

#[test]
fn rotation_and_face_size_leave_the_descriptor_nearly_unchanged() {
    let hog = ShapeIndexedHog::new(HogParams::new().check().unwrap(), &unit_face()).unwrap();
    // Reference: face width 80 px = canonical size (the unit face is 1.8 wide).
    let base = Similarity2::from_parts(80.0 / 1.8, 0.0, 80.0, 80.0);
    let (a, sa) = features(&hog, &base, 160, 160);
    assert!((sa.scale() - 1.0).abs() < 1e-3);
    let cases = [
        (Similarity2::from_parts(80.0 / 1.8, 0.6, 80.0, 80.0), 160, 0.02),
        (Similarity2::from_parts(80.0 / 1.8, -2.0, 80.0, 80.0), 160, 0.02),
        // 2.5x larger: sampled from pyramid level 1 (blurred) -> a little more difference.
        (Similarity2::from_parts(200.0 / 1.8, 0.3, 200.0, 200.0), 400, 0.03),
        // 0.75x smaller: upsampled by bilinear interpolation.
        (Similarity2::from_parts(60.0 / 1.8, 0.0, 60.0, 60.0), 120, 0.03),
    ];
    for (t, side, tol) in cases {
        let (b, sb) = features(&hog, &t, side, side);
        // The returned similarity maps the image frame onto the canonical one: its scale is
        // the canonical size over the face size.
        assert!((sb.scale() * t.scale() - sa.scale() * base.scale()).abs() < 1e-2);
        let d = relative_difference(&a, &b);
        assert!(d < tol, "{t:?}: relative difference {d}");
    }
    // And a different pattern position really changes it (the bound above is meaningful).
    let shifted = Similarity2::from_parts(80.0 / 1.8, 0.0, 80.0, 80.0);
    let img = render(
        160,
        160,
        &shifted.then(&Similarity2::from_parts(1.0, 0.0, 9.0, 4.0)),
    );
    let mut c = vec![0.0; hog.dim()];
    hog.extract(&img, &unit_face().transformed(&shifted), &mut c)
        .unwrap();
    assert!(relative_difference(&a, &c) > 0.2);
}
