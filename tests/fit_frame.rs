//! One-frame fitting on landmarks projected from the bilinear model itself.

mod fit_support;

use facecap::face3d::{Camera, FaceModel, Pose};
use facecap::fit::rigid::rotation_angle_between;
use facecap::fit::{FitParams, LandmarkFitter, PinholeCamera};
use facecap::Shape;
use fit_support::{camera, f32s, mixed_rows, synthetic_face};
use nalgebra::{Matrix3, Vector3};

fn model() -> FaceModel {
    synthetic_face(24, 16, 10, 12, 7)
}

fn truth(model: &FaceModel, yaw: f32) -> (Vec<f64>, Vec<f64>, Pose) {
    let c = &model.core;
    let u = mixed_rows(&[c.identity_row(3), c.identity_row(8), c.identity_row(15)]);
    let e = mixed_rows(&[c.expression_row(2), c.expression_row(5), c.expression_row(11)]);
    (
        u,
        e,
        Pose::from_euler(yaw, 12.0, -8.0, Vector3::new(6.0, -4.0, 800.0)),
    )
}

fn rotation(p: &Pose) -> Matrix3<f64> {
    p.rotation.matrix().map(|v| v as f64)
}

fn landmarks(model: &FaceModel, u: &[f64], e: &[f64], pose: &Pose, cam: &Camera) -> Shape {
    model.landmarks_2d(&f32s(u), &f32s(e), pose, cam)
}

#[test]
fn noise_free_landmarks_give_back_pose_and_expression_exactly() {
    let model = model();
    let cam = camera();
    let (u, e, pose) = truth(&model, 40.0);
    let target = landmarks(&model, &u, &e, &pose, &cam);
    let params = FitParams::new()
        .expression_iterations(200)
        .max_iterations(100)
        .n_alternations(6)
        .tolerance(1e-14);
    let params = FitParams {
        expression_prior: 0.0,
        ..params
    };
    let fitter = LandmarkFitter::new(model, &params).unwrap();
    let fit = fitter
        .fit_frame(&target, &PinholeCamera::from(&cam), Some(&u), None)
        .unwrap();
    let rot_err = rotation_angle_between(&fit.pose.rotation, &rotation(&pose)).to_degrees();
    assert!(rot_err < 1e-3, "rotation error {rot_err} deg");
    // C x2 u x3 e is linear in e, and perspective cannot tell a scaled face from a moved one:
    // (s e, s t) projects like (e, t). Recovery is exact up to that one gauge factor.
    let t_true = pose.translation.map(|v| v as f64);
    let s = fit.pose.translation.z / t_true.z;
    let t_err = (fit.pose.translation - t_true * s).norm();
    assert!(
        t_err < 1e-3 * t_true.norm(),
        "translation error {t_err} mm beyond the gauge s = {s}"
    );
    let e_err = fit
        .expression
        .iter()
        .zip(&e)
        .map(|(a, b)| (a - s * b).abs())
        .fold(0.0, f64::max);
    let e_scale = e.iter().map(|v| v.abs()).fold(0.0, f64::max);
    assert!(
        e_err < 2e-3 * e_scale,
        "expression error {e_err} (scale {e_scale}, gauge {s})"
    );
    assert!(
        fit.residuals.iter().all(|&r| r < 1e-3),
        "residuals {:?}",
        fit.residuals
    );
}

#[test]
fn contour_reassociation_follows_the_silhouette_of_a_profile_face() {
    let model = model();
    let cam = camera();
    let (u, e, pose) = truth(&model, 70.0);
    let target = landmarks(&model, &u, &e, &pose, &cam);
    let frontal_target = landmarks(
        &model,
        &u,
        &e,
        &Pose::from_euler(0.0, 12.0, -8.0, pose.translation),
        &cam,
    );
    let pc = PinholeCamera::from(&cam);
    let params = FitParams {
        expression_prior: 0.0,
        ..FitParams::new().n_alternations(6).expression_iterations(50)
    };
    let moving = LandmarkFitter::new(model.clone(), &params).unwrap();
    let fixed = LandmarkFitter::new(model, &FitParams::new().contour_reassociation(false)).unwrap();
    let with = moving.fit_frame(&target, &pc, Some(&u), None).unwrap();
    let without = fixed.fit_frame(&target, &pc, Some(&u), None).unwrap();
    let frontal = moving.fit_frame(&frontal_target, &pc, Some(&u), None).unwrap();
    // the contour vertex set under yaw differs from the frontal one
    assert_ne!(with.landmark_vertices[..17], frontal.landmark_vertices[..17]);
    assert_eq!(
        without.landmark_vertices,
        fixed
            .fit_frame(&frontal_target, &pc, Some(&u), None)
            .unwrap()
            .landmark_vertices
    );
    let rot =
        |r: &facecap::fit::FitResult| rotation_angle_between(&r.pose.rotation, &rotation(&pose)).to_degrees();
    let contour_err = |r: &facecap::fit::FitResult| r.residuals[..17].iter().sum::<f64>() / 17.0;
    assert!(
        with.mean_residual() < 0.05,
        "re-associated fit residual {}",
        with.mean_residual()
    );
    assert!(
        contour_err(&with) * 10.0 < contour_err(&without),
        "contour residual with re-association {} vs without {}",
        contour_err(&with),
        contour_err(&without)
    );
    assert!(
        rot(&with) < rot(&without),
        "rotation error {} vs {}",
        rot(&with),
        rot(&without)
    );
}

#[test]
fn bad_landmarks_are_errors_not_panics() {
    let fitter = LandmarkFitter::new(model(), &FitParams::new()).unwrap();
    let pc = PinholeCamera::from(&camera());
    let short = Shape::zeros(5);
    assert!(matches!(
        fitter.fit_frame(&short, &pc, None, None),
        Err(facecap::Error::Dimension {
            expected: 68,
            got: 5,
            ..
        })
    ));
    let mut nan = Shape::zeros(68);
    nan.set_point(3, [f32::NAN, 1.0]);
    assert!(fitter.fit_frame(&nan, &pc, None, None).is_err());
    // every landmark on one point: the DLT has no spread
    let same = Shape::from_points(&[[100.0, 100.0]; 68]);
    assert!(matches!(
        fitter.fit_frame(&same, &pc, None, None),
        Err(facecap::Error::Numerical { .. })
    ));
    assert!(fitter.fit_frame(&short, &pc, Some(&[0.0; 3]), None).is_err());
    assert!(LandmarkFitter::new(model(), &FitParams::new().huber_delta(-1.0)).is_err());
}

#[test]
fn contour_snap_fits_large_poses_closer_on_the_coarse_grid() {
    // noisy frames at yaw 45-65 deg on the coarse test grid (contour candidates ~5 px apart),
    // identity known: snapping each contour landmark to the silhouette point nearest its target
    // must lower the contour residual and, on average, the rotation error
    use rand::{Rng, SeedableRng};
    use rand_distr::{Distribution, Normal};
    let model = model();
    let c = &model.core;
    let cam = camera();
    let pc = PinholeCamera::from(&cam);
    let plain = LandmarkFitter::new(model.clone(), &FitParams::new()).unwrap();
    let snap = LandmarkFitter::new(model.clone(), &FitParams::new().contour_snap(true)).unwrap();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(31);
    let noise = Normal::new(0.0f32, 1.0).unwrap();
    let (mut rot, mut contour) = ([0.0; 2], [0.0; 2]);
    let n = 24;
    for k in 0..n {
        let u = mixed_rows(&[c.identity_row(k % 24), c.identity_row((k + 7) % 24)]);
        let e = mixed_rows(&[c.expression_row(k % 16), c.expression_row((k + 3) % 16)]);
        let side = if k % 2 == 0 { 1.0 } else { -1.0 };
        let pose = Pose::from_euler(
            side * rng.gen_range(45.0..65.0),
            rng.gen_range(-20.0..20.0),
            rng.gen_range(-15.0..15.0),
            Vector3::new(0.0, 0.0, 800.0),
        );
        let mut s = landmarks(&model, &u, &e, &pose, &cam);
        for v in s.as_flat_mut() {
            *v += noise.sample(&mut rng);
        }
        for (i, fitter) in [&plain, &snap].into_iter().enumerate() {
            let fit = fitter.fit_frame(&s, &pc, Some(&u), None).unwrap();
            rot[i] += rotation_angle_between(&fit.pose.rotation, &rotation(&pose)).to_degrees() / n as f64;
            contour[i] += fit.residuals[..17].iter().sum::<f64>() / 17.0 / n as f64;
        }
    }
    assert!(
        contour[1] < contour[0] && rot[1] < rot[0],
        "contour residual {:.3} -> {:.3} px, rotation {:.3} -> {:.3} deg",
        contour[0],
        contour[1],
        rot[0],
        rot[1]
    );
}
