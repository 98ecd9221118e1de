//! Robust fitting with outliers and identity over a sequence, on the procedural bilinear model.

mod fit_support;

use facecap::face3d::FaceModel;
use facecap::fit::rigid::rotation_angle_between;
use facecap::fit::{fit_single_image, FitParams, LandmarkFitter, PinholeCamera};
use facecap::Shape;
use fit_support::{camera, f32s, mixed_rows, random_pose};
use nalgebra::{Matrix3, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};

fn model() -> FaceModel {
    fit_support::synthetic_face(24, 16, 10, 12, 11)
}

/// Noisy landmarks of `u` with a random expression and large pose; `outliers` of them moved 10-30 px.
fn frame(model: &FaceModel, rng: &mut ChaCha8Rng, u: &[f64], outliers: f64) -> (Shape, Matrix3<f64>) {
    let c = &model.core;
    let rows: Vec<Vec<f32>> = (0..3)
        .map(|_| c.expression_row(rng.gen_range(0..c.n_expressions())))
        .collect();
    let e = mixed_rows(&rows);
    let pose = random_pose(rng, 60.0);
    let mut s = model.landmarks_2d(&f32s(u), &f32s(&e), &pose, &camera());
    let noise = Normal::new(0.0, 1.0).unwrap();
    for i in 0..s.len() {
        let p = s.point(i);
        let mut q = [p[0] + noise.sample(rng) as f32, p[1] + noise.sample(rng) as f32];
        if rng.gen_bool(outliers) {
            let (a, r) = (
                rng.gen_range(0.0..std::f32::consts::TAU),
                rng.gen_range(10.0..30.0f32),
            );
            q = [q[0] + r * a.cos(), q[1] + r * a.sin()];
        }
        s.set_point(i, q);
    }
    (s, pose.rotation.matrix().map(|v| v as f64))
}

#[test]
fn huber_fit_resists_outliers_where_least_squares_degrades() {
    let model = model();
    let c = &model.core;
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let u = mixed_rows(&[c.identity_row(2), c.identity_row(9), c.identity_row(20)]);
    let cam = PinholeCamera::from(&camera());
    let huber = LandmarkFitter::new(model.clone(), &FitParams::new()).unwrap();
    let plain = LandmarkFitter::new(model.clone(), &FitParams::new().huber_delta(f64::INFINITY)).unwrap();
    let (mut err_huber, mut err_plain) = (0.0, 0.0);
    let n = 8;
    for _ in 0..n {
        let (s, truth) = frame(&model, &mut rng, &u, 0.1);
        let h = huber.fit_frame(&s, &cam, Some(&u), None).unwrap();
        let p = plain.fit_frame(&s, &cam, Some(&u), None).unwrap();
        err_huber += rotation_angle_between(&h.pose.rotation, &truth).to_degrees() / n as f64;
        err_plain += rotation_angle_between(&p.pose.rotation, &truth).to_degrees() / n as f64;
    }
    assert!(err_huber < 2.0, "Huber rotation error {err_huber} deg");
    assert!(
        err_plain > 1.5 * err_huber,
        "least squares {err_plain} deg vs Huber {err_huber} deg"
    );
}

/// Mean vertex distance of the neutral meshes after the best scale and translation (the
/// bilinear gauge leaves the scale of u free against e).
fn mesh_error(model: &FaceModel, u: &[f64], truth: &[f64]) -> f64 {
    let e = model.core.neutral_expression();
    let pts = |u: &[f64]| -> Vec<Vector3<f64>> {
        model
            .core
            .mesh(&f32s(u), &e)
            .iter()
            .map(|p| Vector3::new(p[0] as f64, p[1] as f64, p[2] as f64))
            .collect()
    };
    let (a, b) = (pts(u), pts(truth));
    let n = a.len() as f64;
    let (ca, cb) = (
        a.iter().sum::<Vector3<f64>>() / n,
        b.iter().sum::<Vector3<f64>>() / n,
    );
    let s = a
        .iter()
        .zip(&b)
        .map(|(p, q)| (p - ca).dot(&(q - cb)))
        .sum::<f64>()
        / a.iter().map(|p| (p - ca).norm_squared()).sum::<f64>();
    a.iter()
        .zip(&b)
        .map(|(p, q)| ((p - ca) * s - (q - cb)).norm())
        .sum::<f64>()
        / n
}

#[test]
fn identity_from_many_frames_beats_every_single_frame() {
    let model = model();
    let c = &model.core;
    let mut rng = ChaCha8Rng::seed_from_u64(8);
    let person = mixed_rows(&[c.identity_row(4), c.identity_row(13), c.identity_row(19)]);
    let cam = PinholeCamera::from(&camera());
    let fitter = LandmarkFitter::new(model.clone(), &FitParams::new()).unwrap();
    let shapes: Vec<Shape> = (0..20).map(|_| frame(&model, &mut rng, &person, 0.0).0).collect();
    let best_single = shapes
        .iter()
        .map(|s| {
            // either single-frame estimate: the single-image path (pose and expression fixed)
            // or the joint solver on the one frame
            let single = fit_single_image(&fitter, s, &cam).unwrap();
            let fit = fitter.fit_frame(s, &cam, None, None).unwrap();
            let u = fitter.solve_identity(&[(&fit, s)], &fit.identity).unwrap();
            mesh_error(&model, &u, &person).min(mesh_error(&model, &single.identity, &person))
        })
        .fold(f64::INFINITY, f64::min);
    let seq = fitter.fit_sequence(&shapes, &cam).unwrap();
    assert!(
        seq.identity_frames.len() >= 15,
        "only {} frames kept",
        seq.identity_frames.len()
    );
    let joint = mesh_error(&model, &seq.identity, &person);
    let mean = mesh_error(
        &model,
        &c.mean_identity().iter().map(|&v| v as f64).collect::<Vec<_>>(),
        &person,
    );
    assert!(
        joint < best_single,
        "joint {joint} mm vs best single frame {best_single} mm"
    );
    assert!(joint < mean, "joint {joint} mm vs mean face {mean} mm");
}

#[test]
fn frames_that_fit_badly_are_left_out_of_the_identity_solve() {
    let model = model();
    let c = &model.core;
    let mut rng = ChaCha8Rng::seed_from_u64(12);
    let person = mixed_rows(&[c.identity_row(1), c.identity_row(6), c.identity_row(17)]);
    let cam = PinholeCamera::from(&camera());
    let fitter = LandmarkFitter::new(model.clone(), &FitParams::new()).unwrap();
    let mut shapes: Vec<Shape> = (0..10).map(|_| frame(&model, &mut rng, &person, 0.0).0).collect();
    // frame 4: half its landmarks scrambled, as a failed detection would give
    for i in (0..68).step_by(2) {
        let p = shapes[4].point(i);
        shapes[4].set_point(i, [p[0] + 25.0, p[1] - 18.0]);
    }
    let seq = fitter.fit_sequence(&shapes, &cam).unwrap();
    let kept = &seq.identity_frames;
    assert!(!kept.contains(&4), "{kept:?}");
    // the rule is a threshold on the RMS residual: every kept frame fits at least as well as
    // every fitted frame left out, and most frames are kept
    let rms = |i: usize| seq.frames[i].as_ref().map(|r| r.rms_residual());
    let worst_kept = kept.iter().filter_map(|&i| rms(i)).fold(0.0, f64::max);
    for i in (0..shapes.len()).filter(|i| !kept.contains(i)) {
        if let Some(r) = rms(i) {
            assert!(
                r > worst_kept,
                "frame {i} ({r} px) left out, a {worst_kept} px frame kept"
            );
        }
    }
    assert!(kept.len() >= 6, "{kept:?}");
    // and the identity from the kept frames is better than the mean face
    let mean = c.mean_identity().iter().map(|&v| v as f64).collect::<Vec<_>>();
    assert!(mesh_error(&model, &seq.identity, &person) < mesh_error(&model, &mean, &person));
}

/// Noise-free-ish (0.5 px) landmarks of `u` seen by `cam` at distance `z`: yaw up to 40 degrees.
fn frames_at(
    model: &FaceModel,
    seed: u64,
    u: &[f64],
    cam: &facecap::face3d::Camera,
    z: f32,
    n: usize,
) -> Vec<Shape> {
    let c = &model.core;
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let noise = Normal::new(0.0, 0.5).unwrap();
    (0..n)
        .map(|_| {
            let rows: Vec<Vec<f32>> = (0..2)
                .map(|_| c.expression_row(rng.gen_range(0..c.n_expressions())))
                .collect();
            let e = mixed_rows(&rows);
            let pose = facecap::face3d::Pose::from_euler(
                rng.gen_range(-40.0..40.0),
                rng.gen_range(-15.0..15.0),
                rng.gen_range(-10.0..10.0),
                Vector3::new(rng.gen_range(-30.0..30.0), rng.gen_range(-20.0..20.0), z),
            );
            let mut s = model.landmarks_2d(&f32s(u), &f32s(&e), &pose, cam);
            for i in 0..s.len() {
                let p = s.point(i);
                s.set_point(
                    i,
                    [
                        p[0] + noise.sample(&mut rng) as f32,
                        p[1] + noise.sample(&mut rng) as f32,
                    ],
                );
            }
            s
        })
        .collect()
}

#[test]
fn sequence_recovers_a_known_focal_length_from_either_side() {
    let model = model();
    let c = &model.core;
    let person = mixed_rows(&[c.identity_row(3), c.identity_row(8), c.identity_row(21)]);
    // a 640 px wide frame with a 60 degree field of view, the face about 170 px wide
    let truth = facecap::face3d::Camera::pinhole(facecap::face3d::Camera::focal_for_fov(640, 60.0), 640, 360);
    let shapes = frames_at(&model, 21, &person, &truth, 500.0, 24);
    let fitter = LandmarkFitter::new(model.clone(), &FitParams::new().solve_focal(true)).unwrap();
    for start in [0.6, 1.6] {
        let cam = PinholeCamera::centred(truth.fx as f64 * start, 640, 360);
        let seq = fitter.fit_sequence(&shapes, &cam).unwrap();
        let share = (seq.camera.fx - truth.fx as f64).abs() / truth.fx as f64;
        eprintln!(
            "start {start}: focal {:.1} against {:.1}",
            seq.camera.fx, truth.fx
        );
        assert!(
            share < 0.10,
            "start {start}: focal {} against the true {} ({:.1} %)",
            seq.camera.fx,
            truth.fx,
            100.0 * share
        );
    }
}
