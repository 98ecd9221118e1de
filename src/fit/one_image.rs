//! Fitting all of the bilinear model to one image's landmarks (thesis Eq. 3.18-3.19, as when
//! SCDM's training targets are prepared from 2D annotations, and as the 2D detectors of Table
//! 3.3 are turned into meshes): pose and expression with the mean identity, the identity on this
//! one face, then pose and expression again with that identity.

use super::{FitResult, LandmarkFitter, PinholeCamera};
use crate::{Result, Shape};

pub fn fit_single_image(
    fitter: &LandmarkFitter,
    landmarks: &Shape,
    camera: &PinholeCamera,
) -> Result<FitResult> {
    let first = fitter.fit_frame(landmarks, camera, None, None)?;
    let u = fitter.solve_identity_fixed_pose(&[(&first, landmarks)], &first.identity)?;
    fitter.fit_frame(landmarks, camera, Some(&u), Some(&first))
}
