//! The model's UV chart as a texel atlas and the per-texel visibility of a view: the shared
//! geometry of texture lifting, used by the dense tracker's grey texture
//! (`runtime::dense::texture`) and by `facesynth profile`'s colour texture.

use super::{
    cross, dot, rasterize, rasterize_depth, sub, Cull, DepthBuffer, DepthImage, GBuffer, RasterParams,
    NO_TRIANGLE,
};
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

    /// The texels whose flag in `keep` (one per texel, in atlas order) is set, in atlas order.
    pub fn retain(&self, keep: &[bool]) -> UvAtlas {
        let mut out = UvAtlas {
            size: self.size,
            texels: Vec::new(),
            triangle: Vec::new(),
            bary: Vec::new(),
        };
        for k in (0..self.len()).filter(|&k| keep[k]) {
            out.texels.push(self.texels[k]);
            out.triangle.push(self.triangle[k]);
            out.bary.push(self.bary[k]);
        }
        out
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

/// The rasterisation the visibility tests read: back faces culled, near plane at 1 mm.
const VIEW_RASTER: RasterParams = RasterParams {
    near: 1.0,
    cull: Cull::Back,
};

/// The G-buffer of the model's camera-space mesh, back faces culled.
pub fn render_gbuffer(
    model: &FaceModel,
    vertices: &[[f32; 3]],
    camera: &Camera,
    width: usize,
    height: usize,
) -> GBuffer {
    rasterize(vertices, &model.triangles, camera, width, height, &VIEW_RASTER)
}

/// [`render_gbuffer`]'s depth alone (equal to its depth plane): for the visibility tests.
pub fn render_depth(
    model: &FaceModel,
    vertices: &[[f32; 3]],
    camera: &Camera,
    width: usize,
    height: usize,
) -> DepthBuffer {
    rasterize_depth(vertices, &model.triangles, camera, width, height, &VIEW_RASTER)
}

/// `x.round()` as a pixel index below `n` (`None` outside), without libm's `roundf`: for
/// `x > -0.5` the rounded value is the truncation plus one when the fraction (exact in f32)
/// reaches one half, which is `round`'s ties-away rule.
fn nearest_index(x: f32, n: usize) -> Option<usize> {
    if !(x > -0.5 && x < n as f32) {
        return None;
    }
    // `x < n` fits an i32 for any image size; its conversion is one instruction, a u64's is not.
    let i = if x < 0.0 {
        0
    } else {
        let t = x as i32;
        t + i32::from(x - t as f32 >= 0.5)
    };
    ((i as usize) < n).then_some(i as usize)
}

/// Whether a camera-space point projecting to `q` is the surface the G-buffer sees there.
pub fn depth_visible(gb: &(impl DepthImage + ?Sized), q: [f32; 2], z: f32, tolerance: f32) -> bool {
    let (width, height) = gb.size();
    let (Some(x), Some(y)) = (nearest_index(q[0], width), nearest_index(q[1], height)) else {
        return false;
    };
    let d = gb.depths()[y * width + x];
    d.is_finite() && z - d <= tolerance
}

/// Whether every pixel within `margin` of `q` (a square) is covered by the mesh at a depth
/// within `jump` of `z`: the point is not on or beside a silhouette or an occluding contour.
pub fn away_from_edges(gb: &(impl DepthImage + ?Sized), q: [f32; 2], z: f32, margin: u32, jump: f32) -> bool {
    let ((width, height), depth) = (gb.size(), gb.depths());
    let (Some(x), Some(y)) = (nearest_index(q[0], width), nearest_index(q[1], height)) else {
        return false;
    };
    let m = margin as usize;
    if x < m || y < m || x + m >= width || y + m >= height {
        return false;
    }
    (y - m..=y + m).all(|yy| {
        let row = yy * width;
        depth[row + x - m..=row + x + m]
            .iter()
            .all(|&d| d.is_finite() && (d - z).abs() <= jump)
    })
}

/// The visibility test of a surface point at camera depth `z` projecting to `q`: the surface the
/// G-buffer sees there and, with `edge_margin`, away from silhouettes and depth steps.
pub fn seen(gb: &(impl DepthImage + ?Sized), q: [f32; 2], z: f32, params: &LiftParams) -> bool {
    depth_visible(gb, q, z, params.depth_tolerance)
        && (params.edge_margin == 0 || away_from_edges(gb, q, z, params.edge_margin, params.edge_depth_jump))
}

/// [`seen`] for many points of one G-buffer: the lowest and highest depth of every pixel's
/// `edge_margin` square are found once (two separable passes over the covered box), so the edge
/// test of a point is two reads instead of `(2 m + 1)^2`. Every pixel's depth `d` passes
/// `|d - z| <= jump` exactly when the square's maximum passes `max - z <= jump` and its minimum
/// `z - min <= jump` (a rounded difference is monotone in `d`): the answers equal [`seen`]'s.
pub struct Visibility<'a> {
    width: usize,
    height: usize,
    depth: &'a [f32],
    params: LiftParams,
    /// The covered box `[x0, y0, x1, y1)` and its per-pixel square minimum and maximum
    /// (`+inf` where the square meets the background).
    bounds: [usize; 4],
    low: Vec<f32>,
    high: Vec<f32>,
    /// No tables: each point reads its square ([`seen`]), cheaper for few points.
    direct: bool,
}

impl DepthImage for Visibility<'_> {
    fn size(&self) -> (usize, usize) {
        (self.width, self.height)
    }
    fn depths(&self) -> &[f32] {
        self.depth
    }
}

impl<'a> Visibility<'a> {
    /// For `points` tests: the tables when they cost less than reading every point's square
    /// (the tables read the frame once and the covered box a few times over).
    pub fn for_points(
        gb: &'a (impl DepthImage + ?Sized),
        params: &LiftParams,
        points: usize,
    ) -> Visibility<'a> {
        let ((w, h), side) = (gb.size(), 2 * params.edge_margin as usize + 1);
        if points * side * side < w * h {
            return Visibility {
                direct: true,
                ..Visibility::untabled(gb, params)
            };
        }
        Visibility::new(gb, params)
    }

    /// The view of `gb` without tables (they are filled by [`Self::new`]).
    fn untabled(gb: &'a (impl DepthImage + ?Sized), params: &LiftParams) -> Visibility<'a> {
        let ((width, height), depth) = (gb.size(), gb.depths());
        Visibility {
            width,
            height,
            depth,
            params: *params,
            bounds: [0; 4],
            low: Vec::new(),
            high: Vec::new(),
            direct: false,
        }
    }

    pub fn new(gb: &'a (impl DepthImage + ?Sized), params: &LiftParams) -> Visibility<'a> {
        let mut v = Visibility::untabled(gb, params);
        let (w, h, depth) = (v.width, v.height, v.depth);
        if params.edge_margin == 0 {
            return v;
        }
        let rows: Vec<usize> = (0..h)
            .filter(|&y| depth[y * w..(y + 1) * w].iter().any(|d| d.is_finite()))
            .collect();
        let (Some(&y0), Some(&y1)) = (rows.first(), rows.last()) else {
            return v;
        };
        let (mut x0, mut x1) = (w, 0);
        for &y in &rows {
            let row = &depth[y * w..(y + 1) * w];
            if let Some(a) = row.iter().position(|d| d.is_finite()) {
                x0 = x0.min(a);
            }
            if let Some(b) = row.iter().rposition(|d| d.is_finite()) {
                x1 = x1.max(b + 1);
            }
        }
        let (x1, y1) = (x1, y1 + 1);
        let m = params.edge_margin as usize;
        // The box padded by the margin, the background (and any non-finite depth) as +inf.
        let (pw, ph) = (x1 - x0 + 2 * m, y1 - y0 + 2 * m);
        let depth_at = |px: usize, py: usize| -> f32 {
            let (x, y) = (px as i64 + x0 as i64 - m as i64, py as i64 + y0 as i64 - m as i64);
            if x < 0 || y < 0 || x >= w as i64 || y >= h as i64 {
                return f32::INFINITY;
            }
            let d = depth[y as usize * w + x as usize];
            if d.is_finite() {
                d
            } else {
                f32::INFINITY
            }
        };
        // Horizontal pass: rows of the padded box, columns of the box; then the vertical pass.
        // Each is one min / max per offset over a whole line, so the loops vectorise.
        let (bw, bh) = (x1 - x0, y1 - y0);
        let mut row_low = vec![f32::INFINITY; ph * bw];
        let mut row_high = vec![f32::NEG_INFINITY; ph * bw];
        let mut line = vec![0.0f32; pw];
        for py in 0..ph {
            for (px, l) in line.iter_mut().enumerate() {
                *l = depth_at(px, py);
            }
            let (lo, hi) = (
                &mut row_low[py * bw..(py + 1) * bw],
                &mut row_high[py * bw..(py + 1) * bw],
            );
            for k in 0..=2 * m {
                for ((l, h), &d) in lo.iter_mut().zip(hi.iter_mut()).zip(&line[k..k + bw]) {
                    *l = l.min(d);
                    *h = h.max(d);
                }
            }
        }
        let mut low = vec![f32::INFINITY; bh * bw];
        let mut high = vec![f32::NEG_INFINITY; bh * bw];
        for y in 0..bh {
            let (lo, hi) = (&mut low[y * bw..(y + 1) * bw], &mut high[y * bw..(y + 1) * bw]);
            for py in y..=y + 2 * m {
                let src = py * bw..(py + 1) * bw;
                for ((l, h), (&a, &b)) in lo
                    .iter_mut()
                    .zip(hi.iter_mut())
                    .zip(row_low[src.clone()].iter().zip(&row_high[src]))
                {
                    *l = l.min(a);
                    *h = h.max(b);
                }
            }
        }
        v.bounds = [x0, y0, x1, y1];
        v.low = low;
        v.high = high;
        v
    }

    /// [`seen`] of the point at depth `z` projecting to `q`.
    pub fn seen(&self, q: [f32; 2], z: f32) -> bool {
        if self.direct {
            return seen(self, q, z, &self.params);
        }
        let (w, h) = (self.width, self.height);
        let (Some(x), Some(y)) = (nearest_index(q[0], w), nearest_index(q[1], h)) else {
            return false;
        };
        let d = self.depth[y * w + x];
        if !(d.is_finite() && z - d <= self.params.depth_tolerance) {
            return false;
        }
        if self.params.edge_margin == 0 {
            return true;
        }
        let m = self.params.edge_margin as usize;
        if x < m || y < m || x + m >= w || y + m >= h {
            return false;
        }
        let [x0, y0, x1, y1] = self.bounds;
        if x < x0 || y < y0 || x >= x1 || y >= y1 {
            return false;
        }
        let i = (y - y0) * (x1 - x0) + (x - x0);
        let jump = self.params.edge_depth_jump;
        self.high[i] - z <= jump && z - self.low[i] <= jump
    }
}

/// Calls `f(k, pixel, model triangle, barycentric weights)` for every atlas texel `k` the frame
/// shows, in atlas order: not hidden (depth test), grazing or back-facing, outside the frame, or
/// on a vertex listed in `excluded`. The same visibility serves grey lifting in the dense tracker
/// and colour lifting in `facesynth profile`, and each caller samples its texel in the same pass.
#[allow(clippy::too_many_arguments)]
pub fn for_each_seen(
    atlas: &UvAtlas,
    model: &FaceModel,
    vertices: &[[f32; 3]],
    camera: &Camera,
    gbuffer: &(impl DepthImage + ?Sized),
    params: &LiftParams,
    excluded: Option<&[bool]>,
    mut f: impl FnMut(usize, [f32; 2], [u32; 3], [f32; 3]),
) {
    let visibility = Visibility::for_points(gbuffer, params, atlas.len());
    // Texels come in runs on one triangle (the atlas is row-major in UV): its corners and
    // normal are found once per run.
    let mut last = u32::MAX;
    let mut tri = [0u32; 3];
    let mut corners = [[0.0f32; 3]; 3];
    let (mut n, mut nn, mut skip) = ([0.0f32; 3], 0.0f32, false);
    for (k, (&t, &w)) in atlas.triangle.iter().zip(&atlas.bary).enumerate() {
        if t != last {
            last = t;
            tri = model.triangles[t as usize];
            skip = excluded.is_some_and(|ex| tri.iter().any(|&v| ex[v as usize]));
            corners = tri.map(|v| vertices[v as usize]);
            let [a, b, c] = corners;
            n = cross(sub(b, a), sub(c, a));
            nn = dot(n, n).sqrt();
        }
        if skip {
            continue;
        }
        let [a, b, c] = corners;
        let p = [0, 1, 2].map(|i| w[0] * a[i] + w[1] * b[i] + w[2] * c[i]);
        // The outward normal faces the camera when it points against the view ray.
        let pn = dot(p, p).sqrt();
        if nn <= 0.0 || pn <= 0.0 || -dot(n, p) / (nn * pn) < params.min_cos_view {
            continue;
        }
        if let Some(q) = camera.project_checked(p).filter(|&q| visibility.seen(q, p[2])) {
            f(k, q, tri, w);
        }
    }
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

    #[test]
    fn nearest_index_is_round() {
        let xs = [
            -0.6f32,
            -0.5,
            -0.49999997,
            -0.2,
            -0.0,
            0.0,
            0.2,
            0.49999997,
            0.5,
            0.50000006,
            1.5,
            2.5,
            3.4999998,
            11.5,
            11.49,
            12.0,
            f32::NAN,
            f32::INFINITY,
            f32::NEG_INFINITY,
            1.0e9,
        ];
        for &x in &xs {
            let r = x.round();
            let want = (r >= 0.0 && (r as usize) < 12).then_some(r as usize);
            assert_eq!(nearest_index(x, 12), want, "{x}");
        }
    }

    #[test]
    fn the_precomputed_edge_test_equals_the_direct_one() {
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        let (w, h) = (40, 30);
        let mut gb = GBuffer::empty(w, h);
        // A surface with depth steps and holes over part of the frame, touching its border.
        for y in 0..22 {
            for x in 5..40 {
                if rng.gen_bool(0.03) {
                    continue;
                }
                gb.depth[y * w + x] = 100.0 + if x > 20 { 15.0 } else { 0.0 } + rng.gen_range(0.0..4.0f32);
            }
        }
        for margin in 0..4 {
            let params = LiftParams {
                depth_tolerance: 2.0,
                min_cos_view: 0.0,
                edge_margin: margin,
                edge_depth_jump: 10.0,
            };
            let vis = Visibility::new(&gb, &params);
            // One point: reads its square, no tables.
            let direct = Visibility::for_points(&gb, &params, 1);
            assert!(direct.direct && !vis.direct);
            let (mut agree, mut passed) = (0, 0);
            for _ in 0..20_000 {
                let q = [rng.gen_range(-2.0..42.0f32), rng.gen_range(-2.0..32.0f32)];
                let z = rng.gen_range(95.0..125.0f32);
                let want = seen(&gb, q, z, &params);
                assert_eq!(vis.seen(q, z), want, "margin {margin} at {q:?}, z {z}");
                assert_eq!(direct.seen(q, z), want, "direct, margin {margin} at {q:?}, z {z}");
                agree += 1;
                passed += usize::from(want);
            }
            // Both outcomes occur, so the comparison tested something.
            assert!(
                passed > 200 && passed < agree - 200,
                "margin {margin}: {passed} of {agree}"
            );
        }
        let empty = GBuffer::empty(8, 8);
        let params = LiftParams {
            depth_tolerance: 2.0,
            min_cos_view: 0.0,
            edge_margin: 2,
            edge_depth_jump: 10.0,
        };
        assert!(!Visibility::new(&empty, &params).seen([4.0, 4.0], 100.0));
    }
}
