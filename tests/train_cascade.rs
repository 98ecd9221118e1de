//! End-to-end cascade training on small procedurally drawn faces: dark blobs at the landmarks
//! of a 9-point face on a noisy background, turned left or right by a planted yaw.

use facecap::features::FaceCrop;
use facecap::features::HogParams;
use facecap::model::cascade::{read_model, write_model};
use facecap::runtime::detector::LandmarkDetector;
use facecap::train::cascade::CascadeParams;
use facecap::train::data::{CropFace, CropImage};
use facecap::train::partition::{two_way_accuracy, PartitionKind, PartitionParams};
use facecap::train::perturb::PerturbParams;
use facecap::train::pipeline::{normalising_distance, train_on_faces, PipelineSpec};
use facecap::train::ridge::RidgeParams;
mod drawn_faces;

use drawn_faces::{draw, Drawn};
use facecap::LandmarkScheme;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

fn dataset(n: usize, seed: u64) -> Vec<Drawn> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    (0..n)
        .map(|i| {
            let sign = if i % 2 == 0 { 1.0 } else { -1.0 };
            let yaw = sign * rng.gen_range(0.4..1.0f32);
            draw(&mut rng, yaw)
        })
        .collect()
}

fn crop_all(faces: &[Drawn], crop: &FaceCrop) -> Vec<CropFace> {
    faces
        .iter()
        .enumerate()
        .map(|(i, f)| {
            let (data, t) = crop.sample(&f.image, &f.bbox);
            CropFace {
                image: CropImage::from_gray(crop.side(), crop.side(), data).unwrap(),
                truth: f.truth.transformed(&t),
                bbox: facecap::features::transform_box(&f.bbox, &t),
                mirrored: false,
                source: i,
            }
        })
        .collect()
}

fn spec(kind: PartitionKind, stages: usize) -> PipelineSpec {
    let scheme = LandmarkScheme::generic(9);
    PipelineSpec {
        scheme,
        hog: HogParams::new().canonical_face_size(48.0).scales(vec![1.0]),
        crop: FaceCrop {
            margin: 1.8,
            face_size: 48.0,
        },
        cascade: CascadeParams {
            stages,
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

fn mean_error(det: &LandmarkDetector, faces: &[Drawn]) -> Vec<f64> {
    let stages = det.model().cascade.stages.len();
    let mut per_stage = vec![0.0; stages + 1];
    for f in faces {
        let h = det.detect_with_history(&f.image, &f.bbox).unwrap();
        let norm = normalising_distance(&det.model().scheme, &f.truth) as f64;
        for (k, s) in h.shapes.iter().enumerate() {
            let e: f64 = s
                .points()
                .zip(f.truth.points())
                .map(|(p, q)| ((p[0] - q[0]) as f64).hypot((p[1] - q[1]) as f64))
                .sum::<f64>()
                / 9.0;
            per_stage[k] += e / norm / faces.len() as f64;
        }
    }
    per_stage
}

/// Train / test seeds of the drawn sets: the thresholds below must hold on each, not only on the
/// set they were first read off.
const SEEDS: [(u64, u64); 3] = [(1, 2), (11, 12), (21, 22)];

#[test]
fn sdm_reduces_training_and_test_error_stage_by_stage() {
    let crop = spec(PartitionKind::None, 3).crop;
    for (train_seed, test_seed) in SEEDS {
        let train = dataset(60, train_seed);
        let faces = crop_all(&train, &crop);
        let (model, report) =
            train_on_faces(&faces, &spec(PartitionKind::None, 3), serde_json::json!({})).unwrap();
        let mut last = report.initial_nme.mean;
        for s in &report.stages {
            assert!(
                s.nme.mean < last,
                "seed {train_seed}: training NME rose: {} -> {}",
                last,
                s.nme.mean
            );
            last = s.nme.mean;
        }
        assert!(
            last < 0.6 * report.initial_nme.mean,
            "seed {train_seed}: {} vs {}",
            last,
            report.initial_nme.mean
        );
        let det = LandmarkDetector::new(model).unwrap();
        let test = dataset(20, test_seed);
        let errs = mean_error(&det, &test);
        assert!(
            errs[3] < 0.7 * errs[0],
            "seed {test_seed}: test error per stage {errs:?}"
        );
    }
}

#[test]
fn gsdm_sc_first_stage_separates_left_from_right_faces() {
    let s = spec(PartitionKind::SignCorrelation, 1);
    for (train_seed, test_seed) in [(3, 4), (13, 14), (23, 24)] {
        let train = dataset(80, train_seed);
        let faces = crop_all(&train, &s.crop);
        let (model, report) = train_on_faces(&faces, &s, serde_json::json!({})).unwrap();
        assert_eq!(report.stages[0].domain_sizes.len(), 2);
        let det = LandmarkDetector::new(model).unwrap();
        let test = dataset(40, test_seed);
        let bits: Vec<bool> = test
            .iter()
            .map(|f| det.domain_of(&f.image, &f.bbox).unwrap()[0] == 1)
            .collect();
        let labels: Vec<bool> = test.iter().map(|f| f.yaw > 0.0).collect();
        let acc = two_way_accuracy(&bits, &labels);
        assert!(
            acc >= 0.85,
            "seeds {train_seed}/{test_seed}: yaw-sign accuracy of the sign-correlation domains: {acc}"
        );
    }
}

#[test]
fn saved_model_loads_to_bit_identical_predictions() {
    let s = spec(PartitionKind::Pca, 2);
    let train = dataset(40, 5);
    let faces = crop_all(&train, &s.crop);
    let (model, _) = train_on_faces(&faces, &s, serde_json::json!({"note": "roundtrip"})).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("m.bin");
    write_model(&model, &path, true).unwrap();
    let loaded = read_model(&path).unwrap();
    assert_eq!(loaded, model);
    let (a, b) = (
        LandmarkDetector::new(model).unwrap(),
        LandmarkDetector::load(&path).unwrap(),
    );
    let test = dataset(6, 6);
    for f in &test {
        assert_eq!(
            a.detect_with_history(&f.image, &f.bbox).unwrap(),
            b.detect_with_history(&f.image, &f.bbox).unwrap()
        );
    }
    // f16 weights: a smaller file whose predictions stay within a small fraction of a pixel.
    let half = dir.path().join("h.bin");
    let small = write_model(a.model(), &half, false).unwrap();
    let full = std::fs::metadata(&path).unwrap().len();
    assert!(small < full, "{small} vs {full}");
    let h = LandmarkDetector::load(&half).unwrap();
    for f in &test {
        let (p, q) = (
            a.detect(&f.image, &f.bbox).unwrap(),
            h.detect(&f.image, &f.bbox).unwrap(),
        );
        let worst = p
            .as_flat()
            .iter()
            .zip(q.as_flat())
            .map(|(x, y)| (x - y).abs())
            .fold(0.0f32, f32::max);
        assert!(worst < 0.5, "f16 drift {worst} px");
    }
}

#[test]
fn a_model_file_of_another_kind_is_refused_by_name() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("x.bin");
    facecap::model::file::ModelFileWriter::new("face-model", serde_json::json!({}))
        .write(&path)
        .unwrap();
    let e = LandmarkDetector::load(&path).unwrap_err().to_string();
    assert!(e.contains("face-model") && e.contains("x.bin"), "{e}");
}
