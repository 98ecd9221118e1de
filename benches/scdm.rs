//! SCDM speed: median time per face for the whole coordinate descent (features at every step,
//! the four maps per stage, the person blendshapes after each identity step).
//!
//! `FACECAP_SCDM` names the model (default `models/scdm-synth.bin`, from
//! `facetrain scdm --config configs/scdm-synth.toml`) and `FACECAP_DATASET` the faces (default
//! `data/synth-300w`, the first 32 of its test split). Run:
//! `RAYON_NUM_THREADS=1 cargo bench --bench scdm`.

use criterion::{criterion_group, criterion_main, Criterion, Throughput};
#[path = "support/mod.rs"]
mod support;

use facecap::io::SplitFilter;
use facecap::runtime::scdm::ScdmDetector;
use std::hint::black_box;

fn scdm(c: &mut Criterion) {
    let model = std::env::var("FACECAP_SCDM").unwrap_or_else(|_| "models/scdm-synth.bin".into());
    let faces = support::faces("FACECAP_DATASET", "data/synth-300w", SplitFilter::Test, 32);
    let det = match ScdmDetector::load(&model) {
        Ok(d) => d,
        Err(e) => panic!("benchmark model: {e} (train one with facetrain scdm or set FACECAP_SCDM)"),
    };
    let mut group = c.benchmark_group("scdm");
    group.throughput(Throughput::Elements(1));
    let mut i = 0usize;
    group.bench_function(format!("face ({model})"), |b| {
        b.iter(|| {
            let (img, bbox) = &faces[i % faces.len()];
            i += 1;
            black_box(det.detect(img, bbox).map(|f| f.shape.len()).unwrap_or(0))
        })
    });
    group.finish();
}

criterion_group!(benches, scdm);
criterion_main!(benches);
