//! Pose plus expression fitting speed for 68 landmarks (one frame, one core).
//!
//! `cargo bench --bench fit`; report the median of `fit_frame/pose+expression/68`.
//! `FIT_CPU_LOOPS=N cargo bench --bench fit` instead prints the CPU time per default fit over
//! `N` fits (steadier than criterion's wall time when other jobs share the cores).

#[path = "../tests/fit_support/mod.rs"]
mod fit_support;

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion, Throughput};
use facecap::fit::{dlt_pose, refine_pose, FitParams, LandmarkFitter, LmSettings, PinholeCamera};
use facecap::Shape;
use fit_support::{camera, f32s, mixed_rows, random_pose, synthetic_face};
use nalgebra::{Vector2, Vector3};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};
use std::hint::black_box;

fn bench_fit(c: &mut Criterion) {
    let model = synthetic_face(60, 30, 50, 25, 2026);
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let core = model.core.clone();
    let core = &core;
    let u = mixed_rows(&[core.identity_row(1), core.identity_row(7), core.identity_row(30)]);
    let noise = Normal::new(0.0f32, 1.0).expect("sigma");
    let frames: Vec<Shape> = (0..16)
        .map(|k| {
            let e = mixed_rows(&[
                core.expression_row(k % 30),
                core.expression_row((k + 5) % 30),
                core.expression_row((k + 11) % 30),
            ]);
            let mut s = model.landmarks_2d(&f32s(&u), &f32s(&e), &random_pose(&mut rng, 60.0), &camera());
            for v in s.as_flat_mut() {
                *v += noise.sample(&mut rng);
            }
            s
        })
        .collect();
    let cam = PinholeCamera::from(&camera());
    let model_ref = model.clone();
    let fitter = LandmarkFitter::new(model, &FitParams::new()).expect("fitter");
    let n = fitter.n_landmarks();

    if let Some(loops) = std::env::var("FIT_CPU_LOOPS")
        .ok()
        .and_then(|v| v.parse::<usize>().ok())
    {
        // CPU time instead of wall time: on a shared machine preemption inflates criterion's
        // wall-clock samples, the process's own user + system time is what the fit costs
        let person = fitter.core().person(&u);
        let cpu_ms = || -> f64 {
            let stat = std::fs::read_to_string("/proc/self/stat").unwrap_or_default();
            let f: Vec<&str> = stat.rsplit(')').next().unwrap_or("").split_whitespace().collect();
            let ticks: f64 = f
                .get(11..13)
                .map_or(0.0, |t| t.iter().filter_map(|v| v.parse::<f64>().ok()).sum());
            ticks * 10.0
        };
        let t0 = cpu_ms();
        let mut steps = 0;
        for k in 0..loops {
            let r = fitter.fit_frame_person(&frames[k % frames.len()], &cam, &u, &person, None);
            steps += r.map_or(0, |r| r.iterations);
        }
        let t = cpu_ms() - t0;
        println!(
            "cpu pose+expression/68: {:.4} ms per frame over {loops} fits, {:.1} LM steps",
            t / loops as f64,
            steps as f64 / loops as f64
        );
        std::process::exit(0);
    }

    let mut group = c.benchmark_group("fit_frame");
    group.throughput(Throughput::Elements(1));
    // tracking a known person: C x2 u is computed once, outside the per-frame work
    let person = fitter.core().person(&u);
    let mut k = 0;
    group.bench_with_input(BenchmarkId::new("pose+expression", n), &frames, |b, frames| {
        b.iter(|| {
            k = (k + 1) % frames.len();
            black_box(
                fitter
                    .fit_frame_person(&frames[k], &cam, &u, &person, None)
                    .expect("fit"),
            )
        })
    });
    group.bench_with_input(
        BenchmarkId::new("pose+expression+person", n),
        &frames,
        |b, frames| {
            b.iter(|| {
                k = (k + 1) % frames.len();
                black_box(fitter.fit_frame(&frames[k], &cam, Some(&u), None).expect("fit"))
            })
        },
    );
    // the same with looser stopping: one alternation, tolerance 1e-4 (about half the LM steps)
    let fast = LandmarkFitter::new(
        model_ref.clone(),
        &FitParams::new().n_alternations(1).tolerance(1e-4),
    )
    .expect("fitter");
    group.bench_with_input(
        BenchmarkId::new("pose+expression-fast", n),
        &frames,
        |b, frames| {
            b.iter(|| {
                k = (k + 1) % frames.len();
                black_box(
                    fast.fit_frame_person(&frames[k], &cam, &u, &person, None)
                        .expect("fit"),
                )
            })
        },
    );
    // video tracking: a smooth head turn, each frame warm-started from the previous fit
    let track: Vec<Shape> = (0..24)
        .map(|k| {
            let t = k as f32 / 23.0;
            let e = mixed_rows(&[
                core.expression_row(3),
                core.expression_row(9),
                core.expression_row(17),
            ]);
            let pose = facecap::face3d::Pose::from_euler(
                -40.0 + 80.0 * t,
                10.0 * t,
                -5.0,
                Vector3::new(0.0, 0.0, 800.0),
            );
            let mut s = model_ref.landmarks_2d(&f32s(&u), &f32s(&e), &pose, &camera());
            for v in s.as_flat_mut() {
                *v += noise.sample(&mut rng);
            }
            s
        })
        .collect();
    let mut previous = fitter
        .fit_frame_person(&track[0], &cam, &u, &person, None)
        .expect("fit");
    let mut k = 0;
    group.bench_with_input(BenchmarkId::new("tracking-warm-start", n), &track, |b, track| {
        b.iter(|| {
            k = k % (track.len() - 1) + 1;
            if k == 1 {
                previous = fitter
                    .fit_frame_person(&track[0], &cam, &u, &person, None)
                    .expect("fit");
            }
            previous = fitter
                .fit_frame_person(&track[k], &cam, &u, &person, Some(&previous))
                .expect("fit");
            black_box(previous.iterations)
        })
    });
    // baseline in the same run: the rigid part alone (DLT + Huber LM on fixed 3D points)
    let fit0 = fitter.fit_frame(&frames[0], &cam, Some(&u), None).expect("fit");
    let pts: Vec<Vector3<f64>> = fit0
        .landmark_vertices
        .iter()
        .map(|&v| {
            fitter
                .core()
                .point(fitter.core().local(v).expect("candidate"), &u, &fit0.expression)
        })
        .collect();
    let targets: Vec<Vector2<f64>> = frames[0]
        .points()
        .map(|p| Vector2::new(p[0] as f64, p[1] as f64))
        .collect();
    let settings = LmSettings {
        max_iterations: 30,
        tolerance: 1e-6,
        lambda0: 1e-3,
    };
    group.bench_with_input(BenchmarkId::new("pose-only", n), &targets, |b, targets| {
        b.iter(|| {
            let init = dlt_pose(&pts, targets, &cam).expect("dlt");
            black_box(refine_pose(&pts, targets, &cam, init, 3.0, &settings).expect("pose"))
        })
    });
    group.finish();

    // the identity over the 16 frames (Eq. 4.13 / 4.18) from mean-identity fits: the joint solve
    // with every frame's pose and expression against the fixed-pose step, in the same run
    let fits: Vec<_> = frames
        .iter()
        .map(|s| fitter.fit_frame(s, &cam, None, None).expect("fit"))
        .collect();
    let pairs: Vec<_> = fits.iter().zip(&frames).collect();
    let mean_u = fitter.core().mean_identity.clone();
    let mut group = c.benchmark_group("fit_identity");
    group.sample_size(20);
    group.bench_function(BenchmarkId::new("joint", pairs.len()), |b| {
        b.iter(|| black_box(fitter.solve_identity_jointly(&pairs, &mean_u).expect("identity")))
    });
    group.bench_function(BenchmarkId::new("fixed-pose", pairs.len()), |b| {
        b.iter(|| {
            black_box(
                fitter
                    .solve_identity_fixed_pose(&pairs, &mean_u)
                    .expect("identity"),
            )
        })
    });
    group.finish();
}

criterion_group!(benches, bench_fit);
criterion_main!(benches);
