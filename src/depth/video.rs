//! The whole run behind `facedepth`: a video and its `facetrack` output in, per expression
//! cluster a depth map with its sidecar, point cloud and novel views out. Everything is
//! computed before the first file is written, and every file is written atomically, so a
//! failed run leaves no partial output.

use super::output::{novel_view, write_depth_png16, write_ply, write_png, DepthMap};
use super::params::DepthSpec;
use super::reconstruct::{plan_clusters, prepare, tracked_views, ClusterPlan, TrackedView};
use super::Plane;
use crate::face3d::{Camera, FaceModel};
use crate::io::atomic::{create_dir_all, write_atomic_bytes};
use crate::io::video::open_video;
use crate::runtime::track::output::read_track;
use crate::{Error, Result};
use image::RgbImage;
use serde::Serialize;
use std::collections::{HashMap, HashSet};
use std::path::Path;

/// Where the solver runs.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Backend {
    Cpu,
    /// The WGSL kernels (feature `gpu`); an error without an adapter.
    Gpu,
    /// The GPU when the feature is built and an adapter exists, else the CPU.
    Auto,
}

/// The JSON sidecar of a depth map.
#[derive(Clone, Debug, Serialize)]
pub struct Sidecar {
    pub cluster: usize,
    pub reference_frame: String,
    pub measurement_frames: Vec<String>,
    pub cluster_frames: Vec<String>,
    /// The cluster's expression centroid and standard deviation.
    pub expression_centroid: Vec<f64>,
    pub expression_std: f64,
    pub max_parallax_deg: f64,
    pub camera: Camera,
    pub width: usize,
    pub height: usize,
    /// Depth units and the unknown value.
    pub units: &'static str,
    pub mode: super::params::SearchMode,
    pub backend: String,
    pub levels: usize,
    pub depth_range_mm: [f32; 2],
    pub known_pixels: usize,
    pub solve_ms: f64,
    /// Per measurement frame (in `measurement_frames` order), the photometric refinement of
    /// its tracked relative pose; empty when `align.enabled` is false.
    pub measurement_alignment: Vec<super::align::Alignment>,
    pub alignment_summary: Option<super::align::AlignmentSummary>,
}

/// One reconstructed cluster, ready to write.
pub struct ClusterDepth {
    pub sidecar: Sidecar,
    pub map: DepthMap,
    pub colour: RgbImage,
    /// The novel views' turning axis passes through the face model's mid depth here.
    pub pivot: [f32; 3],
}

/// All clusters of a video.
pub struct VideoDepth {
    pub clusters: Vec<ClusterDepth>,
    pub skipped: Vec<String>,
    pub n_clusters: usize,
    pub tracked_frames: usize,
}

fn depth_error(msg: impl Into<String>) -> Error {
    Error::Depth { msg: msg.into() }
}

/// Luma and colour of the frames read, by frame number, and the frame size.
pub type FrameSet = (HashMap<usize, Plane>, HashMap<usize, RgbImage>, (u32, u32));

/// Reads the frames `wanted` (frame numbers) of a video: luma and colour.
pub fn read_frames(video: &Path, wanted: &HashSet<usize>) -> Result<FrameSet> {
    let mut source = open_video(video)?;
    let size = source.size();
    let mut luma = HashMap::new();
    let mut colour = HashMap::new();
    while let Some(frame) = source.next_frame() {
        let frame = frame?;
        if wanted.contains(&frame.index) {
            luma.insert(frame.index, Plane::from_rgb(&frame.image));
            colour.insert(frame.index, frame.image);
        }
        if luma.len() == wanted.len() {
            break;
        }
    }
    if let Some(missing) = wanted.iter().find(|i| !luma.contains_key(i)) {
        return Err(Error::Video {
            path: video.to_path_buf(),
            msg: format!("frame {missing} of the track is not in the video (it has fewer frames)"),
        });
    }
    Ok((luma, colour, size))
}

/// Reconstructs every cluster of a tracked video.
pub fn reconstruct_video(
    video: &Path,
    track_dir: &Path,
    model: &FaceModel,
    spec: &DepthSpec,
    backend: Backend,
) -> Result<VideoDepth> {
    let jsonl = track_dir.join("track.jsonl");
    if !jsonl.is_file() {
        return Err(Error::Dataset {
            path: track_dir.to_path_buf(),
            msg: "no track.jsonl (not a facetrack output folder, or the run did not finish)".into(),
        });
    }
    let records = read_track(&jsonl)?;
    let size = open_video(video)?.size();
    let views: Vec<TrackedView> = tracked_views(&records, size.0, size.1);
    let plans = plan_clusters(&views, model, &spec.params.cluster)?;
    let wanted: HashSet<usize> = plans
        .plans
        .iter()
        .flat_map(|p| std::iter::once(p.reference).chain(p.measurements.iter().copied()))
        .map(|i| views[i].frame)
        .collect();
    let (luma, colour, _) = read_frames(video, &wanted)?;
    let mut clusters = Vec::new();
    for plan in &plans.plans {
        clusters.push(reconstruct_cluster(
            plan, &views, &luma, &colour, model, spec, backend,
        )?);
    }
    Ok(VideoDepth {
        clusters,
        skipped: plans.skipped,
        n_clusters: plans.n_clusters,
        tracked_frames: views.len(),
    })
}

#[allow(clippy::too_many_arguments)]
fn reconstruct_cluster(
    plan: &ClusterPlan,
    views: &[TrackedView],
    luma: &HashMap<usize, Plane>,
    colour: &HashMap<usize, RgbImage>,
    model: &FaceModel,
    spec: &DepthSpec,
    backend: Backend,
) -> Result<ClusterDepth> {
    let prep = prepare(plan, views, luma, model, spec)?;
    let t0 = std::time::Instant::now();
    let (solved, used) = solve_on(&prep, spec, backend)?;
    let solve_ms = t0.elapsed().as_secs_f64() * 1e3;
    let map = prep.depth_map(&solved, spec);
    let rv = &views[plan.reference];
    let mid = 0.5 * (prep.prior.near + prep.prior.far);
    let centre = rv.pose.translation;
    let sidecar = Sidecar {
        cluster: plan.cluster,
        reference_frame: rv.name.clone(),
        measurement_frames: plan.measurements.iter().map(|&i| views[i].name.clone()).collect(),
        cluster_frames: plan.frames.iter().map(|&i| views[i].name.clone()).collect(),
        expression_centroid: plan.centroid.clone(),
        expression_std: plan.std,
        max_parallax_deg: plan.max_parallax_deg,
        camera: prep.camera,
        width: map.width,
        height: map.height,
        units: "millimetres (camera-space z), 0 = unknown",
        mode: spec.params.mode,
        backend: used,
        levels: spec.params.levels,
        depth_range_mm: [prep.range.near, prep.range.far],
        known_pixels: map.known(),
        solve_ms,
        measurement_alignment: prep.alignments.clone(),
        alignment_summary: super::align::AlignmentSummary::of(&prep.alignments),
    };
    let colour = colour
        .get(&rv.frame)
        .cloned()
        .ok_or_else(|| depth_error(format!("reference frame {} was not read", rv.name)))?;
    Ok(ClusterDepth {
        sidecar,
        map,
        colour,
        pivot: [centre.x, centre.y, mid],
    })
}

/// Runs the solver on the chosen backend; returns D and the backend's name.
pub fn solve_on(
    prep: &super::reconstruct::Prepared,
    spec: &DepthSpec,
    backend: Backend,
) -> Result<(Plane, String)> {
    #[cfg(feature = "gpu")]
    if backend != Backend::Cpu {
        match super::gpu::GpuDepth::new()? {
            Some(gpu) => {
                let solver = super::solver::DepthSolver::new(spec);
                let r = gpu.solve(&solver, &prep.costs, &prep.g, &prep.ranges(spec))?;
                return Ok((r.d, format!("gpu: {}", gpu.adapter())));
            }
            None if backend == Backend::Gpu => {
                return Err(depth_error("--backend gpu: wgpu found no adapter"));
            }
            None => {}
        }
    }
    #[cfg(not(feature = "gpu"))]
    if backend == Backend::Gpu {
        return Err(depth_error(
            "--backend gpu: this build has no GPU path (build with --features gpu)",
        ));
    }
    Ok((prep.solve(spec)?.d, "cpu".to_string()))
}

#[derive(Serialize)]
struct Summary<'a> {
    tracked_frames: usize,
    clusters_found: usize,
    clusters_reconstructed: Vec<&'a Sidecar>,
    skipped: &'a [String],
}

/// Writes `cluster_NNN/{depth.png, depth.json, points.ply, view_left.png, view_right.png,
/// reference.png}` per cluster and `summary.json`.
pub fn write_video_depth(out: &Path, vd: &VideoDepth, novel_yaw_deg: f32) -> Result<()> {
    create_dir_all(out)?;
    for c in &vd.clusters {
        let dir = out.join(format!("cluster_{:03}", c.sidecar.cluster));
        create_dir_all(&dir)?;
        write_depth_png16(&dir.join("depth.png"), &c.map)?;
        let json = serde_json::to_vec_pretty(&c.sidecar).map_err(|e| depth_error(e.to_string()))?;
        write_atomic_bytes(dir.join("depth.json"), &json)?;
        write_ply(&dir.join("points.ply"), &c.map, &c.colour)?;
        write_png(&dir.join("reference.png"), &c.colour)?;
        write_png(
            &dir.join("view_left.png"),
            &novel_view(&c.map, &c.colour, -novel_yaw_deg, c.pivot),
        )?;
        write_png(
            &dir.join("view_right.png"),
            &novel_view(&c.map, &c.colour, novel_yaw_deg, c.pivot),
        )?;
    }
    let summary = Summary {
        tracked_frames: vd.tracked_frames,
        clusters_found: vd.n_clusters,
        clusters_reconstructed: vd.clusters.iter().map(|c| &c.sidecar).collect(),
        skipped: &vd.skipped,
    };
    let json = serde_json::to_vec_pretty(&summary).map_err(|e| depth_error(e.to_string()))?;
    write_atomic_bytes(out.join("summary.json"), &json)
}
