//! `facetrain scdm` rejects a bad config before any work starts, naming the file and the key.

use std::process::Command;

fn run_with(config: &str) -> (bool, String) {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("scdm.toml");
    let text = config.replace("DIR", &dir.path().display().to_string());
    std::fs::write(&path, text).unwrap();
    let out = Command::new(env!("CARGO_BIN_EXE_facetrain"))
        .args(["scdm", "--config", &path.display().to_string()])
        .output()
        .expect("facetrain runs");
    (
        out.status.success(),
        String::from_utf8_lossy(&out.stderr).to_string(),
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
