//! The perspective camera of the fitter with optional two-term radial distortion (Eq. 4.15),
//! and the analytic Jacobian of a projected pixel with respect to its camera-space point.

use nalgebra::{Matrix2x3, Vector2, Vector3};

/// Points closer to the image plane than this (in model units) are behind the camera.
pub const MIN_DEPTH: f64 = 1e-9;

/// Intrinsics `A = [fx 0 cx; 0 fy cy; 0 0 1]` (Sec. 5.2.1) and radial terms `k1, k2` (Eq. 4.15).
/// Pixels follow facecap's 0-based convention.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PinholeCamera {
    pub fx: f64,
    pub fy: f64,
    pub cx: f64,
    pub cy: f64,
    pub k1: f64,
    pub k2: f64,
}

impl PinholeCamera {
    /// A distortion-free camera with square pixels and the principal point at the image centre.
    pub fn centred(focal: f64, width: u32, height: u32) -> Self {
        PinholeCamera {
            fx: focal,
            fy: focal,
            cx: 0.5 * (width as f64 - 1.0),
            cy: 0.5 * (height as f64 - 1.0),
            k1: 0.0,
            k2: 0.0,
        }
    }

    pub fn has_distortion(&self) -> bool {
        self.k1 != 0.0 || self.k2 != 0.0
    }

    /// The pixel of a camera-space point; `None` behind the camera.
    pub fn project(&self, p: &Vector3<f64>) -> Option<Vector2<f64>> {
        if p.z <= MIN_DEPTH {
            return None;
        }
        let (xn, yn) = (p.x / p.z, p.y / p.z);
        let r2 = xn * xn + yn * yn;
        let d = 1.0 + self.k1 * r2 + self.k2 * r2 * r2;
        Some(Vector2::new(
            self.fx * xn * d + self.cx,
            self.fy * yn * d + self.cy,
        ))
    }

    /// The pixel and its 2x3 derivative with respect to the camera-space point.
    pub fn project_with_jacobian(&self, p: &Vector3<f64>) -> Option<(Vector2<f64>, Matrix2x3<f64>)> {
        if p.z <= MIN_DEPTH {
            return None;
        }
        let iz = 1.0 / p.z;
        let (xn, yn) = (p.x * iz, p.y * iz);
        let r2 = xn * xn + yn * yn;
        let d = 1.0 + self.k1 * r2 + self.k2 * r2 * r2;
        // d(d)/d(r2), then the chain through r2 = xn^2 + yn^2
        let dd = self.k1 + 2.0 * self.k2 * r2;
        let (a, b, c) = (d + 2.0 * xn * xn * dd, 2.0 * xn * yn * dd, d + 2.0 * yn * yn * dd);
        // [du/dxn du/dyn; dv/dxn dv/dyn] times d(xn, yn)/d(X, Y, Z)
        let (m00, m01, m10, m11) = (self.fx * a, self.fx * b, self.fy * b, self.fy * c);
        let jac = Matrix2x3::new(
            m00 * iz,
            m01 * iz,
            -(m00 * xn + m01 * yn) * iz,
            m10 * iz,
            m11 * iz,
            -(m10 * xn + m11 * yn) * iz,
        );
        let pixel = Vector2::new(self.fx * xn * d + self.cx, self.fy * yn * d + self.cy);
        Some((pixel, jac))
    }

    /// The undistorted normalised coordinates `(X/Z, Y/Z)` of a pixel, inverting Eq. 4.15 by
    /// fixed-point iteration (the "reverse distortion" applied to L before Eq. 4.17).
    pub fn normalise(&self, pixel: &Vector2<f64>) -> Vector2<f64> {
        let dist = Vector2::new((pixel.x - self.cx) / self.fx, (pixel.y - self.cy) / self.fy);
        if !self.has_distortion() {
            return dist;
        }
        let mut und = dist;
        for _ in 0..20 {
            let r2 = und.norm_squared();
            let d = 1.0 + self.k1 * r2 + self.k2 * r2 * r2;
            let next = dist / d;
            if (next - und).norm() < 1e-14 {
                return next;
            }
            und = next;
        }
        und
    }
}

impl From<&crate::face3d::Camera> for PinholeCamera {
    fn from(c: &crate::face3d::Camera) -> Self {
        PinholeCamera {
            fx: c.fx as f64,
            fy: c.fy as f64,
            cx: c.cx as f64,
            cy: c.cy as f64,
            k1: c.k1 as f64,
            k2: c.k2 as f64,
        }
    }
}

impl From<&PinholeCamera> for crate::face3d::Camera {
    fn from(c: &PinholeCamera) -> Self {
        crate::face3d::Camera {
            fx: c.fx as f32,
            fy: c.fy as f32,
            cx: c.cx as f32,
            cy: c.cy as f32,
            k1: c.k1 as f32,
            k2: c.k2 as f32,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn numeric_jacobian(cam: &PinholeCamera, p: &Vector3<f64>) -> Matrix2x3<f64> {
        let h = 1e-6;
        let mut jac = Matrix2x3::zeros();
        for k in 0..3 {
            let mut hi = *p;
            let mut lo = *p;
            hi[k] += h;
            lo[k] -= h;
            let d = (cam.project(&hi).unwrap() - cam.project(&lo).unwrap()) / (2.0 * h);
            jac.set_column(k, &d);
        }
        jac
    }

    #[test]
    fn projection_jacobian_matches_central_differences_with_and_without_distortion() {
        let plain = PinholeCamera::centred(520.0, 256, 256);
        let distorted = PinholeCamera {
            k1: -0.21,
            k2: 0.07,
            fy: 540.0,
            ..plain
        };
        for cam in [plain, distorted] {
            for p in [
                Vector3::new(30.0, -20.0, 500.0),
                Vector3::new(-120.0, 90.0, 300.0),
            ] {
                let (_, jac) = cam.project_with_jacobian(&p).unwrap();
                let num = numeric_jacobian(&cam, &p);
                assert!(
                    (jac - num).abs().max() < 1e-6 * jac.abs().max().max(1.0),
                    "{jac} vs {num}"
                );
            }
        }
    }

    #[test]
    fn normalise_inverts_projection() {
        let cam = PinholeCamera {
            k1: -0.18,
            k2: 0.05,
            ..PinholeCamera::centred(400.0, 320, 240)
        };
        let p = Vector3::new(80.0, -45.0, 350.0);
        let n = cam.normalise(&cam.project(&p).unwrap());
        assert!((n - Vector2::new(p.x / p.z, p.y / p.z)).norm() < 1e-10);
    }

    #[test]
    fn points_behind_the_camera_do_not_project() {
        let cam = PinholeCamera::centred(500.0, 100, 100);
        assert!(cam.project(&Vector3::new(1.0, 1.0, -5.0)).is_none());
        assert!(cam.project_with_jacobian(&Vector3::new(1.0, 1.0, 0.0)).is_none());
    }
}
