//! `faceeval track`: score tracked videos (facetrack output folders) against a video's ground
//! truth: per-frame NME, jitter, expression smoothness, mesh and identity error, recovery.

use anyhow::{Context, Result};
use facecap::eval::metrics::Normalisation;
use facecap::eval::series_plot::{Series, SeriesPlot};
use facecap::eval::table::{Cell, Table};
use facecap::eval::track::{score_track, truth_frames, TrackPrediction, TrackScores, TrackScoring};
use facecap::io::atomic::{create_dir_all, write_atomic_bytes};
use facecap::io::{Dataset, DatasetOptions};
use std::path::PathBuf;

#[derive(Debug, clap::Args)]
pub struct TrackArgs {
    /// The video's frame folder with its ground truth (.pts per frame; a facesynth video's
    /// sidecars add the 3D truth).
    #[arg(long)]
    pub dataset: PathBuf,
    /// A facetrack output folder as NAME=DIR (repeatable).
    #[arg(long = "pred", required = true)]
    pub preds: Vec<String>,
    /// Report folder (tracks.md / .csv / .json, per_frame.csv, plots).
    #[arg(long)]
    pub out: PathBuf,
    /// The face model the video was rendered with (default: the folder's facesynth.toml).
    #[arg(long)]
    pub face_model: Option<PathBuf>,
    /// Score the mesh of every Nth frame (0: no mesh error).
    #[arg(long, default_value_t = 5)]
    pub mesh_every: usize,
    /// inter-pupil, inter-ocular or bbox.
    #[arg(long, default_value = "inter-pupil")]
    pub norm: String,
}

fn num(v: f64, decimals: usize) -> Cell {
    Cell::Number { value: v, decimals }
}

/// The table of every method's scores.
pub fn scores_table(title: &str, scores: &[TrackScores]) -> Table {
    let mut t = Table::new(
        title,
        [
            "method",
            "frames",
            "lost (%)",
            "NME mean (%)",
            "NME median (%)",
            "failure > 8 % (%)",
            "jitter (% IPD)",
            "motion error (% IPD)",
            "expression change",
            "mesh (% IPD)",
            "mesh (mm)",
            "identity (mm)",
            "mean face (mm)",
            "recovery (frames)",
            "re-acquired (frames)",
        ]
        .map(String::from)
        .to_vec(),
    );
    for s in scores {
        let events = |v: &[Option<usize>]| {
            let cells: Vec<String> = v
                .iter()
                .map(|r| r.map_or_else(|| "never".to_string(), |n| n.to_string()))
                .collect();
            Cell::Text(if cells.is_empty() {
                "-".into()
            } else {
                cells.join(" ")
            })
        };
        t.push(vec![
            Cell::Text(s.method.clone()),
            Cell::Count(s.frames),
            num(100.0 * s.lost_share, 1),
            num(100.0 * s.nme_mean, 2),
            num(100.0 * s.nme_median, 2),
            num(100.0 * s.failure_share, 1),
            num(s.jitter, 3),
            num(s.motion_error, 3),
            num(s.expression_change, 4),
            num(s.mesh_error, 2),
            num(s.mesh_error_mm, 2),
            num(s.identity_mesh_mm, 2),
            num(s.mean_face_mesh_mm, 2),
            events(&s.recovery_frames),
            events(&s.reacquire_frames),
        ]);
    }
    t
}

pub fn run(args: &TrackArgs) -> Result<()> {
    let norm: Normalisation = serde_json::from_value(serde_json::Value::String(args.norm.clone()))
        .with_context(|| format!("--norm {}: expected inter-pupil, inter-ocular or bbox", args.norm))?;
    let preds: Vec<(String, PathBuf)> = args
        .preds
        .iter()
        .map(|a| {
            a.split_once('=')
                .map(|(n, d)| (n.trim().to_string(), PathBuf::from(d)))
                .filter(|(n, d)| !n.is_empty() && !d.as_os_str().is_empty())
                .with_context(|| format!("--pred `{a}`: expected NAME=DIR"))
        })
        .collect::<Result<_>>()?;
    let ds = Dataset::open(&args.dataset, &DatasetOptions::new())
        .with_context(|| format!("reading the video's ground truth {}", args.dataset.display()))?;
    let truth = truth_frames(&ds);
    let model = if args.mesh_every > 0 && truth.iter().any(|t| t.params.is_some()) {
        Some(crate::facetrain::scdm::face_model_for(
            args.face_model.as_deref(),
            &args.dataset,
        )?)
    } else {
        None
    };
    let mut scores = Vec::new();
    for (name, dir) in &preds {
        let p = TrackPrediction::load(name, dir)
            .with_context(|| format!("reading the track {}", dir.display()))?;
        let s = score_track(
            &ds,
            &truth,
            &p,
            model.as_ref(),
            TrackScoring {
                norm,
                mesh_every: args.mesh_every,
            },
        )
        .with_context(|| format!("scoring {name}"))?;
        scores.push((s, p));
    }
    create_dir_all(&args.out)?;
    let only: Vec<TrackScores> = scores.iter().map(|(s, _)| s.clone()).collect();
    let table = scores_table(&format!("Tracking on {}", args.dataset.display()), &only);
    write_atomic_bytes(args.out.join("tracks.md"), table.to_markdown().as_bytes())?;
    write_atomic_bytes(args.out.join("tracks.csv"), table.to_csv().as_bytes())?;
    let json = serde_json::to_vec_pretty(&serde_json::json!({ "dataset": args.dataset, "methods": only }))?;
    write_atomic_bytes(args.out.join("tracks.json"), &json)?;
    let mut w = csv::Writer::from_writer(Vec::new());
    w.write_record(["method", "frame", "name", "nme", "status", "total_ms"])?;
    for (s, p) in &scores {
        for (i, t) in truth.iter().enumerate() {
            let r = p.records.iter().find(|r| r.name == t.name);
            w.write_record([
                s.method.clone(),
                i.to_string(),
                t.name.clone(),
                format!("{:.6}", s.per_frame_nme[i]),
                r.map_or_else(|| "missing".into(), |r| r.status.clone()),
                r.map_or_else(String::new, |r| format!("{:.3}", r.timings.total_ms)),
            ])?;
        }
    }
    write_atomic_bytes(args.out.join("per_frame.csv"), &w.into_inner()?)?;
    SeriesPlot {
        title: "Landmark error per frame".into(),
        x_label: "frame".into(),
        y_label: format!("NME ({}, %)", norm.name()),
        series: scores
            .iter()
            .map(|(s, _)| Series {
                label: s.method.clone(),
                points: s
                    .per_frame_nme
                    .iter()
                    .enumerate()
                    .map(|(i, e)| (i as f64, 100.0 * e))
                    .collect(),
            })
            .collect(),
    }
    .write(&args.out, "nme_per_frame")?;
    // Fig. 4.14: the first expression coefficients over time, per method
    let mut series = Vec::new();
    for (s, _) in &scores {
        for k in 0..3 {
            series.push(Series {
                label: format!("{} e{k}", s.method),
                points: s
                    .per_frame_expression
                    .iter()
                    .enumerate()
                    .map(|(i, e)| {
                        (
                            i as f64,
                            e.as_ref().and_then(|e| e.get(k).copied()).unwrap_or(f64::NAN),
                        )
                    })
                    .collect(),
            });
        }
    }
    SeriesPlot {
        title: "Expression coefficients".into(),
        x_label: "frame".into(),
        y_label: "coefficient".into(),
        series,
    }
    .write(&args.out, "expression")?;
    SeriesPlot {
        title: "Time per frame".into(),
        x_label: "frame".into(),
        y_label: "ms".into(),
        series: scores
            .iter()
            .map(|(s, p)| Series {
                label: s.method.clone(),
                points: p
                    .records
                    .iter()
                    .map(|r| (r.frame as f64, r.timings.total_ms))
                    .collect(),
            })
            .collect(),
    }
    .write(&args.out, "latency")?;
    println!("{}", table.to_markdown());
    Ok(())
}
