//! Dense-stage scores of track outputs on a synthetic video (what `scripts/bench-dense.sh`
//! adds to `faceeval track`'s table): occlusion precision / recall of the excluded vertices
//! against `masks/` (hand frames and all frames), and the texture error of each output's
//! texture against the texture lifted with the true parameters (grey levels per texel).
//! A landmark-only output has no texture: its running-mean texture is lifted from its
//! `track.jsonl` parameters, as the dense stage's first step does.
//!
//!   cargo run --release --example dense_scores -- data/videos/track-video-1 \
//!       landmarks=out/v1/landmarks dense-1=out/v1/dense1 dense-2=out/v1/dense2 > scores.json

use anyhow::{bail, Context, Result};
use facecap::eval::dense::{frame_names, occlusion_scores, true_texture};
use facecap::fit::rigid::{exp_so3, Rigid};
use facecap::fit::PinholeCamera;
use facecap::runtime::dense::image::GrayF32;
use facecap::runtime::dense::texture::TextureBuilder;
use facecap::runtime::dense::video::read_texture;
use facecap::runtime::dense::{DenseParams, DenseTracker};
use facecap::runtime::track::read_track;
use nalgebra::Vector3;
use std::path::{Path, PathBuf};

fn main() -> Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let Some((video, preds)) = args.split_first() else {
        bail!("usage: dense_scores VIDEO LABEL=DIR...");
    };
    let video = PathBuf::from(video);
    let model = facecap_synth::morphable::face_model_for(None, &video)?;
    let spec = DenseParams::default().check()?;
    let names = frame_names(&video)?;
    let truth = true_texture(&model, &video, &names, 5, &spec)?;
    let mut out = serde_json::Map::new();
    for p in preds {
        let (label, dir) = p.split_once('=').context("LABEL=DIR")?;
        let dir = Path::new(dir);
        let tex_path = dir.join("dense").join("texture.png");
        let texture = if tex_path.is_file() {
            read_texture(&tex_path)?
        } else {
            landmark_texture(&model, &video, dir, &spec)?
        };
        let (err, shared) = texture.mean_abs_difference(&truth);
        let (err_affine, _) = texture.mean_abs_difference_affine(&truth);
        let occ = if dir.join("dense").join("vertices").is_dir() {
            Some(occlusion_scores(&video, dir)?)
        } else {
            None
        };
        out.insert(
            label.to_string(),
            serde_json::json!({
                "texture_error": err,
                "texture_error_affine": err_affine,
                "texture_texels": shared,
                "occlusion": occ.as_ref().map(|o| serde_json::json!({
                    "hand_precision": o.hand_frames.precision(),
                    "hand_recall": o.hand_frames.recall(),
                    "all_precision": o.all_frames.precision(),
                    "all_recall": o.all_frames.recall(),
                    "counts": o,
                })),
            }),
        );
    }
    println!("{}", serde_json::to_string_pretty(&out)?);
    Ok(())
}

/// The running-mean texture of a landmark-only track (its good frames, its own parameters).
fn landmark_texture(
    model: &facecap::face3d::FaceModel,
    video: &Path,
    dir: &Path,
    spec: &facecap::runtime::dense::DenseSpec,
) -> Result<facecap::runtime::dense::FaceTexture> {
    let records = read_track(&dir.join("track.jsonl"))?;
    let last = records
        .iter()
        .rev()
        .find(|r| r.rotation.is_some())
        .context("no tracked frame")?;
    let first_img = image::open(video.join(format!("{}.png", last.name)))?.into_luma8();
    let camera = PinholeCamera::centred(last.focal, first_img.width(), first_img.height());
    let tracker = DenseTracker::new(model, &last.identity, camera, spec.clone());
    let mut b = TextureBuilder::new(&tracker.atlas);
    for r in &records {
        let (Some(w), Some(t), Some(e)) = (r.rotation, r.translation, &r.expression) else {
            continue;
        };
        if r.blurry || !(r.status == "tracked" || r.status == "detected") {
            continue;
        }
        let pose = Rigid {
            rotation: exp_so3(&Vector3::new(w[0], w[1], w[2])),
            translation: Vector3::new(t[0], t[1], t[2]),
        };
        let img = GrayF32::from_gray(&image::open(video.join(format!("{}.png", r.name)))?.into_luma8());
        b.add(&tracker.lift_frame(&img, &pose, e, None), false);
    }
    Ok(b.mean(spec.texture_min_count))
}
