//! How far the procedural face's 68 landmarks sit from where 300-W annotators put them: the
//! mean shape of frontal neutral procedural faces against the mean of an annotated folder, both
//! aligned on the eye centres (`facecap_synth::layout`). Prints the mean distance per landmark
//! group and every landmark's offset, in % of the inter-pupil distance
//! (reports/synth-to-real/procedural.md).
//!   cargo run --release -p facecap-synth --example landmark_layout -- [REAL_DIR] [N_FACES] [MEAN_FACE]
//! MEAN_FACE: "template" (default) or "300w", as `dataset.mean_face` in a facesynth config.

use facecap::io::dataset::{Dataset, DatasetOptions};
use facecap_synth::config::DEFAULT_MODEL_SEED;
use facecap_synth::layout::{mean_distance, mean_eye_aligned, procedural_mean};
use facecap_synth::mesh::MeanFace;
use std::path::Path;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut args = std::env::args().skip(1);
    let dir = args
        .next()
        .unwrap_or_else(|| "../shared/data/lfpw/trainset".into());
    let n: usize = match args.next() {
        Some(a) => a
            .parse()
            .ok()
            .filter(|&n| n > 0)
            .ok_or_else(|| format!("N_FACES: {a:?} is not a positive whole number"))?,
        None => 200,
    };
    let mean_face = match args.next().as_deref() {
        None | Some("template") => MeanFace::Template,
        Some("300w") => MeanFace::Annotated300W,
        Some(other) => {
            return Err(format!("MEAN_FACE: {other:?} is neither \"template\" nor \"300w\"").into())
        }
    };
    let ds = Dataset::open(Path::new(&dir), &DatasetOptions::new()).map_err(|e| format!("{dir}: {e}"))?;
    if ds.scheme.n_points != 68 || ds.samples.is_empty() {
        return Err(format!(
            "{dir}: needs 68-point annotations, found {} points in {} faces",
            ds.scheme.n_points,
            ds.samples.len()
        )
        .into());
    }
    let real = mean_eye_aligned(ds.samples.iter().map(|s| &s.shape), &ds.scheme);
    let synth = procedural_mean(mean_face, DEFAULT_MODEL_SEED, n, 11);
    println!(
        "{} annotated faces in {dir} against {n} procedural faces (mean face {mean_face:?}, frontal, neutral)",
        ds.samples.len()
    );
    for g in &ds.scheme.groups {
        println!(
            "{:12} {:5.1} % of the inter-pupil distance",
            g.name,
            100.0 * mean_distance(&synth, &real, g.range())
        );
    }
    println!(
        "{:12} {:5.1} %",
        "all",
        100.0 * mean_distance(&synth, &real, 0..68)
    );
    println!("landmark  real x, y  procedural x, y  offset x, y (% inter-pupil)");
    for k in 0..68 {
        let (r, s) = (real.point(k), synth.point(k));
        println!(
            "{k:2}  {:7.3} {:7.3}  {:7.3} {:7.3}  {:6.1} {:6.1}",
            r[0],
            r[1],
            s[0],
            s[1],
            100.0 * (s[0] - r[0]),
            100.0 * (s[1] - r[1])
        );
    }
    Ok(())
}
