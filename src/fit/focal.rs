//! The focal length in closed form given every other parameter (Eq. 4.14 / 4.19).
//!
//! With the camera-space points fixed, a pixel is `c + f (1, a) * q` where `q` is the distorted
//! normalised coordinate and `a = fy / fx` the pixel aspect, so the weighted least-squares focal
//! length is `f = sum w (L - c).(1, a)q / sum w |(1, a)q|^2`: the ratio form of Eq. 4.19 made
//! exact for least squares.

use super::camera::PinholeCamera;
use crate::{Error, Result};
use nalgebra::{Vector2, Vector3};

/// One frame's camera-space landmark points, observed pixels and per-landmark weights.
pub struct FocalObservation<'a> {
    pub points: &'a [Vector3<f64>],
    pub targets: &'a [Vector2<f64>],
    pub weights: &'a [f64],
}

/// The focal length `fx` (with `fy / fx` kept) that best explains all observations.
pub fn solve_focal(observations: &[FocalObservation<'_>], camera: &PinholeCamera) -> Result<f64> {
    let aspect = camera.fy / camera.fx;
    let (mut num, mut den) = (0.0, 0.0);
    for obs in observations {
        if obs.points.len() != obs.targets.len() || obs.weights.len() != obs.targets.len() {
            return Err(Error::Dimension {
                context: "focal length observation (points, targets, weights)".into(),
                expected: obs.points.len(),
                got: obs.targets.len().min(obs.weights.len()),
            });
        }
        for ((p, l), w) in obs.points.iter().zip(obs.targets).zip(obs.weights) {
            if p.z <= super::camera::MIN_DEPTH {
                return Err(Error::numerical(
                    "focal length",
                    "a landmark lies behind the camera",
                ));
            }
            let (xn, yn) = (p.x / p.z, p.y / p.z);
            let r2 = xn * xn + yn * yn;
            let d = 1.0 + camera.k1 * r2 + camera.k2 * r2 * r2;
            let (qx, qy) = (xn * d, aspect * yn * d);
            num += w * ((l.x - camera.cx) * qx + (l.y - camera.cy) * qy);
            den += w * (qx * qx + qy * qy);
        }
    }
    let f = num / den;
    if !(den > 1e-300 && f.is_finite() && f > 0.0) {
        return Err(Error::numerical(
            "focal length",
            format!("no positive focal length explains the landmarks (estimate {f})"),
        ));
    }
    Ok(f)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn focal_is_recovered_exactly_from_consistent_projections() {
        let truth = PinholeCamera {
            fy: 636.0,
            k1: -0.1,
            ..PinholeCamera::centred(600.0, 320, 240)
        };
        let guess = PinholeCamera {
            fx: 450.0,
            fy: 477.0,
            ..truth
        };
        let pts: Vec<Vector3<f64>> = (0..12)
            .map(|i| {
                Vector3::new(
                    -60.0 + 11.0 * i as f64,
                    40.0 - 7.0 * i as f64,
                    500.0 + 5.0 * i as f64,
                )
            })
            .collect();
        let targets: Vec<_> = pts.iter().map(|p| truth.project(p).unwrap()).collect();
        let w = vec![1.0; pts.len()];
        let obs = [FocalObservation {
            points: &pts,
            targets: &targets,
            weights: &w,
        }];
        let f = solve_focal(&obs, &guess).unwrap();
        assert!((f - 600.0).abs() < 1e-9);
    }

    #[test]
    fn focal_rejects_points_on_the_optical_axis() {
        let cam = PinholeCamera::centred(500.0, 100, 100);
        let pts = vec![Vector3::new(0.0, 0.0, 100.0); 3];
        let targets = vec![Vector2::new(49.5, 49.5); 3];
        let w = vec![1.0; 3];
        let obs = [FocalObservation {
            points: &pts,
            targets: &targets,
            weights: &w,
        }];
        assert!(solve_focal(&obs, &cam).is_err());
    }
}
