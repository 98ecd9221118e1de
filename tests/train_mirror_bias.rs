//! Mirroring must not bias the landmarks: a flipped training face keeps the annotation
//! convention of the originals, so a cascade trained with mirrored faces has the same signed
//! horizontal error per landmark group as one trained without.
//!
//! * The flip itself, on a bright dot at a sub-pixel position: the flipped dot's intensity
//!   centroid is the flipped landmark (pixel centres at integers, in the image and in the crop).
//! * Synthetic faces (pixel-centre convention known: the rasteriser samples pixel centres at
//!   integer coordinates and the landmarks are projected in the same frame): SDM with and without
//!   mirroring, signed horizontal error per group on unseen faces.
//! * The same on the real LFPW faces (300-W `.pts`) when they are present: ignored, with the
//!   reason, without them.

use facecap::features::{transform_box, FaceCrop, HogParams};
use facecap::metrics::normalised_error;
use facecap::runtime::detector::LandmarkDetector;
use facecap::train::bias::{group_offsets, GroupOffset};
use facecap::train::cascade::CascadeParams;
use facecap::train::data::{flip, CropFace, CropImage};
use facecap::train::partition::{PartitionKind, PartitionParams};
use facecap::train::perturb::PerturbParams;
use facecap::train::pipeline::{normalising_distance, train_on_faces, PipelineSpec};
use facecap::train::ridge::RidgeParams;
use facecap::{BBox, LandmarkScheme, Shape};
use facecap_synth::scene::morphable_face::MorphableFace;
use facecap_synth::scene::{shoot_batch, SceneRanges};
use image::GrayImage;

/// Intensity centroid of a row-major image.
fn centroid(data: &[f32], side: usize) -> [f64; 2] {
    let (mut sx, mut sy, mut s) = (0.0, 0.0, 0.0);
    for (k, &v) in data.iter().enumerate() {
        let v = v as f64;
        sx += v * (k % side) as f64;
        sy += v * (k / side) as f64;
        s += v;
    }
    [sx / s, sy / s]
}

#[test]
fn a_flipped_dot_lands_on_its_flipped_landmark_in_image_and_crop() {
    // A Gaussian dot at (x, y) in a 64 px image, sub-pixel, away from the centre.
    let (w, h) = (64u32, 64u32);
    let dot = [21.3f32, 30.6f32];
    let img = GrayImage::from_fn(w, h, |i, j| {
        let d2 = (i as f32 - dot[0]).powi(2) + (j as f32 - dot[1]).powi(2);
        image::Luma([(250.0 * (-d2 / (2.0 * 2.0f32.powi(2))).exp()).round() as u8])
    });
    let scheme = LandmarkScheme::generic(1);
    let truth = Shape::from_points(&[dot]);
    // Through the training crop (a box off the image centre, so the crop is not symmetric).
    let crop = FaceCrop {
        margin: 2.0,
        face_size: 24.0,
    };
    let bbox = BBox::new(14.0, 20.0, 22.0, 22.0);
    let (data, t) = crop.sample(&img, &bbox);
    let side = crop.side();
    let in_crop = truth.transformed(&t);
    let c = centroid(&data, side);
    // The dot's centroid in the crop is the landmark mapped into the crop (tolerance: the
    // 8-bit rounding and the dot's truncation at the border).
    assert!(
        (c[0] - in_crop.point(0)[0] as f64).abs() < 0.05,
        "{c:?} vs {:?}",
        in_crop.point(0)
    );
    let (flipped, ft, fb) = flip(&data, side, &in_crop, &transform_box(&bbox, &t), &scheme, 0.0);
    let fc = centroid(&flipped, side);
    assert!(
        (fc[0] - ft.point(0)[0] as f64).abs() < 0.05,
        "{fc:?} vs {:?}",
        ft.point(0)
    );
    assert!((fc[1] - ft.point(0)[1] as f64).abs() < 0.05);
    // The box is flipped about the same axis: its centre moves like the landmark.
    let b = transform_box(&bbox, &t);
    let axis = 0.5 * (side as f32 - 1.0);
    assert!((fb.centre()[0] - (2.0 * axis - b.centre()[0])).abs() < 1e-4);
    // An annotation offset `d` (labels d px right of what they mark) is kept by the flip: the
    // flipped label is d px right of the flipped dot too.
    let d = 0.75f32;
    let mut shifted = in_crop.clone();
    shifted.set_point(0, [in_crop.point(0)[0] + d, in_crop.point(0)[1]]);
    let (_, ft2, _) = flip(&data, side, &shifted, &transform_box(&bbox, &t), &scheme, d);
    assert!(
        (ft2.point(0)[0] as f64 - (fc[0] + d as f64)).abs() < 0.05,
        "{:?}",
        ft2.point(0)
    );
}

struct Face {
    image: GrayImage,
    truth: Shape,
    bbox: BBox,
}

fn render(face: &MorphableFace, seeds: std::ops::Range<u64>) -> Vec<Face> {
    let ranges = SceneRanges {
        width: 160,
        height: 160,
        yaw_deg: [-30.0, 30.0],
        pitch_deg: [-10.0, 10.0],
        roll_deg: [-10.0, 10.0],
        occluder_probability: 0.0,
        jpeg_probability: 0.0,
        ..SceneRanges::default()
    };
    let seeds: Vec<u64> = seeds.collect();
    shoot_batch(&seeds, face, &ranges)
        .into_iter()
        .zip(&seeds)
        .map(|(r, &seed)| {
            let r = r.expect("render");
            Face {
                image: image::DynamicImage::ImageRgb8(r.image).to_luma8(),
                bbox: facecap_synth::dataset::detector_box(&r.landmarks, 0.03, seed),
                truth: r.landmarks,
            }
        })
        .collect()
}

fn crop_faces(faces: &[Face], crop: &FaceCrop, mirror: Option<&LandmarkScheme>) -> Vec<CropFace> {
    let side = crop.side();
    let mut out = vec![];
    for (i, f) in faces.iter().enumerate() {
        let (data, t) = crop.sample(&f.image, &f.bbox);
        let truth = f.truth.transformed(&t);
        let bbox = transform_box(&f.bbox, &t);
        if let Some(scheme) = mirror {
            let (fd, ftr, fb) = flip(&data, side, &truth, &bbox, scheme, 0.0);
            out.push(CropFace {
                image: CropImage::from_gray(side, side, fd).unwrap(),
                truth: ftr,
                bbox: fb,
                mirrored: true,
                source: i,
            });
        }
        out.push(CropFace {
            image: CropImage::from_gray(side, side, data).unwrap(),
            truth,
            bbox,
            mirrored: false,
            source: i,
        });
    }
    out
}

fn spec(scheme: &LandmarkScheme, crop: FaceCrop) -> PipelineSpec {
    PipelineSpec {
        scheme: scheme.clone(),
        hog: HogParams::new().canonical_face_size(64.0).scales(vec![1.0]),
        crop,
        cascade: CascadeParams {
            stages: 3,
            partition: PartitionParams {
                kind: PartitionKind::None,
                ..PartitionParams::default()
            },
            ridge: RidgeParams::new().lambda(0.1),
            feature_components: 96,
            pca_samples: 600,
            verbose: false,
            ..CascadeParams::default()
        }
        .check()
        .unwrap(),
        perturb: PerturbParams {
            count: 4,
            ..PerturbParams::default()
        },
    }
}

/// The 68-point scheme, the small crop, 120 training faces and the test faces of `test_seeds`.
fn synthetic_sets(test_seeds: std::ops::Range<u64>) -> (LandmarkScheme, FaceCrop, Vec<Face>, Vec<Face>) {
    let face = MorphableFace::new(12, 8, 7).expect("face model");
    let crop = FaceCrop {
        margin: 2.0,
        face_size: 64.0,
    };
    let (train, test) = (render(&face, 0..120), render(&face, test_seeds));
    (LandmarkScheme::ibug68(), crop, train, test)
}

fn report(label: &str, rows: &[GroupOffset]) -> String {
    let cells: Vec<String> = rows.iter().map(|r| format!("{} {:+.3}", r.group, r.dx)).collect();
    format!("{label}: signed dx px: {}", cells.join(", "))
}

#[test]
fn mirroring_synthetic_faces_adds_no_horizontal_bias() {
    let (scheme, crop, train, test) = synthetic_sets(5000..5060);
    let mut rows = vec![];
    for mirror in [false, true] {
        let faces = crop_faces(&train, &crop, mirror.then_some(&scheme));
        let (model, _) = train_on_faces(&faces, &spec(&scheme, crop), serde_json::json!({})).unwrap();
        let det = LandmarkDetector::new(model).unwrap();
        let preds: Vec<(Shape, Shape, f64)> = test
            .iter()
            .map(|f| {
                let p = det.detect(&f.image, &f.bbox).unwrap();
                (p, f.truth.clone(), normalising_distance(&scheme, &f.truth))
            })
            .collect();
        rows.push(group_offsets(&scheme, &preds).unwrap());
    }
    let (plain, mirrored) = (&rows[0], &rows[1]);
    eprintln!("{}\n{}", report("no mirror", plain), report("mirror", mirrored));
    let all = |r: &[GroupOffset]| r.last().unwrap().dx;
    // Measured: -0.02 px (no mirror +0.09, mirror +0.07 over all points). The off-by-one flip
    // (`side - x` instead of `side - 1 - x`) moves every mirrored label by a crop pixel (about an
    // image pixel here), expected as -k px with k about 0.9 (the share of the prediction that
    // follows the image, docs/landmark-accuracy.md), far outside the tolerance.
    let shift = all(mirrored) - all(plain);
    assert!(
        shift.abs() < 0.15,
        "mirroring moved the landmarks by {shift:+.3} px horizontally"
    );
}

/// SDM trained from the shipped LFPW config (smaller: 3 stages, 4 perturbations, a split seed
/// the annotation offset was not measured on), with and without mirroring; signed horizontal
/// error per group on the held-out faces.
#[test]
#[cfg_attr(
    not(facecap_lfpw),
    ignore = "needs LFPW: $FACECAP_DATA/lfpw/trainset or ../shared/data/lfpw/trainset (looked up at build time)"
)]
fn mirroring_real_lfpw_faces_adds_no_horizontal_bias() {
    use facecap::train::config::{SplitConfig, TrainConfig};
    use facecap::train::pipeline::train_from_config;
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("configs/sdm-lfpw.toml");
    let mut cfg = TrainConfig::read(&path).unwrap();
    assert!(
        cfg.dataset.annotation_dx > 0.5,
        "the shipped config keeps the 300-W offset"
    );
    cfg.dataset.path = facecap::io::data_dir().join("lfpw/trainset");
    cfg.dataset.split = SplitConfig::Seeded {
        fraction: 0.8,
        seed: 2026,
    };
    cfg.stages = 3;
    // The shipped coarse-to-fine schedule for three stages (configs/gsdm-sc-lfpw-fast.toml).
    cfg.features.stage_scales.truncate(3);
    cfg.perturbations.count = 4;
    cfg.pca_samples = 800;
    let scheme = LandmarkScheme::ibug68();
    let mut rows = vec![];
    for mirror in [false, true] {
        cfg.dataset.mirror = mirror;
        let mut resolved = cfg.resolve(&path).unwrap();
        resolved.cascade.params.verbose = false;
        let trained = train_from_config(&resolved).unwrap();
        let det = LandmarkDetector::new(trained.model).unwrap();
        let ds = facecap::io::Dataset::open(&cfg.dataset.path, &facecap::io::DatasetOptions::new()).unwrap();
        let (_, held_out) = ds.split_seeded(0.8, 2026).unwrap();
        let preds: Vec<(Shape, Shape, f64)> = held_out
            .iter()
            .map(|&i| {
                let s = &ds.samples[i];
                let img = facecap::io::load_gray(&s.image_path).unwrap();
                let p = det.detect(&img, &s.bbox).unwrap();
                (p, s.shape.clone(), normalising_distance(&scheme, &s.shape))
            })
            .collect();
        rows.push(group_offsets(&scheme, &preds).unwrap());
    }
    let (plain, mirrored) = (&rows[0], &rows[1]);
    eprintln!("{}\n{}", report("no mirror", plain), report("mirror", mirrored));
    // Measured: -0.035 px (no mirror +0.213, mirror +0.178). Before the flip kept the 300-W
    // annotation offset, the mirrored model sat 0.8 px left of the plain one (seed 7 split).
    let shift = mirrored.last().unwrap().dx - plain.last().unwrap().dx;
    assert!(
        shift.abs() < 0.25,
        "mirroring moved the landmarks by {shift:+.3} px horizontally"
    );
}

/// Test-time mirroring (`LandmarkDetector::with_test_mirror`) averages the cascade's shape on a
/// face and on its mirror image, so the detector becomes equivariant under a horizontal flip:
/// detecting on the flipped photo and flipping the result back gives the same landmarks, up to
/// the crop's resampling rounding. The plain cascade is not equivariant (its two runs read
/// different pixels), which is what the averaged run removes; its error is not above the plain
/// one's either.
#[test]
fn test_time_mirroring_makes_detection_flip_equivariant() {
    let (scheme, crop, train, test) = synthetic_sets(7000..7040);
    let faces = crop_faces(&train, &crop, Some(&scheme));
    let (model, _) = train_on_faces(&faces, &spec(&scheme, crop), serde_json::json!({})).unwrap();
    assert_eq!(model.annotation_dx(), 0.0, "no offset recorded: none applied");
    let plain = LandmarkDetector::new(model).unwrap();
    let averaged = plain.clone().with_test_mirror(true);
    assert!(averaged.test_mirror() && !plain.test_mirror());
    let mut gap = [0.0f64; 2];
    let mut nme = [0.0f64; 2];
    for f in &test {
        let axis = f.image.width() as f32 - 1.0;
        let flipped = image::imageops::flip_horizontal(&f.image);
        for (k, det) in [&plain, &averaged].into_iter().enumerate() {
            let p = det.detect(&f.image, &f.bbox).unwrap();
            let q = det
                .detect(&flipped, &f.bbox.mirrored(axis))
                .unwrap()
                .mirrored(axis, &scheme.mirror);
            gap[k] += normalised_error(&p, &q, 1.0);
            nme[k] += normalised_error(&p, &f.truth, normalising_distance(&scheme, &f.truth));
        }
    }
    let m = test.len() as f64;
    let (gap, nme) = (gap.map(|g| g / m), nme.map(|e| e / m));
    eprintln!(
        "flip gap px: plain {:.4}, averaged {:.4}; NME plain {:.4}, averaged {:.4}",
        gap[0], gap[1], nme[0], nme[1]
    );
    assert!(
        gap[1] < 0.02,
        "averaged detector moves {:.4} px under a flip",
        gap[1]
    );
    assert!(
        gap[0] > 10.0 * gap[1],
        "plain {:.4} px against averaged {:.4}",
        gap[0],
        gap[1]
    );
    assert!(
        nme[1] <= nme[0] * 1.01,
        "averaged NME {:.4} above plain {:.4}",
        nme[1],
        nme[0]
    );
}
