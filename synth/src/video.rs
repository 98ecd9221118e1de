//! Synthetic videos: one identity under smooth pose and expression trajectories (sums of slow
//! sinusoids), with per-frame landmarks, parameters and depth, and optional accessories
//! (glasses, a fringe) that are drawn but are not part of the model.

use crate::config::DepthFormat;
use crate::dataset::png_bytes;
use crate::render::{accessories, RenderMesh};
use crate::scene::{self, rotation_from_euler, to_camera, FaceSource, SceneParams, SceneRanges};
use facecap::io::atomic::{create_dir_all, write_atomic_bytes};
use facecap::io::pts::write_pts;
use facecap::{Error, Result};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::path::PathBuf;

#[derive(Clone, Debug)]
pub struct VideoSpec {
    pub out: PathBuf,
    pub frames: usize,
    pub fps: f32,
    pub seed: u64,
    /// Camera, light, appearance and degradation ranges; pose ranges are ignored.
    pub ranges: SceneRanges,
    pub yaw_amplitude: f32,
    pub pitch_amplitude: f32,
    pub roll_amplitude: f32,
    pub expression_amplitude: f32,
    pub expressions: usize,
    pub cycles_per_100_frames: [f32; 2],
    pub glasses: bool,
    pub fringe: bool,
    pub depth: DepthFormat,
}

/// A smooth signal in [-1, 1]: a normalised sum of three sinusoids of random phase and
/// frequency (cycles per 100 frames).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Trajectory {
    pub amplitudes: [f32; 3],
    pub cycles_per_100_frames: [f32; 3],
    pub phases: [f32; 3],
}

impl Trajectory {
    pub fn sample<R: Rng>(rng: &mut R, cycles: [f32; 2]) -> Self {
        let f = |rng: &mut R| {
            if cycles[1] > cycles[0] {
                rng.gen_range(cycles[0]..cycles[1])
            } else {
                cycles[0]
            }
        };
        Trajectory {
            amplitudes: [
                rng.gen_range(0.3..1.0),
                rng.gen_range(0.3..1.0),
                rng.gen_range(0.3..1.0),
            ],
            cycles_per_100_frames: [f(rng), f(rng), f(rng)],
            phases: [0, 1, 2].map(|_| rng.gen_range(0.0..std::f32::consts::TAU)),
        }
    }

    pub fn at(&self, frame: f32) -> f32 {
        let total: f32 = self.amplitudes.iter().sum();
        let s: f32 = (0..3)
            .map(|k| {
                let w = std::f32::consts::TAU * self.cycles_per_100_frames[k] / 100.0;
                self.amplitudes[k] * (w * frame + self.phases[k]).sin()
            })
            .sum();
        s / total.max(1e-6)
    }
}

/// The whole video's motion: pose angles, a small drift, and one weight per animated
/// expression row.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Motion {
    pub yaw: Trajectory,
    pub pitch: Trajectory,
    pub roll: Trajectory,
    pub drift_x: Trajectory,
    pub drift_y: Trajectory,
    pub expression_rows: Vec<usize>,
    pub expression: Vec<Trajectory>,
}

#[derive(Serialize)]
struct FrameSidecar<'a> {
    frame: usize,
    visible: &'a [bool],
    landmark_vertices: &'a [usize],
    params: &'a SceneParams,
}

#[derive(Serialize)]
struct VideoMeta<'a> {
    frames: usize,
    fps: f32,
    seed: u64,
    depth: DepthFormat,
    glasses: bool,
    fringe: bool,
    motion: &'a Motion,
}

/// Frame `frame`'s parameters from the shared base shot and the motion.
pub fn frame_params(
    face: &dyn FaceSource,
    base: &SceneParams,
    spec: &VideoSpec,
    motion: &Motion,
    frame: usize,
) -> SceneParams {
    let t = frame as f32;
    let mut p = base.clone();
    p.yaw = spec.yaw_amplitude * motion.yaw.at(t);
    p.pitch = spec.pitch_amplitude * motion.pitch.at(t);
    p.roll = spec.roll_amplitude * motion.roll.at(t);
    let r = rotation_from_euler(p.yaw, p.pitch, p.roll);
    let m = r.matrix();
    p.rotation = [0, 1, 2].map(|i| [m[(i, 0)], m[(i, 1)], m[(i, 2)]]);
    // Keep the head's centre where the base shot put it, then drift a little.
    let verts = face.mesh(&base.identity, &face.expression_row(0));
    let n = verts.len().max(1) as f32;
    let c = verts.iter().fold([0.0f32; 3], |a, v| {
        [a[0] + v[0] / n, a[1] + v[1] / n, a[2] + v[2] / n]
    });
    let centre_cam = to_camera(&base.rotation, &base.translation, c);
    let rc = to_camera(&p.rotation, &[0.0; 3], c);
    let drift = 0.03 * centre_cam[2];
    p.translation = [
        centre_cam[0] - rc[0] + drift * motion.drift_x.at(t),
        centre_cam[1] - rc[1] + drift * motion.drift_y.at(t),
        centre_cam[2] - rc[2],
    ];
    let neutral = face.expression_row(0);
    let mut e = neutral.clone();
    p.expression_rows.clear();
    for (&j, traj) in motion.expression_rows.iter().zip(&motion.expression) {
        // Squared half-wave: smooth, in [0, amplitude], resting near neutral half the time.
        let w = spec.expression_amplitude * (0.5 + 0.5 * traj.at(t)).powi(2);
        let row = face.expression_row(j);
        for i in 0..e.len() {
            e[i] += w * (row[i] - neutral[i]);
        }
        p.expression_rows.push((j, w));
    }
    p.extreme_expression = p
        .expression_rows
        .iter()
        .any(|&(_, w)| w > spec.ranges.extreme_threshold);
    p.expression = e;
    p.accessories.glasses = spec.glasses;
    p.accessories.fringe = spec.fringe;
    p
}

/// The accessories of a frame, in camera space.
pub fn accessory_mesh(face: &dyn FaceSource, p: &SceneParams) -> Option<RenderMesh> {
    if !p.accessories.glasses && !p.accessories.fringe {
        return None;
    }
    let verts = face.mesh(&p.identity, &p.expression);
    // Inner landmarks sit on fixed vertices; a frontal projection is enough to name them.
    let lm = face.landmark_vertices(&|i| [verts[i][0], verts[i][1]]);
    let mut m = RenderMesh::default();
    if p.accessories.glasses {
        m.append(&accessories::glasses(&verts, &lm));
    }
    if p.accessories.fringe {
        m.append(&accessories::fringe(&verts, &lm, p.appearance.noise_seed));
    }
    for q in &mut m.positions {
        *q = to_camera(&p.rotation, &p.translation, *q);
    }
    Some(m)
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
    let mut buf = std::io::Cursor::new(Vec::new());
    image::DynamicImage::ImageLuma16(img)
        .write_to(&mut buf, image::ImageFormat::Png)
        .map_err(|e| Error::Image {
            path: path.to_path_buf(),
            msg: e.to_string(),
        })?;
    Ok(buf.into_inner())
}

/// Renders and writes the video; returns the number of frames written.
pub fn generate(face: &dyn FaceSource, spec: &VideoSpec) -> Result<usize> {
    create_dir_all(&spec.out)?;
    let mut still = spec.ranges.clone();
    still.yaw_deg = [0.0, 0.0];
    still.pitch_deg = [0.0, 0.0];
    still.roll_deg = [0.0, 0.0];
    still.occluder_probability = 0.0;
    still.expression_mix = 0;
    let base = scene::sample(spec.seed, face, &still);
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
    let meta = VideoMeta {
        frames: spec.frames,
        fps: spec.fps,
        seed: spec.seed,
        depth: spec.depth,
        glasses: spec.glasses,
        fringe: spec.fringe,
        motion: &motion,
    };
    let meta_path = spec.out.join("video.json");
    let meta_json = serde_json::to_vec_pretty(&meta).map_err(|e| Error::Dataset {
        path: meta_path.clone(),
        msg: format!("cannot encode JSON: {e}"),
    })?;
    write_atomic_bytes(&meta_path, &meta_json)?;
    let bar = facecap::progress::bar(spec.frames as u64, "rendering frames");
    (0..spec.frames).into_par_iter().try_for_each(|f| -> Result<()> {
        let mut p = frame_params(face, &base, spec, &motion, f);
        // Each frame gets its own sensor noise, but the same camera, light and look.
        p.seed = crate::dataset::image_seed(spec.seed, f);
        let extra = accessory_mesh(face, &p);
        let r = scene::render(face, &p, extra.as_ref(), &spec.ranges)?;
        let stem = spec.out.join(format!("frame_{f:05}"));
        let png = stem.with_extension("png");
        write_atomic_bytes(&png, &png_bytes(&r.image, &png)?)?;
        write_pts(stem.with_extension("pts"), &r.landmarks)?;
        let json = stem.with_extension("json");
        let side = FrameSidecar {
            frame: f,
            visible: &r.visible,
            landmark_vertices: &r.landmark_vertices,
            params: &r.params,
        };
        let bytes = serde_json::to_vec_pretty(&side).map_err(|e| Error::Dataset {
            path: json.clone(),
            msg: format!("cannot encode JSON: {e}"),
        })?;
        write_atomic_bytes(&json, &bytes)?;
        match spec.depth {
            DepthFormat::Png16 => {
                let path = spec.out.join(format!("frame_{f:05}_depth.png"));
                write_atomic_bytes(&path, &depth_png16(&r.depth, p.width, p.height, &path)?)?;
            }
            DepthFormat::RawF32 => {
                let path = spec.out.join(format!("frame_{f:05}_depth.f32"));
                let bytes: Vec<u8> = r.depth.iter().flat_map(|d| d.to_le_bytes()).collect();
                write_atomic_bytes(&path, &bytes)?;
            }
        }
        bar.inc(1);
        Ok(())
    })?;
    bar.finish_and_clear();
    Ok(spec.frames)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn trajectories_are_bounded_and_smooth() {
        let mut rng = ChaCha8Rng::seed_from_u64(4);
        let t = Trajectory::sample(&mut rng, [0.3, 1.5]);
        let mut prev = t.at(0.0);
        for f in 1..500 {
            let v = t.at(f as f32);
            assert!((-1.0..=1.0).contains(&v));
            // At most 1.5 cycles per 100 frames: the slope is below 2 pi 1.5 / 100 per frame.
            assert!((v - prev).abs() <= std::f32::consts::TAU * 1.5 / 100.0 + 1e-4);
            prev = v;
        }
    }
}
