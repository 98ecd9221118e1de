//! Speed of the dense stage at 640x360 on the CPU (`cargo bench --bench dense`): per frame,
//! the whole stage over the rendered clip (`DenseTracker::run` from the landmark fits, one
//! and two outer iterations), one Algorithm 3 track step (visibility render, occlusion flow,
//! pose and expression Gauss-Newton over at most 5,760 frontal vertices), with the occlusion
//! test and without, and
//! in the same run the landmark stage's 3D fit (warm-started pose + expression from 68
//! landmarks, the per-frame cost of landmark-only tracking after the landmark model).
//!
//! Self-contained: it renders its frames with facecap-synth (the benchmark videos' face model,
//! `model_seed = 7`, 50 x 25 knobs, a slow head turn). Interleaved rounds, medians quoted.
//! `FACECAP_DENSE_FRAMES` (default 24), `FACECAP_DENSE_ROUNDS` (default 5),
//! `FACECAP_DENSE_THREADS` (default: rayon's choice, both cores here).

use facecap::fit::rigid::Rigid;
use facecap::fit::{FitParams, LandmarkFitter, PinholeCamera};
use facecap::runtime::dense::image::{GradientFrame, GrayF32};
use facecap::runtime::dense::texture::{render_depth, render_gbuffer, TextureBuilder};
use facecap::runtime::dense::{DenseInput, DenseParams, DenseTracker, FrameParams};
use facecap_synth::scene::morphable_face::MorphableFace;
use facecap_synth::scene::{self, rotation_from_euler, FaceSource, SceneRanges};
use nalgebra::{Matrix3, Vector3};
use std::time::Instant;

fn env_or(key: &str, default: &str) -> String {
    std::env::var(key).unwrap_or_else(|_| default.to_string())
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v.get(v.len() / 2).copied().unwrap_or(f64::NAN)
}

fn main() -> anyhow::Result<()> {
    let n: usize = env_or("FACECAP_DENSE_FRAMES", "24").parse()?;
    let rounds: usize = env_or("FACECAP_DENSE_ROUNDS", "5").parse()?;
    if let Ok(t) = std::env::var("FACECAP_DENSE_THREADS") {
        rayon::ThreadPoolBuilder::new()
            .num_threads(t.parse()?)
            .build_global()?;
    }
    let face = MorphableFace::new(50, 25, 7)?;
    let ranges = SceneRanges {
        width: 640,
        height: 360,
        occluder_probability: 0.0,
        blur_probability: 0.0,
        jpeg_probability: 0.0,
        yaw_deg: [0.0, 0.0],
        pitch_deg: [0.0, 0.0],
        roll_deg: [0.0, 0.0],
        ..SceneRanges::default()
    };
    let base = scene::sample(11, &face, &ranges);
    let verts = face.mesh(&base.identity, &base.expression);
    let c = verts.iter().fold([0.0f32; 3], |a, v| {
        let k = verts.len() as f32;
        [a[0] + v[0] / k, a[1] + v[1] / k, a[2] + v[2] / k]
    });
    let centre = scene::to_camera(&base.rotation, &base.translation, c);
    let mut shots = Vec::new();
    for i in 0..n {
        let yaw = -20.0 + 40.0 * i as f32 / n.max(2) as f32;
        let mut p = base.clone();
        let m = *rotation_from_euler(yaw, 0.3 * yaw, 0.0).matrix();
        p.rotation = [0, 1, 2].map(|r| [m[(r, 0)], m[(r, 1)], m[(r, 2)]]);
        let rc = scene::to_camera(&p.rotation, &[0.0; 3], c);
        p.translation = [centre[0] - rc[0], centre[1] - rc[1], centre[2] - rc[2]];
        let r = scene::render(&face, &p, None, &ranges)?;
        shots.push((p, image::DynamicImage::ImageRgb8(r.image).to_luma8(), r.landmarks));
    }
    let cam = PinholeCamera {
        fx: base.camera.fx as f64,
        fy: base.camera.fy as f64,
        cx: base.camera.cx as f64,
        cy: base.camera.cy as f64,
        k1: 0.0,
        k2: 0.0,
    };
    let rigid = |p: &scene::SceneParams| Rigid {
        rotation: Matrix3::from_fn(|i, j| p.rotation[i][j] as f64),
        translation: Vector3::new(
            p.translation[0] as f64,
            p.translation[1] as f64,
            p.translation[2] as f64,
        ),
    };
    let e64 = |p: &scene::SceneParams| p.expression.iter().map(|&v| v as f64).collect::<Vec<f64>>();
    let u64s: Vec<f64> = base.identity.iter().map(|&v| v as f64).collect();
    let mut with_occ = DenseParams::default();
    with_occ.occlusion.enabled = true;
    let spec = with_occ.check()?;
    let mut no_occ = DenseParams::default();
    no_occ.occlusion.enabled = false;
    let no_occ = no_occ.check()?;
    let dense = DenseTracker::new(&face.model, &u64s, cam, spec);
    let dense_no_occ = DenseTracker::new(&face.model, &u64s, cam, no_occ);
    let mut b = TextureBuilder::new(&dense.atlas);
    for (p, g, _) in &shots {
        b.add(
            &dense.lift_frame(&GrayF32::from_gray(g), &rigid(p), &e64(p), None),
            false,
        );
    }
    let texture = b.mean(2);
    let verts = dense.vertex_data_for(&texture);
    let fitter = LandmarkFitter::new(face.model.clone(), &FitParams::default())?;
    let person = fitter.core().person(&u64s);
    let inits: Vec<_> = shots
        .iter()
        .map(|(_, _, lm)| fitter.fit_frame_person(lm, &cam, &u64s, &person, None))
        .collect::<Result<_, _>>()?;
    println!(
        "dense bench: {n} frames 640x360, {} tracked vertices, {} texels, {} threads",
        dense.tracked_vertices().len(),
        texture.known(),
        rayon::current_num_threads()
    );
    let (mut t_dense, mut t_no_occ, mut t_fit, mut t_grad) = (Vec::new(), Vec::new(), Vec::new(), Vec::new());
    let (mut t_lift, mut t_raster, mut t_gbuffer, mut t_mesh) =
        (Vec::new(), Vec::new(), Vec::new(), Vec::new());
    let mut t_lift_solve = Vec::new();
    // The whole stage (Algorithms 2 and 3, the shipped defaults) from the landmark fits, at one
    // and two outer iterations: per frame, the number the 30 fps goal is about.
    let stage = |iterations: usize| -> anyhow::Result<DenseTracker> {
        let p = DenseParams {
            dense_iterations: iterations,
            ..DenseParams::default()
        };
        Ok(DenseTracker::new(&face.model, &u64s, cam, p.check()?))
    };
    let (stage_1, stage_2) = (stage(1)?, stage(2)?);
    let grays: Vec<_> = shots.iter().map(|(_, g, _)| g.clone()).collect();
    let inputs: Vec<DenseInput> = inits
        .iter()
        .map(|f| DenseInput {
            start: Some((f.pose, f.expression.clone())),
            good: true,
        })
        .collect();
    let (mut t_stage_1, mut t_stage_2) = (Vec::new(), Vec::new());
    let cam32 = facecap::face3d::Camera::from(&cam);
    for _ in 0..rounds {
        for (i, (p, g, lm)) in shots.iter().enumerate() {
            // Start a little off the truth, as a landmark track would.
            let mut start = FrameParams::new(rigid(p), e64(p));
            start.pose.translation += Vector3::new(1.0, -1.0, 3.0);
            let t = Instant::now();
            let frame = GradientFrame::new(g);
            let coarse = dense.coarse_frame(g);
            t_grad.push(t.elapsed().as_secs_f64() * 1e3);
            let step = |d: &DenseTracker, frame: &GradientFrame, coarse: Option<&GradientFrame>| {
                d.track_frame(frame, coarse, &texture, &verts, &start, &start, 1.0, None)
            };
            let out = step(&dense, &frame, coarse.as_ref());
            t_dense.push(t.elapsed().as_secs_f64() * 1e3);
            std::hint::black_box(out);
            let t = Instant::now();
            let frame = GradientFrame::new(g);
            let coarse = dense_no_occ.coarse_frame(g);
            let out = step(&dense_no_occ, &frame, coarse.as_ref());
            t_no_occ.push(t.elapsed().as_secs_f64() * 1e3);
            std::hint::black_box(out);
            let t = Instant::now();
            let out = fitter.fit_frame_person(lm, &cam, &u64s, &person, Some(&inits[i]))?;
            t_fit.push(t.elapsed().as_secs_f64() * 1e3);
            std::hint::black_box(out);
            // Algorithm 3 line 3 for one frame: the whole mesh's depth render and the lift of
            // every region texel through it (six times per frame at two outer iterations).
            let gray = GrayF32::from_gray(g);
            let t = Instant::now();
            std::hint::black_box(dense.lift_frame(&gray, &rigid(p), &e64(p), None));
            t_lift.push(t.elapsed().as_secs_f64() * 1e3);
            // The same at the texels the solve reads: what the texture steps lift with the
            // occlusion test off (the whole atlas once, at the last step).
            let params = FrameParams::new(rigid(p), e64(p));
            let t = Instant::now();
            std::hint::black_box(dense_no_occ.lift_through(&dense_no_occ.solve_atlas, &gray, &params, None));
            t_lift_solve.push(t.elapsed().as_secs_f64() * 1e3);
            let t = Instant::now();
            let mesh = dense.camera_mesh(&rigid(p), &e64(p));
            t_mesh.push(t.elapsed().as_secs_f64() * 1e3);
            let t = Instant::now();
            std::hint::black_box(render_depth(&face.model, &mesh, &cam32, 640, 360));
            t_raster.push(t.elapsed().as_secs_f64() * 1e3);
            // The same render with triangle ids and barycentrics (what the visibility test
            // used before it read depth alone; the occlusion test still needs them).
            let t = Instant::now();
            std::hint::black_box(render_gbuffer(&face.model, &mesh, &cam32, 640, 360));
            t_gbuffer.push(t.elapsed().as_secs_f64() * 1e3);
        }
        for (tracker, times) in [(&stage_1, &mut t_stage_1), (&stage_2, &mut t_stage_2)] {
            let t = Instant::now();
            std::hint::black_box(tracker.run(&grays, &inputs));
            times.push(t.elapsed().as_secs_f64() * 1e3 / n as f64);
        }
    }
    let row = |name: &str, v: Vec<f64>| {
        let m = median(v);
        println!("{name:<46} median {m:8.2} ms/frame  {:7.1} fps", 1e3 / m);
    };
    row("dense track step (occlusion test on)", t_dense);
    row("dense track step (occlusion test off)", t_no_occ);
    row("  of which frame gradients (blur, Sobel)", t_grad);
    row("landmark-only: warm 3D fit from 68 landmarks", t_fit);
    row("texture lift of one frame (render + visibility)", t_lift);
    row("  of which the camera-space mesh (bilinear model)", t_mesh);
    row("  of which the whole mesh's depth render", t_raster);
    row("the same render as a G-buffer (ids, barycentrics)", t_gbuffer);
    row("texture lift at the solve's texels only", t_lift_solve);
    row("whole dense stage, 1 outer iteration (default)", t_stage_1);
    row("whole dense stage, 2 outer iterations", t_stage_2);
    Ok(())
}
