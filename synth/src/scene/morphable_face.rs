//! The procedural morphable model (`crate::morphable`) behind the renderer's [`FaceSource`]:
//! its compressed bilinear core gives the shapes, its template's regions the materials.

use super::FaceSource;
use crate::mesh::Region;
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
        let m = MorphableModel::new(seed);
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

    fn mesh(&self, u: &[f32], e: &[f32]) -> Vec<[f32; 3]> {
        self.model.core.mesh(u, e)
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
