//! Sparse pyramidal Lucas-Kanade flow at given points (the optical-flow form of Sec. 4.2.3,
//! Eq. 4.21, evaluated at the projected vertices rather than densely), and the
//! forward-backward check of Eq. 4.24 that the occlusion test uses.
//!
//! Discretisation: the template's gradient by central differences on its own level, bilinear
//! sampling, a square window; a point whose window touches an undefined (NaN) or outside
//! pixel, or whose structure tensor is singular, has no flow.

use super::image::GrayF32;

/// Window radius, pyramid levels and Gauss-Newton steps of the Lucas-Kanade solve.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LkParams {
    pub radius: usize,
    pub levels: usize,
    pub iterations: usize,
}

/// `levels` images, finest first.
pub fn pyramid(img: &GrayF32, levels: usize) -> Vec<GrayF32> {
    let mut out = vec![img.clone()];
    for _ in 1..levels.max(1) {
        let next = out[out.len() - 1].half();
        out.push(next);
    }
    out
}

/// Buffers of the window computations, reused from one point to the next (the occlusion test
/// runs them for every visible vertex of every frame).
#[derive(Debug, Default)]
pub struct Windows {
    grid: Vec<f32>,
    window: Vec<f32>,
    values: Vec<f32>,
    gradients: Vec<[f32; 2]>,
    /// Free for callers comparing two windows.
    pub a: Vec<f32>,
    pub b: Vec<f32>,
}

/// The flow `d` that moves the template's window at `p` onto the target: `target(p + d + x)
/// ~ template(p + x)`. `None` where the window is undefined or textureless.
pub fn lk_point(
    template: &[GrayF32],
    target: &[GrayF32],
    p: [f32; 2],
    params: &LkParams,
    scratch: &mut Windows,
) -> Option<[f32; 2]> {
    let r = params.radius as i32;
    let mut d = [0.0f32; 2];
    let levels = template.len().min(target.len());
    let Windows {
        grid,
        window,
        values: tv,
        gradients: tg,
        ..
    } = scratch;
    for level in (0..levels).rev() {
        let s = 1.0 / (1u32 << level) as f32;
        let (tl, gl) = (&template[level], &target[level]);
        // Pixel centres scale as (x + 0.5) s - 0.5.
        let c = [(p[0] + 0.5) * s - 0.5, (p[1] + 0.5) * s - 0.5];
        let mut dl = [d[0] * s, d[1] * s];
        tv.clear();
        tg.clear();
        let (mut a, mut b, mut cc) = (0.0f32, 0.0f32, 0.0f32);
        // the template's window with a one-pixel rim: central differences from the same samples
        tl.sample_window(c[0], c[1], r as usize + 1, grid);
        let side = 2 * r as usize + 3;
        let mut ok = true;
        'win: for wy in 1..side - 1 {
            for wx in 1..side - 1 {
                let at = |dx: isize, dy: isize| {
                    grid[(wy as isize + dy) as usize * side + (wx as isize + dx) as usize]
                };
                let (v, xm, xp, ym, yp) = (at(0, 0), at(-1, 0), at(1, 0), at(0, -1), at(0, 1));
                if !(v.is_finite() && xm.is_finite() && xp.is_finite() && ym.is_finite() && yp.is_finite()) {
                    ok = false;
                    break 'win;
                }
                let g = [0.5 * (xp - xm), 0.5 * (yp - ym)];
                a += g[0] * g[0];
                b += g[0] * g[1];
                cc += g[1] * g[1];
                tv.push(v);
                tg.push(g);
            }
        }
        let det = a * cc - b * b;
        if !ok || det <= 1e-6 * (a + cc).powi(2).max(1e-12) || a + cc < 1e-3 {
            return None;
        }
        for _ in 0..params.iterations {
            gl.sample_window(c[0] + dl[0], c[1] + dl[1], r as usize, window);
            let (mut ex, mut ey) = (0.0f32, 0.0f32);
            for ((&v, t), g) in window.iter().zip(tv.iter()).zip(tg.iter()) {
                if !v.is_finite() {
                    return None;
                }
                let e = v - t;
                ex += g[0] * e;
                ey += g[1] * e;
            }
            // Inverse compositional step: the template's structure tensor is fixed.
            let step = [(cc * ex - b * ey) / det, (a * ey - b * ex) / det];
            dl[0] -= step[0];
            dl[1] -= step[1];
            if step[0].abs() + step[1].abs() < 0.01 {
                break;
            }
        }
        d = [dl[0] / s, dl[1] / s];
    }
    (d[0].is_finite() && d[1].is_finite()).then_some(d)
}

/// Forward flow (rendering to frame) and the forward-backward difference of Eq. 4.24 at `p`.
pub fn forward_backward(
    rendered: &[GrayF32],
    frame: &[GrayF32],
    p: [f32; 2],
    params: &LkParams,
    scratch: &mut Windows,
) -> Option<([f32; 2], f32)> {
    let f = lk_point(rendered, frame, p, params, scratch)?;
    let b = lk_point(frame, rendered, [p[0] + f[0], p[1] + f[1]], params, scratch)?;
    let e = ((f[0] + b[0]).powi(2) + (f[1] + b[1]).powi(2)).sqrt();
    Some((f, e))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn blob(w: usize, h: usize, shift: [f32; 2]) -> GrayF32 {
        let mut g = GrayF32::new(w, h, 0.0);
        for y in 0..h {
            for x in 0..w {
                let (u, v) = (x as f32 - shift[0], y as f32 - shift[1]);
                g.data[y * w + x] = 128.0
                    + 60.0 * (u * 0.31).sin() * (v * 0.23).cos()
                    + 40.0
                        * ((u - 20.0).powi(2) + (v - 18.0).powi(2))
                            .sqrt()
                            .mul_add(-0.2, 0.0)
                            .exp();
            }
        }
        g
    }

    #[test]
    fn lk_recovers_a_known_subpixel_shift_and_forward_backward_agree() {
        let (w, h) = (64, 56);
        let a = pyramid(&blob(w, h, [0.0, 0.0]), 2);
        let b = pyramid(&blob(w, h, [2.6, -1.3]), 2);
        let params = LkParams {
            radius: 4,
            levels: 2,
            iterations: 20,
        };
        let mut n = 0;
        for &p in &[[20.0, 20.0], [30.5, 25.0], [40.0, 30.0]] {
            let (f, fb) = forward_backward(&a, &b, p, &params, &mut Windows::default()).expect("flow");
            assert!(
                (f[0] - 2.6).abs() < 0.1 && (f[1] + 1.3).abs() < 0.1,
                "flow {f:?} at {p:?}"
            );
            assert!(fb < 0.15, "forward-backward {fb}");
            n += 1;
        }
        assert_eq!(n, 3);
        // A flat window has no flow.
        let flat = pyramid(&GrayF32::new(w, h, 100.0), 2);
        assert!(lk_point(&flat, &b, [30.0, 30.0], &params, &mut Windows::default()).is_none());
    }
}
