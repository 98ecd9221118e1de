//! The model's UV chart as a texel atlas and the per-texel visibility of a view: the shared
//! geometry of texture lifting, used by the dense tracker's grey texture
//! (`runtime::dense::texture`) and by `facesynth profile`'s colour texture.

use super::{cross, dot, rasterize, sub, Cull, GBuffer, RasterParams, NO_TRIANGLE};
use crate::face3d::{Camera, FaceModel};

/// Where each texel of the atlas sits on the surface: the model triangle and barycentric
/// weights that cover it in UV space (the UV chart drawn with the library's rasteriser).
#[derive(Clone, Debug)]
pub struct UvAtlas {
    pub size: usize,
    /// Row-major texel indices of the atlas's texels.
    pub texels: Vec<u32>,
    pub triangle: Vec<u32>,
    pub bary: Vec<[f32; 3]>,
}

impl UvAtlas {
    /// The atlas of the triangles marked in `keep` (one flag per model triangle; the whole mesh
    /// for `facesynth profile`, which textures the head, not only the tracked region).
    pub fn of_triangles(model: &FaceModel, keep: &[bool], size: usize) -> UvAtlas {
        // UV (u right, v down) drawn as a plane at z = 1 through a unit camera: pixel = uv * size.
        let positions: Vec<[f32; 3]> = model
            .uv
            .iter()
            .map(|t| [t[0] * size as f32 - 0.5, t[1] * size as f32 - 0.5, 1.0])
            .collect();
        let triangles: Vec<[u32; 3]> = model
            .triangles
            .iter()
            .zip(keep)
            .map(|(t, &keep)| if keep { *t } else { [0, 0, 0] })
            .collect();
        let cam = Camera {
            fx: 1.0,
            fy: 1.0,
            cx: 0.0,
            cy: 0.0,
            k1: 0.0,
            k2: 0.0,
        };
        let gb = rasterize(
            &positions,
            &triangles,
            &cam,
            size,
            size,
            &RasterParams {
                near: 0.5,
                cull: Cull::None,
            },
        );
        let mut atlas = UvAtlas {
            size,
            texels: Vec::new(),
            triangle: Vec::new(),
            bary: Vec::new(),
        };
        for (i, (&t, &b)) in gb.triangle.iter().zip(&gb.bary).enumerate() {
            if t != NO_TRIANGLE {
                atlas.texels.push(i as u32);
                atlas.triangle.push(t);
                atlas.bary.push(b);
            }
        }
        atlas
    }

    pub fn len(&self) -> usize {
        self.texels.len()
    }

    pub fn is_empty(&self) -> bool {
        self.texels.is_empty()
    }
}

/// The visibility test of a texel.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LiftParams {
    /// A texel is seen when its depth is within this of the rendered depth (model units, mm).
    pub depth_tolerance: f32,
    /// ... and the cosine between its surface normal and the view ray is at least this.
    pub min_cos_view: f32,
    /// ... and, when above 0, every pixel within this many pixels of it shows the same surface
    /// ([`away_from_edges`]): a bilinear sample or a Sobel gradient taken at a silhouette mixes
    /// in the background or the surface behind.
    pub edge_margin: u32,
    /// The depth step (mm) between neighbouring pixels that counts as an edge.
    pub edge_depth_jump: f32,
}

/// The G-buffer of the model's camera-space mesh, back faces culled.
pub fn render_depth(
    model: &FaceModel,
    vertices: &[[f32; 3]],
    camera: &Camera,
    width: usize,
    height: usize,
) -> GBuffer {
    rasterize(
        vertices,
        &model.triangles,
        camera,
        width,
        height,
        &RasterParams {
            near: 1.0,
            cull: Cull::Back,
        },
    )
}

/// Whether a camera-space point projecting to `q` is the surface the G-buffer sees there.
pub fn depth_visible(gb: &GBuffer, q: [f32; 2], z: f32, tolerance: f32) -> bool {
    let (x, y) = (q[0].round(), q[1].round());
    if !(x >= 0.0 && y >= 0.0 && (x as usize) < gb.width && (y as usize) < gb.height) {
        return false;
    }
    let d = gb.depth[y as usize * gb.width + x as usize];
    d.is_finite() && z - d <= tolerance
}

/// Whether every pixel within `margin` of `q` (a square) is covered by the mesh at a depth
/// within `jump` of `z`: the point is not on or beside a silhouette or an occluding contour.
pub fn away_from_edges(gb: &GBuffer, q: [f32; 2], z: f32, margin: u32, jump: f32) -> bool {
    let m = margin as i64;
    let (x, y) = (q[0].round() as i64, q[1].round() as i64);
    if x < m || y < m || x + m >= gb.width as i64 || y + m >= gb.height as i64 {
        return false;
    }
    (y - m..=y + m).all(|yy| {
        let row = yy as usize * gb.width;
        (x - m..=x + m).all(|xx| {
            let d = gb.depth[row + xx as usize];
            d.is_finite() && (d - z).abs() <= jump
        })
    })
}

/// The visibility test of a surface point at camera depth `z` projecting to `q`: the surface the
/// G-buffer sees there and, with `edge_margin`, away from silhouettes and depth steps.
pub fn seen(gb: &GBuffer, q: [f32; 2], z: f32, params: &LiftParams) -> bool {
    depth_visible(gb, q, z, params.depth_tolerance)
        && (params.edge_margin == 0 || away_from_edges(gb, q, z, params.edge_margin, params.edge_depth_jump))
}

/// Where the frame shows every atlas texel: its pixel, or `None` when hidden (depth test),
/// grazing or back-facing, outside the frame, or on a vertex listed in `excluded`. The same
/// visibility serves grey lifting here and colour lifting in `facesynth profile`.
pub fn lift_pixels(
    atlas: &UvAtlas,
    model: &FaceModel,
    vertices: &[[f32; 3]],
    camera: &Camera,
    gbuffer: &GBuffer,
    params: &LiftParams,
    excluded: Option<&[bool]>,
) -> Vec<Option<[f32; 2]>> {
    (0..atlas.len())
        .map(|k| {
            let tri = model.triangles[atlas.triangle[k] as usize];
            if let Some(ex) = excluded {
                if tri.iter().any(|&v| ex[v as usize]) {
                    return None;
                }
            }
            let [a, b, c] = tri.map(|v| vertices[v as usize]);
            let w = atlas.bary[k];
            let p = [0, 1, 2].map(|i| w[0] * a[i] + w[1] * b[i] + w[2] * c[i]);
            // The outward normal faces the camera when it points against the view ray.
            let n = cross(sub(b, a), sub(c, a));
            let (nn, pn) = (dot(n, n).sqrt(), dot(p, p).sqrt());
            if nn <= 0.0 || pn <= 0.0 || -dot(n, p) / (nn * pn) < params.min_cos_view {
                return None;
            }
            let q = camera.project_checked(p)?;
            seen(gbuffer, q, p[2], params).then_some(q)
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A 12 x 10 buffer: a surface at depth 100 over columns 2..10, and a step to 130 from
    /// column 7 on.
    fn buffer() -> GBuffer {
        let mut gb = GBuffer::empty(12, 10);
        for y in 1..9 {
            for x in 2..10 {
                gb.depth[y * 12 + x] = if x >= 7 { 130.0 } else { 100.0 };
            }
        }
        gb
    }

    #[test]
    fn edges_are_the_background_and_depth_steps_within_the_margin() {
        let gb = buffer();
        // Column 4: two pixels from the background (column 1) and from the step (column 7).
        assert!(away_from_edges(&gb, [4.0, 4.0], 100.0, 2, 10.0));
        assert!(
            !away_from_edges(&gb, [3.0, 4.0], 100.0, 2, 10.0),
            "background at column 1"
        );
        assert!(
            !away_from_edges(&gb, [5.0, 4.0], 100.0, 2, 10.0),
            "step at column 7"
        );
        // A step smaller than the jump is the same surface.
        assert!(away_from_edges(&gb, [5.0, 4.0], 100.0, 2, 40.0));
        // Margin 0 is the pixel itself; rows 0 and 9 are background.
        assert!(away_from_edges(&gb, [3.0, 1.0], 100.0, 0, 10.0));
        assert!(!away_from_edges(&gb, [4.0, 1.0], 100.0, 1, 10.0));
        // The frame border counts as an edge.
        assert!(!away_from_edges(&gb, [0.4, 4.0], 100.0, 1, 10.0));
    }
}
