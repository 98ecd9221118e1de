//! An SCDM model through the generic model paths: `facetrain predict --model` and `faceeval ced
//! --model` load it by its file kind, and running it inside the evaluator scores exactly like
//! scoring its written `.pts` files. Renders 48 small synthetic faces and trains a one-stage SCDM
//! (a few seconds).

mod common;

use common::{errors_by_method, run_ok as run};
use std::path::Path;

#[test]
fn scdm_model_runs_in_predict_and_in_the_evaluator_alike() {
    let dir = tempfile::tempdir().unwrap();
    let r = dir.path();
    let configs = Path::new(env!("CARGO_MANIFEST_DIR")).join("../configs");
    run(
        env!("CARGO_BIN_EXE_facesynth"),
        &[
            "dataset",
            "--config",
            &configs.join("synth-small.toml").display().to_string(),
            "--count",
            "48",
            "--size",
            "160",
            "--seed",
            "5",
            "--out",
            "synth",
            "--quiet",
        ],
        r,
    );
    std::fs::write(
        r.join("scdm.toml"),
        "output = \"scdm.bin\"\nstages = 1\nlambda = 1.0\nfeature_components = 16\npca_samples = 60\n\
         yaw_domains = false\n[dataset]\npath = \"synth\"\nsplit = \"train\"\n[perturbations]\ncount = 2\n",
    )
    .unwrap();
    run(
        env!("CARGO_BIN_EXE_facetrain"),
        &["--quiet", "scdm", "--config", "scdm.toml"],
        r,
    );
    run(
        env!("CARGO_BIN_EXE_facetrain"),
        &[
            "--quiet",
            "predict",
            "--model",
            "scdm.bin",
            "--dataset",
            "synth",
            "--split",
            "test",
            "--out",
            "pred",
        ],
        r,
    );
    let out = run(
        env!("CARGO_BIN_EXE_faceeval"),
        &[
            "ced",
            "--dataset",
            "synth",
            "--split",
            "test",
            "--model",
            "run=scdm.bin",
            "--pred",
            "files=pred",
            "--out",
            "o",
            "--quiet",
        ],
        r,
    );
    let by_method = errors_by_method(&r.join("o"));
    let n_test = by_method["files"].len();
    assert!(n_test >= 5, "{by_method:?}");
    assert_eq!(
        by_method["run"], by_method["files"],
        "model run and its .pts files must score identically"
    );
    // one stage on 32 faces with yaw up to 75 deg is crude (profiles, with their short
    // inter-pupil distance, score above 1), but the errors are finite and most are moderate
    let mut errors: Vec<f64> = by_method["run"].iter().map(|(_, e)| *e).collect();
    assert!(errors.iter().all(|e| e.is_finite() && *e > 0.0), "{errors:?}");
    errors.sort_by(f64::total_cmp);
    assert!(errors[errors.len() / 2] < 0.6, "{errors:?}");
    // the model table names the kind and times it
    let models = std::fs::read_to_string(r.join("o/models.csv")).unwrap();
    let row = models
        .lines()
        .find(|l| l.starts_with("run,"))
        .unwrap_or_else(|| panic!("{models}"));
    assert!(row.starts_with("run,scdm,"), "{row}");
    // SCDM moves parameters, not one shape per stage: no per-stage table
    assert!(!r.join("o/stages_run.csv").exists());
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(stdout.contains("| run "), "{stdout}");
}
