//! The plots of `scripts/train-scale.sh`: training time and peak memory against the number of
//! training faces, from its `scale.csv` (columns `faces, samples, threads, train_s, peak_mb`).
//!
//!   cargo run --release --example scale_plot -- reports/train-scale/scale.csv reports/train-scale

use anyhow::{bail, Context, Result};
use facecap::eval::series_plot::{Series, SeriesPlot};
use std::path::Path;

#[derive(serde::Deserialize)]
struct Row {
    faces: f64,
    train_s: f64,
    peak_mb: f64,
}

fn main() -> Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let [csv_path, out] = args.as_slice() else {
        bail!("usage: scale_plot SCALE.csv OUT_DIR");
    };
    let mut rows: Vec<Row> = csv::Reader::from_path(csv_path)
        .with_context(|| format!("reading {csv_path}"))?
        .deserialize()
        .collect::<std::result::Result<_, _>>()
        .with_context(|| format!("parsing {csv_path}"))?;
    if rows.is_empty() {
        bail!("{csv_path}: no rows");
    }
    rows.sort_by(|a, b| a.faces.total_cmp(&b.faces));
    let series = |label: &str, y: fn(&Row) -> f64| Series {
        label: label.into(),
        points: rows.iter().map(|r| (r.faces / 1000.0, y(r))).collect(),
    };
    let plots = [
        (
            "time",
            "training time (s)",
            series("GSDM-SC training", |r| r.train_s),
        ),
        (
            "memory",
            "peak resident memory (GB)",
            series("GSDM-SC training", |r| r.peak_mb / 1024.0),
        ),
    ];
    for (stem, y_label, s) in plots {
        SeriesPlot {
            title: format!("{y_label} against the training-set size"),
            x_label: "training faces (thousands; mirrors and 10 perturbations each)".into(),
            y_label: y_label.into(),
            series: vec![s],
        }
        .write(Path::new(out), stem)
        .with_context(|| format!("writing {out}/{stem}.png"))?;
    }
    Ok(())
}
