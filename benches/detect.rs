//! Landmark detection speed: median time per face and faces per second for trained cascades.
//!
//! `FACECAP_MODELS` lists model files (comma-separated; default `models/gsdm-sc-lfpw.bin`) and
//! `FACECAP_DATASET` the faces to run on (default `/work/shared/data/lfpw/trainset`, first 32).
//! Run: `cargo bench --bench detect` (one core: `RAYON_NUM_THREADS=1`; detection itself is
//! single-threaded per face).

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion, Throughput};
use facecap::io::{Dataset, DatasetOptions};
use facecap::runtime::detector::LandmarkDetector;
use std::hint::black_box;

fn detect(c: &mut Criterion) {
    let models = std::env::var("FACECAP_MODELS").unwrap_or_else(|_| "models/gsdm-sc-lfpw.bin".into());
    let dataset =
        std::env::var("FACECAP_DATASET").unwrap_or_else(|_| "/work/shared/data/lfpw/trainset".into());
    let ds = match Dataset::open(&dataset, &DatasetOptions::new()) {
        Ok(d) => d,
        Err(e) => panic!("benchmark dataset: {e} (set FACECAP_DATASET)"),
    };
    let faces: Vec<_> = ds
        .samples
        .iter()
        .take(32)
        .filter_map(|s| {
            facecap::io::load_gray(&s.image_path)
                .ok()
                .map(|img| (img, s.bbox))
        })
        .collect();
    let mut group = c.benchmark_group("detect");
    group.throughput(Throughput::Elements(1));
    for path in models.split(',').filter(|p| !p.is_empty()) {
        let det = match LandmarkDetector::load(path) {
            Ok(d) => d,
            Err(e) => panic!("benchmark model: {e} (train one with facetrain or set FACECAP_MODELS)"),
        };
        let name = format!("{} ({})", det.model().kind, path);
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

criterion_group!(benches, detect);
criterion_main!(benches);
