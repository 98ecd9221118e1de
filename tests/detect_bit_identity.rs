//! The fast detection paths against straightforward reference implementations kept here: the
//! separable face crop and the clamp-free pyramid are bit-identical, the f16 projection equals
//! the f32 one, and a small trained cascade saved in f16 predicts what the plain per-stage
//! update (`CascadeStage::update` on the expanded weights, with each stage's own features where
//! the stages sample coarse to fine) predicts; the tracker's appearance
//! score read off the detection's own crop equals the score computed from a fresh one.

mod drawn_faces;

use drawn_faces::{draw_random, Drawn};
use facecap::features::{initial_shape, transform_box, FaceCrop};
use facecap::features::{HogParams, PreparedImage, ShapeIndexedHog};
use facecap::model::cascade::{read_model, write_model, CascadeModel, StageScratch};
use facecap::model::linear::{HalfProjection, Projection};
use facecap::runtime::detector::LandmarkDetector;
use facecap::train::cascade::CascadeParams;
use facecap::train::data::{CropFace, CropImage};
use facecap::train::partition::{PartitionKind, PartitionParams};
use facecap::train::perturb::PerturbParams;
use facecap::train::pipeline::{train_on_faces, PipelineSpec};
use facecap::train::ridge::RidgeParams;
use facecap::{BBox, LandmarkScheme, Shape, Similarity2};
use image::GrayImage;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// `FaceCrop::sample` as it was written first: every pixel through the full inverse map.
fn reference_crop(crop: &FaceCrop, image: &GrayImage, bbox: &BBox) -> (Vec<f32>, Similarity2) {
    let t = crop.image_to_crop(bbox);
    let inv = t.inverse();
    let n = crop.side();
    let (w, h) = (image.width() as usize, image.height() as usize);
    let raw = image.as_raw();
    let px = |x: usize, y: usize| raw[y * w + x] as f32 * (1.0 / 255.0);
    let mut out = vec![0.0f32; n * n];
    let (wm, hm) = ((w - 1) as f32, (h - 1) as f32);
    for (j, row) in out.chunks_exact_mut(n).enumerate() {
        let start = inv.apply([0.0, j as f32]);
        let step = inv.apply_linear([1.0, 0.0]);
        for (i, o) in row.iter_mut().enumerate() {
            let x = (start[0] + step[0] * i as f32).clamp(0.0, wm);
            let y = (start[1] + step[1] * i as f32).clamp(0.0, hm);
            let (x0, y0) = (x.floor() as usize, y.floor() as usize);
            let (x1, y1) = ((x0 + 1).min(w - 1), (y0 + 1).min(h - 1));
            let (fx, fy) = (x - x0 as f32, y - y0 as f32);
            let top = px(x0, y0) * (1.0 - fx) + px(x1, y0) * fx;
            let bottom = px(x0, y1) * (1.0 - fx) + px(x1, y1) * fx;
            *o = top * (1.0 - fy) + bottom * fy;
        }
    }
    (out, t)
}

/// The 2x reduction with every tap clamped.
fn reference_reduce(w: usize, h: usize, src: &[f32]) -> (usize, usize, Vec<f32>) {
    let (nw, nh) = (w / 2, h / 2);
    let clamp = |i: isize, n: usize| i.clamp(0, n as isize - 1) as usize;
    let mut rows = vec![0.0f32; nw * h];
    for y in 0..h {
        for i in 0..nw {
            let c = 2 * i as isize;
            let s = |k: isize| src[y * w + clamp(c + k, w)];
            rows[y * nw + i] = (s(-1) + 3.0 * s(0) + 3.0 * s(1) + s(2)) * 0.125;
        }
    }
    let mut out = vec![0.0f32; nw * nh];
    for j in 0..nh {
        let c = 2 * j as isize;
        for i in 0..nw {
            let s = |k: isize| rows[clamp(c + k, h) * nw + i];
            out[j * nw + i] = (s(-1) + 3.0 * s(0) + 3.0 * s(1) + s(2)) * 0.125;
        }
    }
    (nw, nh, out)
}

fn noise_image(rng: &mut ChaCha8Rng, w: u32, h: u32) -> GrayImage {
    GrayImage::from_fn(w, h, |_, _| image::Luma([rng.gen::<u8>()]))
}

fn bits(v: &[f32]) -> Vec<u32> {
    v.iter().map(|x| x.to_bits()).collect()
}

#[test]
fn face_crop_is_bit_identical_to_the_per_pixel_form() {
    let mut rng = ChaCha8Rng::seed_from_u64(31);
    let crops = [
        FaceCrop::default(),
        FaceCrop {
            margin: 1.3,
            face_size: 37.0,
        },
    ];
    let mut checked = 0;
    for case in 0..24 {
        let (w, h) = (rng.gen_range(1..300u32), rng.gen_range(1..260u32));
        let img = noise_image(&mut rng, w, h);
        // Boxes inside, across the border, far outside, much smaller and much larger than the
        // crop (up- and down-sampling, repeated source rows).
        let size = rng.gen_range(3.0..400.0f32);
        let c = [
            rng.gen_range(-50.0..w as f32 + 50.0),
            rng.gen_range(-50.0..h as f32 + 50.0),
        ];
        let aspect = rng.gen_range(0.7..1.4f32);
        let bbox = BBox::new(c[0] - 0.5 * size, c[1] - 0.5 * size * aspect, size, size * aspect);
        let crop = crops[case % 2];
        let (fast, t) = crop.sample(&img, &bbox);
        let (slow, t_ref) = reference_crop(&crop, &img, &bbox);
        assert_eq!(t, t_ref);
        assert_eq!(bits(&fast), bits(&slow), "case {case}: {w}x{h}, {bbox:?}");
        checked += fast.len();
    }
    assert!(checked > 24 * 1000);
}

#[test]
fn pyramid_levels_are_bit_identical_to_the_clamped_reduction() {
    let mut rng = ChaCha8Rng::seed_from_u64(32);
    for (w, h) in [(192, 192), (17, 16), (33, 65), (101, 40)] {
        let data: Vec<f32> = (0..w * h).map(|_| rng.gen_range(0.0..1.0)).collect();
        let img = PreparedImage::from_gray(w, h, data.clone()).unwrap();
        assert!(img.n_levels() >= 2, "{w}x{h}");
        let (mut cw, mut ch, mut cur) = (w, h, data);
        for k in 1..img.n_levels() {
            let (nw, nh, next) = reference_reduce(cw, ch, &cur);
            let level = img.level(k);
            assert_eq!((level.width(), level.height()), (nw, nh));
            assert_eq!(bits(level.data()), bits(&next), "{w}x{h} level {k}");
            (cw, ch, cur) = (nw, nh, next);
        }
    }
}

/// A basis of f16 values, as read from a model file saved without `full_precision`.
fn half_basis(rng: &mut ChaCha8Rng, rows: usize, d_in: usize) -> Projection {
    let basis = (0..rows * d_in)
        .map(|_| half::f16::from_f32(rng.gen_range(-0.2..0.2f32)).to_f32())
        .collect();
    Projection { d_in, rows, basis }
}

#[test]
fn f16_projection_equals_the_f32_projection() {
    let mut rng = ChaCha8Rng::seed_from_u64(33);
    // The detector's shape (192 x 4352), then ragged row counts and lengths.
    for (rows, d_in) in [(192, 4352), (13, 37), (8, 8), (3, 5)] {
        let p = half_basis(&mut rng, rows, d_in);
        let h = HalfProjection::from_projection(&p).expect("f16 weights are kept in f16");
        assert_eq!((h.rows(), h.d_in()), (rows, d_in));
        let x: Vec<f32> = (0..d_in).map(|_| rng.gen_range(-1.0..1.0)).collect();
        let (mut want, mut fast, mut portable) = (vec![0.0; rows], vec![1.0; rows], vec![1.0; rows]);
        p.apply(&x, &mut want);
        h.apply(&x, &mut fast);
        h.apply_portable(&x, &mut portable);
        // Same products summed in the same lanes and order: equal, not merely close.
        assert_eq!(fast, want, "{rows}x{d_in}");
        assert_eq!(portable, want, "{rows}x{d_in}");
        if d_in > 100 {
            let scale = want.iter().map(|v| v.abs()).fold(0.0f32, f32::max);
            assert!(scale > 0.1, "a real projection, not zeros: {scale}");
        }
    }
}

#[test]
fn a_full_precision_basis_keeps_the_f32_path() {
    let mut rng = ChaCha8Rng::seed_from_u64(34);
    let mut p = half_basis(&mut rng, 4, 16);
    assert!(HalfProjection::from_projection(&p).is_some());
    // One weight that f16 would round.
    p.basis[5] = 0.1;
    assert!(HalfProjection::from_projection(&p).is_none());
    p.basis[5] = f32::NAN;
    assert!(HalfProjection::from_projection(&p).is_none());
}

// --- End to end on a small trained cascade (the drawn faces of tests/train_cascade.rs). ---

fn spec(kind: PartitionKind) -> PipelineSpec {
    PipelineSpec {
        scheme: LandmarkScheme::generic(9),
        hog: HogParams::new().canonical_face_size(48.0).scales(vec![1.0, 2.0]),
        crop: FaceCrop {
            margin: 1.8,
            face_size: 48.0,
        },
        cascade: CascadeParams {
            stages: 3,
            partition: PartitionParams {
                kind,
                min_domain_samples: 10,
                ..PartitionParams::default()
            },
            ridge: RidgeParams::new().lambda(0.05),
            feature_components: 40,
            pca_samples: 200,
            ..CascadeParams::default()
        }
        .check()
        .unwrap(),
        perturb: PerturbParams {
            count: 4,
            scale_std: 0.06,
            translation_std: 0.05,
            rotation_std_deg: 5.0,
            truncate: 2.0,
        },
    }
}

fn train(kind: PartitionKind, seed: u64) -> CascadeModel {
    train_scaled(kind, seed, vec![])
}

/// As [`train`], each stage sampling at its own factor of the scales (`stage_scales`).
fn train_scaled(kind: PartitionKind, seed: u64, stage_scales: Vec<f32>) -> CascadeModel {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut s = spec(kind);
    s.hog = s.hog.stage_scales(stage_scales);
    let faces: Vec<CropFace> = (0..50)
        .map(|i| {
            let f = draw_random(&mut rng);
            let (data, t) = s.crop.sample(&f.image, &f.bbox);
            CropFace {
                image: CropImage::from_gray(s.crop.side(), s.crop.side(), data).unwrap(),
                truth: f.truth.transformed(&t),
                bbox: transform_box(&f.bbox, &t),
                mirrored: false,
                source: i,
            }
        })
        .collect();
    train_on_faces(&faces, &s, serde_json::json!({})).unwrap().0
}

/// Stage `k`'s features built from the model's parameters, apart from the detector's.
fn stage_hog(model: &CascadeModel, k: usize) -> ShapeIndexedHog {
    ShapeIndexedHog::new(model.hog.at_stage(k).check().unwrap(), &model.mean_in_box).unwrap()
}

/// Detection the plain way: the reference crop, then `CascadeStage::update` per stage on the
/// model's f32 weights, each stage with its own features and mean feature; every stage's shape
/// in image pixels.
fn reference_detect(det: &LandmarkDetector, f: &Drawn) -> Vec<Shape> {
    let model = det.model();
    let (data, to_crop) = reference_crop(&model.crop, &f.image, &f.bbox);
    let side = model.crop.side();
    let img = PreparedImage::from_gray(side, side, data).unwrap();
    let mut shape = initial_shape(&model.mean_in_box, &transform_box(&f.bbox, &to_crop));
    let mut scratch = StageScratch::default();
    let back = to_crop.inverse();
    let mut shapes = vec![shape.transformed(&back)];
    for (k, stage) in model.cascade.stages.iter().enumerate() {
        let hog = stage_hog(model, k);
        let mut phi = vec![0.0; hog.dim()];
        let t = hog.extract(&img, &shape, &mut phi).unwrap();
        stage.update(&phi, model.cascade.phi_star(k), &t, &mut shape, &mut scratch);
        shapes.push(shape.transformed(&back));
    }
    shapes
}

fn worst_px(a: &Shape, b: &Shape) -> f32 {
    a.as_flat()
        .iter()
        .zip(b.as_flat())
        .map(|(x, y)| (x - y).abs())
        .fold(0.0f32, f32::max)
}

#[test]
fn f16_models_detect_what_the_plain_stage_updates_detect() {
    let dir = tempfile::tempdir().unwrap();
    // The last case samples coarse to fine: its own features and mean feature per stage.
    for (k, (kind, stage_scales)) in [
        (PartitionKind::None, vec![]),
        (PartitionKind::SignCorrelation, vec![]),
        (PartitionKind::Pca, vec![]),
        (PartitionKind::SignCorrelation, vec![1.5, 1.0, 0.6]),
    ]
    .into_iter()
    .enumerate()
    {
        let scaled = !stage_scales.is_empty();
        let model = train_scaled(kind, 40 + k as u64, stage_scales);
        assert_eq!(model.cascade.phi_star.len(), if scaled { 3 } else { 1 });
        if scaled {
            let p = &model.cascade.phi_star;
            assert!(
                p[0] != p[1] && p[1] != p[2],
                "each stage's mean feature is its own"
            );
        }
        let path = dir.path().join(format!("m{k}.bin"));
        write_model(&model, &path, false).unwrap();
        let loaded = LandmarkDetector::load(&path).unwrap();
        assert!(loaded.model().cascade.stages.iter().all(|s| s
            .projection
            .as_ref()
            .and_then(HalfProjection::from_projection)
            .is_some()));
        // The detector folds each basis into its maps; the unfolded one keeps the plain path.
        let plain = LandmarkDetector::unfolded(model.clone()).unwrap();
        let fresh = LandmarkDetector::new(model).unwrap();
        let mut rng = ChaCha8Rng::seed_from_u64(50 + k as u64);
        let mut moved = 0.0f32;
        for _ in 0..8 {
            let f = draw_random(&mut rng);
            for det in [&loaded, &fresh, &plain] {
                let want = reference_detect(det, &f);
                let got = det.detect_with_history(&f.image, &f.bbox).unwrap();
                assert_eq!(got.shapes.len(), want.len());
                for (s, (g, w)) in got.shapes.iter().zip(&want).enumerate() {
                    let e = worst_px(g, w);
                    assert!(e < 1e-3, "{kind:?} stage {s}: {e} px");
                }
                let last = det.detect(&f.image, &f.bbox).unwrap();
                assert_eq!(&last, got.shape());
                moved = moved.max(worst_px(&want[0], &want[want.len() - 1]));
            }
        }
        // The cascade really moves the shape, so agreement is not trivial.
        assert!(moved > 0.5, "{kind:?}: largest move {moved} px");
    }
    // A reloaded f32 file keeps predicting exactly what the in-memory model predicts.
    let scaled = train_scaled(PartitionKind::SignCorrelation, 62, vec![1.25, 1.0, 0.75]);
    let path = dir.path().join("scaled.bin");
    write_model(&scaled, &path, true).unwrap();
    assert_eq!(read_model(&path).unwrap(), scaled);
    let model = train(PartitionKind::SignCorrelation, 60);
    let path = dir.path().join("full.bin");
    write_model(&model, &path, true).unwrap();
    assert_eq!(read_model(&path).unwrap(), model);
    let (a, b) = (
        LandmarkDetector::new(model).unwrap(),
        LandmarkDetector::load(&path).unwrap(),
    );
    let mut rng = ChaCha8Rng::seed_from_u64(61);
    for _ in 0..4 {
        let f = draw_random(&mut rng);
        assert_eq!(
            a.detect_with_history(&f.image, &f.bbox).unwrap(),
            b.detect_with_history(&f.image, &f.bbox).unwrap()
        );
    }
}

#[test]
fn the_appearance_score_is_the_mean_feature_distance_at_the_final_landmarks() {
    let det = LandmarkDetector::new(train(PartitionKind::SignCorrelation, 70)).unwrap();
    let model = det.model();
    let star = model.cascade.phi_star(model.cascade.stages.len() - 1);
    let mut rng = ChaCha8Rng::seed_from_u64(71);
    let (mut face_scores, mut noise_scores) = (Vec::new(), Vec::new());
    for _ in 0..6 {
        let f = draw_random(&mut rng);
        let (shape, score) = det.detect_with_appearance(&f.image, &f.bbox).unwrap();
        assert_eq!(shape, det.detect(&f.image, &f.bbox).unwrap());
        // the score the plain way: the reference crop, the HOG at the final shape there
        let (data, to_crop) = reference_crop(&model.crop, &f.image, &f.bbox);
        let side = model.crop.side();
        let img = PreparedImage::from_gray(side, side, data).unwrap();
        let hog = stage_hog(model, model.cascade.stages.len() - 1);
        let mut phi = vec![0.0; hog.dim()];
        hog.extract(&img, &shape.transformed(&to_crop), &mut phi).unwrap();
        let num: f64 = phi.iter().zip(star).map(|(a, b)| ((a - b) as f64).powi(2)).sum();
        let den: f64 = star.iter().map(|b| (*b as f64).powi(2)).sum();
        let want = (num / den).sqrt();
        let got = score.expect("a cascade has phi_star");
        assert!((got - want).abs() < 1e-4 * want.max(1.0), "{got} against {want}");
        face_scores.push(got);
        let noise = noise_image(&mut rng, f.image.width(), f.image.height());
        noise_scores.push(det.detect_with_appearance(&noise, &f.bbox).unwrap().1.unwrap());
    }
    // noise does not look like the faces the model was trained on
    let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len() as f64;
    assert!(
        mean(&noise_scores) > 1.2 * mean(&face_scores),
        "faces {face_scores:?}, noise {noise_scores:?}"
    );
}

#[test]
fn a_file_whose_mean_features_disagree_with_its_stage_scales_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let scaled = train_scaled(PartitionKind::SignCorrelation, 80, vec![1.25, 1.0, 0.75]);
    // Three mean features but no per-stage scales, then one factor too few.
    let mut shared = scaled.clone();
    shared.hog.stage_scales.clear();
    let mut short = scaled.clone();
    short.hog.stage_scales.pop();
    for (name, model, want) in [("shared", shared, "phi_star"), ("short", short, "stage_scales")] {
        let path = dir.path().join(format!("{name}.bin"));
        write_model(&model, &path, true).unwrap();
        let e = read_model(&path).unwrap_err().to_string();
        assert!(
            e.contains(want) && e.contains(&format!("{name}.bin")),
            "{name}: {e}"
        );
        assert!(LandmarkDetector::new(model).is_err(), "{name}");
    }
}
