//! The Huber loss of Eq. 4.7 / 5.3 on a landmark's 2D reprojection distance, and the IRLS weight
//! that turns a weighted least-squares step into a Huber step.

/// Huber loss `1/2 a^2` inside `delta`, `delta (|a| - delta / 2)` outside (Eq. 4.7).
/// `delta = inf` is plain least squares.
pub fn huber_loss(a: f64, delta: f64) -> f64 {
    let a = a.abs();
    if a <= delta {
        0.5 * a * a
    } else {
        delta * (a - 0.5 * delta)
    }
}

/// The IRLS weight `rho'(a) / a`: 1 inside `delta`, `delta / |a|` outside, so that
/// `w a^2 / 2` has the Huber gradient at `a`.
pub fn huber_weight(a: f64, delta: f64) -> f64 {
    let a = a.abs();
    if a <= delta {
        1.0
    } else {
        delta / a
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn huber_on_a_hand_computed_case() {
        // delta = 2: a = 1 is quadratic (0.5), a = 5 is linear: 2 * (5 - 1) = 8, weight 2/5.
        assert_eq!(huber_loss(1.0, 2.0), 0.5);
        assert_eq!(huber_loss(-5.0, 2.0), 8.0);
        assert_eq!(huber_weight(1.0, 2.0), 1.0);
        assert!((huber_weight(5.0, 2.0) - 0.4).abs() < 1e-15);
        // the two branches meet at |a| = delta with equal value and slope
        let d = 1.5;
        assert!((huber_loss(d, d) - 0.5 * d * d).abs() < 1e-15);
        let h = 1e-6;
        let slope_out = (huber_loss(d + h, d) - huber_loss(d, d)) / h;
        assert!((slope_out - d).abs() < 1e-5);
        // plain least squares when delta is infinite
        assert_eq!(huber_loss(30.0, f64::INFINITY), 450.0);
        assert_eq!(huber_weight(30.0, f64::INFINITY), 1.0);
    }

    #[test]
    fn irls_weight_reproduces_the_huber_gradient() {
        for a in [0.3, 1.0, 2.5, 10.0] {
            let delta = 1.2;
            let h = 1e-6;
            let grad = (huber_loss(a + h, delta) - huber_loss(a - h, delta)) / (2.0 * h);
            assert!((huber_weight(a, delta) * a - grad).abs() < 1e-6);
        }
    }
}
