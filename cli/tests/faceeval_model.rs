//! `faceeval ced --model` against the same model's `.pts` output: running a model inside the
//! evaluator must score exactly like scoring its written predictions (the `.pts` round trip is
//! exact). Trains a one-stage SDM on 40 real LFPW faces with the facetrain binary (~2 s).

mod common;

use common::{errors_by_method, run_ok as run};

#[test]
#[cfg_attr(
    not(facecap_lfpw),
    ignore = "needs LFPW: $FACECAP_DATA/lfpw/trainset or ../shared/data/lfpw/trainset (looked up at build time)"
)]
fn model_scores_match_its_written_predictions() {
    let lfpw = facecap::io::data_dir().join("lfpw/trainset");
    let dir = tempfile::tempdir().unwrap();
    let r = dir.path();
    let mut manifest = String::from("image,split\n");
    let mut n_test = 0;
    for i in 1..=52 {
        let img = lfpw.join(format!("image_{i:04}.jpg"));
        if img.is_file() {
            let split = if i <= 40 { "train" } else { "test" };
            n_test += (i > 40) as usize;
            manifest += &format!("{},{split}\n", img.display());
        }
    }
    std::fs::write(r.join("manifest.csv"), manifest).unwrap();
    std::fs::write(
        r.join("tiny.toml"),
        "output = \"tiny.bin\"\nstages = 1\nlambda = 1.0\nfeature_components = 16\npca_samples = 80\n\
         [dataset]\npath = \".\"\nsplit = \"train\"\n[perturbations]\ncount = 2\n",
    )
    .unwrap();
    let facetrain = env!("CARGO_BIN_EXE_facetrain");
    let faceeval = env!("CARGO_BIN_EXE_faceeval");
    run(facetrain, &["--quiet", "sdm", "--config", "tiny.toml"], r);
    // `predict --test-mirror` and `ced --model-mirrored` are one run (test-time mirroring).
    let predict = |out: &str, extra: &[&str]| {
        let mut args = vec![
            "--quiet",
            "predict",
            "--model",
            "tiny.bin",
            "--dataset",
            ".",
            "--split",
            "test",
            "--out",
            out,
        ];
        args.extend_from_slice(extra);
        run(facetrain, &args, r);
    };
    predict("pred", &[]);
    predict("pred-mirrored", &["--test-mirror"]);
    let out = run(
        faceeval,
        &[
            "ced",
            "--dataset",
            ".",
            "--split",
            "test",
            "--model",
            "run=tiny.bin",
            "--pred",
            "files=pred",
            "--model-mirrored",
            "mirrored=tiny.bin",
            "--pred",
            "mirrored-files=pred-mirrored",
            "--out",
            "o",
            "--quiet",
        ],
        r,
    );
    let by_method = errors_by_method(&r.join("o"));
    assert!(n_test >= 8);
    assert_eq!(by_method["run"].len(), n_test, "{by_method:?}");
    assert_eq!(
        by_method["run"], by_method["files"],
        "model run and its .pts files must score identically"
    );
    assert_eq!(by_method["mirrored"], by_method["mirrored-files"]);
    assert_ne!(
        by_method["mirrored"], by_method["run"],
        "the mirrored run averages a second shape in"
    );
    // A one-stage model beats nothing in particular, but its errors are finite and sane.
    assert!(by_method["run"]
        .iter()
        .all(|(_, e)| e.is_finite() && *e > 0.0 && *e < 1.0));
    // The per-stage table ends at the model's final error: one stage -> initial, stage 1.
    let stages = std::fs::read_to_string(r.join("o/stages_run.csv")).unwrap();
    let rows: Vec<Vec<&str>> = stages.lines().skip(1).map(|l| l.split(',').collect()).collect();
    assert_eq!(
        rows.iter().map(|r| r[0]).collect::<Vec<_>>(),
        ["initial", "stage 1"]
    );
    let full = std::fs::read_to_string(r.join("o/table_full.csv")).unwrap();
    let run_row: Vec<&str> = full
        .lines()
        .find(|l| l.starts_with("run,"))
        .unwrap()
        .split(',')
        .collect();
    assert_eq!(rows[1][1..], run_row[1..]);
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        stdout.contains("| run ") && stdout.contains("| files "),
        "{stdout}"
    );
}
