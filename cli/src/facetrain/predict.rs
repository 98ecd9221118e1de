//! `facetrain predict --model M.bin --dataset DIR [--split test] --out DIR`: writes one `.pts`
//! per image under `DIR`, at the image's key (mirroring the dataset's folders).

use anyhow::{Context, Result};
use facecap::io::{Dataset, DatasetOptions};
use facecap::runtime::family::AnyDetector;
use rayon::prelude::*;
use std::path::PathBuf;
use std::time::Instant;

#[derive(Debug, clap::Args)]
pub struct PredictArgs {
    /// A landmark model file: SDM, GSDM or SCDM (told apart by the file's kind).
    #[arg(long)]
    pub model: PathBuf,
    #[command(flatten)]
    pub data: crate::selection::DatasetSelection,
    /// Output folder: one .pts per image at its dataset key, and faces.csv (every face, its
    /// part and box, for outside tools such as scripts/dlib_ert.py).
    #[arg(long)]
    pub out: PathBuf,
    /// Also run a 2D cascade on each face's mirror image and average the two shapes
    /// (test-time mirroring, twice the time; not for SCDM).
    #[arg(long)]
    pub test_mirror: bool,
}

pub fn run(args: &PredictArgs) -> Result<()> {
    let det =
        AnyDetector::load(&args.model).with_context(|| format!("loading model {}", args.model.display()))?;
    let det = det
        .with_test_mirror(args.test_mirror)
        .with_context(|| format!("--test-mirror with model {}", args.model.display()))?;
    let (ds, idx) = args.data.open(DatasetOptions::new())?;
    let scheme = match &det {
        AnyDetector::Cascade(d) => &d.model().scheme,
        AnyDetector::Scdm(d) => &d.model().scheme,
    };
    scheme
        .check_dataset(&ds.scheme, &args.data.dataset)
        .with_context(|| format!("model {}", args.model.display()))?;
    facecap::io::create_dir_all(&args.out)?;
    write_faces_csv(args, &ds, &idx)?;
    let bar = facecap::progress::bar(idx.len() as u64, "predict");
    let t0 = Instant::now();
    let secs: Vec<f64> = idx
        .par_iter()
        .map(|&i| -> Result<f64> {
            let s = &ds.samples[i];
            let img = facecap::io::load_gray(&s.image_path)?;
            let t = Instant::now();
            let shape = det
                .detect(&img, &s.bbox)
                .with_context(|| format!("detecting in {}", s.image_path.display()))?;
            let dt = t.elapsed().as_secs_f64();
            let path = args.out.join(format!("{}.pts", s.key));
            if let Some(dir) = path.parent() {
                facecap::io::create_dir_all(dir)?;
            }
            facecap::io::write_pts(&path, &shape)?;
            bar.inc(1);
            Ok(dt)
        })
        .collect::<Result<_>>()?;
    bar.finish_and_clear();
    let mut sorted = secs.clone();
    sorted.sort_by(|a, b| a.total_cmp(b));
    let median_ms = 1e3 * sorted.get(sorted.len() / 2).copied().unwrap_or(0.0);
    println!(
        "wrote {} predictions to {} in {:.1} s (median {:.3} ms per face detection on {} threads, excluding image loading)",
        secs.len(),
        args.out.display(),
        t0.elapsed().as_secs_f64(),
        median_ms,
        rayon::current_num_threads()
    );
    Ok(())
}

/// `faces.csv`: every face of the dataset with its part (`predicted` = the faces predicted here,
/// `other` = the rest, e.g. the training share of a seeded split) and its box, 0-based pixels,
/// so an outside tool (scripts/dlib_ert.py) trains and tests on exactly the same faces and boxes.
fn write_faces_csv(args: &PredictArgs, ds: &Dataset, predicted: &[usize]) -> Result<()> {
    let chosen: std::collections::HashSet<usize> = predicted.iter().copied().collect();
    let header = ["image", "pts", "key", "part", "x", "y", "width", "height"].map(String::from);
    let rows = ds.samples.iter().enumerate().map(|(i, s)| {
        let part = if chosen.contains(&i) { "predicted" } else { "other" };
        [
            s.image_path.display().to_string(),
            s.pts_path.display().to_string(),
            s.key.clone(),
            part.to_string(),
            s.bbox.x.to_string(),
            s.bbox.y.to_string(),
            s.bbox.width.to_string(),
            s.bbox.height.to_string(),
        ]
    });
    facecap::io::write_csv(args.out.join("faces.csv"), std::iter::once(header).chain(rows))?;
    Ok(())
}
