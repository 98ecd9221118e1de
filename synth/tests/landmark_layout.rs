//! The 300-W calibrated mean face lays its landmarks out as the LFPW annotators do, the template
//! does not (reports/synth-to-real/procedural.md): mean eye-aligned shapes of 100 frontal neutral
//! procedural faces against the mean of the 805 annotations.

use facecap::io::dataset::{Dataset, DatasetOptions};
use facecap_synth::config::DEFAULT_MODEL_SEED;
use facecap_synth::layout::{mean_distance, mean_eye_aligned, procedural_mean};
use facecap_synth::mesh::MeanFace;
use std::path::Path;

#[test]
fn the_300w_mean_face_is_closer_to_the_lfpw_layout_than_the_template() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../shared/data/lfpw/trainset");
    if !dir.is_dir() {
        eprintln!(
            "SKIPPED: {} not found (the layout check needs ../shared)",
            dir.display()
        );
        return;
    }
    let ds = Dataset::open(&dir, &DatasetOptions::new()).expect("LFPW opens");
    let real = mean_eye_aligned(ds.samples.iter().map(|s| &s.shape), &ds.scheme);
    let off = |m: MeanFace| mean_distance(&procedural_mean(m, DEFAULT_MODEL_SEED, 100, 11), &real, 0..68);
    let (template, calibrated) = (off(MeanFace::Template), off(MeanFace::Annotated300W));
    eprintln!("mean offset: template {template:.4}, 300w {calibrated:.4} (inter-pupil units)");
    // measured with 200 faces: 0.098 and 0.049
    assert!(template > 0.08, "template {template}");
    assert!(calibrated < 0.06, "300w {calibrated}");
    // the eyes, which both already matched, do not move
    for m in [MeanFace::Template, MeanFace::Annotated300W] {
        let eyes = mean_distance(&procedural_mean(m, DEFAULT_MODEL_SEED, 100, 11), &real, 36..48);
        assert!(eyes < 0.03, "{m:?}: eyes {eyes}");
    }
}

#[test]
fn a_dataset_rendered_about_the_300w_mean_face_gets_that_model_back() {
    use facecap_synth::morphable::{face_model, face_model_for, face_model_with_mean_face};
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(
        dir.path().join("facesynth.toml"),
        "[dataset]\nn_id = 6\nn_exp = 5\nmean_face = \"300w\"\n",
    )
    .unwrap();
    let got = face_model_for(None, dir.path()).expect("model");
    assert_eq!(
        got,
        face_model_with_mean_face(6, 5, DEFAULT_MODEL_SEED, MeanFace::Annotated300W).unwrap()
    );
    assert_ne!(got, face_model(6, 5, DEFAULT_MODEL_SEED).unwrap());
}
