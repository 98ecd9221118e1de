//! What a new user trips over, tried with the real binaries: versions, error messages, conflicting
//! configs and flags, negative numbers, paths with commas, mismatched landmark schemes,
//! out-of-image ground truth, interrupted facesynth runs, and the Markdown table of a tiny report
//! pinned as a golden file.

use facecap::io::{write_pts, Dataset, DatasetOptions};
use facecap::Shape;
use std::path::Path;
use std::process::{Command, Output};

fn run(bin: &str, args: &[&str], cwd: &Path) -> Output {
    Command::new(bin)
        .args(args)
        .current_dir(cwd)
        .output()
        .expect("binary runs")
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

const FACETRAIN: &str = env!("CARGO_BIN_EXE_facetrain");
const FACEEVAL: &str = env!("CARGO_BIN_EXE_faceeval");
const FACESYNTH: &str = env!("CARGO_BIN_EXE_facesynth");
const FACEFIT: &str = env!("CARGO_BIN_EXE_facefit");

fn corpus_model() -> String {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../tests/fuzz_corpus/model/gsdm-sc-9pt.bin")
        .display()
        .to_string()
}

#[test]
fn every_binary_prints_its_version() {
    let dir = tempfile::tempdir().unwrap();
    for (bin, name) in [
        (FACETRAIN, "facetrain"),
        (FACEEVAL, "faceeval"),
        (FACESYNTH, "facesynth"),
        (FACEFIT, "facefit"),
    ] {
        for flag in ["--version", "-V"] {
            let o = run(bin, &[flag], dir.path());
            assert!(o.status.success(), "{name} {flag}: {}", stderr(&o));
            let out = String::from_utf8_lossy(&o.stdout);
            assert_eq!(out.trim(), format!("{name} {}", env!("CARGO_PKG_VERSION")));
        }
    }
    let help = run(FACETRAIN, &["--help"], dir.path());
    assert!(String::from_utf8_lossy(&help.stdout).contains("SCDM"));
    let help = run(FACETRAIN, &["predict", "--help"], dir.path());
    assert!(String::from_utf8_lossy(&help.stdout).contains("faces.csv"));
}

#[test]
fn errors_carry_the_tool_prefix_and_each_cause_once() {
    let dir = tempfile::tempdir().unwrap();
    let o = run(
        FACEEVAL,
        &[
            "ced",
            "--dataset",
            "no/such/folder",
            "--pred",
            "a=b",
            "--out",
            "o",
        ],
        dir.path(),
    );
    assert!(!o.status.success());
    let e = stderr(&o);
    assert!(e.starts_with("faceeval: error: "), "{e}");
    let o = run(FACETRAIN, &["sdm", "--config", "missing.toml"], dir.path());
    let e = stderr(&o);
    assert!(
        e.starts_with("facetrain: error: ") && e.contains("missing.toml"),
        "{e}"
    );
    // The OS's own text ends in `(os error 2)`; it used to appear twice.
    assert_eq!(e.matches("(os error 2)").count(), 1, "the cause is repeated: {e}");
}

#[test]
fn a_conflicting_config_and_a_bad_partition_flag_are_refused() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = dir.path().join("c.toml");
    std::fs::write(
        &cfg,
        "output = \"m.bin\"\npartition = \"sign-correlation\"\n[dataset]\npath = \".\"\n",
    )
    .unwrap();
    let c = cfg.display().to_string();
    // `facetrain sdm` used to exit 0 after training an SDM from this config.
    let o = run(FACETRAIN, &["sdm", "--config", &c], dir.path());
    let e = stderr(&o);
    assert!(
        !o.status.success() && e.contains("`partition`") && e.contains("facetrain gsdm"),
        "{e}"
    );
    // A bad flag is reported as the flag, not as the file's key.
    let o = run(
        FACETRAIN,
        &["gsdm", "--config", &c, "--partition", "kmeans"],
        dir.path(),
    );
    let e = stderr(&o);
    assert!(
        !o.status.success() && e.contains("--partition") && e.contains("kmeans"),
        "{e}"
    );
    assert!(!e.contains("key `partition`"), "{e}");
    let o = run(
        FACETRAIN,
        &["sdm", "--config", &c, "--partition", "pca"],
        dir.path(),
    );
    assert!(!o.status.success());
    // A TOML error keeps its multi-line excerpt and names the key.
    std::fs::write(&cfg, "stages = -1\noutput = \"m.bin\"\n[dataset]\npath = \".\"\n").unwrap();
    let o = run(FACETRAIN, &["gsdm", "--config", &c], dir.path());
    let e = stderr(&o);
    assert!(
        e.contains("key `stages`") && e.contains("\n1 | stages = -1") && e.contains('^'),
        "{e}"
    );
}

#[test]
fn negative_numbers_are_read_as_values_and_refused_with_a_reason() {
    let dir = tempfile::tempdir().unwrap();
    let apart: &[&str] = &[
        "ced",
        "--dataset",
        "d",
        "--pred",
        "a=b",
        "--out",
        "o",
        "--threshold",
        "-1",
    ];
    let joined: &[&str] = &[
        "ced",
        "--dataset",
        "d",
        "--pred",
        "a=b",
        "--out",
        "o",
        "--threshold=-1",
    ];
    for args in [apart, joined] {
        let o = run(FACEEVAL, args, dir.path());
        let e = stderr(&o);
        assert!(!o.status.success(), "{e}");
        assert!(
            e.contains("--threshold") && e.contains("must be a positive number"),
            "{e}"
        );
    }
}

/// A 9-point face (the corpus model's scheme) centred in a 128 x 128 image.
fn nine_points(dx: f32) -> Shape {
    let p: Vec<[f32; 2]> = (0..9)
        .map(|i| {
            let a = i as f32 / 9.0 * std::f32::consts::TAU;
            [64.0 + dx + 20.0 * a.cos(), 64.0 + 25.0 * a.sin()]
        })
        .collect();
    Shape::from_points(&p)
}

fn put(dir: &Path, name: &str, shape: &Shape) {
    std::fs::create_dir_all(dir).unwrap();
    image::GrayImage::from_fn(128, 128, |x, y| image::Luma([((x ^ y) & 0xff) as u8]))
        .save(dir.join(format!("{name}.png")))
        .unwrap();
    write_pts(dir.join(format!("{name}.pts")), shape).unwrap();
}

#[test]
fn predict_quotes_a_dataset_path_with_a_comma_in_faces_csv() {
    let dir = tempfile::tempdir().unwrap();
    let data = dir.path().join("faces, v2");
    put(&data, "a", &nine_points(0.0));
    put(&data, "b", &nine_points(3.0));
    let o = run(
        FACETRAIN,
        &[
            "--quiet",
            "predict",
            "--model",
            &corpus_model(),
            "--dataset",
            "faces, v2",
            "--out",
            "pred",
        ],
        dir.path(),
    );
    assert!(o.status.success(), "{}", stderr(&o));
    let mut r = csv::Reader::from_path(dir.path().join("pred/faces.csv")).unwrap();
    assert_eq!(r.headers().unwrap().len(), 8);
    let rows: Vec<csv::StringRecord> = r.records().map(Result::unwrap).collect();
    assert_eq!(rows.len(), 2);
    for row in &rows {
        // Used to be 9 fields: the comma split the image path.
        assert_eq!(row.len(), 8, "{row:?}");
        assert!(row[0].contains("faces, v2"), "{row:?}");
    }
    assert!(dir.path().join("pred/a.pts").is_file());
}

#[test]
fn a_dataset_of_another_landmark_scheme_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let five = Shape::from_points(&[
        [50.0, 50.0],
        [70.0, 50.0],
        [60.0, 60.0],
        [52.0, 70.0],
        [68.0, 70.0],
    ]);
    put(&dir.path().join("five"), "a", &five);
    let o = run(
        FACETRAIN,
        &[
            "predict",
            "--model",
            &corpus_model(),
            "--dataset",
            "five",
            "--out",
            "pred",
        ],
        dir.path(),
    );
    let e = stderr(&o);
    assert!(
        !o.status.success() && e.contains("5 points") && e.contains("predicts 9"),
        "{e}"
    );
}

#[test]
fn ground_truth_far_outside_the_image_is_refused_or_skipped_and_listed() {
    let dir = tempfile::tempdir().unwrap();
    let data = dir.path().join("d");
    put(&data, "good", &nine_points(0.0));
    // 1e5 px to the right of a 128 px image: not a face in this image.
    put(&data, "far", &nine_points(1e5));
    let args = [
        "predict",
        "--model",
        &corpus_model(),
        "--dataset",
        "d",
        "--out",
        "pred",
    ];
    let o = run(FACETRAIN, &args, dir.path());
    let e = stderr(&o);
    assert!(
        !o.status.success() && e.contains("far.pts") && e.contains("outside"),
        "{e}"
    );
    let mut skip = args.to_vec();
    skip.push("--skip-bad");
    let o = run(FACETRAIN, &skip, dir.path());
    let e = stderr(&o);
    assert!(o.status.success(), "{e}");
    assert!(e.contains("skipped") && e.contains("far.pts"), "{e}");
    assert!(dir.path().join("pred/good.pts").is_file() && !dir.path().join("pred/far.pts").exists());
}

#[test]
fn an_interrupted_facesynth_dataset_is_refused_and_completed_by_the_next_run() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = Path::new(env!("CARGO_MANIFEST_DIR")).join("../configs/synth-small.toml");
    let cfg = cfg.display().to_string();
    let args = [
        "dataset", "--config", &cfg, "--count", "3", "--size", "96", "--seed", "2", "--out", "s", "--quiet",
    ];
    let o = run(FACESYNTH, &args, dir.path());
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("both") && stderr(&o).contains("neither"),
        "{}",
        stderr(&o)
    );
    let out = dir.path().join("s");
    assert_eq!(Dataset::open(&out, &DatasetOptions::new()).unwrap().len(), 3);
    // What `kill -9` midway leaves: the in-progress marker, no manifest, a temporary file.
    std::fs::remove_file(out.join("manifest.csv")).unwrap();
    std::fs::write(out.join(facecap::io::SYNTH_IN_PROGRESS), "").unwrap();
    let stale = out.join("trainset/.synth_00001.pts.tmp.4194305.82");
    std::fs::write(&stale, "version: 1\n").unwrap();
    for root in [out.clone(), out.join("trainset")] {
        let e = Dataset::open(&root, &DatasetOptions::new())
            .unwrap_err()
            .to_string();
        assert!(e.contains("interrupted"), "{e}");
    }
    // A partial folder of an older facesynth (no marker) without its manifest is refused too.
    std::fs::remove_file(out.join(facecap::io::SYNTH_IN_PROGRESS)).unwrap();
    let e = Dataset::open(&out, &DatasetOptions::new())
        .unwrap_err()
        .to_string();
    assert!(e.contains("manifest.csv") && e.contains("interrupted"), "{e}");
    // The next run removes the leftovers and completes the folder.
    let o = run(FACESYNTH, &args, dir.path());
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(!stale.exists() && !out.join(facecap::io::SYNTH_IN_PROGRESS).exists());
    assert_eq!(Dataset::open(&out, &DatasetOptions::new()).unwrap().len(), 3);
}

#[test]
fn zero_byte_and_text_images_say_what_they_are() {
    let dir = tempfile::tempdir().unwrap();
    let data = dir.path().join("d");
    put(&data, "a", &nine_points(0.0));
    std::fs::write(data.join("a.png"), b"").unwrap();
    let o = run(
        FACETRAIN,
        &[
            "predict",
            "--model",
            &corpus_model(),
            "--dataset",
            "d",
            "--out",
            "p",
        ],
        dir.path(),
    );
    let e = stderr(&o);
    assert!(e.contains("empty file") && !e.contains("truncated"), "{e}");
}

/// The Markdown table of a tiny `faceeval ced` run, byte for byte, so output formats do not
/// drift silently: 5-point faces (eye centres 20 px apart) predicted 1 px and 4 px off.
#[test]
fn ced_report_table_matches_the_golden_file() {
    let dir = tempfile::tempdir().unwrap();
    let r = dir.path();
    for k in 0..4 {
        let o = 5.0 * k as f32;
        let truth = Shape::from_points(&[
            [o + 10.0, 10.0],
            [o + 30.0, 10.0],
            [o + 20.0, 20.0],
            [o + 12.0, 28.0],
            [o + 28.0, 28.0],
        ]);
        let shift =
            |d: f32| Shape::from_points(&truth.points().map(|p| [p[0] + d, p[1]]).collect::<Vec<_>>());
        let img = r.join(format!("data/testset/img{k}.png"));
        std::fs::create_dir_all(img.parent().unwrap()).unwrap();
        image::GrayImage::new(64, 64).save(&img).unwrap();
        write_pts(img.with_extension("pts"), &truth).unwrap();
        for (m, d) in [("near", 1.0), ("far", 4.0)] {
            std::fs::create_dir_all(r.join(m)).unwrap();
            write_pts(r.join(format!("{m}/img{k}.pts")), &shift(d)).unwrap();
        }
    }
    let o = run(
        FACEEVAL,
        &[
            "ced",
            "--dataset",
            "data",
            "--pred",
            "near=near",
            "--pred",
            "far=far",
            "--out",
            "out",
            "--quiet",
        ],
        r,
    );
    assert!(o.status.success(), "{}", stderr(&o));
    // The folder has no 300-W tags, so its one subset is `all`: the overview and its table.
    let table = ["overview.md", "table_all.md"]
        .map(|f| std::fs::read_to_string(r.join("out").join(f)).unwrap())
        .join("\n");
    let golden = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/golden/ced_table.md");
    if std::env::var_os("FACECAP_BLESS").is_some() {
        std::fs::create_dir_all(golden.parent().unwrap()).unwrap();
        std::fs::write(&golden, &table).unwrap();
    }
    let want = std::fs::read_to_string(&golden).expect("golden file (FACECAP_BLESS=1 writes it)");
    assert_eq!(table, want, "the report table drifted from {}", golden.display());
}

#[test]
fn quiet_means_quiet() {
    // `facefit --quiet` used to print a `FitParams { .. }; camera PinholeCamera { .. }` dump.
    let dir = tempfile::tempdir().unwrap();
    let pts = Path::new(env!("CARGO_MANIFEST_DIR")).join("../tests/fuzz_corpus/pts/lfpw_image_0001.pts");
    let pts = pts.display().to_string();
    let args = [
        "image", "--pts", &pts, "--width", "400", "--height", "400", "--out", "fit",
    ];
    let loud = run(FACEFIT, &args, dir.path());
    assert!(loud.status.success(), "{}", stderr(&loud));
    assert!(stderr(&loud).contains("synth seed 7"), "{}", stderr(&loud));
    let mut quiet = vec!["--quiet"];
    quiet.extend(args);
    let o = run(FACEFIT, &quiet, dir.path());
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(
        !stderr(&o).contains("FitParams") && !stderr(&o).contains("PinholeCamera"),
        "{}",
        stderr(&o)
    );
}
