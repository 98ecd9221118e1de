//! Photometric tracking of one frame (Sec. 5.2.2, Eq. 5.6 and 5.9): the textured face's
//! vertices are projected into the frame and the Huber loss (Eq. 5.3) of rendered minus
//! observed grey level is minimised by Gauss-Newton (IRLS weights), first over the pose, then
//! over the expression inside its box, each with a quadratic pull towards the temporally
//! smoothed parameters (the linearised `beta Theta(P)` of Eq. 5.6, Eq. 5.7-5.8).
//!
//! The residual is sampled at projected vertex positions: the rendering `Phi` at a vertex is its
//! texture value (the texture moves with the surface), so Eq. 5.9 at vertex `i` reads
//! `rho_i = a T_i + b - F(pi(R X_i(e) + t))`, linearised through the 3x3 Sobel gradient of `F`.
//! A per-frame gain `a` and bias `b` absorb global lighting changes, and a first-order shading
//! term `l . n_i` (the vertex's camera-space normal `n_i = R n_i^model`, a directional light
//! relative to the texture's baked one) the shading that moves over the face as it turns under
//! a fixed light: `rho_i = T_i (a + l . R n_i) + b - F(...)` (not in the thesis; solved with
//! the pose).
//!
//! [`vertex_term`] is the kernel (one vertex's residual and Jacobian row); everything else
//! accumulates its output, so a GPU twin replaces only that loop.

use super::image::GradientFrame;
use crate::fit::huber::{huber_loss, huber_weight};
use crate::fit::rigid::{log_so3, skew, Rigid};
use crate::fit::PinholeCamera;
use nalgebra::{DMatrix, DVector, Matrix3, SMatrix, SVector, Vector3};

/// Number of pose-step parameters: rotation increment (3), translation (3), gain, bias, the
/// relative light direction (3).
pub const POSE_PARAMS: usize = 11;

/// One tracked vertex's data that does not change within a frame's solve.
#[derive(Clone, Debug)]
pub struct VertexData {
    /// Expression basis rows of the person (model space): `X(e) = sum_k e_k basis[k]`.
    pub basis: Vec<[f64; 3]>,
    /// The texture's grey level at the vertex.
    pub texture: f64,
    /// The surface normal at the vertex in model space (unit; zero: no shading term).
    pub normal: [f64; 3],
}

/// The frame's parameters: pose, expression, photometric gain and bias.
#[derive(Clone, Debug, PartialEq)]
pub struct FrameParams {
    pub pose: Rigid,
    pub expression: Vec<f64>,
    pub gain: f64,
    pub bias: f64,
    /// The relative light: the shading factor of a vertex is `gain + light . (R n)`.
    pub light: [f64; 3],
}

impl FrameParams {
    /// Pose and expression with no photometric correction (gain 1, bias 0, no light).
    pub fn new(pose: Rigid, expression: Vec<f64>) -> FrameParams {
        FrameParams {
            pose,
            expression,
            gain: 1.0,
            bias: 0.0,
            light: [0.0; 3],
        }
    }

    /// The shading factor at a camera-space normal.
    pub fn shading(&self, n: [f64; 3]) -> f64 {
        self.gain + self.light[0] * n[0] + self.light[1] * n[1] + self.light[2] * n[2]
    }
}

/// One vertex's residual and Jacobian (Eq. 5.9).
#[derive(Clone, Debug, PartialEq)]
pub struct VertexTerm {
    pub residual: f64,
    /// d residual / d (rotation increment, translation, gain, bias, light); the rotation
    /// increment `w` acts as `R exp([w]x)` (Eq. 4.5).
    pub pose: [f64; POSE_PARAMS],
    /// Where the vertex lands in the frame.
    pub pixel: [f64; 2],
}

/// The model-space vertex of expression `e`.
pub fn model_point(v: &VertexData, e: &[f64]) -> Vector3<f64> {
    let mut x = Vector3::zeros();
    for (b, &ek) in v.basis.iter().zip(e) {
        x += Vector3::new(b[0], b[1], b[2]) * ek;
    }
    x
}

/// The kernel: residual `T (a + l . R n) + b - F(pi(R X(e) + t))` of one vertex and its Jacobian with
/// respect to the pose step; with `exp_jac`, also the expression Jacobian (one per
/// coefficient). `None` when the vertex projects outside the frame or behind the camera.
pub fn vertex_term(
    v: &VertexData,
    p: &FrameParams,
    camera: &PinholeCamera,
    frame: &GradientFrame,
    exp_jac: Option<&mut [f64]>,
) -> Option<VertexTerm> {
    let x = model_point(v, &p.expression);
    let r = &p.pose.rotation;
    let cam_pt = r * x + p.pose.translation;
    let (q, jp) = camera.project_with_jacobian(&cam_pt)?;
    let (f, g) = frame.sample(q.x as f32, q.y as f32)?;
    let grad = nalgebra::RowVector2::new(g[0] as f64, g[1] as f64);
    // d rho / d P (camera point): -grad F . d pi / d P
    let dr_dp = -(grad * jp);
    // dP/dw = -R [X]x for R exp([w]x) X; dP/dt = I. The normal turns the same way.
    let nm = Vector3::new(v.normal[0], v.normal[1], v.normal[2]);
    let nc = r * nm;
    let light = nalgebra::RowVector3::new(p.light[0], p.light[1], p.light[2]);
    let dr_dw = -(dr_dp * r * skew(&x)) - v.texture * (light * r * skew(&nm));
    let mut pose = [0.0; POSE_PARAMS];
    for k in 0..3 {
        pose[k] = dr_dw[k];
        pose[3 + k] = dr_dp[k];
        pose[8 + k] = v.texture * nc[k];
    }
    pose[6] = v.texture;
    pose[7] = 1.0;
    if let Some(out) = exp_jac {
        let dr_dx = dr_dp * r;
        for (o, b) in out.iter_mut().zip(&v.basis) {
            *o = dr_dx[0] * b[0] + dr_dx[1] * b[1] + dr_dx[2] * b[2];
        }
    }
    Some(VertexTerm {
        residual: p.shading([nc.x, nc.y, nc.z]) * v.texture + p.bias - f as f64,
        pose,
        pixel: [q.x, q.y],
    })
}

/// The solver's settings for one frame.
#[derive(Clone, Debug, PartialEq)]
pub struct SolveSettings {
    /// Huber threshold of Eq. 5.3, grey levels.
    pub huber: f64,
    pub pose_steps: usize,
    pub expression_steps: usize,
    /// Weight of the pull towards the smoothed parameters (`beta` of Eq. 5.6), per unit of the
    /// mean per-vertex photometric energy; shrunk by Algorithm 3's outer loop.
    pub beta: f64,
    /// The pull's scales: one radian, one millimetre and one expression unit cost this many
    /// grey levels squared at `beta = 1`.
    pub prior_rotation: f64,
    pub prior_translation: f64,
    pub prior_expression: f64,
    /// Levenberg damping added to the normal equations' diagonal (relative).
    pub damping: f64,
    /// Weight of `|light|^2` in the energy (grey levels squared per unit); infinite keeps the
    /// light at zero (no shading term).
    pub light_prior: f64,
    /// Per expression coefficient, the box `(lo, hi)` (Sec. 4.2.2, 5.2.1).
    pub expression_box: Vec<(f64, f64)>,
}

/// The largest rotation (radians) and translation (mm) of one pose step.
const MAX_ROTATION_STEP: f64 = 0.02;
const MAX_TRANSLATION_STEP: f64 = 5.0;

/// The frame's robust energy: mean Huber loss over the vertices that project inside the frame,
/// and how many did.
pub fn photometric_energy(
    verts: &[VertexData],
    active: &[bool],
    p: &FrameParams,
    camera: &PinholeCamera,
    frame: &GradientFrame,
    huber: f64,
) -> (f64, usize) {
    let (mut e, mut n) = (0.0, 0usize);
    for (v, _) in verts.iter().zip(active).filter(|(_, &a)| a) {
        if let Some(t) = vertex_term(v, p, camera, frame, None) {
            e += huber_loss(t.residual, huber);
            n += 1;
        }
    }
    (if n > 0 { e / n as f64 } else { f64::INFINITY }, n)
}

/// The prior's energy: `beta` times the scaled squared distance to the smoothed parameters.
fn prior_energy(p: &FrameParams, target: &FrameParams, s: &SolveSettings) -> f64 {
    let dw = log_so3(&(target.pose.rotation.transpose() * p.pose.rotation));
    let dt = p.pose.translation - target.pose.translation;
    let de: f64 = p
        .expression
        .iter()
        .zip(&target.expression)
        .map(|(a, b)| (a - b) * (a - b))
        .sum();
    let light = if s.light_prior.is_finite() {
        s.light_prior * p.light.iter().map(|l| l * l).sum::<f64>()
    } else {
        0.0
    };
    s.beta
        * (s.prior_rotation * dw.norm_squared()
            + s.prior_translation * dt.norm_squared()
            + s.prior_expression * de)
        + light
}

/// Gauss-Newton on the pose (with gain and bias), then on the expression (projected onto its
/// box), from `start`, pulled towards `target`. Vertices with `active[i] == false` are left
/// out (occluded or hidden). Returns the parameters and the final photometric energy.
pub fn solve_frame(
    verts: &[VertexData],
    active: &[bool],
    start: &FrameParams,
    target: &FrameParams,
    camera: &PinholeCamera,
    frame: &GradientFrame,
    s: &SolveSettings,
) -> (FrameParams, f64) {
    let mut p = start.clone();
    let total = |p: &FrameParams| {
        let (e, n) = photometric_energy(verts, active, p, camera, frame, s.huber);
        if n < 6 {
            f64::INFINITY
        } else {
            e + prior_energy(p, target, s)
        }
    };
    let mut energy = total(&p);
    let mut lambda = s.damping;
    // Pose (rotation increment, translation, gain, bias).
    for _ in 0..s.pose_steps {
        let mut h = SMatrix::<f64, POSE_PARAMS, POSE_PARAMS>::zeros();
        let mut g = SVector::<f64, POSE_PARAMS>::zeros();
        let mut n = 0usize;
        for (v, _) in verts.iter().zip(active).filter(|(_, &a)| a) {
            if let Some(t) = vertex_term(v, &p, camera, frame, None) {
                let w = huber_weight(t.residual, s.huber);
                let j = SVector::<f64, POSE_PARAMS>::from_column_slice(&t.pose);
                h += w * j * j.transpose();
                g += w * t.residual * j;
                n += 1;
            }
        }
        if n < 6 {
            break;
        }
        let inv_n = 1.0 / n as f64;
        h *= inv_n;
        g *= inv_n;
        // The pull towards the target: rotation about the current rotation, translation.
        let dw = log_so3(&(target.pose.rotation.transpose() * p.pose.rotation));
        let dt = p.pose.translation - target.pose.translation;
        // The light's prior (also what keeps it apart from the gain: on a face seen from the
        // front n_z ~ -1 everywhere); an infinite weight pins it.
        for k in 8..POSE_PARAMS {
            if s.light_prior.is_finite() {
                h[(k, k)] += s.light_prior;
                g[k] += s.light_prior * p.light[k - 8];
            } else {
                for j in 0..POSE_PARAMS {
                    h[(k, j)] = 0.0;
                    h[(j, k)] = 0.0;
                }
                h[(k, k)] = 1.0;
                g[k] = 0.0;
            }
        }
        for k in 0..3 {
            h[(k, k)] += s.beta * s.prior_rotation;
            g[k] += s.beta * s.prior_rotation * dw[k];
            h[(3 + k, 3 + k)] += s.beta * s.prior_translation;
            g[3 + k] += s.beta * s.prior_translation * dt[k];
        }
        let hd = DMatrix::from_column_slice(POSE_PARAMS, POSE_PARAMS, h.as_slice());
        let gd = -DVector::from_column_slice(g.as_slice());
        // Levenberg-Marquardt: a rejected step is retried with ten times the damping.
        let accepted = lm_step(&hd, &gd, &mut lambda, |step| {
            // A trust region: the photometric energy of smooth skin is flat enough that a
            // Gauss-Newton step can leap into another basin and still lower it.
            let (w, t) = (step.rows(0, 3).norm(), step.rows(3, 3).norm());
            let scale = (MAX_ROTATION_STEP / w).min(MAX_TRANSLATION_STEP / t).min(1.0);
            let step = step * scale;
            let cand = FrameParams {
                pose: p.pose.perturbed(
                    &Vector3::new(step[0], step[1], step[2]),
                    &Vector3::new(step[3], step[4], step[5]),
                ),
                expression: p.expression.clone(),
                gain: p.gain + step[6],
                bias: p.bias + step[7],
                light: [0, 1, 2].map(|k| p.light[k] + step[8 + k]),
            };
            let e = total(&cand);
            (e < energy).then_some((cand, e))
        });
        match accepted {
            Some((cand, e)) => {
                p = cand;
                energy = e;
            }
            None => break,
        }
    }
    // Expression (box-constrained: the step is projected onto the box).
    let k = p.expression.len();
    let mut jrow = vec![0.0; k];
    let mut lambda_e = s.damping;
    for _ in 0..s.expression_steps {
        let mut h = DMatrix::<f64>::zeros(k, k);
        let mut g = DVector::<f64>::zeros(k);
        let mut n = 0usize;
        for (v, _) in verts.iter().zip(active).filter(|(_, &a)| a) {
            if let Some(t) = vertex_term(v, &p, camera, frame, Some(&mut jrow)) {
                let w = huber_weight(t.residual, s.huber);
                let j = DVector::from_column_slice(&jrow);
                h.ger(w, &j, &j, 1.0);
                g.axpy(w * t.residual, &j, 1.0);
                n += 1;
            }
        }
        if n < k {
            break;
        }
        h /= n as f64;
        g /= n as f64;
        for i in 0..k {
            h[(i, i)] += s.beta * s.prior_expression;
            g[i] += s.beta * s.prior_expression * (p.expression[i] - target.expression[i]);
        }
        let accepted = lm_step(&h, &(-g), &mut lambda_e, |step| {
            let mut cand = p.clone();
            for (i, e) in cand.expression.iter_mut().enumerate() {
                let (lo, hi) = s
                    .expression_box
                    .get(i)
                    .copied()
                    .unwrap_or((f64::NEG_INFINITY, f64::INFINITY));
                *e = (*e + step[i]).clamp(lo, hi);
            }
            let e = total(&cand);
            (e < energy).then_some((cand, e))
        });
        match accepted {
            Some((cand, e)) => {
                p = cand;
                energy = e;
            }
            None => break,
        }
    }
    (p, energy)
}

/// Up to four tries of `(H + lambda diag(H)) x = b`, the damping growing tenfold after each
/// rejected step and shrinking after an accepted one; `try_step` returns the accepted result.
fn lm_step<T>(
    h: &DMatrix<f64>,
    b: &DVector<f64>,
    lambda: &mut f64,
    mut try_step: impl FnMut(&DVector<f64>) -> Option<T>,
) -> Option<T> {
    for _ in 0..4 {
        if let Some(step) = damped_solve(h.clone(), b.clone(), *lambda) {
            if let Some(t) = try_step(&step) {
                *lambda = (*lambda * 0.3).max(1e-6);
                return Some(t);
            }
        }
        *lambda = (*lambda * 10.0).max(1e-4);
    }
    None
}

/// `(H + damping diag(H)) x = b` by Cholesky; `None` when not positive definite.
fn damped_solve(mut h: DMatrix<f64>, b: DVector<f64>, damping: f64) -> Option<DVector<f64>> {
    for i in 0..h.nrows() {
        let d = h[(i, i)];
        h[(i, i)] = d + damping * d.abs().max(1e-9);
    }
    h.cholesky().map(|c| c.solve(&b))
}

/// The rotation that `w` turns `r` into (for tests and callers that build perturbed starts).
pub fn rotate(r: &Matrix3<f64>, w: &Vector3<f64>) -> Matrix3<f64> {
    r * crate::fit::rigid::exp_so3(w)
}
