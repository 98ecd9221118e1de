//! Saving and loading a `FaceModel` in the facecap model-file container (kind `face-model`).
//!
//! Metadata: `face3d::FaceModelMeta` as JSON. Arrays (row-major shapes as stored):
//! `core` f32 `[n_exp, n_id, 3 * n_vertices]` (x, y, z per vertex fastest); `u_id` f32
//! `[n_id, n_identities]` and `u_exp` f32 `[n_exp, n_expressions]` (the factor matrices
//! transposed: one row per knob); `sigma_id`, `sigma_exp` f32; `uv` f32 `[n_vertices, 2]`;
//! `triangles` u32 `[n_triangles, 3]`; `inner_landmarks` u32 `[n, 2]` (landmark, vertex);
//! `contour_rows` u32, the rows concatenated (their lengths are in the metadata).

use super::file::{ModelFile, ModelFileWriter};
use crate::face3d::{FaceModel, FaceModelArrays, FaceModelMeta};
use crate::{Error, Result};
use std::path::Path;

pub const FACE_MODEL_KIND: &str = "face-model";

fn shape_of(name: &str, meta: &FaceModelMeta, len: usize) -> Vec<usize> {
    match name {
        "core" => vec![meta.n_exp, meta.n_id, 3 * meta.n_vertices],
        "u_id" => vec![meta.n_id, meta.n_identities],
        "u_exp" => vec![meta.n_exp, meta.n_expressions],
        "uv" => vec![meta.n_vertices, 2],
        "triangles" => vec![len / 3, 3],
        "inner_landmarks" => vec![len / 2, 2],
        _ => vec![len],
    }
}

/// Writes `model` to `path` (temporary file + rename, checksummed).
pub fn save_face_model(path: &Path, model: &FaceModel) -> Result<()> {
    let arrays = model.to_arrays();
    let meta = serde_json::to_value(&arrays.meta).map_err(|e| Error::ModelFile {
        path: path.to_path_buf(),
        msg: format!("cannot encode metadata: {e}"),
    })?;
    let mut w = ModelFileWriter::new(FACE_MODEL_KIND, meta);
    for (name, data) in &arrays.f32_arrays {
        w.add_f32(name, &shape_of(name, &arrays.meta, data.len()), data)?;
    }
    for (name, data) in &arrays.u32_arrays {
        w.add_u32(name, &shape_of(name, &arrays.meta, data.len()), data)?;
    }
    w.write(path)
}

/// Reads a face model; a file of another kind, a damaged file, or arrays whose sizes disagree
/// with the metadata are errors naming the file and the array.
pub fn load_face_model(path: &Path) -> Result<FaceModel> {
    let file = ModelFile::read(path)?;
    file.expect_kind(FACE_MODEL_KIND)?;
    let bad = |msg: String| Error::ModelFile {
        path: path.to_path_buf(),
        msg,
    };
    let meta: FaceModelMeta = serde_json::from_value(file.metadata().clone())
        .map_err(|e| bad(format!("face-model metadata: {e}")))?;
    let mut f32_arrays = Vec::new();
    for name in ["core", "u_id", "u_exp", "sigma_id", "sigma_exp", "uv"] {
        f32_arrays.push((name.to_string(), file.array_f32(name)?.1));
    }
    let mut u32_arrays = Vec::new();
    for name in ["triangles", "inner_landmarks", "contour_rows"] {
        u32_arrays.push((name.to_string(), file.array_u32(name)?.1));
    }
    FaceModel::from_arrays(&FaceModelArrays {
        meta,
        f32_arrays,
        u32_arrays,
    })
    .map_err(|e| bad(e.to_string()))
}
