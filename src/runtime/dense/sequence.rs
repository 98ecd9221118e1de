//! The dense stage over a tracked video: Algorithm 3 (texture update, smooth, track, shrink the
//! smoothness weight) inside Algorithm 2's outer loop (texture re-estimated from the dense
//! pass's good frames, then track again), with the per-frame occlusion test of Algorithm 2,
//! lines 4-7.

use super::flow::{forward_backward, pyramid, LkParams, Windows};
use super::image::{GradientFrame, GrayF32};
use super::params::{DenseSpec, OcclusionParams};
use super::photometric::{photometric_energy, solve_frame, FrameParams, SolveSettings, VertexData};
use super::region::FaceRegion;
use super::texture::{
    atlas_sampled_at, lift, render_depth, render_gbuffer, seen, FaceTexture, FrameView, LiftParams,
    TextureBuilder, UvAtlas,
};
use crate::face3d::{Blendshapes, Camera, FaceModel};
use crate::fit::rigid::{exp_so3, log_so3, Rigid};
use crate::fit::PinholeCamera;
use crate::render::{DepthImage, GBuffer, NO_TRIANGLE};
use crate::runtime::track::params::SmoothingMode;
use crate::runtime::track::smooth::{smooth_at, window};
use crate::Shape;
use image::GrayImage;
use rayon::prelude::*;

/// What the dense stage needs about one frame from the landmark track.
#[derive(Clone, Debug)]
pub struct DenseInput {
    /// The landmark track's pose and expression; `None` for a lost frame.
    pub start: Option<(Rigid, Vec<f64>)>,
    /// Good for the texture: tracked, not blurry.
    pub good: bool,
}

/// The dense result of one frame.
#[derive(Clone, Debug)]
pub struct DenseFrame {
    pub params: Option<FrameParams>,
    /// Mean Huber photometric energy at the end (grey levels squared).
    pub energy: f64,
    /// Per tracked vertex (`DenseTracker::tracked_vertices`): visible by the depth and view test.
    pub visible: Vec<bool>,
    /// Per tracked vertex: excluded by the occlusion test (forward-backward, flow length, patch).
    pub occluded: Vec<bool>,
    /// Per tracked vertex: the pixel it projects to under the final parameters.
    pub pixels: Vec<[f32; 2]>,
    /// Per tracked vertex: the occlusion test's window difference in the last inner solve
    /// (grey levels; NaN where not measured), from which the next pass's baselines come.
    pub patch_difference: Vec<f32>,
    /// Inner solves run.
    pub inner_iterations: usize,
}

/// A frame's texture-step input: its parameters and, for the median, its excluded vertices.
type LiftInput = (FrameParams, Option<Vec<bool>>);

/// Per-iteration log of Algorithm 3.
#[derive(Clone, Debug, serde::Serialize)]
pub struct DenseIteration {
    pub outer: usize,
    pub inner: usize,
    pub beta: f64,
    pub mean_energy: f64,
    /// Known texels of the iteration's texture: of the texels the solve reads
    /// ([`DenseTracker::solve_atlas`]) unless the occlusion test renders the whole texture.
    pub texels_known: usize,
    pub millis: f64,
}

/// The person's model, texture atlas and tracked vertices for the dense stage.
pub struct DenseTracker<'a> {
    pub model: &'a FaceModel,
    pub spec: DenseSpec,
    pub identity: Vec<f32>,
    pub camera: PinholeCamera,
    pub region: FaceRegion,
    pub atlas: UvAtlas,
    /// The texels the tracked vertices' texture samples read (a few per vertex): with the
    /// occlusion test off the solve reads nothing else, so Algorithm 3's texture steps lift
    /// these and the whole atlas is lifted once, for the final texture.
    pub solve_atlas: UvAtlas,
    /// Expression blendshapes of the person (all vertices).
    pub blendshapes: Blendshapes,
    pub expression_box: Vec<(f64, f64)>,
}

impl<'a> DenseTracker<'a> {
    pub fn new(
        model: &'a FaceModel,
        identity: &[f64],
        camera: PinholeCamera,
        spec: DenseSpec,
    ) -> DenseTracker<'a> {
        let u: Vec<f32> = identity.iter().map(|&v| v as f32).collect();
        let region = FaceRegion::new(model, &u, spec.max_vertices);
        let atlas = UvAtlas::new(model, &region, spec.texture_size);
        let uvs: Vec<[f32; 2]> = region.tracked.iter().map(|&v| model.uv[v]).collect();
        let solve_atlas = atlas_sampled_at(&atlas, &uvs);
        let blendshapes = model.core.expression_blendshapes(&u);
        let expression_box = model
            .core
            .expression_range()
            .into_iter()
            .map(|(lo, hi)| (lo as f64, hi as f64))
            .collect();
        DenseTracker {
            model,
            spec,
            identity: u,
            camera,
            region,
            atlas,
            solve_atlas,
            blendshapes,
            expression_box,
        }
    }

    pub fn tracked_vertices(&self) -> &[usize] {
        &self.region.tracked
    }

    /// Camera-space vertices of the whole mesh.
    pub fn camera_mesh(&self, pose: &Rigid, e: &[f64]) -> Vec<[f32; 3]> {
        let e32: Vec<f32> = e.iter().map(|&v| v as f32).collect();
        let r = pose.rotation.cast::<f32>();
        let t = pose.translation.cast::<f32>();
        self.blendshapes
            .apply(&e32)
            .into_iter()
            .map(|p| {
                let q = r * nalgebra::Vector3::new(p[0], p[1], p[2]) + t;
                [q.x, q.y, q.z]
            })
            .collect()
    }

    /// The 2D landmarks of the person under `pose` and `e` (contour from the silhouette).
    pub fn landmarks(&self, pose: &Rigid, e: &[f64]) -> Shape {
        let e32: Vec<f32> = e.iter().map(|&v| v as f32).collect();
        let p = crate::face3d::Pose::new(
            nalgebra::Rotation3::from_matrix_unchecked(pose.rotation.cast::<f32>()),
            pose.translation.cast::<f32>(),
        );
        let cam = Camera::from(&self.camera);
        // The person's blendshapes, as the solve uses: the bilinear core per candidate vertex
        // reads a thousand scattered fibres each.
        let mesh = self.blendshapes.apply(&e32);
        let at = |v: usize| p.project(&cam, mesh[v]);
        let pts: Vec<[f32; 2]> = self
            .model
            .landmarks
            .vertices_for(at)
            .into_iter()
            .map(at)
            .collect();
        Shape::from_points(&pts)
    }

    fn lift_params(&self) -> LiftParams {
        LiftParams {
            depth_tolerance: self.spec.depth_tolerance as f32,
            min_cos_view: self.spec.min_cos_view as f32,
            edge_margin: self.spec.edge_margin as u32,
            edge_depth_jump: self.spec.edge_depth_jump as f32,
        }
    }

    /// The texels `frame` shows under `pose`, `e`, with `excluded` vertices left out.
    pub fn lift_frame(
        &self,
        image: &GrayF32,
        pose: &Rigid,
        e: &[f64],
        excluded: Option<&[bool]>,
    ) -> Vec<Option<f32>> {
        self.lift_frame_with(image, &FrameParams::new(*pose, e.to_vec()), excluded)
    }

    /// [`Self::lift_frame`] with the frame's photometric correction undone: a texel's value is
    /// `(F - b) / (a + l . n)` (`n` its camera-space normal), so the texture the next solve
    /// reads is the one that frame's gain, bias and shading were fitted against.
    pub fn lift_frame_with(
        &self,
        image: &GrayF32,
        p: &FrameParams,
        excluded: Option<&[bool]>,
    ) -> Vec<Option<f32>> {
        self.lift_through(&self.atlas, image, p, excluded)
    }

    /// [`Self::lift_frame_with`] at the texels of `atlas` (this tracker's atlas or a part of it,
    /// as [`Self::solve_atlas`]), in its order.
    pub fn lift_through(
        &self,
        atlas: &UvAtlas,
        image: &GrayF32,
        p: &FrameParams,
        excluded: Option<&[bool]>,
    ) -> Vec<Option<f32>> {
        let verts = self.camera_mesh(&p.pose, &p.expression);
        let cam = Camera::from(&self.camera);
        let gb = render_depth(self.model, &verts, &cam, image.width, image.height);
        let view = FrameView {
            vertices: &verts,
            camera: &cam,
            image,
            depth: &gb,
        };
        let params = self.lift_params();
        if p.gain == 1.0 && p.bias == 0.0 && p.light == [0.0; 3] {
            return lift(atlas, self.model, &view, &params, excluded, |v, _, _| Some(v));
        }
        let normals = crate::render::vertex_normals(&verts, &self.model.triangles);
        lift(atlas, self.model, &view, &params, excluded, |v, tri, w| {
            let shade = p.shading(interpolate(tri, w, &normals));
            (shade > 0.05).then(|| ((v as f64 - p.bias) / shade) as f32)
        })
    }

    /// The per-vertex solve data for the tracked vertices under `texture`; `None` where the
    /// texture is unknown.
    pub fn vertex_data_for(&self, texture: &FaceTexture) -> Vec<Option<VertexData>> {
        let k = self.blendshapes.n_shapes;
        self.region
            .tracked
            .iter()
            .map(|&v| {
                let t = texture.sample(self.model.uv[v])?;
                Some(VertexData {
                    basis: (0..k)
                        .map(|s| {
                            let b = self.blendshapes.vertex(s, v);
                            [b[0] as f64, b[1] as f64, b[2] as f64]
                        })
                        .collect(),
                    texture: t as f64,
                    normal: [0.0; 3],
                })
            })
            .collect()
    }

    /// The textured face rendered under `p` into a frame of `width` x `height` (NaN off the
    /// tracked surface), with the depth buffer it was rendered from.
    pub fn render_frame(
        &self,
        texture: &FaceTexture,
        p: &FrameParams,
        width: usize,
        height: usize,
    ) -> (GrayF32, GBuffer) {
        let mesh = self.camera_mesh(&p.pose, &p.expression);
        let gb = render_gbuffer(self.model, &mesh, &Camera::from(&self.camera), width, height);
        let normals = crate::render::vertex_normals(&mesh, &self.model.triangles);
        let img = self.render_texture(&gb, texture, p, &normals, [0, 0, width, height]);
        (img, gb)
    }

    /// Renders the textured face (gain, bias and shading applied; `normals` in camera space,
    /// per model vertex) into a NaN image of the frame's size, inside `bounds` (x0, y0, x1,
    /// y1) only.
    fn render_texture(
        &self,
        gb: &GBuffer,
        texture: &FaceTexture,
        p: &FrameParams,
        normals: &[[f32; 3]],
        bounds: [usize; 4],
    ) -> GrayF32 {
        let mut out = GrayF32::new(gb.width, gb.height, f32::NAN);
        for y in bounds[1]..bounds[3] {
            for x in bounds[0]..bounds[2] {
                let i = y * gb.width + x;
                let t = gb.triangle[i];
                if t == NO_TRIANGLE || !self.region.triangle[t as usize] {
                    continue;
                }
                let tri = self.model.triangles[t as usize];
                let b = gb.bary[i];
                let uv = [0, 1].map(|c| {
                    (0..3)
                        .map(|k| b[k] * self.model.uv[tri[k] as usize][c])
                        .sum::<f32>()
                });
                if let Some(v) = texture.sample(uv) {
                    out.data[i] = (p.shading(interpolate(tri, b, normals)) * v as f64 + p.bias) as f32;
                }
            }
        }
        out
    }

    /// Where each tracked vertex of the camera-space `mesh` lands in the frame (`None` behind
    /// the camera).
    fn tracked_pixels(&self, mesh: &[[f32; 3]], cam: &Camera) -> Vec<Option<[f32; 2]>> {
        self.region
            .tracked
            .iter()
            .map(|&v| cam.project_checked(mesh[v]))
            .collect()
    }

    /// The part of a `width x height` frame whose gradients a solve started at `p` reads: the
    /// tracked vertices' box there, widened by a quarter of its larger side and at least 24
    /// pixels, room for the solve's steps (a frame's change from its start is a few pixels).
    pub fn gradient_window(&self, p: &FrameParams, width: usize, height: usize) -> [usize; 4] {
        let mesh = self.camera_mesh(&p.pose, &p.expression);
        let pixels = self.tracked_pixels(&mesh, &Camera::from(&self.camera));
        let all = vec![true; pixels.len()];
        let [x0, y0, x1, y1] = bounds_of(&pixels, &all, width, height, 0);
        let margin = (x1.saturating_sub(x0).max(y1.saturating_sub(y0)) / 4).max(24);
        bounds_of(&pixels, &all, width, height, margin)
    }

    /// The coarse level of the coarse-to-fine solve, when `coarse_sigma > 0`.
    pub fn coarse_frame(&self, img: &GrayImage) -> Option<GradientFrame> {
        (self.spec.coarse_sigma > 0.0).then(|| GradientFrame::blurred(img, self.spec.coarse_sigma as f32))
    }

    fn settings(&self, beta: f64) -> SolveSettings {
        SolveSettings {
            huber: self.spec.huber,
            pose_steps: self.spec.pose_steps,
            expression_steps: self.spec.expression_steps,
            beta,
            prior_rotation: self.spec.prior_rotation,
            prior_translation: self.spec.prior_translation,
            prior_expression: self.spec.prior_expression,
            damping: self.spec.damping,
            light_prior: if self.spec.shading {
                self.spec.light_prior
            } else {
                f64::INFINITY
            },
            expression_box: self.expression_box.clone(),
        }
    }

    /// Algorithm 2, lines 4-7, on one frame: visibility by depth and view angle, the occlusion
    /// test by forward-backward flow between the rendering and the frame, then the photometric
    /// solve over the remaining vertices; repeated while the flow is not negligible.
    ///
    /// `baseline`: per tracked vertex, its median window difference over the video in the
    /// previous pass ([`patch_baselines`]). Where one is known, a vertex is occluded when its
    /// difference exceeds the baseline by `patch_excess`, so a vertex the texture always misses
    /// a little (shading, highlights) is not flagged in every frame, while a hand passing over
    /// it still is. `None` on the first pass.
    #[allow(clippy::too_many_arguments)] // one frame's inputs: frames, texture, vertices, start, target, weight, baselines
    pub fn track_frame(
        &self,
        frame: &GradientFrame,
        coarse: Option<&GradientFrame>,
        texture: &FaceTexture,
        verts: &[Option<VertexData>],
        start: &FrameParams,
        target: &FrameParams,
        beta: f64,
        baseline: Option<&[f32]>,
    ) -> DenseFrame {
        let settings = self.settings(beta);
        let occ = &self.spec.occlusion;
        let lk = LkParams {
            radius: occ.window_radius,
            levels: occ.levels,
            iterations: occ.iterations,
        };
        let cam32 = Camera::from(&self.camera);
        let n = verts.len();
        let mut data: Vec<VertexData> = verts
            .iter()
            .map(|v| {
                v.clone().unwrap_or(VertexData {
                    basis: Vec::new(),
                    texture: 0.0,
                    normal: [0.0; 3],
                })
            })
            .collect();
        let known: Vec<bool> = verts.iter().map(Option::is_some).collect();
        let mut p = start.clone();
        let mut visible = vec![false; n];
        let mut occluded = vec![false; n];
        let mut settled = vec![false; n];
        let mut differences = vec![f32::NAN; n];
        let lift = self.lift_params();
        let patch_limit = |i: usize| match baseline.map(|b| b[i]).filter(|b| b.is_finite()) {
            Some(b) if occ.patch_excess > 0.0 => b as f64 + occ.patch_excess,
            _ => occ.max_patch_difference,
        };
        let mut inner = 0;
        let frame_pyr = occ.enabled.then(|| pyramid(&frame.image, occ.levels));
        for it in 0..occ.inner_iterations.max(1) {
            inner = it + 1;
            let mesh = self.camera_mesh(&p.pose, &p.expression);
            // The occlusion test renders the textured face (triangle ids); the visibility test
            // alone reads depth, a fifth of the G-buffer's writes.
            let (w, h) = (frame.image.width, frame.image.height);
            let gbuffer = occ
                .enabled
                .then(|| render_gbuffer(self.model, &mesh, &cam32, w, h));
            let depth_only;
            let depth: &dyn DepthImage = match &gbuffer {
                Some(g) => g,
                None => {
                    depth_only = render_depth(self.model, &mesh, &cam32, w, h);
                    &depth_only
                }
            };
            let normals = crate::render::vertex_normals(&mesh, &self.model.triangles);
            // The shading term needs model-space normals: n_model = R^T n_camera.
            let rt = p.pose.rotation.transpose();
            for (d, &v) in data.iter_mut().zip(&self.region.tracked) {
                let n = normals[v];
                let m = rt * nalgebra::Vector3::new(n[0] as f64, n[1] as f64, n[2] as f64);
                d.normal = [m.x, m.y, m.z];
            }
            let pixels = self.tracked_pixels(&mesh, &cam32);
            for (i, &v) in self.region.tracked.iter().enumerate() {
                let pt = mesh[v];
                let len = crate::render::dot(pt, pt).sqrt();
                let facing = -crate::render::dot(normals[v], pt) / len.max(1e-6);
                visible[i] = known[i]
                    && facing >= self.spec.min_cos_view as f32
                    && pixels[i].is_some_and(|q| seen(depth, q, pt[2], &lift));
            }
            let mut flows = Vec::new();
            if let (Some(frame_pyr), Some(gb)) = (&frame_pyr, &gbuffer) {
                let bounds = bounds_of(&pixels, &visible, gb.width, gb.height, 8 * (1 << occ.levels));
                let rendered = self.render_texture(gb, texture, &p, &normals, bounds);
                let rend_pyr = pyramid(&rendered, occ.levels);
                let mut windows = Windows::default();
                let region = (occ.region_threshold > 0.0)
                    .then(|| occluder_region(&rendered, &frame.image, bounds, occ));
                for i in 0..n {
                    occluded[i] = false;
                    settled[i] = false;
                    differences[i] = f32::NAN;
                    let Some(q) = pixels[i].filter(|_| visible[i]) else {
                        continue;
                    };
                    match forward_backward(&rend_pyr, frame_pyr, q, &lk, &mut windows) {
                        Some((f, fb)) => {
                            let d = patch_difference(
                                &rendered,
                                &frame.image,
                                q,
                                f,
                                occ.window_radius,
                                &mut windows,
                            );
                            let len = (f[0] * f[0] + f[1] * f[1]).sqrt() as f64;
                            flows.push(len);
                            differences[i] = d;
                            occluded[i] = fb as f64 > occ.max_forward_backward
                                || len > occ.max_flow
                                || d as f64 > patch_limit(i);

                            settled[i] = len < occ.min_displacement;
                        }
                        // No flow where the rendering's window has no texture (most of a
                        // synthetic face's skin): the window difference in place decides.
                        None => {
                            let d = patch_difference(
                                &rendered,
                                &frame.image,
                                q,
                                [0.0, 0.0],
                                occ.window_radius,
                                &mut windows,
                            );
                            differences[i] = d;
                            occluded[i] = d.is_finite() && d as f64 > patch_limit(i);
                        }
                    }
                    if let Some(r) = &region {
                        occluded[i] |= r.contains(q);
                    }
                }
            }
            let active: Vec<bool> = (0..n)
                .map(|i| visible[i] && !occluded[i] && !(it > 0 && settled[i]))
                .collect();
            if it == 0 {
                if let Some(c) = coarse {
                    // The blur smears an occluder over the face beside it: the coarse solve also
                    // leaves out the vertices near an occluded one.
                    let reach = 2.0 * self.spec.coarse_sigma as f32 + occ.window_radius as f32;
                    let near = near_flagged(&pixels, &occluded, reach);
                    let coarse_active: Vec<bool> = (0..n).map(|i| active[i] && !near[i]).collect();
                    p = solve_frame(&data, &coarse_active, &p, target, &self.camera, c, &settings).0;
                }
            }
            let (next, _) = solve_frame(&data, &active, &p, target, &self.camera, frame, &settings);
            p = next;
            if flows.is_empty() {
                break;
            }
            flows.sort_by(f64::total_cmp);
            if flows[flows.len() / 2] < occ.flow_threshold {
                break;
            }
        }
        let active: Vec<bool> = (0..n).map(|i| visible[i] && !occluded[i]).collect();
        let (energy, _) = photometric_energy(&data, &active, &p, &self.camera, frame, self.spec.huber);
        let mesh = self.camera_mesh(&p.pose, &p.expression);
        let pixels = self
            .region
            .tracked
            .iter()
            .map(|&v| cam32.project_checked(mesh[v]).unwrap_or([f32::NAN; 2]))
            .collect();
        DenseFrame {
            params: Some(p),
            energy,
            visible,
            occluded,
            pixels,
            patch_difference: differences,
            inner_iterations: inner,
        }
    }

    /// Smoothed targets (Alg. 3 line 4): each run of consecutive tracked frames smoothed by the
    /// DCT smoother over a centred window, with strength scaled by `scale`.
    fn smooth(&self, params: &[Option<FrameParams>], scale: f64) -> Vec<Option<FrameParams>> {
        let lo: Vec<f64> = self.expression_box.iter().map(|b| b.0).collect();
        let hi: Vec<f64> = self.expression_box.iter().map(|b| b.1).collect();
        let mut out = params.to_vec();
        let mut i = 0;
        while i < params.len() {
            if params[i].is_none() {
                i += 1;
                continue;
            }
            let start = i;
            while i < params.len() && params[i].is_some() {
                i += 1;
            }
            let run: Vec<&FrameParams> = params[start..i].iter().flatten().collect();
            let len = run.len();
            for t in 0..len {
                let (a, b) = window(SmoothingMode::TwoSided, self.spec.smoothing_window, t, len);
                let frames: Vec<(&Rigid, &[f64])> = run[a..b]
                    .iter()
                    .map(|p| (&p.pose, p.expression.as_slice()))
                    .collect();
                if let Ok((pose, e)) =
                    smooth_at(&frames, t - a, self.spec.smoothing_strength * scale, &lo, &hi)
                {
                    if let Some(o) = out[start + t].as_mut() {
                        o.pose = pose;
                        o.expression = e;
                    }
                }
            }
        }
        out
    }

    /// The whole dense stage on a video: returns per-frame results, the final texture and the
    /// iteration log. `frames[i]` pairs with `inputs[i]`.
    pub fn run(
        &self,
        frames: &[GrayImage],
        inputs: &[DenseInput],
    ) -> (Vec<DenseFrame>, FaceTexture, Vec<DenseIteration>) {
        let n = frames.len().min(inputs.len());
        let mut params: Vec<Option<FrameParams>> = inputs[..n]
            .iter()
            .map(|d| {
                d.start
                    .as_ref()
                    .map(|(pose, e)| FrameParams::new(*pose, e.clone()))
            })
            .collect();
        let landmark_fits = params.clone();
        let mut results: Vec<DenseFrame> = (0..n).map(|_| empty_frame(self.region.tracked.len())).collect();
        let mut log = Vec::new();
        let mut texture = FaceTexture {
            size: self.spec.texture_size,
            value: vec![None; self.spec.texture_size * self.spec.texture_size],
        };
        let grays: Vec<GrayF32> = frames[..n].par_iter().map(GrayF32::from_gray).collect();
        // Only the occlusion test's rendering reads texels between the vertices' samples.
        let loop_atlas = if self.spec.occlusion.enabled {
            &self.atlas
        } else {
            &self.solve_atlas
        };
        let mut last_lifts = None;
        for outer in 0..self.spec.dense_iterations {
            let mut beta = self.spec.beta;
            let mut last_energy = f64::INFINITY;
            for inner in 0..self.spec.photometric_iterations {
                let t0 = std::time::Instant::now();
                // Alg. 3 line 3: the texture from the current parameters. The first outer
                // iteration keeps the running mean; later ones the median of the good frames
                // with the occluded vertices left out.
                let use_median = outer > 0;
                let lifts: Vec<Option<LiftInput>> = (0..n)
                    .map(|i| {
                        let p = params[i].as_ref().filter(|_| inputs[i].good)?;
                        Some((p.clone(), use_median.then(|| self.excluded_vertices(&results[i]))))
                    })
                    .collect();
                // The last texture step that can run lifts the whole atlas for the texture
                // returned; an earlier stop re-lifts its last step's frames after the loop.
                let last_possible =
                    outer + 1 == self.spec.dense_iterations && inner + 1 == self.spec.photometric_iterations;
                let atlas = if last_possible { &self.atlas } else { loop_atlas };
                texture = self.texture_from(atlas, &grays, &lifts, use_median);
                last_lifts = Some((lifts, use_median, atlas.len() == self.atlas.len()));
                // Alg. 3 line 4: smooth; line 5: track every frame from its smoothed start.
                let targets = self.smooth(&params, beta / self.spec.beta.max(1e-12));
                let verts = self.vertex_data_for(&texture);
                let anchor = self.spec.landmark_anchor;
                let baselines = (self.spec.occlusion.enabled && (outer > 0 || inner > 0))
                    .then(|| patch_baselines(&results));
                let tracked: Vec<DenseFrame> = (0..n)
                    .into_par_iter()
                    .map(|i| match (&params[i], &targets[i]) {
                        (Some(_), Some(target)) => {
                            let coarse = self.coarse_frame(&frames[i]);
                            // Two pulls on one scale are one pull to their weighted mean.
                            let target = match (&landmark_fits[i], anchor > 0.0) {
                                (Some(a), true) => blend(target, a, anchor / (beta + anchor)),
                                _ => target.clone(),
                            };
                            // Gradients where the solve reads them only: the Sobel pass over the
                            // whole frame cost as much as the solve itself.
                            let (w, h) = (frames[i].width() as usize, frames[i].height() as usize);
                            let window = self.gradient_window(&target, w, h);
                            let frame = GradientFrame::within(&frames[i], grays[i].clone(), window);
                            let weight = if landmark_fits[i].is_some() {
                                beta + anchor
                            } else {
                                beta
                            };
                            self.track_frame(
                                &frame,
                                coarse.as_ref(),
                                &texture,
                                &verts,
                                &target,
                                &target,
                                weight,
                                baselines.as_deref(),
                            )
                        }
                        _ => empty_frame(self.region.tracked.len()),
                    })
                    .collect();
                let energies: Vec<f64> = tracked
                    .iter()
                    .filter(|f| f.params.is_some())
                    .map(|f| f.energy)
                    .collect();
                let mean_energy = energies.iter().sum::<f64>() / energies.len().max(1) as f64;
                for (i, f) in tracked.into_iter().enumerate() {
                    if f.params.is_some() {
                        params[i] = f.params.clone();
                    }
                    results[i] = f;
                }
                log.push(DenseIteration {
                    outer,
                    inner,
                    beta,
                    mean_energy,
                    texels_known: texture.known(),
                    millis: t0.elapsed().as_secs_f64() * 1e3,
                });
                // Alg. 3 line 6: shrink the smoothness penalty.
                beta *= self.spec.beta_shrink;
                let change = (last_energy - mean_energy).abs() / mean_energy.max(1e-12);
                last_energy = mean_energy;
                if change < self.spec.min_energy_change {
                    break;
                }
            }
        }
        // The texture returned is the last texture step's, over the whole atlas.
        if let Some((lifts, use_median, false)) = last_lifts {
            texture = self.texture_from(&self.atlas, &grays, &lifts, use_median);
        }
        (results, texture, log)
    }

    /// Alg. 3 line 3 over `atlas`'s texels: each listed frame lifted under its parameters with
    /// its excluded vertices left out; the running mean, or the median when `use_median`.
    fn texture_from(
        &self,
        atlas: &UvAtlas,
        grays: &[GrayF32],
        lifts: &[Option<LiftInput>],
        use_median: bool,
    ) -> FaceTexture {
        let mut builder = TextureBuilder::new(atlas);
        // A few frames per thread at a time, added in frame order (the running mean's sums are
        // order-sensitive): a whole video's lifts of the full atlas held at once were 200 MB.
        let chunk = 4 * rayon::current_num_threads();
        for (ls, gs) in lifts.chunks(chunk).zip(grays.chunks(chunk)) {
            let lifted: Vec<Option<Vec<Option<f32>>>> = ls
                .par_iter()
                .zip(gs)
                .map(|(l, g)| {
                    let (p, excluded) = l.as_ref()?;
                    Some(self.lift_through(atlas, g, p, excluded.as_deref()))
                })
                .collect();
            for l in lifted.iter().flatten() {
                builder.add(l, use_median);
            }
        }
        if use_median {
            builder.median(self.spec.texture_min_count)
        } else {
            builder.mean(self.spec.texture_min_count)
        }
    }

    /// Per model vertex: excluded by the frame's occlusion test (for the median texture).
    pub fn excluded_vertices(&self, f: &DenseFrame) -> Vec<bool> {
        let mut ex = vec![false; self.model.n_vertices()];
        for (i, &v) in self.region.tracked.iter().enumerate() {
            ex[v] = f.occluded.get(i).copied().unwrap_or(false);
        }
        ex
    }
}

/// The parameters a share `w` of the way from `a` to `b` (rotation along the geodesic): the
/// minimiser of `(1 - w) |P - a|^2 + w |P - b|^2` on the prior's scales.
fn blend(a: &FrameParams, b: &FrameParams, w: f64) -> FrameParams {
    let dw = log_so3(&(a.pose.rotation.transpose() * b.pose.rotation));
    FrameParams {
        pose: Rigid {
            rotation: a.pose.rotation * exp_so3(&(w * dw)),
            translation: a.pose.translation + w * (b.pose.translation - a.pose.translation),
        },
        expression: a
            .expression
            .iter()
            .zip(&b.expression)
            .map(|(x, y)| x + w * (y - x))
            .collect(),
        gain: a.gain,
        bias: a.bias,
        light: a.light,
    }
}

/// Per tracked vertex: the median of its window difference over the frames that measured it
/// (NaN where fewer than 5 did).
pub fn patch_baselines(frames: &[DenseFrame]) -> Vec<f32> {
    let n = frames.iter().map(|f| f.patch_difference.len()).max().unwrap_or(0);
    let mut column = Vec::with_capacity(frames.len());
    (0..n)
        .map(|i| {
            column.clear();
            column.extend(
                frames
                    .iter()
                    .filter_map(|f| f.patch_difference.get(i).copied())
                    .filter(|d| d.is_finite()),
            );
            if column.len() < 5 {
                return f32::NAN;
            }
            let mid = column.len() / 2;
            *column.select_nth_unstable_by(mid, f32::total_cmp).1
        })
        .collect()
}

/// The barycentric mix `w` of a per-vertex quantity over triangle `tri`.
fn interpolate(tri: [u32; 3], w: [f32; 3], values: &[[f32; 3]]) -> [f64; 3] {
    [0, 1, 2].map(|c| (0..3).map(|k| w[k] * values[tri[k] as usize][c]).sum::<f32>() as f64)
}

fn empty_frame(n: usize) -> DenseFrame {
    DenseFrame {
        params: None,
        energy: f64::NAN,
        visible: vec![false; n],
        occluded: vec![false; n],
        pixels: vec![[f32::NAN; 2]; n],
        patch_difference: vec![f32::NAN; n],
        inner_iterations: 0,
    }
}

/// The occlusion region of a frame ([`OcclusionParams`]'s region rule), over `bounds`.
struct Region {
    x0: usize,
    y0: usize,
    mask: GrayImage,
}

impl Region {
    fn contains(&self, q: [f32; 2]) -> bool {
        let (x, y) = (
            q[0].round() as i64 - self.x0 as i64,
            q[1].round() as i64 - self.y0 as i64,
        );
        x >= 0
            && y >= 0
            && (x as u32) < self.mask.width()
            && (y as u32) < self.mask.height()
            && self.mask.get_pixel(x as u32, y as u32)[0] > 0
    }
}

/// The region rule: where the box-averaged residual |rendering - frame| exceeds the threshold,
/// opened and closed, plus (one-piece rule) the parts of the unflagged face the flags cut off
/// from its largest part. Off the rendered face the residual is 0.
fn occluder_region(rendered: &GrayF32, frame: &GrayF32, bounds: [usize; 4], occ: &OcclusionParams) -> Region {
    use imageproc::distance_transform::Norm;
    let [x0, y0, x1, y1] = bounds;
    let (w, h) = (
        x1.saturating_sub(x0).max(1) as u32,
        y1.saturating_sub(y0).max(1) as u32,
    );
    let residual = GrayImage::from_fn(w, h, |x, y| {
        let k = (y as usize + y0) * rendered.width + x as usize + x0;
        let r = rendered.data.get(k).copied().unwrap_or(f32::NAN);
        image::Luma([if r.is_finite() && k < frame.data.len() {
            (r - frame.data[k]).abs().min(255.0) as u8
        } else {
            0
        }])
    });
    let blurred = if occ.region_blur > 0 {
        imageproc::filter::box_filter(&residual, occ.region_blur, occ.region_blur)
    } else {
        residual
    };
    let threshold = occ.region_threshold;
    let mut mask =
        imageproc::map::map_subpixels(&blurred, |v: u8| if v as f64 > threshold { 255u8 } else { 0 });
    if occ.region_open > 0 {
        imageproc::morphology::open_mut(&mut mask, Norm::LInf, occ.region_open);
    }
    if occ.region_close > 0 {
        imageproc::morphology::close_mut(&mut mask, Norm::LInf, occ.region_close);
    }
    if occ.region_keep > 0.0 {
        use imageproc::region_labelling::{connected_components, Connectivity};
        let open_face = GrayImage::from_fn(w, h, |x, y| {
            let k = (y as usize + y0) * rendered.width + x as usize + x0;
            let face = rendered.data.get(k).is_some_and(|r| r.is_finite());
            image::Luma([u8::from(face && mask.get_pixel(x, y)[0] == 0)])
        });
        let parts = connected_components(&open_face, Connectivity::Four, image::Luma([0u8]));
        let mut area: Vec<usize> = Vec::new();
        for p in parts.pixels() {
            let l = p[0] as usize;
            if l > 0 {
                if area.len() <= l {
                    area.resize(l + 1, 0);
                }
                area[l] += 1;
            }
        }
        let keep = area.iter().copied().max().unwrap_or(0) as f64 * occ.region_keep;
        for (m, p) in mask.pixels_mut().zip(parts.pixels()) {
            let l = p[0] as usize;
            if l > 0 && (area[l] as f64) < keep {
                m[0] = 255;
            }
        }
    }
    Region { x0, y0, mask }
}

/// Per point: within `reach` pixels (grid-cell approximation: the same or a neighbouring cell
/// of side `reach`) of a flagged point.
fn near_flagged(pixels: &[Option<[f32; 2]>], flagged: &[bool], reach: f32) -> Vec<bool> {
    let cell = |p: [f32; 2]| ((p[0] / reach).floor() as i64, (p[1] / reach).floor() as i64);
    let marked: std::collections::HashSet<(i64, i64)> = pixels
        .iter()
        .zip(flagged)
        .filter_map(|(p, &f)| p.filter(|_| f))
        .map(cell)
        .collect();
    pixels
        .iter()
        .map(|p| {
            p.is_some_and(|p| {
                let (cx, cy) = cell(p);
                (-1..=1).any(|dy| (-1..=1).any(|dx| marked.contains(&(cx + dx, cy + dy))))
            })
        })
        .collect()
}

/// The pixel bounds `[x0, y0, x1, y1)` of the visible projected vertices, grown by `margin`.
fn bounds_of(pixels: &[Option<[f32; 2]>], visible: &[bool], w: usize, h: usize, margin: usize) -> [usize; 4] {
    let (mut lo, mut hi) = ([f32::INFINITY; 2], [f32::NEG_INFINITY; 2]);
    for (p, _) in pixels.iter().zip(visible).filter(|(_, &v)| v) {
        if let Some(p) = p {
            for k in 0..2 {
                lo[k] = lo[k].min(p[k]);
                hi[k] = hi[k].max(p[k]);
            }
        }
    }
    if !lo[0].is_finite() {
        return [0, 0, 0, 0];
    }
    let m = margin as f32;
    [
        (lo[0] - m).max(0.0) as usize,
        (lo[1] - m).max(0.0) as usize,
        ((hi[0] + m).max(0.0) as usize).min(w),
        ((hi[1] + m).max(0.0) as usize).min(h),
    ]
}

/// Mean absolute difference between the rendering's window at `q` and the frame's window at
/// `q + f` (the rendering already carries gain and bias); `INFINITY` when undefined.
fn patch_difference(
    rendered: &GrayF32,
    frame: &GrayF32,
    q: [f32; 2],
    f: [f32; 2],
    radius: usize,
    scratch: &mut Windows,
) -> f32 {
    let Windows { a, b, .. } = scratch;
    rendered.sample_window(q[0], q[1], radius, a);
    frame.sample_window(q[0] + f[0], q[1] + f[1], radius, b);
    let (mut s, mut n) = (0.0f32, 0);
    for (x, y) in a.iter().zip(b.iter()) {
        if x.is_finite() && y.is_finite() {
            s += (x - y).abs();
            n += 1;
        }
    }
    if n == 0 {
        f32::INFINITY
    } else {
        s / n as f32
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Vector3;

    fn params(w: [f64; 3], t: [f64; 3], e: [f64; 2]) -> FrameParams {
        FrameParams::new(
            Rigid {
                rotation: exp_so3(&Vector3::from(w)),
                translation: Vector3::from(t),
            },
            e.to_vec(),
        )
    }

    /// A 60 x 60 rendered face of vertical stripes (100 and 140 grey levels) in an 80 x 80
    /// frame; the frame pastes over it a flat 24 x 24 square at the stripes' mean, 20 grey
    /// levels off every stripe.
    fn striped_face_with_square() -> (GrayF32, GrayF32) {
        let mut rendered = GrayF32::new(80, 80, f32::NAN);
        let mut frame = GrayF32::new(80, 80, 0.0);
        for y in 10..70 {
            for x in 10..70 {
                let v = if (x / 4) % 2 == 0 { 100.0 } else { 140.0 };
                rendered.data[y * 80 + x] = v;
                frame.data[y * 80 + x] = if (30..54).contains(&x) && (30..54).contains(&y) {
                    120.0
                } else {
                    v
                };
            }
        }
        (rendered, frame)
    }

    #[test]
    fn the_region_rule_flags_the_occluder_and_leaves_the_rest() {
        let (rendered, frame) = striped_face_with_square();
        let occ = OcclusionParams {
            region_threshold: 10.0,
            region_blur: 1,
            region_open: 0,
            region_close: 3,
            ..OcclusionParams::default()
        };
        let r = occluder_region(&rendered, &frame, [0, 0, 80, 80], &occ);
        // Every pixel of the square differs by 20 grey levels: all inside are flagged, and
        // nothing farther than the blur radius from it is.
        for y in 31..53 {
            for x in 31..53 {
                assert!(
                    r.contains([x as f32, y as f32]),
                    "({x}, {y}) inside the square not flagged"
                );
            }
        }
        for (x, y) in [(15, 15), (65, 40), (40, 65), (20, 60), (60, 20)] {
            assert!(!r.contains([x as f32, y as f32]), "({x}, {y}) outside flagged");
        }
        // Off the crop: never flagged.
        assert!(!r.contains([-5.0, 40.0]) && !r.contains([200.0, 40.0]));
    }

    #[test]
    fn the_one_piece_rule_flags_a_matching_inside_cut_off_by_its_outline() {
        let (rendered, mut frame) = striped_face_with_square();
        // Now the square's inside matches the rendering; only a 2 px dark outline shows.
        for y in 30..54 {
            for x in 30..54 {
                let edge = !(32..52).contains(&x) || !(32..52).contains(&y);
                frame.data[y * 80 + x] = if edge { 40.0 } else { rendered.data[y * 80 + x] };
            }
        }
        let base = OcclusionParams {
            region_threshold: 10.0,
            region_blur: 0,
            region_open: 0,
            region_close: 0,
            ..OcclusionParams::default()
        };
        let outline_only = occluder_region(&rendered, &frame, [0, 0, 80, 80], &base);
        assert!(outline_only.contains([30.0, 40.0]) && !outline_only.contains([42.0, 42.0]));
        let one_piece = occluder_region(
            &rendered,
            &frame,
            [0, 0, 80, 80],
            &OcclusionParams {
                region_keep: 0.3,
                ..base
            },
        );
        // The inside (20 x 20 = 400 px) is a part under 0.3 of the rest of the face (about
        // 2,900 px): flagged; the face outside the square is not.
        assert!(one_piece.contains([42.0, 42.0]) && one_piece.contains([33.0, 50.0]));
        assert!(!one_piece.contains([20.0, 20.0]) && !one_piece.contains([60.0, 60.0]));
    }

    #[test]
    fn blend_walks_the_geodesic_from_a_to_b() {
        let a = params([0.1, -0.2, 0.05], [1.0, 2.0, 600.0], [0.2, -0.4]);
        let b = params([-0.1, 0.1, 0.3], [-3.0, 0.0, 640.0], [0.6, 0.0]);
        let at = |w: f64| blend(&a, &b, w);
        assert!((at(0.0).pose.rotation - a.pose.rotation).norm() < 1e-12);
        assert!((at(1.0).pose.rotation - b.pose.rotation).norm() < 1e-12);
        assert!((at(1.0).pose.translation - b.pose.translation).norm() < 1e-12);
        // A quarter of the way: a quarter of the relative rotation angle and of the other parts.
        let q = at(0.25);
        let full = log_so3(&(a.pose.rotation.transpose() * b.pose.rotation)).norm();
        let part = log_so3(&(a.pose.rotation.transpose() * q.pose.rotation)).norm();
        assert!((part - 0.25 * full).abs() < 1e-12, "{part} vs {full}");
        let rest = log_so3(&(q.pose.rotation.transpose() * b.pose.rotation)).norm();
        assert!((rest - 0.75 * full).abs() < 1e-12);
        assert!((q.pose.translation - Vector3::new(0.0, 1.5, 610.0)).norm() < 1e-12);
        assert!((q.expression[0] - 0.3).abs() < 1e-12 && (q.expression[1] + 0.3).abs() < 1e-12);
    }
}
