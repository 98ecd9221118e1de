//! The bilinear core restricted to the vertices landmark fitting can touch (inner landmark
//! vertices and contour candidates), in f64, with the linear bases the coefficient solves need.

use super::coeffs::CoefficientBox;
use crate::face3d::FaceModel;
use crate::{Error, Result};
use nalgebra::{DMatrix, DVector, Vector3};

/// `C ×2 u ×3 e` on a vertex subset (Eq. 3.15), laid out `[local vertex][xyz][id][exp]`.
#[derive(Clone, Debug)]
pub struct LandmarkCore {
    n_id: usize,
    n_exp: usize,
    data: Vec<f64>,
    /// Local index of every mesh vertex (`usize::MAX` for vertices outside the subset).
    local: Vec<usize>,
    pub identity_box: CoefficientBox,
    pub expression_box: CoefficientBox,
    pub mean_identity: Vec<f64>,
    pub neutral_expression: Vec<f64>,
}

impl LandmarkCore {
    /// Restrict `model`'s core to its landmark candidate vertices; the coefficient boxes are the
    /// model's per-knob ranges (Sec. 5.2.1), widened where a range is empty.
    pub fn from_model(model: &FaceModel) -> Result<Self> {
        let core = &model.core;
        let (n_id, n_exp) = (core.n_id(), core.n_exp());
        let mut vertices = model.landmarks.candidate_vertices();
        vertices.sort_unstable();
        vertices.dedup();
        let n_vertices = core.n_vertices();
        if let Some(&v) = vertices.iter().find(|&&v| v >= n_vertices) {
            return Err(Error::invalid(
                "landmark vertex",
                v,
                format!("mesh has {n_vertices} vertices"),
            ));
        }
        let restricted = core.restrict(&vertices);
        let tensor = restricted.core();
        let m = vertices.len();
        let mut data = vec![0.0; m * 3 * n_id * n_exp];
        for i in 0..n_id {
            for e in 0..n_exp {
                let fibre = tensor.fibre(i, e);
                for l in 0..m {
                    for a in 0..3 {
                        data[((l * 3 + a) * n_id + i) * n_exp + e] = fibre[3 * l + a] as f64;
                    }
                }
            }
        }
        let mut local = vec![usize::MAX; n_vertices];
        for (l, &v) in vertices.iter().enumerate() {
            local[v] = l;
        }
        let to_box = |ranges: Vec<(f32, f32)>| {
            let (lo, hi): (Vec<f64>, Vec<f64>) = ranges
                .into_iter()
                .map(|(l, u)| {
                    let (l, u) = (l as f64, u as f64);
                    if u > l {
                        (l, u)
                    } else {
                        (l - 1e-3, u + 1e-3)
                    }
                })
                .unzip();
            CoefficientBox::new(lo, hi)
        };
        Ok(LandmarkCore {
            n_id,
            n_exp,
            data,
            local,
            identity_box: to_box(core.identity_range())?,
            expression_box: to_box(core.expression_range())?,
            mean_identity: core.mean_identity().iter().map(|&v| v as f64).collect(),
            neutral_expression: core.neutral_expression().iter().map(|&v| v as f64).collect(),
        })
    }

    pub fn n_id(&self) -> usize {
        self.n_id
    }

    pub fn n_exp(&self) -> usize {
        self.n_exp
    }

    /// Number of vertices kept.
    pub fn n_local(&self) -> usize {
        self.data.len() / (3 * self.n_id * self.n_exp).max(1)
    }

    /// `C ×2 u` on every kept vertex, computed once per identity so the per-iteration work
    /// (contour association, landmark points, expression bases) is a small product with `e`.
    pub fn person(&self, u: &[f64]) -> PersonBlendshapes {
        let all: Vec<usize> = (0..self.n_local()).collect();
        PersonBlendshapes {
            basis: self.expression_basis(u, &all),
        }
    }

    /// The local index of mesh vertex `v`, if landmark fitting knows it.
    pub fn local(&self, v: usize) -> Option<usize> {
        self.local.get(v).copied().filter(|&l| l != usize::MAX)
    }

    fn slice(&self, l: usize, a: usize) -> &[f64] {
        let s = (l * 3 + a) * self.n_id * self.n_exp;
        &self.data[s..s + self.n_id * self.n_exp]
    }

    /// Vertex `l` (local) of `C ×2 u ×3 e`.
    pub fn point(&self, l: usize, u: &[f64], e: &[f64]) -> Vector3<f64> {
        let mut p = Vector3::zeros();
        for a in 0..3 {
            let s = self.slice(l, a);
            let mut acc = 0.0;
            for (i, ui) in u.iter().enumerate() {
                let row = &s[i * self.n_exp..(i + 1) * self.n_exp];
                acc += ui * row.iter().zip(e).map(|(c, ej)| c * ej).sum::<f64>();
            }
            p[a] = acc;
        }
        p
    }

    /// Person-specific expression blendshapes `C ×2 u` on the listed local vertices (Eq. 4.9):
    /// rows `3j..3j+3` give vertex `j` as a linear function of `e`.
    pub fn expression_basis(&self, u: &[f64], locals: &[usize]) -> DMatrix<f64> {
        let mut b = DMatrix::zeros(3 * locals.len(), self.n_exp);
        for (j, &l) in locals.iter().enumerate() {
            for a in 0..3 {
                let s = self.slice(l, a);
                for (i, ui) in u.iter().enumerate() {
                    for e in 0..self.n_exp {
                        b[(3 * j + a, e)] += ui * s[i * self.n_exp + e];
                    }
                }
            }
        }
        b
    }

    /// Expression-specific identity blendshapes `C ×3 e` on the listed local vertices (Eq. 4.13).
    pub fn identity_basis(&self, e: &[f64], locals: &[usize]) -> DMatrix<f64> {
        let mut b = DMatrix::zeros(3 * locals.len(), self.n_id);
        for (j, &l) in locals.iter().enumerate() {
            for a in 0..3 {
                let s = self.slice(l, a);
                for i in 0..self.n_id {
                    b[(3 * j + a, i)] = s[i * self.n_exp..(i + 1) * self.n_exp]
                        .iter()
                        .zip(e)
                        .map(|(c, ej)| c * ej)
                        .sum();
                }
            }
        }
        b
    }
}

/// One person's expression blendshapes on the kept vertices: rows `3l..3l+3` give local vertex
/// `l` as a linear function of the expression coefficients (Eq. 4.9).
#[derive(Clone, Debug)]
pub struct PersonBlendshapes {
    pub basis: DMatrix<f64>,
}

impl PersonBlendshapes {
    pub fn point(&self, l: usize, e: &[f64]) -> Vector3<f64> {
        let mut p = Vector3::zeros();
        for (k, ek) in e.iter().enumerate() {
            p.x += self.basis[(3 * l, k)] * ek;
            p.y += self.basis[(3 * l + 1, k)] * ek;
            p.z += self.basis[(3 * l + 2, k)] * ek;
        }
        p
    }

    /// Every kept vertex for expression `e`, as one matrix-vector product: `3l..3l+3` is local
    /// vertex `l` (contour association projects all candidates at once).
    pub fn points(&self, e: &[f64]) -> DVector<f64> {
        DVector::from_vec(super::coeffs::basis_times(&self.basis, e))
    }

    /// The rows of the listed local vertices, stacked (the landmark basis of one association).
    pub fn rows(&self, locals: &[usize]) -> DMatrix<f64> {
        let k = self.basis.ncols();
        DMatrix::from_fn(3 * locals.len(), k, |r, c| {
            self.basis[(3 * locals[r / 3] + r % 3, c)]
        })
    }
}
