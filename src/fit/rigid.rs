//! Rigid head pose `X_cam = R X + t` and the so(3) machinery of Eq. 4.5.

use nalgebra::{Matrix3, Rotation3, Vector3};

#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Rigid {
    pub rotation: Matrix3<f64>,
    pub translation: Vector3<f64>,
}

impl Rigid {
    pub fn identity() -> Self {
        Rigid {
            rotation: Matrix3::identity(),
            translation: Vector3::zeros(),
        }
    }

    pub fn apply(&self, p: &Vector3<f64>) -> Vector3<f64> {
        self.rotation * p + self.translation
    }

    /// The pose moved by an so(3) increment `w` and a translation step: `R = R0 exp([w]x)` (Eq. 4.5).
    pub fn perturbed(&self, w: &Vector3<f64>, dt: &Vector3<f64>) -> Rigid {
        Rigid {
            rotation: self.rotation * exp_so3(w),
            translation: self.translation + dt,
        }
    }

    /// Angles about x (pitch), y (yaw) and z (roll) in radians, `R = Rz(roll) Ry(yaw) Rx(pitch)`.
    pub fn euler(&self) -> [f64; 3] {
        let (x, y, z) = Rotation3::from_matrix_unchecked(self.rotation).euler_angles();
        [x, y, z]
    }

    pub fn from_euler(pitch: f64, yaw: f64, roll: f64, translation: Vector3<f64>) -> Rigid {
        Rigid {
            rotation: Rotation3::from_euler_angles(pitch, yaw, roll).into_inner(),
            translation,
        }
    }

    /// The rotation vector (axis times angle) of `R`.
    pub fn rotation_vector(&self) -> Vector3<f64> {
        log_so3(&self.rotation)
    }
}

/// The skew-symmetric operator J(w) of Eq. 4.5: `skew(w) v = w x v`.
pub fn skew(w: &Vector3<f64>) -> Matrix3<f64> {
    Matrix3::new(0.0, -w.z, w.y, w.z, 0.0, -w.x, -w.y, w.x, 0.0)
}

/// Rodrigues' formula `exp([w]x)`.
pub fn exp_so3(w: &Vector3<f64>) -> Matrix3<f64> {
    let theta2 = w.norm_squared();
    let k = skew(w);
    let (a, b) = if theta2 < 1e-12 {
        // Taylor terms keep the formula exact to double precision near zero
        (1.0 - theta2 / 6.0, 0.5 - theta2 / 24.0)
    } else {
        let theta = theta2.sqrt();
        (theta.sin() / theta, (1.0 - theta.cos()) / theta2)
    };
    Matrix3::identity() + k * a + k * k * b
}

/// The rotation vector of a rotation matrix (inverse of `exp_so3` for angles below pi).
pub fn log_so3(r: &Matrix3<f64>) -> Vector3<f64> {
    let vee = 0.5
        * Vector3::new(
            r[(2, 1)] - r[(1, 2)],
            r[(0, 2)] - r[(2, 0)],
            r[(1, 0)] - r[(0, 1)],
        );
    if vee.norm() < 1e-6 && r.trace() > 0.0 {
        // near the identity the antisymmetric part is the rotation vector to first order
        return vee;
    }
    Rotation3::from_matrix_unchecked(*r).scaled_axis()
}

/// The angle in radians of the rotation taking `a` to `b`.
pub fn rotation_angle_between(a: &Matrix3<f64>, b: &Matrix3<f64>) -> f64 {
    let m = a.transpose() * b;
    // atan2 of sine and cosine: acos alone loses half the digits near zero
    let s = 0.5
        * Vector3::new(
            m[(2, 1)] - m[(1, 2)],
            m[(0, 2)] - m[(2, 0)],
            m[(1, 0)] - m[(0, 1)],
        )
        .norm();
    let c = 0.5 * (m.trace() - 1.0);
    s.atan2(c)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn exp_is_orthonormal_and_log_inverts_it() {
        for w in [
            Vector3::new(0.3, -0.7, 1.1),
            Vector3::new(1e-9, 2e-9, 0.0),
            Vector3::new(0.0, 2.5, 0.0),
        ] {
            let r = exp_so3(&w);
            assert!((r.transpose() * r - Matrix3::identity()).abs().max() < 1e-12);
            assert!((r.determinant() - 1.0).abs() < 1e-12);
            assert!((log_so3(&r) - w).norm() < 1e-9);
        }
    }

    #[test]
    fn euler_round_trip_and_rotation_angle() {
        let p = Rigid::from_euler(0.2, -1.1, 0.4, Vector3::new(1.0, 2.0, 3.0));
        let e = p.euler();
        assert!((e[0] - 0.2).abs() < 1e-12 && (e[1] + 1.1).abs() < 1e-12 && (e[2] - 0.4).abs() < 1e-12);
        let q = p.perturbed(&Vector3::new(0.0, 0.0, 0.25), &Vector3::zeros());
        assert!((rotation_angle_between(&p.rotation, &q.rotation) - 0.25).abs() < 1e-12);
    }
}
