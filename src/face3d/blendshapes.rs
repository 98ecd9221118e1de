//! Linear shape bases: `apply(c) = sum_k c_k B_k` (Eq. 4.9), and the uncompressed delta form
//! `N + sum_k w_k (B_k - N)` (Eq. 4.12).

use crate::{Error, Result};

/// `n_shapes` meshes of `n_vertices` vertices; shape `k` occupies
/// `data[3 * n_vertices * k .. 3 * n_vertices * (k + 1)]`, coordinates interleaved x, y, z.
#[derive(Clone, Debug, PartialEq)]
pub struct Blendshapes {
    pub n_vertices: usize,
    pub n_shapes: usize,
    pub data: Vec<f32>,
}

impl Blendshapes {
    pub fn new(n_vertices: usize, n_shapes: usize, data: Vec<f32>) -> Result<Self> {
        if data.len() != 3 * n_vertices * n_shapes {
            return Err(Error::Dimension {
                context: format!("blendshapes with {n_vertices} vertices x {n_shapes} shapes"),
                expected: 3 * n_vertices * n_shapes,
                got: data.len(),
            });
        }
        Ok(Blendshapes {
            n_vertices,
            n_shapes,
            data,
        })
    }

    /// Shape `k` as interleaved coordinates (length `3 * n_vertices`).
    pub fn shape(&self, k: usize) -> &[f32] {
        let n = 3 * self.n_vertices;
        &self.data[n * k..n * (k + 1)]
    }

    pub fn vertex(&self, k: usize, v: usize) -> [f32; 3] {
        let s = &self.shape(k)[3 * v..3 * v + 3];
        [s[0], s[1], s[2]]
    }

    /// `sum_k coeffs[k] * shape(k)`. Panics when `coeffs.len() != n_shapes` (programming error).
    pub fn apply(&self, coeffs: &[f32]) -> Vec<[f32; 3]> {
        assert_eq!(coeffs.len(), self.n_shapes, "one coefficient per blendshape");
        let mut acc = vec![0.0f32; 3 * self.n_vertices];
        for (k, &c) in coeffs.iter().enumerate() {
            if c != 0.0 {
                for (a, &b) in acc.iter_mut().zip(self.shape(k)) {
                    *a += c * b;
                }
            }
        }
        to_points(&acc)
    }

    /// The same shapes on a subset of vertices (in the given order).
    pub fn restrict(&self, vertices: &[usize]) -> Blendshapes {
        let mut data = Vec::with_capacity(3 * vertices.len() * self.n_shapes);
        for k in 0..self.n_shapes {
            let s = self.shape(k);
            for &v in vertices {
                data.extend_from_slice(&s[3 * v..3 * v + 3]);
            }
        }
        Blendshapes {
            n_vertices: vertices.len(),
            n_shapes: self.n_shapes,
            data,
        }
    }

    /// Eq. 4.12: shape `neutral` becomes `N` and every other shape its difference from `N`.
    pub fn to_delta(&self, neutral: usize) -> DeltaBlendshapes {
        let n = self.shape(neutral);
        let mut data = Vec::with_capacity(3 * self.n_vertices * (self.n_shapes - 1));
        for k in (0..self.n_shapes).filter(|&k| k != neutral) {
            data.extend(self.shape(k).iter().zip(n).map(|(b, n)| b - n));
        }
        DeltaBlendshapes {
            neutral: to_points(n),
            deltas: Blendshapes {
                n_vertices: self.n_vertices,
                n_shapes: self.n_shapes - 1,
                data,
            },
        }
    }
}

/// Eq. 4.12: `V = (B - N) w + N`, with semantic weights (0 = neutral, 1 = the full expression).
#[derive(Clone, Debug, PartialEq)]
pub struct DeltaBlendshapes {
    pub neutral: Vec<[f32; 3]>,
    pub deltas: Blendshapes,
}

impl DeltaBlendshapes {
    pub fn n_shapes(&self) -> usize {
        self.deltas.n_shapes
    }

    pub fn apply(&self, weights: &[f32]) -> Vec<[f32; 3]> {
        let d = self.deltas.apply(weights);
        d.iter()
            .zip(&self.neutral)
            .map(|(d, n)| [d[0] + n[0], d[1] + n[1], d[2] + n[2]])
            .collect()
    }

    pub fn restrict(&self, vertices: &[usize]) -> DeltaBlendshapes {
        DeltaBlendshapes {
            neutral: vertices.iter().map(|&v| self.neutral[v]).collect(),
            deltas: self.deltas.restrict(vertices),
        }
    }
}

pub(crate) fn to_points(flat: &[f32]) -> Vec<[f32; 3]> {
    flat.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect()
}
