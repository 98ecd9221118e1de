//! The numerical core of the depth reconstruction (thesis Sec. 5.3): the cost volume of two
//! rendered views of a textured plane (Eq. 5.10) and the primal-dual solver on a noisy known
//! surface (Eq. 5.12, 5.17-5.21).

use facecap::depth::cost_volume::{CostVolume, Costs, InverseDepthRange, RelativePose};
use facecap::depth::prior::full_ranges;
use facecap::depth::{DepthParams, DepthSolver, Plane};
use facecap::face3d::{Camera, Pose};
use nalgebra::Vector3;
use rand::SeedableRng;
use rand_distr::{Distribution, Normal};

/// Random value noise on a 1.5 mm grid, bilinearly interpolated, plus a coarser octave: a
/// texture without the repeats of a sum of sinusoids (which make the matching ambiguous).
fn texture(x: f32, y: f32) -> f32 {
    fn hash(i: i64, j: i64) -> f32 {
        let mut h = (i.wrapping_mul(73_856_093) ^ j.wrapping_mul(19_349_663)) as u64;
        h ^= h >> 13;
        h = h.wrapping_mul(0x5bd1_e995);
        h ^= h >> 15;
        (h % 10_000) as f32 / 10_000.0
    }
    fn value(x: f32, y: f32, cell: f32, salt: i64) -> f32 {
        let (gx, gy) = (x / cell, y / cell);
        let (i, j) = (gx.floor() as i64, gy.floor() as i64);
        let (fx, fy) = (gx - i as f32, gy - j as f32);
        let h = |a: i64, b: i64| hash(a + salt, b - salt);
        let top = h(i, j) + fx * (h(i + 1, j) - h(i, j));
        let bottom = h(i, j + 1) + fx * (h(i + 1, j + 1) - h(i, j + 1));
        top + fy * (bottom - top)
    }
    0.15 + 0.5 * value(x, y, 1.5, 0) + 0.3 * value(x, y, 6.0, 977)
}

/// The image of the model-space plane `z = 0` seen with `pose` (model to camera).
fn render_plane(camera: &Camera, pose: &Pose, w: usize, h: usize) -> Plane {
    let rt = pose.rotation.inverse();
    let tm = rt * pose.translation;
    Plane::from_fn(w, h, |x, y| {
        let ray = Vector3::new(
            (x as f32 - camera.cx) / camera.fx,
            (y as f32 - camera.cy) / camera.fy,
            1.0,
        );
        let rm = rt * ray;
        let s = tm.z / rm.z;
        let v = rm * s - tm;
        texture(v.x, v.y)
    })
}

#[test]
fn cost_volume_of_a_textured_plane_has_its_minimum_at_the_true_inverse_depth() {
    // f = 600 px and ~5 degrees of turn about the plane's centre: about one pixel of
    // disparity per level, as on the benchmark videos (f ~ 1000 px, turns of several degrees).
    let (w, h) = (200, 160);
    let camera = Camera::pinhole(600.0, w as u32, h as u32);
    let z0 = 500.0;
    let source = Pose::new(nalgebra::Rotation3::identity(), Vector3::new(0.0, 0.0, z0));
    let reference = render_plane(&camera, &source, w, h);
    // 500 mm is level 31 of 64 between these bounds: 1/500 = 1/700 + 31/63 (1/d_near - 1/700).
    let near = 1.0 / (1.0 / 700.0 + (63.0 / 31.0) * (1.0 / 500.0 - 1.0 / 700.0));
    let range = InverseDepthRange::new(near, 700.0, 64).unwrap();
    assert!((range.depth(range.level_x(31)) - z0).abs() < 1e-2);
    let mut volume = CostVolume::new(reference, camera, range);
    // Four measurement frames: turns left, right, up and down with some translation.
    for (axis, angle, tx) in [
        (Vector3::y_axis(), 6.0f32, 12.0f32),
        (Vector3::y_axis(), -5.0, -10.0),
        (Vector3::x_axis(), 5.0, 4.0),
        (Vector3::x_axis(), -6.0, -6.0),
    ] {
        let target = Pose::new(
            nalgebra::Rotation3::from_axis_angle(&axis, angle.to_radians()),
            Vector3::new(tx, 4.0, z0 + 10.0),
        );
        let img = render_plane(&camera, &target, w, h);
        volume
            .accumulate(&img, &camera, &RelativePose::between(&source, &target))
            .unwrap();
    }
    let costs = volume.mean_costs().unwrap();
    let argmin = costs.argmin();
    let mut exact = 0;
    let mut near_level = 0;
    let mut n = 0;
    for y in 10..h - 10 {
        for x in 10..w - 10 {
            let i = y * w + x;
            if costs.seen[i] < 4.0 {
                continue;
            }
            n += 1;
            let l = (argmin.data[i] * 63.0).round() as i32;
            exact += (l == 31) as usize;
            near_level += ((l - 31).abs() <= 1) as usize;
        }
    }
    assert!(n > 5000, "{n} pixels seen by all four frames");
    // Measured: 95.9 % within a level, 94.6 % exact (chance: 3 / 64 and 1 / 64).
    assert!(
        near_level as f32 > 0.93 * n as f32,
        "{near_level} of {n} within a level"
    );
    assert!(exact as f32 > 0.85 * n as f32, "{exact} of {n} at the true level");
    // Summed over pixels, the cost curve's minimum is exactly the true level.
    let total: Vec<f32> = (0..64)
        .map(|l| (0..w * h).map(|i| costs.pixel(i).get(l)).sum())
        .collect();
    let best = (0..64).min_by(|&a, &b| total[a].total_cmp(&total[b])).unwrap();
    assert_eq!(best, 31);
}

#[test]
fn accumulating_a_frame_of_another_size_is_an_error() {
    let camera = Camera::pinhole(100.0, 20, 10);
    let range = InverseDepthRange::new(400.0, 600.0, 8).unwrap();
    let mut v = CostVolume::new(Plane::new(20, 10, 0.5), camera, range);
    let err = v
        .accumulate(
            &Plane::new(21, 10, 0.5),
            &camera,
            &RelativePose::between(&Pose::identity(), &Pose::identity()),
        )
        .unwrap_err();
    assert!(err.to_string().contains("21x10"), "{err}");
}

/// A known surface in normalised inverse depth: smooth, with a step along x = w/2.
fn surface(w: usize, h: usize) -> Plane {
    Plane::from_fn(w, h, |x, y| {
        let (u, v) = (x as f32 / w as f32, y as f32 / h as f32);
        let step = if x < w / 2 { 0.0 } else { 0.15 };
        0.35 + 0.12 * (3.0 * u).sin() * (2.0 * v).cos() + step
    })
}

/// Costs whose per-pixel minimum is the surface plus Gaussian noise, with a V-shaped profile.
fn noisy_costs(truth: &Plane, levels: usize, noise: f32, seed: u64) -> (Costs, f32) {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let normal = Normal::new(0.0f32, noise).unwrap();
    let mut data = Vec::with_capacity(truth.len() * levels);
    let mut err2 = 0.0;
    for &t in &truth.data {
        let m = (t + normal.sample(&mut rng)).clamp(0.0, 1.0);
        err2 += (m - t) * (m - t);
        for l in 0..levels {
            let x = l as f32 / (levels - 1) as f32;
            data.push(0.3 * (x - m).abs().min(0.2));
        }
    }
    let costs = Costs::quantize(truth.width, truth.height, levels, &data, vec![2.0; truth.len()]).unwrap();
    (costs, (err2 / truth.len() as f32).sqrt())
}

fn rmse(a: &Plane, b: &Plane) -> f32 {
    (a.data
        .iter()
        .zip(&b.data)
        .map(|(x, y)| (x - y).powi(2))
        .sum::<f32>()
        / a.len() as f32)
        .sqrt()
}

#[test]
fn primal_dual_lowers_the_energy_and_recovers_a_noisy_known_surface() {
    let (w, h) = (80, 60);
    let truth = surface(w, h);
    let (costs, noise_rmse) = noisy_costs(&truth, 64, 0.06, 5);
    let g = Plane::new(w, h, 1.0);
    let ranges = full_ranges(&costs);
    // Energy: with theta fixed (Eq. 5.12 is then one function), the primal-dual iterate is
    // not monotone step by step, but the energy falls by far overall and block by block.
    let mut fixed = DepthParams::default().dtam();
    fixed.theta_start = 0.2;
    fixed.theta_end = 0.2;
    fixed.theta_decay = 1.0;
    let mut solver = DepthSolver::new(&fixed.check().unwrap());
    solver.record_energy = true;
    let e = solver.solve(&costs, &g, &ranges).unwrap().energies;
    assert_eq!(e.len(), 100);
    assert!(e[99] < 0.3 * e[0], "energy {} -> {}", e[0], e[99]);
    let block = |k: usize| e[k * 10..(k + 1) * 10].iter().sum::<f64>();
    for k in 1..10 {
        assert!(
            block(k) < block(k - 1),
            "energy of iterations {}..{} rose",
            10 * k,
            10 * k + 10
        );
    }
    // Convergence with the defaults (annealed theta): well under the noise.
    let spec = DepthParams::default().dtam().check().unwrap();
    let out = DepthSolver::new(&spec).solve(&costs, &g, &ranges).unwrap();
    let argmin = costs.argmin();
    let r = rmse(&out.d, &truth);
    assert!(rmse(&argmin, &truth) > 0.9 * noise_rmse);
    assert!(r < 0.4 * noise_rmse, "solved {r} vs noise {noise_rmse}");
    assert!(r < 0.025, "solved RMSE {r} (normalised inverse depth)");
}

#[test]
fn accumulation_equals_the_per_level_sample_of_its_definition_bit_for_bit() {
    // The accumulation forms `R ray` per pixel and the inverse depths per frame; every cost must
    // still be |F_r - F_t| of `sample_target` at that level, to the bit, including the levels
    // that leave the image (no count).
    use facecap::depth::cost_volume::{ray, sample_target};
    let (w, h) = (48, 36);
    let camera = Camera::pinhole(80.0, w as u32, h as u32);
    let source = Pose::new(nalgebra::Rotation3::identity(), Vector3::new(0.0, 0.0, 500.0));
    let target = Pose::new(
        nalgebra::Rotation3::from_axis_angle(&Vector3::y_axis(), 0.15),
        Vector3::new(30.0, -8.0, 520.0),
    );
    let reference = render_plane(&camera, &source, w, h);
    let img = render_plane(&camera, &target, w, h);
    let range = InverseDepthRange::new(300.0, 900.0, 16).unwrap();
    let rel = RelativePose::between(&source, &target);
    let mut v = CostVolume::new(reference.clone(), camera, range);
    v.accumulate(&img, &camera, &rel).unwrap();
    let (mut inside, mut outside) = (0, 0);
    for y in 0..h {
        for x in 0..w {
            for l in 0..16 {
                let k = (y * w + x) * 16 + l;
                let rho = range.inverse_depth(range.level_x(l));
                match sample_target(&img, &camera, &rel, ray(&camera, x, y), rho) {
                    Some(f_t) => {
                        let want = (reference.data[y * w + x] - f_t).abs();
                        assert_eq!(v.sum[k].to_bits(), want.to_bits(), "pixel ({x}, {y}) level {l}");
                        assert_eq!(v.count[k], 1.0);
                        inside += 1;
                    }
                    None => {
                        assert_eq!((v.sum[k], v.count[k]), (0.0, 0.0), "pixel ({x}, {y}) level {l}");
                        outside += 1;
                    }
                }
            }
        }
    }
    assert!(inside > 0 && outside > 0, "{inside} sampled, {outside} outside");
}
