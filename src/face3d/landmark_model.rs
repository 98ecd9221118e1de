//! The part of a face model that landmark fitting touches: the bilinear core restricted to the
//! inner landmark vertices and the contour candidates, with the landmark map re-indexed into
//! that subset. Evaluating it costs a few hundred vertices instead of the whole mesh.

use super::bilinear::BilinearCore;
use super::camera::{Camera, Pose};
use super::contour::ContourRows;
use super::face_model::FaceModel;
use super::landmarks::LandmarkMap;
use crate::Shape;
use std::collections::HashMap;

#[derive(Clone, Debug, PartialEq)]
pub struct LandmarkModel {
    /// The core over `vertices` only (same knobs as the full model).
    pub core: BilinearCore,
    /// Landmark map whose vertex indices point into `vertices`.
    pub map: LandmarkMap,
    /// Subset index -> full-mesh vertex.
    pub vertices: Vec<usize>,
}

impl LandmarkModel {
    pub fn new(model: &FaceModel) -> LandmarkModel {
        Self::with_row_stride(model, 1)
    }

    /// As [`new`](Self::new) keeping every `stride`-th vertex of each contour row (and its
    /// last), for models that store the subset: the silhouette is then sampled a little more
    /// coarsely, and the 2D displacements of the SCDM absorb the difference.
    pub fn with_row_stride(model: &FaceModel, stride: usize) -> LandmarkModel {
        let stride = stride.max(1);
        let mut vertices = Vec::new();
        let mut index: HashMap<usize, usize> = HashMap::new();
        let mut local = |v: usize, vertices: &mut Vec<usize>| {
            *index.entry(v).or_insert_with(|| {
                vertices.push(v);
                vertices.len() - 1
            })
        };
        let lm = &model.landmarks;
        let inner = lm
            .inner
            .iter()
            .map(|&(l, v)| (l, local(v, &mut vertices)))
            .collect();
        let rows = lm
            .contour_rows
            .rows
            .iter()
            .map(|r| {
                r.iter()
                    .enumerate()
                    .filter(|&(k, _)| k % stride == 0 || k + 1 == r.len())
                    .map(|(_, &v)| local(v, &mut vertices))
                    .collect()
            })
            .collect();
        LandmarkModel {
            core: model.core.restrict(&vertices),
            map: LandmarkMap {
                inner,
                contour_landmarks: lm.contour_landmarks.clone(),
                contour_rows: ContourRows { rows },
                n_landmarks: lm.n_landmarks,
            },
            vertices,
        }
    }

    /// Model-space positions of every subset vertex for identity `u`, expression `e`.
    pub fn positions(&self, u: &[f32], e: &[f32]) -> Vec<[f32; 3]> {
        self.core.mesh(u, e)
    }

    /// Landmark -> subset index for the given positions seen through `pose` and `camera`.
    pub fn landmark_indices(&self, positions: &[[f32; 3]], pose: &Pose, camera: &Camera) -> Vec<usize> {
        self.map.vertices_for(|k| pose.project(camera, positions[k]))
    }

    /// Landmark -> full-mesh vertex, as `FaceModel::landmark_vertices`.
    pub fn landmark_vertices(&self, u: &[f32], e: &[f32], pose: &Pose, camera: &Camera) -> Vec<usize> {
        let p = self.positions(u, e);
        self.landmark_indices(&p, pose, camera)
            .into_iter()
            .map(|k| self.vertices[k])
            .collect()
    }

    /// Eq. 3.17 without the 2D displacement, as `FaceModel::landmarks_2d`.
    pub fn landmarks_2d(&self, u: &[f32], e: &[f32], pose: &Pose, camera: &Camera) -> Shape {
        let p = self.positions(u, e);
        let pts: Vec<[f32; 2]> = self
            .landmark_indices(&p, pose, camera)
            .into_iter()
            .map(|k| pose.project(camera, p[k]))
            .collect();
        Shape::from_points(&pts)
    }
}
