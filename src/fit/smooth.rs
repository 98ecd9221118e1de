//! Temporal smoothing of per-frame parameter tracks by the DCT smoother of Eq. 5.7-5.8.
//!
//! Minimising `|y_hat - y|^2 + s |O y_hat|^2` with the second-difference operator `O` of Eq. 5.8
//! gives `(I + s O^T O) y_hat = y`. `O` is diagonalised by the type-2 DCT with eigenvalues
//! `-2 + 2 cos(k pi / n)` (Garcia 2010), so the solve is `y_hat = IDCT(DCT(y) / (1 + s lambda_k^2))`.

use crate::{Error, Result};

/// Smooth one track (a parameter over `n` frames) with strength `s >= 0`.
pub fn dct_smooth(track: &[f64], s: f64) -> Result<Vec<f64>> {
    if !(s.is_finite() && s >= 0.0) {
        return Err(Error::invalid("smoothing", s, "must be finite and >= 0"));
    }
    let n = track.len();
    if n < 2 || s == 0.0 {
        return Ok(track.to_vec());
    }
    let nf = n as f64;
    let pi = std::f64::consts::PI;
    // orthonormal DCT-II coefficients
    let coef: Vec<f64> = (0..n)
        .map(|k| {
            let scale = if k == 0 {
                (1.0 / nf).sqrt()
            } else {
                (2.0 / nf).sqrt()
            };
            let lambda = -2.0 + 2.0 * (k as f64 * pi / nf).cos();
            let gamma = 1.0 / (1.0 + s * lambda * lambda);
            let sum: f64 = track
                .iter()
                .enumerate()
                .map(|(i, y)| y * (pi * (i as f64 + 0.5) * k as f64 / nf).cos())
                .sum();
            scale * sum * gamma
        })
        .collect();
    Ok((0..n)
        .map(|i| {
            coef.iter()
                .enumerate()
                .map(|(k, c)| {
                    let scale = if k == 0 {
                        (1.0 / nf).sqrt()
                    } else {
                        (2.0 / nf).sqrt()
                    };
                    scale * c * (pi * (i as f64 + 0.5) * k as f64 / nf).cos()
                })
                .sum()
        })
        .collect())
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{DMatrix, DVector};

    /// Eq. 5.8 as a dense matrix.
    fn operator(n: usize) -> DMatrix<f64> {
        let mut o = DMatrix::zeros(n, n);
        o[(0, 0)] = -1.0;
        o[(0, 1)] = 1.0;
        for i in 1..n - 1 {
            o[(i, i - 1)] = 1.0;
            o[(i, i)] = -2.0;
            o[(i, i + 1)] = 1.0;
        }
        o[(n - 1, n - 2)] = 1.0;
        o[(n - 1, n - 1)] = -1.0;
        o
    }

    #[test]
    fn dct_smoother_equals_the_dense_penalised_solve() {
        let y: Vec<f64> = (0..17)
            .map(|i| (i as f64 * 0.7).sin() * 3.0 + if i % 3 == 0 { 1.0 } else { -0.5 })
            .collect();
        let s = 2.5;
        let fast = dct_smooth(&y, s).unwrap();
        let o = operator(y.len());
        let a = DMatrix::identity(y.len(), y.len()) + (o.transpose() * &o) * s;
        let dense = a.lu().solve(&DVector::from_vec(y.clone())).unwrap();
        for (f, d) in fast.iter().zip(dense.iter()) {
            assert!((f - d).abs() < 1e-10, "{f} vs {d}");
        }
    }

    #[test]
    fn constant_tracks_are_unchanged_and_bad_strength_is_rejected() {
        let y = vec![4.25; 9];
        for v in dct_smooth(&y, 10.0).unwrap() {
            assert!((v - 4.25).abs() < 1e-12);
        }
        assert!(dct_smooth(&y, -1.0).is_err());
        assert!(dct_smooth(&y, f64::NAN).is_err());
    }
}
