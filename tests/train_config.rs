//! The shipped training configs parse, name their kind, and fail on a bad key or value before
//! any work, naming the file and the key.

use facecap::train::config::TrainConfig;
use facecap::train::partition::CanonicalComponent;
use std::path::Path;

const SHIPPED: [&str; 12] = [
    "sdm-synth",
    "gsdm-pca-synth",
    "gsdm-sc-synth",
    "sdm-300w",
    "gsdm-pca-300w",
    "gsdm-sc-300w",
    "sdm-lfpw",
    "gsdm-pca-lfpw",
    "gsdm-sc-lfpw",
    "gsdm-sc-lfpw-accurate",
    "gsdm-sc-lfpw-fast",
    "gsdm-sc-scale",
];

#[test]
fn shipped_configs_parse_and_resolve_once_the_dataset_exists() {
    let dir = tempfile::tempdir().unwrap();
    for name in SHIPPED {
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join(format!("configs/{name}.toml"));
        let mut cfg = TrainConfig::read(&path).unwrap_or_else(|e| panic!("{name}: {e}"));
        let want = if name.starts_with("sdm") {
            "none"
        } else if name.contains("pca") {
            "pca"
        } else {
            "sign-correlation"
        };
        assert_eq!(cfg.partition.name(), want, "{name}");
        cfg.dataset.path = dir.path().to_path_buf();
        let resolved = cfg.resolve(&path).unwrap_or_else(|e| panic!("{name}: {e}"));
        assert!(resolved.to_toml().contains("[perturbations]"));
    }
}

#[test]
fn a_typo_in_a_shipped_config_is_reported_with_file_and_key() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("configs/gsdm-sc-300w.toml");
    let text = std::fs::read_to_string(&path)
        .unwrap()
        .replace("min_domain_samples", "min_domian_samples");
    let e = TrainConfig::parse(&text, &path).unwrap_err().to_string();
    assert!(
        e.contains("gsdm-sc-300w.toml") && e.contains("min_domian_samples"),
        "{e}"
    );
    let text = std::fs::read_to_string(&path)
        .unwrap()
        .replace("\ncomponents = 1\n", "\ncomponents = 12\n");
    let cfg = TrainConfig::parse(&text, &path).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let mut cfg = cfg;
    cfg.dataset.path = dir.path().to_path_buf();
    let e = cfg.resolve(&path).unwrap_err().to_string();
    assert!(e.contains("`components`") && e.contains("12"), "{e}");
}

#[test]
fn per_stage_scales_need_one_factor_per_stage() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("configs/gsdm-sc-lfpw.toml");
    let text = std::fs::read_to_string(&path).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let resolve = |text: &str| {
        let mut cfg = TrainConfig::parse(text, &path).unwrap();
        cfg.dataset.path = dir.path().to_path_buf();
        cfg.resolve(&path).map(|_| ()).map_err(|e| e.to_string())
    };
    let stages = |t: &str, n: &str| t.replace("\nstages = 4\n", &format!("\nstages = {n}\n"));
    // The shipped four factors against three stages, and a factor of zero.
    let e = resolve(&stages(&text, "3")).unwrap_err();
    assert!(e.contains("features.stage_scales") && e.contains("(3)"), "{e}");
    let zero = text.replace(
        "stage_scales = [1.0, 0.7, 0.5, 0.35]",
        "stage_scales = [1.0, 0.7, 0.0, 0.35]",
    );
    let e = resolve(&zero).unwrap_err();
    assert!(e.contains("features.stage_scales") && e.contains('0'), "{e}");
    // Left out, any stage count resolves.
    let none = text.replace("stage_scales = [1.0, 0.7, 0.5, 0.35]\n", "");
    assert!(!none.contains("stage_scales ="));
    resolve(&stages(&none, "3")).unwrap();
}

#[test]
fn the_partition_keys_parse_and_a_bad_component_names_the_key() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("configs/gsdm-sc-lfpw.toml");
    let text = std::fs::read_to_string(&path).unwrap();
    let cfg = TrainConfig::parse(&text, &path).unwrap();
    assert!(cfg.remove_similarity && cfg.standardise_features);
    assert_eq!(cfg.canonical_component, CanonicalComponent::First);
    let anti = text.replace(
        "canonical_component = \"first\"",
        "canonical_component = \"antisymmetric\"",
    );
    let cfg = TrainConfig::parse(&anti, &path).unwrap();
    assert_eq!(cfg.canonical_component, CanonicalComponent::Antisymmetric);
    let dir = tempfile::tempdir().unwrap();
    let mut cfg = cfg;
    cfg.dataset.path = dir.path().to_path_buf();
    let resolved = cfg.resolve(&path).unwrap();
    assert!(
        resolved
            .to_toml()
            .contains("canonical_component = \"antisymmetric\""),
        "{}",
        resolved.to_toml()
    );
    let bad = text.replace(
        "canonical_component = \"first\"",
        "canonical_component = \"sideways\"",
    );
    let e = TrainConfig::parse(&bad, &path).unwrap_err().to_string();
    assert!(
        e.contains("gsdm-sc-lfpw.toml") && e.contains("canonical_component") && e.contains("sideways"),
        "{e}"
    );
}
