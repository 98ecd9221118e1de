//! Direct photometric refinement of a measurement frame's relative pose before it enters the
//! cost volume.
//!
//! Eq. 5.10 trusts the tracker's relative pose (Sec. 5.3). With tracked rather than true poses
//! the head turn between two frames of a cluster is off by 2.5-3.9 degrees on the benchmark
//! videos (against 2-15 degrees of parallax), and a misregistered frame adds its cost at the
//! wrong depth. The reference frame's face model depth gives every face pixel a 3D point, so
//! the rigid motion that best maps the reference's face pixels onto the measurement frame can be
//! found by Gauss-Newton on the photometric residual, coarse to fine, as direct visual odometry
//! does (the residual of Eq. 5.9 with the model's depth fixed and only the relative pose and an
//! affine brightness change free). Huber weights (Eq. 5.3) keep the mouth's motion within the
//! cluster and the shading change out of the fit.

use super::cost_volume::RelativePose;
use super::Plane;
use crate::face3d::Camera;
use nalgebra::{Matrix3, Rotation3, SMatrix, SVector, Vector3};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

/// Options of the refinement (`[align]` in the depth config).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct AlignParams {
    /// Refine the tracked relative poses; `false` uses them as tracked (the thesis's setting).
    pub enabled: bool,
    /// Pyramid levels (halving the resolution each), coarsest first.
    pub pyramid_levels: usize,
    /// Gauss-Newton iterations per level at most.
    pub iterations: usize,
    /// A level stops when an iteration lowers the mean cost by less than this fraction.
    pub min_decrease: f32,
    /// Huber threshold on the intensity residual (intensities in [0, 1]).
    pub huber: f32,
    /// Every `stride`-th face pixel in x and y at the finest level (1 at coarser levels).
    pub stride: usize,
}

impl Default for AlignParams {
    fn default() -> Self {
        AlignParams {
            enabled: true,
            pyramid_levels: 3,
            iterations: 20,
            min_decrease: 1e-3,
            huber: 0.04,
            stride: 2,
        }
    }
}

/// What the refinement did to one measurement frame.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Alignment {
    /// The angle of the correction (refined times tracked inverse), degrees.
    pub rotation_change_deg: f64,
    /// The change of the relative translation, mm.
    pub translation_change_mm: f64,
    /// The correction itself: refined = `exp(correction_axis_angle)` times tracked rotation,
    /// and refined translation = tracked + `correction_translation_mm` (camera axes, mm).
    pub correction_axis_angle: [f64; 3],
    pub correction_translation_mm: [f64; 3],
    /// Mean Huber cost over the finest level's points, before and after.
    pub cost_before: f64,
    pub cost_after: f64,
    /// Face points that landed inside the measurement frame at the end.
    pub points: usize,
    /// False when the refined pose did not lower the cost and the tracked one was kept.
    pub accepted: bool,
}

/// The refinement over a cluster's measurement frames, for sidecars and reports.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct AlignmentSummary {
    pub frames: usize,
    /// Frames whose refined pose lowered the cost (the others kept the tracked pose).
    pub accepted: usize,
    pub median_rotation_change_deg: f64,
    pub max_rotation_change_deg: f64,
    pub median_translation_change_mm: f64,
    /// Median over the frames of the cost after over the cost before.
    pub median_cost_ratio: f64,
}

impl AlignmentSummary {
    /// `None` when nothing was refined (the refinement is off, or no measurement frame).
    pub fn of(alignments: &[Alignment]) -> Option<AlignmentSummary> {
        if alignments.is_empty() {
            return None;
        }
        let median = |f: fn(&Alignment) -> f64| crate::stats::median(alignments.iter().map(f)).unwrap_or(0.0);
        Some(AlignmentSummary {
            frames: alignments.len(),
            accepted: alignments.iter().filter(|a| a.accepted).count(),
            median_rotation_change_deg: median(|a| a.rotation_change_deg),
            max_rotation_change_deg: alignments
                .iter()
                .map(|a| a.rotation_change_deg)
                .fold(0.0, f64::max),
            median_translation_change_mm: median(|a| a.translation_change_mm),
            median_cost_ratio: median(|a| a.cost_after / a.cost_before.max(f64::MIN_POSITIVE)),
        })
    }
}

/// One pyramid level: image, its Sobel gradients (per pixel), and the camera at that scale.
struct Level {
    image: Plane,
    gx: Plane,
    gy: Plane,
    camera: Camera,
}

fn half(p: &Plane) -> Plane {
    let (w, h) = (p.width / 2, p.height / 2);
    Plane::from_fn(w, h, |x, y| {
        let i = 2 * y * p.width + 2 * x;
        0.25 * (p.data[i] + p.data[i + 1] + p.data[i + p.width] + p.data[i + p.width + 1])
    })
}

/// A coarse pixel's depth: the mean of its four fine pixels when all lie on the face, else
/// none (0), so silhouette pixels do not mix face and background depths.
fn half_depth(p: &Plane) -> Plane {
    let (w, h) = (p.width / 2, p.height / 2);
    Plane::from_fn(w, h, |x, y| {
        let i = 2 * y * p.width + 2 * x;
        let z = [
            p.data[i],
            p.data[i + 1],
            p.data[i + p.width],
            p.data[i + p.width + 1],
        ];
        if z.iter().all(|&v| v > 0.0) {
            0.25 * z.iter().sum::<f32>()
        } else {
            0.0
        }
    })
}

/// The camera of an image halved `k` times: a coarse pixel centre is the mean of its fine ones.
fn scaled_camera(c: &Camera, k: usize) -> Camera {
    let s = (1u32 << k) as f32;
    Camera {
        fx: c.fx / s,
        fy: c.fy / s,
        cx: (c.cx + 0.5) / s - 0.5,
        cy: (c.cy + 0.5) / s - 0.5,
        ..*c
    }
}

/// Sobel responses divided by 8 ([`crate::gradient::sobel`]): intensity change per pixel.
fn gradients(p: &Plane) -> (Plane, Plane) {
    let (gx, gy) = crate::gradient::sobel(p.width, p.height, p.data.clone());
    let plane = |data| Plane {
        width: p.width,
        height: p.height,
        data,
    };
    (plane(gx), plane(gy))
}

fn pyramid(image: &Plane, camera: &Camera, levels: usize) -> Vec<Level> {
    let mut out = Vec::with_capacity(levels);
    let mut img = image.clone();
    for k in 0..levels {
        if k > 0 {
            img = half(&img);
        }
        let (gx, gy) = gradients(&img);
        out.push(Level {
            image: img.clone(),
            gx,
            gy,
            camera: scaled_camera(camera, k),
        });
    }
    out
}

/// A reference face pixel: its camera-space point and intensity.
#[derive(Clone, Copy)]
struct Point {
    x: Vector3<f64>,
    intensity: f64,
}

fn points(image: &Plane, depth: &Plane, camera: &Camera, stride: usize) -> Vec<Point> {
    let mut out = Vec::new();
    for y in (0..image.height).step_by(stride) {
        for x in (0..image.width).step_by(stride) {
            let z = depth.at(x, y);
            if z > 0.0 {
                let ray = super::cost_volume::ray(camera, x, y);
                out.push(Point {
                    x: Vector3::new(ray[0] as f64, ray[1] as f64, 1.0) * z as f64,
                    intensity: image.at(x, y) as f64,
                });
            }
        }
    }
    out
}

/// The state being fitted: the relative pose and the brightness change `I_t = (1 + a) I_r + b`.
#[derive(Clone, Copy)]
struct State {
    r: Matrix3<f64>,
    t: Vector3<f64>,
    a: f64,
    b: f64,
}

fn huber_weight(r: f64, k: f64) -> f64 {
    if r.abs() <= k {
        1.0
    } else {
        k / r.abs()
    }
}

fn huber_cost(r: f64, k: f64) -> f64 {
    if r.abs() <= k {
        0.5 * r * r
    } else {
        k * (r.abs() - 0.5 * k)
    }
}

/// Sums over a run of points: Huber cost, points inside the target, and the Gauss-Newton
/// system of the 8 unknowns (rotation, translation, gain, bias).
#[derive(Clone, Copy)]
struct Sums {
    cost: f64,
    n: usize,
    h: SMatrix<f64, 8, 8>,
    g: SVector<f64, 8>,
}

fn accumulate(pts: &[Point], level: &Level, s: &State, k: f64, normal: bool) -> Sums {
    let mut out = Sums {
        cost: 0.0,
        n: 0,
        h: SMatrix::zeros(),
        g: SVector::zeros(),
    };
    for p in pts {
        let xt = s.r * p.x + s.t;
        if xt.z <= 1e-6 {
            continue;
        }
        let (uv, dpi) = level
            .camera
            .project_with_jacobian([xt.x as f32, xt.y as f32, xt.z as f32]);
        let Some(it) = level.image.bilinear(uv[0], uv[1]) else {
            continue;
        };
        let r = it as f64 - ((1.0 + s.a) * p.intensity + s.b);
        out.cost += huber_cost(r, k);
        out.n += 1;
        if !normal {
            continue;
        }
        let (Some(gx), Some(gy)) = (level.gx.bilinear(uv[0], uv[1]), level.gy.bilinear(uv[0], uv[1])) else {
            continue;
        };
        // dI/dX_t (1x3); the left perturbation X_t + w x X_t + v gives dI/dw = X_t x dI/dX_t.
        let di = Vector3::from_fn(|c, _| gx as f64 * dpi[0][c] as f64 + gy as f64 * dpi[1][c] as f64);
        let dw = xt.cross(&di);
        let j =
            SVector::<f64, 8>::from_column_slice(&[dw.x, dw.y, dw.z, di.x, di.y, di.z, -p.intensity, -1.0]);
        let w = huber_weight(r, k);
        out.h += w * j * j.transpose();
        out.g += w * r * j;
    }
    out
}

/// [`accumulate`] over all points on the rayon pool; the chunks are summed in order, so the
/// result does not depend on the number of threads.
fn evaluate(pts: &[Point], level: &Level, s: &State, k: f64, normal: bool) -> Sums {
    let parts: Vec<Sums> = pts
        .par_chunks(2048)
        .map(|c| accumulate(c, level, s, k, normal))
        .collect();
    let mut total = Sums {
        cost: 0.0,
        n: 0,
        h: SMatrix::zeros(),
        g: SVector::zeros(),
    };
    for p in parts {
        total.cost += p.cost;
        total.n += p.n;
        total.h += p.h;
        total.g += p.g;
    }
    total
}

impl Sums {
    /// Mean Huber cost of the points inside the target (infinite when none is).
    fn mean_cost(&self) -> f64 {
        if self.n > 0 {
            self.cost / self.n as f64
        } else {
            f64::INFINITY
        }
    }
}

fn to_state(p: &RelativePose) -> State {
    State {
        r: Matrix3::from_fn(|i, j| p.rotation[i][j] as f64),
        t: Vector3::new(
            p.translation[0] as f64,
            p.translation[1] as f64,
            p.translation[2] as f64,
        ),
        a: 0.0,
        b: 0.0,
    }
}

fn to_pose(s: &State) -> RelativePose {
    RelativePose {
        rotation: std::array::from_fn(|i| std::array::from_fn(|j| s.r[(i, j)] as f32)),
        translation: [s.t.x as f32, s.t.y as f32, s.t.z as f32],
    }
}

/// The reference frame's face, prepared once per cluster: pyramid and 3D points per level.
pub struct AlignReference {
    levels: Vec<Vec<Point>>,
    params: AlignParams,
}

impl AlignReference {
    /// `depth` is the face model's depth over the whole reference frame (mm, 0 off the face).
    pub fn new(reference: &Plane, depth: &Plane, camera: &Camera, params: &AlignParams) -> AlignReference {
        let n = params.pyramid_levels.max(1);
        let mut levels = Vec::with_capacity(n);
        let (mut img, mut z) = (reference.clone(), depth.clone());
        for k in 0..n {
            if k > 0 {
                img = half(&img);
                z = half_depth(&z);
            }
            let stride = if k == 0 { params.stride.max(1) } else { 1 };
            levels.push(points(&img, &z, &scaled_camera(camera, k), stride));
        }
        AlignReference {
            levels,
            params: params.clone(),
        }
    }

    /// Refines the relative pose of one measurement frame. Keeps the tracked pose when the
    /// refinement does not lower the finest level's cost.
    pub fn refine(
        &self,
        target: &Plane,
        camera: &Camera,
        tracked: &RelativePose,
    ) -> (RelativePose, Alignment) {
        let n = self.levels.len();
        let pyr = pyramid(target, camera, n);
        let k = self.params.huber as f64;
        let initial = to_state(tracked);
        let cost_before = evaluate(&self.levels[0], &pyr[0], &initial, k, false).mean_cost();
        let mut s = initial;
        // The current state's cost and inside-point count at the level being fitted; after the
        // finest level, the refined pose's (no second evaluation).
        let (mut cost, mut points) = (cost_before, 0);
        for lvl in (0..n).rev() {
            let (pts, level) = (&self.levels[lvl], &pyr[lvl]);
            let start = evaluate(pts, level, &s, k, false);
            (cost, points) = (start.mean_cost(), start.n);
            for _ in 0..self.params.iterations {
                let Sums { n, mut h, g, .. } = evaluate(pts, level, &s, k, true);
                if n < 16 {
                    break;
                }
                // A little Levenberg damping keeps the brightness and the depth-direction
                // translation (weakly observed on a small face) from running off.
                for i in 0..8 {
                    h[(i, i)] *= 1.0 + 1e-4;
                    h[(i, i)] += 1e-9;
                }
                let Some(chol) = h.cholesky() else {
                    break;
                };
                let delta = -chol.solve(&g);
                let w = Vector3::new(delta[0], delta[1], delta[2]);
                let dr = Rotation3::from_scaled_axis(w).into_inner();
                let next = State {
                    r: dr * s.r,
                    t: dr * s.t + Vector3::new(delta[3], delta[4], delta[5]),
                    a: s.a + delta[6],
                    b: s.b + delta[7],
                };
                let tried = evaluate(pts, level, &next, k, false);
                let c = tried.mean_cost();
                // NaN or no decrease: stop at this level.
                if c.partial_cmp(&cost) != Some(std::cmp::Ordering::Less) {
                    break;
                }
                s = next;
                let small = (w.norm() < 1e-6 && Vector3::new(delta[3], delta[4], delta[5]).norm() < 1e-4)
                    || cost - c < self.params.min_decrease as f64 * cost;
                (cost, points) = (c, tried.n);
                if small {
                    break;
                }
            }
        }
        let cost_after = cost;
        let accepted = cost_after < cost_before;
        let chosen = if accepted { s } else { initial };
        let change = chosen.r * initial.r.transpose();
        let angle = ((change.trace() - 1.0) * 0.5)
            .clamp(-1.0, 1.0)
            .acos()
            .to_degrees();
        let axis = Rotation3::from_matrix_unchecked(change).scaled_axis();
        let dt = chosen.t - initial.t;
        let alignment = Alignment {
            rotation_change_deg: angle,
            translation_change_mm: dt.norm(),
            correction_axis_angle: [axis.x, axis.y, axis.z],
            correction_translation_mm: [dt.x, dt.y, dt.z],
            cost_before,
            cost_after: cost_after.min(cost_before),
            points,
            accepted,
        };
        (to_pose(&chosen), alignment)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A textured plane at depth `z0` seen by the reference camera, and the frame the moved
    /// camera sees: `X_t = R X_s + t` (the plane's texture is a function of its own points).
    fn texture(x: f64, y: f64) -> f32 {
        (0.5 + 0.2 * (x * 0.11).sin() * (y * 0.07).cos() + 0.15 * (x * 0.031 + y * 0.043).sin()) as f32
    }

    fn render(camera: &Camera, w: usize, h: usize, pose: &State, z0: f64) -> Plane {
        // Ray-plane intersection in the source frame: the plane z = z0 in source coordinates.
        let rt = pose.r.transpose();
        let c = -(rt * pose.t); // target camera centre in source coordinates
        Plane::from_fn(w, h, |x, y| {
            let d_t = Vector3::new(
                (x as f64 - camera.cx as f64) / camera.fx as f64,
                (y as f64 - camera.cy as f64) / camera.fy as f64,
                1.0,
            );
            let d = rt * d_t;
            let lam = (z0 - c.z) / d.z;
            let p = c + d * lam;
            1.1 * texture(p.x, p.y) + 0.02
        })
    }

    #[test]
    fn recovers_a_perturbed_relative_pose_on_a_textured_plane() {
        let (w, h) = (160, 120);
        let camera = Camera::pinhole(200.0, w as u32, h as u32);
        let z0 = 400.0;
        let identity = State {
            r: Matrix3::identity(),
            t: Vector3::zeros(),
            a: 0.0,
            b: 0.0,
        };
        let reference = Plane::from_fn(w, h, |x, y| {
            let p = Vector3::new(
                (x as f64 - camera.cx as f64) / camera.fx as f64 * z0,
                (y as f64 - camera.cy as f64) / camera.fy as f64 * z0,
                z0,
            );
            texture(p.x, p.y)
        });
        let depth = Plane::new(w, h, z0 as f32);
        let truth = State {
            r: Rotation3::from_euler_angles(0.02, 0.06, -0.01).into_inner(),
            t: Vector3::new(-20.0, 6.0, 5.0),
            ..identity
        };
        let target = render(&camera, w, h, &truth, z0);
        // The tracker's guess: 1.5 degrees and a few mm off.
        let guess = State {
            r: Rotation3::from_euler_angles(0.0, 0.035, 0.005).into_inner() * truth.r,
            t: truth.t + Vector3::new(4.0, -3.0, 2.0),
            ..identity
        };
        let params = AlignParams::default();
        let reference = AlignReference::new(&reference, &depth, &camera, &params);
        let (refined, info) = reference.refine(&target, &camera, &to_pose(&guess));
        assert!(
            info.accepted && info.cost_after < 0.1 * info.cost_before,
            "{info:?}"
        );
        let err = to_state(&refined).r * truth.r.transpose();
        let angle = ((err.trace() - 1.0) * 0.5).clamp(-1.0, 1.0).acos().to_degrees();
        let guess_err = guess.r * truth.r.transpose();
        let guess_angle = ((guess_err.trace() - 1.0) * 0.5)
            .clamp(-1.0, 1.0)
            .acos()
            .to_degrees();
        assert!(guess_angle > 1.5, "{guess_angle}");
        // A plane leaves the translation along its normal coupled to the rotation a little;
        // the image motion is what must be right: compare the reprojected plane's pixels.
        assert!(
            angle < 0.2,
            "rotation still {angle} degrees off (guess {guess_angle})"
        );
        let tr = to_state(&refined).t;
        assert!(
            (tr - truth.t).norm() < 2.0,
            "translation {tr:?} against {:?}",
            truth.t
        );
    }

    #[test]
    fn keeps_the_tracked_pose_when_nothing_can_be_gained() {
        let (w, h) = (64, 48);
        let camera = Camera::pinhole(80.0, w as u32, h as u32);
        let flat = Plane::new(w, h, 0.5);
        let depth = Plane::new(w, h, 300.0);
        let reference = AlignReference::new(&flat, &depth, &camera, &AlignParams::default());
        let pose = RelativePose {
            rotation: [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]],
            translation: [3.0, 0.0, 0.0],
        };
        let (out, info) = reference.refine(&flat, &camera, &pose);
        assert!(!info.accepted);
        assert_eq!(out, pose);
        assert_eq!(info.rotation_change_deg, 0.0);
    }

    #[test]
    fn the_coarse_camera_maps_pixel_centres() {
        let c = Camera::pinhole(100.0, 64, 48);
        let p = [12.0f32, -7.0, 250.0];
        let fine = c.project(p);
        let coarse = scaled_camera(&c, 2).project(p);
        // A coarse pixel centre i sits at fine coordinate 4 i + 1.5.
        assert!((4.0 * coarse[0] + 1.5 - fine[0]).abs() < 1e-4);
        assert!((4.0 * coarse[1] + 1.5 - fine[1]).abs() < 1e-4);
    }
}
