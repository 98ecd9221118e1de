//! Scoring the dense stage against a synthetic video's ground truth: precision and recall of
//! the vertices its occlusion test excluded against the generator's visibility labels
//! (`masks/*.png`), and the texture error (learned texture against the texture lifted from
//! the frames with the true parameters, per texel, grey levels; Table 4.1's third column).

use crate::face3d::{Camera, FaceModel};
use crate::fit::rigid::Rigid;
use crate::fit::PinholeCamera;
use crate::runtime::dense::image::GrayF32;
use crate::runtime::dense::texture::TextureBuilder;
use crate::runtime::dense::video::{MASK_EXCLUDED, MASK_KEPT};
use crate::runtime::dense::{DenseSpec, DenseTracker, FaceTexture};
use crate::{Error, Result};
use nalgebra::{Matrix3, Vector3};
use serde::Serialize;
use std::path::Path;

/// Label values of `masks/*.png` (facecap-synth's `video::labels`, listed in `video.json`).
const LABEL_FACE: u8 = 1;
/// Hand, glasses, hair, flat occluder: what covers the face.
const LABEL_OCCLUDERS: [u8; 4] = [2, 3, 4, 5];

/// Counts of excluded / kept vertices against the truth, over a set of frames.
#[derive(Clone, Debug, Default, Serialize)]
pub struct OcclusionCounts {
    pub frames: usize,
    pub true_positive: usize,
    pub false_positive: usize,
    pub false_negative: usize,
    pub true_negative: usize,
}

impl OcclusionCounts {
    pub fn precision(&self) -> f64 {
        self.true_positive as f64 / (self.true_positive + self.false_positive).max(1) as f64
    }

    pub fn recall(&self) -> f64 {
        self.true_positive as f64 / (self.true_positive + self.false_negative).max(1) as f64
    }
}

/// Occlusion scores on the frames with a hand event and on every frame.
#[derive(Clone, Debug, Default, Serialize)]
pub struct OcclusionScores {
    pub hand_frames: OcclusionCounts,
    pub all_frames: OcclusionCounts,
}

fn read_gray(path: &Path) -> Result<image::GrayImage> {
    Ok(image::open(path)
        .map_err(|e| Error::Image {
            path: path.to_path_buf(),
            msg: e.to_string(),
        })?
        .into_luma8())
}

fn frame_json(video: &Path, name: &str) -> Result<serde_json::Value> {
    let path = video.join(format!("{name}.json"));
    let text = std::fs::read_to_string(&path).map_err(|e| Error::io(&path, e))?;
    serde_json::from_str(&text).map_err(|e| Error::parse(&path, 1, e.to_string()))
}

/// The file stems of the image files in `dir` (a synthetic video's frames, a track's per-frame
/// images), in natural order.
pub fn frame_names(dir: &Path) -> Result<Vec<String>> {
    Ok(crate::io::video::list_frames(dir)?
        .iter()
        .filter_map(|p| p.file_stem().map(|s| s.to_string_lossy().into_owned()))
        .collect())
}

/// Scores `pred/dense/vertices/*.png` against `video/masks/*.png`. A vertex pixel on a face
/// label is a negative, on a hand, glasses, hair or occluder label a positive; background
/// pixels (the track is off the face there) are not counted.
pub fn occlusion_scores(video: &Path, pred: &Path) -> Result<OcclusionScores> {
    let dir = pred.join("dense").join("vertices");
    let names = frame_names(&dir)?;
    let mut s = OcclusionScores::default();
    for name in names {
        let verts = read_gray(&dir.join(format!("{name}.png")))?;
        let mask_path = video.join("masks").join(format!("{name}.png"));
        if !mask_path.is_file() {
            continue;
        }
        let mask = read_gray(&mask_path)?;
        if mask.dimensions() != verts.dimensions() {
            return Err(Error::Dimension {
                context: format!("{}: mask size", mask_path.display()),
                expected: (verts.width() * verts.height()) as usize,
                got: (mask.width() * mask.height()) as usize,
            });
        }
        let hand = frame_json(video, &name)
            .ok()
            .and_then(|v| {
                v.get("events")
                    .and_then(|e| e.as_array())
                    .map(|a| a.iter().any(|x| x.as_str() == Some("hand")))
            })
            .unwrap_or(false);
        let mut c = OcclusionCounts {
            frames: 1,
            ..OcclusionCounts::default()
        };
        for (v, m) in verts.pixels().zip(mask.pixels()) {
            let (v, m) = (v[0], m[0]);
            if v != MASK_KEPT && v != MASK_EXCLUDED {
                continue;
            }
            let truth = if m == LABEL_FACE {
                false
            } else if LABEL_OCCLUDERS.contains(&m) {
                true
            } else {
                continue;
            };
            match (truth, v == MASK_EXCLUDED) {
                (true, true) => c.true_positive += 1,
                (false, true) => c.false_positive += 1,
                (true, false) => c.false_negative += 1,
                (false, false) => c.true_negative += 1,
            }
        }
        for t in if hand {
            vec![&mut s.hand_frames, &mut s.all_frames]
        } else {
            vec![&mut s.all_frames]
        } {
            t.frames += c.frames;
            t.true_positive += c.true_positive;
            t.false_positive += c.false_positive;
            t.false_negative += c.false_negative;
            t.true_negative += c.true_negative;
        }
    }
    Ok(s)
}

/// The true parameters of a synthetic frame: identity, expression, pose and camera.
pub struct TrueFrame {
    pub identity: Vec<f64>,
    pub expression: Vec<f64>,
    pub pose: Rigid,
    pub camera: PinholeCamera,
    pub hand: bool,
}

fn floats(v: Option<&serde_json::Value>) -> Option<Vec<f64>> {
    v?.as_array()?.iter().map(|x| x.as_f64()).collect()
}

/// A synthetic frame's camera-space mesh parameters (its JSON's `params`): identity,
/// expression, and the model-to-camera pose (rotation row-major, translation in mm); `None`
/// when one is missing or malformed. The one parser of them for every evaluator.
pub fn synthetic_params(p: &serde_json::Value) -> Option<(Vec<f64>, Vec<f64>, Rigid)> {
    let rows = p.get("rotation")?.as_array()?;
    let mut r = Matrix3::zeros();
    for (i, row) in rows.iter().enumerate().take(3) {
        let row = floats(Some(row))?;
        if row.len() != 3 {
            return None;
        }
        for (j, &x) in row.iter().enumerate() {
            r[(i, j)] = x;
        }
    }
    let t = floats(p.get("translation"))?;
    Some((
        floats(p.get("identity"))?,
        floats(p.get("expression"))?,
        Rigid {
            rotation: r,
            translation: Vector3::new(*t.first()?, *t.get(1)?, *t.get(2)?),
        },
    ))
}

/// Reads `video/<name>.json`'s parameters.
pub fn true_frame(video: &Path, name: &str) -> Result<TrueFrame> {
    let v = frame_json(video, name)?;
    let bad = || Error::Dataset {
        path: video.join(format!("{name}.json")),
        msg: "no synthetic parameters (params.identity/expression/rotation/translation/camera)".into(),
    };
    let p = v.get("params").ok_or_else(bad)?;
    let (identity, expression, pose) = synthetic_params(p).ok_or_else(bad)?;
    let cam: Camera = serde_json::from_value(p.get("camera").cloned().ok_or_else(bad)?).map_err(|_| bad())?;
    Ok(TrueFrame {
        identity,
        expression,
        pose,
        camera: PinholeCamera {
            fx: cam.fx as f64,
            fy: cam.fy as f64,
            cx: cam.cx as f64,
            cy: cam.cy as f64,
            k1: cam.k1 as f64,
            k2: cam.k2 as f64,
        },
        hand: v
            .get("events")
            .and_then(|e| e.as_array())
            .is_some_and(|a| a.iter().any(|x| x.as_str() == Some("hand"))),
    })
}

/// The reference texture of a synthetic video: the median over every `step`-th frame without a
/// hand of the frames lifted with the true parameters.
pub fn true_texture(
    model: &FaceModel,
    video: &Path,
    names: &[String],
    step: usize,
    spec: &DenseSpec,
) -> Result<FaceTexture> {
    let first = true_frame(
        video,
        names.first().ok_or_else(|| Error::Dataset {
            path: video.to_path_buf(),
            msg: "no frames".into(),
        })?,
    )?;
    let tracker = DenseTracker::new(model, &first.identity, first.camera, spec.clone());
    let mut b = TextureBuilder::new(&tracker.atlas);
    for name in names.iter().step_by(step.max(1)) {
        let t = true_frame(video, name)?;
        if t.hand {
            continue;
        }
        let img = GrayF32::from_gray(&read_gray(&video.join(format!("{name}.png")))?);
        b.add(&tracker.lift_frame(&img, &t.pose, &t.expression, None), true);
    }
    Ok(b.median(1))
}
