//! Model files whose checksum is right but whose content is not: each edit below used to be
//! trusted (or, for NaN weights, refused without naming the file), and is now refused by the one
//! validation step (src/model/validate.rs) with an error naming the file.
//!
//! The model is `tests/fuzz_corpus/model/gsdm-sc-9pt.bin`, a 2-stage GSDM-SC cascade on the
//! 9-point drawn faces (regenerate with `cargo test --release --test model_validate -- --ignored`).

mod drawn_faces;

use facecap::features::FaceCrop;
use facecap::model::cascade::{read_model, write_model};
use facecap::model::file::{DType, ModelFile, ModelFileWriter};
use facecap::runtime::detector::LandmarkDetector;
use serde_json::{json, Value};
use std::path::{Path, PathBuf};

fn corpus_model() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fuzz_corpus/model/gsdm-sc-9pt.bin")
}

#[test]
#[ignore = "regenerates the committed corpus model"]
fn regenerate_corpus_model() {
    use facecap::features::HogParams;
    use facecap::train::cascade::CascadeParams;
    use facecap::train::data::{CropFace, CropImage};
    use facecap::train::partition::{PartitionKind, PartitionParams};
    use facecap::train::perturb::PerturbParams;
    use facecap::train::pipeline::{train_on_faces, PipelineSpec};
    use facecap::train::ridge::RidgeParams;
    use rand::SeedableRng;
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
    let crop = FaceCrop {
        margin: 1.8,
        face_size: 32.0,
    };
    let faces: Vec<CropFace> = (0..30)
        .map(|i| {
            let f = drawn_faces::draw(&mut rng, if i % 2 == 0 { 0.6 } else { -0.6 });
            let (data, t) = crop.sample(&f.image, &f.bbox);
            CropFace {
                image: CropImage::from_gray(crop.side(), crop.side(), data).unwrap(),
                truth: f.truth.transformed(&t),
                bbox: facecap::features::transform_box(&f.bbox, &t),
                mirrored: false,
                source: i,
            }
        })
        .collect();
    let spec = PipelineSpec {
        scheme: facecap::LandmarkScheme::generic(9),
        hog: HogParams::new().canonical_face_size(32.0).scales(vec![1.0]),
        crop,
        cascade: CascadeParams {
            stages: 2,
            partition: PartitionParams {
                kind: PartitionKind::SignCorrelation,
                min_domain_samples: 10,
                ..PartitionParams::default()
            },
            ridge: RidgeParams::new().lambda(0.05),
            feature_components: 12,
            pca_samples: 100,
            ..CascadeParams::default()
        }
        .check()
        .unwrap(),
        perturb: PerturbParams {
            count: 3,
            ..PerturbParams::default()
        },
    };
    let (model, _) = train_on_faces(&faces, &spec, json!({"note": "fuzz corpus"})).unwrap();
    write_model(&model, &corpus_model(), false).unwrap();
}

/// One stored array: name, dtype, dims, values.
type Array = (String, DType, Vec<usize>, Vec<f32>);

/// The corpus file's arrays.
fn arrays(file: &ModelFile) -> Vec<Array> {
    file.names()
        .into_iter()
        .map(|n| {
            let (dtype, _) = file.info(n).unwrap();
            let (dims, v) = file.array_f32(n).unwrap();
            (n.to_string(), dtype, dims, v)
        })
        .collect()
}

/// A valid container (right checksum) holding the edited kind, metadata and arrays.
fn rebuild(kind: &str, meta: &Value, arrays: &[Array]) -> Vec<u8> {
    let mut w = ModelFileWriter::new(kind, meta.clone());
    for (name, dtype, dims, v) in arrays {
        match dtype {
            DType::F16 => w.add_f16(name, dims, v).unwrap(),
            _ => w.add_f32(name, dims, v).unwrap(),
        };
    }
    w.to_bytes().unwrap()
}

/// Writes `bytes` as `edited.bin` and returns the cascade reader's error.
fn refused(bytes: &[u8]) -> String {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("edited.bin");
    std::fs::write(&path, bytes).unwrap();
    let e = read_model(&path)
        .expect_err("an edited model was accepted")
        .to_string();
    assert!(e.contains("edited.bin"), "the error does not name the file: {e}");
    e
}

fn original() -> (ModelFile, Value, Vec<Array>) {
    let file = ModelFile::read(&corpus_model()).unwrap();
    let meta = file.metadata().clone();
    let a = arrays(&file);
    (file, meta, a)
}

#[test]
fn the_corpus_model_is_valid_and_detects() {
    let (file, meta, a) = original();
    assert_eq!(file.kind(), "gsdm-sc");
    assert_eq!(meta["layout"]["stages"].as_array().unwrap().len(), 2);
    // Rebuilding without edits stays valid, so each refusal below is the edit's doing.
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("same.bin");
    std::fs::write(&path, rebuild(file.kind(), &meta, &a)).unwrap();
    let det = LandmarkDetector::load(&path).unwrap();
    let mut rng = <rand_chacha::ChaCha8Rng as rand::SeedableRng>::seed_from_u64(9);
    let face = drawn_faces::draw(&mut rng, 0.5);
    let s = det.detect(&face.image, &face.bbox).unwrap();
    assert_eq!(s.len(), 9);
    assert!(s.as_flat().iter().all(|v| v.is_finite()));
}

#[test]
fn a_huge_crop_in_the_metadata_is_refused_before_inference() {
    // crop.face_size = 1e7 used to abort prediction on a 1.6 PB allocation.
    let (file, mut meta, a) = original();
    meta["layout"]["crop"]["face_size"] = json!(1e7);
    let e = refused(&rebuild(file.kind(), &meta, &a));
    assert!(e.contains("crop.face_size"), "{e}");
    let (file, mut meta, a) = original();
    meta["layout"]["hog"]["cell_size"] = json!(0);
    assert!(refused(&rebuild(file.kind(), &meta, &a)).contains("hog"));
}

#[test]
fn a_layout_listing_one_of_two_stages_is_refused() {
    let (file, mut meta, a) = original();
    meta["layout"]["stages"].as_array_mut().unwrap().pop();
    let e = refused(&rebuild(file.kind(), &meta, &a));
    assert!(
        e.contains("stage1") && e.contains("not part of the layout"),
        "{e}"
    );
}

#[test]
fn a_relabelled_kind_is_refused() {
    let (_, meta, a) = original();
    for kind in ["sdm", "gsdm-pca"] {
        let e = refused(&rebuild(kind, &meta, &a));
        assert!(
            e.contains(&format!("kind `{kind}`")) && e.contains("sign-correlation"),
            "{e}"
        );
    }
}

#[test]
fn reshaped_dimensions_are_refused() {
    let (file, meta, mut a) = original();
    let w = a.iter_mut().find(|x| x.0 == "stage0.global.w").unwrap();
    w.2.reverse();
    let e = refused(&rebuild(file.kind(), &meta, &a));
    assert!(e.contains("stage0.global.w") && e.contains("shape"), "{e}");
}

#[test]
fn a_misspelled_scheme_key_or_a_group_past_the_points_is_refused() {
    let (file, mut meta, a) = original();
    let scheme = meta["layout"]["scheme"].as_object_mut().unwrap();
    let v = scheme.remove("left_eye").unwrap();
    scheme.insert("left_eyes".into(), v);
    assert!(refused(&rebuild(file.kind(), &meta, &a)).contains("left_eyes"));
    let (file, mut meta, a) = original();
    meta["layout"]["scheme"]["groups"][0]["end"] = json!(12);
    let e = refused(&rebuild(file.kind(), &meta, &a));
    assert!(e.contains("0..12") && e.contains("0..9"), "{e}");
}

#[test]
fn non_zero_reserved_bytes_are_refused() {
    let bytes = std::fs::read(corpus_model()).unwrap();
    let reseal = |b: &mut Vec<u8>| {
        let n = b.len() - 4;
        let crc = crc32fast::hash(&b[..n]);
        b[n..].copy_from_slice(&crc.to_le_bytes());
    };
    // Byte 23 pads the 7-byte kind `gsdm-sc` (bytes 16..23) to 24.
    let mut b = bytes.clone();
    assert_eq!(b[23], 0);
    b[23] = 0x5a;
    reseal(&mut b);
    assert!(refused(&b).contains("reserved"));
    // The two reserved bytes after the first array's dtype and rank.
    let meta_len = u64::from_le_bytes(b[24..32].try_into().unwrap()) as usize;
    let first = (32 + meta_len).div_ceil(8) * 8 + 8;
    let mut b = bytes;
    b[first + 6] = 1;
    reseal(&mut b);
    assert!(refused(&b).contains("reserved bytes"));
}

#[test]
fn a_nan_weight_is_refused_naming_file_and_array() {
    let (file, meta, mut a) = original();
    let b = a.iter_mut().find(|x| x.0 == "stage1.global.b").unwrap();
    b.3[2] = f32::NAN;
    let e = refused(&rebuild(file.kind(), &meta, &a));
    assert!(e.contains("stage1.global.b") && e.contains("element 2"), "{e}");
    let (file, meta, mut a) = original();
    let w = a.iter_mut().find(|x| x.0 == "stage0.global.w").unwrap();
    assert_eq!(w.1, DType::F16);
    w.3[0] = f32::INFINITY;
    assert!(refused(&rebuild(file.kind(), &meta, &a)).contains("stage0.global.w"));
}

#[test]
fn an_interrupted_model_write_leaves_nothing_on_the_next_write() {
    // A killed writer leaves `.<name>.tmp<PID>`; the next write of that path removes it.
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("big.bin");
    let stale = dir.path().join(".big.bin.tmp4194305");
    std::fs::write(&stale, vec![7u8; 4096]).unwrap();
    let model = read_model(&corpus_model()).unwrap();
    write_model(&model, &path, false).unwrap();
    assert!(!stale.exists());
    let names: Vec<_> = std::fs::read_dir(dir.path())
        .unwrap()
        .flatten()
        .map(|e| e.file_name())
        .collect();
    assert_eq!(names, vec![std::ffi::OsString::from("big.bin")]);
    assert_eq!(read_model(&path).unwrap(), model);
}
