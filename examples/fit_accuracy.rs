//! Accuracy of landmark fitting on synthetic landmarks from the bilinear model with large pose
//! and expression (256x256 images, f = 600 px). Prints the Markdown table of docs/fitting.md.
//!
//! `cargo run --release --example fit_accuracy [synth|procedural]`

#[path = "../tests/fit_support/mod.rs"]
mod fit_support;

use facecap::face3d::FaceModel;
use facecap::fit::rigid::rotation_angle_between;
use facecap::fit::{fit_single_image, FitParams, FitResult, LandmarkFitter, PinholeCamera};
use facecap::Shape;
use fit_support::{camera, f32s, random_pose, synthetic_face};
use nalgebra::Vector3;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};
use std::time::Instant;

struct Sample {
    u: Vec<f64>,
    rotation: nalgebra::Matrix3<f64>,
    clean: Shape,
    noisy: Shape,
}

/// A random convex mix of training rows: inside the model's box by construction.
fn random_mix(rng: &mut ChaCha8Rng, rows: usize, row: impl Fn(usize) -> Vec<f32>) -> Vec<f64> {
    let picks: Vec<usize> = (0..3).map(|_| rng.gen_range(0..rows)).collect();
    let mut w: Vec<f64> = (0..3).map(|_| rng.gen_range(0.05..1.0)).collect();
    let sum: f64 = w.iter().sum();
    w.iter_mut().for_each(|x| *x /= sum);
    let r: Vec<Vec<f32>> = picks.iter().map(|&i| row(i)).collect();
    (0..r[0].len())
        .map(|k| (0..3).map(|j| w[j] * r[j][k] as f64).sum())
        .collect()
}

fn sample(model: &FaceModel, rng: &mut ChaCha8Rng, u: Option<&[f64]>, sigma: f64, outliers: f64) -> Sample {
    let c = &model.core;
    let u = u.map_or_else(
        || random_mix(rng, c.n_identities(), |i| c.identity_row(i)),
        <[f64]>::to_vec,
    );
    let e = random_mix(rng, c.n_expressions(), |j| c.expression_row(j));
    let pose = random_pose(rng, 60.0);
    let clean = model.landmarks_2d(&f32s(&u), &f32s(&e), &pose, &camera());
    let noise = Normal::new(0.0, sigma.max(1e-12)).expect("valid sigma");
    let mut noisy = clean.clone();
    for i in 0..noisy.len() {
        let p = noisy.point(i);
        let mut q = [
            p[0] + (noise.sample(rng) as f32),
            p[1] + (noise.sample(rng) as f32),
        ];
        if rng.gen_bool(outliers) {
            let (a, r) = (
                rng.gen_range(0.0..std::f64::consts::TAU),
                rng.gen_range(10.0..30.0),
            );
            q = [q[0] + (r * a.cos()) as f32, q[1] + (r * a.sin()) as f32];
        }
        noisy.set_point(i, q);
    }
    Sample {
        u,
        rotation: pose.rotation.matrix().map(|v| v as f64),
        clean,
        noisy,
    }
}

/// Mean distance between the fitted landmarks and the noise-free ones.
fn clean_error(fitter: &LandmarkFitter, fit: &FitResult, clean: &Shape) -> f64 {
    let core = fitter.core();
    let mut sum = 0.0;
    for (j, &v) in fit.landmark_vertices.iter().enumerate() {
        let l = core.local(v).expect("fitted vertices are candidates");
        let px = fit
            .camera
            .project(&fit.pose.apply(&core.point(l, &fit.identity, &fit.expression)))
            .expect("in front");
        let t = clean.point(j);
        sum += (px.x - t[0] as f64).hypot(px.y - t[1] as f64);
    }
    sum / clean.len() as f64
}

struct Row {
    name: String,
    rot_mean: f64,
    rot_median: f64,
    rot_p90: f64,
    reproj: f64,
    ms: f64,
    iterations: f64,
}

fn stats(mut v: Vec<f64>) -> (f64, f64, f64) {
    v.sort_by(f64::total_cmp);
    let mean = v.iter().sum::<f64>() / v.len() as f64;
    (mean, v[v.len() / 2], v[(v.len() * 9) / 10])
}

fn run(name: &str, fitter: &LandmarkFitter, samples: &[Sample], known_identity: bool) -> Row {
    let cam = PinholeCamera::from(&camera());
    let (mut rot, mut rep, mut its) = (Vec::new(), Vec::new(), 0usize);
    let start = Instant::now();
    for s in samples {
        let fit = fitter
            .fit_frame(&s.noisy, &cam, known_identity.then_some(s.u.as_slice()), None)
            .expect("fit");
        rot.push(rotation_angle_between(&fit.pose.rotation, &s.rotation).to_degrees());
        rep.push(clean_error(fitter, &fit, &s.clean));
        its += fit.iterations;
    }
    let ms = start.elapsed().as_secs_f64() * 1e3 / samples.len() as f64;
    let (rot_mean, rot_median, rot_p90) = stats(rot);
    let reproj = rep.iter().sum::<f64>() / rep.len() as f64;
    let iterations = its as f64 / samples.len() as f64;
    Row {
        iterations,
        name: name.to_string(),
        rot_mean,
        rot_median,
        rot_p90,
        reproj,
        ms,
    }
}

/// Mean vertex distance (mm) of two neutral meshes after the best scale and translation, which
/// the bilinear model's gauge (u s, e / s) and the depth ambiguity leave free.
fn mesh_error(model: &FaceModel, u: &[f64], truth: &[f64]) -> f64 {
    let e = model.core.neutral_expression();
    let a: Vec<Vector3<f64>> = model
        .core
        .mesh(&f32s(u), &e)
        .iter()
        .map(|p| Vector3::new(p[0] as f64, p[1] as f64, p[2] as f64))
        .collect();
    let b: Vec<Vector3<f64>> = model
        .core
        .mesh(&f32s(truth), &e)
        .iter()
        .map(|p| Vector3::new(p[0] as f64, p[1] as f64, p[2] as f64))
        .collect();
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

fn main() {
    let which = std::env::args().nth(1).unwrap_or_else(|| "synth".into());
    let model = if which == "procedural" {
        println!(
            "model: tests/fit_support procedural face (60 identities x 30 expressions -> 50 x 25 knobs)\n"
        );
        synthetic_face(60, 30, 50, 25, 2026)
    } else {
        println!("model: facecap_synth::morphable::face_model(50, 25, seed 1)\n");
        facecap_synth::morphable::face_model(50, 25, 1).expect("synth face model")
    };
    let n = 150;
    let mut rng = ChaCha8Rng::seed_from_u64(17);
    let huber = LandmarkFitter::new(model.clone(), &FitParams::new()).expect("fitter");
    let plain =
        LandmarkFitter::new(model.clone(), &FitParams::new().huber_delta(f64::INFINITY)).expect("fitter");
    let snap = LandmarkFitter::new(model.clone(), &FitParams::new().contour_snap(true)).expect("fitter");

    let mut rows = Vec::new();
    for sigma in [0.5, 1.0] {
        let samples: Vec<Sample> = (0..n)
            .map(|_| sample(&model, &mut rng, None, sigma, 0.0))
            .collect();
        rows.push(run(
            &format!("sigma {sigma} px, identity known, Huber"),
            &huber,
            &samples,
            true,
        ));
        rows.push(run(
            &format!("sigma {sigma} px, mean identity, Huber"),
            &huber,
            &samples,
            false,
        ));
        rows.push(run(
            &format!("sigma {sigma} px, identity known, Huber, contour snap"),
            &snap,
            &samples,
            true,
        ));
    }
    let samples: Vec<Sample> = (0..n).map(|_| sample(&model, &mut rng, None, 1.0, 0.1)).collect();
    rows.push(run(
        "sigma 1 px + 10 % outliers (10-30 px), Huber",
        &huber,
        &samples,
        true,
    ));
    rows.push(run(
        "sigma 1 px + 10 % outliers (10-30 px), least squares",
        &plain,
        &samples,
        true,
    ));
    rows.push(run(
        "sigma 1 px + 10 % outliers (10-30 px), Huber, contour snap",
        &snap,
        &samples,
        true,
    ));

    println!("| condition ({n} frames, yaw +-60, pitch +-25, roll +-20 deg) | rotation error mean / median / p90 (deg) | landmark error vs clean (px) | LM steps | ms / frame (incl. C x2 u) |");
    println!("|---|---|---|---|---|");
    for r in &rows {
        println!(
            "| {} | {:.3} / {:.3} / {:.3} | {:.3} | {:.1} | {:.2} |",
            r.name, r.rot_mean, r.rot_median, r.rot_p90, r.reproj, r.iterations, r.ms
        );
    }

    // identity from one frame versus from a sequence, for several synthetic people
    let c = &model.core;
    let cam = PinholeCamera::from(&camera());
    let mean_u: Vec<f64> = c.mean_identity().iter().map(|&v| v as f64).collect();
    println!();
    println!("| person (30 frames, sigma 1 px) | mean identity | single image (pose fixed): mean / best of 30 | single frame, joint solver: mean / best of 30 | sequence (Algorithm 1, frames kept) | sequence fit ms |");
    println!("|---|---|---|---|---|---|");
    let mut wins = 0;
    let people = 6;
    let mut sums = [0.0; 6];
    for p in 0..people {
        let person = random_mix(&mut rng, c.n_identities(), |i| c.identity_row(i));
        let frames: Vec<Sample> = (0..30)
            .map(|_| sample(&model, &mut rng, Some(&person), 1.0, 0.0))
            .collect();
        // two single-frame estimates: the single-image path (identity with that frame's pose and
        // expression fixed, Eq. 4.13 as printed) and the joint solver run on the one frame
        let (mut single, mut single_joint) = (Vec::new(), Vec::new());
        for s in &frames {
            let fit = fit_single_image(&huber, &s.noisy, &cam).expect("single-image fit");
            single.push(mesh_error(&model, &fit.identity, &person));
            let first = huber.fit_frame(&s.noisy, &cam, None, None).expect("fit");
            let u = huber
                .solve_identity(&[(&first, &s.noisy)], &first.identity)
                .expect("identity");
            single_joint.push(mesh_error(&model, &u, &person));
        }
        let shapes: Vec<Shape> = frames.iter().map(|s| s.noisy.clone()).collect();
        let start = Instant::now();
        let seq = huber.fit_sequence(&shapes, &cam).expect("sequence");
        let ms = start.elapsed().as_secs_f64() * 1e3;
        let joint = mesh_error(&model, &seq.identity, &person);
        let mean_face = mesh_error(&model, &mean_u, &person);
        let best = |v: &[f64]| v.iter().cloned().fold(f64::INFINITY, f64::min);
        let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len() as f64;
        let row = [
            mean_face,
            mean(&single),
            best(&single),
            mean(&single_joint),
            best(&single_joint),
            joint,
        ];
        wins += usize::from(joint < row[2].min(row[4]));
        for (acc, v) in sums.iter_mut().zip(row) {
            *acc += v / people as f64;
        }
        println!(
            "| {p} | {:.3} | {:.3} / {:.3} | {:.3} / {:.3} | {:.3} ({}) | {ms:.0} |",
            row[0],
            row[1],
            row[2],
            row[3],
            row[4],
            row[5],
            seq.identity_frames.len()
        );
    }
    println!(
        "| mean | {:.3} | {:.3} / {:.3} | {:.3} / {:.3} | {:.3} | |",
        sums[0], sums[1], sums[2], sums[3], sums[4], sums[5]
    );
    println!("\nsequence closer than the best single-frame estimate of either kind for {wins} of {people} people (neutral-mesh vertex error, mm, after scale + translation)");
    // the tail of the residuals: how often the contour settles on the wrong part of the hull
    let tail: Vec<Sample> = (0..400)
        .map(|_| sample(&model, &mut rng, None, 1.0, 0.0))
        .collect();
    println!();
    println!("| contour association (400 frames, sigma 1 px, identity known) | RMS residual median / p99 / max (px) | frames above 4 px |");
    println!("|---|---|---|");
    for (name, fitter) in [
        ("hull sampling (Fig. 4.1)", &huber),
        ("hull sampling + contour snap", &snap),
    ] {
        let mut rms: Vec<f64> = tail
            .iter()
            .map(|s| {
                fitter
                    .fit_frame(&s.noisy, &cam, Some(&s.u), None)
                    .expect("fit")
                    .rms_residual()
            })
            .collect();
        rms.sort_by(f64::total_cmp);
        let above = rms.iter().filter(|&&r| r > 4.0).count();
        println!(
            "| {name} | {:.2} / {:.2} / {:.2} | {above} |",
            rms[rms.len() / 2],
            rms[rms.len() * 99 / 100],
            rms[rms.len() - 1]
        );
    }
}
