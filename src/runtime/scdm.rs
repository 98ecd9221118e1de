//! SCDM at run time (thesis Eq. 3.23): from the mean parameters, every stage updates the pose,
//! then the displacements, the expression and the identity, each from HOG features extracted at
//! the landmarks `s(P)` of the parameters updated so far. Returns the 2D landmarks, the pose,
//! the bilinear coefficients and, given the full face model, the mesh.

use crate::face3d::{Blendshapes, Camera, FaceModel, Pose};
use crate::features::transform_box;
use crate::features::{PreparedImage, ShapeIndexedHog, StageFeatures};
use crate::model::linear::{HalfProjection, Projection};
use crate::model::scdm::{Block, FaceParams, ScdmModel};
use crate::runtime::descent::{descend, half_bases, DescentModel, DescentTrace, StepScratch};
use crate::shape::{BBox, Shape, Similarity2};
use crate::{Error, Result};
use image::GrayImage;
use rayon::prelude::*;
use std::path::Path;

/// What one SCDM detection recovers.
#[derive(Clone, Debug, PartialEq)]
pub struct ScdmFit {
    /// 2D landmarks in image pixels, `s(P)`.
    pub shape: Shape,
    /// The parameters in the model's crop frame.
    pub params: FaceParams,
    /// Rotation and translation, camera space (the same for the crop and the image).
    pub pose: Pose,
    /// The nominal camera in image pixels under which `pose` projects to `shape` (minus `D`).
    pub camera: Camera,
    /// Full-mesh vertex of every landmark at the final pose.
    pub landmark_vertices: Vec<usize>,
    /// Landmarks after every coordinate step, image pixels: `1 + 4 * stages` shapes.
    pub history: Vec<Shape>,
}

impl ScdmFit {
    pub fn identity(&self) -> &[f32] {
        &self.params.identity
    }

    pub fn expression(&self) -> &[f32] {
        &self.params.expression
    }
}

pub struct ScdmDetector {
    model: ScdmModel,
    hog: StageFeatures,
    /// `C ×2 ū` and the landmark-vertex positions of `P̄`, shared by every detection.
    mean_person: Blendshapes,
    /// Each stage's basis kept in f16 when the file stored it so (half the bytes read per step;
    /// the same sums as the f32 path).
    half: Vec<Option<HalfProjection>>,
}

impl ScdmDetector {
    pub fn new(model: ScdmModel) -> Result<ScdmDetector> {
        let g = &model.geometry;
        let mean_person = g.person(&model.mean.identity);
        let mean_shape = g.shape(&model.mean, &g.positions(&mean_person, &model.mean.expression));
        let hog = ShapeIndexedHog::new(model.hog.check()?, &mean_shape)?;
        if hog.dim() != model.phi_star.len() {
            return Err(Error::Dimension {
                context: "SCDM mean feature".into(),
                expected: hog.dim(),
                got: model.phi_star.len(),
            });
        }
        let half = half_bases(model.stages.iter().map(|st| Some(&st.projection)));
        Ok(ScdmDetector {
            model,
            hog: StageFeatures::shared(hog),
            mean_person,
            half,
        })
    }

    pub fn load(path: impl AsRef<Path>) -> Result<ScdmDetector> {
        ScdmDetector::new(ScdmModel::read(path.as_ref())?)
    }

    pub fn model(&self) -> &ScdmModel {
        &self.model
    }

    /// SCDM on one face box.
    pub fn detect(&self, image: &GrayImage, bbox: &BBox) -> Result<ScdmFit> {
        if !bbox.is_valid() || image.width() == 0 || image.height() == 0 {
            return Err(Error::invalid(
                "face box",
                format!("{bbox:?} in a {}x{} image", image.width(), image.height()),
                "must be finite, positive and inside a non-empty image",
            ));
        }
        let crop = &self.model.crop;
        let (data, to_crop) = crop.sample(image, bbox);
        let side = crop.side();
        let prepared = PreparedImage::from_gray(side, side, data)?;
        let (params, history, subset) = self.run_prepared(&prepared, &transform_box(bbox, &to_crop))?;
        let back = to_crop.inverse();
        let history: Vec<Shape> = history.iter().map(|s| s.transformed(&back)).collect();
        let g = &self.model.geometry;
        Ok(ScdmFit {
            shape: history.last().cloned().unwrap_or_else(|| Shape::zeros(0)),
            pose: g.pose(&params),
            camera: crop_camera_in_image(&g.camera(), &to_crop),
            landmark_vertices: self.model.full_mesh_vertices(&subset),
            params,
            history,
        })
    }

    /// The coordinate descent on a prepared crop; shapes in crop pixels. The box is unused by
    /// the descent itself (the crop already normalises it) but kept for API symmetry with the
    /// cascade detector.
    pub fn run_prepared(
        &self,
        crop: &PreparedImage,
        _box_in_crop: &BBox,
    ) -> Result<(FaceParams, Vec<Shape>, Vec<usize>)> {
        let g = &self.model.geometry;
        let positions = g.positions(&self.mean_person, &self.model.mean.expression);
        let mut state = ScdmState {
            params: self.model.mean.clone(),
            person: self.mean_person.clone(),
            positions,
        };
        let mut trace = DescentTrace::default();
        descend(
            &self.model,
            &self.hog,
            &self.half,
            crop,
            &mut state,
            Some(&mut trace),
        )?;
        let (_, subset) = g.projected(&state.params, &state.positions);
        Ok((state.params, trace.shapes, subset))
    }

    /// Many faces in parallel, one result per face.
    pub fn detect_batch(&self, faces: &[(&GrayImage, BBox)]) -> Vec<Result<ScdmFit>> {
        faces.par_iter().map(|(img, b)| self.detect(img, b)).collect()
    }

    /// The fitted mesh in camera space (`R V + t`) from the full face model, which must be the
    /// one the SCDM was trained with (same knobs and landmark vertices).
    pub fn mesh(&self, face: &FaceModel, fit: &ScdmFit) -> Result<Vec<[f32; 3]>> {
        let g = &self.model.geometry;
        if face.core.n_id() != g.n_id() || face.core.n_exp() != g.n_exp() {
            return Err(Error::Dimension {
                context: "face model knobs (identity x expression) vs the SCDM model".into(),
                expected: g.n_id() * g.n_exp(),
                got: face.core.n_id() * face.core.n_exp(),
            });
        }
        if let Some(&v) = g.landmarks.vertices.iter().find(|&&v| v >= face.n_vertices()) {
            return Err(Error::invalid(
                "face model",
                format!("{} vertices", face.n_vertices()),
                format!("the SCDM model refers to vertex {v}"),
            ));
        }
        Ok(face
            .core
            .mesh(&fit.params.identity, &fit.params.expression)
            .into_iter()
            .map(|v| fit.pose.apply(v))
            .collect())
    }
}

/// The crop camera seen from the image: the crop is `x_c = s x + t`, so the focal divides by
/// `s` and the principal point maps back through the inverse.
pub fn crop_camera_in_image(cam: &Camera, to_crop: &Similarity2) -> Camera {
    let back = to_crop.inverse();
    let s = to_crop.scale();
    let c = back.apply([cam.cx, cam.cy]);
    Camera {
        fx: cam.fx / s,
        fy: cam.fy / s,
        cx: c[0],
        cy: c[1],
        k1: 0.0,
        k2: 0.0,
    }
}

/// The estimate SCDM moves: the parameters, the person `C ×2 u` of their identity and the
/// landmark-vertex positions of their identity and expression.
pub struct ScdmState {
    pub params: FaceParams,
    pub person: Blendshapes,
    pub positions: Vec<[f32; 3]>,
}

/// SCDM in the detection loop: four steps per stage, each block's map of the domain the yaw
/// entering the stage picks (Eq. 3.23).
impl DescentModel for ScdmModel {
    type State = ScdmState;

    fn phi_star(&self, _stage: usize) -> &[f32] {
        &self.phi_star
    }

    fn stages(&self) -> usize {
        self.stages.len()
    }

    fn steps(&self) -> usize {
        Block::ALL.len()
    }

    fn projection(&self, stage: usize) -> Option<&Projection> {
        Some(&self.stages[stage].projection)
    }

    fn landmarks(&self, s: &ScdmState) -> Shape {
        self.geometry.shape(&s.params, &s.positions)
    }

    fn stage_domain(&self, stage: usize, s: &ScdmState) -> usize {
        self.stages[stage].domain_of(&s.params)
    }

    fn step(
        &self,
        stage: usize,
        step: usize,
        stage_domain: usize,
        z: &[f32],
        to_canonical: &Similarity2,
        s: &mut ScdmState,
        scratch: &mut StepScratch,
    ) -> usize {
        let g = &self.geometry;
        let (b, map) = (Block::ALL[step], &self.stages[stage].domains[stage_domain][step]);
        let delta = &mut scratch.delta;
        delta.resize(map.d_out, 0.0);
        map.apply(z, delta);
        b.from_canonical(delta, to_canonical);
        s.params.apply(b, delta);
        match b {
            Block::Identity => {
                s.person = g.person(&s.params.identity);
                s.positions = g.positions(&s.person, &s.params.expression);
            }
            Block::Expression => s.positions = g.positions(&s.person, &s.params.expression),
            _ => {}
        }
        stage_domain
    }
}
