//! Render throughput at 256 x 256 with all ground truth (landmarks, visibility, depth, mesh,
//! parameters), on the morphable model. `cargo bench -p facecap-synth --bench render`.
//!
//! Groups: `render/single` (one shot, the renderer's own row parallelism), `render/batch`
//! (32 shots in parallel, as `facesynth dataset` runs), `render/batch_png` (plus PNG encoding).
//! The target is 5,000 images in 60 s (83 images/s) on the 2-core build machine.

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion, Throughput};
use facecap_synth::dataset::png_bytes;
use facecap_synth::scene::morphable_face::MorphableFace;
use facecap_synth::scene::{self, SceneRanges};
use rayon::prelude::*;
use std::hint::black_box;
use std::path::Path;

const BATCH: usize = 32;

fn bench(c: &mut Criterion) {
    let face = MorphableFace::new(50, 25, 7).expect("morphable model");
    let mut group = c.benchmark_group("render");
    group.sample_size(10);
    for size in [128u32, 256] {
        let ranges = SceneRanges {
            width: size,
            height: size,
            ..SceneRanges::default()
        };
        let params: Vec<_> = (0..BATCH as u64)
            .map(|s| scene::sample(s, &face, &ranges))
            .collect();
        group.throughput(Throughput::Elements(1));
        group.bench_with_input(BenchmarkId::new("single", size), &size, |b, _| {
            let mut k = 0;
            b.iter(|| {
                k = (k + 1) % BATCH;
                black_box(scene::render(&face, &params[k], None, &ranges).expect("render"))
            })
        });
        group.throughput(Throughput::Elements(BATCH as u64));
        group.bench_with_input(BenchmarkId::new("batch", size), &size, |b, _| {
            let seeds: Vec<u64> = (0..BATCH as u64).collect();
            b.iter(|| {
                let n: usize = seeds
                    .par_chunks(8)
                    .map(|c| {
                        scene::shoot_batch(c, &face, &ranges)
                            .into_iter()
                            .map(|r| r.expect("render").visible.len())
                            .sum::<usize>()
                    })
                    .sum();
                black_box(n)
            })
        });
        group.bench_with_input(BenchmarkId::new("batch_png", size), &size, |b, _| {
            b.iter(|| {
                let bytes: usize = (0..BATCH as u64)
                    .into_par_iter()
                    .map(|s| {
                        let r = scene::shoot(s, &face, &ranges).expect("render");
                        png_bytes(&r.image, Path::new("bench.png")).expect("png").len()
                    })
                    .sum();
                black_box(bytes)
            })
        });
    }
    group.finish();
}

/// A plain wall-clock count next to criterion's numbers: images per second for a parallel
/// batch of 256 x 256 shots, sampling and rendering with every ground-truth output.
fn images_per_second(_: &mut Criterion) {
    let face = MorphableFace::new(50, 25, 7).expect("morphable model");
    let ranges = SceneRanges::default();
    let n = 512;
    let t = std::time::Instant::now();
    let seeds: Vec<u64> = (1000..1000 + n as u64).collect();
    let visible: usize = seeds
        .par_chunks(8)
        .map(|chunk| {
            scene::shoot_batch(chunk, &face, &ranges)
                .into_iter()
                .map(|r| r.expect("render").visible.iter().filter(|v| **v).count())
                .sum::<usize>()
        })
        .sum();
    let secs = t.elapsed().as_secs_f64();
    println!(
        "render 256x256: {n} images in {secs:.2} s = {:.1} images/s on {} threads ({} visible landmarks)",
        n as f64 / secs,
        rayon::current_num_threads(),
        visible
    );
}

criterion_group!(benches, bench, images_per_second);
criterion_main!(benches);
