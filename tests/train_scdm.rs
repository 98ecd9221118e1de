//! SCDM end to end on faces rendered from the procedural bilinear model: the ground-truth
//! targets reproduce the annotations, training lowers the landmark error step by step, the
//! trained model recovers landmarks and head rotation on unseen faces better than its mean start,
//! and the model file round-trips (f32 exactly, f16 closely) and rejects damage.

use facecap::features::HogParams;
use facecap::features::{transform_box, FaceCrop};
use facecap::model::scdm::{ScdmGeometry, ScdmModel};
use facecap::runtime::scdm::ScdmDetector;
use facecap::train::data::{CropFace, CropImage};
use facecap::train::pipeline::normalising_distance;
use facecap::train::scdm::{targets_from_truth, ScdmParams, ScdmTrainer};
use facecap::{BBox, LandmarkScheme, Shape};
use facecap_synth::scene::morphable_face::MorphableFace;
use facecap_synth::scene::{shoot_batch, SceneRanges};
use image::GrayImage;
use nalgebra::{Matrix3, Rotation3};

struct Face {
    image: GrayImage,
    truth: Shape,
    bbox: BBox,
    meta: serde_json::Value,
    rotation: Rotation3<f32>,
}

fn render(face: &MorphableFace, seeds: std::ops::Range<u64>) -> Vec<Face> {
    let ranges = SceneRanges {
        width: 160,
        height: 160,
        yaw_deg: [-45.0, 45.0],
        pitch_deg: [-15.0, 15.0],
        roll_deg: [-15.0, 15.0],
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
            let meta = serde_json::json!({ "params": serde_json::to_value(&r.params).unwrap() });
            let m = r.params.rotation;
            Face {
                image: image::DynamicImage::ImageRgb8(r.image).to_luma8(),
                bbox: facecap_synth::dataset::detector_box(&r.landmarks, 0.03, seed),
                truth: r.landmarks,
                rotation: Rotation3::from_matrix(&Matrix3::from_fn(|i, j| m[i][j])),
                meta,
            }
        })
        .collect()
}

fn crop_face(f: &Face, crop: &FaceCrop, source: usize) -> CropFace {
    let (data, t) = crop.sample(&f.image, &f.bbox);
    CropFace {
        image: CropImage::from_gray(crop.side(), crop.side(), data).unwrap(),
        truth: f.truth.transformed(&t),
        bbox: transform_box(&f.bbox, &t),
        mirrored: false,
        source,
    }
}

/// The geodesic angle between two rotations (radians), robust to rounding at zero.
fn angle(a: &Rotation3<f32>, b: &Rotation3<f32>) -> f32 {
    facecap::model::scdm::rotation_vector(&(a.inverse() * b)).norm()
}

fn nme(a: &Shape, b: &Shape, scheme: &LandmarkScheme) -> f64 {
    let d = normalising_distance(scheme, b) as f64;
    a.points()
        .zip(b.points())
        .map(|(p, q)| ((p[0] - q[0]) as f64).hypot((p[1] - q[1]) as f64))
        .sum::<f64>()
        / a.len() as f64
        / d
}

#[test]
fn scdm_trains_descends_and_round_trips() {
    let face = MorphableFace::new(12, 8, 7).expect("face model");
    let scheme = LandmarkScheme::ibug68();
    let crop = FaceCrop {
        margin: 2.0,
        face_size: 64.0,
    };
    let train = render(&face, 0..72);
    let test = render(&face, 1000..1016);
    let geometry = ScdmGeometry {
        landmarks: facecap::face3d::LandmarkModel::with_row_stride(&face.model, 2),
        focal: 3.0 * crop.face_size,
        side: crop.side(),
    };

    // Ground-truth targets: rotation, identity and expression as rendered, translation
    // re-solved under the nominal camera, and s(P*) equal to the annotation (D* absorbs the rest).
    let faces: Vec<CropFace> = train
        .iter()
        .enumerate()
        .map(|(i, f)| crop_face(f, &crop, i))
        .collect();
    let targets: Vec<_> = train
        .iter()
        .zip(&faces)
        .map(|(f, c)| targets_from_truth(&geometry, &f.meta, &crop.image_to_crop(&f.bbox), &c.truth).unwrap())
        .collect();
    let mut mean_d = 0.0;
    for ((t, c), f) in targets.iter().zip(&faces).zip(&train) {
        let person = geometry.person(&t.identity);
        let s = geometry.shape(t, &geometry.positions(&person, &t.expression));
        for (p, q) in s.points().zip(c.truth.points()) {
            assert!(
                (p[0] - q[0]).abs() < 1e-3 && (p[1] - q[1]).abs() < 1e-3,
                "s(P*) {p:?} vs {q:?}"
            );
        }
        let a = angle(&t.rotation_matrix(), &f.rotation);
        assert!(
            a < 1e-3,
            "target rotation off by {a} rad: {:?} vs {:?} / {:?}",
            t.rotation,
            f.rotation,
            f.meta["params"]["rotation"]
        );
        mean_d += t
            .displacement
            .chunks_exact(2)
            .map(|d| d[0].hypot(d[1]))
            .sum::<f32>()
            / 68.0;
    }
    mean_d /= targets.len() as f32;
    // The nominal focal differs from the rendering camera's and D takes up the perspective
    // difference; it must stay a small correction (the crop's face box is 64 px).
    assert!(mean_d < 3.0, "mean |D*| {mean_d} px");

    let params = ScdmParams {
        stages: 3,
        feature_components: 32,
        pca_samples: 300,
        perturbations: 3,
        min_domain_samples: 60,
        ..ScdmParams::default()
    };
    let hog = HogParams {
        scales: vec![1.0],
        ..HogParams::default()
    };
    let (model, report) = ScdmTrainer::new(params.check().unwrap())
        .fit(&faces, &targets, geometry, &scheme, &hog, crop)
        .expect("training");
    assert_eq!(report.steps.len(), 12);
    // Stages 2 and 3 split by the estimated yaw sign, and both halves are populated.
    assert_eq!(model.stages[0].domains.len(), 1);
    assert_eq!(model.stages[1].domains.len(), 2);
    assert!(
        report.steps[4].domain_sizes.iter().all(|&n| n >= 60),
        "{:?}",
        report.steps[4].domain_sizes
    );
    let after_stage: Vec<f64> = report.steps.chunks(4).map(|s| s[3].nme).collect();
    assert!(after_stage[0] < 0.8 * report.initial_nme, "{report:?}");
    assert!(after_stage[2] < after_stage[0], "{after_stage:?}");

    // Unseen faces: better landmarks and rotation than the mean start.
    let det = ScdmDetector::new(model.clone()).unwrap();
    let (mut start_nme, mut end_nme, mut start_rot, mut end_rot) = (0.0, 0.0, 0.0, 0.0);
    let mean_rotation = model.mean.rotation_matrix();
    for f in &test {
        let fit = det.detect(&f.image, &f.bbox).unwrap();
        assert_eq!(fit.history.len(), 1 + 4 * 3);
        start_nme += nme(&fit.history[0], &f.truth, &scheme);
        end_nme += nme(&fit.shape, &f.truth, &scheme);
        start_rot += angle(&mean_rotation, &f.rotation).to_degrees();
        end_rot += angle(&fit.pose.rotation, &f.rotation).to_degrees();
        assert_eq!(fit.landmark_vertices.len(), 68);
    }
    let n = test.len() as f64;
    assert!(
        end_nme < 0.75 * start_nme,
        "held-out NME {:.4} from {:.4}",
        end_nme / n,
        start_nme / n
    );
    assert!(
        end_rot < 0.8 * start_rot,
        "rotation error {:.2} from {:.2} deg",
        end_rot / n as f32,
        start_rot / n as f32
    );
    let mesh = det
        .mesh(&face.model, &det.detect(&test[0].image, &test[0].bbox).unwrap())
        .unwrap();
    assert_eq!(mesh.len(), face.model.n_vertices());

    // Files: f32 predicts identically. f16 rounding can flip the yaw domain of a face near
    // frontal, so it is held to the same held-out accuracy rather than to each landmark.
    let dir = tempfile::tempdir().unwrap();
    let (p32, p16) = (dir.path().join("scdm32.bin"), dir.path().join("scdm16.bin"));
    let big = model.write(&p32, true).unwrap();
    let small = model.write(&p16, false).unwrap();
    assert!(small < big * 6 / 10, "f16 {small} vs f32 {big} bytes");
    let back = ScdmModel::read(&p32).unwrap();
    assert_eq!(back.stages, model.stages);
    let d32 = ScdmDetector::new(back).unwrap();
    let d16 = ScdmDetector::load(&p16).unwrap();
    let (mut e32, mut e16) = (0.0, 0.0);
    for f in &test {
        let a = det.detect(&f.image, &f.bbox).unwrap();
        assert_eq!(d32.detect(&f.image, &f.bbox).unwrap().shape, a.shape);
        e32 += nme(&a.shape, &f.truth, &scheme);
        e16 += nme(&d16.detect(&f.image, &f.bbox).unwrap().shape, &f.truth, &scheme);
    }
    assert!(
        (e16 - e32).abs() / n < 0.005,
        "f16 NME {:.4} vs f32 {:.4}",
        e16 / n,
        e32 / n
    );
    let bytes = std::fs::read(&p16).unwrap();
    let cut = dir.path().join("cut.bin");
    std::fs::write(&cut, &bytes[..bytes.len() / 2]).unwrap();
    let err = ScdmModel::read(&cut).unwrap_err().to_string();
    assert!(err.contains("cut.bin"), "{err}");
    // A landmark cascade file is not an SCDM model.
    assert!(facecap::model::cascade::read_model(&p16).is_err());
}
