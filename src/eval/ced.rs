//! The cumulative error distribution (CED): the fraction of images whose error is at most `e`,
//! an exact step function of the sorted errors. Missing predictions enter as `+inf`: they count
//! in the denominator and never reach the curve.

/// The CED of one method on one set of images.
#[derive(Clone, Debug, PartialEq)]
pub struct Ced {
    /// Errors in ascending order (`+inf` for images without a prediction).
    sorted: Vec<f64>,
}

impl Ced {
    /// From per-image errors; NaN is treated as `+inf` (a failed image, never a success).
    pub fn new(errors: &[f64]) -> Ced {
        let mut sorted: Vec<f64> = errors
            .iter()
            .map(|&e| if e.is_nan() { f64::INFINITY } else { e })
            .collect();
        sorted.sort_by(f64::total_cmp);
        Ced { sorted }
    }

    pub fn len(&self) -> usize {
        self.sorted.len()
    }

    pub fn is_empty(&self) -> bool {
        self.sorted.is_empty()
    }

    /// Fraction of images with error `<= e` (0 for an empty set).
    pub fn fraction_at(&self, e: f64) -> f64 {
        if self.sorted.is_empty() {
            return 0.0;
        }
        let k = self.sorted.partition_point(|&x| x <= e);
        k as f64 / self.sorted.len() as f64
    }

    /// The corners of the step function: `(error, fraction)` after each distinct finite error.
    pub fn steps(&self) -> Vec<(f64, f64)> {
        let n = self.sorted.len() as f64;
        let mut out: Vec<(f64, f64)> = Vec::new();
        for (i, &e) in self.sorted.iter().enumerate() {
            if !e.is_finite() {
                break;
            }
            let f = (i + 1) as f64 / n;
            match out.last_mut() {
                Some(last) if last.0 == e => last.1 = f,
                _ => out.push((e, f)),
            }
        }
        out
    }

    /// The curve sampled at `n_steps + 1` evenly spaced errors from 0 to `max`, for plotting.
    pub fn sampled(&self, max: f64, n_steps: usize) -> Vec<(f64, f64)> {
        let n_steps = n_steps.max(1);
        (0..=n_steps)
            .map(|i| {
                let e = max * i as f64 / n_steps as f64;
                (e, self.fraction_at(e))
            })
            .collect()
    }

    /// Area under the CED from 0 to `threshold`, divided by `threshold` (1 = every image perfect).
    /// Exact for the step function: each image with error `e <= t` adds `(t - e) / (n t)`.
    pub fn auc(&self, threshold: f64) -> f64 {
        if self.sorted.is_empty() || threshold <= 0.0 {
            return 0.0;
        }
        let area: f64 = self
            .sorted
            .iter()
            .take_while(|&&e| e <= threshold)
            .map(|&e| threshold - e.max(0.0))
            .sum();
        area / (self.sorted.len() as f64 * threshold)
    }

    /// Fraction of images with error `> threshold` (missing predictions included).
    pub fn failure_rate(&self, threshold: f64) -> f64 {
        if self.sorted.is_empty() {
            return 0.0;
        }
        1.0 - self.fraction_at(threshold)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hand_computed_auc_and_failure_rate() {
        let ced = Ced::new(&[0.10, 0.02, f64::INFINITY, 0.04]);
        // AUC = ((0.08 - 0.02) + (0.08 - 0.04)) / (4 * 0.08) = 0.3125.
        assert!((ced.auc(0.08) - 0.3125).abs() < 1e-12);
        assert_eq!(ced.failure_rate(0.08), 0.5);
        assert_eq!(ced.fraction_at(0.04), 0.5);
        assert_eq!(ced.fraction_at(0.039), 0.25);
        assert_eq!(ced.steps(), vec![(0.02, 0.25), (0.04, 0.5), (0.10, 0.75)]);
    }

    #[test]
    fn auc_matches_numerical_integration_of_the_step_function() {
        let errs: Vec<f64> = (0..37).map(|i| ((i * 7919) % 101) as f64 / 1000.0).collect();
        let ced = Ced::new(&errs);
        let t = 0.08;
        let n = 200_000;
        let riemann: f64 = (0..n)
            .map(|i| ced.fraction_at(t * (i as f64 + 0.5) / n as f64))
            .sum::<f64>()
            / n as f64;
        assert!((ced.auc(t) - riemann).abs() < 1e-4, "{} vs {riemann}", ced.auc(t));
    }

    #[test]
    fn ties_merge_into_one_step_and_perfect_gives_auc_one() {
        let ced = Ced::new(&[0.0, 0.0, 0.0]);
        assert_eq!(ced.steps(), vec![(0.0, 1.0)]);
        assert_eq!(ced.auc(0.08), 1.0);
        assert_eq!(Ced::new(&[]).auc(0.08), 0.0);
        assert_eq!(Ced::new(&[f64::NAN]).failure_rate(0.08), 1.0);
    }
}
