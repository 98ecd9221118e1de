//! Everything the runtime needs about the face: the bilinear core, the mesh topology and UVs,
//! and the landmark-to-vertex map. Persistence goes through named flat arrays plus a small
//! metadata struct, so the model-file layer (above this module) can store it without face3d
//! depending on it.

use super::bilinear::BilinearCore;
use super::camera::{Camera, Pose};
use super::contour::ContourRows;
use super::landmarks::LandmarkMap;
use super::tensor::Tensor3;
use crate::{Error, Result, Shape};
use nalgebra::DMatrix;
use serde::{Deserialize, Serialize};

#[derive(Clone, Debug, PartialEq)]
pub struct FaceModel {
    pub core: BilinearCore,
    pub triangles: Vec<[u32; 3]>,
    pub uv: Vec<[f32; 2]>,
    pub landmarks: LandmarkMap,
}

/// The small, human-readable part of a stored `FaceModel`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FaceModelMeta {
    pub version: u32,
    pub n_vertices: usize,
    pub n_id: usize,
    pub n_exp: usize,
    pub n_identities: usize,
    pub n_expressions: usize,
    pub n_landmarks: usize,
    pub contour_landmarks: Vec<usize>,
    /// Lengths of the contour rows, in order; their vertices are the `contour_rows` array.
    pub contour_row_lengths: Vec<usize>,
}

/// A `FaceModel` as flat arrays: f32 arrays `core`, `u_id`, `u_exp` (column-major),
/// `sigma_id`, `sigma_exp`, `uv`; u32 arrays `triangles`, `inner_landmarks` (pairs landmark,
/// vertex), `contour_rows`.
#[derive(Clone, Debug, PartialEq)]
pub struct FaceModelArrays {
    pub meta: FaceModelMeta,
    pub f32_arrays: Vec<(String, Vec<f32>)>,
    pub u32_arrays: Vec<(String, Vec<u32>)>,
}

pub const FACE_MODEL_VERSION: u32 = 1;

impl FaceModel {
    /// Checks that topology, UVs and landmarks agree with the core.
    pub fn new(
        core: BilinearCore,
        triangles: Vec<[u32; 3]>,
        uv: Vec<[f32; 2]>,
        landmarks: LandmarkMap,
    ) -> Result<FaceModel> {
        let n = core.n_vertices();
        if uv.len() != n {
            return Err(Error::Dimension {
                context: "face model uv (one per vertex)".into(),
                expected: n,
                got: uv.len(),
            });
        }
        if let Some(&v) = triangles.iter().flatten().find(|&&v| v as usize >= n) {
            return Err(Error::invalid(
                "face model triangle vertex",
                v,
                format!("mesh has {n} vertices"),
            ));
        }
        landmarks.check(n)?;
        Ok(FaceModel {
            core,
            triangles,
            uv,
            landmarks,
        })
    }

    pub fn n_vertices(&self) -> usize {
        self.core.n_vertices()
    }

    /// The mean identity with the neutral expression.
    pub fn mean_face(&self) -> Vec<[f32; 3]> {
        self.core
            .mesh(&self.core.mean_identity(), &self.core.neutral_expression())
    }

    /// Landmark -> vertex for identity `u`, expression `e` seen through `pose` and `camera`.
    pub fn landmark_vertices(&self, u: &[f32], e: &[f32], pose: &Pose, camera: &Camera) -> Vec<usize> {
        self.landmarks
            .vertices_for(|v| pose.project(camera, self.core.vertex(v, u, e)))
    }

    /// Eq. 3.17 without the 2D displacement: the projected landmark vertices.
    /// Each candidate vertex is evaluated once; for repeated calls (fitting, cascades) build a
    /// `LandmarkModel`, which keeps the needed vertices contiguous.
    pub fn landmarks_2d(&self, u: &[f32], e: &[f32], pose: &Pose, camera: &Camera) -> Shape {
        let mut pixel: std::collections::HashMap<usize, [f32; 2]> = std::collections::HashMap::new();
        for v in self.landmarks.candidate_vertices() {
            pixel
                .entry(v)
                .or_insert_with(|| pose.project(camera, self.core.vertex(v, u, e)));
        }
        let at = |v: usize| pixel.get(&v).copied().unwrap_or([f32::NAN; 2]);
        let verts = self.landmarks.vertices_for(at);
        let pts: Vec<[f32; 2]> = verts.iter().map(|&v| at(v)).collect();
        Shape::from_points(&pts)
    }

    pub fn to_arrays(&self) -> FaceModelArrays {
        let c = &self.core;
        let lm = &self.landmarks;
        let meta = FaceModelMeta {
            version: FACE_MODEL_VERSION,
            n_vertices: c.n_vertices(),
            n_id: c.n_id(),
            n_exp: c.n_exp(),
            n_identities: c.n_identities(),
            n_expressions: c.n_expressions(),
            n_landmarks: lm.n_landmarks,
            contour_landmarks: lm.contour_landmarks.clone(),
            contour_row_lengths: lm.contour_rows.rows.iter().map(Vec::len).collect(),
        };
        let f32_arrays = vec![
            ("core".to_string(), c.core().data().to_vec()),
            ("u_id".to_string(), c.u_id().as_slice().to_vec()),
            ("u_exp".to_string(), c.u_exp().as_slice().to_vec()),
            ("sigma_id".to_string(), c.sigma_id().to_vec()),
            ("sigma_exp".to_string(), c.sigma_exp().to_vec()),
            ("uv".to_string(), self.uv.iter().flatten().copied().collect()),
        ];
        let u32_arrays = vec![
            (
                "triangles".to_string(),
                self.triangles.iter().flatten().copied().collect(),
            ),
            (
                "inner_landmarks".to_string(),
                lm.inner.iter().flat_map(|&(l, v)| [l as u32, v as u32]).collect(),
            ),
            (
                "contour_rows".to_string(),
                lm.contour_rows.vertices().map(|v| v as u32).collect(),
            ),
        ];
        FaceModelArrays {
            meta,
            f32_arrays,
            u32_arrays,
        }
    }

    /// The inverse of `to_arrays`; every missing array or wrong size is an error naming it.
    pub fn from_arrays(a: &FaceModelArrays) -> Result<FaceModel> {
        let m = &a.meta;
        if m.version != FACE_MODEL_VERSION {
            return Err(Error::invalid(
                "face model version",
                m.version,
                format!("this build reads version {FACE_MODEL_VERSION}"),
            ));
        }
        let f = |name: &str, expected: usize| -> Result<&Vec<f32>> {
            let arr = a
                .f32_arrays
                .iter()
                .find(|(n, _)| n == name)
                .map(|(_, v)| v)
                .ok_or_else(|| Error::invalid("face model array", name.to_string(), "missing"))?;
            sized(arr, name, expected)
        };
        let u = |name: &str, expected: Option<usize>| -> Result<&Vec<u32>> {
            let arr = a
                .u32_arrays
                .iter()
                .find(|(n, _)| n == name)
                .map(|(_, v)| v)
                .ok_or_else(|| Error::invalid("face model array", name.to_string(), "missing"))?;
            match expected {
                Some(e) => sized(arr, name, e),
                None => Ok(arr),
            }
        };
        // Sizes come from a file: check the products for overflow before trusting them.
        let product = |dims: &[usize]| -> Result<usize> {
            dims.iter()
                .try_fold(1usize, |acc, &d| acc.checked_mul(d))
                .ok_or_else(|| Error::invalid("face model metadata", format!("{dims:?}"), "sizes overflow"))
        };
        product(&[
            3,
            m.n_vertices,
            m.n_id.max(m.n_identities),
            m.n_exp.max(m.n_expressions),
        ])?;
        let core = Tensor3::from_vec(
            [3 * m.n_vertices, m.n_id, m.n_exp],
            f("core", product(&[3, m.n_vertices, m.n_id, m.n_exp])?)?.clone(),
        )?;
        let u_id = DMatrix::from_column_slice(m.n_identities, m.n_id, f("u_id", m.n_identities * m.n_id)?);
        let u_exp =
            DMatrix::from_column_slice(m.n_expressions, m.n_exp, f("u_exp", m.n_expressions * m.n_exp)?);
        let sigma_id = f("sigma_id", m.n_identities)?.clone();
        let sigma_exp = f("sigma_exp", m.n_expressions)?.clone();
        let core = BilinearCore::from_parts(core, u_id, u_exp, sigma_id, sigma_exp)?;
        let uv: Vec<[f32; 2]> = f("uv", 2 * m.n_vertices)?
            .chunks_exact(2)
            .map(|c| [c[0], c[1]])
            .collect();
        let tri = u("triangles", None)?;
        if tri.len() % 3 != 0 {
            return Err(Error::invalid(
                "face model array",
                "triangles",
                "length is not a multiple of 3",
            ));
        }
        let triangles = tri.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect();
        let inner_flat = u("inner_landmarks", None)?;
        if inner_flat.len() % 2 != 0 {
            return Err(Error::invalid(
                "face model array",
                "inner_landmarks",
                "length is not even",
            ));
        }
        let inner = inner_flat
            .chunks_exact(2)
            .map(|c| (c[0] as usize, c[1] as usize))
            .collect();
        let total = m
            .contour_row_lengths
            .iter()
            .try_fold(0usize, |acc, &l| acc.checked_add(l))
            .ok_or_else(|| Error::invalid("face model metadata", "contour_row_lengths", "sizes overflow"))?;
        let flat = u("contour_rows", Some(total))?;
        let mut rows = Vec::with_capacity(m.contour_row_lengths.len());
        let mut start = 0;
        for &len in &m.contour_row_lengths {
            rows.push(flat[start..start + len].iter().map(|&v| v as usize).collect());
            start += len;
        }
        let landmarks = LandmarkMap {
            inner,
            contour_landmarks: m.contour_landmarks.clone(),
            contour_rows: ContourRows { rows },
            n_landmarks: m.n_landmarks,
        };
        FaceModel::new(core, triangles, uv, landmarks)
    }
}

fn sized<'a, T>(arr: &'a Vec<T>, name: &str, expected: usize) -> Result<&'a Vec<T>> {
    if arr.len() == expected {
        Ok(arr)
    } else {
        Err(Error::Dimension {
            context: format!("face model array `{name}`"),
            expected,
            got: arr.len(),
        })
    }
}
