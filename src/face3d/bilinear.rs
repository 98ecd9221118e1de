//! The bilinear face model `V = C ×2 u^T ×3 e^T` (Eq. 3.15), compressed from the data tensor
//! (3V coordinates × identities × expressions) by N-mode SVD on the identity and expression
//! modes only (De Lathauwer et al. 2000; Vlasic et al. 2005; Eq. 4.1-4.2).

use super::blendshapes::{Blendshapes, DeltaBlendshapes};
use super::tensor::Tensor3;
use crate::{Error, Result};
use faer::Side;
use nalgebra::DMatrix;

#[derive(Clone, Debug, PartialEq)]
pub struct BilinearCore {
    /// Dims `[3 * n_vertices, n_id, n_exp]`.
    core: Tensor3,
    /// `n_identities × n_id`, orthonormal columns; row `i` reproduces identity `i`.
    u_id: DMatrix<f32>,
    /// `n_expressions × n_exp`, orthonormal columns; row `j` reproduces expression `j`.
    u_exp: DMatrix<f32>,
    /// Singular values of the identity / expression unfoldings, all of them (descending), so
    /// the energy kept by a truncation can be reported.
    sigma_id: Vec<f32>,
    sigma_exp: Vec<f32>,
}

/// Leading `rank` eigenvectors of the mode-`mode` Gram matrix, and all singular values.
///
/// The unfoldings are `n_mode × (3V · other)` (150 × 560k for our data): their left singular
/// vectors are the eigenvectors of the small `n_mode × n_mode` Gram matrix, which costs one
/// streaming BLAS-3 pass and tiny memory, where a thin SVD of the unfolding would need the whole
/// unfolded copy. Squaring loses relative accuracy only in singular values below
/// ~sqrt(eps)·σ_max, and those are the ones truncation discards.
fn leading_subspace(
    t: &Tensor3,
    mode: usize,
    rank: usize,
    name: &'static str,
) -> Result<(DMatrix<f32>, Vec<f32>)> {
    let n = t.dims()[mode];
    if rank == 0 || rank > n {
        return Err(Error::invalid(
            name,
            rank,
            format!("must be between 1 and the mode size {n}"),
        ));
    }
    let g = t.gram(mode);
    let eig = g.self_adjoint_eigen(Side::Lower).map_err(|e| {
        Error::numerical(
            format!("HOSVD mode {mode} Gram eigendecomposition"),
            format!("{e:?}"),
        )
    })?;
    let (u, s) = (eig.U(), eig.S().column_vector());
    // faer sorts eigenvalues ascending; we want descending.
    let sigma: Vec<f32> = (0..n).rev().map(|k| s[k].max(0.0).sqrt() as f32).collect();
    let basis = DMatrix::from_fn(n, rank, |i, k| u[(i, n - 1 - k)] as f32);
    Ok((basis, sigma))
}

impl BilinearCore {
    /// HOSVD of `data` (dims `[3V, identities, expressions]`) truncated to `n_id` identity and
    /// `n_exp` expression knobs. Expression 0 of the data is taken to be the neutral face.
    pub fn from_tensor(data: &Tensor3, n_id: usize, n_exp: usize) -> Result<BilinearCore> {
        let [n0, _, _] = data.dims();
        if n0 == 0 || n0 % 3 != 0 {
            return Err(Error::invalid(
                "tensor mode-0 size",
                n0,
                "must be 3 x the vertex count",
            ));
        }
        let (u_id, sigma_id) = leading_subspace(data, 1, n_id, "n_id")?;
        let (u_exp, sigma_exp) = leading_subspace(data, 2, n_exp, "n_exp")?;
        let core = data
            .mode_product(1, &u_id.transpose())
            .mode_product(2, &u_exp.transpose());
        Ok(BilinearCore {
            core,
            u_id,
            u_exp,
            sigma_id,
            sigma_exp,
        })
    }

    /// Assembles a core from stored parts (a model file), checking every size.
    pub fn from_parts(
        core: Tensor3,
        u_id: DMatrix<f32>,
        u_exp: DMatrix<f32>,
        sigma_id: Vec<f32>,
        sigma_exp: Vec<f32>,
    ) -> Result<BilinearCore> {
        let [n0, n_id, n_exp] = core.dims();
        let dim = |context: &str, expected: usize, got: usize| {
            if expected == got {
                Ok(())
            } else {
                Err(Error::Dimension {
                    context: context.to_string(),
                    expected,
                    got,
                })
            }
        };
        dim("bilinear core rows (3 x vertices)", n0 - n0 % 3, n0)?;
        dim("u_id columns", n_id, u_id.ncols())?;
        dim("u_exp columns", n_exp, u_exp.ncols())?;
        dim("sigma_id length", u_id.nrows(), sigma_id.len())?;
        dim("sigma_exp length", u_exp.nrows(), sigma_exp.len())?;
        Ok(BilinearCore {
            core,
            u_id,
            u_exp,
            sigma_id,
            sigma_exp,
        })
    }

    pub fn core(&self) -> &Tensor3 {
        &self.core
    }

    pub fn u_id(&self) -> &DMatrix<f32> {
        &self.u_id
    }

    pub fn u_exp(&self) -> &DMatrix<f32> {
        &self.u_exp
    }

    pub fn sigma_id(&self) -> &[f32] {
        &self.sigma_id
    }

    pub fn sigma_exp(&self) -> &[f32] {
        &self.sigma_exp
    }

    pub fn n_vertices(&self) -> usize {
        self.core.dims()[0] / 3
    }

    pub fn n_id(&self) -> usize {
        self.core.dims()[1]
    }

    pub fn n_exp(&self) -> usize {
        self.core.dims()[2]
    }

    /// Identities in the training data (rows of `u_id`).
    pub fn n_identities(&self) -> usize {
        self.u_id.nrows()
    }

    /// Expressions in the training data (rows of `u_exp`); expression 0 is neutral.
    pub fn n_expressions(&self) -> usize {
        self.u_exp.nrows()
    }

    fn check_coeffs(&self, u: &[f32], e: &[f32]) {
        assert_eq!(
            u.len(),
            self.n_id(),
            "identity coefficients: one per identity knob"
        );
        assert_eq!(
            e.len(),
            self.n_exp(),
            "expression coefficients: one per expression knob"
        );
    }

    /// Eq. 3.15: the mesh `C ×2 u ×3 e`. Panics on coefficient vectors of the wrong length.
    pub fn mesh(&self, u: &[f32], e: &[f32]) -> Vec<[f32; 3]> {
        self.check_coeffs(u, e);
        self.identity_blendshapes(e).apply(u)
    }

    /// The mesh `C ×2 u ×3 e` in camera space, `x -> R x + t` (the posed face of Eq. 4.1).
    pub fn posed_mesh(
        &self,
        u: &[f32],
        e: &[f32],
        rotation: &nalgebra::Matrix3<f64>,
        translation: &nalgebra::Vector3<f64>,
    ) -> Vec<[f32; 3]> {
        self.mesh(u, e)
            .into_iter()
            .map(|p| {
                let q =
                    rotation * nalgebra::Vector3::new(p[0] as f64, p[1] as f64, p[2] as f64) + translation;
                [q.x as f32, q.y as f32, q.z as f32]
            })
            .collect()
    }

    /// One vertex of `C ×2 u ×3 e`, without building the whole mesh.
    pub fn vertex(&self, v: usize, u: &[f32], e: &[f32]) -> [f32; 3] {
        self.check_coeffs(u, e);
        let mut p = [0.0f32; 3];
        for (b, &eb) in e.iter().enumerate() {
            for (a, &ua) in u.iter().enumerate() {
                let w = ua * eb;
                let f = &self.core.fibre(a, b)[3 * v..3 * v + 3];
                p[0] += w * f[0];
                p[1] += w * f[1];
                p[2] += w * f[2];
            }
        }
        p
    }

    /// Eq. 4.1: `C ×2 u`, one person with all `n_exp` expression knobs.
    pub fn expression_blendshapes(&self, u: &[f32]) -> Blendshapes {
        assert_eq!(
            u.len(),
            self.n_id(),
            "identity coefficients: one per identity knob"
        );
        let m = DMatrix::from_row_slice(1, u.len(), u);
        let t = self.core.mode_product(1, &m);
        Blendshapes {
            n_vertices: self.n_vertices(),
            n_shapes: self.n_exp(),
            data: t.into_vec(),
        }
    }

    /// Eq. 4.2: `C ×3 e`, the same expression worn by every identity knob.
    pub fn identity_blendshapes(&self, e: &[f32]) -> Blendshapes {
        assert_eq!(
            e.len(),
            self.n_exp(),
            "expression coefficients: one per expression knob"
        );
        let m = DMatrix::from_row_slice(1, e.len(), e);
        let t = self.core.mode_product(2, &m);
        Blendshapes {
            n_vertices: self.n_vertices(),
            n_shapes: self.n_id(),
            data: t.into_vec(),
        }
    }

    /// Eq. 4.12: the person `u` wearing every training expression, as neutral plus deltas
    /// (training expression 0 is neutral; delta `k` is training expression `k + 1`).
    pub fn uncompressed_expression_blendshapes(&self, u: &[f32]) -> DeltaBlendshapes {
        let b = self.expression_blendshapes(u);
        let rows = self.u_exp.transpose();
        let data: Vec<f32> = (0..self.n_expressions())
            .flat_map(|j| b.apply(rows.column(j).as_slice()).concat())
            .collect();
        Blendshapes {
            n_vertices: self.n_vertices(),
            n_shapes: self.n_expressions(),
            data,
        }
        .to_delta(0)
    }

    /// The same knobs on only the listed vertices (the fitter evaluates landmark vertices only).
    pub fn restrict(&self, vertices: &[usize]) -> BilinearCore {
        let [_, n_id, n_exp] = self.core.dims();
        let mut core = Tensor3::zeros([3 * vertices.len(), n_id, n_exp]);
        for b in 0..n_exp {
            for a in 0..n_id {
                let src = self.core.fibre(a, b);
                let dst = core.fibre_mut(a, b);
                for (k, &v) in vertices.iter().enumerate() {
                    dst[3 * k..3 * k + 3].copy_from_slice(&src[3 * v..3 * v + 3]);
                }
            }
        }
        BilinearCore {
            core,
            u_id: self.u_id.clone(),
            u_exp: self.u_exp.clone(),
            sigma_id: self.sigma_id.clone(),
            sigma_exp: self.sigma_exp.clone(),
        }
    }

    /// Coefficients of training identity `i` (its projection onto the kept subspace; exact
    /// when no identity knob was truncated).
    pub fn identity_row(&self, i: usize) -> Vec<f32> {
        self.u_id.row(i).iter().copied().collect()
    }

    /// Coefficients of training expression `j`.
    pub fn expression_row(&self, j: usize) -> Vec<f32> {
        self.u_exp.row(j).iter().copied().collect()
    }

    /// The average training identity (the model is linear in `u`, so this is the mean face).
    pub fn mean_identity(&self) -> Vec<f32> {
        let n = self.u_id.nrows() as f32;
        self.u_id.row_sum().iter().map(|s| s / n).collect()
    }

    /// The training data's neutral expression (expression 0).
    pub fn neutral_expression(&self) -> Vec<f32> {
        self.expression_row(0)
    }

    /// Per identity knob `(min, max)` over the training identities (the fitter's box).
    pub fn identity_range(&self) -> Vec<(f32, f32)> {
        column_ranges(&self.u_id)
    }

    /// Per expression knob `(min, max)` over the training expressions.
    pub fn expression_range(&self) -> Vec<(f32, f32)> {
        column_ranges(&self.u_exp)
    }

    /// Fraction of the identity-mode energy (sum of squared singular values) kept.
    pub fn identity_energy_kept(&self) -> f64 {
        energy(&self.sigma_id, self.n_id())
    }

    pub fn expression_energy_kept(&self) -> f64 {
        energy(&self.sigma_exp, self.n_exp())
    }
}

fn column_ranges(m: &DMatrix<f32>) -> Vec<(f32, f32)> {
    m.column_iter()
        .map(|c| {
            c.iter().fold((f32::INFINITY, f32::NEG_INFINITY), |(lo, hi), &v| {
                (lo.min(v), hi.max(v))
            })
        })
        .collect()
}

fn energy(sigma: &[f32], kept: usize) -> f64 {
    let sq = |s: &[f32]| s.iter().map(|&v| (v as f64) * (v as f64)).sum::<f64>();
    let total = sq(sigma);
    if total == 0.0 {
        1.0
    } else {
        sq(&sigma[..kept.min(sigma.len())]) / total
    }
}
