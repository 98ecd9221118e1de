//! The real facesynth binary: a tiny dataset that facecap's own loader reads back with its
//! ground truth, a contact sheet, and a config error that names the key.

use facecap::io::{Dataset, DatasetOptions, SplitFilter};
use std::path::Path;
use std::process::{Command, Output};

fn facesynth(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_facesynth"))
        .args(args)
        .output()
        .expect("facesynth runs")
}

fn config(name: &str) -> String {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../configs")
        .join(name)
        .display()
        .to_string()
}

#[test]
fn dataset_and_sheet_round_trip_through_the_loader() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("synth");
    let out_s = out.display().to_string();
    let run = facesynth(&[
        "dataset",
        "--config",
        &config("synth-small.toml"),
        "--count",
        "6",
        "--size",
        "128",
        "--seed",
        "3",
        "--out",
        &out_s,
        "--quiet",
    ]);
    assert!(run.status.success(), "{}", String::from_utf8_lossy(&run.stderr));

    let all = Dataset::open(&out, &DatasetOptions::default()).unwrap();
    assert_eq!(all.len(), 6);
    assert_eq!(all.n_points(), 68);
    let test = Dataset::open(
        &out,
        &DatasetOptions {
            split: SplitFilter::Test,
            ..DatasetOptions::default()
        },
    )
    .unwrap();
    assert!(
        !test.is_empty() && test.len() < 6,
        "test split has {} faces",
        test.len()
    );
    for s in &all.samples {
        // Boxes come from the JSON sidecars, not derived, and hold most of the face.
        let b = s.bbox;
        assert!(b.is_valid() && b.x < 128.0 && b.y < 128.0, "{}: {b:?}", s.key);
        let inside = s
            .shape
            .points()
            .filter(|p| p[0] >= b.x - 0.5 * b.width && p[0] <= b.x + 1.5 * b.width)
            .count();
        assert!(inside >= 60, "{}: {inside} of 68 points near the box", s.key);
        // The sidecar carries the 3D ground truth: pose in the configured range, 68 visibilities.
        let meta = s.meta.as_ref().expect("sidecar JSON");
        let yaw = meta["params"]["yaw"].as_f64().expect("params.yaw");
        assert!((-75.0..=75.0).contains(&yaw), "{}: yaw {yaw}", s.key);
        assert_eq!(meta["visible"].as_array().map(Vec::len), Some(68), "{}", s.key);
        assert!(
            s.subsets.iter().any(|t| t == "full"),
            "{}: {:?}",
            s.key,
            s.subsets
        );
    }

    let sheet = dir.path().join("sheet.png");
    let run = facesynth(&[
        "sheet",
        "--dataset",
        &out_s,
        "--out",
        &sheet.display().to_string(),
    ]);
    assert!(run.status.success(), "{}", String::from_utf8_lossy(&run.stderr));
    let img = image::open(&sheet).unwrap();
    assert!(img.width() >= 128 && img.height() >= 128);
}

#[test]
fn an_unknown_config_key_fails_before_any_image_is_written() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = dir.path().join("bad.toml");
    std::fs::write(&cfg, "[dataset]\ntrain = 2\ntest = 1\nsizee = 64\n").unwrap();
    let out = dir.path().join("never");
    let run = facesynth(&[
        "dataset",
        "--config",
        &cfg.display().to_string(),
        "--out",
        &out.display().to_string(),
    ]);
    assert!(!run.status.success());
    let err = String::from_utf8_lossy(&run.stderr);
    assert!(err.contains("sizee") && err.contains("bad.toml"), "{err}");
    assert!(!out.exists(), "no output folder for a rejected config");
}

#[test]
fn the_sheet_reads_jpeg_folders_like_real_300w_sets() {
    let dir = tempfile::tempdir().unwrap();
    let real = dir.path().join("real");
    std::fs::create_dir(&real).unwrap();
    // Two "photos": a bright and a dark square, with 68 landmarks on a grid in the middle.
    for (k, level) in [(0u8, 230u8), (1, 20)] {
        let img = image::RgbImage::from_pixel(120, 100, image::Rgb([level, level, level]));
        img.save(real.join(format!("image_{k}.jpg"))).unwrap();
        let pts: Vec<[f32; 2]> = (0..68)
            .map(|i| [30.0 + (i % 9) as f32 * 7.0, 20.0 + (i / 9) as f32 * 7.0])
            .collect();
        facecap::io::pts::write_pts(
            real.join(format!("image_{k}.pts")),
            &facecap::Shape::from_points(&pts),
        )
        .unwrap();
    }
    let sheet = dir.path().join("sheet.png");
    let run = facesynth(&[
        "sheet",
        "--dataset",
        &real.display().to_string(),
        "--n",
        "2",
        "--cols",
        "2",
        "--cell",
        "64",
        "--out",
        &sheet.display().to_string(),
    ]);
    assert!(run.status.success(), "{}", String::from_utf8_lossy(&run.stderr));
    let img = image::open(&sheet).unwrap().into_rgb8();
    assert!(img.width() >= 128 && img.height() >= 64);
    // Both tiles came from the photos: one bright, one dark (the landmarks cover a small part).
    let mean = |x0: u32| {
        let px: Vec<u32> = (8..56)
            .flat_map(|y| (x0 + 4..x0 + 12).map(move |x| (x, y)))
            .map(|(x, y)| img.get_pixel(x, y).0[0] as u32)
            .collect();
        px.iter().sum::<u32>() / px.len() as u32
    };
    let (a, b) = (mean(0), mean(img.width() / 2));
    assert!(a.max(b) > 180 && a.min(b) < 60, "tile means {a} and {b}");
    // A folder without annotated images names the formats it looked for.
    let empty = dir.path().join("empty");
    std::fs::create_dir(&empty).unwrap();
    let run = facesynth(&[
        "sheet",
        "--dataset",
        &empty.display().to_string(),
        "--out",
        "x.png",
    ]);
    let err = String::from_utf8_lossy(&run.stderr);
    assert!(
        !run.status.success() && err.contains("jpg") && err.contains("empty"),
        "{err}"
    );
}
