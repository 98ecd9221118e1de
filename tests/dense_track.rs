//! The dense stage on rendered faces (facecap-synth draws them; the tracker itself never reads
//! the generator): the photometric Jacobian against central differences, the learned texture
//! of a static sequence against the rendered albedo, a perturbed start converging to a known
//! pose, and an occluder over half the face flagged and kept out of the pose.

use facecap::fit::rigid::{exp_so3, log_so3, Rigid};
use facecap::fit::PinholeCamera;
use facecap::runtime::dense::image::{GradientFrame, GrayF32};
use facecap::runtime::dense::photometric::POSE_PARAMS;
use facecap::runtime::dense::texture::TextureBuilder;
use facecap::runtime::dense::{vertex_term, DenseParams, DenseTracker, FaceTexture, FrameParams, VertexData};
use facecap_synth::render::Light;
use facecap_synth::scene::morphable_face::MorphableFace;
use facecap_synth::scene::{self, rotation_from_euler, FaceSource, SceneParams, SceneRanges};
use nalgebra::{Matrix3, Vector3};

const W: u32 = 320;
const H: u32 = 240;

fn face() -> MorphableFace {
    MorphableFace::new(12, 8, 7).expect("morphable model")
}

fn ranges() -> SceneRanges {
    SceneRanges {
        width: W,
        height: H,
        occluder_probability: 0.0,
        blur_probability: 0.0,
        noise_sigma: [0.0, 0.0],
        jpeg_probability: 0.0,
        yaw_deg: [0.0, 0.0],
        pitch_deg: [0.0, 0.0],
        roll_deg: [0.0, 0.0],
        ..SceneRanges::default()
    }
}

/// The shot re-aimed at `yaw`, `pitch` (degrees) about the head's centre.
fn with_pose(mut p: SceneParams, face: &dyn FaceSource, yaw: f32, pitch: f32) -> SceneParams {
    let verts = face.mesh(&p.identity, &p.expression);
    let n = verts.len() as f32;
    let c = verts.iter().fold([0.0f32; 3], |a, v| {
        [a[0] + v[0] / n, a[1] + v[1] / n, a[2] + v[2] / n]
    });
    let old = scene::to_camera(&p.rotation, &p.translation, c);
    let r = rotation_from_euler(yaw, pitch, 0.0);
    let m = r.matrix();
    p.rotation = [0, 1, 2].map(|i| [m[(i, 0)], m[(i, 1)], m[(i, 2)]]);
    let rc = scene::to_camera(&p.rotation, &[0.0; 3], c);
    p.translation = [old[0] - rc[0], old[1] - rc[1], old[2] - rc[2]];
    p
}

fn rigid(p: &SceneParams) -> Rigid {
    Rigid {
        rotation: Matrix3::from_fn(|i, j| p.rotation[i][j] as f64),
        translation: Vector3::new(
            p.translation[0] as f64,
            p.translation[1] as f64,
            p.translation[2] as f64,
        ),
    }
}

fn camera(p: &SceneParams) -> PinholeCamera {
    let c = p.camera;
    PinholeCamera {
        fx: c.fx as f64,
        fy: c.fy as f64,
        cx: c.cx as f64,
        cy: c.cy as f64,
        k1: c.k1 as f64,
        k2: c.k2 as f64,
    }
}

fn gray(p: &SceneParams, face: &MorphableFace) -> image::GrayImage {
    let r = scene::render(face, p, None, &ranges()).expect("render");
    image::DynamicImage::ImageRgb8(r.image).to_luma8()
}

fn f64s(v: &[f32]) -> Vec<f64> {
    v.iter().map(|&x| x as f64).collect()
}

/// A texture learned from frames of the person at the given yaws, with the true parameters.
fn learned_texture(
    tracker: &DenseTracker,
    base: &SceneParams,
    face: &MorphableFace,
    yaws: &[f32],
    median: bool,
) -> FaceTexture {
    let mut b = TextureBuilder::new(&tracker.atlas);
    for &yaw in yaws {
        let p = with_pose(base.clone(), face, yaw, 0.0);
        let img = GrayF32::from_gray(&gray(&p, face));
        b.add(
            &tracker.lift_frame(&img, &rigid(&p), &f64s(&p.expression), None),
            true,
        );
    }
    if median {
        b.median(1)
    } else {
        b.mean(1)
    }
}

fn base_shot(face: &MorphableFace) -> SceneParams {
    let mut p = scene::sample(3, face, &ranges());
    // Ambient light only: the frames show the albedo, so the texture (a mean over views, the
    // thesis's low-rank approximation) explains them. With a directional light the shading
    // moves over the face as it turns and biases the photometric minimum of these smooth
    // procedural faces (measured: the median residual falls from 2.4 to 1.75 grey levels
    // 3 mm away from the true pose under ambient 0.7 + diffuse 0.3).
    p.light = Light {
        ambient: 1.0,
        diffuse: 0.0,
        specular: 0.0,
        ..Light::default()
    };
    p.occluders.clear();
    p
}

#[test]
fn the_learned_texture_of_a_static_sequence_matches_the_rendered_albedo() {
    let face = face();
    let mut base = base_shot(&face);
    // Ambient light only: the rendered grey level is the (display-encoded) albedo.
    base.light = Light {
        ambient: 1.0,
        diffuse: 0.0,
        specular: 0.0,
        ..Light::default()
    };
    let tracker = DenseTracker::new(
        &face.model,
        &f64s(&base.identity),
        camera(&base),
        DenseParams::default().check().expect("defaults"),
    );
    for median in [false, true] {
        let tex = learned_texture(
            &tracker,
            &base,
            &face,
            &[-24.0, -14.0, -5.0, 4.0, 15.0, 25.0],
            median,
        );
        // The reference: a view none of the learning frames had, lifted the same way.
        let p = with_pose(base.clone(), &face, 9.0, 6.0);
        let img = GrayF32::from_gray(&gray(&p, &face));
        let seen = tracker.lift_frame(&img, &rigid(&p), &f64s(&p.expression), None);
        let mut b = TextureBuilder::new(&tracker.atlas);
        b.add(&seen, false);
        let truth = b.mean(1);
        let (err, shared) = tex.mean_abs_difference(&truth);
        eprintln!("median {median}: texture error {err:.2} grey levels over {shared} texels");
        assert!(shared > 5000, "{shared} texels compared");
        // Resampling twice (frame -> texture -> compare) blurs the fine brow and lip detail.
        assert!(err < 1.5, "texture error {err:.2} grey levels");
    }
}

/// A linear ramp `F = 100 + gx x + gy y` with its exact gradient: bilinear sampling and the
/// gradient images are exact, so central differences test the chain rule through the
/// projection and the pose alone. Two ramps with independent gradients test both rows of
/// `d pi / d theta`.
fn ramp_frame(w: usize, h: usize, g: [f32; 2]) -> GradientFrame {
    let img = |f: &dyn Fn(f32, f32) -> f32| GrayF32 {
        width: w,
        height: h,
        data: (0..w * h).map(|i| f((i % w) as f32, (i / w) as f32)).collect(),
    };
    GradientFrame {
        image: img(&|x, y| 100.0 + g[0] * x + g[1] * y),
        gx: img(&|_, _| g[0]),
        gy: img(&|_, _| g[1]),
        origin: [0, 0],
    }
}

#[test]
fn the_photometric_jacobian_matches_central_differences() {
    let face = face();
    let base = with_pose(base_shot(&face), &face, 14.0, -6.0);
    let cam = camera(&base);
    let core = &face.model.core;
    let shapes = core.expression_blendshapes(&base.identity);
    let k = shapes.n_shapes;
    let params = FrameParams {
        pose: rigid(&base),
        expression: f64s(&base.expression),
        gain: 1.1,
        bias: -3.0,
        light: [0.08, -0.05, 0.03],
    };
    let mut checked = 0;
    for (v, g) in (0..core.n_vertices())
        .step_by(397)
        .flat_map(|v| [(v, [0.7, 0.4]), (v, [-0.3, 0.9])])
    {
        let frame = ramp_frame(W as usize, H as usize, g);
        let data = VertexData {
            basis: (0..k)
                .map(|s| {
                    let b = shapes.vertex(s, v);
                    [b[0] as f64, b[1] as f64, b[2] as f64]
                })
                .collect(),
            texture: 97.0,
            normal: {
                let n = Vector3::new(0.3, -0.2, -0.9).normalize();
                [n.x, n.y, n.z]
            },
        };
        let mut jexp = vec![0.0; k];
        let Some(t) = vertex_term(&data, &params, &cam, &frame, Some(&mut jexp)) else {
            continue;
        };
        let res = |p: &FrameParams| vertex_term(&data, p, &cam, &frame, None).map(|t| t.residual);
        // Pose: rotation increment about R (R exp([w]x)), translation, gain, bias, light.
        for j in 0..POSE_PARAMS {
            // Steps large enough that the f32 image sampling's rounding does not dominate.
            let h = match j {
                0..=2 | 8.. => 2e-3,
                _ => 0.2,
            };
            let step = |s: f64| {
                let mut d = [0.0; POSE_PARAMS];
                d[j] = s;
                FrameParams {
                    pose: params
                        .pose
                        .perturbed(&Vector3::new(d[0], d[1], d[2]), &Vector3::new(d[3], d[4], d[5])),
                    expression: params.expression.clone(),
                    gain: params.gain + d[6],
                    bias: params.bias + d[7],
                    light: [0, 1, 2].map(|k| params.light[k] + d[8 + k]),
                }
            };
            let (Some(a), Some(b)) = (res(&step(h)), res(&step(-h))) else {
                continue;
            };
            let fd = (a - b) / (2.0 * h);
            // Relative to the size of the row's block: a rotation component is a difference of
            // terms of |grad F| |d pi / d w|, so it can be small by cancellation.
            let block = if j < 3 {
                &t.pose[0..3]
            } else if j < 6 {
                &t.pose[3..6]
            } else if j >= 8 {
                &t.pose[8..11]
            } else {
                &t.pose[j..j + 1]
            };
            let scale = block.iter().map(|v| v * v).sum::<f64>().sqrt().max(1.0);
            let tol = 2e-3 * scale;
            assert!(
                (fd - t.pose[j]).abs() < tol,
                "vertex {v} pose {j}: analytic {} fd {fd}",
                t.pose[j]
            );
        }
        for (j, &an) in jexp.iter().enumerate() {
            let h = 0.01;
            let step = |s: f64| {
                let mut p = params.clone();
                p.expression[j] += s;
                p
            };
            let (Some(a), Some(b)) = (res(&step(h)), res(&step(-h))) else {
                continue;
            };
            let fd = (a - b) / (2.0 * h);
            assert!(
                (fd - an).abs() < 5e-3 * an.abs().max(1.0),
                "vertex {v} expression {j}: analytic {an} fd {fd}"
            );
        }
        checked += 1;
    }
    assert!(checked >= 10, "{checked} vertex and ramp pairs checked");
}

fn rotation_error_deg(a: &Matrix3<f64>, b: &Matrix3<f64>) -> f64 {
    log_so3(&(a.transpose() * b)).norm().to_degrees()
}

struct Setup {
    face: MorphableFace,
    truth: SceneParams,
    texture: FaceTexture,
}

fn setup() -> Setup {
    let face = face();
    let base = base_shot(&face);
    let truth = with_pose(base.clone(), &face, 11.0, 4.0);
    let tracker = DenseTracker::new(
        &face.model,
        &f64s(&base.identity),
        camera(&base),
        DenseParams::default().check().expect("defaults"),
    );
    let texture = learned_texture(&tracker, &base, &face, &[-20.0, -8.0, 0.0, 6.0, 18.0], true);
    drop(tracker);
    Setup { face, truth, texture }
}

fn perturbed(truth: &SceneParams) -> FrameParams {
    let r = rigid(truth);
    FrameParams::new(
        Rigid {
            rotation: r.rotation * exp_so3(&Vector3::new(0.03, -0.035, 0.02)),
            translation: r.translation + Vector3::new(2.5, -2.0, 6.0),
        },
        f64s(&truth.expression),
    )
}

fn track(
    s: &Setup,
    img: &image::GrayImage,
    beta: f64,
    coarse_sigma: f64,
    expression_steps: usize,
) -> (facecap::runtime::dense::DenseFrame, Vec<usize>) {
    let tracker = DenseTracker::new(
        &s.face.model,
        &f64s(&s.truth.identity),
        camera(&s.truth),
        DenseParams {
            pose_steps: 20,
            expression_steps,
            coarse_sigma,
            occlusion: facecap::runtime::dense::OcclusionParams {
                enabled: true,
                inner_iterations: 4,
                ..Default::default()
            },
            ..DenseParams::default()
        }
        .check()
        .expect("params"),
    );
    let verts = tracker.vertex_data_for(&s.texture);
    let start = perturbed(&s.truth);
    let frame = GradientFrame::new(img);
    let coarse = tracker.coarse_frame(img);
    let mut out = tracker.track_frame(
        &frame,
        coarse.as_ref(),
        &s.texture,
        &verts,
        &start,
        &start,
        beta,
        None,
    );
    // A second pass from the first's result, as Algorithm 3's next iteration would.
    let p = out.params.clone().expect("params");
    out = tracker.track_frame(&frame, None, &s.texture, &verts, &p, &p, beta, None);
    (out, tracker.tracked_vertices().to_vec())
}

#[test]
fn a_perturbed_start_converges_to_the_rendered_pose() {
    let s = setup();
    let img = gray(&s.truth, &s.face);
    let start = perturbed(&s.truth);
    let truth = rigid(&s.truth);
    let r0 = rotation_error_deg(&start.pose.rotation, &truth.rotation);
    // The pose with the expression held (as the pose stage of the solve does).
    let (out, _) = track(&s, &img, 0.0, 0.0, 0);
    let p = out.params.expect("params");
    let dr = rotation_error_deg(&p.pose.rotation, &truth.rotation);
    let dt = p.pose.translation - truth.translation;
    eprintln!(
        "start {r0:.2} deg; end {dr:.3} deg, translation error {:?} mm",
        dt.as_slice()
    );
    // Measured: 2.88 -> 0.17 deg, (0.18, 0.04, -0.07) mm (occlusion test on, shading term on,
    // silhouette pixels left out; with them in, the minimum sat 0.5 deg off the truth).
    assert!(dr < 0.5, "rotation error {dr:.3} deg (start {r0:.2})");
    assert!(dt.x.abs() < 1.0 && dt.y.abs() < 1.0, "translation error {dt:?}");
    assert!(dt.z.abs() < 1.5, "depth error {}", dt.z);
    // With the expression free and no prior (beta = 0) the pose is not identified: a few
    // expression coefficients mimic a small turn of the smooth skin (measured: 2.80 deg at a
    // photometric energy below the truth's). The pipeline's prior and landmark anchor hold it;
    // here it must at least not move away from the truth.
    let (out, _) = track(&s, &img, 0.0, 0.0, 6);
    let p = out.params.expect("params");
    let dr_free = rotation_error_deg(&p.pose.rotation, &truth.rotation);
    eprintln!("expression free: end {dr_free:.3} deg");
    assert!(dr_free < r0, "rotation error {dr_free:.3} deg (start {r0:.2})");
}

#[test]
fn an_occluder_over_half_the_face_is_flagged_and_leaves_the_pose() {
    let s = setup();
    let mut img = gray(&s.truth, &s.face);
    let truth = rigid(&s.truth);
    // The face's projected box from the true landmarks; a textured patch over its right half.
    let r = scene::render(&s.face, &s.truth, None, &ranges()).expect("render");
    let bb = r.landmarks.bbox();
    let x_mid = bb.x + 0.5 * bb.width;
    let (x0, x1) = (x_mid as u32, (bb.x + bb.width + 10.0) as u32);
    let (y0, y1) = (
        (bb.y - 20.0).max(0.0) as u32,
        ((bb.y + bb.height + 10.0) as u32).min(H),
    );
    for y in y0..y1 {
        for x in x0..x1.min(W) {
            // A checker of 7 px squares in mid greys: not the face's texture.
            let v = if ((x / 7) + (y / 7)) % 2 == 0 { 70 } else { 150 };
            img.put_pixel(x, y, image::Luma([v]));
        }
    }
    let (out, tracked) = track(&s, &img, 0.0, 0.0, 6);
    let p = out.params.clone().expect("params");
    let dr = rotation_error_deg(&p.pose.rotation, &truth.rotation);
    let dt = p.pose.translation - truth.translation;
    eprintln!("occluded: {dr:.3} deg, translation error {:?} mm", dt.as_slice());
    // The vertices under the patch (at the true pose) against the flagged ones.
    let cam = camera(&s.truth);
    let (mut tp, mut fp, mut fneg) = (0, 0, 0);
    for (i, &v) in tracked.iter().enumerate() {
        if !out.visible[i] {
            continue;
        }
        let m = r.mesh_camera[v];
        let q = cam
            .project(&Vector3::new(m[0] as f64, m[1] as f64, m[2] as f64))
            .expect("in front");
        let under = q.x >= x0 as f64 + 1.0
            && q.x < x1 as f64 - 1.0
            && q.y >= y0 as f64 + 1.0
            && q.y < y1 as f64 - 1.0;
        match (under, out.occluded[i]) {
            (true, true) => tp += 1,
            (false, true) => fp += 1,
            (true, false) => fneg += 1,
            _ => {}
        }
    }
    let precision = tp as f64 / (tp + fp).max(1) as f64;
    let recall = tp as f64 / (tp + fneg).max(1) as f64;
    eprintln!("occlusion precision {precision:.3} recall {recall:.3} ({tp} tp, {fp} fp, {fneg} fn)");
    // From a start 2.9 deg and 3.2 mm (in the image plane) off, with half the face left.
    // Measured 2.28 deg, (2.99, -0.56, -1.98) mm; it was 1.14 deg, (1.5, -0.2, -1.1) mm while
    // the silhouette pixels were in the solve: they bias the unoccluded pose by 0.5 deg, but
    // with half the face hidden the remaining outline was what held the turn.
    assert!(dr < 2.5, "rotation error {dr:.3} deg");
    assert!(dt.x.abs() < 3.5 && dt.y.abs() < 3.5, "translation error {dt:?}");
    assert!(tp > 100, "{tp} occluded vertices found");
    assert!(
        precision > 0.9 && recall > 0.9,
        "precision {precision:.3} recall {recall:.3}"
    );
}
