//! The part of the face model the dense stage works on, derived from the model alone: the
//! frontal skin surface (the thesis tracks 5,760 frontal vertices, Sec. 4.2.4), without the
//! eyeballs and the mouth interior, which the model's surface does not describe (Sec. 4.2.2).
//!
//! A vertex belongs to the region when, on the mean face seen frontally from far away, it is
//! visible (depth test), inside the landmark hull raised by a forehead margin, and outside the
//! dilated eye and inner-mouth landmark polygons. The eyes and the mouth interior are masked
//! out (not modelled by representative textures).

use crate::face3d::{Camera, FaceModel};
use crate::render::{rasterize, Cull, RasterParams};

/// Landmarks (0-based iBUG) outlining the eyes and the inner lips.
const RIGHT_EYE: [usize; 6] = [36, 37, 38, 39, 40, 41];
const LEFT_EYE: [usize; 6] = [42, 43, 44, 45, 46, 47];
const INNER_MOUTH: [usize; 8] = [60, 61, 62, 63, 64, 65, 66, 67];
/// Eye and mouth openings grow by this share about their centre (lids and lip edges).
const OPENING_DILATION: f32 = 1.3;
/// Minimum height of an opening, share of its width: the mouth opens when the person talks.
const MOUTH_MIN_HEIGHT: f32 = 0.45;
const EYE_MIN_HEIGHT: f32 = 0.5;
/// The forehead margin above the brows, as a share of the brow-to-chin height.
const FOREHEAD: f32 = 0.18;

/// Which vertices and triangles the dense stage uses.
#[derive(Clone, Debug)]
pub struct FaceRegion {
    /// Per vertex: on the frontal skin surface.
    pub vertex: Vec<bool>,
    /// Per triangle: all three vertices in the region (textured and rendered).
    pub triangle: Vec<bool>,
    /// The region's vertices, at most `max_vertices`, evenly thinned: the photometric solve's.
    pub tracked: Vec<usize>,
}

fn inside(poly: &[[f32; 2]], q: [f32; 2]) -> bool {
    let mut c = false;
    let n = poly.len();
    for i in 0..n {
        let (a, b) = (poly[i], poly[(i + n - 1) % n]);
        if (a[1] > q[1]) != (b[1] > q[1]) && q[0] < (b[0] - a[0]) * (q[1] - a[1]) / (b[1] - a[1]) + a[0] {
            c = !c;
        }
    }
    c
}

/// An axis-aligned ellipse around a landmark polygon: its bounding box grown by `dilation`,
/// at least `min_height_share` of its width tall (a closed neutral mouth has a polygon of zero
/// height, but the slit opens when the person talks).
#[derive(Clone, Copy, Debug)]
struct Opening {
    centre: [f32; 2],
    radii: [f32; 2],
}

impl Opening {
    fn around(poly: &[[f32; 2]], dilation: f32, min_height_share: f32) -> Opening {
        let (mut lo, mut hi) = ([f32::INFINITY; 2], [f32::NEG_INFINITY; 2]);
        for p in poly {
            for k in 0..2 {
                lo[k] = lo[k].min(p[k]);
                hi[k] = hi[k].max(p[k]);
            }
        }
        let w = hi[0] - lo[0];
        let h = (hi[1] - lo[1]).max(min_height_share * w);
        Opening {
            centre: [0.5 * (lo[0] + hi[0]), 0.5 * (lo[1] + hi[1])],
            radii: [0.5 * w * dilation, 0.5 * h * dilation],
        }
    }

    fn contains(&self, q: [f32; 2]) -> bool {
        let dx = (q[0] - self.centre[0]) / self.radii[0];
        let dy = (q[1] - self.centre[1]) / self.radii[1];
        dx * dx + dy * dy <= 1.0
    }
}

fn convex_hull_polygon(points: &[[f32; 2]]) -> Vec<[f32; 2]> {
    crate::face3d::convex_hull(points)
        .into_iter()
        .map(|i| points[i])
        .collect()
}

impl FaceRegion {
    /// The region of `model` for the person `identity` (the model's mean identity when empty).
    pub fn new(model: &FaceModel, identity: &[f32], max_vertices: usize) -> FaceRegion {
        let core = &model.core;
        let u = if identity.len() == core.n_id() {
            identity.to_vec()
        } else {
            core.mean_identity()
        };
        let verts = core.mesh(&u, &core.neutral_expression());
        let n = verts.len();
        // The landmark vertices of a frontal view (inner landmarks are fixed; the contour's
        // silhouette vertices of a frontal view come from `landmark_vertices`).
        let distance = 5000.0f32;
        let focal = 10_000.0f32;
        let (w, h) = (600usize, 700usize);
        let cam = Camera::pinhole(focal, w as u32, h as u32);
        let centre = verts.iter().fold([0.0f32; 3], |a, v| {
            [
                a[0] + v[0] / n as f32,
                a[1] + v[1] / n as f32,
                a[2] + v[2] / n as f32,
            ]
        });
        let cam_pos: Vec<[f32; 3]> = verts
            .iter()
            .map(|v| [v[0] - centre[0], v[1] - centre[1], v[2] - centre[2] + distance])
            .collect();
        let project = |i: usize| cam.project(cam_pos[i]);
        let pose = crate::face3d::Pose::new(
            nalgebra::Rotation3::identity(),
            nalgebra::Vector3::new(-centre[0], -centre[1], distance - centre[2]),
        );
        let lm_vertices = model.landmark_vertices(&u, &core.neutral_expression(), &pose, &cam);
        let lm: Vec<[f32; 2]> = lm_vertices.iter().map(|&v| project(v)).collect();
        let gb = rasterize(
            &cam_pos,
            &model.triangles,
            &cam,
            w,
            h,
            &RasterParams {
                near: 1.0,
                cull: Cull::Back,
            },
        );
        let poly = |idx: &[usize]| idx.iter().map(|&i| lm[i]).collect::<Vec<_>>();
        let openings = [
            Opening::around(&poly(&RIGHT_EYE), OPENING_DILATION, EYE_MIN_HEIGHT),
            Opening::around(&poly(&LEFT_EYE), OPENING_DILATION, EYE_MIN_HEIGHT),
            Opening::around(&poly(&INNER_MOUTH), OPENING_DILATION, MOUTH_MIN_HEIGHT),
        ];
        // The landmark hull, its top raised by the forehead margin.
        let brow_y = lm[17..27].iter().map(|p| p[1]).fold(f32::INFINITY, f32::min);
        let chin_y = lm[8][1];
        let lift = FOREHEAD * (chin_y - brow_y);
        let mut hull_pts: Vec<[f32; 2]> = lm.clone();
        hull_pts.extend(lm[17..27].iter().map(|p| [p[0], p[1] - lift]));
        let hull = convex_hull_polygon(&hull_pts);
        let vertex: Vec<bool> = (0..n)
            .map(|i| {
                let q = project(i);
                let (x, y) = (q[0].round(), q[1].round());
                if !(x >= 0.0 && y >= 0.0 && (x as usize) < w && (y as usize) < h) {
                    return false;
                }
                let d = gb.depth[y as usize * w + x as usize];
                // Visible on the frontal mean face: within 2 mm of the nearest surface.
                d.is_finite()
                    && cam_pos[i][2] - d < 2.0
                    && inside(&hull, q)
                    && !openings.iter().any(|o| o.contains(q))
            })
            .collect();
        let triangle = model
            .triangles
            .iter()
            .map(|t| t.iter().all(|&v| vertex[v as usize]))
            .collect();
        let all: Vec<usize> = (0..n).filter(|&i| vertex[i]).collect();
        let tracked = if all.len() <= max_vertices || max_vertices == 0 {
            all
        } else {
            let step = all.len() as f64 / max_vertices as f64;
            (0..max_vertices)
                .map(|k| all[(k as f64 * step) as usize])
                .collect()
        };
        FaceRegion {
            vertex,
            triangle,
            tracked,
        }
    }

    pub fn n_vertices(&self) -> usize {
        self.vertex.iter().filter(|&&v| v).count()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn point_in_polygon_and_openings_on_hand_made_shapes() {
        let sq = [[0.0, 0.0], [2.0, 0.0], [2.0, 2.0], [0.0, 2.0]];
        assert!(inside(&sq, [1.0, 1.0]));
        assert!(!inside(&sq, [2.5, 1.0]));
        // A flat (closed-mouth) polygon opens to the minimum height: 0.5 * 4 = 2 tall.
        let flat = [[0.0, 1.0], [4.0, 1.0], [2.0, 1.0]];
        let o = Opening::around(&flat, 1.0, 0.5);
        assert!(o.contains([2.0, 1.9]) && !o.contains([2.0, 2.1]));
        assert!(o.contains([0.1, 1.0]) && !o.contains([-0.1, 1.0]));
    }
}
