//! What a tracked video leaves on disk: one `.pts` per tracked frame (named like the frame),
//! `track.jsonl` with a line per frame, meshes and overlay frames on request, and a summary.
//! `track.jsonl` is written under a temporary name and renamed when the video is done, so an
//! interrupted run leaves no file that reads as a complete track.

use super::adapt::AdaptEvent;
use super::tracker::{FrameStatus, StepTimes, TrackedFrame};
use crate::face3d::mesh_io::{write_obj, write_ply};
use crate::fit::{FitResult, LandmarkFitter};
use crate::io::atomic::{create_dir_all, write_atomic_bytes};
use crate::io::pts::write_pts;
use crate::{Error, Result};
use image::{Rgb, RgbImage};
use serde::{Deserialize, Serialize};
use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

/// One line of `track.jsonl`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct FrameRecord {
    pub frame: usize,
    /// The frame's name (file stem), also the stem of its `.pts`.
    pub name: String,
    /// `detected`, `tracked`, `redetected`, `lost`, or `unreadable`.
    pub status: String,
    pub blurry: bool,
    pub blur: f64,
    /// `[x, y, width, height]` of the box the landmark model ran in.
    pub bbox: Option<[f32; 4]>,
    /// Rotation vector (radians) and Euler angles (yaw, pitch, roll in degrees, face3d's order)
    /// of the reported pose.
    pub rotation: Option<[f64; 3]>,
    pub euler_deg: Option<[f32; 3]>,
    pub translation: Option<[f64; 3]>,
    pub focal: f64,
    pub expression: Option<Vec<f64>>,
    pub identity_version: u32,
    pub identity: Vec<f64>,
    /// RMS reprojection residual of the frame's own fit, pixels.
    pub fit_residual_px: Option<f64>,
    pub failure_score: Option<f64>,
    pub timings: StepTimes,
    /// Why an unreadable frame could not be read.
    pub error: Option<String>,
}

impl FrameRecord {
    pub fn from_frame(frame: &TrackedFrame, name: &str) -> FrameRecord {
        let pose = frame.pose.as_ref();
        FrameRecord {
            frame: frame.index,
            name: name.to_string(),
            status: frame.status.name().to_string(),
            blurry: frame.blurry,
            blur: frame.blur,
            bbox: frame.bbox.map(|b| [b.x, b.y, b.width, b.height]),
            rotation: pose.map(|p| {
                let w = p.rotation_vector();
                [w.x, w.y, w.z]
            }),
            euler_deg: pose.map(|p| {
                let f = FitResult {
                    pose: *p,
                    ..empty_fit(frame)
                };
                let (y, x, r) = f.face3d_pose().euler();
                [y, x, r]
            }),
            translation: pose.map(|p| [p.translation.x, p.translation.y, p.translation.z]),
            focal: frame.camera.fx,
            expression: frame.expression.clone(),
            identity_version: frame.identity_version,
            identity: frame.identity.clone(),
            fit_residual_px: frame.fit.as_ref().map(FitResult::rms_residual),
            failure_score: frame.failure_score,
            timings: frame.timings,
            error: None,
        }
    }

    /// The record of a frame that could not be read.
    pub fn unreadable(frame: usize, name: &str, error: &str) -> FrameRecord {
        FrameRecord {
            frame,
            name: name.to_string(),
            status: "unreadable".into(),
            blurry: false,
            blur: 0.0,
            bbox: None,
            rotation: None,
            euler_deg: None,
            translation: None,
            focal: f64::NAN,
            expression: None,
            identity_version: 0,
            identity: Vec::new(),
            fit_residual_px: None,
            failure_score: None,
            timings: StepTimes::default(),
            error: Some(error.to_string()),
        }
    }

    pub fn is_lost(&self) -> bool {
        self.status == FrameStatus::Lost.name() || self.status == "unreadable"
    }
}

fn empty_fit(frame: &TrackedFrame) -> FitResult {
    FitResult {
        pose: crate::fit::Rigid::identity(),
        expression: Vec::new(),
        identity: Vec::new(),
        camera: frame.camera,
        landmark_vertices: Vec::new(),
        residuals: Vec::new(),
        iterations: 0,
        converged: false,
    }
}

/// Reads a `track.jsonl`, naming the file and line of a bad record.
pub fn read_track(path: &Path) -> Result<Vec<FrameRecord>> {
    let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
    text.lines()
        .enumerate()
        .filter(|(_, l)| !l.trim().is_empty())
        .map(|(i, l)| serde_json::from_str(l).map_err(|e| Error::parse(path, i + 1, e.to_string())))
        .collect()
}

/// What to write besides the `.pts` and `track.jsonl`.
#[derive(Clone, Debug, Default)]
pub struct OutputOptions {
    /// Write the camera-space mesh (OBJ and PLY) of every Nth tracked frame; 0: none.
    pub mesh_every: usize,
    /// Write an overlay PNG (landmarks, mesh wireframe, pose axes) of every Nth frame; 0: none.
    pub overlay_every: usize,
}

/// Writes a tracked video's outputs into a folder.
pub struct TrackWriter {
    dir: PathBuf,
    options: OutputOptions,
    jsonl: BufWriter<File>,
    partial: PathBuf,
    records: Vec<FrameRecord>,
    /// Unreadable frames wait here until every earlier frame is written: tracked frames leave
    /// the tracker (smoothing window, dense stage) later than a skipped frame is known.
    pending: Vec<FrameRecord>,
}

impl TrackWriter {
    pub fn create(dir: &Path, options: OutputOptions) -> Result<TrackWriter> {
        create_dir_all(dir.join("pts"))?;
        if options.mesh_every > 0 {
            create_dir_all(dir.join("mesh"))?;
        }
        if options.overlay_every > 0 {
            create_dir_all(dir.join("overlay"))?;
        }
        // an older complete track must not pass for this run's if this one is interrupted
        let final_path = dir.join("track.jsonl");
        if final_path.exists() {
            std::fs::remove_file(&final_path).map_err(|e| Error::io(&final_path, e))?;
        }
        let partial = dir.join("track.jsonl.partial");
        let file = File::create(&partial).map_err(|e| Error::io(&partial, e))?;
        Ok(TrackWriter {
            dir: dir.to_path_buf(),
            options,
            jsonl: BufWriter::new(file),
            partial,
            records: Vec::new(),
            pending: Vec::new(),
        })
    }

    pub fn dir(&self) -> &Path {
        &self.dir
    }

    /// Whether frames in colour are needed (overlays).
    pub fn wants_images(&self) -> bool {
        self.options.overlay_every > 0
    }

    pub fn records(&self) -> &[FrameRecord] {
        &self.records
    }

    fn push_record(&mut self, record: FrameRecord) -> Result<()> {
        let before: Vec<FrameRecord> = {
            let (earlier, later) = std::mem::take(&mut self.pending)
                .into_iter()
                .partition(|r| r.frame < record.frame);
            self.pending = later;
            earlier
        };
        for r in before {
            self.write_record(r)?;
        }
        self.write_record(record)
    }

    fn write_record(&mut self, record: FrameRecord) -> Result<()> {
        let line = serde_json::to_string(&record).map_err(|e| Error::Dataset {
            path: self.partial.clone(),
            msg: format!("cannot encode a track record: {e}"),
        })?;
        writeln!(self.jsonl, "{line}").map_err(|e| Error::io(&self.partial, e))?;
        self.records.push(record);
        Ok(())
    }

    /// Writes one final frame; `image` is the frame in colour, for overlays.
    pub fn write_frame(
        &mut self,
        frame: &TrackedFrame,
        name: &str,
        fitter: &LandmarkFitter,
        image: Option<&RgbImage>,
    ) -> Result<()> {
        match &frame.landmarks {
            Some(shape) => write_pts(self.dir.join("pts").join(format!("{name}.pts")), shape)?,
            None => self.forget_landmarks(name)?,
        }
        let every = |n: usize| n > 0 && frame.index.is_multiple_of(n);
        let mesh = match (&frame.pose, &frame.expression) {
            (Some(pose), Some(e)) if every(self.options.mesh_every) || every(self.options.overlay_every) => {
                Some(camera_mesh(fitter, &frame.identity, e, pose))
            }
            _ => None,
        };
        if let (Some(m), true) = (&mesh, every(self.options.mesh_every)) {
            let model = fitter.model();
            write_obj(
                self.dir.join("mesh").join(format!("{name}.obj")),
                m,
                &model.triangles,
                Some(&model.uv),
            )?;
            write_ply(
                self.dir.join("mesh").join(format!("{name}.ply")),
                m,
                &model.triangles,
                None,
            )?;
        }
        if let (Some(img), true) = (image, every(self.options.overlay_every)) {
            let over = overlay(img, frame, mesh.as_deref(), fitter);
            let path = self.dir.join("overlay").join(format!("{name}.png"));
            let mut buf = std::io::Cursor::new(Vec::new());
            over.write_to(&mut buf, image::ImageFormat::Png)
                .map_err(|e| Error::Image {
                    path: path.clone(),
                    msg: e.to_string(),
                })?;
            write_atomic_bytes(&path, &buf.into_inner())?;
        }
        self.push_record(FrameRecord::from_frame(frame, name))
    }

    /// Removes a `.pts` an earlier run into this folder left for a frame this run has no face
    /// in, so the folder's landmarks are this run's alone.
    fn forget_landmarks(&self, name: &str) -> Result<()> {
        let stale = self.dir.join("pts").join(format!("{name}.pts"));
        if stale.is_file() {
            std::fs::remove_file(&stale).map_err(|e| Error::io(&stale, e))?;
        }
        Ok(())
    }

    /// Records a frame that could not be read (the track goes on).
    pub fn write_unreadable(&mut self, index: usize, name: &str, error: &str) -> Result<()> {
        self.forget_landmarks(name)?;
        self.pending.push(FrameRecord::unreadable(index, name, error));
        self.pending.sort_by_key(|r| r.frame);
        Ok(())
    }

    /// Renames `track.jsonl` into place and writes `summary.json`.
    pub fn finish(
        mut self,
        adaptation: &[AdaptEvent],
        summary: serde_json::Value,
    ) -> Result<Vec<FrameRecord>> {
        for r in std::mem::take(&mut self.pending) {
            self.write_record(r)?;
        }
        self.jsonl.flush().map_err(|e| Error::io(&self.partial, e))?;
        let file = self
            .jsonl
            .into_inner()
            .map_err(|e| Error::io(&self.partial, e.into_error()))?;
        file.sync_all().map_err(|e| Error::io(&self.partial, e))?;
        let summary_path = self.dir.join("summary.json");
        let value = serde_json::json!({ "summary": summary, "adaptation": adaptation });
        let bytes = serde_json::to_vec_pretty(&value).map_err(|e| Error::Dataset {
            path: summary_path.clone(),
            msg: format!("cannot encode JSON: {e}"),
        })?;
        write_atomic_bytes(&summary_path, &bytes)?;
        let final_path = self.dir.join("track.jsonl");
        std::fs::rename(&self.partial, &final_path).map_err(|e| Error::io(&final_path, e))?;
        Ok(self.records)
    }
}

/// The full mesh of the person at `pose`, in camera space.
pub fn camera_mesh(
    fitter: &LandmarkFitter,
    identity: &[f64],
    expression: &[f64],
    pose: &crate::fit::Rigid,
) -> Vec<[f32; 3]> {
    let u: Vec<f32> = identity.iter().map(|&v| v as f32).collect();
    let e: Vec<f32> = expression.iter().map(|&v| v as f32).collect();
    fitter
        .model()
        .core
        .posed_mesh(&u, &e, &pose.rotation, &pose.translation)
}

/// The frame with the fitted mesh's front-facing edges, the head's axes and the landmarks.
pub fn overlay(
    image: &RgbImage,
    frame: &TrackedFrame,
    mesh: Option<&[[f32; 3]]>,
    fitter: &LandmarkFitter,
) -> RgbImage {
    use imageproc::drawing::{draw_cross_mut, draw_hollow_rect_mut, draw_line_segment_mut};
    let mut out = image.clone();
    let cam = &frame.camera;
    let project = |p: [f32; 3]| {
        cam.project(&nalgebra::Vector3::new(p[0] as f64, p[1] as f64, p[2] as f64))
            .map(|q| (q.x as f32, q.y as f32))
    };
    if let Some(mesh) = mesh {
        // the wireframe is drawn into a mask and blended, so the face stays visible under it
        let mut wire = image::GrayImage::new(out.width(), out.height());
        for t in &fitter.model().triangles {
            let [a, b, c] = t.map(|i| mesh[i as usize]);
            // front faces only: the normal points toward the camera at the origin
            let n = cross(sub(b, a), sub(c, a));
            if dot(n, a) >= 0.0 {
                continue;
            }
            let (Some(pa), Some(pb), Some(pc)) = (project(a), project(b), project(c)) else {
                continue;
            };
            draw_line_segment_mut(&mut wire, pa, pb, image::Luma([255]));
            draw_line_segment_mut(&mut wire, pb, pc, image::Luma([255]));
        }
        let colour = [70.0f32, 160.0, 255.0];
        for (px, w) in out.pixels_mut().zip(wire.pixels()) {
            if w[0] > 0 {
                for k in 0..3 {
                    px[k] = (0.65 * px[k] as f32 + 0.35 * colour[k]).round() as u8;
                }
            }
        }
    }
    if let Some(pose) = &frame.pose {
        // head axes from the model's centroid, 60 model units (mm) long: x red, y green, z blue
        let origin = pose.translation;
        for (k, colour) in [
            (0, Rgb([230, 40, 40])),
            (1, Rgb([40, 200, 40])),
            (2, Rgb([40, 80, 230])),
        ] {
            let tip = origin + pose.rotation.column(k) * 60.0;
            let to = |v: nalgebra::Vector3<f64>| project([v.x as f32, v.y as f32, v.z as f32]);
            if let (Some(a), Some(b)) = (to(origin), to(tip)) {
                draw_line_segment_mut(&mut out, a, b, colour);
            }
        }
    }
    if let Some(b) = frame.bbox {
        if b.width >= 1.0 && b.height >= 1.0 {
            let colour = if frame.status == FrameStatus::Lost {
                Rgb([255, 60, 60])
            } else {
                Rgb([255, 210, 0])
            };
            draw_hollow_rect_mut(
                &mut out,
                imageproc::rect::Rect::at(b.x.round() as i32, b.y.round() as i32)
                    .of_size(b.width.round() as u32, b.height.round() as u32),
                colour,
            );
        }
    }
    if let Some(s) = &frame.landmarks {
        for p in s.points() {
            draw_cross_mut(
                &mut out,
                Rgb([255, 255, 255]),
                p[0].round() as i32,
                p[1].round() as i32,
            );
        }
    }
    out
}

fn sub(a: [f32; 3], b: [f32; 3]) -> [f32; 3] {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

fn cross(a: [f32; 3], b: [f32; 3]) -> [f32; 3] {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}

fn dot(a: [f32; 3], b: [f32; 3]) -> f32 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}
