//! Face profiling throughput (`facesynth profile`'s per-photo work, files excluded):
//! `cargo bench -p facecap-synth --bench profile`.
//!
//! Groups, per photo (a rendered 256 x 256 synthetic face stands in for a real photo):
//! `profile/fit` (crop and the 3D fit with the identity), `profile/texture` (lifting, mirror
//! and push-pull fill, background inpainting), `profile/view` (one re-rendered view),
//! `profile/photo_3_views` (all of it with three views, as configs/profile-lfpw.toml runs).
//! One photo at a time (the rasteriser's row bands still use the thread pool); `facesynth
//! profile` runs photos in parallel.

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion, Throughput};
use facecap_synth::profile::config::ProfileConfig;
use facecap_synth::profile::Profiler;
use facecap_synth::scene::morphable_face::MorphableFace;
use facecap_synth::scene::{self, SceneRanges};
use std::hint::black_box;
use std::path::Path;

fn bench(c: &mut Criterion) {
    let path = Path::new("bench.toml");
    let cfg = ProfileConfig::parse("", path).expect("defaults parse");
    let profiler = Profiler::new(cfg.check(path).expect("defaults check")).expect("profiler");
    let face = MorphableFace::new(50, 25, 7).expect("morphable model");
    let ranges = SceneRanges {
        yaw_deg: [-30.0, 30.0],
        occluder_probability: 0.0,
        ..SceneRanges::default()
    };
    let shots: Vec<_> = (0..8u64)
        .map(|s| scene::shoot(s, &face, &ranges).expect("render"))
        .collect();
    let mut group = c.benchmark_group("profile");
    group.sample_size(10);
    group.throughput(Throughput::Elements(1));
    let size = 256;
    group.bench_with_input(BenchmarkId::new("fit", size), &size, |b, _| {
        let mut k = 0;
        b.iter(|| {
            k = (k + 1) % shots.len();
            black_box(
                profiler
                    .fit_photo(&shots[k].image, &shots[k].landmarks)
                    .expect("fit"),
            )
        })
    });
    let fits: Vec<_> = shots
        .iter()
        .map(|r| profiler.fit_photo(&r.image, &r.landmarks).expect("fit"))
        .collect();
    group.bench_with_input(BenchmarkId::new("texture", size), &size, |b, _| {
        let mut k = 0;
        b.iter(|| {
            k = (k + 1) % fits.len();
            black_box(profiler.texture(fits[k].clone()).drawn.len())
        })
    });
    let faces: Vec<_> = fits.iter().map(|f| profiler.texture(f.clone())).collect();
    group.bench_with_input(BenchmarkId::new("view", size), &size, |b, _| {
        let mut k = 0;
        b.iter(|| {
            k = (k + 1) % faces.len();
            let params = profiler.view_params(&faces[k].photo, k, 0);
            black_box(profiler.render_view(&faces[k], &params).landmarks.len())
        })
    });
    group.bench_with_input(BenchmarkId::new("photo_3_views", size), &size, |b, _| {
        let mut k = 0;
        b.iter(|| {
            k = (k + 1) % shots.len();
            let fit = profiler
                .fit_photo(&shots[k].image, &shots[k].landmarks)
                .expect("fit");
            let face = profiler.texture(fit);
            let n: usize = (0..3)
                .map(|v| {
                    let params = profiler.view_params(&face.photo, k, v);
                    profiler.render_view(&face, &params).landmarks.len()
                })
                .sum();
            black_box(n)
        })
    });
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
