//! The procedural morphable model (`crate::morphable`) behind the renderer's [`FaceSource`]:
//! its compressed bilinear core gives the shapes, its template's regions the materials.

use super::FaceSource;
use crate::mesh::{MeanFace, Region};
use crate::morphable::MorphableModel;
use crate::render::Material;
use facecap::face3d::FaceModel;

pub struct MorphableFace {
    pub model: FaceModel,
    materials: Vec<Material>,
}

fn material(r: Region) -> Material {
    match r {
        Region::Skin => Material::Skin,
        Region::Brow => Material::Brow,
        Region::Lips => Material::Lips,
        Region::Nostril => Material::Nostril,
        Region::MouthInterior => Material::MouthInterior,
        Region::Sclera => Material::Sclera,
        Region::Iris => Material::Iris,
        Region::Pupil => Material::Pupil,
    }
}

impl MorphableFace {
    /// The morphable model of `seed`, 150 data identities x 47 expressions, compressed to
    /// `n_id` identity and `n_exp` expression knobs.
    pub fn new(n_id: usize, n_exp: usize, seed: u64) -> facecap::Result<Self> {
        MorphableFace::with_mean_face(n_id, n_exp, seed, MeanFace::Template)
    }

    /// [`MorphableFace::new`] about another mean face.
    pub fn with_mean_face(
        n_id: usize,
        n_exp: usize,
        seed: u64,
        mean_face: MeanFace,
    ) -> facecap::Result<Self> {
        let m = MorphableModel::with_mean_face(seed, mean_face);
        let model = m.face_model(150, n_id, n_exp, seed)?;
        let materials = m.topology.regions.iter().map(|&r| material(r)).collect();
        Ok(MorphableFace { model, materials })
    }
}

impl FaceSource for MorphableFace {
    fn n_id(&self) -> usize {
        self.model.core.n_id()
    }

    fn n_exp(&self) -> usize {
        self.model.core.n_exp()
    }

    fn n_identity_rows(&self) -> usize {
        self.model.core.n_identities()
    }

    fn identity_row(&self, i: usize) -> Vec<f32> {
        self.model.core.identity_row(i)
    }

    fn n_expression_rows(&self) -> usize {
        self.model.core.n_expressions()
    }

    fn expression_row(&self, j: usize) -> Vec<f32> {
        self.model.core.expression_row(j)
    }

    fn named_expression_row(&self, name: &str) -> Option<usize> {
        // Data expression 0 is neutral, then the named shapes in `EXPRESSIONS` order.
        crate::morphable::expression_index(name).map(|k| k + 1)
    }

    fn mesh(&self, u: &[f32], e: &[f32]) -> Vec<[f32; 3]> {
        self.meshes(&[(u, e)]).remove(0)
    }

    fn meshes(&self, coeffs: &[(&[f32], &[f32])]) -> Vec<Vec<[f32; 3]>> {
        // Eq. 3.15 over the core's contiguous mode-0 fibres. The core (tens of MB) is what
        // costs: each fibre is read once, in cache-sized blocks, for every mesh of the batch.
        let core = &self.model.core;
        let n = 3 * core.n_vertices();
        let (n_id, n_exp) = (core.n_id(), core.n_exp());
        let mut flat = vec![vec![0.0f32; n]; coeffs.len()];
        const BLOCK: usize = 4096;
        for start in (0..n).step_by(BLOCK) {
            let end = (start + BLOCK).min(n);
            for b in 0..n_exp {
                for a in 0..n_id {
                    let fibre = &core.core().fibre(a, b)[start..end];
                    for ((u, e), out) in coeffs.iter().zip(flat.iter_mut()) {
                        let w = u.get(a).copied().unwrap_or(0.0) * e.get(b).copied().unwrap_or(0.0);
                        if w != 0.0 {
                            for (o, f) in out[start..end].iter_mut().zip(fibre) {
                                *o += w * f;
                            }
                        }
                    }
                }
            }
        }
        flat.into_iter()
            .map(|f| f.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect())
            .collect()
    }

    fn triangles(&self) -> &[[u32; 3]] {
        &self.model.triangles
    }

    fn materials(&self) -> &[Material] {
        &self.materials
    }

    fn landmark_vertices(&self, project: &dyn Fn(usize) -> [f32; 2]) -> Vec<usize> {
        self.model.landmarks.vertices_for(project)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn direct_contraction_matches_the_cores_mesh() {
        let f = MorphableFace::new(6, 5, 3).expect("model");
        let u: Vec<f32> = (0..6)
            .map(|i| f.identity_row(i % f.n_identity_rows())[i] + 0.1)
            .collect();
        let e = f.expression_row(2);
        let e2 = f.expression_row(1);
        let batch = f.meshes(&[(&u, &e), (&u, &e2)]);
        assert_eq!(batch[1], f.mesh(&u, &e2));
        let a = &batch[0];
        let b = f.model.core.mesh(&u, &e);
        let scale = b.iter().flatten().fold(0.0f32, |m, v| m.max(v.abs()));
        for (p, q) in a.iter().zip(&b) {
            assert!(
                (0..3).all(|k| (p[k] - q[k]).abs() <= 1e-5 * scale),
                "{p:?} vs {q:?}"
            );
        }
    }
}
