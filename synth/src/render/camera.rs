//! The pinhole camera with radial distortion of thesis Eq. 4.15.

use serde::{Deserialize, Serialize};

/// Intrinsics of a pinhole camera in pixels, with the two radial distortion coefficients of
/// Eq. 4.15 applied to the normalised image coordinates `X/Z, Y/Z`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Intrinsics {
    pub fx: f32,
    pub fy: f32,
    pub cx: f32,
    pub cy: f32,
    pub k1: f32,
    pub k2: f32,
}

impl Intrinsics {
    /// Square pixels, no distortion, principal point at the image centre.
    pub fn centred(focal: f32, width: u32, height: u32) -> Self {
        Intrinsics {
            fx: focal,
            fy: focal,
            cx: 0.5 * (width as f32 - 1.0),
            cy: 0.5 * (height as f32 - 1.0),
            k1: 0.0,
            k2: 0.0,
        }
    }

    /// Projects a camera-space point; `None` behind the camera (`z <= 0`).
    pub fn project(&self, p: [f32; 3]) -> Option<[f32; 2]> {
        if p[2] <= 0.0 || !p[2].is_finite() {
            return None;
        }
        let xn = p[0] / p[2];
        let yn = p[1] / p[2];
        let r2 = xn * xn + yn * yn;
        // Eq. 4.15: D(X') = f X' (1 + k1 r^2 + k2 r^4)
        let d = 1.0 + self.k1 * r2 + self.k2 * r2 * r2;
        Some([self.fx * xn * d + self.cx, self.fy * yn * d + self.cy])
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn undistorted_projection_is_the_pinhole_model() {
        let k = Intrinsics::centred(500.0, 257, 257);
        let p = k.project([10.0, -20.0, 500.0]).unwrap_or([f32::NAN; 2]);
        assert!((p[0] - (128.0 + 10.0)).abs() < 1e-4);
        assert!((p[1] - (128.0 - 20.0)).abs() < 1e-4);
        assert!(k.project([0.0, 0.0, -1.0]).is_none());
    }

    #[test]
    fn distortion_scales_the_radius_by_the_polynomial() {
        let mut k = Intrinsics::centred(100.0, 1, 1);
        k.k1 = 0.1;
        k.k2 = 0.01;
        let p = k.project([1.0, 1.0, 1.0]).unwrap_or([f32::NAN; 2]);
        // r^2 = 2: 1 + 0.2 + 0.04 = 1.24
        assert!((p[0] - 124.0).abs() < 1e-3 && (p[1] - 124.0).abs() < 1e-3);
    }
}
