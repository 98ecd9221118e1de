//! Mesh primitives: latitude-longitude ellipsoids, tori, boxes and height-field sheets, all
//! wound so their outside faces are front faces for `Cull::Back`.

use super::{Material, RenderMesh};

fn push_grid(
    m: &mut RenderMesh,
    rows: usize,
    cols: usize,
    wrap_cols: bool,
    point: impl Fn(usize, usize) -> [f32; 3],
    material: Material,
    flip: bool,
) {
    let base = m.positions.len() as u32;
    for r in 0..=rows {
        for c in 0..=cols {
            let p = point(r, c);
            m.positions.push(p);
            m.texcoords.push(p);
            m.materials.push(material);
        }
    }
    let stride = cols as u32 + 1;
    for r in 0..rows as u32 {
        for c in 0..cols as u32 {
            let c1 = if wrap_cols && c + 1 == cols as u32 {
                0
            } else {
                c + 1
            };
            let a = base + r * stride + c;
            let b = base + r * stride + c1;
            let d = base + (r + 1) * stride + c;
            let e = base + (r + 1) * stride + c1;
            if flip {
                m.triangles.push([a, b, e]);
                m.triangles.push([a, e, d]);
            } else {
                m.triangles.push([a, e, b]);
                m.triangles.push([a, d, e]);
            }
        }
    }
}

/// An ellipsoid of semi-axes `radii` around `centre`, `rows` latitude bands by `cols` longitudes.
pub fn ellipsoid(
    centre: [f32; 3],
    radii: [f32; 3],
    rows: usize,
    cols: usize,
    material: Material,
) -> RenderMesh {
    let mut m = RenderMesh::default();
    push_grid(
        &mut m,
        rows,
        cols,
        true,
        |r, c| {
            let theta = std::f32::consts::PI * r as f32 / rows as f32;
            let phi = std::f32::consts::TAU * c as f32 / cols as f32;
            [
                centre[0] + radii[0] * theta.sin() * phi.cos(),
                centre[1] - radii[1] * theta.cos(),
                centre[2] + radii[2] * theta.sin() * phi.sin(),
            ]
        },
        material,
        false,
    );
    m
}

/// A torus in the plane through `centre` spanned by `axis_u`, `axis_v` (unit, orthogonal),
/// ring radius `major` and tube radius `minor`.
pub fn torus(
    centre: [f32; 3],
    axis_u: [f32; 3],
    axis_v: [f32; 3],
    major: [f32; 2],
    minor: f32,
    material: Material,
) -> RenderMesh {
    let normal = super::normalize(super::cross(axis_u, axis_v));
    let (rows, cols) = (32, 8);
    let mut m = RenderMesh::default();
    push_grid(
        &mut m,
        rows,
        cols,
        true,
        |r, c| {
            let a = std::f32::consts::TAU * r as f32 / rows as f32;
            let b = std::f32::consts::TAU * c as f32 / cols as f32;
            let ring = [0, 1, 2].map(|k| major[0] * a.cos() * axis_u[k] + major[1] * a.sin() * axis_v[k]);
            let out = super::normalize(ring);
            [0, 1, 2].map(|k| centre[k] + ring[k] + minor * (b.cos() * out[k] + b.sin() * normal[k]))
        },
        material,
        false,
    );
    m
}

/// A square-section bar from `a` to `b` with half thickness `half`.
pub fn bar(a: [f32; 3], b: [f32; 3], half: f32, material: Material) -> RenderMesh {
    let d = super::normalize(super::sub(b, a));
    let helper = if d[1].abs() < 0.9 {
        [0.0, 1.0, 0.0]
    } else {
        [1.0, 0.0, 0.0]
    };
    let u = super::normalize(super::cross(d, helper));
    let v = super::cross(d, u);
    let mut m = RenderMesh::default();
    push_grid(
        &mut m,
        1,
        4,
        true,
        |r, c| {
            let ang = std::f32::consts::FRAC_PI_2 * c as f32 + std::f32::consts::FRAC_PI_4;
            let end = if r == 0 { a } else { b };
            [0, 1, 2]
                .map(|k| end[k] + half * std::f32::consts::SQRT_2 * (ang.cos() * u[k] + ang.sin() * v[k]))
        },
        material,
        true,
    );
    m
}

/// A height-field sheet `rows x cols` over `point(s, t)` with `s, t` in [0, 1].
pub fn sheet(
    rows: usize,
    cols: usize,
    point: impl Fn(f32, f32) -> [f32; 3],
    material: Material,
) -> RenderMesh {
    let mut m = RenderMesh::default();
    push_grid(
        &mut m,
        rows,
        cols,
        false,
        |r, c| point(r as f32 / rows as f32, c as f32 / cols as f32),
        material,
        false,
    );
    m
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::render::{cross, dot, sub};

    /// Every triangle's normal points away from `inside` (the primitive is closed and convex
    /// around it locally).
    fn outward(m: &RenderMesh, inside: impl Fn([f32; 3]) -> [f32; 3]) -> bool {
        m.triangles.iter().all(|t| {
            let [a, b, c] = t.map(|i| m.positions[i as usize]);
            let n = cross(sub(b, a), sub(c, a));
            let g = [0, 1, 2].map(|k| (a[k] + b[k] + c[k]) / 3.0);
            dot(n, n) < 1e-12 || dot(n, sub(g, inside(g))) > 0.0
        })
    }

    #[test]
    fn primitives_are_wound_outwards() {
        let e = ellipsoid([1.0, 2.0, 3.0], [3.0, 4.0, 2.0], 12, 16, Material::Skin);
        assert!(outward(&e, |_| [1.0, 2.0, 3.0]));
        let t = torus(
            [0.0; 3],
            [1.0, 0.0, 0.0],
            [0.0, 1.0, 0.0],
            [5.0, 5.0],
            1.0,
            Material::Glasses,
        );
        assert!(outward(&t, |g| {
            let r = (g[0] * g[0] + g[1] * g[1]).sqrt();
            [5.0 * g[0] / r, 5.0 * g[1] / r, 0.0]
        }));
        let b = bar([0.0, 0.0, 0.0], [10.0, 0.0, 0.0], 1.0, Material::Glasses);
        assert!(outward(&b, |g| [g[0], 0.0, 0.0]));
    }

    #[test]
    fn a_sheet_laid_out_down_and_right_faces_the_camera() {
        let s = sheet(3, 4, |s, t| [t, s, 10.0], Material::Hair);
        assert_eq!(s.positions.len(), 4 * 5);
        for t in &s.triangles {
            let [a, b, c] = t.map(|i| s.positions[i as usize]);
            assert!(dot(cross(sub(b, a), sub(c, a)), a) < 0.0);
        }
    }
}
