//! Writing and reading a model file of the default 68-point GSDM's size (4 stages x 4 descent
//! domains of 4353 x 136 f16 regressors, about 9.5 MB).
//!
//! Run: `cargo bench --bench modelfile` (throughput in bytes per second).

use criterion::{black_box, criterion_group, criterion_main, BenchmarkId, Criterion, Throughput};
use facecap::model::file::{ModelFile, ModelFileWriter};
use std::path::Path;

fn bench_modelfile(c: &mut Criterion) {
    let (rows, cols) = (4353usize, 136usize);
    let weights: Vec<f32> = (0..rows * cols)
        .map(|i| ((i % 977) as f32 - 488.0) * 1e-3)
        .collect();
    let mut w = ModelFileWriter::new("gsdm", serde_json::json!({"stages": 4, "domains": 4}));
    for s in 0..4 {
        for d in 0..4 {
            w.add_f16(&format!("stage{s}/domain{d}/W"), &[rows, cols], &weights)
                .unwrap();
        }
    }
    let bytes = w.to_bytes().unwrap();
    let mut group = c.benchmark_group("model_file");
    group.throughput(Throughput::Bytes(bytes.len() as u64));
    group.sample_size(10);
    group.bench_function(BenchmarkId::new("encode", bytes.len()), |b| {
        b.iter(|| w.to_bytes().unwrap())
    });
    group.bench_function(BenchmarkId::new("decode_and_read_all", bytes.len()), |b| {
        b.iter(|| {
            let m = ModelFile::from_bytes(black_box(bytes.clone()), Path::new("bench.fcm")).unwrap();
            for name in m.names() {
                black_box(m.array_f32(name).unwrap());
            }
        })
    });
    group.finish();
}

criterion_group!(benches, bench_modelfile);
criterion_main!(benches);
