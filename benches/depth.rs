//! Speed of the depth reconstruction at the thesis's size (Sec. 5.4): one 600x800 depth map,
//! 64 inverse-depth levels, 100 primal-dual iterations. Groups: the cost-volume accumulation
//! of one measurement frame, the photometric refinement of its pose, the solve as generic DTAM (the whole volume) and with face-prior
//! ranges (a band of +-6 levels around a known surface), on the CPU; and, built with
//! `--features gpu` and an adapter present, the same solve through the WGSL kernels.
//!   cargo bench --bench depth                 # CPU
//!   cargo bench --bench depth --features gpu  # CPU and GPU in one run (scripts/gpu-bench.sh)

use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use facecap::depth::align::{AlignParams, AlignReference};
use facecap::depth::cost_volume::{CostVolume, Costs, InverseDepthRange, RelativePose};
use facecap::depth::prior::full_ranges;
use facecap::depth::search::{with_costs, PixelRange};
use facecap::depth::{DepthParams, DepthSolver, Plane};
use facecap::face3d::{Camera, Pose};
use nalgebra::{Rotation3, Vector3};

const W: usize = 600;
const H: usize = 800;
const LEVELS: usize = 64;

fn texture(x: usize, y: usize) -> f32 {
    let h = (x as u64).wrapping_mul(73_856_093) ^ (y as u64).wrapping_mul(19_349_663);
    0.3 + 0.4 * ((h >> 7) % 1000) as f32 / 1000.0
}

/// A known surface (normalised inverse depth) and costs with a V-shaped minimum at it.
fn synthetic_costs() -> (Costs, Plane) {
    let truth = Plane::from_fn(W, H, |x, y| {
        0.4 + 0.2 * ((x as f32 / 90.0).sin() * (y as f32 / 120.0).cos())
    });
    let mut data = Vec::with_capacity(W * H * LEVELS);
    for (i, &t) in truth.data.iter().enumerate() {
        let jitter = 0.03 * (texture(i % W, i / W) - 0.5);
        for l in 0..LEVELS {
            let x = l as f32 / (LEVELS - 1) as f32;
            data.push(0.3 * (x - t - jitter).abs().min(0.2));
        }
    }
    (
        Costs::quantize(W, H, LEVELS, &data, vec![1.0; W * H]).unwrap(),
        truth,
    )
}

fn prior_ranges(costs: &Costs, truth: &Plane) -> Vec<PixelRange> {
    let band = 6.0 / (LEVELS - 1) as f32;
    truth
        .data
        .iter()
        .enumerate()
        .map(|(i, &t)| {
            let r = PixelRange {
                lo: t - band,
                hi: t + band,
                prior: t,
                cost_prior: 0.0,
                cost_min: 0.0,
                cost_max: 0.0,
            };
            with_costs(r, costs.pixel(i))
        })
        .collect()
}

fn bench(c: &mut Criterion) {
    let camera = Camera::pinhole(1000.0, W as u32, H as u32);
    let range = InverseDepthRange::new(500.0, 800.0, LEVELS).unwrap();
    let reference = Plane::from_fn(W, H, texture);
    let target = Plane::from_fn(W, H, |x, y| texture(x + 3, y));
    let src = Pose::new(Rotation3::identity(), Vector3::new(0.0, 0.0, 650.0));
    let dst = Pose::new(
        Rotation3::from_axis_angle(&Vector3::y_axis(), 0.08),
        Vector3::new(10.0, 0.0, 655.0),
    );
    let rel = RelativePose::between(&src, &dst);
    let mut g = c.benchmark_group("depth_600x800_64_levels");
    g.sample_size(10);
    g.throughput(Throughput::Elements((W * H) as u64));
    g.bench_function("cost_volume_one_frame_cpu", |b| {
        let mut v = CostVolume::new(reference.clone(), camera, range);
        b.iter(|| v.accumulate(&target, &camera, &rel).unwrap())
    });
    // The pose refinement of one measurement frame: a face-sized ellipse (300x400 pixels) of
    // known depth in a smooth texture, the target shifted by a few pixels.
    let smooth = |x: usize, y: usize| {
        let (x, y) = (x as f32, y as f32);
        0.5 + 0.2 * (x / 9.0).sin() * (y / 13.0).cos() + 0.1 * ((x + y) / 29.0).sin()
    };
    let face = Plane::from_fn(W, H, |x, y| {
        let (u, v) = ((x as f32 - 300.0) / 150.0, (y as f32 - 400.0) / 200.0);
        if u * u + v * v < 1.0 {
            650.0 - 30.0 * (1.0 - u * u - v * v)
        } else {
            0.0
        }
    });
    let smooth_ref = Plane::from_fn(W, H, smooth);
    let smooth_target = Plane::from_fn(W, H, |x, y| smooth(x + 4, y + 1));
    let aligner = AlignReference::new(&smooth_ref, &face, &camera, &AlignParams::default());
    let still = RelativePose::between(&src, &src);
    g.bench_function("pose_refinement_one_frame_cpu", |b| {
        b.iter(|| aligner.refine(&smooth_target, &camera, &still))
    });
    let (costs, truth) = synthetic_costs();
    let spec = DepthParams::default().check().unwrap();
    let solver = DepthSolver::new(&spec);
    let gw = Plane::new(W, H, 1.0);
    let full = full_ranges(&costs);
    let prior = prior_ranges(&costs, &truth);
    g.bench_function("solve_100_iterations_dtam_cpu", |b| {
        b.iter(|| solver.solve(&costs, &gw, &full).unwrap())
    });
    g.bench_function("solve_100_iterations_prior_cpu", |b| {
        b.iter(|| solver.solve(&costs, &gw, &prior).unwrap())
    });
    #[cfg(feature = "gpu")]
    match facecap::depth::gpu::GpuDepth::new() {
        Ok(Some(gpu)) => {
            eprintln!("GPU adapter: {}", gpu.adapter());
            g.bench_function("cost_volume_one_frame_gpu", |b| {
                let mut v = CostVolume::new(reference.clone(), camera, range);
                b.iter(|| gpu.accumulate(&mut v, &[(&target, camera, rel)]).unwrap())
            });
            g.bench_function("solve_100_iterations_dtam_gpu", |b| {
                b.iter(|| gpu.solve(&solver, &costs, &gw, &full).unwrap())
            });
            g.bench_function("solve_100_iterations_prior_gpu", |b| {
                b.iter(|| gpu.solve(&solver, &costs, &gw, &prior).unwrap())
            });
        }
        Ok(None) => eprintln!("no wgpu adapter: GPU benchmarks skipped"),
        Err(e) => eprintln!("GPU set-up failed: {e}"),
    }
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
