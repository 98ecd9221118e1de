//! The model-file container: round trips, the documented byte layout, and refusal of every
//! kind of damage with an error (never a panic, never a huge allocation).

use facecap::model::file::{DType, ModelFile, ModelFileWriter, FORMAT_VERSION, MAGIC};
use facecap::Error;
use serde_json::json;
use std::path::Path;

fn small_writer() -> ModelFileWriter {
    let mut w = ModelFileWriter::new("gsdm", json!({"stages": 2, "scheme": "ibug68"}));
    w.add_f32("mean_shape", &[2, 3], &[1.0, -2.5, 3.25, 0.0, 1e-30, -7.0])
        .unwrap()
        .add_f16("W0", &[3], &[0.5, -1.0, 0.333])
        .unwrap()
        .add_u32("labels", &[2, 2], &[0, 1, 7, u32::MAX])
        .unwrap()
        .add_u8("flags", &[3], &[1, 2, 255])
        .unwrap();
    w
}

fn read(bytes: Vec<u8>) -> facecap::Result<ModelFile> {
    ModelFile::from_bytes(bytes, Path::new("test.fcm"))
}

fn message(e: Error) -> String {
    match e {
        Error::ModelFile { msg, .. } => msg,
        other => panic!("expected Error::ModelFile, got {other:?}"),
    }
}

/// Recompute the trailing CRC after deliberately editing a file (to reach the checks behind it).
fn reseal(bytes: &mut [u8]) {
    let n = bytes.len() - 4;
    let crc = crc32fast::hash(&bytes[..n]);
    bytes[n..].copy_from_slice(&crc.to_le_bytes());
}

#[test]
fn round_trip_through_a_file() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("m.fcm");
    let values = [
        0.1f32,
        -0.0,
        f32::INFINITY,
        f32::MIN_POSITIVE / 4.0,
        123456.78,
        -3.5e-7,
    ];
    let f16_values: Vec<f32> = (0..50).map(|i| (i as f32 - 25.0) * 0.37).collect();
    let mut w = ModelFileWriter::new("sdm", json!({"config": {"alpha": 0.5}, "n": [1, 2]}));
    w.add_f32("a", &[2, 3], &values).unwrap();
    w.add_f16("h", &[5, 10], &f16_values).unwrap();
    w.add_u32("scalar", &[], &[42]).unwrap();
    w.add_f32("empty", &[0, 4], &[]).unwrap();
    w.write(&path).unwrap();
    // Written through a temporary name: nothing but the model is left in the folder.
    let names: Vec<_> = std::fs::read_dir(dir.path())
        .unwrap()
        .map(|e| e.unwrap().file_name())
        .collect();
    assert_eq!(names, vec![std::ffi::OsString::from("m.fcm")]);

    let m = ModelFile::read(&path).unwrap();
    assert_eq!(m.kind(), "sdm");
    assert_eq!(m.version(), FORMAT_VERSION);
    assert_eq!(m.metadata(), &json!({"config": {"alpha": 0.5}, "n": [1, 2]}));
    assert_eq!(m.names(), vec!["a", "h", "scalar", "empty"]);
    let (shape, a) = m.array_f32("a").unwrap();
    assert_eq!(shape, vec![2, 3]);
    // f32 is bit-exact (including -0 and subnormals).
    for (x, y) in a.iter().zip(&values) {
        assert_eq!(x.to_bits(), y.to_bits());
    }
    let (shape, h) = m.array_f32("h").unwrap();
    assert_eq!(shape, vec![5, 10]);
    for (x, y) in h.iter().zip(&f16_values) {
        // f16 has an 11-bit significand: relative error <= 2^-11.
        assert!((x - y).abs() <= y.abs() * 4.9e-4 + 1e-7, "{x} vs {y}");
    }
    assert_eq!(m.info("h"), Some((DType::F16, &[5usize, 10][..])));
    assert_eq!(m.array_u32("scalar").unwrap(), (vec![], vec![42]));
    assert_eq!(m.array_f32("empty").unwrap(), (vec![0, 4], vec![]));

    // Overwriting an existing model works the same way.
    small_writer().write(&path).unwrap();
    assert_eq!(ModelFile::read(&path).unwrap().kind(), "gsdm");
}

#[test]
fn layout_is_as_documented_in_docs_model_format_md() {
    let mut w = ModelFileWriter::new("sdm", json!({"a": 1}));
    w.add_u32("ix", &[2], &[5, 6]).unwrap();
    let b = w.to_bytes().unwrap();
    let u32_at = |o: usize| u32::from_le_bytes(b[o..o + 4].try_into().unwrap());
    let u64_at = |o: usize| u64::from_le_bytes(b[o..o + 8].try_into().unwrap());
    assert_eq!(&b[0..8], &MAGIC);
    assert_eq!(u32_at(8), 1);
    assert_eq!(u32_at(12), 3);
    assert_eq!(&b[16..19], b"sdm");
    assert_eq!(&b[19..24], &[0; 5]); // kind padded to 8
    assert_eq!(u64_at(24), 7);
    assert_eq!(&b[32..39], br#"{"a":1}"#);
    assert_eq!(b[39], 0);
    assert_eq!(u64_at(40), 1); // one array
    assert_eq!(u32_at(48), 2); // name length
    assert_eq!(b[52], 2); // dtype u32
    assert_eq!(b[53], 1); // ndim
    assert_eq!(&b[54..56], &[0, 0]);
    assert_eq!(&b[56..58], b"ix");
    assert_eq!(u64_at(64), 2); // dims[0]
    assert_eq!(u64_at(72), 8); // data bytes
    assert_eq!(u32_at(80), 5);
    assert_eq!(u32_at(84), 6);
    assert_eq!(b.len(), 92);
    assert_eq!(u32_at(88), crc32fast::hash(&b[..88]));
}

#[test]
fn every_truncation_is_an_error() {
    let bytes = small_writer().to_bytes().unwrap();
    assert!(read(bytes.clone()).is_ok());
    for n in 0..bytes.len() {
        let e = read(bytes[..n].to_vec());
        assert!(e.is_err(), "prefix of {n} bytes was accepted");
        let _ = message(e.unwrap_err());
    }
}

#[test]
fn every_flipped_byte_is_caught() {
    let bytes = small_writer().to_bytes().unwrap();
    for i in 0..bytes.len() {
        let mut b = bytes.clone();
        b[i] ^= 0x20;
        let msg = message(read(b).unwrap_err());
        if i < MAGIC.len() {
            assert!(msg.contains("not a facecap model file"), "byte {i}: {msg}");
        } else {
            assert!(msg.contains("checksum"), "byte {i}: {msg}");
        }
    }
}

#[test]
fn wrong_magic_and_wrong_version() {
    let msg = message(read(b"PK\x03\x04 this is a zip file, not a model".to_vec()).unwrap_err());
    assert!(msg.contains("not a facecap model file"), "{msg}");

    let mut b = small_writer().to_bytes().unwrap();
    b[8..12].copy_from_slice(&7u32.to_le_bytes());
    reseal(&mut b);
    let msg = message(read(b).unwrap_err());
    assert!(
        msg.contains("version 7") && msg.contains("reads version 1"),
        "{msg}"
    );
}

#[test]
fn a_missing_or_mistyped_array_is_named() {
    let m = read(small_writer().to_bytes().unwrap()).unwrap();
    let msg = message(m.array_f32("W7").unwrap_err());
    assert!(msg.contains("`W7`") && msg.contains("mean_shape"), "{msg}");
    let msg = message(m.array_u32("mean_shape").unwrap_err());
    assert!(msg.contains("`mean_shape` is f32"), "{msg}");
    let msg = message(m.array_f32("labels").unwrap_err());
    assert!(msg.contains("`labels` is u32"), "{msg}");
    assert!(m.expect_kind("gsdm").is_ok());
    let msg = message(m.expect_kind("face-model").unwrap_err());
    assert!(msg.contains("`gsdm`") && msg.contains("`face-model`"), "{msg}");
}

#[test]
fn corrupted_lengths_behind_a_valid_checksum_are_refused_without_allocating() {
    let good = small_writer().to_bytes().unwrap();
    // Offsets for kind "gsdm": kind length at 12, metadata length at 24.
    let meta_len = u64::from_le_bytes(good[24..32].try_into().unwrap()) as usize;
    let count_at = 32 + meta_len.div_ceil(8) * 8;
    let first_dims_at = count_at + 8 + 8 + 16; // record head, "mean_shape" padded to 16
    let cases: Vec<(usize, Vec<u8>, &str)> = vec![
        (12, 1_000_000u32.to_le_bytes().to_vec(), "kind length"),
        (24, u64::MAX.to_le_bytes().to_vec(), "metadata length"),
        (count_at, (u64::MAX / 2).to_le_bytes().to_vec(), "array count"),
        (count_at + 8, u32::MAX.to_le_bytes().to_vec(), "name length"),
        (count_at + 12, vec![9], "dtype"),
        (count_at + 13, vec![200], "dimensions"),
        (first_dims_at, (1u64 << 62).to_le_bytes().to_vec(), "mean_shape"),
        (
            first_dims_at + 16,
            (1u64 << 40).to_le_bytes().to_vec(),
            "byte length",
        ),
        (32, b"{not json".to_vec(), "JSON"),
    ];
    for (at, patch, expect) in cases {
        let mut b = good.clone();
        b[at..at + patch.len()].copy_from_slice(&patch);
        reseal(&mut b);
        let msg = message(read(b).unwrap_err());
        assert!(msg.contains(expect), "patch at {at}: {msg}");
    }
    // Extra bytes between the last array and the checksum.
    let mut b = good.clone();
    b.splice(good.len() - 4..good.len() - 4, [0u8; 8]);
    reseal(&mut b);
    assert!(message(read(b).unwrap_err()).contains("unexpected bytes"));
}

#[test]
fn writer_refuses_inconsistent_arrays() {
    let mut w = ModelFileWriter::new("sdm", json!(null));
    assert!(matches!(
        w.add_f32("a", &[2, 2], &[1.0; 3]),
        Err(Error::Dimension {
            expected: 4,
            got: 3,
            ..
        })
    ));
    w.add_f32("a", &[1], &[1.0]).unwrap();
    assert!(w.add_u32("a", &[1], &[1]).is_err());
    assert!(w.add_u8("", &[0], &[]).is_err());
    assert!(ModelFileWriter::new("", json!({})).to_bytes().is_err());
    // Unreadable paths are I/O errors naming the path.
    let e = ModelFile::read(Path::new("/nonexistent/dir/m.fcm")).unwrap_err();
    assert!(e.to_string().contains("/nonexistent/dir/m.fcm"));
}
