//! The z-buffered triangle rasteriser. Rows are split into bands drawn in parallel; inside a
//! band triangles are drawn in index order with a strict depth test, so the result does not
//! depend on the thread count.

use super::mesh::{cross, dot, sub};
use crate::face3d::Camera;
use rayon::prelude::*;

/// Marks a pixel that no triangle covers.
pub const NO_TRIANGLE: u32 = u32::MAX;

const BAND_ROWS: usize = 16;

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Cull {
    /// Draw both sides of every triangle.
    None,
    /// Skip triangles whose geometric normal points away from the camera.
    Back,
}

#[derive(Clone, Copy, Debug)]
pub struct RasterParams {
    /// Triangles with a vertex at `z <= near` are skipped (no clipping: faces stay far in front).
    pub near: f32,
    pub cull: Cull,
}

impl Default for RasterParams {
    fn default() -> Self {
        RasterParams {
            near: 1.0,
            cull: Cull::Back,
        }
    }
}

/// Per-pixel results of rasterisation: camera-space depth (`+inf` on the background), the
/// covering triangle and its perspective-correct barycentric weights.
#[derive(Clone, Debug)]
pub struct GBuffer {
    pub width: usize,
    pub height: usize,
    pub depth: Vec<f32>,
    pub triangle: Vec<u32>,
    pub bary: Vec<[f32; 3]>,
}

impl GBuffer {
    pub fn empty(width: usize, height: usize) -> Self {
        let n = width * height;
        GBuffer {
            width,
            height,
            depth: vec![f32::INFINITY; n],
            triangle: vec![NO_TRIANGLE; n],
            bary: vec![[0.0; 3]; n],
        }
    }

    pub fn covered(&self, x: usize, y: usize) -> bool {
        self.triangle[y * self.width + x] != NO_TRIANGLE
    }
}

/// The depth plane of a rasterisation alone ([`rasterize_depth`]): what the visibility tests
/// read, without the triangle ids and barycentrics that take four fifths of a G-buffer's bytes.
#[derive(Clone, Debug)]
pub struct DepthBuffer {
    pub width: usize,
    pub height: usize,
    pub depth: Vec<f32>,
}

/// Per-pixel camera-space depth, `+inf` where nothing is drawn: a [`GBuffer`] or a
/// [`DepthBuffer`], for code that only tests depth.
pub trait DepthImage {
    fn size(&self) -> (usize, usize);
    /// Row-major, `width * height` values.
    fn depths(&self) -> &[f32];
}

impl DepthImage for GBuffer {
    fn size(&self) -> (usize, usize) {
        (self.width, self.height)
    }
    fn depths(&self) -> &[f32] {
        &self.depth
    }
}

impl DepthImage for DepthBuffer {
    fn size(&self) -> (usize, usize) {
        (self.width, self.height)
    }
    fn depths(&self) -> &[f32] {
        &self.depth
    }
}

/// A triangle after projection, with its vertices ordered so the screen-space area is positive.
struct Setup {
    p: [[f32; 2]; 3],
    inv_z: [f32; 3],
    /// Original vertex slot of each ordered vertex (to report barycentrics in mesh order).
    slot: [usize; 3],
    inv_area: f32,
    owns: [bool; 3],
    rows: (usize, usize),
    cols: (usize, usize),
}

fn edge(a: [f32; 2], b: [f32; 2], p: [f32; 2]) -> f32 {
    (b[0] - a[0]) * (p[1] - a[1]) - (b[1] - a[1]) * (p[0] - a[0])
}

/// Top-left rule: a pixel centre lying exactly on an edge belongs to the triangle whose
/// inward edge normal points to +x (or +y when the edge is horizontal), so two triangles
/// sharing an edge never both draw it and never both miss it.
fn owns_edge(a: [f32; 2], b: [f32; 2]) -> bool {
    let n = [-(b[1] - a[1]), b[0] - a[0]];
    n[0] > 0.0 || (n[0] == 0.0 && n[1] > 0.0)
}

fn setup(
    tri: [u32; 3],
    cam_pos: &[[f32; 3]],
    screen: &[Option<[f32; 2]>],
    params: &RasterParams,
    width: usize,
    height: usize,
) -> Option<Setup> {
    let v = tri.map(|i| cam_pos[i as usize]);
    if v.iter().any(|q| q[2] <= params.near || !q[2].is_finite()) {
        return None;
    }
    if params.cull == Cull::Back {
        let n = cross(sub(v[1], v[0]), sub(v[2], v[0]));
        // The camera sits at the origin: a front face has its normal towards -v0.
        if dot(n, v[0]) >= 0.0 {
            return None;
        }
    }
    let mut p = [[0.0f32; 2]; 3];
    for k in 0..3 {
        p[k] = screen[tri[k] as usize]?;
    }
    let mut slot = [0, 1, 2];
    let mut area = edge(p[0], p[1], p[2]);
    if area == 0.0 || !area.is_finite() {
        return None;
    }
    if area < 0.0 {
        p.swap(1, 2);
        slot.swap(1, 2);
        area = -area;
    }
    let inv_z = slot.map(|s| 1.0 / v[s][2]);
    let xmin = p.iter().map(|q| q[0]).fold(f32::INFINITY, f32::min);
    let xmax = p.iter().map(|q| q[0]).fold(f32::NEG_INFINITY, f32::max);
    let ymin = p.iter().map(|q| q[1]).fold(f32::INFINITY, f32::min);
    let ymax = p.iter().map(|q| q[1]).fold(f32::NEG_INFINITY, f32::max);
    if xmax < 0.0 || ymax < 0.0 || xmin > (width - 1) as f32 || ymin > (height - 1) as f32 {
        return None;
    }
    let c0 = xmin.max(0.0).ceil() as usize;
    let c1 = (xmax.min((width - 1) as f32).floor() as usize).min(width - 1);
    let r0 = ymin.max(0.0).ceil() as usize;
    let r1 = (ymax.min((height - 1) as f32).floor() as usize).min(height - 1);
    if c0 > c1 || r0 > r1 {
        return None;
    }
    Some(Setup {
        owns: [
            owns_edge(p[1], p[2]),
            owns_edge(p[2], p[0]),
            owns_edge(p[0], p[1]),
        ],
        p,
        inv_z,
        slot,
        inv_area: 1.0 / area,
        rows: (r0, r1),
        cols: (c0, c1),
    })
}

/// Rasterises the triangles over `positions` (camera space) into a `width x height` G-buffer.
/// `GBuffer::triangle` holds indices into `triangles`.
pub fn rasterize(
    positions: &[[f32; 3]],
    triangles: &[[u32; 3]],
    cam: &Camera,
    width: usize,
    height: usize,
    params: &RasterParams,
) -> GBuffer {
    let mut gb = GBuffer::empty(width, height);
    let ids = Some((&mut gb.triangle[..], &mut gb.bary[..]));
    draw_all(
        positions,
        triangles,
        cam,
        width,
        height,
        params,
        &mut gb.depth,
        ids,
    );
    gb
}

/// [`rasterize`]'s depth plane alone, equal to its `depth` value for value: the same triangles
/// win every pixel, only the ids and barycentrics are not written.
pub fn rasterize_depth(
    positions: &[[f32; 3]],
    triangles: &[[u32; 3]],
    cam: &Camera,
    width: usize,
    height: usize,
    params: &RasterParams,
) -> DepthBuffer {
    let mut depth = vec![f32::INFINITY; width * height];
    draw_all(positions, triangles, cam, width, height, params, &mut depth, None);
    DepthBuffer { width, height, depth }
}

/// Per-pixel triangle ids and barycentrics, written beside the depth when asked for.
type Ids<'a> = Option<(&'a mut [u32], &'a mut [[f32; 3]])>;

#[allow(clippy::too_many_arguments)]
fn draw_all(
    positions: &[[f32; 3]],
    triangles: &[[u32; 3]],
    cam: &Camera,
    width: usize,
    height: usize,
    params: &RasterParams,
    depth: &mut [f32],
    ids: Ids,
) {
    if width == 0 || height == 0 {
        return;
    }
    let screen: Vec<Option<[f32; 2]>> = positions.iter().map(|&q| cam.project_checked(q)).collect();
    let setups: Vec<Option<Setup>> = triangles
        .iter()
        .map(|&t| setup(t, positions, &screen, params, width, height))
        .collect();
    let n_bands = height.div_ceil(BAND_ROWS);
    let mut bins: Vec<Vec<u32>> = vec![Vec::new(); n_bands];
    for (i, s) in setups.iter().enumerate() {
        if let Some(s) = s {
            for bin in &mut bins[s.rows.0 / BAND_ROWS..=s.rows.1 / BAND_ROWS] {
                bin.push(i as u32);
            }
        }
    }
    let band_len = BAND_ROWS * width;
    let band = |band: usize, depth: &mut [f32], mut ids: Ids, bin: &[u32]| {
        let row0 = band * BAND_ROWS;
        let row1 = (row0 + BAND_ROWS).min(height) - 1;
        for &ti in bin {
            if let Some(s) = &setups[ti as usize] {
                draw(
                    s,
                    ti,
                    row0,
                    row1,
                    width,
                    depth,
                    ids.as_mut().map(|(t, b)| (&mut **t, &mut **b)),
                );
            }
        }
    };
    match ids {
        Some((tri, bary)) => depth
            .par_chunks_mut(band_len)
            .zip(tri.par_chunks_mut(band_len))
            .zip(bary.par_chunks_mut(band_len))
            .zip(bins.par_iter())
            .enumerate()
            .for_each(|(b, (((depth, tri), bary), bin))| band(b, depth, Some((tri, bary)), bin)),
        None => depth
            .par_chunks_mut(band_len)
            .zip(bins.par_iter())
            .enumerate()
            .for_each(|(b, (depth, bin))| band(b, depth, None, bin)),
    }
}

#[allow(clippy::too_many_arguments)]
fn draw(s: &Setup, ti: u32, row0: usize, row1: usize, width: usize, depth: &mut [f32], mut ids: Ids) {
    let (ra, rb) = (s.rows.0.max(row0), s.rows.1.min(row1));
    if ra > rb {
        return;
    }
    let inside = |e: f32, own: bool| e > 0.0 || (e == 0.0 && own);
    for y in ra..=rb {
        let py = y as f32;
        for x in s.cols.0..=s.cols.1 {
            let q = [x as f32, py];
            let e0 = edge(s.p[1], s.p[2], q);
            let e1 = edge(s.p[2], s.p[0], q);
            let e2 = edge(s.p[0], s.p[1], q);
            if !(inside(e0, s.owns[0]) && inside(e1, s.owns[1]) && inside(e2, s.owns[2])) {
                continue;
            }
            let w = [e0 * s.inv_area, e1 * s.inv_area, e2 * s.inv_area];
            // 1/z is affine in screen space, z itself is not: interpolate 1/z, then divide.
            let iz = w[0] * s.inv_z[0] + w[1] * s.inv_z[1] + w[2] * s.inv_z[2];
            if iz <= 0.0 {
                continue;
            }
            let z = 1.0 / iz;
            let idx = (y - row0) * width + x;
            if z < depth[idx] {
                depth[idx] = z;
                if let Some((tri, bary)) = ids.as_mut() {
                    tri[idx] = ti;
                    let mut b = [0.0f32; 3];
                    for k in 0..3 {
                        b[s.slot[k]] = w[k] * s.inv_z[k] * z;
                    }
                    bary[idx] = b;
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    struct Mesh {
        positions: Vec<[f32; 3]>,
        triangles: Vec<[u32; 3]>,
    }

    fn mesh(positions: Vec<[f32; 3]>, triangles: Vec<[u32; 3]>) -> Mesh {
        Mesh { positions, triangles }
    }

    fn rasterize(m: &Mesh, cam: &Camera, w: usize, h: usize, p: &RasterParams) -> GBuffer {
        super::rasterize(&m.positions, &m.triangles, cam, w, h, p)
    }

    /// A camera with focal length = depth maps camera-space units 1:1 onto pixels at that depth.
    fn unit_cam(z: f32) -> Camera {
        Camera {
            fx: z,
            fy: z,
            cx: 0.0,
            cy: 0.0,
            k1: 0.0,
            k2: 0.0,
        }
    }

    #[test]
    fn the_depth_only_raster_is_the_g_buffers_depth_plane() {
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(11);
        // Overlapping random triangles at random depths, both windings, some off the frame.
        let positions: Vec<[f32; 3]> = (0..300)
            .map(|_| {
                let z = rng.gen_range(50.0..150.0f32);
                [
                    rng.gen_range(-10.0..70.0f32) * z / 100.0,
                    rng.gen_range(-10.0..50.0f32) * z / 100.0,
                    z,
                ]
            })
            .collect();
        let triangles: Vec<[u32; 3]> = (0..100).map(|i| [3 * i, 3 * i + 1, 3 * i + 2]).collect();
        for cull in [Cull::None, Cull::Back] {
            let p = RasterParams { near: 1.0, cull };
            let gb = super::rasterize(&positions, &triangles, &unit_cam(100.0), 64, 48, &p);
            let d = super::rasterize_depth(&positions, &triangles, &unit_cam(100.0), 64, 48, &p);
            assert_eq!((d.width, d.height), (64, 48));
            let same = gb
                .depth
                .iter()
                .zip(&d.depth)
                .all(|(a, b)| a.to_bits() == b.to_bits());
            assert!(same, "{cull:?}");
            let covered = gb.triangle.iter().filter(|&&t| t != NO_TRIANGLE).count();
            assert!(covered > 1000, "{covered} covered pixels");
        }
    }

    #[test]
    fn square_at_known_depth_covers_exactly_its_pixels() {
        let z = 100.0;
        // Corners at pixel centres (2,3) and (10,8): the top-left rule covers x in 2..10, y in 3..8.
        let m = mesh(
            vec![[2.0, 3.0, z], [10.0, 3.0, z], [10.0, 8.0, z], [2.0, 8.0, z]],
            vec![[0, 1, 2], [0, 2, 3]],
        );
        let gb = rasterize(
            &m,
            &unit_cam(z),
            16,
            12,
            &RasterParams {
                near: 1.0,
                cull: Cull::None,
            },
        );
        for y in 0..12 {
            for x in 0..16 {
                let want = (2..10).contains(&x) && (3..8).contains(&y);
                assert_eq!(gb.covered(x, y), want, "pixel ({x}, {y})");
                let d = gb.depth[y * 16 + x];
                if want {
                    assert!((d - z).abs() < 1e-4, "depth {d} at ({x}, {y})");
                } else {
                    assert!(d.is_infinite());
                }
            }
        }
    }

    #[test]
    fn single_triangle_coverage_matches_a_brute_force_inside_test() {
        let z = 50.0;
        let v = [[1.3, 0.7, z], [13.6, 4.2, z], [4.1, 11.9, z]];
        let m = mesh(v.to_vec(), vec![[0, 1, 2]]);
        let gb = rasterize(
            &m,
            &unit_cam(z),
            16,
            16,
            &RasterParams {
                near: 1.0,
                cull: Cull::None,
            },
        );
        let mut count = 0;
        for y in 0..16 {
            for x in 0..16 {
                let q = [x as f32, y as f32];
                let a = [v[0][0], v[0][1]];
                let b = [v[1][0], v[1][1]];
                let c = [v[2][0], v[2][1]];
                let s = [edge(a, b, q), edge(b, c, q), edge(c, a, q)];
                let inside = s.iter().all(|&e| e > 0.0) || s.iter().all(|&e| e < 0.0);
                assert_eq!(gb.covered(x, y), inside, "pixel ({x}, {y})");
                count += inside as usize;
            }
        }
        assert!(count > 40);
    }

    #[test]
    fn perspective_correct_depth_on_a_tilted_plane() {
        // Plane z = 100 + 0.5 x through a real pinhole; depth at each pixel must satisfy the plane.
        let cam = Camera::pinhole(80.0, 64, 64);
        let corners = [[-40.0f32, -40.0], [40.0, -40.0], [40.0, 40.0], [-40.0, 40.0]];
        let pos: Vec<[f32; 3]> = corners.iter().map(|c| [c[0], c[1], 100.0 + 0.5 * c[0]]).collect();
        let m = mesh(pos, vec![[0, 1, 2], [0, 2, 3]]);
        let gb = rasterize(
            &m,
            &cam,
            64,
            64,
            &RasterParams {
                near: 1.0,
                cull: Cull::None,
            },
        );
        let mut checked = 0;
        for y in 0..64 {
            for x in 0..64 {
                let d = gb.depth[y * 64 + x];
                if d.is_finite() {
                    // Back-project the pixel ray at depth d and check it lies on the plane.
                    let xc = (x as f32 - cam.cx) / cam.fx * d;
                    assert!((d - (100.0 + 0.5 * xc)).abs() < 1e-2, "pixel ({x},{y})");
                    checked += 1;
                }
            }
        }
        assert!(checked > 1000);
    }

    #[test]
    fn nearer_triangle_wins_and_back_faces_are_culled() {
        let z_far = 200.0;
        let z_near = 100.0;
        let cam = Camera::pinhole(100.0, 32, 32);
        // Far square facing the camera (counter-clockwise seen from the camera in y-down space).
        let s = |z: f32, h: f32| vec![[-h, -h, z], [-h, h, z], [h, h, z], [h, -h, z]];
        let mut pos = s(z_far, 20.0);
        pos.extend(s(z_near, 3.0));
        let front = vec![[0, 1, 2], [0, 2, 3], [4, 5, 6], [4, 6, 7]];
        let m = mesh(pos.clone(), front);
        let gb = rasterize(&m, &cam, 32, 32, &RasterParams::default());
        let centre = 16 * 32 + 16;
        assert!((gb.depth[centre] - z_near).abs() < 1e-3);
        assert!((gb.depth[8 * 32 + 8] - z_far).abs() < 1e-2);
        // Reversed winding: every triangle faces away and is culled.
        let back = vec![[0, 2, 1], [0, 3, 2], [4, 6, 5], [4, 7, 6]];
        let gb = rasterize(&mesh(pos, back), &cam, 32, 32, &RasterParams::default());
        assert!(gb.triangle.iter().all(|&t| t == NO_TRIANGLE));
    }

    #[test]
    fn triangles_crossing_the_near_plane_are_skipped() {
        let cam = Camera::pinhole(100.0, 32, 32);
        let m = mesh(
            vec![[-10.0, -10.0, 0.5], [10.0, -10.0, 50.0], [0.0, 10.0, 50.0]],
            vec![[0, 1, 2]],
        );
        let gb = rasterize(
            &m,
            &cam,
            32,
            32,
            &RasterParams {
                near: 1.0,
                cull: Cull::None,
            },
        );
        assert!(gb.depth.iter().all(|d| d.is_infinite()));
    }

    #[test]
    fn barycentrics_reproduce_the_surface_point() {
        let cam = Camera::pinhole(120.0, 48, 48);
        let v = vec![[-30.0, -25.0, 90.0], [35.0, -10.0, 140.0], [-5.0, 30.0, 110.0]];
        let m = mesh(v.clone(), vec![[0, 1, 2]]);
        let gb = rasterize(
            &m,
            &cam,
            48,
            48,
            &RasterParams {
                near: 1.0,
                cull: Cull::None,
            },
        );
        let mut n = 0;
        for y in 0..48 {
            for x in 0..48 {
                let i = y * 48 + x;
                if gb.triangle[i] == NO_TRIANGLE {
                    continue;
                }
                let b = gb.bary[i];
                let p: Vec<f32> = (0..3)
                    .map(|k| b[0] * v[0][k] + b[1] * v[1][k] + b[2] * v[2][k])
                    .collect();
                let q = cam.project_checked([p[0], p[1], p[2]]).unwrap_or([f32::NAN; 2]);
                assert!((q[0] - x as f32).abs() < 1e-2 && (q[1] - y as f32).abs() < 1e-2);
                assert!((p[2] - gb.depth[i]).abs() < 1e-2);
                n += 1;
            }
        }
        assert!(n > 200);
    }
}
