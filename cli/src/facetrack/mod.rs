//! `facetrack`: a video in, per-frame landmarks, head pose, expression, identity and meshes out.

use anyhow::{bail, Context, Result};
use facecap::fit::{FitParams, LandmarkFitter};
use facecap::io::dataset::{Dataset, DatasetOptions};
use facecap::io::video::open_video;
use facecap::runtime::any::AnyDetector;
use facecap::runtime::face_detect::{BoxMapping, FaceDetector, FaceDetectorParams};
use facecap::runtime::track::{
    DetectorFinder, FaceFinder, GivenBoxes, OutputOptions, SmoothingMode, TrackMode, TrackParams, Tracker,
};
use std::path::{Path, PathBuf};

#[derive(clap::Args, Debug)]
pub struct Args {
    /// The video: a folder of frames (png, jpg; sorted by name), a .y4m file, or any file
    /// ffmpeg reads (when ffmpeg is on PATH).
    #[arg(long)]
    pub video: PathBuf,
    /// Landmark model file (SDM, GSDM-PCA, GSDM-SC or SCDM, as written by facetrain).
    #[arg(long)]
    pub model: PathBuf,
    /// Run a 2D cascade on each face and on its mirror image and average the two shapes
    /// (test-time mirroring: steadier landmarks for twice the detection time; not for SCDM).
    #[arg(long)]
    pub test_mirror: bool,
    /// Output folder: pts/, track.jsonl, summary.json, and mesh/ and overlay/ on request.
    #[arg(long)]
    pub out: PathBuf,
    /// Tracking options as TOML (the fields of `TrackParams`, `[adapt]` for Algorithm 1;
    /// see configs/track.toml); the flags below override it.
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Fitting options as TOML (the fields of `FitParams`).
    #[arg(long)]
    pub fit_config: Option<PathBuf>,
    /// A stored face model (model-file kind `face-model`); without it the procedural model of
    /// the video folder's facesynth.toml, or of --synth-seed, is built.
    #[arg(long)]
    pub face_model: Option<PathBuf>,
    /// Seed of the procedural face model when neither --face-model nor a facesynth.toml says.
    #[arg(long, default_value_t = facecap_synth::config::DEFAULT_MODEL_SEED)]
    pub synth_seed: u64,
    /// Face boxes from this dataset folder (frames matched by name) instead of the face
    /// detector: the ground-truth boxes of a synthetic or annotated video.
    #[arg(long)]
    pub boxes_from: Option<PathBuf>,
    /// Box mapping from the face detector's boxes to the landmark model's convention (JSON
    /// written by `faceeval detect --write-mapping`); without it the detector's boxes are used
    /// as they are.
    #[arg(long)]
    pub face_box: Option<PathBuf>,
    /// The per-frame baseline: every frame from its own box with a cold fit, no tracking,
    /// adaptation or smoothing.
    #[arg(long)]
    pub per_frame: bool,
    /// Overrides the config's smoothing (off, causal, two-sided).
    #[arg(long)]
    pub smoothing: Option<String>,
    /// Write the mesh (OBJ + PLY, camera space) of every Nth frame.
    #[arg(long, default_value_t = 0)]
    pub mesh_every: usize,
    /// Write an overlay PNG (landmarks, mesh wireframe, pose axes, box) of every Nth frame.
    #[arg(long, default_value_t = 0)]
    pub overlay_every: usize,
    /// Stop after this many frames.
    #[arg(long)]
    pub max_frames: Option<usize>,
    /// Run the dense photometric stage after landmark tracking (thesis Algorithms 2-3): the
    /// person's texture learned from the video, every visible frontal vertex tracked by the
    /// photometric difference, occluders left out. Writes dense/ beside the usual outputs.
    #[arg(long)]
    pub dense: bool,
    /// Dense options as TOML (the fields of `DenseParams`, see configs/dense.toml).
    #[arg(long)]
    pub dense_config: Option<PathBuf>,
    /// Algorithm 2's outer iterations (1 or 2); overrides the dense config.
    #[arg(long)]
    pub dense_iterations: Option<usize>,
}

/// The dense options: the TOML file (if any), then `--dense-iterations`, validated; `None`
/// without `--dense`.
pub fn dense_params(args: &Args) -> Result<Option<facecap::runtime::dense::DenseSpec>> {
    if !args.dense {
        if args.dense_config.is_some() || args.dense_iterations.is_some() {
            bail!("--dense-config and --dense-iterations need --dense");
        }
        return Ok(None);
    }
    let mut p = match &args.dense_config {
        Some(path) => {
            let text =
                std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
            facecap::runtime::dense::DenseParams::from_toml(&text, &path.display().to_string())?
        }
        None => facecap::runtime::dense::DenseParams::default(),
    };
    if let Some(n) = args.dense_iterations {
        p.dense_iterations = n;
    }
    Ok(Some(p.check().with_context(|| {
        options_source("dense options", args.dense_config.as_deref())
    })?))
}

/// What a value error of an options file names: the file, or the options when there is none.
fn options_source(what: &str, path: Option<&Path>) -> String {
    path.map_or_else(|| what.to_string(), |p| format!("{what} in {}", p.display()))
}

/// The tracking options: the TOML file (if any), then the flags, validated.
pub fn track_params(args: &Args) -> Result<TrackParams> {
    let mut p = match &args.config {
        Some(path) => {
            let text =
                std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
            TrackParams::from_toml(&text, &path.display().to_string())?
        }
        None => TrackParams::default(),
    };
    if args.per_frame {
        p.mode = TrackMode::PerFrame;
    }
    if let Some(s) = &args.smoothing {
        p.smoothing = match s.as_str() {
            "off" => SmoothingMode::Off,
            "causal" => SmoothingMode::Causal,
            "two-sided" => SmoothingMode::TwoSided,
            other => bail!("--smoothing {other}: expected off, causal or two-sided"),
        };
    }
    p.check()
        .with_context(|| options_source("tracking options", args.config.as_deref()))?;
    Ok(p)
}

fn fit_params(path: Option<&Path>) -> Result<FitParams> {
    let p = match path {
        Some(path) => {
            let text =
                std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
            toml::from_str::<FitParams>(&text)
                .with_context(|| format!("{}: invalid fitting options", path.display()))?
        }
        None => FitParams::default(),
    };
    p.check()
        .with_context(|| options_source("fitting options", path))?;
    Ok(p)
}

/// Boxes per frame name from a dataset folder, in the video's frame order.
fn given_boxes(dataset: &Path, video: &Path) -> Result<GivenBoxes> {
    let ds = Dataset::open(dataset, &DatasetOptions::new())
        .with_context(|| format!("reading the boxes of {}", dataset.display()))?;
    let by_name: std::collections::HashMap<String, facecap::BBox> = ds
        .samples
        .iter()
        .filter_map(|s| Some((s.image_path.file_stem()?.to_string_lossy().into_owned(), s.bbox)))
        .collect();
    let frames = facecap::io::video::list_frames(video).with_context(|| {
        format!(
            "--boxes-from needs a frame folder as --video ({})",
            video.display()
        )
    })?;
    Ok(GivenBoxes(
        frames
            .iter()
            .map(|f| {
                f.file_stem()
                    .and_then(|s| by_name.get(s.to_string_lossy().as_ref()).copied())
            })
            .collect(),
    ))
}

pub fn run(args: &Args) -> Result<()> {
    // everything is checked before the first frame is read
    let params = track_params(args)?;
    let fit = fit_params(args.fit_config.as_deref())?;
    let dense = dense_params(args)?;
    let mut source =
        open_video(&args.video).with_context(|| format!("opening the video {}", args.video.display()))?;
    let detector = AnyDetector::load(&args.model)
        .and_then(|d| d.with_test_mirror(args.test_mirror))
        .with_context(|| format!("loading the landmark model {}", args.model.display()))?;
    let face = crate::facetrain::scdm::face_model_for_video(
        &args.video,
        args.face_model.as_deref(),
        args.synth_seed,
    )?;
    let fitter = LandmarkFitter::new(face, &fit).context("setting up the landmark fitter")?;
    let finder: Box<dyn FaceFinder> = match &args.boxes_from {
        Some(ds) => Box::new(given_boxes(ds, &args.video)?),
        None => {
            let mapping = match &args.face_box {
                Some(p) => {
                    BoxMapping::load(p).with_context(|| format!("reading the box mapping {}", p.display()))?
                }
                None => BoxMapping::identity(),
            };
            let detector =
                FaceDetector::new(&FaceDetectorParams::default()).context("loading the face detector")?;
            Box::new(DetectorFinder { detector, mapping })
        }
    };
    let (w, h) = source.size();
    let mut tracker =
        Tracker::new(detector, fitter, Some(finder), params.check()?, w, h).with_context(|| {
            format!(
                "{}: this landmark model cannot drive the face model",
                args.model.display()
            )
        })?;
    eprintln!("facetrack: {} -> {}", source.describe(), args.out.display());
    let options = OutputOptions {
        mesh_every: args.mesh_every,
        overlay_every: args.overlay_every,
    };
    let (summary, _) = facecap::runtime::track::video::track_video_with(
        source.as_mut(),
        &mut tracker,
        &args.out,
        options,
        args.max_frames,
        dense.as_ref(),
    )?;
    if let Some(d) = &summary.dense {
        eprintln!(
            "facetrack: dense stage: {} frames, {} vertices tracked ({} in the region), {} texels, \
             {:.1} % of visible vertices excluded on average, {:.1} ms per frame ({:.1} s)",
            d.frames,
            d.tracked_vertices,
            d.region_vertices,
            d.texels_known,
            100.0 * d.mean_excluded_share,
            d.ms_per_frame,
            d.wall_s
        );
    }
    eprintln!(
        "facetrack: {} frames: {} detected, {} tracked, {} re-detected, {} lost, {} blurry, {} unreadable; \
         identity v{}{}, focal {:.1} px; median {:.2} ms per frame ({:.2} tracked, {:.2} detection path), decode {:.2} ms",
        summary.frames,
        summary.detected,
        summary.tracked,
        summary.redetected,
        summary.lost,
        summary.blurry,
        summary.unreadable,
        summary.identity_versions,
        if summary.identity_frozen { " (frozen)" } else { "" },
        summary.final_focal,
        summary.median_track_ms,
        summary.median_tracked_frame_ms,
        summary.median_detection_frame_ms,
        summary.median_decode_ms,
    );
    Ok(())
}
