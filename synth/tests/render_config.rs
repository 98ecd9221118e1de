//! The shipped `configs/synth-*.toml` are valid, and a bad file's error names the file and key.

use facecap_synth::config::SynthConfig;
use std::path::Path;

#[test]
fn shipped_configs_parse_and_check() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../configs");
    for name in [
        "synth-small.toml",
        "synth-300w.toml",
        "synth-video.toml",
        "synth-to-real.toml",
    ] {
        let path = root.join(name);
        let cfg = SynthConfig::load(&path).unwrap_or_else(|e| panic!("{e}"));
        let ranges = cfg.check(&path).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(ranges.width, 256, "{name}");
    }
    let big = SynthConfig::load(&root.join("synth-300w.toml")).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!((big.dataset.train, big.dataset.test), (3148, 689));
}

#[test]
fn errors_name_the_file_and_the_key() {
    let dir = tempfile::tempdir().expect("tempdir");
    let path = dir.path().join("bad.toml");
    std::fs::write(&path, "[camera]\nfov = [30.0, 40.0]\nfocal = 500\n").expect("write");
    let msg = SynthConfig::load(&path)
        .err()
        .map(|e| e.to_string())
        .unwrap_or_default();
    assert!(
        msg.contains("bad.toml") && msg.contains("camera.focal") && msg.contains("line 3"),
        "{msg}"
    );
    std::fs::write(&path, "[occlusion]\nprobability = 1.5\n").expect("write");
    let cfg = SynthConfig::load(&path).unwrap_or_else(|e| panic!("{e}"));
    let msg = cfg.check(&path).err().map(|e| e.to_string()).unwrap_or_default();
    assert!(
        msg.contains("bad.toml") && msg.contains("occlusion.probability") && msg.contains("1.5"),
        "{msg}"
    );
    let missing = SynthConfig::load(&dir.path().join("none.toml"))
        .err()
        .map(|e| e.to_string())
        .unwrap_or_default();
    assert!(missing.contains("none.toml"), "{missing}");
}
