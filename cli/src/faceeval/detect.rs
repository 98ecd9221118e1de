//! `faceeval detect --dataset DIR --out DIR [--model M] [--write-mapping FILE]`: the face
//! detector's rate, box error per yaw bin, speed and NME cost (`facecap::eval::face_detect`).

use anyhow::{Context, Result};
use clap::Args;
use facecap::eval::face_detect::{evaluate_detector, BoxTarget, DetectEvalOptions};
use facecap::eval::Normalisation;
use facecap::io::{create_dir_all, write_atomic_bytes, Dataset, DatasetOptions};
use facecap::runtime::any::AnyDetector;
use facecap::runtime::face_detect::{BoxMapping, FaceDetector, FaceDetectorParams};
use std::fmt::Write as _;
use std::path::PathBuf;

#[derive(Args, Debug)]
pub struct DetectArgs {
    /// Dataset folder (images beside .pts files) or manifest.csv.
    #[arg(long)]
    pub dataset: PathBuf,
    /// Box convention to map detections to: `dataset` (the dataset's boxes, what its models
    /// trained with) or `landmark-box-xS` (tight landmark box scaled by S, e.g. 1.10).
    #[arg(long, default_value = "dataset")]
    pub target: String,
    /// Share of faces the mapping is learned on; the rest are measured.
    #[arg(long, default_value_t = 0.5)]
    pub learn_fraction: f64,
    /// Seed of the learn / measure split (Dataset::split_seeded).
    #[arg(long, default_value_t = 7)]
    pub seed: u64,
    /// Measure every face with this mapping file instead of learning one.
    #[arg(long)]
    pub mapping: Option<PathBuf>,
    /// Write the learned mapping (JSON) here.
    #[arg(long)]
    pub write_mapping: Option<PathBuf>,
    /// A landmark model to run from the dataset's and from the mapped detector boxes.
    #[arg(long)]
    pub model: Option<PathBuf>,
    /// Normalising distance of the NME: inter-pupil, inter-ocular or bbox.
    #[arg(long, default_value = "inter-pupil")]
    pub norm: String,
    /// IoU with the target box from which a mapped detection counts as detected.
    #[arg(long, default_value_t = 0.5)]
    pub iou: f64,
    #[arg(long, default_value_t = FaceDetectorParams::default().min_face_size)]
    pub min_face_size: u32,
    #[arg(long, default_value_t = FaceDetectorParams::default().score_threshold)]
    pub score_threshold: f64,
    #[arg(long, default_value_t = FaceDetectorParams::default().pyramid_scale)]
    pub pyramid_scale: f32,
    #[arg(long, default_value_t = FaceDetectorParams::default().window_step)]
    pub window_step: u32,
    /// In-plane angles (degrees) searched besides upright, comma-separated, e.g. -30,30.
    #[arg(long, value_delimiter = ',', allow_negative_numbers = true)]
    pub extra_rolls: Vec<f32>,
    /// Output folder: summary.md, detect.{md,csv}, nme.{md,csv}, per_face.csv, mapping.json.
    #[arg(long)]
    pub out: PathBuf,
    #[arg(long, default_value = "Face detector")]
    pub title: String,
    /// Hide progress bars.
    #[arg(long)]
    pub quiet: bool,
}

pub fn run(args: &DetectArgs) -> Result<()> {
    facecap::progress::set_quiet(args.quiet);
    let params = FaceDetectorParams::new()
        .min_face_size(args.min_face_size)
        .score_threshold(args.score_threshold)
        .pyramid_scale(args.pyramid_scale)
        .window_step(args.window_step)
        .extra_rolls_deg(args.extra_rolls.clone())
        .check()
        .context("detector settings")?;
    let norm: Normalisation = args.norm.parse().context("--norm")?;
    let target: BoxTarget = args.target.parse().context("--target")?;
    let mapping = match &args.mapping {
        Some(p) => Some(BoxMapping::load(p).with_context(|| format!("--mapping {}", p.display()))?),
        None => None,
    };
    let options = DetectEvalOptions {
        target,
        learn_fraction: args.learn_fraction,
        seed: args.seed,
        iou_threshold: args.iou,
        mapping,
        norm,
        ..DetectEvalOptions::default()
    };
    let detector = FaceDetector::new(&params).context("loading the face detector")?;
    let dataset = Dataset::open(&args.dataset, &DatasetOptions::default())
        .with_context(|| format!("opening dataset {}", args.dataset.display()))?;
    let model = match &args.model {
        Some(p) => Some(AnyDetector::load(p).with_context(|| format!("loading model {}", p.display()))?),
        None => None,
    };
    let eval =
        evaluate_detector(&detector, &dataset, model.as_ref(), &options).context("measuring the detector")?;

    create_dir_all(&args.out)?;
    let table = eval.table();
    let nme = eval.nme_table();
    let (med_ms, mean_ms) = eval.detect_ms();
    let mut md = format!("# {}\n\n", args.title);
    let _ = writeln!(
        md,
        "- dataset: `{}` ({} faces)",
        args.dataset.display(),
        dataset.len()
    );
    let _ = writeln!(md, "- detector: SeetaFace frontal (rustface), {params:?}");
    let _ = writeln!(md, "- split: {}", eval.split);
    let _ = writeln!(md, "- detect time per image: median {med_ms:.1} ms, mean {mean_ms:.1} ms (one thread, images one after another)");
    let paired_all = eval.rows.iter().filter(|r| r.detection.is_some()).count();
    let _ = writeln!(
        md,
        "- paired (a detection centred in the landmark box) over every face: {paired_all} of {}",
        eval.rows.len()
    );
    let m = &eval.mapping;
    let _ = writeln!(
        md,
        "- mapping to `{}`: dx {:.4}, dy {:.4}, scale_x {:.4}, scale_y {:.4} (from {} pairs; per-pair MAD {:.3?})",
        m.target, m.dx, m.dy, m.scale_x, m.scale_y, m.pairs, m.spread
    );
    if let Some(p) = &args.model {
        let _ = writeln!(md, "- landmark model: `{}`", p.display());
    }
    md.push('\n');
    md.push_str(&table.to_markdown());
    write_atomic_bytes(args.out.join("detect.md"), table.to_markdown().as_bytes())?;
    write_atomic_bytes(args.out.join("detect.csv"), table.to_csv().as_bytes())?;
    if let Some(t) = &nme {
        md.push('\n');
        md.push_str(&t.to_markdown());
        write_atomic_bytes(args.out.join("nme.md"), t.to_markdown().as_bytes())?;
        write_atomic_bytes(args.out.join("nme.csv"), t.to_csv().as_bytes())?;
    }
    write_atomic_bytes(args.out.join("summary.md"), md.as_bytes())?;
    write_atomic_bytes(args.out.join("per_face.csv"), &eval.per_face_csv()?)?;
    eval.mapping.save(&args.out.join("mapping.json"))?;
    if let Some(p) = &args.write_mapping {
        eval.mapping
            .save(p)
            .with_context(|| format!("--write-mapping {}", p.display()))?;
    }
    print!("{md}");
    Ok(())
}
