//! One synthetic shot: sampling its parameters (identity, expression, pose, camera, light,
//! appearance, background, occluders, degradations) and rendering it with all ground truth.
//!
//! Faces come from a bilinear model `V = C x2 u x3 e` (thesis Eq. 3.15) behind the
//! [`FaceSource`] trait, and the ground-truth `(u, e)` are recorded in the core's own
//! coefficient space, so SCDM and the fitter estimate exactly these numbers later.

pub mod morphable_face;
pub mod test_head;

pub use crate::render::backdrop::{Backdrops, PhotoPlacement};
use crate::render::{
    self, accessories, background, degrade, occluder, raster, shade, Appearance, Camera, Canvas, Cull, Light,
    Material, Occluder, OccluderShape, RasterParams, RenderMesh,
};
use facecap::face3d::Pose;
use facecap::Shape;
use nalgebra::{Rotation3, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

/// What the renderer needs from a face model. Row 0 of the expression rows is the neutral face.
pub trait FaceSource: Sync {
    /// Length of the identity coefficient vector `u`.
    fn n_id(&self) -> usize;
    /// Length of the expression coefficient vector `e`.
    fn n_exp(&self) -> usize;
    /// Number of data identities (rows of `U_id`).
    fn n_identity_rows(&self) -> usize;
    fn identity_row(&self, i: usize) -> Vec<f32>;
    /// Number of data expressions (rows of `U_exp`).
    fn n_expression_rows(&self) -> usize;
    fn expression_row(&self, j: usize) -> Vec<f32>;
    /// Vertices in model space (x to the subject's left, y down, z to the back of the head).
    fn mesh(&self, u: &[f32], e: &[f32]) -> Vec<[f32; 3]>;
    /// Several meshes at once (a model may share one pass over its core between them).
    fn meshes(&self, coeffs: &[(&[f32], &[f32])]) -> Vec<Vec<[f32; 3]>> {
        coeffs.iter().map(|(u, e)| self.mesh(u, e)).collect()
    }
    fn triangles(&self) -> &[[u32; 3]];
    fn materials(&self) -> &[Material];
    /// The expression row of a named blendshape (`jaw_open`, `smile`, `lip_funnel`, ...), if
    /// the model has one; talking videos drive these.
    fn named_expression_row(&self, _name: &str) -> Option<usize> {
        None
    }
    /// Landmark -> vertex for the current projection (contour landmarks follow the silhouette).
    fn landmark_vertices(&self, project: &dyn Fn(usize) -> [f32; 2]) -> Vec<usize>;
}

/// Ranges the sampler draws from; validated by `config` before any rendering starts.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SceneRanges {
    pub width: u32,
    pub height: u32,
    pub yaw_deg: [f32; 2],
    pub pitch_deg: [f32; 2],
    pub roll_deg: [f32; 2],
    /// Horizontal field of view of the camera, degrees.
    pub fov_deg: [f32; 2],
    pub k1: [f32; 2],
    pub k2: [f32; 2],
    /// Principal point offset from the image centre, as a fraction of the width (x) and the
    /// height (y).
    pub principal_jitter: f32,
    /// Landmark box size (the larger side, frontal) as a fraction of the image height (the
    /// shorter side of a landscape frame, so a face fits whatever the aspect).
    pub face_fraction: [f32; 2],
    /// Face centre offset from the image centre, as a fraction of the width (x) and height (y).
    pub centre_jitter: f32,
    /// Number of data identities mixed into one `u`.
    pub identity_mix: usize,
    /// Standard deviation of the Gaussian added to `u`, relative to the rows' spread.
    pub identity_noise: f32,
    /// Largest total weight of non-neutral expression rows in `e`.
    pub expression_max: f32,
    /// At most this many non-neutral expression rows are mixed.
    pub expression_mix: usize,
    /// Expression weight above which a shot is tagged "extreme expression".
    pub extreme_threshold: f32,
    pub specular: bool,
    pub occluder_probability: f32,
    pub max_occluders: usize,
    pub blur_probability: f32,
    pub blur_sigma: [f32; 2],
    pub noise_sigma: [f32; 2],
    pub jpeg_probability: f32,
    pub jpeg_quality: [u8; 2],
    /// Depth tolerance (model units) for the landmark visibility test.
    pub visibility_tolerance: f32,
    /// Chance of a hair volume over the crown, sides and back, and its thickness range (mm).
    #[serde(default)]
    pub hair_probability: f32,
    #[serde(default)]
    pub hair_volume: [f32; 2],
    /// Chance of a hair fringe over the forehead.
    #[serde(default)]
    pub fringe_probability: f32,
    /// Chance of glasses frames.
    #[serde(default)]
    pub glasses_probability: f32,
    /// Real photos to place behind the faces (none by default: procedural backgrounds only).
    #[serde(skip)]
    pub backdrops: Backdrops,
}

impl Default for SceneRanges {
    fn default() -> Self {
        SceneRanges {
            width: 256,
            height: 256,
            yaw_deg: [-75.0, 75.0],
            pitch_deg: [-30.0, 30.0],
            roll_deg: [-30.0, 30.0],
            fov_deg: [25.0, 55.0],
            k1: [-0.05, 0.05],
            k2: [0.0, 0.0],
            principal_jitter: 0.02,
            face_fraction: [0.35, 0.55],
            centre_jitter: 0.06,
            identity_mix: 3,
            identity_noise: 0.1,
            expression_max: 1.0,
            expression_mix: 2,
            extreme_threshold: 0.75,
            specular: true,
            occluder_probability: 0.25,
            max_occluders: 2,
            blur_probability: 0.3,
            blur_sigma: [0.3, 1.5],
            noise_sigma: [0.0, 0.02],
            jpeg_probability: 0.5,
            jpeg_quality: [30, 95],
            visibility_tolerance: 6.0,
            hair_probability: 0.0,
            hair_volume: [8.0, 25.0],
            fringe_probability: 0.0,
            glasses_probability: 0.0,
            backdrops: Backdrops::default(),
        }
    }
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Degradation {
    pub blur_sigma: f32,
    pub noise_sigma: f32,
    pub jpeg_quality: Option<u8>,
    /// Directional blur along the motion (videos only).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub motion_blur: Option<MotionBlur>,
}

/// A linear motion blur of `length_px` pixels at `angle_deg` (0 = +x, 90 = +y, image axes).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct MotionBlur {
    pub length_px: f32,
    pub angle_deg: f32,
}

/// Accessories outside the morphable model, drawn into the image and the depth map only.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Accessories {
    pub glasses: bool,
    pub fringe: bool,
    /// Thickness (mm) of hair over the crown, sides and back; 0 = none.
    #[serde(default, skip_serializing_if = "is_zero")]
    pub hair_volume: f32,
}

fn is_zero(v: &f32) -> bool {
    *v == 0.0
}

/// Every parameter of one shot. With the face source, `render` reproduces the shot exactly.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SceneParams {
    pub seed: u64,
    pub width: u32,
    pub height: u32,
    /// Model -> camera rotation (row-major) and translation: `X = R V + t` (Eq. 3.16).
    pub rotation: [[f32; 3]; 3],
    pub translation: [f32; 3],
    /// Head pose in degrees (yaw left-positive, pitch up-positive, roll clockwise-positive,
    /// `R = R_roll R_pitch R_yaw`, as `facecap::face3d::Pose::from_euler`).
    pub yaw: f32,
    pub pitch: f32,
    pub roll: f32,
    pub camera: Camera,
    /// Identity coefficients `u` in the bilinear core's space.
    pub identity: Vec<f32>,
    /// Expression coefficients `e` in the bilinear core's space.
    pub expression: Vec<f32>,
    /// The non-neutral expression rows mixed into `e` and their weights.
    pub expression_rows: Vec<(usize, f32)>,
    pub extreme_expression: bool,
    pub light: Light,
    pub appearance: Appearance,
    pub background_seed: u64,
    /// A real photo behind the face, placed on its landmarks (drawn over the procedural
    /// background of `background_seed`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub background_photo: Option<PhotoPlacement>,
    pub occluders: Vec<Occluder>,
    pub degradation: Degradation,
    pub accessories: Accessories,
}

/// The result of rendering a shot.
#[derive(Clone, Debug)]
pub struct Render {
    pub image: image::RgbImage,
    /// The 68 ground-truth landmarks, 0-based pixels.
    pub landmarks: Shape,
    /// Per landmark: inside the image, not behind the mesh, not under an occluder.
    pub visible: Vec<bool>,
    /// The vertex each landmark sits on.
    pub landmark_vertices: Vec<usize>,
    /// Camera-space z per pixel, row-major; `+inf` on the background. Includes accessories and
    /// occluders.
    pub depth: Vec<f32>,
    /// Material seen at each pixel before occluders (`None` on the background).
    pub materials: Vec<Option<Material>>,
    /// Pixels covered by an occluder.
    pub occluded: Vec<bool>,
    /// The model's vertices in camera space (no accessories).
    pub mesh_camera: Vec<[f32; 3]>,
    pub params: SceneParams,
}

impl Render {
    pub fn width(&self) -> usize {
        self.params.width as usize
    }

    pub fn height(&self) -> usize {
        self.params.height as usize
    }

    /// Whether the shot has occluders in front of the face (the subset rule's "occluded").
    pub fn is_occluded(&self) -> bool {
        !self.params.occluders.is_empty()
    }
}

fn uniform<R: Rng>(rng: &mut R, r: [f32; 2]) -> f32 {
    if r[1] > r[0] {
        rng.gen_range(r[0]..r[1])
    } else {
        r[0]
    }
}

/// The rotation of `facecap::face3d::Pose::from_euler` (`R = R_roll R_pitch R_yaw`), so the
/// recorded angles mean what the fitter's angles mean.
pub fn rotation_from_euler(yaw_deg: f32, pitch_deg: f32, roll_deg: f32) -> Rotation3<f32> {
    Pose::from_euler(yaw_deg, pitch_deg, roll_deg, Vector3::zeros()).rotation
}

fn rows(r: &Rotation3<f32>) -> [[f32; 3]; 3] {
    let m = r.matrix();
    [0, 1, 2].map(|i| [m[(i, 0)], m[(i, 1)], m[(i, 2)]])
}

/// Applies `X = R V + t`.
pub fn to_camera(rotation: &[[f32; 3]; 3], t: &[f32; 3], v: [f32; 3]) -> [f32; 3] {
    [0, 1, 2].map(|i| render::dot(rotation[i], v) + t[i])
}

/// Samples `u`: a random convex mix of a few data identities plus a little Gaussian spread.
fn sample_identity<R: Rng>(rng: &mut R, face: &dyn FaceSource, ranges: &SceneRanges) -> Vec<f32> {
    let n_rows = face.n_identity_rows();
    let k = ranges.identity_mix.clamp(1, n_rows.max(1));
    let mut u = vec![0.0f32; face.n_id()];
    let weights: Vec<f32> = (0..k).map(|_| -rng.gen_range(1e-6f32..1.0).ln()).collect();
    let total: f32 = weights.iter().sum();
    let mut spread = vec![0.0f32; face.n_id()];
    for w in &weights {
        let row = face.identity_row(rng.gen_range(0..n_rows));
        for (i, r) in row.iter().enumerate() {
            u[i] += w / total * r;
            spread[i] = spread[i].max(r.abs());
        }
    }
    let normal = rand_distr::StandardNormal;
    for (ui, s) in u.iter_mut().zip(&spread) {
        let g: f32 = rng.sample(normal);
        *ui += ranges.identity_noise * s * g;
    }
    u
}

/// Samples `e`: the neutral row blended with up to `expression_mix` other rows.
fn sample_expression<R: Rng>(
    rng: &mut R,
    face: &dyn FaceSource,
    ranges: &SceneRanges,
) -> (Vec<f32>, Vec<(usize, f32)>, bool) {
    let neutral = face.expression_row(0);
    let n_rows = face.n_expression_rows();
    let mut mix = Vec::new();
    if n_rows > 1 && ranges.expression_mix > 0 {
        let n = rng.gen_range(1..=ranges.expression_mix);
        // Squaring skews towards mild expressions, as in real photo collections.
        let total = ranges.expression_max * rng.gen_range(0.0f32..1.0).sqrt();
        let mut left = total;
        for k in 0..n {
            let w = if k + 1 == n {
                left
            } else {
                rng.gen_range(0.0..=left)
            };
            left -= w;
            mix.push((rng.gen_range(1..n_rows), w));
        }
    }
    let mut e = neutral.clone();
    for &(j, w) in &mix {
        let row = face.expression_row(j);
        for i in 0..e.len() {
            e[i] += w * (row[i] - neutral[i]);
        }
    }
    let strongest = mix.iter().map(|m| m.1).fold(0.0f32, f32::max);
    (e, mix, strongest > ranges.extreme_threshold)
}

const ACCESSORY_STREAM: u64 = 0xBB67_AE85_84CA_A73B;

/// Samples every parameter of shot `seed`.
pub fn sample(seed: u64, face: &dyn FaceSource, ranges: &SceneRanges) -> SceneParams {
    sample_with_mesh(seed, face, ranges).0
}

/// Samples shot `seed` and renders it, building the mesh once.
pub fn shoot(seed: u64, face: &dyn FaceSource, ranges: &SceneRanges) -> facecap::Result<Render> {
    let (params, verts) = sample_with_mesh(seed, face, ranges);
    let extra = accessory_mesh_for(face, &params, &verts);
    render_mesh(face, &params, verts, extra.as_ref(), ranges)
}

/// `sample`, also returning the model-space mesh of the sampled `(u, e)`.
pub fn sample_with_mesh(
    seed: u64,
    face: &dyn FaceSource,
    ranges: &SceneRanges,
) -> (SceneParams, Vec<[f32; 3]>) {
    let (rng, coeffs) = sample_coefficients(seed, face, ranges);
    let verts = face.mesh(&coeffs.0, &coeffs.1);
    let params = sample_rest(rng, seed, face, ranges, coeffs, &verts);
    (params, verts)
}

type Coefficients = (Vec<f32>, Vec<f32>, Vec<(usize, f32)>, bool);

/// The first draws of shot `seed`: `(u, e)`, and the generator to continue with.
fn sample_coefficients(seed: u64, face: &dyn FaceSource, ranges: &SceneRanges) -> (ChaCha8Rng, Coefficients) {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let identity = sample_identity(&mut rng, face, ranges);
    let (expression, rows, extreme) = sample_expression(&mut rng, face, ranges);
    (rng, (identity, expression, rows, extreme))
}

/// Samples and renders several shots, building their meshes in one batch (as `shoot`, with
/// bit-identical results).
pub fn shoot_batch(
    seeds: &[u64],
    face: &dyn FaceSource,
    ranges: &SceneRanges,
) -> Vec<facecap::Result<Render>> {
    let drawn: Vec<_> = seeds
        .iter()
        .map(|&s| sample_coefficients(s, face, ranges))
        .collect();
    let coeffs: Vec<(&[f32], &[f32])> = drawn
        .iter()
        .map(|(_, c)| (c.0.as_slice(), c.1.as_slice()))
        .collect();
    let meshes = face.meshes(&coeffs);
    drawn
        .into_iter()
        .zip(meshes)
        .zip(seeds)
        .map(|(((rng, c), verts), &seed)| {
            let params = sample_rest(rng, seed, face, ranges, c, &verts);
            let extra = accessory_mesh_for(face, &params, &verts);
            render_mesh(face, &params, verts, extra.as_ref(), ranges)
        })
        .collect()
}

/// Everything after `(u, e)`: pose, camera, placement, light, look, occluders, degradations.
fn sample_rest(
    mut rng: ChaCha8Rng,
    seed: u64,
    face: &dyn FaceSource,
    ranges: &SceneRanges,
    coeffs: Coefficients,
    verts: &[[f32; 3]],
) -> SceneParams {
    let (w, h) = (ranges.width, ranges.height);
    let (identity, expression, expression_rows, extreme_expression) = coeffs;
    let yaw = uniform(&mut rng, ranges.yaw_deg);
    let pitch = uniform(&mut rng, ranges.pitch_deg);
    let roll = uniform(&mut rng, ranges.roll_deg);
    let fov = uniform(&mut rng, ranges.fov_deg);
    let focal = 0.5 * w as f32 / (0.5 * fov.to_radians()).tan();
    let mut camera = Camera::pinhole(focal, w, h);
    camera.cx += ranges.principal_jitter * w as f32 * rng.gen_range(-1.0f32..1.0);
    camera.cy += ranges.principal_jitter * h as f32 * rng.gen_range(-1.0f32..1.0);
    camera.k1 = uniform(&mut rng, ranges.k1);
    camera.k2 = uniform(&mut rng, ranges.k2);
    let rotation = rows(&rotation_from_euler(yaw, pitch, roll));
    // Place the face: the landmarks' extent sets the distance (as a detector box would), their
    // centroid lands near the image centre. A frontal projection names the contour vertices.
    let lm = face.landmark_vertices(&|i| [verts[i][0], verts[i][1]]);
    let lm3: Vec<[f32; 3]> = lm.iter().map(|&i| verts[i]).collect();
    let (lo, hi) = bounds(&lm3);
    let n_lm = lm3.len().max(1) as f32;
    let centre = [0, 1, 2].map(|k| lm3.iter().map(|p| p[k]).sum::<f32>() / n_lm);
    let face_width = (hi[0] - lo[0]).max(hi[1] - lo[1]).max(1e-3);
    let fraction = uniform(&mut rng, ranges.face_fraction);
    let z = focal * face_width / (fraction * h as f32);
    let target = [
        0.5 * (w as f32 - 1.0) + ranges.centre_jitter * w as f32 * rng.gen_range(-1.0f32..1.0),
        0.5 * (h as f32 - 1.0) + ranges.centre_jitter * h as f32 * rng.gen_range(-1.0f32..1.0),
    ];
    let rc = to_camera(&rotation, &[0.0; 3], centre);
    let translation = [
        (target[0] - camera.cx) / focal * z - rc[0],
        (target[1] - camera.cy) / focal * z - rc[1],
        z - rc[2],
    ];
    let light = Light::sample(&mut rng, ranges.specular);
    let appearance = Appearance::sample(&mut rng);
    let background_seed = rng.gen();
    let degradation = Degradation {
        blur_sigma: if rng.gen_bool(ranges.blur_probability.clamp(0.0, 1.0) as f64) {
            uniform(&mut rng, ranges.blur_sigma)
        } else {
            0.0
        },
        noise_sigma: uniform(&mut rng, ranges.noise_sigma),
        jpeg_quality: rng
            .gen_bool(ranges.jpeg_probability.clamp(0.0, 1.0) as f64)
            .then(|| {
                rng.gen_range(ranges.jpeg_quality[0]..=ranges.jpeg_quality[1].max(ranges.jpeg_quality[0]))
            }),
        motion_blur: None,
    };
    let mut params = SceneParams {
        seed,
        width: w,
        height: h,
        rotation,
        translation,
        yaw,
        pitch,
        roll,
        camera,
        identity,
        expression,
        expression_rows,
        extreme_expression,
        light,
        appearance,
        background_seed,
        background_photo: None,
        occluders: Vec::new(),
        degradation,
        accessories: Accessories::default(),
    };
    if ranges.max_occluders > 0 && rng.gen_bool(ranges.occluder_probability.clamp(0.0, 1.0) as f64) {
        let n = rng.gen_range(1..=ranges.max_occluders);
        params.occluders = sample_occluders(&mut rng, face, verts, &params, n, face_width);
    }
    // Accessories draw from a stream of their own, so shots without them stay as they were.
    let mut look = ChaCha8Rng::seed_from_u64(seed ^ ACCESSORY_STREAM);
    let chance = |rng: &mut ChaCha8Rng, p: f32| rng.gen_bool(p.clamp(0.0, 1.0) as f64);
    if chance(&mut look, ranges.hair_probability) {
        params.accessories.hair_volume = uniform(&mut look, ranges.hair_volume).max(0.5);
    }
    params.accessories.fringe = chance(&mut look, ranges.fringe_probability);
    params.accessories.glasses = chance(&mut look, ranges.glasses_probability);
    if let Some(backdrops) = ranges.backdrops.get() {
        // As `render_mesh` projects them, but only the vertices the landmark rule asks for.
        let project = |i: usize| {
            params
                .camera
                .project_checked(to_camera(&params.rotation, &params.translation, verts[i]))
                .unwrap_or([f32::NAN; 2])
        };
        let points: Vec<[f32; 2]> = face
            .landmark_vertices(&project)
            .iter()
            .map(|&v| project(v))
            .collect();
        params.background_photo = backdrops.place(params.background_seed, &Shape::from_points(&points));
    }
    params
}

fn bounds(v: &[[f32; 3]]) -> ([f32; 3], [f32; 3]) {
    let mut lo = [f32::INFINITY; 3];
    let mut hi = [f32::NEG_INFINITY; 3];
    for p in v {
        for k in 0..3 {
            lo[k] = lo[k].min(p[k]);
            hi[k] = hi[k].max(p[k]);
        }
    }
    (lo, hi)
}

/// Occluders placed over a random inner landmark (an eye, the nose, the mouth) so they hide
/// some of the face, and in front of its nearest point.
fn sample_occluders<R: Rng>(
    rng: &mut R,
    face: &dyn FaceSource,
    verts: &[[f32; 3]],
    params: &SceneParams,
    n: usize,
    face_width: f32,
) -> Vec<Occluder> {
    let cam: Vec<[f32; 3]> = verts
        .iter()
        .map(|&v| to_camera(&params.rotation, &params.translation, v))
        .collect();
    let project = |i: usize| params.camera.project_checked(cam[i]).unwrap_or([f32::NAN; 2]);
    let lm = face.landmark_vertices(&project);
    let z_min = cam.iter().map(|p| p[2]).fold(f32::INFINITY, f32::min);
    let face_px = params.camera.fx * face_width / (z_min + 0.5 * face_width);
    (0..n)
        .map(|_| {
            let anchor = project(lm[rng.gen_range(17..lm.len().max(18)).min(lm.len() - 1)]);
            let jitter = 0.15 * face_px;
            let c = [
                anchor[0] + rng.gen_range(-jitter..jitter),
                anchor[1] + rng.gen_range(-jitter..jitter),
            ];
            let hand = rng.gen_bool(0.6);
            let shape = if hand {
                OccluderShape::Hand {
                    centre: c,
                    scale: face_px * rng.gen_range(0.3..0.5),
                    angle: rng.gen_range(-2.5f32..2.5),
                }
            } else {
                let a = rng.gen_range(0.0f32..std::f32::consts::PI);
                let len = face_px * rng.gen_range(0.5..1.4);
                let d = [a.cos() * len, a.sin() * len];
                OccluderShape::Bar {
                    a: [c[0] - d[0], c[1] - d[1]],
                    b: [c[0] + d[0], c[1] + d[1]],
                    half_width: face_px * rng.gen_range(0.03..0.09),
                }
            };
            let colour = if hand {
                let a = Appearance::sample(rng);
                a.skin.map(|v| v * 0.95)
            } else {
                [
                    rng.gen_range(0.02..0.8),
                    rng.gen_range(0.02..0.8),
                    rng.gen_range(0.02..0.8),
                ]
            };
            Occluder {
                shape,
                colour,
                depth: (z_min - rng.gen_range(0.1f32..0.6) * face_width).max(1.0),
            }
        })
        .collect()
}

/// The accessories of a shot (glasses, fringe, hair volume), in camera space; `None` without any.
pub fn accessory_mesh(face: &dyn FaceSource, p: &SceneParams) -> Option<RenderMesh> {
    accessory_mesh_for(face, p, &face.mesh(&p.identity, &p.expression))
}

/// `accessory_mesh` with the frame's model-space mesh already built.
pub fn accessory_mesh_for(face: &dyn FaceSource, p: &SceneParams, verts: &[[f32; 3]]) -> Option<RenderMesh> {
    let a = &p.accessories;
    if !a.glasses && !a.fringe && a.hair_volume <= 0.0 {
        return None;
    }
    // Inner landmarks sit on fixed vertices; a frontal projection is enough to name them.
    let lm = face.landmark_vertices(&|i| [verts[i][0], verts[i][1]]);
    let mut m = RenderMesh::default();
    if a.glasses {
        m.append(&accessories::glasses(verts, &lm));
    }
    if a.fringe {
        m.append(&accessories::fringe(verts, &lm, p.appearance.noise_seed));
    }
    if a.hair_volume > 0.0 {
        m.append(&accessories::hair_volume(
            verts,
            face.triangles(),
            &lm,
            a.hair_volume,
            p.appearance.noise_seed,
        ));
    }
    for q in &mut m.positions {
        *q = to_camera(&p.rotation, &p.translation, *q);
    }
    Some(m)
}

/// Draws the shot. `extra` is geometry outside the model (accessories, a hand) in camera space;
/// it is drawn and enters the depth map and visibility test but not the landmarks. `None` draws
/// the shot's own accessories (`params.accessories`), so a sidecar's parameters replay the image.
pub fn render(
    face: &dyn FaceSource,
    params: &SceneParams,
    extra: Option<&RenderMesh>,
    ranges: &SceneRanges,
) -> facecap::Result<Render> {
    let verts = face.mesh(&params.identity, &params.expression);
    let own = match extra {
        Some(_) => None,
        None => accessory_mesh_for(face, params, &verts),
    };
    render_mesh(face, params, verts, extra.or(own.as_ref()), ranges)
}

/// `render` with the model-space mesh of `params`' `(u, e)` already built.
pub fn render_mesh(
    face: &dyn FaceSource,
    params: &SceneParams,
    verts: Vec<[f32; 3]>,
    extra: Option<&RenderMesh>,
    ranges: &SceneRanges,
) -> facecap::Result<Render> {
    let (w, h) = (params.width as usize, params.height as usize);
    let mesh_camera: Vec<[f32; 3]> = verts
        .iter()
        .map(|&v| to_camera(&params.rotation, &params.translation, v))
        .collect();
    let mut mesh = RenderMesh {
        positions: mesh_camera.clone(),
        triangles: face.triangles().to_vec(),
        materials: face.materials().to_vec(),
        texcoords: verts,
    };
    if let Some(extra) = extra {
        mesh.append(extra);
    }
    // Both sides are drawn: the inside of the head, seen through the eye and mouth slits, must
    // hide the background (it is shaded as a dark cavity).
    let raster = RasterParams {
        cull: Cull::None,
        ..RasterParams::default()
    };
    let gb = raster::rasterize(&mesh, &params.camera, w, h, &raster);
    let mut canvas = Canvas::new(w, h, [0.0; 3]);
    background::paint(params.background_seed, &mut canvas);
    if let Some(placement) = &params.background_photo {
        let backdrops = ranges.backdrops.get().ok_or_else(|| {
            facecap::Error::invalid(
                "background_photo",
                &placement.photo,
                "the shot asks for a background photo but no [background] photos are loaded",
            )
        })?;
        backdrops.paint(placement, &mut canvas)?;
    }
    let normals = mesh.vertex_normals();
    shade::shade(
        &gb,
        &shade::ShadeInputs {
            mesh: &mesh,
            normals: &normals,
            appearance: &params.appearance,
            light: &params.light,
        },
        &mut canvas,
    );
    let materials = shade::material_map(&gb, &mesh);
    let surface_depth = gb.depth;
    let mut depth = surface_depth.clone();
    let occluded = occluder::paint(&params.occluders, &mut canvas, &mut depth);

    let project = |i: usize| {
        params
            .camera
            .project_checked(mesh_camera[i])
            .unwrap_or([f32::NAN; 2])
    };
    let landmark_vertices = face.landmark_vertices(&project);
    let points: Vec<[f32; 2]> = landmark_vertices.iter().map(|&v| project(v)).collect();
    let visible = landmark_vertices
        .iter()
        .zip(&points)
        .map(|(&v, &p)| {
            visible_at(
                p,
                mesh_camera[v][2],
                &surface_depth,
                &occluded,
                w,
                h,
                ranges.visibility_tolerance,
            )
        })
        .collect();

    let mut rng = ChaCha8Rng::seed_from_u64(params.seed ^ 0xD1B5_4A32_D192_ED03);
    degrade::gaussian_blur(&mut canvas, params.degradation.blur_sigma);
    if let Some(m) = params.degradation.motion_blur {
        degrade::motion_blur(&mut canvas, m.length_px, m.angle_deg.to_radians());
    }
    degrade::sensor_noise(&mut canvas, params.degradation.noise_sigma, &mut rng);
    let mut image = canvas.to_rgb8();
    if let Some(q) = params.degradation.jpeg_quality {
        image = degrade::jpeg_round_trip(&image, q)?;
    }
    Ok(Render {
        image,
        landmarks: Shape::from_points(&points),
        visible,
        landmark_vertices,
        depth,
        materials,
        occluded,
        mesh_camera,
        params: params.clone(),
    })
}

/// A landmark at pixel `p` and depth `z` is visible when it is inside the image, no occluder
/// covers its pixel, and some pixel of its 3x3 neighbourhood shows a surface at its depth
/// (within `tolerance`). The neighbourhood lets silhouette points count as seen although the
/// pixel centre nearest to them may lie on the surface in front of the rim.
pub fn visible_at(
    p: [f32; 2],
    z: f32,
    depth: &[f32],
    occluded: &[bool],
    w: usize,
    h: usize,
    tolerance: f32,
) -> bool {
    if !(p[0].is_finite() && p[1].is_finite()) {
        return false;
    }
    let (x, y) = (p[0].round(), p[1].round());
    if x < 0.0 || y < 0.0 || x > (w - 1) as f32 || y > (h - 1) as f32 {
        return false;
    }
    let (x, y) = (x as usize, y as usize);
    if occluded[y * w + x] {
        return false;
    }
    let mut closest = f32::INFINITY;
    for yy in y.saturating_sub(1)..=(y + 1).min(h - 1) {
        for xx in x.saturating_sub(1)..=(x + 1).min(w - 1) {
            closest = closest.min((depth[yy * w + xx] - z).abs());
        }
    }
    closest <= tolerance
}

/// The subset tags of 300-W: `common` = |yaw| <= 30 and no occluder; `challenging` =
/// |yaw| > 45, occluded, or an extreme expression. A shot may be neither (it is in "full").
pub fn subset_tags(yaw_deg: f32, occluded: bool, extreme_expression: bool) -> Vec<&'static str> {
    let mut tags = Vec::new();
    if yaw_deg.abs() <= 30.0 && !occluded {
        tags.push("common");
    }
    if yaw_deg.abs() > 45.0 || occluded || extreme_expression {
        tags.push("challenging");
    }
    tags
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn subset_rule() {
        assert_eq!(subset_tags(10.0, false, false), vec!["common"]);
        assert_eq!(subset_tags(-30.0, false, false), vec!["common"]);
        assert_eq!(subset_tags(10.0, false, true), vec!["common", "challenging"]);
        assert_eq!(subset_tags(10.0, true, false), vec!["challenging"]);
        assert_eq!(subset_tags(40.0, false, false), Vec::<&str>::new());
        assert_eq!(subset_tags(-46.0, false, false), vec!["challenging"]);
    }

    #[test]
    fn euler_rotation_is_orthonormal_and_yaw_moves_the_nose_to_image_right() {
        let r = rows(&rotation_from_euler(30.0, -12.0, 7.0));
        for i in 0..3 {
            for j in 0..3 {
                let d = render::dot(r[i], r[j]);
                assert!((d - if i == j { 1.0 } else { 0.0 }).abs() < 1e-5);
            }
        }
        // The nose tip points to -z in model space; a positive yaw moves it to +x.
        let nose = to_camera(
            &rows(&rotation_from_euler(30.0, 0.0, 0.0)),
            &[0.0; 3],
            [0.0, 0.0, -1.0],
        );
        assert!(nose[0] > 0.4);
    }
}
