//! The TV-Huber regulariser of Eq. 5.12 and its primal-dual steps (Eq. 5.17-5.20).
//!
//! Discretisation (Eq. 5.17-5.18, stated here because the adjoint identity depends on it):
//! * gradient: forward differences, `dx(x, y) = D(x + 1, y) - D(x, y)` and 0 in the last column
//!   (Neumann boundary), `dy` likewise with 0 in the last row;
//! * divergence: backward differences, `div q(x, y) = qx(x, y) - qx(x - 1, y)` inside,
//!   `qx(0, y)` in the first column and `-qx(W - 2, y)` in the last (likewise in y), so that
//!   `<grad D, q> = -<D, div q>` holds exactly.
//!
//! The weighted operator is `K D = G grad D` (the edge weight `G` per pixel on both components);
//! its adjoint is `K* q = -div(G q)`. The thesis prints `G div(q)` in the D update (Eq. 5.20),
//! which is the same only where `G` is constant; the exact adjoint is used so the primal-dual
//! pair is a true saddle-point scheme (Chambolle and Pock 2011).

use super::Plane;
use rayon::prelude::*;

/// Eq. 5.17: forward differences with a Neumann boundary.
pub fn gradient(d: &[f32], width: usize, height: usize, gx: &mut [f32], gy: &mut [f32]) {
    assert_eq!(d.len(), width * height);
    for y in 0..height {
        for x in 0..width {
            let i = y * width + x;
            gx[i] = if x + 1 < width { d[i + 1] - d[i] } else { 0.0 };
            gy[i] = if y + 1 < height { d[i + width] - d[i] } else { 0.0 };
        }
    }
}

/// Eq. 5.18 at one pixel: backward differences of `(qx, qy)`, the negative adjoint of
/// [`gradient`].
#[inline]
pub fn divergence_at(qx: &[f32], qy: &[f32], width: usize, height: usize, x: usize, y: usize) -> f32 {
    let i = y * width + x;
    let mut div = 0.0;
    if width > 1 {
        div += if x == 0 {
            qx[i]
        } else if x + 1 == width {
            -qx[i - 1]
        } else {
            qx[i] - qx[i - 1]
        };
    }
    if height > 1 {
        div += if y == 0 {
            qy[i]
        } else if y + 1 == height {
            -qy[i - width]
        } else {
            qy[i] - qy[i - width]
        };
    }
    div
}

/// Eq. 5.18 over the whole image.
pub fn divergence(qx: &[f32], qy: &[f32], width: usize, height: usize, out: &mut [f32]) {
    for y in 0..height {
        for x in 0..width {
            out[y * width + x] = divergence_at(qx, qy, width, height, x, y);
        }
    }
}

/// Edge weights `G = exp(-edge_alpha |grad F|^edge_beta)` of the reference image (Sec. 5.3,
/// DTAM's form of `G = e^{-grad F}`), with the gradient of Eq. 5.17: weak smoothing across
/// image edges, where depth discontinuities are likely.
pub fn edge_weights(reference: &Plane, edge_alpha: f32, edge_beta: f32) -> Plane {
    let (w, h) = (reference.width, reference.height);
    let mut gx = vec![0.0; w * h];
    let mut gy = vec![0.0; w * h];
    gradient(&reference.data, w, h, &mut gx, &mut gy);
    Plane {
        width: w,
        height: h,
        data: gx
            .iter()
            .zip(&gy)
            .map(|(a, b)| (-edge_alpha * (a * a + b * b).sqrt().powf(edge_beta)).exp())
            .collect(),
    }
}

/// The Huber norm `|x|_eps` of DTAM: `|x|^2 / (2 eps)` up to `eps`, `|x| - eps / 2` beyond
/// (continuous with a continuous derivative at `eps`).
pub fn huber(norm: f32, eps: f32) -> f32 {
    if norm <= eps {
        norm * norm / (2.0 * eps)
    } else {
        norm - 0.5 * eps
    }
}

/// The dual and primal variables of Eq. 5.19-5.20.
#[derive(Clone, Debug)]
pub struct PrimalDual {
    pub width: usize,
    pub height: usize,
    pub d: Vec<f32>,
    pub qx: Vec<f32>,
    pub qy: Vec<f32>,
}

impl PrimalDual {
    /// Starts from `d` with a zero dual variable.
    pub fn new(d: &Plane) -> PrimalDual {
        PrimalDual {
            width: d.width,
            height: d.height,
            d: d.data.clone(),
            qx: vec![0.0; d.len()],
            qy: vec![0.0; d.len()],
        }
    }
}

/// The dual step of Eq. 5.20 at one pixel: `q <- Psi((q + sigma G grad D) / (1 + sigma eps))`,
/// `Psi` the projection onto the unit ball. Returns the new `(qx, qy)`.
// one pixel of the WGSL kernel, which takes the same arguments as its bindings
#[allow(clippy::too_many_arguments)]
#[inline]
pub fn dual_step_at(
    d: &[f32],
    qx: f32,
    qy: f32,
    g: f32,
    width: usize,
    height: usize,
    x: usize,
    y: usize,
    sigma: f32,
    eps: f32,
) -> (f32, f32) {
    let i = y * width + x;
    let dx = if x + 1 < width { d[i + 1] - d[i] } else { 0.0 };
    let dy = if y + 1 < height { d[i + width] - d[i] } else { 0.0 };
    project(qx, qy, g, dx, dy, sigma, 1.0 / (1.0 + sigma * eps))
}

#[inline(always)]
fn project(qx: f32, qy: f32, g: f32, dx: f32, dy: f32, sigma: f32, s: f32) -> (f32, f32) {
    let ax = (qx + sigma * g * dx) * s;
    let ay = (qy + sigma * g * dy) * s;
    let n = (ax * ax + ay * ay).sqrt().max(1.0);
    (ax / n, ay / n)
}

/// The primal step of Eq. 5.20 at one pixel:
/// `D <- (D + tau (div(G q) + alpha / theta)) / (1 + tau / theta)`, with `div(G q)` formed from
/// `q` and `G` on the fly (Eq. 5.18 on the products).
// one pixel of the WGSL kernel, which takes the same arguments as its bindings
#[allow(clippy::too_many_arguments)]
#[inline]
pub fn primal_step_at(
    pd_d: f32,
    qx: &[f32],
    qy: &[f32],
    g: &[f32],
    alpha: f32,
    width: usize,
    height: usize,
    x: usize,
    y: usize,
    tau: f32,
    theta: f32,
) -> f32 {
    let i = y * width + x;
    let div_x = if width == 1 {
        0.0
    } else if x == 0 {
        qx[i] * g[i]
    } else if x + 1 == width {
        -(qx[i - 1] * g[i - 1])
    } else {
        qx[i] * g[i] - qx[i - 1] * g[i - 1]
    };
    let div_y = if height == 1 {
        0.0
    } else if y == 0 {
        qy[i] * g[i]
    } else if y + 1 == height {
        -(qy[i - width] * g[i - width])
    } else {
        qy[i] * g[i] - qy[i - width] * g[i - width]
    };
    (pd_d + tau * ((div_x + div_y) + alpha / theta)) / (1.0 + tau / theta)
}

/// One iteration of Eq. 5.20 with the auxiliary variable `alpha` fixed: the dual update, then
/// the primal one from the new dual. Row by row with the image border peeled off, so the
/// interior loops carry no branches and vectorise; the arithmetic is [`dual_step_at`]'s and
/// [`primal_step_at`]'s, operation for operation (a test holds them equal bit for bit).
pub fn primal_dual_step(
    pd: &mut PrimalDual,
    g: &[f32],
    alpha: &[f32],
    tau: f32,
    sigma: f32,
    eps: f32,
    theta: f32,
) {
    let w = pd.width;
    let s = 1.0 / (1.0 + sigma * eps);
    {
        let d = &pd.d;
        pd.qx
            .par_chunks_mut(w)
            .zip(pd.qy.par_chunks_mut(w))
            .enumerate()
            .for_each(|(y, (qx, qy))| dual_row(d, g, w, y, qx, qy, sigma, s));
    }
    let (qx, qy) = (&pd.qx, &pd.qy);
    pd.d.par_chunks_mut(w)
        .enumerate()
        .for_each(|(y, d)| primal_row(qx, qy, g, alpha, w, y, d, tau, theta));
}

/// The dual step of row `y` (`s = 1 / (1 + sigma eps)`).
#[allow(clippy::too_many_arguments)]
#[inline]
fn dual_row(d: &[f32], g: &[f32], w: usize, y: usize, qxr: &mut [f32], qyr: &mut [f32], sigma: f32, s: f32) {
    let h = d.len() / w;
    let row = &d[y * w..(y + 1) * w];
    let gr = &g[y * w..(y + 1) * w];
    let next = (y + 1 < h).then(|| &d[(y + 1) * w..(y + 2) * w]);
    for x in 0..w - 1 {
        let dy = next.map_or(0.0, |n| n[x] - row[x]);
        (qxr[x], qyr[x]) = project(qxr[x], qyr[x], gr[x], row[x + 1] - row[x], dy, sigma, s);
    }
    let x = w - 1;
    let dy = next.map_or(0.0, |n| n[x] - row[x]);
    (qxr[x], qyr[x]) = project(qxr[x], qyr[x], gr[x], 0.0, dy, sigma, s);
}

/// The primal step of row `y` from the new dual.
#[allow(clippy::too_many_arguments)]
#[inline]
fn primal_row(
    qx: &[f32],
    qy: &[f32],
    g: &[f32],
    alpha: &[f32],
    w: usize,
    y: usize,
    dr: &mut [f32],
    tau: f32,
    theta: f32,
) {
    let h = qx.len() / w;
    let denom = 1.0 + tau / theta;
    let o = y * w;
    let (qxr, qyr, gr, ar) = (&qx[o..o + w], &qy[o..o + w], &g[o..o + w], &alpha[o..o + w]);
    let up = (y > 0).then(|| (&qy[o - w..o], &g[o - w..o]));
    let div_y = |x: usize| -> f32 {
        if h == 1 {
            0.0
        } else if let Some((qu, gu)) = up {
            if y + 1 == h {
                -(qu[x] * gu[x])
            } else {
                qyr[x] * gr[x] - qu[x] * gu[x]
            }
        } else {
            qyr[x] * gr[x]
        }
    };
    let update = |d: f32, div: f32, a: f32| (d + tau * (div + a / theta)) / denom;
    if w == 1 {
        dr[0] = update(dr[0], 0.0 + div_y(0), ar[0]);
        return;
    }
    dr[0] = update(dr[0], qxr[0] * gr[0] + div_y(0), ar[0]);
    match up {
        Some((qu, gu)) if y + 1 < h => {
            for x in 1..w - 1 {
                let div_x = qxr[x] * gr[x] - qxr[x - 1] * gr[x - 1];
                let div_y = qyr[x] * gr[x] - qu[x] * gu[x];
                dr[x] = update(dr[x], div_x + div_y, ar[x]);
            }
        }
        _ => {
            for x in 1..w - 1 {
                let div_x = qxr[x] * gr[x] - qxr[x - 1] * gr[x - 1];
                dr[x] = update(dr[x], div_x + div_y(x), ar[x]);
            }
        }
    }
    let x = w - 1;
    dr[x] = update(dr[x], -(qxr[x - 1] * gr[x - 1]) + div_y(x), ar[x]);
}

/// The regulariser of Eq. 5.12: `sum_u G(u) |grad D(u)|_eps`.
pub fn tv_huber(d: &[f32], g: &[f32], width: usize, height: usize, eps: f32) -> f64 {
    let mut gx = vec![0.0; d.len()];
    let mut gy = vec![0.0; d.len()];
    gradient(d, width, height, &mut gx, &mut gy);
    gx.iter()
        .zip(&gy)
        .zip(g)
        .map(|((a, b), g)| (*g as f64) * huber((a * a + b * b).sqrt(), eps) as f64)
        .sum()
}

/// Eq. 5.12 in full: `sum_u G |grad D|_eps + lambda C(u, alpha) + (D - alpha)^2 / (2 theta)`,
/// with `data(i, alpha)` the cost of pixel `i` at `alpha`.
#[allow(clippy::too_many_arguments)]
pub fn energy(
    d: &[f32],
    alpha: &[f32],
    g: &[f32],
    width: usize,
    height: usize,
    eps: f32,
    lambda: f32,
    theta: f32,
    data: impl Fn(usize, f32) -> f32,
) -> f64 {
    let coupling: f64 = d
        .iter()
        .zip(alpha)
        .enumerate()
        .map(|(i, (&d, &a))| (lambda * data(i, a) + (d - a) * (d - a) / (2.0 * theta)) as f64)
        .sum();
    tv_huber(d, g, width, height, eps) + coupling
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};

    #[test]
    fn gradient_and_divergence_are_exactly_adjoint() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        for &(w, h) in &[(1usize, 1usize), (1, 5), (7, 1), (13, 9), (64, 48)] {
            let d: Vec<f32> = (0..w * h).map(|_| rng.gen_range(-1.0..1.0)).collect();
            let qx: Vec<f32> = (0..w * h).map(|_| rng.gen_range(-1.0..1.0)).collect();
            let qy: Vec<f32> = (0..w * h).map(|_| rng.gen_range(-1.0..1.0)).collect();
            let mut gx = vec![0.0; w * h];
            let mut gy = vec![0.0; w * h];
            gradient(&d, w, h, &mut gx, &mut gy);
            let mut div = vec![0.0; w * h];
            divergence(&qx, &qy, w, h, &mut div);
            let lhs: f64 = (0..w * h)
                .map(|i| gx[i] as f64 * qx[i] as f64 + gy[i] as f64 * qy[i] as f64)
                .sum();
            let rhs: f64 = -(0..w * h).map(|i| d[i] as f64 * div[i] as f64).sum::<f64>();
            // Each side sums 2wh products of numbers below 2 rounded to f32 once each.
            let tol = 1e-6 * (w * h) as f64 + 1e-12;
            assert!((lhs - rhs).abs() <= tol, "{w}x{h}: {lhs} vs {rhs}");
        }
    }

    #[test]
    #[allow(clippy::identity_op, clippy::erasing_op)] // indices written as row * width + column
    fn gradient_is_zero_on_the_last_column_and_row() {
        let d = Plane::from_fn(4, 3, |x, y| (x * x + 3 * y) as f32);
        let mut gx = vec![0.0; 12];
        let mut gy = vec![0.0; 12];
        gradient(&d.data, 4, 3, &mut gx, &mut gy);
        assert_eq!(gx[1 * 4 + 3], 0.0);
        assert_eq!(gy[2 * 4 + 1], 0.0);
        assert_eq!(gx[1 * 4 + 1], 3.0); // 4 - 1
        assert_eq!(gy[0 * 4 + 2], 3.0);
    }

    #[test]
    fn the_row_wise_step_equals_the_per_pixel_reference_bit_for_bit() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(11);
        for &(w, h) in &[(1usize, 1usize), (1, 6), (7, 1), (2, 2), (13, 9), (64, 48)] {
            let n = w * h;
            let mut v = |a: f32, b: f32| -> Vec<f32> { (0..n).map(|_| rng.gen_range(a..b)).collect() };
            let (d, g, alpha) = (v(0.0, 1.0), v(0.0, 1.0), v(0.0, 1.0));
            let (qx, qy) = (v(-0.7, 0.7), v(-0.7, 0.7));
            let (tau, sigma, eps, theta) = (0.25, 0.5, 0.02, 0.07);
            let mut pd = PrimalDual::new(&Plane {
                width: w,
                height: h,
                data: d.clone(),
            });
            pd.qx = qx.clone();
            pd.qy = qy.clone();
            primal_dual_step(&mut pd, &g, &alpha, tau, sigma, eps, theta);
            let mut rx = qx.clone();
            let mut ry = qy.clone();
            for y in 0..h {
                for x in 0..w {
                    let i = y * w + x;
                    (rx[i], ry[i]) = dual_step_at(&d, qx[i], qy[i], g[i], w, h, x, y, sigma, eps);
                }
            }
            let rd: Vec<f32> = (0..n)
                .map(|i| primal_step_at(d[i], &rx, &ry, &g, alpha[i], w, h, i % w, i / w, tau, theta))
                .collect();
            assert_eq!(pd.qx, rx, "{w}x{h} qx");
            assert_eq!(pd.qy, ry, "{w}x{h} qy");
            assert_eq!(pd.d, rd, "{w}x{h} d");
        }
    }

    #[test]
    fn huber_is_continuous_at_eps() {
        let e = 0.3;
        assert!((huber(e - 1e-6, e) - huber(e + 1e-6, e)).abs() < 1e-5);
        assert!((huber(0.1, e) - 0.01 / 0.6).abs() < 1e-7);
        assert!((huber(1.0, e) - 0.85).abs() < 1e-7);
    }

    #[test]
    fn tv_denoising_lowers_the_energy_on_a_noisy_step() {
        // With alpha the noisy data, Eq. 5.19 is TV-Huber-L2 denoising: its energy must fall.
        let (w, h) = (40, 30);
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(9);
        let truth = Plane::from_fn(w, h, |x, _| if x < 20 { 0.3 } else { 0.7 });
        let alpha: Vec<f32> = truth.data.iter().map(|t| t + rng.gen_range(-0.1..0.1)).collect();
        let g = vec![1.0; w * h];
        let mut pd = PrimalDual::new(&Plane {
            width: w,
            height: h,
            data: alpha.clone(),
        });
        let (eps, theta, tau) = (0.01, 0.05, 0.05);
        let sigma = 1.0 / (8.0 * tau);
        let e = |d: &[f32]| energy(d, &alpha, &g, w, h, eps, 0.0, theta, |_, _| 0.0);
        let e0 = e(&pd.d);
        for _ in 0..300 {
            primal_dual_step(&mut pd, &g, &alpha, tau, sigma, eps, theta);
        }
        let e1 = e(&pd.d);
        assert!(e1 < 0.6 * e0, "energy {e0} -> {e1}");
        let rmse = |d: &[f32]| {
            (d.iter()
                .zip(&truth.data)
                .map(|(a, b)| (a - b).powi(2))
                .sum::<f32>()
                / d.len() as f32)
                .sqrt()
        };
        assert!(
            rmse(&pd.d) < 0.6 * rmse(&alpha),
            "{} vs {}",
            rmse(&pd.d),
            rmse(&alpha)
        );
    }
}
