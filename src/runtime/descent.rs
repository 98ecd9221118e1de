//! The cascade at detection time, written once for every fitted detector: from the initial
//! estimate, each stage takes its coordinate steps, each step extracts the shape-indexed HOG at
//! the current landmarks, reduces the residual `Φ̄* - Φ` by the stage basis (in f16 where the
//! model file stored it so; a model that folded the basis into its maps reports none) and lets
//! the model move its estimate by the step's map.
//!
//! SDM, GSDM-PCA and GSDM-SC (`runtime::detector`) take one step per stage, a shape increment
//! from the descent domain its rule picks from the features (Eq. 3.3); SCDM (`runtime::scdm`)
//! takes four, the pose, displacement, expression and identity updates of the domain its yaw
//! picks at the stage's start (Eq. 3.23).

use crate::features::{PreparedImage, StageFeatures};
use crate::model::linear::{HalfProjection, Projection};
use crate::shape::{Shape, Similarity2};
use crate::Result;

/// Buffers a step may use without allocating per face.
#[derive(Clone, Debug, Default)]
pub struct StepScratch {
    /// The step's increment.
    pub delta: Vec<f32>,
    /// The global map's estimate a PCA domain rule needs.
    pub estimate: Vec<f32>,
}

/// What a fitted cascade plugs into the detection loop.
pub trait DescentModel {
    /// The estimate the cascade moves (a shape, or SCDM's parameters).
    type State;

    /// `Φ̄*`, the mean feature at the ground-truth shapes, of stage `stage`'s features.
    fn phi_star(&self, stage: usize) -> &[f32];

    fn stages(&self) -> usize;

    /// Coordinate steps per stage.
    fn steps(&self) -> usize;

    /// The stage's feature basis; `None` keeps the raw residual.
    fn projection(&self, stage: usize) -> Option<&Projection>;

    /// The landmarks of an estimate, where the next features are extracted.
    fn landmarks(&self, state: &Self::State) -> Shape;

    /// The domain a stage's steps use when the estimate entering it decides (SCDM's yaw);
    /// 0 where each step picks its own from the features.
    fn stage_domain(&self, stage: usize, state: &Self::State) -> usize;

    /// Moves `state` by the step's map of the reduced residual `z`; `to_canonical` maps the
    /// image to the mean-shape frame the map works in. Returns the domain used.
    #[allow(clippy::too_many_arguments)]
    fn step(
        &self,
        stage: usize,
        step: usize,
        stage_domain: usize,
        z: &[f32],
        to_canonical: &Similarity2,
        state: &mut Self::State,
        scratch: &mut StepScratch,
    ) -> usize;
}

/// Every step's landmarks (initial first) and the domain each step used, crop pixels.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct DescentTrace {
    pub shapes: Vec<Shape>,
    pub domains: Vec<usize>,
}

/// Runs `model`'s cascade on a prepared crop from `state`, each stage reading its own features
/// from `hog`; `half` holds each stage's basis in f16 where the file stored it so (the same sums
/// as the f32 basis). Returns the final landmarks; every step's landmarks and domain go to
/// `trace` if given.
pub fn descend<M: DescentModel>(
    model: &M,
    hog: &StageFeatures,
    half: &[Option<HalfProjection>],
    crop: &PreparedImage,
    state: &mut M::State,
    mut trace: Option<&mut DescentTrace>,
) -> Result<Shape> {
    let mut shape = model.landmarks(state);
    let mut phi = vec![0.0f32; hog.dim()];
    let mut z = vec![];
    let mut scratch = StepScratch::default();
    if let Some(t) = trace.as_deref_mut() {
        t.shapes.push(shape.clone());
    }
    for k in 0..model.stages() {
        let stage_domain = model.stage_domain(k, state);
        for s in 0..model.steps() {
            let to_canonical = hog.stage(k).extract(crop, &shape, &mut phi)?;
            // ΔΦ = Φ̄* - Φ (Eq. 3.3, 3.24), reduced by the stage basis.
            phi.iter_mut()
                .zip(model.phi_star(k))
                .for_each(|(v, s)| *v = s - *v);
            match (half.get(k).and_then(|h| h.as_ref()), model.projection(k)) {
                (Some(h), _) => {
                    z.resize(h.rows(), 0.0);
                    h.apply(&phi, &mut z);
                }
                (None, Some(p)) => {
                    z.resize(p.rows, 0.0);
                    p.apply(&phi, &mut z);
                }
                (None, None) => {
                    z.clear();
                    z.extend_from_slice(&phi);
                }
            }
            let d = model.step(k, s, stage_domain, &z, &to_canonical, state, &mut scratch);
            shape = model.landmarks(state);
            if let Some(t) = trace.as_deref_mut() {
                t.shapes.push(shape.clone());
                t.domains.push(d);
            }
        }
    }
    Ok(shape)
}

/// Each stage's basis kept in f16 where every weight is an f16 value (as in a model file
/// written without `full_precision`): half the bytes read per step, the same sums.
pub fn half_bases<'a>(
    projections: impl Iterator<Item = Option<&'a Projection>>,
) -> Vec<Option<HalfProjection>> {
    projections
        .map(|p| p.and_then(HalfProjection::from_projection))
        .collect()
}
