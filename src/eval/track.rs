//! Scoring a tracked video against its ground truth (`faceeval track`): per-frame NME, jitter,
//! expression smoothness (Fig. 4.14), the mesh error where the video carries its 3D truth, the
//! frames needed to recover after the face comes back, and the share of frames lost.

use super::metrics::{centred_distance, centred_mesh_error, LandmarkNme, Normalisation};
use crate::face3d::FaceModel;
use crate::io::dataset::Dataset;
use crate::runtime::track::output::{read_track, FrameRecord};
use crate::stats::median;
use crate::{Error, Result, Shape};
use serde::Serialize;
use std::collections::HashMap;
use std::path::Path;

/// A frame fails above this NME (the 300-W convention), and a returning face counts as
/// recovered at the first frame below it.
pub const FAILURE_NME: f64 = 0.08;

/// One ground-truth frame of a video.
#[derive(Clone, Debug)]
pub struct TruthFrame {
    pub name: String,
    pub shape: Shape,
    /// At least half of the landmarks inside the image.
    pub face_in_frame: bool,
    /// The camera-space mesh's parameters when the video is synthetic: identity, expression,
    /// row-major rotation and translation.
    pub params: Option<TruthParams>,
}

#[derive(Clone, Debug)]
pub struct TruthParams {
    pub identity: Vec<f32>,
    pub expression: Vec<f32>,
    pub rotation: [[f32; 3]; 3],
    pub translation: [f32; 3],
}

fn truth_params(meta: &serde_json::Value) -> Option<TruthParams> {
    let (identity, expression, pose) = super::dense::synthetic_params(meta.get("params")?)?;
    let f32s = |v: Vec<f64>| v.into_iter().map(|x| x as f32).collect();
    let (r, t) = (pose.rotation, pose.translation);
    Some(TruthParams {
        identity: f32s(identity),
        expression: f32s(expression),
        rotation: std::array::from_fn(|i| std::array::from_fn(|j| r[(i, j)] as f32)),
        translation: [t.x as f32, t.y as f32, t.z as f32],
    })
}

/// The frames of a video folder that loads as a dataset, in name order.
pub fn truth_frames(ds: &Dataset) -> Vec<TruthFrame> {
    let mut frames: Vec<TruthFrame> = ds
        .samples
        .iter()
        .map(|s| {
            let inside = match s.image_size {
                Some((w, h)) => {
                    let n = s
                        .shape
                        .points()
                        .filter(|p| p[0] >= 0.0 && p[1] >= 0.0 && p[0] < w as f32 && p[1] < h as f32)
                        .count();
                    2 * n >= s.shape.len()
                }
                None => true,
            };
            TruthFrame {
                name: s
                    .image_path
                    .file_stem()
                    .map_or_else(|| s.key.clone(), |f| f.to_string_lossy().into_owned()),
                shape: s.shape.clone(),
                face_in_frame: inside,
                params: s.meta.as_ref().and_then(truth_params),
            }
        })
        .collect();
    frames.sort_by(|a, b| crate::io::video::natural_cmp(&a.name, &b.name));
    frames
}

/// A tracker's output folder: `track.jsonl` and `pts/`.
pub struct TrackPrediction {
    pub label: String,
    pub records: Vec<FrameRecord>,
    pub shapes: HashMap<String, Shape>,
}

impl TrackPrediction {
    pub fn load(label: &str, dir: &Path) -> Result<TrackPrediction> {
        let jsonl = dir.join("track.jsonl");
        if !jsonl.is_file() {
            let partial = dir.join("track.jsonl.partial");
            let why = if partial.exists() {
                "its track.jsonl.partial says the run did not finish"
            } else {
                "no track.jsonl (not a facetrack output folder)"
            };
            return Err(Error::Dataset {
                path: dir.to_path_buf(),
                msg: why.into(),
            });
        }
        let records = read_track(&jsonl)?;
        let mut shapes = HashMap::new();
        // A lost frame has no landmarks, whatever file an older run left under its name.
        for r in records.iter().filter(|r| !r.is_lost()) {
            let pts = dir.join("pts").join(format!("{}.pts", r.name));
            if pts.is_file() {
                shapes.insert(r.name.clone(), crate::io::pts::read_pts(&pts)?);
            }
        }
        Ok(TrackPrediction {
            label: label.to_string(),
            records,
            shapes,
        })
    }
}

/// The scores of one tracked video.
#[derive(Clone, Debug, Default, Serialize)]
pub struct TrackScores {
    pub method: String,
    pub frames: usize,
    /// Frames with the face in the image.
    pub face_frames: usize,
    /// Of those, frames with a prediction.
    pub predicted: usize,
    pub lost_share: f64,
    pub nme_mean: f64,
    pub nme_median: f64,
    pub failure_share: f64,
    /// Mean frame-to-frame landmark motion of the prediction minus that of the truth, in % of
    /// the inter-pupil distance (the jitter).
    pub jitter: f64,
    /// Mean distance between predicted and true frame-to-frame landmark motion, in % of the
    /// inter-pupil distance (jitter that does not cancel against true motion).
    pub motion_error: f64,
    /// Mean norm of the change of the expression coefficients between consecutive frames.
    pub expression_change: f64,
    /// Mean centred mesh error over the scored frames, % of the true 3D inter-pupil distance
    /// and in model units (mm); NaN without 3D truth.
    pub mesh_error: f64,
    pub mesh_error_mm: f64,
    /// Neutral-face distance of the final identity to the true one after scale and translation,
    /// model units (mm); and the mean face's, for reference.
    pub identity_mesh_mm: f64,
    pub mean_face_mesh_mm: f64,
    /// For every return of the face into the image: frames until a prediction below the
    /// failure NME (`None`: never within the video).
    pub recovery_frames: Vec<Option<usize>>,
    /// For every return: frames until the method reports the face at all (re-acquisition),
    /// whatever its error. Apart from `recovery_frames` where the landmark model itself is above
    /// the failure NME at the returning pose.
    pub reacquire_frames: Vec<Option<usize>>,
    /// Per-frame NME (NaN where not predicted or the face is out).
    #[serde(skip)]
    pub per_frame_nme: Vec<f64>,
    #[serde(skip)]
    pub per_frame_expression: Vec<Option<Vec<f64>>>,
}

fn mean(v: &[f64]) -> f64 {
    if v.is_empty() {
        f64::NAN
    } else {
        v.iter().sum::<f64>() / v.len() as f64
    }
}

fn mean_motion(a: &Shape, b: &Shape) -> f64 {
    a.points()
        .zip(b.points())
        .map(|(p, q)| (((p[0] - q[0]) as f64).powi(2) + ((p[1] - q[1]) as f64).powi(2)).sqrt())
        .sum::<f64>()
        / a.len().max(1) as f64
}

fn motion_difference(p0: &Shape, p1: &Shape, g0: &Shape, g1: &Shape) -> f64 {
    let mut s = 0.0;
    for i in 0..p0.len() {
        let (a, b, c, d) = (p0.point(i), p1.point(i), g0.point(i), g1.point(i));
        let dx = (b[0] - a[0]) as f64 - (d[0] - c[0]) as f64;
        let dy = (b[1] - a[1]) as f64 - (d[1] - c[1]) as f64;
        s += (dx * dx + dy * dy).sqrt();
    }
    s / p0.len().max(1) as f64
}

/// Mean distance between corresponding vertices once both meshes are centred, mesh units.
/// Mean vertex distance of two meshes after the best uniform scale and translation of `b`.
fn aligned_distance(a: &[[f32; 3]], b: &[[f32; 3]]) -> f64 {
    let n = a.len().max(1) as f64;
    let centre = |m: &[[f32; 3]]| {
        let mut c = [0.0f64; 3];
        for p in m {
            (0..3).for_each(|k| c[k] += p[k] as f64 / n);
        }
        c
    };
    let (ca, cb) = (centre(a), centre(b));
    let (mut num, mut den) = (0.0, 0.0);
    for (p, q) in a.iter().zip(b) {
        for k in 0..3 {
            num += (p[k] as f64 - ca[k]) * (q[k] as f64 - cb[k]);
            den += (q[k] as f64 - cb[k]).powi(2);
        }
    }
    let s = if den > 0.0 { num / den } else { 1.0 };
    a.iter()
        .zip(b)
        .map(|(p, q)| {
            (0..3)
                .map(|k| ((p[k] as f64 - ca[k]) - s * (q[k] as f64 - cb[k])).powi(2))
                .sum::<f64>()
                .sqrt()
        })
        .sum::<f64>()
        / n
}

/// The eye vertices of the model's landmark map (iBUG 36-41 and 42-47), for the mesh error's
/// normalisation.
fn eye_vertices(model: &FaceModel) -> (Vec<usize>, Vec<usize>) {
    let of = |range: std::ops::Range<usize>| -> Vec<usize> {
        model
            .landmarks
            .inner
            .iter()
            .filter(|(l, _)| range.contains(l))
            .map(|&(_, v)| v)
            .collect()
    };
    (of(36..42), of(42..48))
}

/// Options of [`score_track`].
#[derive(Clone, Copy, Debug)]
pub struct TrackScoring {
    pub norm: Normalisation,
    /// Score the mesh of every Nth frame (meshes are the slow part); 0: no mesh error.
    pub mesh_every: usize,
}

/// Scores one tracked video against the truth. `model` is the face model the video was
/// rendered with (for the mesh errors).
pub fn score_track(
    ds: &Dataset,
    truth: &[TruthFrame],
    pred: &TrackPrediction,
    model: Option<&FaceModel>,
    options: TrackScoring,
) -> Result<TrackScores> {
    let nme = LandmarkNme::new(ds.scheme.clone(), options.norm)?;
    let by_name: HashMap<&str, &FrameRecord> = pred.records.iter().map(|r| (r.name.as_str(), r)).collect();
    let mut s = TrackScores {
        method: pred.label.clone(),
        frames: truth.len(),
        ..TrackScores::default()
    };
    let mut errors = Vec::new();
    let mut jitter = Vec::new();
    let mut motion = Vec::new();
    let mut expr_change = Vec::new();
    let mut mesh = Vec::new();
    let mut mesh_mm = Vec::new();
    let eyes = model.map(eye_vertices);
    let mut previous: Option<(usize, &Shape, &Shape, f64)> = None;
    let mut previous_expression: Option<(usize, Vec<f64>)> = None;
    for (i, t) in truth.iter().enumerate() {
        let record = by_name.get(t.name.as_str()).copied();
        let expression = record.and_then(|r| if r.is_lost() { None } else { r.expression.clone() });
        if let (Some((j, e0)), Some(e1)) = (&previous_expression, &expression) {
            if *j + 1 == i {
                expr_change.push(
                    e0.iter()
                        .zip(e1)
                        .map(|(a, b)| (a - b).powi(2))
                        .sum::<f64>()
                        .sqrt(),
                );
            }
        }
        previous_expression = expression.clone().map(|e| (i, e));
        s.per_frame_expression.push(expression);
        if !t.face_in_frame {
            s.per_frame_nme.push(f64::NAN);
            previous = None;
            continue;
        }
        s.face_frames += 1;
        let Some(p) = pred.shapes.get(&t.name) else {
            s.per_frame_nme.push(f64::NAN);
            previous = None;
            continue;
        };
        s.predicted += 1;
        let e = nme.landmark_error(&t.shape, p)?;
        errors.push(e.nme);
        s.per_frame_nme.push(e.nme);
        if let Some((j, p0, g0, d)) = previous {
            if j + 1 == i {
                let d = 0.5 * (d + e.norm_distance);
                jitter.push((mean_motion(p0, p) - mean_motion(g0, &t.shape)) / d);
                motion.push(motion_difference(p0, p, g0, &t.shape) / d);
            }
        }
        previous = Some((i, p, &t.shape, e.norm_distance));
        if let (Some(m), Some(tp), Some(r), Some((le, re))) = (model, &t.params, record, &eyes) {
            if options.mesh_every > 0 && i.is_multiple_of(options.mesh_every) {
                if let (Some(w), Some(tr), Some(ex)) = (r.rotation, r.translation, &r.expression) {
                    let rot = crate::fit::rigid::exp_so3(&nalgebra::Vector3::new(w[0], w[1], w[2]));
                    let u: Vec<f32> = r.identity.iter().map(|&v| v as f32).collect();
                    let ex: Vec<f32> = ex.iter().map(|&v| v as f32).collect();
                    let pm = m.core.posed_mesh(&u, &ex, &rot, &nalgebra::Vector3::from(tr));
                    let truth_r = nalgebra::Matrix3::from_fn(|a, b| tp.rotation[a][b] as f64);
                    let truth_t = nalgebra::Vector3::from(tp.translation.map(|v| v as f64));
                    let tm = m
                        .core
                        .posed_mesh(&tp.identity, &tp.expression, &truth_r, &truth_t);
                    mesh.push(centred_mesh_error(&tm, &pm, le, re)?);
                    mesh_mm.push(centred_distance(&tm, &pm)?);
                }
            }
        }
    }
    s.lost_share = 1.0 - s.predicted as f64 / s.face_frames.max(1) as f64;
    s.nme_mean = mean(&errors);
    s.nme_median = median(errors.iter().copied()).unwrap_or(f64::NAN);
    s.failure_share = errors.iter().filter(|&&e| e > FAILURE_NME).count() as f64 / errors.len().max(1) as f64;
    s.jitter = 100.0 * mean(&jitter);
    s.motion_error = 100.0 * mean(&motion);
    s.expression_change = mean(&expr_change);
    s.mesh_error = 100.0 * mean(&mesh);
    s.mesh_error_mm = mean(&mesh_mm);
    // identity: the last identity the tracker reported against the truth's
    s.identity_mesh_mm = f64::NAN;
    s.mean_face_mesh_mm = f64::NAN;
    if let (Some(m), Some(tp)) = (model, truth.iter().find_map(|t| t.params.clone())) {
        let neutral = m.core.neutral_expression();
        let truth_mesh = m.core.mesh(&tp.identity, &neutral);
        if let Some(r) = pred.records.iter().rev().find(|r| !r.identity.is_empty()) {
            let u: Vec<f32> = r.identity.iter().map(|&v| v as f32).collect();
            s.identity_mesh_mm = aligned_distance(&truth_mesh, &m.core.mesh(&u, &neutral));
        }
        s.mean_face_mesh_mm = aligned_distance(&truth_mesh, &m.core.mesh(&m.core.mean_identity(), &neutral));
    }
    // recovery after every return of the face into the image
    for i in 1..truth.len() {
        if truth[i].face_in_frame && !truth[i - 1].face_in_frame {
            let visible = || (i..truth.len()).take_while(|&k| truth[k].face_in_frame);
            let back =
                visible().position(|k| s.per_frame_nme[k].is_finite() && s.per_frame_nme[k] <= FAILURE_NME);
            s.recovery_frames.push(back);
            s.reacquire_frames
                .push(visible().position(|k| s.per_frame_nme[k].is_finite()));
        }
    }
    Ok(s)
}
