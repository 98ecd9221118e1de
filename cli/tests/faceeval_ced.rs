//! The real faceeval binary on a tiny dataset.

use facecap::io::write_pts;
use facecap::Shape;
use std::path::Path;
use std::process::{Command, Output};

fn faceeval(args: &[&str], cwd: &Path) -> Output {
    Command::new(env!("CARGO_BIN_EXE_faceeval"))
        .args(args)
        .current_dir(cwd)
        .output()
        .expect("faceeval runs")
}

/// Five-point faces with eye centres 20 px apart.
fn face(k: usize) -> Shape {
    let o = 5.0 * k as f32;
    Shape::from_points(&[
        [o + 10.0, 10.0],
        [o + 30.0, 10.0],
        [o + 20.0, 20.0],
        [o + 12.0, 28.0],
        [o + 28.0, 28.0],
    ])
}

fn offset(s: &Shape, dx: f32) -> Shape {
    Shape::from_points(&s.points().map(|p| [p[0] + dx, p[1]]).collect::<Vec<_>>())
}

/// `data/testset/img{0..3}.png` with ground truth, and predictions `good` (shift 1 px, all),
/// `partial` (shift 4 px, img3 missing).
fn setup(root: &Path) {
    for k in 0..4 {
        let img = root.join(format!("data/testset/img{k}.png"));
        std::fs::create_dir_all(img.parent().unwrap()).unwrap();
        image::GrayImage::new(64, 64).save(&img).unwrap();
        write_pts(img.with_extension("pts"), &face(k)).unwrap();
        std::fs::create_dir_all(root.join("good")).unwrap();
        std::fs::create_dir_all(root.join("partial")).unwrap();
        write_pts(root.join(format!("good/img{k}.pts")), &offset(&face(k), 1.0)).unwrap();
        if k < 3 {
            write_pts(root.join(format!("partial/img{k}.pts")), &offset(&face(k), 4.0)).unwrap();
        }
    }
}

#[test]
fn ced_scores_methods_and_writes_the_report() {
    let dir = tempfile::tempdir().unwrap();
    let r = dir.path();
    setup(r);
    let out = faceeval(
        &[
            "ced",
            "--dataset",
            "data",
            "--split",
            "test",
            "--pred",
            "good=good",
            "--pred",
            "partial=partial",
            "--out",
            "out",
            "--quiet",
        ],
        r,
    );
    let stdout = String::from_utf8_lossy(&out.stdout);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{stderr}");
    // good: 1/20 = 5.00 %; partial: 4/20 = 20 % on 3 images, all 4 failures.
    assert!(stdout.contains("| good    |         5.00 |           5.00 |        0.00 |             0.00 |   0.3750 |      4 |       0 |"), "{stdout}");
    assert!(stdout.contains("| partial |        20.00 |          20.00 |        0.00 |           100.00 |   0.0000 |      4 |       1 |"), "{stdout}");
    assert!(stderr.contains("1 of 4 images have no prediction"), "{stderr}");
    for f in [
        "ced.png",
        "ced.svg",
        "table_all.md",
        "table_all.csv",
        "per_image.csv",
        "summary.md",
    ] {
        assert!(r.join("out").join(f).is_file(), "{f}");
    }
    // A seeded hold-out of half the images scores exactly those two (same split as the library's).
    let out = faceeval(
        &[
            "ced",
            "--dataset",
            "data",
            "--holdout-fraction",
            "0.5",
            "--seed",
            "3",
            "--pred",
            "good=good",
            "--out",
            "h",
            "--quiet",
        ],
        r,
    );
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let ds = facecap::io::Dataset::open(r.join("data"), &Default::default()).unwrap();
    let (_, held) = ds.split_seeded(0.5, 3).unwrap();
    let per_image = std::fs::read_to_string(r.join("h/per_image.csv")).unwrap();
    let keys: Vec<&str> = per_image
        .lines()
        .skip(1)
        .map(|l| l.split(',').next().unwrap())
        .collect();
    let expect: Vec<&str> = held.iter().map(|&i| ds.samples[i].key.as_str()).collect();
    assert_eq!(keys, expect);
    let summary = std::fs::read_to_string(r.join("out/summary.md")).unwrap();
    assert!(
        summary.contains("`partial`: 1 missing: testset/img3"),
        "{summary}"
    );
}

#[test]
fn bad_inputs_fail_with_the_file_named() {
    let dir = tempfile::tempdir().unwrap();
    let r = dir.path();
    setup(r);
    write_pts(r.join("good/img2.pts"), &Shape::zeros(4)).unwrap();
    let out = faceeval(
        &["ced", "--dataset", "data", "--pred", "good=good", "--out", "out"],
        r,
    );
    assert!(!out.status.success());
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        stderr.contains("img2.pts") && stderr.contains("4 points"),
        "{stderr}"
    );

    // inter-ocular needs eye corners, which a 5-point scheme lacks.
    let out = faceeval(
        &[
            "ced",
            "--dataset",
            "data",
            "--pred",
            "p=partial",
            "--norm",
            "inter-ocular",
            "--out",
            "o",
        ],
        r,
    );
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("bbox"));

    std::fs::remove_file(r.join("data/testset/img1.pts")).unwrap();
    let out = faceeval(
        &["ced", "--dataset", "data", "--pred", "p=partial", "--out", "o"],
        r,
    );
    assert!(!out.status.success());
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        stderr.contains("img1") && stderr.contains("no ground truth"),
        "{stderr}"
    );

    let out = faceeval(
        &[
            "ced",
            "--dataset",
            "data",
            "--split",
            "test",
            "--holdout-fraction",
            "0.5",
            "--pred",
            "p=partial",
            "--out",
            "o",
        ],
        r,
    );
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("whole dataset"));

    let out = faceeval(&["ced", "--dataset", "data", "--pred", "nodir", "--out", "o"], r);
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("NAME=DIR"));
}

#[test]
fn report_runs_a_config_into_reports_name() {
    let dir = tempfile::tempdir().unwrap();
    let r = dir.path();
    setup(r);
    std::fs::create_dir_all(r.join("cfg")).unwrap();
    std::fs::write(
        r.join("cfg/bench.toml"),
        "name = \"tiny\"\ndataset = \"../data\"\nnorm = \"bbox\"\nthreshold = 0.1\n\n[[method]]\nname = \"good\"\npred = \"../good\"\n",
    )
    .unwrap();
    let out = faceeval(&["report", "--config", "cfg/bench.toml", "--quiet"], r);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    assert!(r.join("reports/tiny/summary.md").is_file());
    let csv = std::fs::read_to_string(r.join("reports/tiny/table_all.csv")).unwrap();
    // bbox diagonal of each face: hypot(20, 18); NME = 1 / that.
    let expect = 100.0 * (1.0f64 / 20.0f64.hypot(18.0));
    let mean: f64 = csv
        .lines()
        .nth(1)
        .unwrap()
        .split(',')
        .nth(1)
        .unwrap()
        .parse()
        .unwrap();
    assert!((mean - expect).abs() < 1e-12, "{mean} vs {expect}");

    std::fs::write(r.join("cfg/bad.toml"), "name = \"x\"\ndataset = \"../data\"\nnorm = \"pupil-ish\"\n[[method]]\nname = \"g\"\npred = \"../good\"\n").unwrap();
    let out = faceeval(&["report", "--config", "cfg/bad.toml"], r);
    assert!(!out.status.success());
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        stderr.contains("bad.toml") && stderr.contains("`norm`"),
        "{stderr}"
    );
    std::fs::write(r.join("cfg/typo.toml"), "name = \"x\"\ndatset = \"../data\"\n").unwrap();
    let out = faceeval(&["report", "--config", "cfg/typo.toml"], r);
    assert!(!out.status.success());
    assert!(
        String::from_utf8_lossy(&out.stderr).contains("typo.toml:2"),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
}
