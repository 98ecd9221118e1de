//! A stand-in face for renderer tests and benchmarks: an ellipsoid head with a nose bump,
//! painted eyes, brows, nostrils and lips, 68 landmarks on fixed vertices, three identity
//! axes (head proportions) and two expression axes (jaw drop, brow raise). It is not a face
//! model; datasets use the morphable model.

use super::FaceSource;
use crate::render::{primitives, Material};

pub struct TestHead {
    neutral: Vec<[f32; 3]>,
    triangles: Vec<[u32; 3]>,
    materials: Vec<Material>,
    landmarks: Vec<usize>,
    /// Per vertex: how much it follows the jaw drop and the brow raise.
    jaw: Vec<f32>,
    brow: Vec<f32>,
}

const RADII: [f32; 3] = [72.0, 95.0, 85.0];

/// The 68 iBUG points on the unrolled front of the head (x to the subject's left, y down).
fn canonical_landmarks() -> Vec<[f32; 2]> {
    let mut p = Vec::with_capacity(68);
    for i in 0..17 {
        let t = std::f32::consts::PI * i as f32 / 16.0;
        p.push([-62.0 * t.cos(), -5.0 + 78.0 * t.sin()]);
    }
    for side in [-1.0f32, 1.0] {
        for i in 0..5 {
            let s = i as f32 / 4.0;
            let x = if side < 0.0 {
                -46.0 + 32.0 * s
            } else {
                14.0 + 32.0 * s
            };
            p.push([x, -30.0 - 4.0 * (std::f32::consts::PI * s).sin()]);
        }
    }
    for y in [-12.0, -3.0, 6.0, 15.0] {
        p.push([0.0, y]);
    }
    for x in [-10.0, -5.0, 0.0, 5.0, 10.0] {
        p.push([x, 25.0 + 2.0 * (1.0 - x.abs() / 10.0)]);
    }
    let eye = |c: f32| {
        [
            [c - 13.0, -12.0],
            [c - 4.0, -16.0],
            [c + 4.0, -16.0],
            [c + 13.0, -12.0],
            [c + 4.0, -8.0],
            [c - 4.0, -8.0],
        ]
    };
    p.extend(eye(-30.0));
    p.extend(eye(30.0));
    for i in 0..12 {
        let a = std::f32::consts::PI + std::f32::consts::TAU * i as f32 / 12.0;
        p.push([24.0 * a.cos(), 48.0 + 8.0 * a.sin()]);
    }
    for i in 0..8 {
        let a = std::f32::consts::PI + std::f32::consts::TAU * i as f32 / 8.0;
        p.push([16.0 * a.cos(), 48.0 + 2.0 * a.sin()]);
    }
    p
}

fn material_at(x: f32, y: f32) -> Material {
    for c in [-30.0f32, 30.0] {
        let (dx, dy) = (x - c, y + 12.0);
        let r = (dx * dx + dy * dy).sqrt();
        if (dx / 13.0).powi(2) + (dy / 5.5).powi(2) < 1.0 {
            return if r < 2.5 {
                Material::Pupil
            } else if r < 5.5 {
                Material::Iris
            } else {
                Material::Sclera
            };
        }
    }
    if (-34.0..-25.0).contains(&y) && (14.0..47.0).contains(&x.abs()) {
        return Material::Brow;
    }
    if ((x.abs() - 7.0).powi(2) + (y - 27.0).powi(2)).sqrt() < 3.0 {
        return Material::Nostril;
    }
    if (x / 24.0).powi(2) + ((y - 48.0) / 8.0).powi(2) < 1.0 {
        return if (y - 48.0).abs() < 1.2 && x.abs() < 19.0 {
            Material::MouthInterior
        } else {
            Material::Lips
        };
    }
    Material::Skin
}

impl Default for TestHead {
    fn default() -> Self {
        Self::new(80, 120)
    }
}

impl TestHead {
    /// A head tessellated into `rows` latitude bands and `cols` longitudes.
    pub fn new(rows: usize, cols: usize) -> Self {
        let mut m = primitives::ellipsoid([0.0; 3], RADII, rows, cols, Material::Skin);
        for p in &mut m.positions {
            if p[2] < 0.0 {
                let g = (-(p[0] / 10.0).powi(2) - ((p[1] - 8.0) / 18.0).powi(2)).exp();
                p[2] -= 25.0 * g;
            }
        }
        let materials: Vec<Material> = m
            .positions
            .iter()
            .map(|p| {
                if p[2] < 0.0 {
                    material_at(p[0], p[1])
                } else {
                    Material::Skin
                }
            })
            .collect();
        let landmarks = canonical_landmarks()
            .iter()
            .map(|q| {
                let mut best = (f32::INFINITY, 0);
                for (i, p) in m.positions.iter().enumerate() {
                    if p[2] < 0.0 {
                        let d = (p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2);
                        if d < best.0 {
                            best = (d, i);
                        }
                    }
                }
                best.1
            })
            .collect();
        let jaw = m
            .positions
            .iter()
            .map(|p| ((p[1] - 47.0) / 10.0).clamp(0.0, 1.0))
            .collect();
        let brow = m
            .positions
            .iter()
            .map(|p| (1.0 - ((p[1] + 30.0) / 14.0).abs()).max(0.0))
            .collect();
        TestHead {
            neutral: m.positions,
            triangles: m.triangles,
            materials,
            landmarks,
            jaw,
            brow,
        }
    }

    pub fn n_vertices(&self) -> usize {
        self.neutral.len()
    }
}

const IDENTITY_ROWS: [[f32; 3]; 5] = [
    [0.0, 0.0, 0.0],
    [1.0, -0.5, 0.3],
    [-0.8, 0.6, -0.4],
    [0.4, 1.0, 0.9],
    [-0.3, -0.9, -1.0],
];

const EXPRESSION_ROWS: [[f32; 2]; 4] = [[0.0, 0.0], [1.0, 0.0], [0.0, 1.0], [1.0, 1.0]];

impl FaceSource for TestHead {
    fn n_id(&self) -> usize {
        3
    }

    fn n_exp(&self) -> usize {
        2
    }

    fn n_identity_rows(&self) -> usize {
        IDENTITY_ROWS.len()
    }

    fn identity_row(&self, i: usize) -> Vec<f32> {
        IDENTITY_ROWS[i].to_vec()
    }

    fn n_expression_rows(&self) -> usize {
        EXPRESSION_ROWS.len()
    }

    fn expression_row(&self, j: usize) -> Vec<f32> {
        EXPRESSION_ROWS[j].to_vec()
    }

    fn named_expression_row(&self, name: &str) -> Option<usize> {
        // Row 1 drops the jaw, row 2 raises the brows.
        match name {
            "jaw_open" => Some(1),
            "brow_raise" => Some(2),
            _ => None,
        }
    }

    fn mesh(&self, u: &[f32], e: &[f32]) -> Vec<[f32; 3]> {
        let s = [0, 1, 2].map(|k| 1.0 + 0.08 * u.get(k).copied().unwrap_or(0.0));
        let (jaw, brow) = (
            e.first().copied().unwrap_or(0.0),
            e.get(1).copied().unwrap_or(0.0),
        );
        self.neutral
            .iter()
            .zip(self.jaw.iter().zip(&self.brow))
            .map(|(p, (wj, wb))| {
                [
                    s[0] * p[0],
                    s[1] * (p[1] + 12.0 * jaw * wj - 6.0 * brow * wb),
                    s[2] * p[2],
                ]
            })
            .collect()
    }

    fn triangles(&self) -> &[[u32; 3]] {
        &self.triangles
    }

    fn materials(&self) -> &[Material] {
        &self.materials
    }

    fn landmark_vertices(&self, _project: &dyn Fn(usize) -> [f32; 2]) -> Vec<usize> {
        self.landmarks.clone()
    }
}
