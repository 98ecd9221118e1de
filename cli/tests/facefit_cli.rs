//! `facefit image` on a rendered synthetic face: mesh, pose and coefficients written; with
//! `--fit-identity` the identity moves off the mean and the landmarks fit at least as closely;
//! a missing landmark file is an error that names it.

use std::path::Path;
use std::process::{Command, Output};

fn run(bin: &str, args: &[&str], cwd: &Path) -> Output {
    Command::new(bin)
        .args(args)
        .current_dir(cwd)
        .output()
        .expect("binary runs")
}

fn record(path: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
}

#[test]
fn facefit_image_writes_the_fit_and_can_fit_the_identity() {
    let dir = tempfile::tempdir().unwrap();
    let r = dir.path();
    let configs = Path::new(env!("CARGO_MANIFEST_DIR")).join("../configs");
    let synth = run(
        env!("CARGO_BIN_EXE_facesynth"),
        &[
            "dataset",
            "--config",
            &configs.join("synth-small.toml").display().to_string(),
            "--count",
            "2",
            "--seed",
            "9",
            "--out",
            "synth",
            "--quiet",
        ],
        r,
    );
    assert!(
        synth.status.success(),
        "{}",
        String::from_utf8_lossy(&synth.stderr)
    );
    let pts = std::fs::read_dir(r.join("synth/trainset"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .find(|p| p.extension().is_some_and(|e| e == "pts"))
        .expect("a rendered .pts");
    let sidecar = record(&pts.with_extension("json"));
    let cam = &sidecar["params"]["camera"];
    let focal = cam["fx"].as_f64().unwrap().to_string();
    let size = sidecar["params"]["width"].as_u64().unwrap().to_string();
    let pts_s = pts.display().to_string();
    // synth-small.toml's model: seed 7, 50 x 25 knobs
    let common = [
        "image",
        "--pts",
        &pts_s,
        "--width",
        &size,
        "--height",
        &size,
        "--focal",
        &focal,
        "--synth-seed",
        "7",
        "--n-id",
        "50",
        "--n-exp",
        "25",
    ];
    let facefit = env!("CARGO_BIN_EXE_facefit");
    let mut args: Vec<&str> = common.to_vec();
    args.extend(["--out", "mean"]);
    let plain = run(facefit, &args, r);
    assert!(
        plain.status.success(),
        "{}",
        String::from_utf8_lossy(&plain.stderr)
    );
    let mut args: Vec<&str> = common.to_vec();
    args.extend(["--fit-identity", "--out", "own"]);
    let own = run(facefit, &args, r);
    assert!(own.status.success(), "{}", String::from_utf8_lossy(&own.stderr));

    let stem = pts.file_stem().unwrap().to_str().unwrap();
    for out in ["mean", "own"] {
        for ext in ["obj", "ply", "json"] {
            let f = r.join(out).join(format!("{stem}.{ext}"));
            assert!(
                f.is_file() && f.metadata().unwrap().len() > 100,
                "{}",
                f.display()
            );
        }
    }
    let (a, b) = (
        record(&r.join("mean").join(format!("{stem}.json"))),
        record(&r.join("own").join(format!("{stem}.json"))),
    );
    let ids = |v: &serde_json::Value| -> Vec<f64> {
        v["identity"]
            .as_array()
            .unwrap()
            .iter()
            .map(|x| x.as_f64().unwrap())
            .collect()
    };
    let (ua, ub) = (ids(&a), ids(&b));
    assert_eq!((ua.len(), ub.len()), (50, 50));
    let moved: f64 = ua.iter().zip(&ub).map(|(x, y)| (x - y).abs()).sum();
    assert!(moved > 1e-3, "the identity did not move: {moved}");
    let (ra, rb) = (
        a["mean_residual_px"].as_f64().unwrap(),
        b["mean_residual_px"].as_f64().unwrap(),
    );
    // the rendered camera has a shifted principal point and distortion that the fit's nominal
    // camera lacks, so the residual is not 0; its own identity fits closer
    assert!(ra < 3.0 && rb < ra, "mean identity {ra} px, own identity {rb} px");

    let bad = run(
        facefit,
        &[
            "image",
            "--pts",
            "missing.pts",
            "--width",
            "64",
            "--height",
            "64",
            "--out",
            "x",
        ],
        r,
    );
    assert!(!bad.status.success());
    assert!(String::from_utf8_lossy(&bad.stderr).contains("missing.pts"));
}
