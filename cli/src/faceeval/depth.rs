//! `faceeval depth`: the Table 5.2 analogue on tracked synthetic videos: depth RMSE (mm) over
//! the face and over the accessories for the face model alone, generic DTAM and the face prior.

use anyhow::{Context, Result};
use facecap::depth::output::write_png;
use facecap::eval::depth::{score_video, RegionErrors};
use facecap::io::atomic::{create_dir_all, write_atomic_bytes};
use std::fmt::Write as _;
use std::path::PathBuf;

#[derive(Debug, clap::Args)]
pub struct DepthArgs {
    /// A video folder with ground truth (facesynth video: depth/ and masks/) and its facetrack
    /// output, as VIDEO=TRACK (repeatable).
    #[arg(long = "video", required = true)]
    pub videos: Vec<String>,
    /// Report folder: depth.md, depth.json, and per video the depth and error panels.
    #[arg(long)]
    pub out: PathBuf,
    /// Depth options (configs/depth.toml); the face-prior run uses them, DTAM the same in DTAM mode.
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Use the tracked relative poses as they are, without the photometric refinement
    /// (`align.enabled = false`; the thesis's setting, and the right one for an oracle track).
    #[arg(long)]
    pub tracked_poses: bool,
    /// Score at most this many clusters per video (the largest).
    #[arg(long, default_value_t = 3)]
    pub max_clusters: usize,
}

fn row(name: &str, r: &RegionErrors) -> String {
    format!(
        "| {name} | {:.2} | {:.2} | {:.2} | {:.2} | {:.2} |",
        r.overall().rmse(),
        r.face.rmse(),
        r.accessories().rmse(),
        r.glasses.rmse(),
        r.hair.rmse()
    )
}

pub fn run(args: &DepthArgs) -> Result<()> {
    let spec = crate::facedepth::depth_params(args.config.as_deref(), false, args.tracked_poses)?
        .check()
        .context("depth options")?;
    create_dir_all(&args.out)?;
    let mut md = String::from(
        "# Depth reconstruction on the synthetic benchmark videos (thesis Table 5.2 analogue)\n\n",
    );
    writeln!(md, "Depth RMSE in mm against the rendered ground truth on each scored cluster's reference frame, the same pixels for every method (the head's pixels inside the face model's silhouette grown by {} px). `model` is the tracked face model alone (off its silhouette: the nearest silhouette depth). The 'one scale per map' rows multiply each map by the factor that makes its median ratio to the truth on the face 1: monocular landmarks fix a face's distance only up to its size.\n", spec.params.domain_margin_px)?;
    let mut all = (
        RegionErrors::default(),
        RegionErrors::default(),
        RegionErrors::default(),
    );
    let mut scaled = all;
    let mut json = Vec::new();
    for v in &args.videos {
        let (video, track) = v
            .split_once('=')
            .with_context(|| format!("--video `{v}`: expected VIDEO=TRACK"))?;
        let (video, track) = (PathBuf::from(video), PathBuf::from(track));
        let name = video
            .file_name()
            .map_or_else(|| "video".to_string(), |n| n.to_string_lossy().into_owned());
        let face = crate::facetrain::scdm::face_model_for(None, &video)?;
        let (score, panels) = score_video(&video, &track, &face, &spec, args.max_clusters)
            .with_context(|| format!("scoring {}", video.display()))?;
        writeln!(
            md,
            "## {name}\n\n{} tracked frames, {} expression clusters; scored clusters:\n",
            score.tracked_frames, score.n_clusters
        )?;
        writeln!(md, "| cluster | reference | measurements | parallax (deg) | model | DTAM | prior | pose refinement (deg, median / max) | relative rotation error, tracked -> used (deg, median) | cost volume (ms) | DTAM solve (ms) | prior solve (ms) |\n|---:|---|---:|---:|---:|---:|---:|---|---|---:|---:|---:|")?;
        for c in &score.clusters {
            writeln!(
                md,
                "| {} | {} | {} | {:.1} | {:.2} | {:.2} | {:.2} | {} | {} | {:.0} | {:.0} | {:.0} |",
                c.cluster,
                c.reference,
                c.measurements,
                c.parallax_deg,
                c.model.overall().rmse(),
                c.dtam.overall().rmse(),
                c.prior.overall().rmse(),
                c.alignment.map_or_else(
                    || "off".to_string(),
                    |a| format!(
                        "{:.2} / {:.2}",
                        a.median_rotation_change_deg, a.max_rotation_change_deg
                    )
                ),
                c.relative_rotation.map_or_else(
                    || "-".to_string(),
                    |e| format!("{:.2} -> {:.2}", e.tracked_median_deg, e.used_median_deg)
                ),
                c.volume_ms,
                c.dtam_ms,
                c.prior_ms
            )?;
        }
        writeln!(
            md,
            "\n| method | overall | face | accessories | glasses | hair |\n|---|---:|---:|---:|---:|---:|"
        )?;
        writeln!(
            md,
            "{}\n{}\n{}\n{}\n{}\n{}\n",
            row("model alone", &score.model),
            row("generic DTAM", &score.dtam),
            row("face prior", &score.prior),
            row("model alone, one scale per map", &score.model_scaled),
            row("generic DTAM, one scale per map", &score.dtam_scaled),
            row("face prior, one scale per map", &score.prior_scaled)
        )?;
        if let Some(p) = panels {
            let dir = args.out.join(&name);
            create_dir_all(&dir)?;
            write_png(&dir.join("depth_truth_model_dtam_prior.png"), &p.depth)?;
            write_png(&dir.join("error_model_dtam_prior.png"), &p.errors)?;
            writeln!(md, "![depth]({name}/depth_truth_model_dtam_prior.png)\n\n![errors]({name}/error_model_dtam_prior.png)\n")?;
        }
        all.0.merge(&score.model);
        all.1.merge(&score.dtam);
        all.2.merge(&score.prior);
        scaled.0.merge(&score.model_scaled);
        scaled.1.merge(&score.dtam_scaled);
        scaled.2.merge(&score.prior_scaled);
        json.push((name, score));
    }
    writeln!(md, "## All videos (pooled pixels)\n\n| method | overall | face | accessories | glasses | hair |\n|---|---:|---:|---:|---:|---:|")?;
    writeln!(
        md,
        "{}\n{}\n{}\n{}\n{}\n{}",
        row("model alone", &all.0),
        row("generic DTAM", &all.1),
        row("face prior", &all.2),
        row("model alone, one scale per map", &scaled.0),
        row("generic DTAM, one scale per map", &scaled.1),
        row("face prior, one scale per map", &scaled.2)
    )?;
    write_atomic_bytes(args.out.join("depth.md"), md.as_bytes())?;
    write_atomic_bytes(args.out.join("depth.json"), &serde_json::to_vec_pretty(&json)?)?;
    print!("{md}");
    Ok(())
}
