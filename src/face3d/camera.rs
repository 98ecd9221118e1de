//! Pinhole camera with radial distortion (Eq. 4.3, 4.15) and rigid head pose (Eq. 3.16).
//!
//! Camera space: the camera sits at the origin looking down +z, x to the image right, y to the
//! image bottom (a right-handed frame, as in OpenCV). Model space uses the same axes for a face
//! seen frontally: +x toward the subject's left (image right), +y down, +z from the face toward
//! the back of the head, so `Pose::identity()` plus a +z translation is a frontal view.

use nalgebra::{Matrix3, Rotation3, Vector3};
use serde::{Deserialize, Serialize};

/// Intrinsics in pixels; `project` returns 0-based pixel coordinates (the centre of the
/// top-left pixel is (0, 0)), so an image's centre is `((w - 1) / 2, (h - 1) / 2)`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Camera {
    pub fx: f32,
    pub fy: f32,
    pub cx: f32,
    pub cy: f32,
    /// Radial distortion (Eq. 4.15): `x_d = x (1 + k1 r^2 + k2 r^4)` on normalised coordinates.
    pub k1: f32,
    pub k2: f32,
}

impl Camera {
    /// Square pixels, no distortion, principal point at the image centre.
    pub fn pinhole(focal: f32, width: u32, height: u32) -> Camera {
        Camera {
            fx: focal,
            fy: focal,
            cx: (width as f32 - 1.0) * 0.5,
            cy: (height as f32 - 1.0) * 0.5,
            k1: 0.0,
            k2: 0.0,
        }
    }

    /// The focal length (pixels) that makes a horizontal field of view of `fov_deg` degrees.
    pub fn focal_for_fov(width: u32, fov_deg: f32) -> f32 {
        0.5 * width as f32 / (0.5 * fov_deg.to_radians()).tan()
    }

    fn distortion(&self, r2: f32) -> f32 {
        1.0 + self.k1 * r2 + self.k2 * r2 * r2
    }

    /// Eq. 4.3 / 4.15: camera-space point to pixel. Points at or behind the camera plane give
    /// non-finite coordinates; use `project_checked` where that can happen.
    pub fn project(&self, p: [f32; 3]) -> [f32; 2] {
        let (x, y) = (p[0] / p[2], p[1] / p[2]);
        let d = self.distortion(x * x + y * y);
        [self.fx * x * d + self.cx, self.fy * y * d + self.cy]
    }

    pub fn project_checked(&self, p: [f32; 3]) -> Option<[f32; 2]> {
        (p[2] > 0.0).then(|| self.project(p))
    }

    /// The pixel and its 2 × 3 Jacobian with respect to the camera-space point.
    pub fn project_with_jacobian(&self, p: [f32; 3]) -> ([f32; 2], [[f32; 3]; 2]) {
        let iz = 1.0 / p[2];
        let (x, y) = (p[0] * iz, p[1] * iz);
        let r2 = x * x + y * y;
        let d = self.distortion(r2);
        let dd = self.k1 + 2.0 * self.k2 * r2; // d(distortion)/d(r^2)
                                               // Normalised coordinates n = (X/Z, Y/Z): dn/dP rows.
        let dx = [iz, 0.0, -x * iz];
        let dy = [0.0, iz, -y * iz];
        let mut j = [[0.0f32; 3]; 2];
        for k in 0..3 {
            let dr2 = 2.0 * (x * dx[k] + y * dy[k]);
            j[0][k] = self.fx * (dx[k] * d + x * dd * dr2);
            j[1][k] = self.fy * (dy[k] * d + y * dd * dr2);
        }
        ([self.fx * x * d + self.cx, self.fy * y * d + self.cy], j)
    }
}

/// Rigid transform model -> camera, `F = R V + t` (Eq. 3.16).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Pose {
    pub rotation: Rotation3<f32>,
    pub translation: Vector3<f32>,
}

impl Default for Pose {
    fn default() -> Self {
        Pose::identity()
    }
}

impl Pose {
    pub fn identity() -> Pose {
        Pose {
            rotation: Rotation3::identity(),
            translation: Vector3::zeros(),
        }
    }

    pub fn new(rotation: Rotation3<f32>, translation: Vector3<f32>) -> Pose {
        Pose {
            rotation,
            translation,
        }
    }

    /// Head pose from Euler angles in degrees and a translation.
    ///
    /// Convention (with the axes in the module doc):
    /// * yaw: positive when the subject turns to their left, so the nose moves toward image right
    ///   (a right-handed turn about the up axis, -y);
    /// * pitch: positive when the subject looks up, so the nose moves toward image top
    ///   (a right-handed turn about the subject's right, -x);
    /// * roll: positive when the head tilts clockwise in the image (the crown moves toward image
    ///   right; a right-handed turn about the viewing axis +z).
    ///
    /// `R = R_roll · R_pitch · R_yaw`: yaw is applied first, then pitch, then roll, all about
    /// camera-fixed axes. `euler` inverts this for |pitch| < 90°.
    pub fn from_euler(yaw_deg: f32, pitch_deg: f32, roll_deg: f32, translation: Vector3<f32>) -> Pose {
        let r = Rotation3::from_axis_angle(&Vector3::z_axis(), roll_deg.to_radians())
            * Rotation3::from_axis_angle(&Vector3::x_axis(), -pitch_deg.to_radians())
            * Rotation3::from_axis_angle(&Vector3::y_axis(), -yaw_deg.to_radians());
        Pose {
            rotation: r,
            translation,
        }
    }

    /// `(yaw, pitch, roll)` in degrees, the inverse of `from_euler`.
    pub fn euler(&self) -> (f32, f32, f32) {
        let m: &Matrix3<f32> = self.rotation.matrix();
        // With R = Rz(r) Rx(a) Ry(b): row 2 is (-cos a sin b, sin a, cos a cos b) and column 1
        // is (-sin r cos a, cos r cos a, sin a).
        let a = m[(2, 1)].clamp(-1.0, 1.0).asin();
        let b = (-m[(2, 0)]).atan2(m[(2, 2)]);
        let r = (-m[(0, 1)]).atan2(m[(1, 1)]);
        (-b.to_degrees(), -a.to_degrees(), r.to_degrees())
    }

    pub fn apply(&self, p: [f32; 3]) -> [f32; 3] {
        let q = self.rotation * Vector3::new(p[0], p[1], p[2]) + self.translation;
        [q.x, q.y, q.z]
    }

    /// Model point straight to pixel.
    pub fn project(&self, camera: &Camera, p: [f32; 3]) -> [f32; 2] {
        camera.project(self.apply(p))
    }
}
