//! Face detection and video decode speed: SeetaFace (rustface) on one rendered frontal face in a
//! 640x360 and a 1280x720 frame (default settings, and with two extra roll searches), the
//! per-call detector set-up alone, and y4m decode of one 640x360 4:2:0 frame to RGB and gray.
//! Run: `cargo bench --bench face_detect` (rustface searches one image on one thread).

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion, Throughput};
use facecap::io::video::{Y4mChroma, Y4mReader, Y4mWriter};
use facecap::runtime::face_detect::{FaceDetector, FaceDetectorParams};
use facecap_synth::scene::morphable_face::MorphableFace;
use facecap_synth::scene::{shoot, SceneRanges};
use std::hint::black_box;
use std::path::Path;

fn frame(width: u32, height: u32) -> image::RgbImage {
    let face = MorphableFace::new(12, 8, 7).expect("face model");
    let ranges = SceneRanges {
        width,
        height,
        yaw_deg: [-10.0, 10.0],
        pitch_deg: [-5.0, 5.0],
        roll_deg: [-5.0, 5.0],
        occluder_probability: 0.0,
        ..SceneRanges::default()
    };
    shoot(11, &face, &ranges).expect("render").image
}

fn detection(c: &mut Criterion) {
    let upright = FaceDetector::new(&FaceDetectorParams::default()).expect("detector");
    let rolled =
        FaceDetector::new(&FaceDetectorParams::new().extra_rolls_deg(vec![-30.0, 30.0])).expect("detector");
    let mut group = c.benchmark_group("face_detect");
    group.throughput(Throughput::Elements(1));
    group.sample_size(20);
    for (w, h) in [(640u32, 360u32), (1280, 720)] {
        let gray = image::DynamicImage::ImageRgb8(frame(w, h)).to_luma8();
        let found = upright.detect(&gray).len();
        eprintln!("{w}x{h}: {found} detection(s)");
        group.bench_function(BenchmarkId::new("upright", format!("{w}x{h}")), |b| {
            b.iter(|| black_box(upright.detect(&gray).len()))
        });
        if w == 640 {
            group.bench_function(
                BenchmarkId::new("upright+rolls(-30,30)", format!("{w}x{h}")),
                |b| b.iter(|| black_box(rolled.detect(&gray).len())),
            );
        }
    }
    // The fixed cost inside every detect call: a detector made from the shared model, run on an
    // image smaller than the smallest face would be skipped, so search a 40x40 one.
    let tiny = image::GrayImage::from_pixel(40, 40, image::Luma([128]));
    group.bench_function("set-up + 40x40 search", |b| {
        b.iter(|| black_box(upright.detect(&tiny).len()))
    });
    group.finish();
}

fn decode(c: &mut Criterion) {
    let (w, h) = (640u32, 360u32);
    let rgb = frame(w, h);
    let dir = tempfile::tempdir().expect("temp dir");
    let path = dir.path().join("clip.y4m");
    let mut out = Y4mWriter::create(&path, w, h, (30, 1), Y4mChroma::C420).expect("writer");
    for _ in 0..16 {
        out.write_frame(&rgb).expect("frame");
    }
    out.finish().expect("finish");
    let bytes = std::fs::read(&path).expect("read back");
    let label = Path::new("clip.y4m");
    let mut group = c.benchmark_group("y4m_decode");
    group.throughput(Throughput::Elements(1));
    let mut reader = Y4mReader::new(std::io::Cursor::new(bytes.clone()), label).expect("header");
    group.bench_function(BenchmarkId::new("frame", format!("{w}x{h} 420")), |b| {
        b.iter(|| {
            let f = match reader.next_frame() {
                Some(f) => f,
                None => {
                    reader = Y4mReader::new(std::io::Cursor::new(bytes.clone()), label).expect("header");
                    reader.next_frame().expect("a frame")
                }
            };
            black_box(f.expect("decodes").gray.len())
        })
    });
    group.finish();
}

criterion_group!(benches, detection, decode);
criterion_main!(benches);
