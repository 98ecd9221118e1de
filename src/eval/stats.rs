//! Summary statistics of per-image errors at a failure threshold (300-W protocol).

use super::ced::Ced;
use serde::{Deserialize, Serialize};

/// Statistics of one method on one subset.
///
/// `mean`, `median` and `std` are over the images that have a prediction (a missing one has no
/// error to average); `failure_rate` and `auc` are over all images, a missing prediction
/// counting as a failure with error `+inf`. `std` is the population standard deviation.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ErrorStats {
    /// Images in the subset.
    pub n: usize,
    /// Images without a prediction.
    pub n_missing: usize,
    pub mean: f64,
    pub median: f64,
    pub std: f64,
    /// Fraction with error `> threshold`.
    pub failure_rate: f64,
    /// Area under the CED up to the threshold, normalised to 1.
    pub auc: f64,
    pub threshold: f64,
}

impl ErrorStats {
    /// `errors` holds one entry per image, `None` where the prediction is missing.
    pub fn new(errors: &[Option<f64>], threshold: f64) -> ErrorStats {
        let present: Vec<f64> = errors.iter().flatten().copied().collect();
        let ced = Ced::new(
            &errors
                .iter()
                .map(|e| e.unwrap_or(f64::INFINITY))
                .collect::<Vec<_>>(),
        );
        let m = present.len();
        let (mean, median, std) = if m == 0 {
            (f64::NAN, f64::NAN, f64::NAN)
        } else {
            let mean = present.iter().sum::<f64>() / m as f64;
            let var = present.iter().map(|e| (e - mean) * (e - mean)).sum::<f64>() / m as f64;
            let mut sorted = present.clone();
            sorted.sort_by(f64::total_cmp);
            let median = if m % 2 == 1 {
                sorted[m / 2]
            } else {
                0.5 * (sorted[m / 2 - 1] + sorted[m / 2])
            };
            (mean, median, var.sqrt())
        };
        ErrorStats {
            n: errors.len(),
            n_missing: errors.len() - m,
            mean,
            median,
            std,
            failure_rate: ced.failure_rate(threshold),
            auc: ced.auc(threshold),
            threshold,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tiny_fixed_example_by_hand() {
        let s = ErrorStats::new(&[Some(0.02), Some(0.04), Some(0.10), None], 0.08);
        assert_eq!((s.n, s.n_missing), (4, 1));
        assert!((s.mean - 0.16 / 3.0).abs() < 1e-15);
        assert_eq!(s.median, 0.04);
        // Population variance of {0.02, 0.04, 0.10}: mean 0.05333.., deviations^2 sum 0.0034666..
        let mean = 0.16 / 3.0;
        let var = ((0.02f64 - mean).powi(2) + (0.04f64 - mean).powi(2) + (0.10f64 - mean).powi(2)) / 3.0;
        assert!((s.std - var.sqrt()).abs() < 1e-15);
        assert_eq!(s.failure_rate, 0.5);
        assert!((s.auc - 0.3125).abs() < 1e-12);
        let even = ErrorStats::new(&[Some(1.0), Some(3.0)], 0.08);
        assert_eq!(even.median, 2.0);
        assert_eq!(even.failure_rate, 1.0);
        assert_eq!(even.auc, 0.0);
    }
}
