//! What facefit writes per frame: the mesh (OBJ and PLY) and a JSON record of pose and
//! coefficients.

use anyhow::{Context, Result};
use facecap::face3d::{write_obj, write_ply};
use facecap::fit::{FitResult, LandmarkFitter};
use serde::Serialize;
use std::path::Path;

/// The JSON record of one fitted frame.
#[derive(Serialize)]
pub struct FrameRecord<'a> {
    pub source: String,
    /// `(yaw, pitch, roll)` in degrees, face3d's convention (`Pose::euler`).
    pub euler_deg: [f32; 3],
    /// Row-major 3x3 rotation, model to camera.
    pub rotation: [[f64; 3]; 3],
    pub translation: [f64; 3],
    pub focal: f64,
    pub expression: &'a [f64],
    pub identity: &'a [f64],
    pub landmark_vertices: &'a [usize],
    pub residuals_px: &'a [f64],
    pub mean_residual_px: f64,
    pub iterations: usize,
    pub converged: bool,
}

/// Serialise `value` as pretty JSON through the atomic writer.
pub fn write_json(path: &Path, value: &impl Serialize) -> Result<()> {
    let text = serde_json::to_string_pretty(value).context("serialising JSON")?;
    facecap::io::write_atomic_bytes(path, text.as_bytes())
        .with_context(|| format!("writing {}", path.display()))
}

/// Write `<dir>/<stem>.obj`, `.ply` and `.json` for one fit.
pub fn write_frame(
    dir: &Path,
    stem: &str,
    source: &Path,
    fitter: &LandmarkFitter,
    fit: &FitResult,
) -> Result<()> {
    let model = fitter.model();
    let u: Vec<f32> = fit.identity.iter().map(|&v| v as f32).collect();
    let e: Vec<f32> = fit.expression.iter().map(|&v| v as f32).collect();
    let pose = fit.face3d_pose();
    // the mesh in camera space, so it overlays the image through the fitted camera
    let mesh: Vec<[f32; 3]> = model
        .core
        .mesh(&u, &e)
        .into_iter()
        .map(|p| pose.apply(p))
        .collect();
    let obj = dir.join(format!("{stem}.obj"));
    write_obj(&obj, &mesh, &model.triangles, Some(&model.uv))
        .with_context(|| format!("writing {}", obj.display()))?;
    let ply = dir.join(format!("{stem}.ply"));
    write_ply(&ply, &mesh, &model.triangles, None).with_context(|| format!("writing {}", ply.display()))?;
    let (yaw, pitch, roll) = pose.euler();
    let r = &fit.pose.rotation;
    let record = FrameRecord {
        source: source.display().to_string(),
        euler_deg: [yaw, pitch, roll],
        rotation: [0, 1, 2].map(|i| [r[(i, 0)], r[(i, 1)], r[(i, 2)]]),
        translation: [
            fit.pose.translation.x,
            fit.pose.translation.y,
            fit.pose.translation.z,
        ],
        focal: fit.focal(),
        expression: &fit.expression,
        identity: &fit.identity,
        landmark_vertices: &fit.landmark_vertices,
        residuals_px: &fit.residuals,
        mean_residual_px: fit.mean_residual(),
        iterations: fit.iterations,
        converged: fit.converged,
    };
    write_json(&dir.join(format!("{stem}.json")), &record)
}
