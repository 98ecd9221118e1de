//! From a tracked video to depth maps: usable frames, expression clusters with their reference
//! frame and measurements, the cost volume over the face's window, the face prior, and the
//! solve (Sec. 5.3). `facedepth` and the benchmark report call these.

use super::align::{AlignReference, Alignment};
use super::cluster::ExpressionClusters;
use super::cost_volume::{CostVolume, Costs, InverseDepthRange, RelativePose};
use super::output::DepthMap;
use super::params::{ClusterParams, DepthSpec, SearchMode};
use super::prior::{full_ranges, FacePrior};
use super::search::PixelRange;
use super::solver::{DepthSolver, SolveResult};
use super::tv::edge_weights;
use super::Plane;
use crate::face3d::{Camera, FaceModel, Pose};
use crate::render::{rasterize, RasterParams};
use crate::runtime::track::output::FrameRecord;
use crate::{Error, Result};
use nalgebra::{Rotation3, Vector3};
use serde::Serialize;
use std::collections::HashMap;

fn depth_error(msg: impl Into<String>) -> Error {
    Error::Depth { msg: msg.into() }
}

/// A frame the tracker followed: its pose, camera and coefficients.
#[derive(Clone, Debug)]
pub struct TrackedView {
    /// 0-based frame number in the video.
    pub frame: usize,
    pub name: String,
    pub pose: Pose,
    pub camera: Camera,
    pub expression: Vec<f64>,
    pub identity: Vec<f32>,
}

/// The frames of a track that carry a pose and an expression (not lost, not unreadable).
pub fn tracked_views(records: &[FrameRecord], width: u32, height: u32) -> Vec<TrackedView> {
    records
        .iter()
        .filter(|r| r.status != "lost" && r.status != "unreadable")
        .filter_map(|r| {
            let w = r.rotation?;
            let t = r.translation?;
            let e = r.expression.clone()?;
            let rot = Rotation3::from_scaled_axis(Vector3::new(w[0] as f32, w[1] as f32, w[2] as f32));
            Some(TrackedView {
                frame: r.frame,
                name: r.name.clone(),
                pose: Pose::new(rot, Vector3::new(t[0] as f32, t[1] as f32, t[2] as f32)),
                camera: Camera::pinhole(r.focal as f32, width, height),
                expression: e,
                identity: r.identity.iter().map(|&v| v as f32).collect(),
            })
        })
        .collect()
}

/// The camera-space mesh of a tracked view.
pub fn view_mesh(model: &FaceModel, view: &TrackedView) -> Vec<[f32; 3]> {
    let u = if view.identity.len() == model.core.n_id() {
        view.identity.clone()
    } else {
        model.core.mean_identity()
    };
    let e: Vec<f32> = view.expression.iter().map(|&v| v as f32).collect();
    model
        .core
        .mesh(&u, &e)
        .into_iter()
        .map(|v| view.pose.apply(v))
        .collect()
}

/// Projected area (pixels) of the camera-facing triangles: the visible face area that picks a
/// cluster's reference frame.
pub fn visible_area(mesh: &[[f32; 3]], triangles: &[[u32; 3]], camera: &Camera) -> f64 {
    let mut area = 0.0;
    for t in triangles {
        let [a, b, c] = t.map(|i| mesh[i as usize]);
        let n = crate::render::cross(crate::render::sub(b, a), crate::render::sub(c, a));
        if crate::render::dot(n, a) >= 0.0 || a[2] <= 0.0 || b[2] <= 0.0 || c[2] <= 0.0 {
            continue;
        }
        let (pa, pb, pc) = (camera.project(a), camera.project(b), camera.project(c));
        area += 0.5 * (((pb[0] - pa[0]) * (pc[1] - pa[1]) - (pc[0] - pa[0]) * (pb[1] - pa[1])) as f64).abs();
    }
    area
}

/// One expression cluster to reconstruct: its reference and measurement frames (indices into
/// the views).
#[derive(Clone, Debug, Serialize)]
pub struct ClusterPlan {
    pub cluster: usize,
    pub reference: usize,
    pub measurements: Vec<usize>,
    /// All frames of the cluster (indices into the views).
    pub frames: Vec<usize>,
    pub std: f64,
    pub centroid: Vec<f64>,
    /// The largest head turn of a measurement relative to the reference, degrees.
    pub max_parallax_deg: f64,
}

/// The clusters that can be reconstructed, and why the others cannot.
#[derive(Clone, Debug, Serialize)]
pub struct Plans {
    pub plans: Vec<ClusterPlan>,
    pub skipped: Vec<String>,
    pub n_clusters: usize,
}

/// Clusters the views by expression (online, in video order) and plans each cluster. An error
/// when no cluster can be reconstructed: too few frames, or no parallax.
pub fn plan_clusters(views: &[TrackedView], model: &FaceModel, p: &ClusterParams) -> Result<Plans> {
    if views.len() < p.min_frames {
        return Err(depth_error(format!(
            "the track has {} usable frames (pose and expression); one expression cluster needs cluster.min_frames = {}",
            views.len(),
            p.min_frames
        )));
    }
    let dim = views[0].expression.len();
    if let Some(v) = views.iter().find(|v| v.expression.len() != dim) {
        return Err(depth_error(format!(
            "frame {}: {} expression coefficients, the first tracked frame has {dim}",
            v.name,
            v.expression.len()
        )));
    }
    let mut clusters = ExpressionClusters::new(p.max_std);
    for (i, v) in views.iter().enumerate() {
        clusters.push(i, &v.expression);
    }
    let mut plans = Vec::new();
    let mut skipped = Vec::new();
    let mut largest = 0;
    let mut best_parallax = 0.0f64;
    for (ci, c) in clusters.clusters.iter().enumerate() {
        largest = largest.max(c.frames.len());
        if c.frames.len() < p.min_frames {
            skipped.push(format!(
                "cluster {ci}: {} frames, fewer than cluster.min_frames = {}",
                c.frames.len(),
                p.min_frames
            ));
            continue;
        }
        let reference = *c
            .frames
            .iter()
            .max_by(|&&a, &&b| {
                let area =
                    |i: usize| visible_area(&view_mesh(model, &views[i]), &model.triangles, &views[i].camera);
                area(a).total_cmp(&area(b))
            })
            .expect("a cluster has frames");
        let mut others: Vec<(f64, usize)> = c
            .frames
            .iter()
            .filter(|&&i| i != reference)
            .map(|&i| {
                let rel = RelativePose::between(&views[reference].pose, &views[i].pose);
                (rel.angle().to_degrees() as f64, i)
            })
            .filter(|o| o.0 <= p.max_parallax_deg)
            .collect();
        others.sort_by(|a, b| b.0.total_cmp(&a.0));
        others.truncate(p.max_measurements);
        let parallax = others.first().map_or(0.0, |o| o.0);
        best_parallax = best_parallax.max(parallax);
        if parallax < p.min_parallax_deg {
            skipped.push(format!(
                "cluster {ci}: no parallax: the head turns at most {parallax:.2} degrees from the reference frame {} (cluster.min_parallax_deg = {})",
                views[reference].name, p.min_parallax_deg
            ));
            continue;
        }
        let mut measurements: Vec<usize> = others.iter().map(|o| o.1).collect();
        measurements.sort_unstable();
        plans.push(ClusterPlan {
            cluster: ci,
            reference,
            measurements,
            frames: c.frames.clone(),
            std: c.std(),
            centroid: c.centroid(),
            max_parallax_deg: parallax,
        });
    }
    if plans.is_empty() {
        let why = if largest < p.min_frames {
            format!(
                "the largest expression cluster has {largest} frames (cluster.min_frames = {}): the video is too short or its expressions change too fast for cluster.max_std = {}",
                p.min_frames, p.max_std
            )
        } else {
            format!(
                "no cluster has parallax: the head turns at most {best_parallax:.2} degrees within a cluster (cluster.min_parallax_deg = {})",
                p.min_parallax_deg
            )
        };
        return Err(depth_error(format!(
            "no expression cluster can be reconstructed: {why}"
        )));
    }
    Ok(Plans {
        plans,
        skipped,
        n_clusters: clusters.clusters.len(),
    })
}

/// A cluster's cost volume and everything the solve needs, over the window around the face.
#[derive(Clone, Debug)]
pub struct Prepared {
    pub plan: ClusterPlan,
    pub reference_name: String,
    pub frame_size: [usize; 2],
    /// Top-left pixel and size of the reconstructed window.
    pub origin: [usize; 2],
    pub size: [usize; 2],
    pub camera: Camera,
    pub range: InverseDepthRange,
    pub costs: Costs,
    pub g: Plane,
    /// The face model's depth over the window (mm, 0 off the model).
    pub prior: FacePrior,
    /// The reconstructed region inside the window: the silhouette grown by the margin.
    pub domain: Vec<bool>,
    /// The face model's depth over the whole frame (mm, 0 off the model).
    pub model_depth: Vec<f32>,
    /// Per measurement frame, what the pose refinement did (empty when it is off).
    pub alignments: Vec<Alignment>,
}

/// Renders the tracked face's depth (mm, 0 off the model) over the whole frame.
pub fn render_model_depth(model: &FaceModel, view: &TrackedView, width: usize, height: usize) -> Vec<f32> {
    let mesh = view_mesh(model, view);
    let gb = rasterize(
        &mesh,
        &model.triangles,
        &view.camera,
        width,
        height,
        &RasterParams::default(),
    );
    gb.depth
        .into_iter()
        .map(|z| if z.is_finite() { z } else { 0.0 })
        .collect()
}

/// Builds the cost volume of a planned cluster. `frames` holds the luma of (at least) the
/// cluster's reference and measurement frames by frame number.
pub fn prepare(
    plan: &ClusterPlan,
    views: &[TrackedView],
    frames: &HashMap<usize, Plane>,
    model: &FaceModel,
    spec: &DepthSpec,
) -> Result<Prepared> {
    let p = &spec.params;
    let rv = &views[plan.reference];
    let reference = frames
        .get(&rv.frame)
        .ok_or_else(|| depth_error(format!("reference frame {} was not read", rv.name)))?;
    let (fw, fh) = (reference.width, reference.height);
    let model_depth = render_model_depth(model, rv, fw, fh);
    // The domain: the silhouette dilated by the margin (L-infinity, imageproc).
    let sil = image::GrayImage::from_fn(fw as u32, fh as u32, |x, y| {
        image::Luma([if model_depth[y as usize * fw + x as usize] > 0.0 {
            255
        } else {
            0
        }])
    });
    let margin = p.domain_margin_px.min(255) as u8;
    let grown = imageproc::morphology::dilate(&sil, imageproc::distance_transform::Norm::LInf, margin);
    let (mut x0, mut y0, mut x1, mut y1) = (fw, fh, 0, 0);
    for (x, y, px) in grown.enumerate_pixels() {
        if px[0] > 0 {
            x0 = x0.min(x as usize);
            y0 = y0.min(y as usize);
            x1 = x1.max(x as usize);
            y1 = y1.max(y as usize);
        }
    }
    if x1 < x0 || y1 < y0 {
        return Err(depth_error(format!(
            "cluster {}: the tracked face is not inside the reference frame {}",
            plan.cluster, rv.name
        )));
    }
    let (ww, wh) = (x1 - x0 + 1, y1 - y0 + 1);
    let crop = |img: &[f32]| Plane::from_fn(ww, wh, |x, y| img[(y + y0) * fw + x + x0]);
    let prior = FacePrior::new(crop(&model_depth)).ok_or_else(|| {
        depth_error(format!(
            "cluster {}: the tracked face covers no pixel of {}",
            plan.cluster, rv.name
        ))
    })?;
    let domain: Vec<bool> = (0..ww * wh)
        .map(|i| grown.get_pixel((i % ww + x0) as u32, (i / ww + y0) as u32)[0] > 0)
        .collect();
    let range = prior.volume_range(p.near_margin_mm, p.far_margin_mm, p.levels)?;
    let ref_crop = crop(&reference.data);
    let g = edge_weights(&ref_crop, p.edge_alpha, p.edge_beta);
    let mut volume = CostVolume::window(ref_crop, [x0, y0], [fw, fh], rv.camera, range);
    let aligner = p.align.enabled.then(|| {
        let depth = Plane {
            width: fw,
            height: fh,
            data: model_depth.clone(),
        };
        AlignReference::new(reference, &depth, &rv.camera, &p.align)
    });
    let mut alignments = Vec::with_capacity(plan.measurements.len());
    for &m in &plan.measurements {
        let v = &views[m];
        let img = frames
            .get(&v.frame)
            .ok_or_else(|| depth_error(format!("measurement frame {} was not read", v.name)))?;
        if img.width != fw || img.height != fh {
            return Err(depth_error(format!(
                "frame {} is {}x{}, the reference frame {} is {fw}x{fh}: every frame of a video must have one size",
                v.name, img.width, img.height, rv.name
            )));
        }
        let tracked = RelativePose::between(&rv.pose, &v.pose);
        let pose = match &aligner {
            Some(a) => {
                let (pose, info) = a.refine(img, &v.camera, &tracked);
                alignments.push(info);
                pose
            }
            None => tracked,
        };
        volume.accumulate(img, &v.camera, &pose)?;
    }
    Ok(Prepared {
        plan: plan.clone(),
        reference_name: rv.name.clone(),
        frame_size: [fw, fh],
        origin: [x0, y0],
        size: [ww, wh],
        camera: rv.camera,
        range,
        costs: volume.mean_costs()?,
        g,
        prior,
        domain,
        model_depth,
        alignments,
    })
}

impl Prepared {
    /// The search ranges of the configured mode: the face prior's rules or DTAM's full range.
    pub fn ranges(&self, spec: &DepthSpec) -> Vec<PixelRange> {
        match spec.params.mode {
            SearchMode::FacePrior => self.prior.ranges(&self.costs, &self.range, &spec.params.prior),
            SearchMode::Dtam => full_ranges(&self.costs),
        }
    }

    /// Solves on the CPU.
    pub fn solve(&self, spec: &DepthSpec) -> Result<SolveResult> {
        DepthSolver::new(spec).solve(&self.costs, &self.g, &self.ranges(spec))
    }

    /// Every pixel of the window's domain in mm (the whole solved map, no cost mask), over the
    /// whole frame; 0 outside the domain. The benchmark scores this.
    pub fn depth_mm(&self, d: &Plane) -> Vec<f32> {
        self.to_frame(|i| self.domain[i].then(|| self.range.depth(d.data[i].clamp(0.0, 1.0))))
    }

    /// The map `facedepth` writes: the domain's pixels whose mean cost at their depth is at
    /// most `max_cost` and that a measurement saw; 0 elsewhere.
    pub fn depth_map(&self, d: &Plane, spec: &DepthSpec) -> DepthMap {
        let depth = self.to_frame(|i| {
            let x = d.data[i].clamp(0.0, 1.0);
            (self.domain[i] && self.costs.seen[i] > 0.0 && self.costs.at(i, x) <= spec.params.max_cost)
                .then(|| self.range.depth(x))
        });
        DepthMap {
            width: self.frame_size[0],
            height: self.frame_size[1],
            depth,
            camera: self.camera,
        }
    }

    fn to_frame(&self, f: impl Fn(usize) -> Option<f32>) -> Vec<f32> {
        let [fw, fh] = self.frame_size;
        let mut out = vec![0.0; fw * fh];
        for y in 0..self.size[1] {
            for x in 0..self.size[0] {
                if let Some(z) = f(y * self.size[0] + x) {
                    out[(y + self.origin[1]) * fw + x + self.origin[0]] = z;
                }
            }
        }
        out
    }

    /// The face model alone over the domain: its depth on the silhouette, and off it the depth
    /// of the nearest silhouette pixel (4-neighbour breadth-first fill), so it can be scored on
    /// the same pixels as the reconstructions.
    pub fn model_only_mm(&self) -> Vec<f32> {
        let (w, h) = (self.size[0], self.size[1]);
        let mut z = self.prior.depth.data.clone();
        let mut queue: std::collections::VecDeque<usize> = (0..w * h).filter(|&i| z[i] > 0.0).collect();
        while let Some(i) = queue.pop_front() {
            let (x, y) = (i % w, i / w);
            let mut visit = |j: usize| {
                if z[j] <= 0.0 && self.domain[j] {
                    z[j] = z[i];
                    queue.push_back(j);
                }
            };
            if x > 0 {
                visit(i - 1);
            }
            if x + 1 < w {
                visit(i + 1);
            }
            if y > 0 {
                visit(i - w);
            }
            if y + 1 < h {
                visit(i + w);
            }
        }
        self.to_frame(|i| (self.domain[i] && z[i] > 0.0).then_some(z[i]))
    }
}
