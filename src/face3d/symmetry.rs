//! The model's left/right vertex correspondence, built from the geometry alone: each vertex of
//! the mean face is reflected through the `x = 0` plane (the model's sagittal plane, see the
//! axes in the module doc) and matched with the nearest vertex. Used to fill a texture's unseen
//! half from the seen one (`facesynth profile`).
//!
//! Duplicated vertices (slit copies, seam columns) sit on top of each other, so a reflected
//! vertex may land on either copy; callers that interpolate through the map must check that the
//! mirrored element is sensible (e.g. by its UV area), as the profiler does.

use super::FaceModel;

/// `mirror[v]`: the vertex on the other side of the face, `None` when no vertex lies within the
/// tolerance of `v`'s reflection.
#[derive(Clone, Debug, PartialEq)]
pub struct MirrorMap {
    pub mirror: Vec<Option<u32>>,
    /// Largest distance between a reflected vertex and its match (model units).
    pub max_error: f32,
}

impl MirrorMap {
    /// Matches every vertex's reflection on the mean face within `tolerance` (model units, mm).
    pub fn build(model: &FaceModel, tolerance: f32) -> MirrorMap {
        let verts = model.mean_face();
        // A uniform grid of cell `tolerance` keeps the search local (thousands of vertices).
        let cell = tolerance.max(1e-3);
        let key = |p: [f32; 3]| {
            [
                (p[0] / cell).floor() as i64,
                (p[1] / cell).floor() as i64,
                (p[2] / cell).floor() as i64,
            ]
        };
        let mut grid: std::collections::HashMap<[i64; 3], Vec<u32>> = std::collections::HashMap::new();
        for (i, &p) in verts.iter().enumerate() {
            grid.entry(key(p)).or_default().push(i as u32);
        }
        let mut max_error = 0.0f32;
        let mirror = verts
            .iter()
            .map(|&p| {
                let q = [-p[0], p[1], p[2]];
                let k = key(q);
                let mut best: Option<(f32, u32)> = None;
                for dx in -1..=1 {
                    for dy in -1..=1 {
                        for dz in -1..=1 {
                            let Some(list) = grid.get(&[k[0] + dx, k[1] + dy, k[2] + dz]) else {
                                continue;
                            };
                            for &j in list {
                                let r = verts[j as usize];
                                let d =
                                    ((r[0] - q[0]).powi(2) + (r[1] - q[1]).powi(2) + (r[2] - q[2]).powi(2))
                                        .sqrt();
                                let better = match best {
                                    Some((bd, _)) => d < bd,
                                    None => true,
                                };
                                if d <= tolerance && better {
                                    best = Some((d, j));
                                }
                            }
                        }
                    }
                }
                best.map(|(d, j)| {
                    max_error = max_error.max(d);
                    j
                })
            })
            .collect();
        MirrorMap { mirror, max_error }
    }

    /// Share of vertices with a match.
    pub fn coverage(&self) -> f64 {
        self.mirror.iter().filter(|m| m.is_some()).count() as f64 / self.mirror.len().max(1) as f64
    }
}
