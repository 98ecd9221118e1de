//! A seeded mutation fuzzer for every loader a user hands files to: `.pts`, training config TOML,
//! model file, manifest CSV and the JSON sidecar. It runs inside the normal test suite for a
//! bounded number of cases per loader, starting from the committed corpus in
//! `tests/fuzz_corpus/`. Each case must end in `Ok` or `Err`, never a panic (an abort would end
//! the test binary), and every accepted file must keep the loader's invariants.
//!
//! The counts are fixed and the generator is seeded, so a failure reproduces: the message
//! names the loader, the case and the seed. `FACECAP_FUZZ_CASES` raises the count for a longer
//! local run.

mod drawn_faces;

use facecap::io::manifest::read_manifest;
use facecap::io::pts::{read_pts, MAX_COORDINATE};
use facecap::io::{Dataset, DatasetOptions};
use facecap::model::cascade::read_model;
use facecap::model::file::{DType, ModelFile, ModelFileWriter};
use facecap::runtime::detector::LandmarkDetector;
use facecap::train::config::TrainConfig;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::panic::{catch_unwind, AssertUnwindSafe};
use std::path::{Path, PathBuf};

const SEED: u64 = 0x5EED_F022;

fn corpus(kind: &str) -> Vec<(String, Vec<u8>)> {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/fuzz_corpus")
        .join(kind);
    let mut files: Vec<PathBuf> = std::fs::read_dir(&dir)
        .unwrap()
        .flatten()
        .map(|e| e.path())
        .filter(|p| p.is_file())
        .collect();
    files.sort();
    assert!(!files.is_empty(), "empty corpus {}", dir.display());
    files
        .into_iter()
        .map(|p| {
            (
                p.file_name().unwrap().to_string_lossy().into_owned(),
                std::fs::read(&p).unwrap(),
            )
        })
        .collect()
}

fn cases(default: usize) -> usize {
    std::env::var("FACECAP_FUZZ_CASES")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(default)
}

/// Values that break loaders: huge counts, overflow edges, non-numbers, wrong types.
const TOKENS: [&str; 22] = [
    "99999999999999",
    "18446744073709551615",
    "4611686018427387904",
    "-1",
    "0",
    "1e30",
    "-1e30",
    "1e-45",
    "nan",
    "NaN",
    "inf",
    "-inf",
    "1e7",
    "\"\"",
    "[]",
    "{}",
    "true",
    "\"x\"",
    ",",
    "\n",
    "\"",
    "9223372036854775807",
];

/// One to four random edits: byte flips, deletions, duplications, token splices, truncation.
fn mutate(rng: &mut ChaCha8Rng, input: &[u8]) -> Vec<u8> {
    let mut b = input.to_vec();
    for _ in 0..rng.gen_range(1..=4) {
        let len = b.len();
        match rng.gen_range(0..7) {
            0 if len > 0 => {
                let i = rng.gen_range(0..len);
                b[i] ^= 1 << rng.gen_range(0..8);
            }
            1 if len > 0 => {
                let i = rng.gen_range(0..len);
                let n = rng.gen_range(1..=16.min(len - i));
                b.drain(i..i + n);
            }
            2 if len > 0 => {
                let i = rng.gen_range(0..len);
                let n = rng.gen_range(1..=32.min(len - i));
                let chunk = b[i..i + n].to_vec();
                let at = rng.gen_range(0..=b.len());
                b.splice(at..at, chunk);
            }
            3 | 4 => {
                // Replace a run of digits (a number in text formats) with a token.
                let digits: Vec<usize> = (0..len).filter(|&i| b[i].is_ascii_digit()).collect();
                let tok = TOKENS[rng.gen_range(0..TOKENS.len())].as_bytes();
                if digits.is_empty() {
                    let at = rng.gen_range(0..=len);
                    b.splice(at..at, tok.iter().copied());
                } else {
                    let s = digits[rng.gen_range(0..digits.len())];
                    let mut e = s;
                    while e < b.len() && (b[e].is_ascii_digit() || b[e] == b'.') {
                        e += 1;
                    }
                    b.splice(s..e, tok.iter().copied());
                }
            }
            5 if len > 0 => b.truncate(rng.gen_range(0..len)),
            _ => {
                let at = rng.gen_range(0..=len);
                b.insert(at, rng.gen());
            }
        }
    }
    b
}

/// Runs `case` for `n` mutants of the corpus; panics in a case fail the test with its number.
fn fuzz(loader: &str, n: usize, kind: &str, mut case: impl FnMut(&[u8]) -> bool) {
    let seeds = corpus(kind);
    let mut rng = ChaCha8Rng::seed_from_u64(SEED ^ loader.len() as u64);
    let mut accepted = 0;
    for (name, bytes) in &seeds {
        let ok = catch_unwind(AssertUnwindSafe(|| case(bytes)));
        assert_eq!(
            ok.ok(),
            Some(true),
            "{loader}: corpus file {name} is not accepted"
        );
    }
    for i in 0..n {
        let (_, seed) = &seeds[i % seeds.len()];
        let input = mutate(&mut rng, seed);
        match catch_unwind(AssertUnwindSafe(|| case(&input))) {
            Ok(true) => accepted += 1,
            Ok(false) => {}
            Err(_) => panic!(
                "{loader}: case {i} (seed {SEED:#x}) panicked on input {:?}",
                String::from_utf8_lossy(&input)
            ),
        }
    }
    eprintln!("{loader}: {n} mutated cases, {accepted} accepted, 0 panics");
}

#[test]
fn pts_reader_survives_mutations() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("f.pts");
    fuzz("pts", cases(600), "pts", |bytes| {
        std::fs::write(&path, bytes).unwrap();
        match read_pts(&path) {
            Ok(shape) => {
                let flat = shape.as_flat();
                assert!(flat
                    .iter()
                    .all(|v| v.is_finite() && v.abs() <= MAX_COORDINATE + 1.0));
                assert!(
                    flat.len() <= bytes.len(),
                    "{} points from {} bytes",
                    shape.len(),
                    bytes.len()
                );
                true
            }
            Err(e) => {
                assert!(e.to_string().contains("f.pts"), "{e}");
                false
            }
        }
    });
}

#[test]
fn config_reader_survives_mutations() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("c.toml");
    fuzz("config", cases(500), "config", |bytes| {
        std::fs::write(&path, bytes).unwrap();
        match TrainConfig::read(&path) {
            Ok(cfg) => {
                // Resolving checks every value: it may refuse, but must not panic; a resolved
                // config prints as TOML that reads back to the same config.
                if let Ok(resolved) = cfg.resolve(&path) {
                    let again = TrainConfig::parse(&resolved.to_toml(), &path).unwrap();
                    assert_eq!(again, cfg);
                    assert!(resolved.config.stages >= 1);
                }
                true
            }
            Err(e) => {
                let s = e.to_string();
                assert!(s.contains("c.toml"), "{s}");
                assert!(!s.contains("key `?`"), "a config error names no key: {s}");
                false
            }
        }
    });
}

#[test]
fn manifest_reader_survives_mutations() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("manifest.csv");
    fuzz("manifest", cases(500), "manifest", |bytes| {
        std::fs::write(&path, bytes).unwrap();
        match read_manifest(&path) {
            Ok(entries) => {
                for e in &entries {
                    assert!(!e.image.as_os_str().is_empty());
                    if let Some(b) = e.bbox {
                        assert!(b.is_valid(), "{b:?}");
                    }
                    if let Some(s) = &e.split {
                        assert!(s == "train" || s == "test", "{s}");
                    }
                }
                true
            }
            Err(e) => {
                assert!(e.to_string().contains("manifest.csv"), "{e}");
                false
            }
        }
    });
}

#[test]
fn sidecar_reader_survives_mutations() {
    // A one-image dataset folder: a 48 x 48 PNG, 5-point ground truth and the mutated sidecar.
    let dir = tempfile::tempdir().unwrap();
    let img = image::GrayImage::from_fn(48, 48, |x, y| image::Luma([(x * 5 + y) as u8]));
    img.save(dir.path().join("face.png")).unwrap();
    std::fs::write(
        dir.path().join("face.pts"),
        "version: 1\nn_points: 5\n{\n10 20\n30 20\n20 30\n12 40\n28 40\n}\n",
    )
    .unwrap();
    let json = dir.path().join("face.json");
    fuzz("sidecar", cases(300), "sidecar", |bytes| {
        std::fs::write(&json, bytes).unwrap();
        match Dataset::open(dir.path(), &DatasetOptions::new()) {
            Ok(ds) => {
                let s = &ds.samples[0];
                assert!(s.bbox.is_valid(), "{:?}", s.bbox);
                assert!(s.bbox.x < 48.0 && s.bbox.y < 48.0 && s.bbox.x + s.bbox.width > 0.0);
                assert!(matches!(s.split.as_deref(), None | Some("train") | Some("test")));
                true
            }
            Err(e) => {
                assert!(e.to_string().contains("face"), "{e}");
                false
            }
        }
    });
}

/// Detection on a drawn face must run and give finite points for any accepted model.
fn detects(det: &LandmarkDetector) {
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    let f = drawn_faces::draw(&mut rng, 0.4);
    if let Ok(s) = det.detect(&f.image, &f.bbox) {
        assert_eq!(s.len(), det.model().scheme.n_points);
    }
}

#[test]
fn model_reader_survives_byte_mutations() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("m.bin");
    let mut rng = ChaCha8Rng::seed_from_u64(SEED);
    fuzz("model bytes", cases(200), "model", |bytes| {
        let mut b = bytes.to_vec();
        // Most mutants get a fresh checksum, so the structure behind it is what is tested.
        if b.len() > 4 && rng.gen_bool(0.8) {
            let n = b.len() - 4;
            let crc = crc32fast::hash(&b[..n]);
            b[n..].copy_from_slice(&crc.to_le_bytes());
        }
        std::fs::write(&path, &b).unwrap();
        match read_model(&path) {
            Ok(model) => {
                assert!(model.crop.check().is_ok() && model.hog.check().is_ok());
                assert!(model.scheme.check().is_ok());
                if let Ok(det) = LandmarkDetector::new(model) {
                    detects(&det);
                }
                true
            }
            Err(e) => {
                assert!(e.to_string().contains("m.bin"), "{e}");
                false
            }
        }
    });
}

/// Every leaf of a JSON value, as a path of keys and indices.
fn leaves(v: &serde_json::Value, at: &mut Vec<serde_json::Value>, out: &mut Vec<Vec<serde_json::Value>>) {
    match v {
        serde_json::Value::Object(m) => {
            for (k, x) in m {
                at.push(serde_json::json!(k));
                leaves(x, at, out);
                at.pop();
            }
        }
        serde_json::Value::Array(a) => {
            for (i, x) in a.iter().enumerate() {
                at.push(serde_json::json!(i));
                leaves(x, at, out);
                at.pop();
            }
        }
        _ => out.push(at.clone()),
    }
}

#[test]
fn model_reader_survives_metadata_mutations() {
    // Edits of the checksummed metadata (what a checksum cannot catch) with the arrays kept.
    let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fuzz_corpus/model/gsdm-sc-9pt.bin");
    let file = ModelFile::read(&src).unwrap();
    let arrays: Vec<(String, DType, Vec<usize>, Vec<f32>)> = file
        .names()
        .into_iter()
        .map(|n| {
            let (dtype, _) = file.info(n).unwrap();
            let (dims, v) = file.array_f32(n).unwrap();
            (n.to_string(), dtype, dims, v)
        })
        .collect();
    let mut paths = vec![];
    leaves(
        &file.metadata()["layout"],
        &mut vec![serde_json::json!("layout")],
        &mut paths,
    );
    let replacements = [
        serde_json::json!(1e7),
        serde_json::json!(-1),
        serde_json::json!(0),
        serde_json::json!(70),
        serde_json::json!(u64::MAX),
        serde_json::json!(1e300),
        serde_json::json!("pca"),
        serde_json::json!(null),
        serde_json::json!(true),
        serde_json::json!([]),
    ];
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("meta.bin");
    let mut rng = ChaCha8Rng::seed_from_u64(SEED + 1);
    let n = cases(600);
    let mut accepted = 0;
    for i in 0..n {
        let mut meta = file.metadata().clone();
        for _ in 0..rng.gen_range(1..=2) {
            let p = &paths[rng.gen_range(0..paths.len())];
            let mut v = &mut meta;
            for k in p {
                v = match k {
                    serde_json::Value::String(s) => &mut v[s.as_str()],
                    other => &mut v[other.as_u64().unwrap() as usize],
                };
            }
            *v = replacements[rng.gen_range(0..replacements.len())].clone();
        }
        // Mostly the true kind, so the metadata edit is what is tested; sometimes a relabel.
        let kind = if rng.gen_bool(0.9) {
            "gsdm-sc"
        } else {
            ["sdm", "gsdm-pca"][rng.gen_range(0..2)]
        };
        let mut w = ModelFileWriter::new(kind, meta);
        for (name, dtype, dims, v) in &arrays {
            match dtype {
                DType::F16 => w.add_f16(name, dims, v).unwrap(),
                _ => w.add_f32(name, dims, v).unwrap(),
            };
        }
        std::fs::write(&path, w.to_bytes().unwrap()).unwrap();
        let r = catch_unwind(AssertUnwindSafe(|| match read_model(&path) {
            Ok(model) => {
                assert!(model.crop.check().is_ok() && model.hog.check().is_ok());
                assert!(model.scheme.check().is_ok());
                if let Ok(det) = LandmarkDetector::new(model) {
                    detects(&det);
                }
                true
            }
            Err(e) => {
                assert!(e.to_string().contains("meta.bin"), "{e}");
                false
            }
        }));
        match r {
            Ok(true) => accepted += 1,
            Ok(false) => {}
            Err(_) => panic!("model metadata: case {i} (seed {SEED:#x}) panicked"),
        }
    }
    eprintln!("model metadata: {n} mutated cases, {accepted} accepted, 0 panics");
}
