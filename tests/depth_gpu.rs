//! Every WGSL kernel of the depth reconstruction against its CPU twin on the same inputs
//! (feature `gpu`). Without an adapter the tests skip, unless `FACECAP_REQUIRE_GPU=1` (set by
//! `.ci/run`, which installs Mesa's lavapipe), when they fail.
#![cfg(feature = "gpu")]

use facecap::depth::cost_volume::{CostVolume, InverseDepthRange, RelativePose};
use facecap::depth::gpu::GpuDepth;
use facecap::depth::prior::full_ranges;
use facecap::depth::search::{search, with_costs, PixelRange, SearchStep, NO_PRIOR};
use facecap::depth::tv::{primal_dual_step, PrimalDual};
use facecap::depth::{DepthParams, DepthSolver, Plane};
use facecap::face3d::{Camera, Pose};
use nalgebra::{Rotation3, Vector3};
use rand::{Rng, SeedableRng};

fn gpu() -> Option<GpuDepth> {
    let required = std::env::var("FACECAP_REQUIRE_GPU").is_ok_and(|v| v == "1");
    match GpuDepth::new() {
        Ok(Some(g)) => {
            eprintln!("adapter: {}", g.adapter());
            Some(g)
        }
        Ok(None) if required => panic!("FACECAP_REQUIRE_GPU=1 but wgpu found no adapter"),
        Ok(None) => {
            eprintln!("no wgpu adapter: skipped (set FACECAP_REQUIRE_GPU=1 to fail instead)");
            None
        }
        Err(e) => panic!("wgpu adapter without a device: {e}"),
    }
}

fn max_abs(a: &[f32], b: &[f32]) -> f32 {
    assert_eq!(a.len(), b.len());
    a.iter().zip(b).map(|(x, y)| (x - y).abs()).fold(0.0, f32::max)
}

fn textured(w: usize, h: usize, seed: u64) -> Plane {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let (a, b): (f32, f32) = (rng.gen_range(0.1..0.3), rng.gen_range(0.1..0.3));
    Plane::from_fn(w, h, |x, y| {
        0.5 + 0.3 * (a * x as f32).sin() * (b * y as f32 + 0.3).cos()
            + 0.1 * ((x * 7 + y * 3) % 5) as f32 / 5.0
    })
}

#[test]
fn cost_volume_kernel_matches_the_cpu() {
    let Some(g) = gpu() else { return };
    let (fw, fh) = (70, 50);
    let camera = Camera::pinhole(90.0, fw as u32, fh as u32);
    let range = InverseDepthRange::new(400.0, 650.0, 32).unwrap();
    let src = Pose::new(Rotation3::identity(), Vector3::new(0.0, 0.0, 500.0));
    let frames: Vec<(Plane, RelativePose)> = (0..3)
        .map(|k| {
            let t = Pose::new(
                Rotation3::from_axis_angle(&Vector3::y_axis(), (2.0 + k as f32).to_radians()),
                Vector3::new(8.0 * k as f32, -3.0, 505.0),
            );
            (textured(fw, fh, k), RelativePose::between(&src, &t))
        })
        .collect();
    // A window of the frame, so the origin offset is exercised.
    let reference = textured(fw, fh, 9);
    let crop = Plane::from_fn(50, 36, |x, y| reference.at(x + 11, y + 7));
    let mut cpu = CostVolume::window(crop.clone(), [11, 7], [fw, fh], camera, range);
    let mut gv = cpu.clone();
    for (img, pose) in &frames {
        cpu.accumulate(img, &camera, pose).unwrap();
    }
    let batch: Vec<(&Plane, Camera, RelativePose)> = frames.iter().map(|(i, p)| (i, camera, *p)).collect();
    g.accumulate(&mut gv, &batch).unwrap();
    assert_eq!(gv.frames, cpu.frames);
    // Counts are exact unless a sample lies within rounding of the image border.
    let count_diff = cpu.count.iter().zip(&gv.count).filter(|(a, b)| a != b).count();
    assert!(count_diff * 1000 <= cpu.count.len(), "{count_diff} counts differ");
    let same: Vec<usize> = (0..cpu.count.len())
        .filter(|&i| cpu.count[i] == gv.count[i])
        .collect();
    let worst = same
        .iter()
        .map(|&i| (cpu.sum[i] - gv.sum[i]).abs())
        .fold(0.0f32, f32::max);
    // Three bilinear samples summed: f32 rounding and FMA contraction, 1e-4 on values <= 3.
    assert!(worst < 1e-4, "sum differs by {worst}");
    assert!(cpu.count.iter().sum::<f32>() > 0.5 * cpu.count.len() as f32 * 3.0 * 0.5);
}

fn random_costs(w: usize, h: usize, levels: usize, seed: u64) -> facecap::depth::cost_volume::Costs {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let mut data = Vec::with_capacity(w * h * levels);
    for _ in 0..w * h {
        let m: f32 = rng.gen_range(0.0..1.0);
        for l in 0..levels {
            let x = l as f32 / (levels - 1) as f32;
            data.push(0.2 * (x - m).abs() + 0.02 * rng.gen_range(0.0f32..1.0));
        }
    }
    facecap::depth::cost_volume::Costs::quantize(w, h, levels, &data, vec![1.0; w * h]).unwrap()
}

#[test]
fn search_kernel_matches_the_cpu_with_and_without_the_prior() {
    let Some(g) = gpu() else { return };
    let (w, h, levels) = (37, 29, 64);
    let costs = random_costs(w, h, levels, 4);
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
    let d: Vec<f32> = (0..w * h).map(|_| rng.gen_range(0.0..1.0)).collect();
    let prior_ranges: Vec<PixelRange> = (0..w * h)
        .map(|i| {
            let lo: f32 = rng.gen_range(0.0..0.6);
            let prior = if i % 3 == 0 { NO_PRIOR } else { lo + 0.05 };
            with_costs(
                PixelRange {
                    lo,
                    hi: lo + 0.3,
                    prior,
                    cost_prior: 0.0,
                    cost_min: 0.0,
                    cost_max: 0.0,
                },
                costs.pixel(i),
            )
        })
        .collect();
    for (ranges, skip) in [(full_ranges(&costs), 0.0), (prior_ranges, 0.004)] {
        for shrink in [false, true] {
            let s = SearchStep {
                theta: 0.05,
                lambda: 1.0,
                skip_eps: skip,
                shrink,
            };
            let mut cpu = vec![0.0; w * h];
            search(&costs, &d, &ranges, &s, &mut cpu);
            let gv = g.search(&costs, &d, &ranges, &s).unwrap();
            // Same level chosen everywhere; the Newton step differs by rounding only.
            let err = max_abs(&cpu, &gv);
            assert!(err < 1e-4, "shrink {shrink}, skip {skip}: {err}");
        }
    }
}

#[test]
fn primal_dual_kernels_match_the_cpu() {
    let Some(g) = gpu() else { return };
    let (w, h) = (45, 33);
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(6);
    let d0 = Plane::from_fn(w, h, |x, y| 0.4 + 0.002 * x as f32 + 0.1 * ((x + y) % 4) as f32);
    let alpha: Vec<f32> = d0.data.iter().map(|v| v + rng.gen_range(-0.05..0.05)).collect();
    let gw: Vec<f32> = (0..w * h).map(|_| rng.gen_range(0.2..1.0)).collect();
    let mut cpu = PrimalDual::new(&d0);
    let mut gp = cpu.clone();
    for _ in 0..20 {
        primal_dual_step(&mut cpu, &gw, &alpha, 0.05, 2.5, 0.016, 0.2);
        g.primal_dual_step(&mut gp, &gw, &alpha, 0.05, 2.5, 0.016, 0.2)
            .unwrap();
    }
    let (ed, eq) = (
        max_abs(&cpu.d, &gp.d),
        max_abs(&cpu.qx, &gp.qx).max(max_abs(&cpu.qy, &gp.qy)),
    );
    // Twenty steps of f32 arithmetic on values below 1: 1e-5.
    assert!(ed < 1e-5 && eq < 1e-5, "d {ed}, q {eq}");
}

#[test]
fn the_resident_gpu_solve_matches_the_cpu_solve() {
    let Some(g) = gpu() else { return };
    let (w, h) = (40, 30);
    let costs = random_costs(w, h, 32, 8);
    let spec = DepthParams::default().dtam().check().unwrap();
    let mut solver = DepthSolver::new(&spec);
    solver.iterations = 30;
    let gw = Plane::new(w, h, 1.0);
    let ranges = full_ranges(&costs);
    let cpu = solver.solve(&costs, &gw, &ranges).unwrap();
    let gv = g.solve(&solver, &costs, &gw, &ranges).unwrap();
    // A level flip at a near tie can move one pixel's alpha by a level and its neighbours'
    // D a little; all but a few pixels agree to 1e-4.
    let close = cpu
        .d
        .data
        .iter()
        .zip(&gv.d.data)
        .filter(|(a, b)| (*a - *b).abs() < 1e-4)
        .count();
    assert!(
        close as f32 >= 0.99 * (w * h) as f32,
        "{close} of {} pixels agree",
        w * h
    );
}
