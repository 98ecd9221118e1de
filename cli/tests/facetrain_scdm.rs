//! `facetrain scdm` rejects a bad config before any work starts, naming the file and the key.

mod common;

use common::{run, run_ok};

fn run_with(config: &str) -> (bool, String) {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("scdm.toml");
    let text = config.replace("DIR", &dir.path().display().to_string());
    std::fs::write(&path, text).unwrap();
    run(
        env!("CARGO_BIN_EXE_facetrain"),
        &["scdm", "--config", &path.display().to_string()],
        dir.path(),
    )
}

#[test]
fn bad_scdm_configs_name_their_key() {
    let base = "output = \"DIR/m.bin\"\n";
    let (ok, err) = run_with(&format!("{base}bogus = 1\n[dataset]\npath = \"DIR\"\n"));
    assert!(!ok && err.contains("bogus") && err.contains("scdm.toml"), "{err}");
    let (ok, err) = run_with(&format!("{base}[dataset]\npath = \"DIR\"\nmirror = true\n"));
    assert!(!ok && err.contains("dataset.mirror"), "{err}");
    let (ok, err) = run_with(&format!("{base}focal = -2.0\n[dataset]\npath = \"DIR\"\n"));
    assert!(!ok && err.contains("focal"), "{err}");
    let (ok, err) = run_with(&format!("{base}stages = 0\n[dataset]\npath = \"DIR\"\n"));
    assert!(!ok && err.contains("stages"), "{err}");
    let (ok, err) = run_with(&format!("{base}[dataset]\npath = \"DIR/missing\"\n"));
    assert!(!ok && err.contains("dataset.path"), "{err}");
}

#[test]
fn auto_targets_take_the_truth_where_sidecars_have_it_and_fit_the_rest() {
    let dir = tempfile::tempdir().unwrap();
    let r = dir.path();
    let configs = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../configs");
    run_ok(
        env!("CARGO_BIN_EXE_facesynth"),
        &[
            "dataset",
            "--config",
            &configs.join("synth-small.toml").display().to_string(),
            "--count",
            "18",
            "--size",
            "128",
            "--seed",
            "3",
            "--out",
            &r.join("synth").display().to_string(),
            "--quiet",
        ],
        r,
    );
    // Every other training sidecar loses its 3D parameters, as a real photo would have none.
    let mut sidecars: Vec<_> = std::fs::read_dir(r.join("synth/trainset"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|x| x == "json"))
        .collect();
    sidecars.sort();
    let mut stripped = 0;
    for p in sidecars.iter().step_by(2) {
        let mut v: serde_json::Value = serde_json::from_slice(&std::fs::read(p).unwrap()).unwrap();
        v.as_object_mut().unwrap().remove("params");
        std::fs::write(p, serde_json::to_vec(&v).unwrap()).unwrap();
        stripped += 1;
    }
    let kept = sidecars.len() - stripped;
    let config = |targets: &str| {
        format!(
            "output = \"DIR/m.bin\"\nstages = 1\nlambda = 1.0\nfeature_components = 8\npca_samples = 20\n\
             yaw_domains = false\ntargets = \"{targets}\"\n[dataset]\npath = \"{}\"\nsplit = \"train\"\n\
             [perturbations]\ncount = 1\n",
            r.join("synth").display()
        )
    };
    let (ok, err) = run_with(&config("auto"));
    assert!(ok, "{err}");
    let want = format!("targets by ground truth for {kept} faces, fitting for {stripped}");
    assert!(err.contains(&want), "{want}: {err}");
    let (ok, err) = run_with(&config("ground-truth"));
    assert!(
        !ok && err.contains(&format!(
            "{stripped} of {} sidecars have no synthetic `params`",
            sidecars.len()
        )),
        "{err}"
    );
    let (ok, err) = run_with(&config("fit"));
    assert!(ok && err.contains("targets by fitting"), "{err}");
}
