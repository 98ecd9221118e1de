//! The dense stage on the frames of a landmark-tracked video: what `track_video` calls when
//! `facetrack --dense` is on. The tracked frames' pose, expression, identity and landmarks are
//! replaced by the dense results, so the same outputs (`pts/`, `track.jsonl`, meshes) carry
//! them; the learned texture, the iteration log and per-frame vertex masks go to `dense/`.

use super::params::DenseSpec;
use super::sequence::{DenseFrame, DenseInput, DenseIteration, DenseTracker};
use super::texture::FaceTexture;
use crate::fit::LandmarkFitter;
use crate::io::atomic::{create_dir_all, write_atomic_bytes};
use crate::runtime::track::tracker::{FrameStatus, TrackedFrame};
use crate::{Error, Result};
use image::GrayImage;
use serde::Serialize;
use std::collections::HashMap;
use std::path::Path;
use std::time::Instant;

/// Vertex mask values in `dense/vertices/*.png`.
pub const MASK_KEPT: u8 = 1;
pub const MASK_EXCLUDED: u8 = 2;

/// What the dense stage did over a video.
#[derive(Clone, Debug, Default, Serialize)]
pub struct DenseSummary {
    pub frames: usize,
    pub tracked_vertices: usize,
    pub region_vertices: usize,
    pub texels_known: usize,
    pub iterations: Vec<DenseIteration>,
    /// Mean share of visible vertices the occlusion test excluded.
    pub mean_excluded_share: f64,
    pub wall_s: f64,
    /// Dense-stage milliseconds per frame (wall time over the frames it tracked).
    pub ms_per_frame: f64,
}

/// Refines `frames` in place with the dense stage; `grays` holds each frame's grey image by
/// frame index. Returns the per-frame dense results (in `frames` order), the texture and a
/// summary.
pub fn refine_frames(
    frames: &mut [TrackedFrame],
    grays: &HashMap<usize, GrayImage>,
    fitter: &LandmarkFitter,
    spec: &DenseSpec,
) -> Result<(Vec<DenseFrame>, FaceTexture, DenseSummary)> {
    let started = Instant::now();
    // The person: the identity of the last frame that has one (the adapted, usually frozen one).
    let Some(last) = frames.iter().rev().find(|f| f.pose.is_some()) else {
        return Err(Error::Numerical {
            context: "dense tracking".into(),
            msg: "no frame of the video was tracked".into(),
        });
    };
    let identity = last.identity.clone();
    let camera = last.camera;
    let tracker = DenseTracker::new(fitter.model(), &identity, camera, spec.clone());
    let mut images = Vec::with_capacity(frames.len());
    let mut inputs = Vec::with_capacity(frames.len());
    let (w, h) = grays.values().next().map_or((0, 0), |g| g.dimensions());
    for f in frames.iter() {
        let g = grays.get(&f.index).cloned();
        let ok = g.is_some();
        images.push(g.unwrap_or_else(|| GrayImage::new(w, h)));
        inputs.push(DenseInput {
            start: match (&f.pose, &f.expression, ok) {
                (Some(p), Some(e), true) => Some((*p, e.clone())),
                _ => None,
            },
            good: ok && !f.blurry && matches!(f.status, FrameStatus::Tracked | FrameStatus::Detected),
        });
    }
    let (dense, texture, log) = tracker.run(&images, &inputs);
    let mut excluded_share = Vec::new();
    for (f, d) in frames.iter_mut().zip(&dense) {
        let Some(p) = &d.params else { continue };
        f.pose = Some(p.pose);
        f.expression = Some(p.expression.clone());
        f.identity = identity.clone();
        f.landmarks = Some(tracker.landmarks(&p.pose, &p.expression));
        let visible = d.visible.iter().filter(|&&v| v).count();
        if visible > 0 {
            let ex = d
                .visible
                .iter()
                .zip(&d.occluded)
                .filter(|(&v, &o)| v && o)
                .count();
            excluded_share.push(ex as f64 / visible as f64);
        }
    }
    let n_dense = dense.iter().filter(|d| d.params.is_some()).count();
    let wall_s = started.elapsed().as_secs_f64();
    let summary = DenseSummary {
        frames: n_dense,
        tracked_vertices: tracker.tracked_vertices().len(),
        region_vertices: tracker.region.n_vertices(),
        texels_known: texture.known(),
        iterations: log,
        mean_excluded_share: excluded_share.iter().sum::<f64>() / excluded_share.len().max(1) as f64,
        wall_s,
        ms_per_frame: 1e3 * wall_s / n_dense.max(1) as f64,
    };
    Ok((dense, texture, summary))
}

fn png(img: &GrayImage, path: &Path) -> Result<()> {
    let mut buf = std::io::Cursor::new(Vec::new());
    img.write_to(&mut buf, image::ImageFormat::Png)
        .map_err(|e| Error::Image {
            path: path.to_path_buf(),
            msg: e.to_string(),
        })?;
    write_atomic_bytes(path, &buf.into_inner())
}

/// The texture as an 8-bit PNG: unknown texels 0, known ones clamped into 1..=255.
pub fn texture_image(t: &FaceTexture) -> GrayImage {
    GrayImage::from_fn(t.size as u32, t.size as u32, |x, y| {
        let v = t.value[y as usize * t.size + x as usize];
        image::Luma([v.map_or(0, |v| v.round().clamp(1.0, 255.0) as u8)])
    })
}

/// Reads a texture PNG written by [`write_dense_outputs`].
pub fn read_texture(path: &Path) -> Result<FaceTexture> {
    let img = image::open(path)
        .map_err(|e| Error::Image {
            path: path.to_path_buf(),
            msg: e.to_string(),
        })?
        .into_luma8();
    if img.width() != img.height() {
        return Err(Error::Image {
            path: path.to_path_buf(),
            msg: format!("a texture is square, this is {}x{}", img.width(), img.height()),
        });
    }
    Ok(FaceTexture {
        size: img.width() as usize,
        value: img
            .as_raw()
            .iter()
            .map(|&v| (v > 0).then_some(v as f32))
            .collect(),
    })
}

/// `dense/texture.png`, `dense/summary.json` and `dense/vertices/<name>.png` (per tracked
/// frame: the visible vertices' pixels, [`MASK_KEPT`] or [`MASK_EXCLUDED`]).
pub fn write_dense_outputs(
    out: &Path,
    names: &[String],
    dense: &[DenseFrame],
    texture: &FaceTexture,
    summary: &DenseSummary,
    size: (u32, u32),
) -> Result<()> {
    let dir = out.join("dense");
    create_dir_all(dir.join("vertices"))?;
    png(&texture_image(texture), &dir.join("texture.png"))?;
    let path = dir.join("summary.json");
    let bytes = serde_json::to_vec_pretty(summary).map_err(|e| Error::Dataset {
        path: path.clone(),
        msg: format!("cannot encode JSON: {e}"),
    })?;
    write_atomic_bytes(&path, &bytes)?;
    for (name, d) in names.iter().zip(dense) {
        if d.params.is_none() {
            continue;
        }
        let mut m = GrayImage::new(size.0, size.1);
        for ((p, &v), &o) in d.pixels.iter().zip(&d.visible).zip(&d.occluded) {
            let (x, y) = (p[0].round(), p[1].round());
            if v && x >= 0.0 && y >= 0.0 && (x as u32) < size.0 && (y as u32) < size.1 {
                let px = m.get_pixel_mut(x as u32, y as u32);
                px[0] = px[0].max(if o { MASK_EXCLUDED } else { MASK_KEPT });
            }
        }
        png(&m, &dir.join("vertices").join(format!("{name}.png")))?;
    }
    Ok(())
}
