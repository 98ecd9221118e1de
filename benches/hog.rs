//! Per-face shape-indexed HOG extraction at the default parameters, 68 landmarks, on a
//! 640x480 image with a 200 px face, against a naive implementation of the same descriptor
//! (clamped sampling everywhere, `atan2`, weights recomputed per cell and bin).
//!
//! Run: `cargo bench --bench hog` (throughput is reported in faces per second).

use criterion::{black_box, criterion_group, BenchmarkId, Criterion, Throughput};
use facecap::features::{HogParams, HogSpec, PatchHog, PreparedImage, ShapeIndexedHog};
use facecap::{Shape, Similarity2};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::f32::consts::PI;

/// A 68-point face in iBUG order, unit width, from simple curves (enough for timing).
fn face68() -> Shape {
    let mut p = Vec::with_capacity(68);
    for i in 0..17 {
        let t = PI * (i as f32 / 16.0);
        p.push([-0.5 * t.cos(), 0.1 + 0.55 * t.sin()]);
    }
    for side in [-1.0f32, 1.0] {
        for i in 0..5 {
            let u = 0.1 + 0.3 * i as f32 / 4.0;
            p.push([side * (0.5 - u), -0.25 - 0.05 * (PI * i as f32 / 4.0).sin()]);
        }
    }
    for i in 0..4 {
        p.push([0.0, -0.15 + 0.08 * i as f32]);
    }
    for i in 0..5 {
        p.push([-0.1 + 0.05 * i as f32, 0.2]);
    }
    for cx in [-0.2f32, 0.2] {
        for i in 0..6 {
            let t = 2.0 * PI * i as f32 / 6.0;
            p.push([cx - 0.08 * t.cos(), -0.1 + 0.03 * t.sin()]);
        }
    }
    for i in 0..12 {
        let t = 2.0 * PI * i as f32 / 12.0;
        p.push([-0.2 * t.cos(), 0.38 + 0.08 * t.sin()]);
    }
    for i in 0..8 {
        let t = 2.0 * PI * i as f32 / 8.0;
        p.push([-0.15 * t.cos(), 0.38 + 0.03 * t.sin()]);
    }
    Shape::from_points(&p)
}

fn scene() -> (PreparedImage, Shape) {
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    let (w, h) = (640usize, 480usize);
    let data = (0..w * h)
        .map(|i| {
            let (x, y) = ((i % w) as f32, (i / w) as f32);
            0.5 + 0.2 * (0.07 * x).sin() * (0.05 * y).cos()
                + 0.1 * (0.31 * (x + y)).sin()
                + rng.gen_range(-0.05..0.05)
        })
        .collect();
    let img = PreparedImage::from_gray(w, h, data).unwrap();
    let shape = face68().transformed(&Similarity2::from_parts(200.0, 0.15, 320.0, 220.0));
    (img, shape)
}

/// The same descriptor computed the obvious way (see tests/features_reference.rs for the f64
/// version the fast path is checked against).
fn naive_extract(spec: &HogSpec, hog: &ShapeIndexedHog, img: &PreparedImage, shape: &Shape, out: &mut [f32]) {
    let p = spec.params();
    let (n, cells, size) = (p.n_bins, spec.cells_per_side, p.patch_size);
    let side = size + 2;
    let t = hog.to_canonical(shape);
    let inv = t.inverse();
    let mut o = 0;
    for pt in shape.points() {
        for &scale in &p.scales {
            let level = img.level_for_step(scale / t.scale());
            let plane = img.level(level);
            let k = (1u32 << level) as f32;
            let c = t.apply(pt);
            let mut patch = vec![0.0f32; side * side];
            for r in 0..side {
                for col in 0..side {
                    let q = [
                        c[0] + scale * (col as f32 - 0.5 * (side - 1) as f32),
                        c[1] + scale * (r as f32 - 0.5 * (side - 1) as f32),
                    ];
                    let x = inv.apply(q);
                    patch[r * side + col] = plane.sample((x[0] + 0.5) / k - 0.5, (x[1] + 0.5) / k - 0.5);
                }
            }
            let mut hist = vec![0.0f32; cells * cells * n];
            for v in 0..size {
                for u in 0..size {
                    let gx = patch[(v + 1) * side + u + 2] - patch[(v + 1) * side + u];
                    let gy = patch[(v + 2) * side + u + 1] - patch[v * side + u + 1];
                    let mag = gx.hypot(gy);
                    let theta = gy.atan2(gx).rem_euclid(PI);
                    for cy in 0..cells {
                        for cx in 0..cells {
                            let fu = (u as f32 + 0.5) / p.cell_size as f32 - 0.5;
                            let fv = (v as f32 + 0.5) / p.cell_size as f32 - 0.5;
                            let ws = (1.0 - (fu - cx as f32).abs()).max(0.0)
                                * (1.0 - (fv - cy as f32).abs()).max(0.0);
                            for bin in 0..n {
                                let d = (theta * n as f32 / PI - 0.5 - bin as f32).rem_euclid(n as f32);
                                let d = d.min(n as f32 - d);
                                hist[(cy * cells + cx) * n + bin] += ws * (1.0 - d).max(0.0) * mag;
                            }
                        }
                    }
                }
            }
            let b = p.block_size;
            for by in 0..spec.blocks_per_side {
                for bx in 0..spec.blocks_per_side {
                    let mut block = Vec::new();
                    for dy in 0..b {
                        for dx in 0..b {
                            let c = ((by + dy) * cells + bx + dx) * n;
                            block.extend_from_slice(&hist[c..c + n]);
                        }
                    }
                    let norm = (block.iter().map(|x| x * x).sum::<f32>() + 1e-6).sqrt();
                    block.iter_mut().for_each(|x| *x = (*x / norm).min(p.clip));
                    let norm = (block.iter().map(|x| x * x).sum::<f32>() + 1e-6).sqrt();
                    for x in block {
                        out[o] = x / norm;
                        o += 1;
                    }
                }
            }
        }
    }
}

fn bench_hog(c: &mut Criterion) {
    let (img, shape) = scene();
    let mut group = c.benchmark_group("shape_indexed_hog");
    group.throughput(Throughput::Elements(1));
    for (label, params) in [
        ("default", HogParams::new()),
        ("one_scale", HogParams::new().scales(vec![1.0])),
    ] {
        let spec = params.check().unwrap();
        let hog = ShapeIndexedHog::new(spec.clone(), &face68()).unwrap();
        let mut out = vec![0.0f32; hog.dim()];
        let id = format!("{label}_68pt_dim{}", hog.dim());
        group.bench_function(BenchmarkId::new("fast", &id), |b| {
            b.iter(|| hog.extract(black_box(&img), black_box(&shape), &mut out).unwrap())
        });
        group.bench_function(BenchmarkId::new("naive", &id), |b| {
            b.iter(|| naive_extract(&spec, &hog, black_box(&img), black_box(&shape), &mut out))
        });
    }
    group.finish();

    // Where the time goes: sampling the 136 patches vs the HOG kernel on them.
    let spec = HogParams::new().check().unwrap();
    let hog = ShapeIndexedHog::new(spec.clone(), &face68()).unwrap();
    let kernel = PatchHog::new(&spec);
    let t = hog.to_canonical(&shape);
    let mut patch = vec![0.0f32; kernel.sampled_len()];
    let mut work = vec![0.0f32; kernel.work_len()];
    let mut out = vec![0.0f32; kernel.out_len()];
    let mut group = c.benchmark_group("hog_parts");
    group.throughput(Throughput::Elements(1));
    group.bench_function(BenchmarkId::new("sample_patches", "68x2"), |b| {
        b.iter(|| {
            for p in shape.points() {
                for &s in &spec.params().scales {
                    hog.sample_patch(&img, &t, p, s, &mut patch);
                }
            }
            black_box(&patch);
        })
    });
    hog.sample_patch(&img, &t, shape.point(30), 1.0, &mut patch);
    group.bench_function(BenchmarkId::new("describe_patches", "68x2"), |b| {
        b.iter(|| {
            for _ in 0..136 {
                kernel.describe(black_box(&patch), &mut work, &mut out);
            }
        })
    });
    group.finish();

    let mut group = c.benchmark_group("prepare_image");
    let data: Vec<f32> = img.level(0).data().to_vec();
    group.throughput(Throughput::Elements(1));
    group.bench_function(BenchmarkId::new("pyramid", "640x480"), |b| {
        b.iter(|| PreparedImage::from_gray(640, 480, black_box(data.clone())).unwrap())
    });
    group.finish();
}

criterion_group!(benches, bench_hog);

/// `HOG_PROBE_ITERS=N` runs only N default extractions (no statistics) so that
/// `perf stat -e cycles,instructions` can count per-face costs on a busy machine.
fn main() {
    if let Some(n) = std::env::var("HOG_PROBE_ITERS")
        .ok()
        .and_then(|v| v.parse::<usize>().ok())
    {
        let (img, shape) = scene();
        let hog = ShapeIndexedHog::new(HogParams::new().check().unwrap(), &face68()).unwrap();
        let mut out = vec![0.0f32; hog.dim()];
        for _ in 0..n {
            hog.extract(black_box(&img), black_box(&shape), &mut out).unwrap();
        }
        println!("{} extractions, checksum {}", n, out.iter().sum::<f32>());
        return;
    }
    benches();
    Criterion::default().configure_from_args().final_summary();
}
