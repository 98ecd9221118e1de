//! How far the procedural face's 68 landmarks sit from where 300-W annotators put them: the
//! mean shape of frontal neutral procedural faces, aligned on the eye centres (origin between
//! them, inter-pupil distance 1), against the mean of an annotated folder aligned the same way.
//! Prints the mean distance per landmark group and every landmark's offset, in % of the
//! inter-pupil distance (reports/synth-to-real/procedural.md).
//!   cargo run --release -p facecap-synth --example landmark_layout -- [REAL_DIR] [N_FACES]

use facecap_synth::landmarks::ibug68_landmark_map;
use facecap_synth::morphable::{IdentityParams, MorphableModel};
use rand::SeedableRng;
use std::path::Path;

const GROUPS: [(&str, std::ops::Range<usize>); 5] = [
    ("jaw", 0..17),
    ("brows", 17..27),
    ("nose", 27..36),
    ("eyes", 36..48),
    ("mouth", 48..68),
];

/// Rotates, shifts and scales a 68-point shape so the eye centres sit at (-0.5, 0) and (0.5, 0).
fn eye_aligned(points: &[[f32; 2]]) -> Vec<[f32; 2]> {
    let centre = |r: std::ops::Range<usize>| {
        let n = r.len() as f32;
        r.fold([0.0f32; 2], |a, k| {
            [a[0] + points[k][0] / n, a[1] + points[k][1] / n]
        })
    };
    let (l, r) = (centre(36..42), centre(42..48));
    let (cx, cy) = (0.5 * (l[0] + r[0]), 0.5 * (l[1] + r[1]));
    let (dx, dy) = (r[0] - l[0], r[1] - l[1]);
    let d2 = dx * dx + dy * dy;
    // multiply by the conjugate of (dx, dy) / |d|^2: rotation and scale in one step
    points
        .iter()
        .map(|p| {
            let (x, y) = (p[0] - cx, p[1] - cy);
            [(x * dx + y * dy) / d2, (-x * dy + y * dx) / d2]
        })
        .collect()
}

fn mean_shape(shapes: &[Vec<[f32; 2]>]) -> Vec<[f32; 2]> {
    let n = shapes.len() as f32;
    (0..68)
        .map(|k| {
            shapes
                .iter()
                .fold([0.0f32; 2], |a, s| [a[0] + s[k][0] / n, a[1] + s[k][1] / n])
        })
        .collect()
}

/// Frontal, neutral faces of sampled identities, projected orthographically (model x right,
/// y down: the image axes of a face looking at the camera).
fn procedural_mean(n: usize) -> Vec<[f32; 2]> {
    let model = MorphableModel::new(7);
    let map = ibug68_landmark_map(&model.topology);
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(11);
    let shapes: Vec<Vec<[f32; 2]>> = (0..n)
        .map(|_| {
            let verts = model.neutral(&IdentityParams::sample(&mut rng));
            let lm = map.vertices_for(|v| [verts[v][0], verts[v][1]]);
            eye_aligned(&lm.iter().map(|&v| [verts[v][0], verts[v][1]]).collect::<Vec<_>>())
        })
        .collect();
    mean_shape(&shapes)
}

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
    let ds =
        facecap::io::dataset::Dataset::open(Path::new(&dir), &facecap::io::dataset::DatasetOptions::new())
            .map_err(|e| format!("{dir}: {e}"))?;
    if ds.scheme.n_points != 68 || ds.samples.is_empty() {
        return Err(format!(
            "{dir}: needs 68-point annotations, found {} points in {} faces",
            ds.scheme.n_points,
            ds.samples.len()
        )
        .into());
    }
    let real: Vec<Vec<[f32; 2]>> = ds
        .samples
        .iter()
        .map(|s| eye_aligned(&s.shape.points().collect::<Vec<_>>()))
        .collect();
    let real = mean_shape(&real);
    let synth = procedural_mean(n);
    let dist = |k: usize| ((synth[k][0] - real[k][0]).powi(2) + (synth[k][1] - real[k][1]).powi(2)).sqrt();
    println!(
        "{} annotated faces in {dir} against {n} procedural faces (frontal, neutral)",
        ds.samples.len()
    );
    for (name, r) in GROUPS {
        let g = r.clone().map(dist).sum::<f32>() / r.len() as f32;
        println!("{name:6} {:5.1} % of the inter-pupil distance", 100.0 * g);
    }
    println!("all    {:5.1} %", 100.0 * (0..68).map(dist).sum::<f32>() / 68.0);
    println!("landmark  real x, y  procedural x, y  offset x, y (% inter-pupil)");
    for k in 0..68 {
        println!(
            "{k:2}  {:7.3} {:7.3}  {:7.3} {:7.3}  {:6.1} {:6.1}",
            real[k][0],
            real[k][1],
            synth[k][0],
            synth[k][1],
            100.0 * (synth[k][0] - real[k][0]),
            100.0 * (synth[k][1] - real[k][1])
        );
    }
    Ok(())
}
