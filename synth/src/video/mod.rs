//! Synthetic benchmark videos: one identity under smooth pose and expression trajectories (sums
//! of slow sinusoids), optionally talking (`talking`), with scheduled events (`events`: a hand
//! in front of the face, the head leaving the frame, motion blur, a lighting change), and
//! accessories outside the model (glasses, a fringe, a hair volume).
//!
//! Layout of a video folder (the facesynth dataset layout, so `facecap::io::Dataset` opens it
//! through its `manifest.csv`): `frame_XXXXX.{png,pts,json}` per frame, `depth/frame_XXXXX.png`
//! (16-bit millimetres, 0 = background) or `.f32`, `masks/frame_XXXXX.png` (8-bit labels, see
//! [`labels`]), `video.json` (motion, talking track, events, per-frame event names) and
//! `manifest.csv` (every frame in the test split, tagged `full` plus its events).

pub mod events;
pub mod labels;
pub mod motion;
pub mod talking;

use crate::config::DepthFormat;
use crate::dataset::{detector_box, png_bytes, write_manifest, ManifestRow};
use crate::render::{hand, RenderMesh};
use crate::scene::{
    self, rotation_from_euler, to_camera, FaceSource, MotionBlur, Render, SceneParams, SceneRanges,
};
pub use crate::scene::{accessory_mesh, accessory_mesh_for};
use events::{blend_light, bump, leave_fraction, Event, EventsSpec};
use facecap::io::atomic::{create_dir_all, write_atomic_bytes};
use facecap::io::pts::write_pts;
use facecap::{Error, Result};
pub use motion::{Motion, Trajectory};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;
use serde::Serialize;
use std::path::PathBuf;
use talking::{TalkingRows, TalkingSpec, TalkingTrack};

#[derive(Clone, Debug)]
pub struct VideoSpec {
    pub out: PathBuf,
    pub frames: usize,
    pub fps: f32,
    pub seed: u64,
    /// Frame size, camera, light, appearance and degradation ranges; pose ranges are ignored.
    pub ranges: SceneRanges,
    pub yaw_amplitude: f32,
    /// Stretch the yaw trajectory affinely so the video reaches exactly -/+ `yaw_amplitude`.
    pub yaw_full_range: bool,
    pub pitch_amplitude: f32,
    pub roll_amplitude: f32,
    pub expression_amplitude: f32,
    pub expressions: usize,
    pub cycles_per_100_frames: [f32; 2],
    pub glasses: bool,
    pub fringe: bool,
    /// Hair volume thickness, mm (0 = none).
    pub hair_volume: f32,
    pub depth: DepthFormat,
    /// A speech-like mouth track on top of the slow expressions; `None` = silent.
    pub talking: Option<TalkingSpec>,
    pub events: EventsSpec,
}

/// The true camera of a frame.
#[derive(Serialize)]
struct CameraTruth {
    /// `[fx, fy]`, pixels.
    focal: [f32; 2],
    /// `[cx, cy]`, 0-based pixels.
    principal: [f32; 2],
    k1: f32,
    k2: f32,
}

/// The true head pose of a frame: `X = R V + t` with the Euler angles of `Pose::from_euler`.
#[derive(Serialize)]
struct PoseTruth {
    yaw: f32,
    pitch: f32,
    roll: f32,
    rotation: [[f32; 3]; 3],
    translation: [f32; 3],
}

#[derive(Serialize)]
struct FrameSidecar<'a> {
    frame: usize,
    time_s: f32,
    split: &'static str,
    subsets: &'a [String],
    /// Ground-truth face box `[x, y, w, h]`: the landmarks' box enlarged 1.1x, square.
    bbox: [f32; 4],
    events: &'a [&'static str],
    face_in_frame: bool,
    occluded_landmarks: &'a [usize],
    motion_blur_px: f32,
    camera: CameraTruth,
    pose: PoseTruth,
    visible: &'a [bool],
    landmark_vertices: &'a [usize],
    params: &'a SceneParams,
}

#[derive(Serialize)]
struct VideoMeta<'a> {
    frames: usize,
    fps: f32,
    seed: u64,
    width: u32,
    height: u32,
    depth: DepthFormat,
    glasses: bool,
    fringe: bool,
    hair_volume: f32,
    motion: &'a Motion,
    talking: Option<&'a TalkingTrack>,
    events: &'a [Event],
    /// Per frame, the names of the active events.
    frame_events: Vec<Vec<&'static str>>,
    /// Values of `masks/*.png`.
    labels: Vec<(u8, &'static str)>,
}

/// A rendered frame with its per-frame ground truth.
pub struct Frame {
    pub index: usize,
    pub render: Render,
    /// Label per pixel (values in [`labels`]).
    pub labels: Vec<u8>,
    pub events: Vec<&'static str>,
    /// At least half of the landmarks lie inside the image.
    pub face_in_frame: bool,
    /// Landmarks under the hand or outside the image.
    pub occluded_landmarks: Vec<usize>,
    pub motion_blur_px: f32,
}

/// Everything drawn once for a video: the base shot (identity, look, camera, light), the
/// motion, the talking track and the events. Frames are pure functions of it.
pub struct Video<'a> {
    face: &'a dyn FaceSource,
    spec: &'a VideoSpec,
    base: SceneParams,
    /// Neutral head's vertex centroid in model space and where the base shot puts it.
    centre: [f32; 3],
    centre_cam: [f32; 3],
    pub motion: Motion,
    pub talking: Option<TalkingTrack>,
    pub events: Vec<Event>,
    /// Per expression coefficient, `(min, max)` over the model's data expressions.
    expression_box: Vec<(f32, f32)>,
    /// The yaw trajectory's `(min, max)` over the video when it is stretched to full range.
    yaw_range: Option<(f32, f32)>,
}

/// The rows a talking track drives; `Err` names the missing blendshape.
fn talking_rows(face: &dyn FaceSource) -> Result<TalkingRows> {
    let jaw_open = face
        .named_expression_row("jaw_open")
        .ok_or_else(|| Error::Config {
            path: PathBuf::from("video.talking"),
            key: "video.talking".into(),
            msg: "the face model has no `jaw_open` expression to talk with".into(),
        })?;
    Ok(TalkingRows {
        jaw_open,
        rounded: face.named_expression_row("lip_funnel"),
        wide: face.named_expression_row("mouth_stretch"),
        smile: face.named_expression_row("smile"),
        brow: face.named_expression_row("brow_raise"),
    })
}

impl<'a> Video<'a> {
    /// Draws the base shot, motion, talking track and events of `spec`.
    pub fn plan(face: &'a dyn FaceSource, spec: &'a VideoSpec) -> Result<Self> {
        let mut still = spec.ranges.clone();
        still.yaw_deg = [0.0, 0.0];
        still.pitch_deg = [0.0, 0.0];
        still.roll_deg = [0.0, 0.0];
        still.occluder_probability = 0.0;
        still.expression_mix = 0;
        let mut base = scene::sample(spec.seed, face, &still);
        base.accessories.glasses = spec.glasses;
        base.accessories.fringe = spec.fringe;
        base.accessories.hair_volume = spec.hair_volume;
        let mut rng = ChaCha8Rng::seed_from_u64(spec.seed ^ 0x0076_6964_656F);
        let n_rows = face.n_expression_rows();
        let expression_rows: Vec<usize> = (0..spec.expressions.min(n_rows.saturating_sub(1)))
            .map(|_| rng.gen_range(1..n_rows))
            .collect();
        let slow = [
            spec.cycles_per_100_frames[0],
            spec.cycles_per_100_frames[0].max(0.5 * spec.cycles_per_100_frames[1]),
        ];
        let motion = Motion {
            yaw: Trajectory::sample(&mut rng, slow),
            pitch: Trajectory::sample(&mut rng, slow),
            roll: Trajectory::sample(&mut rng, slow),
            drift_x: Trajectory::sample(&mut rng, slow),
            drift_y: Trajectory::sample(&mut rng, slow),
            expression: expression_rows
                .iter()
                .map(|_| Trajectory::sample(&mut rng, spec.cycles_per_100_frames))
                .collect(),
            expression_rows,
        };
        let talking = match &spec.talking {
            Some(t) => Some(TalkingTrack::sample(
                t,
                talking_rows(face)?,
                spec.frames,
                spec.fps,
            )),
            None => None,
        };
        let events = spec
            .events
            .schedule(spec.frames, &base.light, spec.ranges.specular)
            .map_err(|e| Error::Config {
                path: spec.out.join("video.json"),
                key: e.key.into(),
                msg: e.msg,
            })?;
        let verts = face.mesh(&base.identity, &face.expression_row(0));
        let n = verts.len().max(1) as f32;
        let centre = verts.iter().fold([0.0f32; 3], |a, v| {
            [a[0] + v[0] / n, a[1] + v[1] / n, a[2] + v[2] / n]
        });
        let centre_cam = to_camera(&base.rotation, &base.translation, centre);
        let mut expression_box = vec![(f32::INFINITY, f32::NEG_INFINITY); face.n_exp()];
        for j in 0..n_rows {
            for (b, v) in expression_box.iter_mut().zip(face.expression_row(j)) {
                *b = (b.0.min(v), b.1.max(v));
            }
        }
        let yaw_range = spec.yaw_full_range.then(|| {
            (0..spec.frames).fold((f32::INFINITY, f32::NEG_INFINITY), |(lo, hi), f| {
                let v = motion.yaw.at(f as f32);
                (lo.min(v), hi.max(v))
            })
        });
        Ok(Video {
            yaw_range,
            face,
            spec,
            base,
            centre,
            centre_cam,
            motion,
            talking,
            events,
            expression_box,
        })
    }

    /// The names of the events active in `frame`.
    pub fn active_events(&self, frame: usize) -> Vec<&'static str> {
        let mut names: Vec<&'static str> = self
            .events
            .iter()
            .filter(|e| e.active(frame))
            .map(Event::name)
            .collect();
        names.dedup();
        names
    }

    /// Pose only (angles, rotation, translation with drift and leave offset) at `frame`.
    fn pose(&self, p: &mut SceneParams, frame: usize) {
        let spec = self.spec;
        let t = frame as f32;
        let motion = &self.motion;
        p.yaw = spec.yaw_amplitude
            * match self.yaw_range {
                Some((lo, hi)) if hi > lo => 2.0 * (motion.yaw.at(t) - lo) / (hi - lo) - 1.0,
                _ => motion.yaw.at(t),
            };
        p.pitch = spec.pitch_amplitude * motion.pitch.at(t);
        p.roll = spec.roll_amplitude * motion.roll.at(t);
        let r = rotation_from_euler(p.yaw, p.pitch, p.roll);
        let m = r.matrix();
        p.rotation = [0, 1, 2].map(|i| [m[(i, 0)], m[(i, 1)], m[(i, 2)]]);
        // Keep the head's centre where the base shot put it, then drift a little.
        let rc = to_camera(&p.rotation, &[0.0; 3], self.centre);
        let drift = 0.03 * self.centre_cam[2];
        p.translation = [
            self.centre_cam[0] - rc[0] + drift * motion.drift_x.at(t),
            self.centre_cam[1] - rc[1] + drift * motion.drift_y.at(t),
            self.centre_cam[2] - rc[2],
        ];
        for e in &self.events {
            if let Event::Leave {
                start,
                end,
                side,
                travel_frames,
            } = *e
            {
                // A frame width plus a frame height of travel takes any head fully out.
                let shift_px = (p.width + p.height) as f32;
                let f = leave_fraction(start, end, travel_frames, frame);
                p.translation[0] += side * f * shift_px * self.centre_cam[2] / p.camera.fx;
            }
        }
    }

    /// The head centre's pixel at `frame` (for the direction of motion blur).
    fn centre_pixel(&self, frame: usize) -> [f32; 2] {
        let mut p = self.base.clone();
        self.pose(&mut p, frame);
        let c = to_camera(&p.rotation, &p.translation, self.centre);
        p.camera.project_checked(c).unwrap_or([0.0; 2])
    }

    /// Every parameter of `frame` but the hand (which needs the frame's mesh).
    pub fn frame_params(&self, frame: usize) -> SceneParams {
        let (face, spec) = (self.face, self.spec);
        let t = frame as f32;
        let mut p = self.base.clone();
        self.pose(&mut p, frame);
        let neutral = face.expression_row(0);
        let mut e = neutral.clone();
        p.expression_rows.clear();
        for (&j, traj) in self.motion.expression_rows.iter().zip(&self.motion.expression) {
            // Squared half-wave: smooth, in [0, amplitude], resting near neutral half the time.
            let w = spec.expression_amplitude * (0.5 + 0.5 * traj.at(t)).powi(2);
            p.expression_rows.push((j, w));
        }
        if let Some(track) = &self.talking {
            p.expression_rows.extend(track.weights(t));
        }
        for &(j, w) in &p.expression_rows {
            let row = face.expression_row(j);
            for i in 0..e.len() {
                e[i] += w * (row[i] - neutral[i]);
            }
        }
        if self.talking.is_some() {
            // Talking stacks rows: keep the sum inside the model's expression box (the fitter's
            // box constraint), so every frame is a face the model can represent.
            for (v, b) in e.iter_mut().zip(&self.expression_box) {
                *v = v.clamp(b.0, b.1);
            }
        }
        p.extreme_expression = p
            .expression_rows
            .iter()
            .any(|&(_, w)| w > spec.ranges.extreme_threshold);
        p.expression = e;
        for ev in &self.events {
            match ev {
                Event::Lighting { light, .. } if ev.active(frame) => {
                    p.light = blend_light(&p.light, light, bump(ev.phase(frame)));
                }
                Event::MotionBlur { length_px, .. } if ev.active(frame) => {
                    let a = self.centre_pixel(frame.saturating_sub(1));
                    let b = self.centre_pixel((frame + 1).min(spec.frames.saturating_sub(1)));
                    let d = [b[0] - a[0], b[1] - a[1]];
                    // Along the head's image motion; horizontal when the head is still.
                    let angle = if d[0].hypot(d[1]) > 0.2 {
                        d[1].atan2(d[0])
                    } else {
                        0.0
                    };
                    p.degradation.motion_blur = Some(MotionBlur {
                        length_px: *length_px,
                        angle_deg: angle.to_degrees(),
                    });
                }
                _ => {}
            }
        }
        p
    }

    /// The hand of `frame` in camera space, if a hand event is active. `cam` is the face
    /// model's mesh in camera space, `extra` the accessories.
    fn hand_mesh(
        &self,
        frame: usize,
        p: &SceneParams,
        cam: &[[f32; 3]],
        extra: Option<&RenderMesh>,
    ) -> Option<RenderMesh> {
        let ev = self
            .events
            .iter()
            .find(|e| matches!(e, Event::Hand { .. }) && e.active(frame))?;
        let Event::Hand {
            target,
            direction,
            distance,
            size,
            ..
        } = *ev
        else {
            return None;
        };
        let project = |i: usize| p.camera.project_checked(cam[i]).unwrap_or([f32::NAN; 2]);
        let lm = self.face.landmark_vertices(&project);
        let pts: Vec<[f32; 2]> = lm.iter().map(|&v| project(v)).collect();
        let (mut lo, mut hi) = ([f32::INFINITY; 2], [f32::NEG_INFINITY; 2]);
        for q in &pts {
            for k in 0..2 {
                lo[k] = lo[k].min(q[k]);
                hi[k] = hi[k].max(q[k]);
            }
        }
        let face_px = (hi[0] - lo[0]).max(hi[1] - lo[1]);
        let at = pts
            .get(target)
            .copied()
            .filter(|q| q[0].is_finite() && q[1].is_finite())?;
        // Enters one face size away, passes over the target at mid-event, leaves on the far side.
        let s = 2.0 * ev.phase(frame) - 1.0;
        let c = [
            at[0] + direction.cos() * s * face_px,
            at[1] + direction.sin() * s * face_px,
        ];
        let front = cam
            .iter()
            .chain(extra.map(|m| m.positions.as_slice()).unwrap_or(&[]))
            .map(|q| q[2])
            .fold(f32::INFINITY, f32::min);
        let z = front - distance - hand::half_thickness(size);
        let centre = [
            (c[0] - p.camera.cx) / p.camera.fx * z,
            (c[1] - p.camera.cy) / p.camera.fy * z,
            z,
        ];
        Some(hand::hand(centre, size, direction))
    }

    /// Renders `frame` with its ground truth.
    pub fn render_frame(&self, frame: usize) -> Result<Frame> {
        let face = self.face;
        let mut p = self.frame_params(frame);
        // Each frame gets its own sensor noise, but the same camera, light and look.
        p.seed = crate::dataset::image_seed(self.spec.seed, frame);
        let verts = face.mesh(&p.identity, &p.expression);
        let mut extra = accessory_mesh_for(face, &p, &verts);
        let cam: Vec<[f32; 3]> = verts
            .iter()
            .map(|&v| to_camera(&p.rotation, &p.translation, v))
            .collect();
        if let Some(h) = self.hand_mesh(frame, &p, &cam, extra.as_ref()) {
            extra.get_or_insert_with(RenderMesh::default).append(&h);
        }
        let r = scene::render_mesh(face, &p, verts, extra.as_ref(), &self.spec.ranges)?;
        let labels = labels::labels(&r);
        let (w, h) = (r.width(), r.height());
        let inside =
            |q: [f32; 2]| q[0] >= 0.0 && q[1] >= 0.0 && q[0] <= (w - 1) as f32 && q[1] <= (h - 1) as f32;
        let points: Vec<[f32; 2]> = r.landmarks.points().collect();
        let n_inside = points.iter().filter(|&&q| inside(q)).count();
        let occluded_landmarks = points
            .iter()
            .enumerate()
            .filter(|(_, &q)| {
                !inside(q) || labels[q[1].round() as usize * w + q[0].round() as usize] == labels::HAND
            })
            .map(|(i, _)| i)
            .collect();
        Ok(Frame {
            index: frame,
            labels,
            events: self.active_events(frame),
            face_in_frame: 2 * n_inside >= points.len(),
            occluded_landmarks,
            motion_blur_px: p.degradation.motion_blur.map_or(0.0, |m| m.length_px),
            render: r,
        })
    }
}

/// Depth as a 16-bit PNG in millimetres (model units), 0 on the background.
pub fn depth_png16(depth: &[f32], w: u32, h: u32, path: &std::path::Path) -> Result<Vec<u8>> {
    let px: Vec<u16> = depth
        .iter()
        .map(|&d| {
            if d.is_finite() {
                d.round().clamp(0.0, 65535.0) as u16
            } else {
                0
            }
        })
        .collect();
    let img = image::ImageBuffer::<image::Luma<u16>, Vec<u16>>::from_raw(w, h, px).ok_or_else(|| {
        Error::Dimension {
            context: "depth map".into(),
            expected: (w * h) as usize,
            got: depth.len(),
        }
    })?;
    encode(image::DynamicImage::ImageLuma16(img), path)
}

/// An 8-bit label image as PNG.
pub fn labels_png(labels: &[u8], w: u32, h: u32, path: &std::path::Path) -> Result<Vec<u8>> {
    let img = image::GrayImage::from_raw(w, h, labels.to_vec()).ok_or_else(|| Error::Dimension {
        context: "label mask".into(),
        expected: (w * h) as usize,
        got: labels.len(),
    })?;
    encode(image::DynamicImage::ImageLuma8(img), path)
}

fn encode(img: image::DynamicImage, path: &std::path::Path) -> Result<Vec<u8>> {
    let mut buf = std::io::Cursor::new(Vec::new());
    img.write_to(&mut buf, image::ImageFormat::Png)
        .map_err(|e| Error::Image {
            path: path.to_path_buf(),
            msg: e.to_string(),
        })?;
    Ok(buf.into_inner())
}

fn json_bytes<T: Serialize>(v: &T, path: &std::path::Path) -> Result<Vec<u8>> {
    serde_json::to_vec_pretty(v).map_err(|e| Error::Dataset {
        path: path.to_path_buf(),
        msg: format!("cannot encode JSON: {e}"),
    })
}

/// Writes one rendered frame's files; returns its manifest row.
fn write_frame(spec: &VideoSpec, fr: &Frame) -> Result<ManifestRow> {
    let r = &fr.render;
    let f = fr.index;
    let name = format!("frame_{f:05}");
    let png = spec.out.join(format!("{name}.png"));
    write_atomic_bytes(&png, &png_bytes(&r.image, &png)?)?;
    write_pts(spec.out.join(format!("{name}.pts")), &r.landmarks)?;
    let bbox = detector_box(&r.landmarks, 0.0, 0);
    let occluded = fr
        .occluded_landmarks
        .iter()
        .any(|&i| r.visible.get(i) == Some(&false))
        && fr.events.contains(&"hand");
    let mut subsets: Vec<String> = scene::subset_tags(r.params.yaw, occluded, r.params.extreme_expression)
        .into_iter()
        .map(String::from)
        .collect();
    subsets.push("full".into());
    subsets.extend(fr.events.iter().map(|e| e.to_string()));
    if !fr.face_in_frame {
        subsets.push("face_out".into());
    }
    let p = &r.params;
    let side = FrameSidecar {
        frame: f,
        time_s: f as f32 / spec.fps,
        split: "test",
        subsets: &subsets,
        bbox: [bbox.x, bbox.y, bbox.width, bbox.height],
        events: &fr.events,
        face_in_frame: fr.face_in_frame,
        occluded_landmarks: &fr.occluded_landmarks,
        motion_blur_px: fr.motion_blur_px,
        camera: CameraTruth {
            focal: [p.camera.fx, p.camera.fy],
            principal: [p.camera.cx, p.camera.cy],
            k1: p.camera.k1,
            k2: p.camera.k2,
        },
        pose: PoseTruth {
            yaw: p.yaw,
            pitch: p.pitch,
            roll: p.roll,
            rotation: p.rotation,
            translation: p.translation,
        },
        visible: &r.visible,
        landmark_vertices: &r.landmark_vertices,
        params: p,
    };
    let json = spec.out.join(format!("{name}.json"));
    write_atomic_bytes(&json, &json_bytes(&side, &json)?)?;
    let (w, h) = (p.width, p.height);
    match spec.depth {
        DepthFormat::Png16 => {
            let path = spec.out.join("depth").join(format!("{name}.png"));
            write_atomic_bytes(&path, &depth_png16(&r.depth, w, h, &path)?)?;
        }
        DepthFormat::RawF32 => {
            let path = spec.out.join("depth").join(format!("{name}.f32"));
            let bytes: Vec<u8> = r.depth.iter().flat_map(|d| d.to_le_bytes()).collect();
            write_atomic_bytes(&path, &bytes)?;
        }
    }
    let path = spec.out.join("masks").join(format!("{name}.png"));
    write_atomic_bytes(&path, &labels_png(&fr.labels, w, h, &path)?)?;
    Ok(ManifestRow {
        image: format!("{name}.png"),
        pts: format!("{name}.pts"),
        split: "test".into(),
        subsets,
        bbox,
    })
}

/// Renders and writes the video; returns the number of frames written.
pub fn generate(face: &dyn FaceSource, spec: &VideoSpec) -> Result<usize> {
    let video = Video::plan(face, spec)?;
    create_dir_all(&spec.out)?;
    create_dir_all(spec.out.join("depth"))?;
    create_dir_all(spec.out.join("masks"))?;
    let meta = VideoMeta {
        frames: spec.frames,
        fps: spec.fps,
        seed: spec.seed,
        width: spec.ranges.width,
        height: spec.ranges.height,
        depth: spec.depth,
        glasses: spec.glasses,
        fringe: spec.fringe,
        hair_volume: spec.hair_volume,
        motion: &video.motion,
        talking: video.talking.as_ref(),
        events: &video.events,
        frame_events: (0..spec.frames).map(|f| video.active_events(f)).collect(),
        labels: labels::NAMES.to_vec(),
    };
    let meta_path = spec.out.join("video.json");
    write_atomic_bytes(&meta_path, &json_bytes(&meta, &meta_path)?)?;
    let bar = facecap::progress::bar(spec.frames as u64, "rendering frames");
    let rows = (0..spec.frames)
        .into_par_iter()
        .map(|f| -> Result<ManifestRow> {
            let row = write_frame(spec, &video.render_frame(f)?)?;
            bar.inc(1);
            Ok(row)
        })
        .collect::<Result<Vec<_>>>()?;
    bar.finish_and_clear();
    write_manifest(&spec.out.join("manifest.csv"), &rows)?;
    Ok(spec.frames)
}
