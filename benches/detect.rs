//! Landmark detection speed: median time per face and faces per second for trained cascades.
//!
//! `FACECAP_MODELS` lists model files (comma-separated; default `models/gsdm-sc-lfpw.bin`) and
//! `FACECAP_DATASET` the faces to run on (default `lfpw/trainset` under `$FACECAP_DATA`, else under
//! `../shared/data` beside the checkout; first 32).
//! Run: `cargo bench --bench detect` (one core: `RAYON_NUM_THREADS=1`; detection itself is
//! single-threaded per face).
//!
//! On a busy machine wall-clock medians mostly measure the other processes; with
//! `FACECAP_CPU_ITERS=N` each model also runs N detections and reports the thread's on-CPU time
//! per face (Linux `schedstat`), which time slicing does not inflate. `FACECAP_UNFOLDED=1` also
//! times each model with its stage bases kept apart from the maps
//! (`LandmarkDetector::unfolded`), and `FACECAP_TEST_MIRROR=1` with test-time mirroring
//! (`LandmarkDetector::with_test_mirror`); the on-CPU rounds of every model and variant are
//! interleaved.

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion, Throughput};
#[path = "support/mod.rs"]
mod support;

use facecap::io::SplitFilter;
use facecap::runtime::detector::LandmarkDetector;
use std::hint::black_box;

fn detect(c: &mut Criterion) {
    let models = std::env::var("FACECAP_MODELS").unwrap_or_else(|_| "models/gsdm-sc-lfpw.bin".into());
    let default_faces = facecap::io::data_dir().join("lfpw/trainset");
    let faces = support::faces(
        "FACECAP_DATASET",
        &default_faces.display().to_string(),
        SplitFilter::All,
        32,
    );
    let iters: usize = std::env::var("FACECAP_CPU_ITERS")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(0);
    let mut loaded = vec![];
    for path in models.split(',').filter(|p| !p.is_empty()) {
        let det = match LandmarkDetector::load(path) {
            Ok(d) => d,
            Err(e) => panic!("benchmark model: {e} (train one with facetrain or set FACECAP_MODELS)"),
        };
        loaded.push((format!("{} ({})", det.model().kind, path), det));
    }
    if std::env::var_os("FACECAP_TEST_MIRROR").is_some() {
        let mirrored: Vec<_> = loaded
            .iter()
            .map(|(name, det)| {
                (
                    format!("{name}, test-time mirroring"),
                    det.clone().with_test_mirror(true),
                )
            })
            .collect();
        loaded.extend(mirrored);
    }
    if iters > 0 {
        // Every model's rounds interleaved, so a comparison between them sees the same machine.
        let mut dets = loaded.clone();
        if std::env::var_os("FACECAP_UNFOLDED").is_some() {
            for (name, det) in &loaded {
                let plain = LandmarkDetector::unfolded(det.model().clone())
                    .expect("the model loaded")
                    .with_test_mirror(det.test_mirror());
                dets.push((format!("{name}, unfolded"), plain));
            }
        }
        cpu_time_per_face(&dets, &faces, iters);
    }
    let mut group = c.benchmark_group("detect");
    group.throughput(Throughput::Elements(1));
    for (name, det) in &loaded {
        let mut i = 0usize;
        group.bench_function(BenchmarkId::new("face", name), |b| {
            b.iter(|| {
                let (img, bbox) = &faces[i % faces.len()];
                i += 1;
                black_box(det.detect(img, bbox).map(|s| s.len()).unwrap_or(0))
            })
        });
    }
    group.finish();
}

/// This thread's on-CPU time in nanoseconds, where the kernel reports it.
fn thread_cpu_ns() -> Option<u64> {
    let s = std::fs::read_to_string("/proc/thread-self/schedstat").ok()?;
    s.split_whitespace().next()?.parse().ok()
}

fn cpu_time_per_face(
    dets: &[(String, LandmarkDetector)],
    faces: &[(image::GrayImage, facecap::BBox)],
    iters: usize,
) {
    let mut rounds = vec![vec![]; dets.len()];
    // Five rounds, the detectors taking turns; the fastest is the one least disturbed by cache
    // sharing.
    for _ in 0..5 {
        for (det, times) in dets.iter().zip(&mut rounds) {
            let Some(start) = thread_cpu_ns() else {
                eprintln!("no /proc/thread-self/schedstat; skipping the on-CPU timing");
                return;
            };
            for k in 0..iters {
                let (img, bbox) = &faces[k % faces.len()];
                black_box(det.1.detect(img, bbox).map(|s| s.len()).unwrap_or(0));
            }
            let end = thread_cpu_ns().unwrap_or(start);
            times.push((end - start) as f64 / iters as f64 / 1e6);
        }
    }
    for ((name, _), times) in dets.iter().zip(&mut rounds) {
        times.sort_by(f64::total_cmp);
        println!(
            "on-CPU ms/face {name}: min {:.3} median {:.3} (5 rounds of {iters})",
            times[0], times[2]
        );
    }
}

criterion_group!(benches, detect);
criterion_main!(benches);
