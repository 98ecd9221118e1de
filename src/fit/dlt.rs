//! Closed-form initial pose by the direct linear transform (Sec. 4.1.1, Eq. 4.4).
//!
//! Variant: the *calibrated* DLT. Pixels are first mapped through `A^-1` and the reverse radial
//! distortion, so the 12-parameter projective fit `x ~ P X` estimates `P = s [R | t]` directly;
//! both point sets are Hartley-normalised for conditioning, `P` is the right singular vector of
//! the smallest singular value, and `R` is the nearest rotation to the 3x3 block (orthogonal
//! Procrustes: `U V^T` from its SVD, determinant forced to +1) with `s` the mean singular value
//! (the least-squares scale of that rotation). With the focal length known, an RQ split of an
//! uncalibrated `P` would only re-estimate intrinsics that are then thrown away.

use super::camera::PinholeCamera;
use super::rigid::Rigid;
use crate::{Error, Result};
use nalgebra::{DMatrix, Matrix3, Matrix3x4, Matrix4, Vector2, Vector3, Vector4};

/// Below this ratio of the second-smallest to the largest singular value the null space of the
/// DLT system is more than one-dimensional (coplanar or collinear points).
const DEGENERACY_RATIO: f64 = 1e-9;

/// The pose `R, t` with `pixel_j ~ project(R X_j + t)`, from at least six points in general
/// position; degenerate configurations are an error, never NaN.
pub fn dlt_pose(points: &[Vector3<f64>], pixels: &[Vector2<f64>], camera: &PinholeCamera) -> Result<Rigid> {
    let context = "DLT pose";
    if points.len() != pixels.len() {
        return Err(Error::Dimension {
            context: context.into(),
            expected: points.len(),
            got: pixels.len(),
        });
    }
    let n = points.len();
    if n < 6 {
        return Err(Error::numerical(
            context,
            format!("needs at least 6 correspondences, got {n}"),
        ));
    }
    if points.iter().any(|p| !p.iter().all(|v| v.is_finite()))
        || pixels.iter().any(|p| !p.iter().all(|v| v.is_finite()))
    {
        return Err(Error::numerical(context, "non-finite point or pixel"));
    }
    let rays: Vec<Vector2<f64>> = pixels.iter().map(|p| camera.normalise(p)).collect();
    let (t2, rays_n) =
        normalise_2d(&rays).ok_or_else(|| Error::numerical(context, "all image points coincide"))?;
    let (t3, points_n) =
        normalise_3d(points).ok_or_else(|| Error::numerical(context, "all 3D points coincide"))?;

    let mut a = DMatrix::<f64>::zeros(2 * n, 12);
    for (j, (x, q)) in points_n.iter().zip(&rays_n).enumerate() {
        let xh = [x.x, x.y, x.z, 1.0];
        for k in 0..4 {
            // x p3.X - p1.X = 0 and y p3.X - p2.X = 0
            a[(2 * j, k)] = -xh[k];
            a[(2 * j, 8 + k)] = q.x * xh[k];
            a[(2 * j + 1, 4 + k)] = -xh[k];
            a[(2 * j + 1, 8 + k)] = q.y * xh[k];
        }
    }
    let svd = a.svd(false, true);
    let v_t = svd
        .v_t
        .ok_or_else(|| Error::numerical(context, "SVD did not converge"))?;
    let sv = &svd.singular_values;
    let mut order: Vec<usize> = (0..12).collect();
    order.sort_by(|&i, &j| sv[i].total_cmp(&sv[j]));
    let (smallest, second, largest) = (order[0], order[1], order[11]);
    if sv[second] <= DEGENERACY_RATIO * sv[largest] {
        return Err(Error::numerical(
            context,
            "degenerate configuration (coplanar or collinear points): the projective fit is not unique",
        ));
    }
    let p_n = Matrix3x4::from_fn(|r, c| v_t[(smallest, 4 * r + c)]);
    let mut p = t2
        .try_inverse()
        .ok_or_else(|| Error::numerical(context, "singular 2D normalisation"))?
        * p_n
        * t3;

    // P is defined up to sign: choose the one that puts the points in front of the camera
    let in_front = points
        .iter()
        .filter(|x| (p * Vector4::new(x.x, x.y, x.z, 1.0)).z > 0.0)
        .count();
    if 2 * in_front < n {
        p = -p;
    }
    let m: Matrix3<f64> = p.fixed_columns::<3>(0).into_owned();
    let svd = m.svd(true, true);
    let (u, v_t) = match (svd.u, svd.v_t) {
        (Some(u), Some(v_t)) => (u, v_t),
        _ => {
            return Err(Error::numerical(
                context,
                "SVD of the rotation block did not converge",
            ))
        }
    };
    let det = (u * v_t).determinant();
    let rotation = u * Matrix3::from_diagonal(&Vector3::new(1.0, 1.0, det.signum())) * v_t;
    let scale = svd.singular_values.sum() / 3.0;
    if !(scale.is_finite() && scale > 0.0) {
        return Err(Error::numerical(context, "the projective fit has no scale"));
    }
    let translation = p.column(3) / scale;
    let pose = Rigid {
        rotation,
        translation,
    };
    if !pose
        .rotation
        .iter()
        .chain(pose.translation.iter())
        .all(|v| v.is_finite())
    {
        return Err(Error::numerical(context, "non-finite pose"));
    }
    Ok(pose)
}

/// Centroid to the origin, mean distance sqrt(2); `None` without spread.
fn normalise_2d(pts: &[Vector2<f64>]) -> Option<(Matrix3<f64>, Vec<Vector2<f64>>)> {
    let c = pts.iter().sum::<Vector2<f64>>() / pts.len() as f64;
    let d = pts.iter().map(|p| (p - c).norm()).sum::<f64>() / pts.len() as f64;
    if d <= 1e-300 || !d.is_finite() {
        return None;
    }
    let s = std::f64::consts::SQRT_2 / d;
    let t = Matrix3::new(s, 0.0, -s * c.x, 0.0, s, -s * c.y, 0.0, 0.0, 1.0);
    Some((t, pts.iter().map(|p| (p - c) * s).collect()))
}

/// Centroid to the origin, mean distance sqrt(3); `None` without spread.
fn normalise_3d(pts: &[Vector3<f64>]) -> Option<(Matrix4<f64>, Vec<Vector3<f64>>)> {
    let c = pts.iter().sum::<Vector3<f64>>() / pts.len() as f64;
    let d = pts.iter().map(|p| (p - c).norm()).sum::<f64>() / pts.len() as f64;
    if d <= 1e-300 || !d.is_finite() {
        return None;
    }
    let s = 3f64.sqrt() / d;
    let mut t = Matrix4::identity() * s;
    t[(3, 3)] = 1.0;
    t.fixed_view_mut::<3, 1>(0, 3).copy_from(&(-c * s));
    Some((t, pts.iter().map(|p| (p - c) * s).collect()))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::fit::rigid::rotation_angle_between;
    use rand::{Rng, SeedableRng};

    fn cloud(n: usize, seed: u64) -> Vec<Vector3<f64>> {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        (0..n)
            .map(|_| {
                Vector3::new(
                    rng.gen_range(-70.0..70.0),
                    rng.gen_range(-90.0..90.0),
                    rng.gen_range(-40.0..40.0),
                )
            })
            .collect()
    }

    #[test]
    fn dlt_on_noise_free_points_is_exact() {
        let camera = PinholeCamera {
            k1: -0.1,
            k2: 0.02,
            ..PinholeCamera::centred(500.0, 256, 256)
        };
        let truth = Rigid::from_euler(0.3, -0.9, 0.2, Vector3::new(12.0, -8.0, 650.0));
        let pts = cloud(20, 3);
        let px: Vec<_> = pts
            .iter()
            .map(|p| camera.project(&truth.apply(p)).unwrap())
            .collect();
        let pose = dlt_pose(&pts, &px, &camera).unwrap();
        assert!(rotation_angle_between(&pose.rotation, &truth.rotation) < 1e-8);
        assert!((pose.translation - truth.translation).norm() < 1e-6);
    }

    #[test]
    fn dlt_rejects_degenerate_configurations() {
        let camera = PinholeCamera::centred(500.0, 256, 256);
        let truth = Rigid::from_euler(0.1, 0.2, 0.0, Vector3::new(0.0, 0.0, 500.0));
        let mut planar = cloud(12, 5);
        for p in &mut planar {
            p.z = 0.0;
        }
        let px: Vec<_> = planar
            .iter()
            .map(|p| camera.project(&truth.apply(p)).unwrap())
            .collect();
        assert!(matches!(
            dlt_pose(&planar, &px, &camera),
            Err(Error::Numerical { .. })
        ));
        let few = cloud(5, 1);
        let px: Vec<_> = few
            .iter()
            .map(|p| camera.project(&truth.apply(p)).unwrap())
            .collect();
        assert!(dlt_pose(&few, &px, &camera).is_err());
        let same = vec![Vector3::new(1.0, 2.0, 3.0); 8];
        assert!(dlt_pose(&same, &[Vector2::new(5.0, 5.0); 8], &camera).is_err());
    }
}
