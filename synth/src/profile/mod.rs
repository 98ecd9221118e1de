//! Face profiling (Zhu et al. 2016, the 300W-LP idea, on facecap's own model, fitter and
//! renderer): an annotated real photo becomes a textured 3D face that is re-rendered at new
//! poses, composited back into its own photo, with the 68 landmarks projected from the model.
//!
//! Per photo:
//! 1. a square crop around the annotation (`crop.margin` landmark-box sides, `crop.size` px);
//! 2. the bilinear model fitted to the 68 landmarks with the project's fitter (as `facefit
//!    image`, optionally with the identity);
//! 3. the crop lifted into a colour UV texture through the fitted mesh with the depth-tested
//!    visibility of `facecap::render::uv`, unseen texels taken from the mirror side
//!    ([`facecap::face3d::MirrorMap`]), the rest filled by push-pull ([`fill`]);
//! 4. the image region the fitted head covers (grown by `composite.cover_dilation`) filled from
//!    the photo around it by push-pull, so the original face does not show twice;
//! 5. per view, the head at the new yaw / pitch / roll (and expression) rendered from the
//!    texture over that background; the landmarks are the model's at the new pose with the
//!    contour rule for the jaw line (`LandmarkMap::vertices_for`, thesis Fig. 4.1), so they
//!    follow the silhouette and agree with the image by construction.
//!
//! Limits (see README "Face profiling"): the texture carries the photo's lighting, which turns
//! with the head; hair, ears and neck are not modelled (the head's scalp takes whatever the photo
//! shows there, the neck stays where it was); the filled region is a smooth blend of its border
//! without detail; triangles with too little real or mirrored texture are not drawn, so the
//! turned head's far side shows the filled background rather than invented skin.

pub mod config;
pub mod fill;
pub mod texture;

use crate::dataset::{image_seed, png_bytes, write_sample, DatasetFolder, ManifestRow, SampleFiles};
use crate::sheet::{contact_sheet, Tile};
use config::ProfileSpec;
use facecap::face3d::{Camera, FaceModel, MirrorMap, Pose};
use facecap::fit::{fit_single_image, CoefficientBox, FitParams, FitResult, LandmarkFitter, PinholeCamera};
use facecap::io::atomic::{create_dir_all, write_atomic_bytes};
use facecap::io::{Dataset, DatasetOptions, Sample};
use facecap::render::uv::{depth_visible, render_depth, render_gbuffer, LiftParams, UvAtlas};
use facecap::render::{rasterize, Cull, RasterParams, NO_TRIANGLE};
use facecap::{Error, Result, Shape};
use fill::push_pull;
use image::{Rgb, RgbImage};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};
use rayon::prelude::*;
use serde::Serialize;
use std::path::{Path, PathBuf};
use texture::{fill_rest, lift_colour, mirror_fill, ColourTexture, TexelSource};

/// Tolerance of the vertex mirror match on the mean face (model units, mm).
const MIRROR_TOLERANCE: f32 = 1.0;
/// Depth tolerance of the landmark visibility flags (mm), as the synthetic renderer's default.
const LANDMARK_VISIBILITY_TOLERANCE: f32 = 6.0;

/// The square crop a photo is resampled into: output pixel `j` shows photo position
/// `(j + 0.5) / scale + origin - 0.5` (0-based pixel centres).
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct CropFrame {
    /// Left and top edge of the crop in the photo (continuous pixel-edge coordinates).
    pub origin: [f32; 2],
    /// Output pixels per photo pixel.
    pub scale: f32,
}

impl CropFrame {
    /// The square of `margin` landmark-box sides about the box's centre, `size` px wide.
    pub fn around(landmarks: &Shape, margin: f32, size: u32) -> CropFrame {
        let b = landmarks.bbox();
        let side = (margin * b.width.max(b.height)).max(1.0);
        let c = b.centre();
        // Edges of the box of pixel centres are half a pixel out.
        CropFrame {
            origin: [c[0] + 0.5 - 0.5 * side, c[1] + 0.5 - 0.5 * side],
            scale: size as f32 / side,
        }
    }

    pub fn to_crop(&self, p: [f32; 2]) -> [f32; 2] {
        [0, 1].map(|k| (p[k] + 0.5 - self.origin[k]) * self.scale - 0.5)
    }

    pub fn to_photo(&self, q: [f32; 2]) -> [f32; 2] {
        [0, 1].map(|k| (q[k] + 0.5) / self.scale + self.origin[k] - 0.5)
    }

    /// The crop, bilinear, edge pixels repeated where it leaves the photo.
    pub fn resample(&self, photo: &RgbImage, size: u32) -> RgbImage {
        let (w, h) = (photo.width().max(1) as f32, photo.height().max(1) as f32);
        RgbImage::from_fn(size, size, |x, y| {
            let p = self.to_photo([x as f32, y as f32]);
            let c = texture::sample_rgb(photo, p[0].clamp(0.0, w - 1.0), p[1].clamp(0.0, h - 1.0))
                .unwrap_or([0.0; 3]);
            Rgb(c.map(|v| v.round().clamp(0.0, 255.0) as u8))
        })
    }
}

/// A photo crop with its fitted model.
#[derive(Clone, Debug)]
pub struct PhotoFit {
    pub crop: RgbImage,
    pub frame: CropFrame,
    /// The annotation in crop pixels.
    pub landmarks: Shape,
    pub fit: FitResult,
    pub identity: Vec<f32>,
    pub expression: Vec<f32>,
    pub pose: Pose,
    pub camera: Camera,
    /// Mean landmark residual, crop pixels, and as a share of the outer-eye-corner distance.
    pub residual_px: f64,
    pub residual_nme: f64,
}

/// A photo's face as a textured model, ready to be re-posed.
pub struct TexturedFace {
    pub photo: PhotoFit,
    pub texture: ColourTexture,
    /// Per model triangle: drawn in new views.
    pub drawn: Vec<bool>,
    /// The crop with the original head's region filled from its surroundings.
    pub background: Vec<[f32; 3]>,
    /// Per landmark: the surface point (triangle vertices, barycentric weights) the annotation
    /// marks, for the inner landmarks when `views.anchor_landmarks` is on and the annotation
    /// falls on the fitted mesh; `None` follows the model's landmark vertex (and the contour
    /// rule for the jaw line).
    pub anchors: Vec<Option<SurfaceAnchor>>,
    /// Per landmark: annotation minus the model's landmark at the photo's pose for the jaw line
    /// (zero for the others), crop pixels; see `views.jaw_offset_fade_deg`.
    pub jaw_offsets: Vec<[f32; 2]>,
}

/// A point on the mesh surface: `sum w_i V[v_i]`, which moves with the mesh.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SurfaceAnchor {
    pub vertices: [u32; 3],
    pub weights: [f32; 3],
}

impl SurfaceAnchor {
    pub fn point(&self, verts: &[[f32; 3]]) -> [f32; 3] {
        let [a, b, c] = self.vertices.map(|v| verts[v as usize]);
        let w = self.weights;
        [0, 1, 2].map(|k| w[0] * a[k] + w[1] * b[k] + w[2] * c[k])
    }

    /// The anchor of the surface that the G-buffer shows at pixel `q`: the covering triangle and
    /// the perspective-correct weights that project exactly onto `q` (screen-space weights
    /// `l_i` of the projected corners give `w_i = (l_i / z_i) / sum_j (l_j / z_j)`).
    fn at_pixel(
        model: &FaceModel,
        verts: &[[f32; 3]],
        camera: &Camera,
        gb: &facecap::render::GBuffer,
        q: [f32; 2],
    ) -> Option<SurfaceAnchor> {
        let (x, y) = (q[0].round(), q[1].round());
        if !(x >= 0.0 && y >= 0.0 && (x as usize) < gb.width && (y as usize) < gb.height) {
            return None;
        }
        let t = gb.triangle[y as usize * gb.width + x as usize];
        if t == NO_TRIANGLE {
            return None;
        }
        let tri = model.triangles[t as usize];
        let p = tri.map(|v| verts[v as usize]);
        let s = p.map(|v| camera.project(v));
        let area = (s[1][0] - s[0][0]) * (s[2][1] - s[0][1]) - (s[1][1] - s[0][1]) * (s[2][0] - s[0][0]);
        if area.abs() < 1e-9 {
            return None;
        }
        let edge = |a: [f32; 2], b: [f32; 2]| (b[0] - a[0]) * (q[1] - a[1]) - (b[1] - a[1]) * (q[0] - a[0]);
        let l = [
            edge(s[1], s[2]) / area,
            edge(s[2], s[0]) / area,
            edge(s[0], s[1]) / area,
        ];
        let r = [l[0] / p[0][2], l[1] / p[1][2], l[2] / p[2][2]];
        let sum = r[0] + r[1] + r[2];
        if sum.is_nan() || sum.abs() <= 1e-12 {
            return None;
        }
        Some(SurfaceAnchor {
            vertices: tri,
            weights: r.map(|v| v / sum),
        })
    }
}

/// The pose and expression of one new view.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct ViewParams {
    pub yaw: f32,
    pub pitch: f32,
    pub roll: f32,
    pub expression: Vec<f32>,
    /// The head's identity when `views.identity_jitter` changed it (else the fitted one).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub identity: Option<Vec<f32>>,
}

/// How much of a rendered view's face is real.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct ViewShares {
    /// Rendered head pixels.
    pub face_pixels: usize,
    pub seen: f64,
    pub mirrored: f64,
    pub filled: f64,
}

impl ViewShares {
    /// Texture not seen in the photo at this pixel's surface point: mirrored or filled.
    pub fn invented(&self) -> f64 {
        self.mirrored + self.filled
    }
}

/// One re-rendered view.
pub struct ProfiledView {
    pub image: RgbImage,
    pub landmarks: Shape,
    pub visible: Vec<bool>,
    pub landmark_vertices: Vec<usize>,
    pub params: ViewParams,
    pub rotation: [[f32; 3]; 3],
    pub translation: [f32; 3],
    pub shares: ViewShares,
}

/// `centre` moved by Gaussian steps of `scale` half-widths of `b` per coefficient, projected
/// back into `b`.
fn jitter_in_box(b: &CoefficientBox, centre: &[f64], scale: f32, rng: &mut ChaCha8Rng) -> Vec<f32> {
    let stepped: Vec<f64> = centre
        .iter()
        .enumerate()
        .map(|(j, &c)| {
            let half = 0.5 * (b.upper()[j] - b.lower()[j]);
            let z: f64 = StandardNormal.sample(rng);
            c + scale as f64 * half * z
        })
        .collect();
    to_f32(&b.project(&stepped))
}

/// The fitter, atlas and mirror map shared by every photo of a run.
pub struct Profiler {
    pub spec: ProfileSpec,
    fitter: LandmarkFitter,
    atlas: UvAtlas,
    mirror: MirrorMap,
}

/// The outer eye corners (iBUG 36 and 45), the 300-W normaliser.
fn outer_eye_distance(s: &Shape) -> f64 {
    if s.len() < 46 {
        return f64::NAN;
    }
    let (a, b) = (s.point(36), s.point(45));
    (((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2)) as f64).sqrt()
}

fn to_f32(v: &[f64]) -> Vec<f32> {
    v.iter().map(|&x| x as f32).collect()
}

/// Grows a mask by `r` pixels (square structuring element, separable).
fn dilate(mask: &[bool], w: usize, h: usize, r: usize) -> Vec<bool> {
    if r == 0 {
        return mask.to_vec();
    }
    let mut rows = vec![false; w * h];
    for y in 0..h {
        for x in 0..w {
            let (a, b) = (x.saturating_sub(r), (x + r).min(w - 1));
            rows[y * w + x] = (a..=b).any(|xx| mask[y * w + xx]);
        }
    }
    let mut out = vec![false; w * h];
    for y in 0..h {
        for x in 0..w {
            let (a, b) = (y.saturating_sub(r), (y + r).min(h - 1));
            out[y * w + x] = (a..=b).any(|yy| rows[yy * w + x]);
        }
    }
    out
}

/// The model's triangles with the undrawn ones made degenerate (the rasteriser skips them).
fn masked_triangles(model: &FaceModel, drawn: &[bool]) -> Vec<[u32; 3]> {
    model
        .triangles
        .iter()
        .zip(drawn)
        .map(|(t, &d)| if d { *t } else { [0, 0, 0] })
        .collect()
}

impl Profiler {
    /// Builds the procedural model of `spec.config.fit`, its fitter, the whole-mesh UV atlas and
    /// the mirror map.
    pub fn new(spec: ProfileSpec) -> Result<Profiler> {
        let f = &spec.config.fit;
        let model = crate::morphable::face_model_with_mean_face(f.n_id, f.n_exp, f.model_seed, f.mean_face)?;
        Profiler::with_model(spec, model)
    }

    pub fn with_model(spec: ProfileSpec, model: FaceModel) -> Result<Profiler> {
        let all = vec![true; model.triangles.len()];
        let atlas = UvAtlas::of_triangles(&model, &all, spec.config.texture.size);
        let mirror = MirrorMap::build(&model, MIRROR_TOLERANCE);
        let fitter = LandmarkFitter::new(model, &FitParams::default())?;
        Ok(Profiler {
            spec,
            fitter,
            atlas,
            mirror,
        })
    }

    pub fn model(&self) -> &FaceModel {
        self.fitter.model()
    }

    pub fn mirror_map(&self) -> &MirrorMap {
        &self.mirror
    }

    pub fn atlas(&self) -> &UvAtlas {
        &self.atlas
    }

    fn camera(&self) -> PinholeCamera {
        let size = self.spec.config.crop.size;
        let focal = Camera::focal_for_fov(size, self.spec.config.fit.fov_deg);
        PinholeCamera::centred(focal as f64, size, size)
    }

    /// Crops the photo around its annotation and fits the model to the landmarks.
    pub fn fit_photo(&self, photo: &RgbImage, annotation: &Shape) -> Result<PhotoFit> {
        let c = &self.spec.config.crop;
        let frame = CropFrame::around(annotation, c.margin, c.size);
        let crop = frame.resample(photo, c.size);
        let pts: Vec<[f32; 2]> = annotation.points().map(|p| frame.to_crop(p)).collect();
        let landmarks = Shape::from_points(&pts);
        self.fit_crop(crop, frame, landmarks)
    }

    /// Fits the model to landmarks given in the crop's pixels.
    pub fn fit_crop(&self, crop: RgbImage, frame: CropFrame, landmarks: Shape) -> Result<PhotoFit> {
        if landmarks.len() != self.fitter.n_landmarks() {
            return Err(Error::Dimension {
                context: "profiled photo's landmarks (the model's scheme)".into(),
                expected: self.fitter.n_landmarks(),
                got: landmarks.len(),
            });
        }
        let camera = self.camera();
        let fit = if self.spec.config.fit.fit_identity {
            fit_single_image(&self.fitter, &landmarks, &camera)?
        } else {
            self.fitter.fit_frame(&landmarks, &camera, None, None)?
        };
        let residual_px = fit.mean_residual();
        let residual_nme = residual_px / outer_eye_distance(&landmarks);
        Ok(PhotoFit {
            identity: to_f32(&fit.identity),
            expression: to_f32(&fit.expression),
            pose: fit.face3d_pose(),
            camera: Camera::from(&fit.camera),
            crop,
            frame,
            landmarks,
            fit,
            residual_px,
            residual_nme,
        })
    }

    fn lift_params(&self) -> LiftParams {
        let t = &self.spec.config.texture;
        LiftParams {
            depth_tolerance: t.depth_tolerance,
            min_cos_view: t.min_cos_view,
            // Profiling keeps the photo's own edge texels: the mirror and fill cover the rest.
            edge_margin: 0,
            edge_depth_jump: f32::INFINITY,
        }
    }

    /// Camera-space vertices of the fitted identity with expression `e` at `pose`.
    fn vertices(&self, identity: &[f32], e: &[f32], pose: &Pose) -> Vec<[f32; 3]> {
        self.model()
            .core
            .mesh(identity, e)
            .into_iter()
            .map(|p| pose.apply(p))
            .collect()
    }

    /// Lifts the crop into the texture, fills it, decides the drawn triangles and fills the
    /// original head's region of the crop.
    pub fn texture(&self, photo: PhotoFit) -> TexturedFace {
        let model = self.model();
        let size = photo.crop.width() as usize;
        let verts = self.vertices(&photo.identity, &photo.expression, &photo.pose);
        let gb = render_gbuffer(model, &verts, &photo.camera, size, size);
        let mut tex = lift_colour(
            &self.atlas,
            model,
            &verts,
            &photo.camera,
            &gb,
            &self.lift_params(),
            &photo.crop,
        );
        if self.spec.config.texture.mirror {
            mirror_fill(&mut tex, &self.atlas, model, &self.mirror);
        }
        let drawn = self.drawn_triangles(&tex);
        fill_rest(&mut tex);
        let contour = &model.landmarks.contour_landmarks;
        let anchors = photo
            .landmarks
            .points()
            .enumerate()
            .map(|(l, q)| {
                let inner = !contour.contains(&l);
                (self.spec.config.views.anchor_landmarks && inner)
                    .then(|| SurfaceAnchor::at_pixel(model, &verts, &photo.camera, &gb, q))
                    .flatten()
            })
            .collect();
        let model_at_photo =
            model.landmarks_2d(&photo.identity, &photo.expression, &photo.pose, &photo.camera);
        let jaw_offsets = photo
            .landmarks
            .points()
            .zip(model_at_photo.points())
            .enumerate()
            .map(|(l, (a, m))| {
                let d = [a[0] - m[0], a[1] - m[1]];
                if contour.contains(&l) && d[0].is_finite() && d[1].is_finite() {
                    d
                } else {
                    [0.0, 0.0]
                }
            })
            .collect();
        // The original head's region: where the drawn part of the fitted mesh covers the crop.
        let tris = masked_triangles(model, &drawn);
        let cover = rasterize(
            &verts,
            &tris,
            &photo.camera,
            size,
            size,
            &RasterParams {
                near: 1.0,
                cull: Cull::Back,
            },
        );
        let mask: Vec<bool> = cover.triangle.iter().map(|&t| t != NO_TRIANGLE).collect();
        let r = (self.spec.config.composite.cover_dilation * size as f32).round() as usize;
        let hole = dilate(&mask, size, size, r);
        let mut background: Vec<[f32; 3]> = photo.crop.pixels().map(|p| p.0.map(|v| v as f32)).collect();
        let known: Vec<bool> = hole.iter().map(|&h| !h).collect();
        push_pull(&mut background, &known, size, size);
        TexturedFace {
            photo,
            texture: tex,
            drawn,
            background,
            anchors,
            jaw_offsets,
        }
    }

    /// A triangle is drawn when enough of its texels are real (seen or mirrored); a triangle too
    /// small to own a texel (or flat in UV, like the mouth cavity) when the texels nearest its
    /// vertices' UVs are all real.
    fn drawn_triangles(&self, tex: &ColourTexture) -> Vec<bool> {
        let model = self.model();
        let n = model.triangles.len();
        let (mut total, mut known) = (vec![0u32; n], vec![0u32; n]);
        for (&t, &tri) in self.atlas.texels.iter().zip(&self.atlas.triangle) {
            total[tri as usize] += 1;
            if matches!(tex.source[t as usize], TexelSource::Seen | TexelSource::Mirrored) {
                known[tri as usize] += 1;
            }
        }
        let real = |v: u32| {
            matches!(
                tex.source_at(model.uv[v as usize]),
                TexelSource::Seen | TexelSource::Mirrored
            )
        };
        let min = self.spec.config.texture.draw_min_known;
        (0..n)
            .map(|i| {
                if total[i] > 0 {
                    known[i] as f32 >= min * total[i] as f32
                } else {
                    min == 0.0 || model.triangles[i].iter().all(|&v| real(v))
                }
            })
            .collect()
    }

    /// The pose and expression of view `k` of photo `index`.
    pub fn view_params(&self, photo: &PhotoFit, index: usize, k: usize) -> ViewParams {
        let v = &self.spec.config.views;
        let mut rng = ChaCha8Rng::seed_from_u64(image_seed(v.seed, index * v.count + k));
        let (yaw0, pitch0, roll0) = photo.pose.euler();
        // One view per equal slice of the yaw range, so a photo's views spread over it.
        let slice = (v.yaw[1] - v.yaw[0]) / v.count as f32;
        let mut yaw = v.yaw[0] + slice * (k as f32 + rng.gen::<f32>());
        if v.both_sides && rng.gen::<bool>() {
            yaw = -yaw;
        }
        if v.yaw_relative {
            yaw += yaw0;
        }
        let uniform = |rng: &mut ChaCha8Rng, r: [f32; 2]| {
            if r[1] > r[0] {
                rng.gen_range(r[0]..=r[1])
            } else {
                r[0]
            }
        };
        let pitch = pitch0 + uniform(&mut rng, v.pitch);
        let roll = roll0 + uniform(&mut rng, v.roll);
        let expression = if v.expression_jitter > 0.0 {
            jitter_in_box(
                self.fitter.expression_box(),
                &photo.fit.expression,
                v.expression_jitter,
                &mut rng,
            )
        } else {
            photo.expression.clone()
        };
        let identity = (v.identity_jitter > 0.0).then(|| {
            let fitted: Vec<f64> = photo.identity.iter().map(|&u| u as f64).collect();
            jitter_in_box(
                &self.fitter.core().identity_box,
                &fitted,
                v.identity_jitter,
                &mut rng,
            )
        });
        ViewParams {
            yaw,
            pitch,
            roll,
            expression,
            identity,
        }
    }

    /// Renders the textured face at `view` over its filled background.
    pub fn render_view(&self, face: &TexturedFace, view: &ViewParams) -> ProfiledView {
        let model = self.model();
        let photo = &face.photo;
        let size = photo.crop.width() as usize;
        let pose = Pose::from_euler(view.yaw, view.pitch, view.roll, photo.pose.translation);
        let identity = view.identity.as_deref().unwrap_or(&photo.identity);
        let verts = self.vertices(identity, &view.expression, &pose);
        let tris = masked_triangles(model, &face.drawn);
        let gb = rasterize(
            &verts,
            &tris,
            &photo.camera,
            size,
            size,
            &RasterParams {
                near: 1.0,
                cull: Cull::Back,
            },
        );
        let mut counts = [0usize; 4];
        let mut img = RgbImage::new(size as u32, size as u32);
        for (i, px) in img.pixels_mut().enumerate() {
            let t = gb.triangle[i];
            let c = if t == NO_TRIANGLE {
                face.background[i]
            } else {
                let tri = model.triangles[t as usize];
                let w = gb.bary[i];
                let uv = [0, 1].map(|k| {
                    w[0] * model.uv[tri[0] as usize][k]
                        + w[1] * model.uv[tri[1] as usize][k]
                        + w[2] * model.uv[tri[2] as usize][k]
                });
                counts[face.texture.source_at(uv) as usize] += 1;
                face.texture.sample(uv)
            };
            *px = Rgb(c.map(|v| v.round().clamp(0.0, 255.0) as u8));
        }
        let model_landmarks = model.landmarks_2d(identity, &view.expression, &pose, &photo.camera);
        let mut landmark_vertices = model.landmark_vertices(identity, &view.expression, &pose, &photo.camera);
        // Camera-space point of each landmark: the annotation's surface anchor, else the vertex.
        let anchor = |l: usize| face.anchors.get(l).copied().flatten();
        let points: Vec<[f32; 3]> = (0..landmark_vertices.len())
            .map(|l| match anchor(l) {
                Some(a) => a.point(&verts),
                None => verts[landmark_vertices[l]],
            })
            .collect();
        let pts: Vec<[f32; 2]> = points
            .iter()
            .zip(model_landmarks.points())
            .enumerate()
            .map(|(l, (&p, m))| match anchor(l) {
                Some(_) => photo.camera.project_checked(p).unwrap_or(m),
                None => m,
            })
            .collect();
        // The jaw line's annotation offset, faded with the rotation away from the photo's pose.
        let fade = self.spec.config.views.jaw_offset_fade_deg;
        let pts: Vec<[f32; 2]> = if fade > 0.0 {
            let angle = (pose.rotation * photo.pose.rotation.inverse())
                .angle()
                .to_degrees();
            let w = (1.0 - angle / fade).max(0.0);
            pts.iter()
                .enumerate()
                .map(|(l, q)| {
                    let d = face.jaw_offsets.get(l).copied().unwrap_or([0.0; 2]);
                    [q[0] + w * d[0], q[1] + w * d[1]]
                })
                .collect()
        } else {
            pts
        };
        let landmarks = Shape::from_points(&pts);
        for (l, slot) in landmark_vertices.iter_mut().enumerate() {
            if let Some(a) = anchor(l) {
                // The sidecar's vertex of an anchored landmark: its heaviest corner.
                let k = (0..3)
                    .max_by(|&i, &j| a.weights[i].total_cmp(&a.weights[j]))
                    .unwrap_or(0);
                *slot = a.vertices[k] as usize;
            }
        }
        let full = render_depth(model, &verts, &photo.camera, size, size);
        let visible = points
            .iter()
            .zip(landmarks.points())
            .map(|(p, q)| {
                let inside =
                    q[0] >= 0.0 && q[1] >= 0.0 && q[0] <= (size - 1) as f32 && q[1] <= (size - 1) as f32;
                inside && depth_visible(&full, q, p[2], LANDMARK_VISIBILITY_TOLERANCE)
            })
            .collect();
        let on = counts.iter().sum::<usize>();
        let share = |c: usize| if on > 0 { c as f64 / on as f64 } else { 0.0 };
        let m = pose.rotation.matrix();
        ProfiledView {
            image: img,
            landmarks,
            visible,
            landmark_vertices,
            params: view.clone(),
            rotation: [0, 1, 2].map(|r| [0, 1, 2].map(|c| m[(r, c)])),
            translation: [pose.translation.x, pose.translation.y, pose.translation.z],
            shares: ViewShares {
                face_pixels: on,
                seen: share(counts[TexelSource::Seen as usize]),
                mirrored: share(counts[TexelSource::Mirrored as usize]),
                // Texels off the chart count as filled: nothing real is there.
                filled: share(counts[TexelSource::Filled as usize] + counts[TexelSource::Outside as usize]),
            },
        }
    }
}

/// The photo a profiled image came from.
#[derive(Clone, Debug, Serialize)]
pub struct SourceRecord {
    pub image: PathBuf,
    pub pts: PathBuf,
    pub key: String,
}

/// The quality flags of one view.
#[derive(Clone, Debug, Serialize)]
pub struct QualityRecord {
    pub fit_residual_px: f64,
    pub fit_residual_nme: f64,
    pub seen_share: f64,
    pub mirrored_share: f64,
    pub filled_share: f64,
    pub invented_share: f64,
}

/// The sidecar of a profiled image (the keys `facecap::io::Dataset` reads: `bbox`, `split`,
/// `subsets`; `landmark_vertices` marks a facesynth folder that is complete only with its
/// manifest).
#[derive(Clone, Debug, Serialize)]
pub struct ProfileSidecar {
    pub image: String,
    pub split: String,
    pub subsets: Vec<String>,
    pub bbox: [f32; 4],
    pub visible: Vec<bool>,
    pub landmark_vertices: Vec<usize>,
    pub source: SourceRecord,
    pub crop: CropFrame,
    pub view_index: usize,
    pub view: ViewParams,
    /// The photo's fitted pose, degrees.
    pub source_yaw: f32,
    pub source_pitch: f32,
    pub source_roll: f32,
    /// The rendered head's 3D truth, under the key and names of facesynth's sidecars, so SCDM's
    /// ground-truth targets and `faceeval mesh` read profiled faces as they read rendered ones.
    pub params: ProfileTruth,
    pub quality: QualityRecord,
}

/// The 3D truth of a profiled view: exact by construction (the image is drawn from it), in the
/// profiler's face model (`[fit]`: model seed, sizes, mean face).
#[derive(Clone, Debug, Serialize)]
pub struct ProfileTruth {
    /// Model to camera, `F = R V + t` (Eq. 3.16).
    pub rotation: [[f32; 3]; 3],
    pub translation: [f32; 3],
    pub camera: Camera,
    pub identity: Vec<f32>,
    pub expression: Vec<f32>,
}

/// One row of `quality.csv`: every view attempted, written or dropped.
#[derive(Clone, Debug, Serialize)]
pub struct QualityRow {
    pub image: String,
    pub source: String,
    pub view: usize,
    pub yaw: f32,
    pub pitch: f32,
    pub roll: f32,
    pub source_yaw: f32,
    pub fit_residual_px: f64,
    pub fit_residual_nme: f64,
    pub seen_share: f64,
    pub mirrored_share: f64,
    pub filled_share: f64,
    pub invented_share: f64,
    pub kept: bool,
    pub reason: String,
}

/// What a run wrote.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct ProfileSummary {
    pub photos: usize,
    /// Photos dropped before rendering (unreadable, fit failed or above the residual threshold).
    pub photos_dropped: usize,
    pub views_written: usize,
    pub views_dropped: usize,
    pub seconds: f64,
}

/// The samples of `dataset` the spec selects, in dataset order.
pub fn select_sources(dataset: &Dataset, spec: &ProfileSpec) -> Result<Vec<usize>> {
    let mut idx = spec.source.indices(dataset)?;
    let limit = spec.config.source.limit;
    if limit > 0 {
        idx.truncate(limit);
    }
    Ok(idx)
}

/// Everything one photo produced.
struct PhotoOutcome {
    rows: Vec<ManifestRow>,
    quality: Vec<QualityRow>,
    tiles: Vec<Tile>,
    dropped_photo: bool,
}

fn csv_bytes(rows: &[QualityRow], path: &Path) -> Result<Vec<u8>> {
    let mut w = csv::Writer::from_writer(Vec::new());
    for r in rows {
        w.serialize(r).map_err(|e| Error::Dataset {
            path: path.to_path_buf(),
            msg: format!("cannot encode CSV: {e}"),
        })?;
    }
    w.into_inner().map_err(|e| Error::Dataset {
        path: path.to_path_buf(),
        msg: format!("cannot encode CSV: {e}"),
    })
}

impl Profiler {
    /// Profiles photo `index` (its sample `s`) and writes its kept views into `folder`.
    fn profile_one(
        &self,
        folder: &DatasetFolder,
        index: usize,
        s: &Sample,
        with_tiles: bool,
    ) -> Result<PhotoOutcome> {
        let cfg = &self.spec.config;
        let source_name = s.image_path.display().to_string();
        let mut out = PhotoOutcome {
            rows: Vec::new(),
            quality: Vec::new(),
            tiles: Vec::new(),
            dropped_photo: false,
        };
        let drop_photo = |out: &mut PhotoOutcome, reason: String, resid: (f64, f64)| {
            out.dropped_photo = true;
            out.quality.push(QualityRow {
                image: String::new(),
                source: source_name.clone(),
                view: 0,
                yaw: f32::NAN,
                pitch: f32::NAN,
                roll: f32::NAN,
                source_yaw: f32::NAN,
                fit_residual_px: resid.0,
                fit_residual_nme: resid.1,
                seen_share: f64::NAN,
                mirrored_share: f64::NAN,
                filled_share: f64::NAN,
                invented_share: f64::NAN,
                kept: false,
                reason,
            });
        };
        let photo = match facecap::io::image::load_rgb(&s.image_path) {
            Ok(p) => p,
            Err(e) => {
                drop_photo(&mut out, format!("unreadable: {e}"), (f64::NAN, f64::NAN));
                return Ok(out);
            }
        };
        let fit = match self.fit_photo(&photo, &s.shape) {
            Ok(f) => f,
            Err(e) => {
                drop_photo(&mut out, format!("fit failed: {e}"), (f64::NAN, f64::NAN));
                return Ok(out);
            }
        };
        let resid = (fit.residual_px, fit.residual_nme);
        // A NaN residual (no eye-corner distance) is dropped too.
        let acceptable = fit.residual_nme <= cfg.quality.max_fit_residual as f64;
        if !acceptable {
            drop_photo(
                &mut out,
                format!(
                    "fit residual {:.4} above quality.max_fit_residual {}",
                    fit.residual_nme, cfg.quality.max_fit_residual
                ),
                resid,
            );
            return Ok(out);
        }
        if with_tiles {
            out.tiles.push(Tile {
                image: fit.crop.clone(),
                landmarks: fit.landmarks.clone(),
                visible: vec![true; fit.landmarks.len()],
            });
        }
        let (yaw0, pitch0, roll0) = fit.pose.euler();
        let face = self.texture(fit);
        let photo = &face.photo;
        let key_stem = s.key.replace('/', "_");
        for k in 0..cfg.views.count {
            let params = self.view_params(photo, index, k);
            let v = self.render_view(&face, &params);
            let stem = format!("profile_{key_stem}_v{k}");
            let quality = QualityRecord {
                fit_residual_px: photo.residual_px,
                fit_residual_nme: photo.residual_nme,
                seen_share: v.shares.seen,
                mirrored_share: v.shares.mirrored,
                filled_share: v.shares.filled,
                invented_share: v.shares.invented(),
            };
            let kept =
                v.shares.invented() <= cfg.quality.max_invented_share as f64 && v.shares.face_pixels > 0;
            let folder_name = if self.spec.split == "train" {
                "trainset"
            } else {
                "testset"
            };
            out.quality.push(QualityRow {
                image: if kept {
                    format!("{folder_name}/{stem}.png")
                } else {
                    String::new()
                },
                source: source_name.clone(),
                view: k,
                yaw: params.yaw,
                pitch: params.pitch,
                roll: params.roll,
                source_yaw: yaw0,
                fit_residual_px: quality.fit_residual_px,
                fit_residual_nme: quality.fit_residual_nme,
                seen_share: quality.seen_share,
                mirrored_share: quality.mirrored_share,
                filled_share: quality.filled_share,
                invented_share: quality.invented_share,
                kept,
                reason: if kept {
                    String::new()
                } else {
                    format!(
                        "invented share {:.3} above quality.max_invented_share {}",
                        quality.invented_share, cfg.quality.max_invented_share
                    )
                },
            });
            if !kept {
                if with_tiles {
                    // A blank tile keeps the photo's views on its row of the sheet.
                    out.tiles.push(Tile {
                        image: RgbImage::from_pixel(8, 8, Rgb([20, 20, 20])),
                        landmarks: Shape::from_points(&[]),
                        visible: Vec::new(),
                    });
                }
                continue;
            }
            let mut subsets: Vec<String> = crate::scene::subset_tags(params.yaw, false, false)
                .into_iter()
                .map(String::from)
                .collect();
            subsets.push("full".into());
            subsets.push("profiled".into());
            let bbox = self.spec.box_rule.derive(&v.landmarks, &format!("{stem}.png"));
            let files = SampleFiles {
                split: self.spec.split,
                stem,
                subsets,
                bbox,
            };
            let row = write_sample(folder.out(), &files, &v.image, &v.landmarks, |image| {
                ProfileSidecar {
                    image,
                    split: files.split.into(),
                    subsets: files.subsets.clone(),
                    bbox: [bbox.x, bbox.y, bbox.width, bbox.height],
                    visible: v.visible.clone(),
                    landmark_vertices: v.landmark_vertices.clone(),
                    source: SourceRecord {
                        image: s.image_path.clone(),
                        pts: s.pts_path.clone(),
                        key: s.key.clone(),
                    },
                    crop: photo.frame,
                    view_index: k,
                    view: params.clone(),
                    source_yaw: yaw0,
                    source_pitch: pitch0,
                    source_roll: roll0,
                    params: ProfileTruth {
                        rotation: v.rotation,
                        translation: v.translation,
                        camera: photo.camera,
                        identity: params.identity.clone().unwrap_or_else(|| photo.identity.clone()),
                        expression: params.expression.clone(),
                    },
                    quality: quality.clone(),
                }
            })?;
            out.rows.push(row);
            if with_tiles {
                out.tiles.push(Tile {
                    image: v.image,
                    landmarks: v.landmarks,
                    visible: v.visible,
                });
            }
        }
        Ok(out)
    }
}

/// Profiles the selected photos of the 300-W folder `dataset` into `out`: the dataset folder
/// (`trainset/` or `testset/`, `.pts`, sidecars, `manifest.csv` last), `quality.csv` (every view
/// attempted, with its flags and why it was dropped), `sheet.png` (the first photos beside their
/// views) and `profile.toml` (the resolved config).
pub fn profile_dataset(profiler: &Profiler, dataset: &Path, out: &Path) -> Result<ProfileSummary> {
    let start = std::time::Instant::now();
    let spec = &profiler.spec;
    let (ds, _) = spec.source.open(dataset, DatasetOptions::new())?;
    let selected = select_sources(&ds, spec)?;
    create_dir_all(out)?;
    let resolved = toml::to_string(&spec.config).map_err(|e| Error::Dataset {
        path: out.to_path_buf(),
        msg: format!("cannot encode the resolved config: {e}"),
    })?;
    write_atomic_bytes(out.join("profile.toml"), resolved.as_bytes())?;
    let folder = DatasetFolder::begin(out, "facesynth profile")?;
    let bar = facecap::progress::bar(selected.len() as u64, "profiling faces");
    let sheet_faces = spec.config.output.sheet_faces;
    let outcomes: Vec<PhotoOutcome> = selected
        .par_iter()
        .enumerate()
        .map(|(order, &i)| {
            let r = profiler.profile_one(&folder, i, &ds.samples[i], order < sheet_faces);
            bar.inc(1);
            r
        })
        .collect::<Result<Vec<_>>>()?;
    bar.finish_and_clear();
    let mut rows = Vec::new();
    let mut quality = Vec::new();
    let mut tiles = Vec::new();
    let mut summary = ProfileSummary {
        photos: selected.len(),
        ..ProfileSummary::default()
    };
    for o in outcomes {
        summary.photos_dropped += o.dropped_photo as usize;
        summary.views_dropped += o.quality.iter().filter(|q| !q.kept && !o.dropped_photo).count();
        rows.extend(o.rows);
        quality.extend(o.quality);
        tiles.extend(o.tiles);
    }
    summary.views_written = rows.len();
    let qpath = out.join("quality.csv");
    write_atomic_bytes(&qpath, &csv_bytes(&quality, &qpath)?)?;
    if !tiles.is_empty() {
        let sheet = contact_sheet(&tiles, 1 + spec.config.views.count, 160);
        let path = out.join("sheet.png");
        write_atomic_bytes(&path, &png_bytes(&sheet, &path)?)?;
    }
    folder.finish(&rows)?;
    summary.seconds = start.elapsed().as_secs_f64();
    Ok(summary)
}
