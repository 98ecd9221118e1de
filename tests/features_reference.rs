//! The fast shape-indexed HOG against a slow, obviously correct f64 reference written straight
//! from the definitions (Dalal & Triggs 2005): every sample, every cell weight and every
//! orientation weight is computed from its own formula, with no tables and no shortcuts.

use facecap::features::{HogParams, HogSpec, PatchHog, PreparedImage, ShapeIndexedHog};
use facecap::{Shape, Similarity2};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::f64::consts::PI;

/// Must match `NORM_EPS` in src/features/hog.rs.
const NORM_EPS: f64 = 1e-3;

/// A textured test image: a few random sinusoids plus pixel noise, values in about [0, 1].
fn texture(rng: &mut ChaCha8Rng, w: usize, h: usize) -> PreparedImage {
    let waves: Vec<[f64; 4]> = (0..6)
        .map(|_| {
            [
                rng.gen_range(-0.3..0.3),
                rng.gen_range(-0.3..0.3),
                rng.gen_range(0.0..6.3),
                rng.gen_range(0.05..0.15),
            ]
        })
        .collect();
    let data = (0..w * h)
        .map(|i| {
            let (x, y) = ((i % w) as f64, (i / w) as f64);
            let s: f64 = waves
                .iter()
                .map(|k| k[3] * (k[0] * x + k[1] * y + k[2]).sin())
                .sum();
            (0.5 + s + rng.gen_range(-0.05..0.05)) as f32
        })
        .collect();
    PreparedImage::from_gray(w, h, data).unwrap()
}

/// A 12-point face-like mean shape (any frame; the extractor rescales it).
fn mean_shape() -> Shape {
    Shape::from_points(&[
        [-1.0, -0.2],
        [-0.8, 0.5],
        [0.0, 1.0],
        [0.8, 0.5],
        [1.0, -0.2],
        [-0.45, -0.3],
        [0.45, -0.3],
        [0.0, 0.1],
        [-0.3, 0.5],
        [0.3, 0.5],
        [0.0, 0.6],
        [0.0, -0.7],
    ])
}

fn bilinear_f64(img: &PreparedImage, level: usize, x: f64, y: f64) -> f64 {
    let p = img.level(level);
    let (w, h) = (p.width() as f64, p.height() as f64);
    let x = x.clamp(0.0, w - 1.0);
    let y = y.clamp(0.0, h - 1.0);
    let (x0, y0) = (x.floor(), y.floor());
    let (x1, y1) = ((x0 + 1.0).min(w - 1.0), (y0 + 1.0).min(h - 1.0));
    let (fx, fy) = (x - x0, y - y0);
    let v = |xx: f64, yy: f64| p.at(xx as usize, yy as usize) as f64;
    (1.0 - fy) * ((1.0 - fx) * v(x0, y0) + fx * v(x1, y0)) + fy * ((1.0 - fx) * v(x0, y1) + fx * v(x1, y1))
}

/// The sampled grid around `point`: canonical position T(p) + scale * offset, mapped back by
/// T^-1, in the coordinates of the pyramid level the extractor documents.
fn reference_patch(
    spec: &HogSpec,
    img: &PreparedImage,
    t: &Similarity2,
    point: [f32; 2],
    scale: f32,
) -> Vec<f64> {
    let side = spec.sampled_side();
    let level = img.level_for_step(scale / t.scale());
    let inv = t.inverse();
    let (a, b) = (inv.a as f64, inv.b as f64);
    let c = t.apply(point);
    let mut out = Vec::with_capacity(side * side);
    for r in 0..side {
        for col in 0..side {
            let qx = c[0] as f64 + scale as f64 * (col as f64 - 0.5 * (side - 1) as f64);
            let qy = c[1] as f64 + scale as f64 * (r as f64 - 0.5 * (side - 1) as f64);
            let x = a * qx - b * qy + inv.tx as f64;
            let y = b * qx + a * qy + inv.ty as f64;
            let k = (1u32 << level) as f64;
            out.push(bilinear_f64(img, level, (x + 0.5) / k - 0.5, (y + 0.5) / k - 0.5));
        }
    }
    out
}

/// HOG of one sampled patch from the definitions.
fn reference_hog(spec: &HogSpec, patch: &[f64]) -> Vec<f64> {
    let p = spec.params();
    let (n, cell, cells, block) = (p.n_bins, p.cell_size as f64, spec.cells_per_side, p.block_size);
    let size = p.patch_size;
    let side = size + 2;
    let mut hist = vec![0.0f64; cells * cells * n];
    for v in 0..size {
        for u in 0..size {
            let at = |r: usize, c: usize| patch[r * side + c];
            let gx = at(v + 1, u + 2) - at(v + 1, u);
            let gy = at(v + 2, u + 1) - at(v, u + 1);
            let mag = gx.hypot(gy);
            let theta = gy.atan2(gx).rem_euclid(PI);
            for cy in 0..cells {
                for cx in 0..cells {
                    let ws = if p.spatial_interpolation {
                        let fu = (u as f64 + 0.5) / cell - 0.5;
                        let fv = (v as f64 + 0.5) / cell - 0.5;
                        (1.0 - (fu - cx as f64).abs()).max(0.0) * (1.0 - (fv - cy as f64).abs()).max(0.0)
                    } else if u / p.cell_size == cx && v / p.cell_size == cy {
                        1.0
                    } else {
                        0.0
                    };
                    for bin in 0..n {
                        // Circular distance, in bins, from the bin centre (bin + 0.5) pi / n.
                        let d = (theta * n as f64 / PI - 0.5 - bin as f64).rem_euclid(n as f64);
                        let d = d.min(n as f64 - d);
                        let wo = (1.0 - d).max(0.0);
                        hist[(cy * cells + cx) * n + bin] += ws * wo * mag;
                    }
                }
            }
        }
    }
    let blocks = spec.blocks_per_side;
    let mut out = Vec::new();
    for by in 0..blocks {
        for bx in 0..blocks {
            let mut v = Vec::new();
            for dy in 0..block {
                for dx in 0..block {
                    let c = (by + dy) * cells + bx + dx;
                    v.extend_from_slice(&hist[c * n..(c + 1) * n]);
                }
            }
            let norm = (v.iter().map(|x| x * x).sum::<f64>() + NORM_EPS * NORM_EPS).sqrt();
            let clipped: Vec<f64> = v.iter().map(|x| (x / norm).min(p.clip as f64)).collect();
            let norm = (clipped.iter().map(|x| x * x).sum::<f64>() + NORM_EPS * NORM_EPS).sqrt();
            out.extend(clipped.iter().map(|x| x / norm));
        }
    }
    out
}

fn params_cases() -> Vec<HogParams> {
    vec![
        HogParams::new(),
        HogParams::new().spatial_interpolation(false),
        HogParams::new()
            .patch_size(12)
            .cell_size(4)
            .block_size(2)
            .n_bins(9)
            .scales(vec![0.7, 1.5, 3.0])
            .clip(0.3),
        HogParams::new()
            .patch_size(8)
            .cell_size(2)
            .block_size(3)
            .n_bins(5)
            .canonical_face_size(50.0),
    ]
}

#[test]
fn patch_kernel_matches_reference_on_the_same_sampled_patch() {
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    for params in params_cases() {
        let spec = params.check().unwrap();
        let kernel = PatchHog::new(&spec);
        for _ in 0..20 {
            let patch: Vec<f32> = (0..kernel.sampled_len())
                .map(|_| rng.gen_range(0.0..1.0))
                .collect();
            let mut hist = vec![0.0; kernel.work_len()];
            let mut got = vec![0.0; kernel.out_len()];
            kernel.describe(&patch, &mut hist, &mut got);
            let patch64: Vec<f64> = patch.iter().map(|&v| v as f64).collect();
            let want = reference_hog(&spec, &patch64);
            assert_eq!(got.len(), want.len());
            for (i, (g, w)) in got.iter().zip(&want).enumerate() {
                assert!((*g as f64 - w).abs() < 1e-5, "{params:?} value {i}: {g} vs {w}");
            }
        }
    }
}

#[test]
fn full_extraction_matches_reference_inside_across_borders_and_on_pyramid_levels() {
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let img = texture(&mut rng, 240, 200);
    for params in params_cases() {
        let spec = params.check().unwrap();
        let hog = ShapeIndexedHog::new(spec.clone(), &mean_shape()).unwrap();
        let mut got = vec![0.0; hog.dim()];
        for case in 0..12 {
            // Face widths from 0.5x to 4x canonical (pyramid levels 0-2), any rotation, and
            // every fourth case pushed partly off the image to exercise the clamped border.
            let size = rng.gen_range(0.5..4.0) * spec.params().canonical_face_size;
            let angle = rng.gen_range(-3.1..3.1);
            let (cx, cy) = if case % 4 == 3 {
                (5.0, 190.0)
            } else {
                (120.0, 100.0)
            };
            let t = Similarity2::from_parts(0.5 * size, angle, cx, cy);
            let shape = mean_shape().transformed(&t);
            let sim = hog.extract(&img, &shape, &mut got).unwrap();
            let mut want = Vec::new();
            for p in shape.points() {
                for &scale in &spec.params().scales {
                    want.extend(reference_hog(
                        &spec,
                        &reference_patch(&spec, &img, &sim, p, scale),
                    ));
                }
            }
            let worst = got
                .iter()
                .zip(&want)
                .map(|(g, w)| (*g as f64 - w).abs())
                .fold(0.0, f64::max);
            // Sampled values agree to ~1e-6 (test below); a weak gradient (0.01 on a blurred
            // pyramid level) turns that into ~1e-4 rad of orientation, hence the wider bound.
            // On identical patches the kernel agrees to 1e-5 (first test).
            assert!(worst < 1e-3, "{params:?} case {case}: worst difference {worst}");
        }
    }
}

#[test]
fn sampled_patch_matches_reference_sampling() {
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let img = texture(&mut rng, 200, 160);
    let spec = HogParams::new().check().unwrap();
    let hog = ShapeIndexedHog::new(spec.clone(), &mean_shape()).unwrap();
    let mut patch = vec![0.0; spec.sampled_side().pow(2)];
    for _ in 0..30 {
        let t = Similarity2::from_parts(
            rng.gen_range(20.0..200.0),
            rng.gen_range(-3.0..3.0),
            rng.gen_range(0.0..200.0),
            rng.gen_range(0.0..160.0),
        );
        let shape = mean_shape().transformed(&t);
        let sim = hog.to_canonical(&shape);
        for (p, &scale) in shape.points().zip([1.0f32, 2.0].iter().cycle()) {
            hog.sample_patch(&img, &sim, p, scale, &mut patch);
            let want = reference_patch(&spec, &img, &sim, p, scale);
            for (g, w) in patch.iter().zip(&want) {
                // f32 sample positions near x = 200 carry ~1e-5 px of rounding.
                assert!((*g as f64 - w).abs() < 1e-5, "{g} vs {w}");
            }
        }
    }
}
