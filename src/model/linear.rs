//! The linear maps of a fitted cascade and their kernels: the descent maps `y = W x + b`, the
//! stage bases (PCA projections of the feature residual), and the f16 basis with its F16C path,
//! which sums in the same lanes and order as the f32 dot product.

use crate::{Error, Result};

/// `y = W x + b`; `w` is row-major `d_out x d_in` so each output is one contiguous dot product.
#[derive(Clone, Debug, PartialEq)]
pub struct LinearMap {
    pub d_in: usize,
    pub d_out: usize,
    pub w: Vec<f32>,
    pub b: Vec<f32>,
}

impl LinearMap {
    pub fn new(d_in: usize, d_out: usize, w: Vec<f32>, b: Vec<f32>) -> Result<Self> {
        if w.len() != d_in * d_out {
            return Err(Error::Dimension {
                context: "linear map weights".into(),
                expected: d_in * d_out,
                got: w.len(),
            });
        }
        if b.len() != d_out {
            return Err(Error::Dimension {
                context: "linear map bias".into(),
                expected: d_out,
                got: b.len(),
            });
        }
        Ok(LinearMap { d_in, d_out, w, b })
    }

    /// `out = W x + b`.
    pub fn apply(&self, x: &[f32], out: &mut [f32]) {
        debug_assert_eq!(x.len(), self.d_in);
        debug_assert_eq!(out.len(), self.d_out);
        for ((o, row), bias) in out.iter_mut().zip(self.w.chunks_exact(self.d_in)).zip(&self.b) {
            *o = bias + dot(row, x);
        }
    }
}

/// A dot product written in eight independent lanes so the compiler vectorises it.
pub fn dot(a: &[f32], b: &[f32]) -> f32 {
    let mut acc = [0.0f32; 8];
    let (ca, cb) = (a.chunks_exact(8), b.chunks_exact(8));
    let (ra, rb) = (ca.remainder(), cb.remainder());
    for (x, y) in ca.zip(cb) {
        for k in 0..8 {
            acc[k] += x[k] * y[k];
        }
    }
    let tail: f32 = ra.iter().zip(rb).map(|(x, y)| x * y).sum();
    acc.iter().sum::<f32>() + tail
}

/// Rows of a linear projection without offset (a PCA basis applied to a feature difference, whose
/// mean cancels).
#[derive(Clone, Debug, PartialEq)]
pub struct Projection {
    pub d_in: usize,
    pub rows: usize,
    /// Row-major `rows x d_in`.
    pub basis: Vec<f32>,
}

impl Projection {
    pub fn apply(&self, x: &[f32], out: &mut [f32]) {
        for (o, row) in out.iter_mut().zip(self.basis.chunks_exact(self.d_in)) {
            *o = dot(row, x);
        }
    }
}

/// A [`Projection`] whose weights are all exactly representable in f16 (as in every model file
/// written without `full_precision`), kept in f16: the projection streams its whole basis for
/// every face and stage, so halving the bytes read nearly halves its time. f16 -> f32 is exact
/// and the products are summed in the same lanes and order as [`dot`], so the result equals
/// [`Projection::apply`] on the expanded weights.
#[derive(Clone, Debug, PartialEq)]
pub struct HalfProjection {
    d_in: usize,
    rows: usize,
    /// Row-major `rows x d_in` f16 bit patterns.
    bits: Vec<u16>,
}

impl HalfProjection {
    /// `None` when some weight is not an f16 value (a full-precision or freshly trained basis).
    pub fn from_projection(p: &Projection) -> Option<Self> {
        if p.basis.len() != p.rows * p.d_in {
            return None;
        }
        let mut bits = Vec::with_capacity(p.basis.len());
        for &v in &p.basis {
            let h = half::f16::from_f32(v);
            // NaN never compares equal, so a NaN weight keeps the f32 path (and its NaNs).
            if h.to_f32() != v {
                return None;
            }
            bits.push(h.to_bits());
        }
        Some(HalfProjection {
            d_in: p.d_in,
            rows: p.rows,
            bits,
        })
    }

    /// Row-major `rows x d_in` weights rounded to the nearest f16.
    pub fn rounded(rows: usize, d_in: usize, w: &[f32]) -> Self {
        debug_assert_eq!(w.len(), rows * d_in);
        HalfProjection {
            d_in,
            rows,
            bits: w.iter().map(|&v| half::f16::from_f32(v).to_bits()).collect(),
        }
    }

    pub fn d_in(&self) -> usize {
        self.d_in
    }

    pub fn rows(&self) -> usize {
        self.rows
    }

    /// `out = B x`, with F16C conversion where the CPU has it.
    pub fn apply(&self, x: &[f32], out: &mut [f32]) {
        debug_assert_eq!(x.len(), self.d_in);
        debug_assert_eq!(out.len(), self.rows);
        #[cfg(target_arch = "x86_64")]
        if crate::features::simd_active()
            && std::arch::is_x86_feature_detected!("avx")
            && std::arch::is_x86_feature_detected!("f16c")
        {
            // SAFETY: the CPU has just been checked for both features `apply_f16c` enables.
            unsafe { self.apply_f16c(x, out) };
            return;
        }
        self.apply_portable(x, out)
    }

    /// The fallback for CPUs without F16C (public so tests can compare both paths).
    pub fn apply_portable(&self, x: &[f32], out: &mut [f32]) {
        let n = x.len().min(self.d_in);
        for (o, row) in out.iter_mut().zip(self.bits.chunks_exact(self.d_in.max(1))) {
            let mut acc = [0.0f32; 8];
            let (cw, cx) = (row[..n].chunks_exact(8), x[..n].chunks_exact(8));
            let (rw, rx) = (cw.remainder(), cx.remainder());
            for (w, v) in cw.zip(cx) {
                for k in 0..8 {
                    acc[k] += half::f16::from_bits(w[k]).to_f32() * v[k];
                }
            }
            *o = finish_dot(&acc, rw, rx);
        }
    }

    /// Eight rows at a time so each load of `x` serves eight weight streams; lane `k` of a row's
    /// accumulator is `acc[k]` of [`dot`].
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx,f16c")]
    unsafe fn apply_f16c(&self, x: &[f32], out: &mut [f32]) {
        use std::arch::x86_64::*;
        const GROUP: usize = 8;
        let d = self.d_in.min(x.len());
        let chunks = d / 8;
        let rows = self.rows.min(out.len());
        let row_ptr = |r: usize| self.bits.as_ptr().add(r * self.d_in);
        let finish = |r: usize, acc: __m256, out: &mut [f32]| {
            let mut lanes = [0.0f32; 8];
            _mm256_storeu_ps(lanes.as_mut_ptr(), acc);
            let row = &self.bits[r * self.d_in..(r + 1) * self.d_in];
            out[r] = finish_dot(&lanes, &row[chunks * 8..d], &x[chunks * 8..d]);
        };
        let mut r = 0;
        while r + GROUP <= rows {
            let mut acc = [_mm256_setzero_ps(); GROUP];
            let base: [*const u16; GROUP] = std::array::from_fn(|g| row_ptr(r + g));
            for c in 0..chunks {
                // SAFETY: c * 8 + 8 <= d <= d_in and rows r..r + GROUP exist, so every read
                // stays inside `x` and `bits`.
                let v = _mm256_loadu_ps(x.as_ptr().add(c * 8));
                for g in 0..GROUP {
                    let h = _mm_loadu_si128(base[g].add(c * 8) as *const __m128i);
                    acc[g] = _mm256_add_ps(acc[g], _mm256_mul_ps(_mm256_cvtph_ps(h), v));
                }
            }
            for (g, a) in acc.iter().enumerate() {
                finish(r + g, *a, out);
            }
            r += GROUP;
        }
        while r < rows {
            let mut acc = _mm256_setzero_ps();
            let base = row_ptr(r);
            for c in 0..chunks {
                // SAFETY: as above, for the single row r < rows.
                let v = _mm256_loadu_ps(x.as_ptr().add(c * 8));
                let h = _mm_loadu_si128(base.add(c * 8) as *const __m128i);
                acc = _mm256_add_ps(acc, _mm256_mul_ps(_mm256_cvtph_ps(h), v));
            }
            finish(r, acc, out);
            r += 1;
        }
    }
}

/// The end of [`dot`]: the eight lanes summed in order, plus the ragged tail.
#[inline(always)]
fn finish_dot(acc: &[f32; 8], tail_w: &[u16], tail_x: &[f32]) -> f32 {
    let tail: f32 = tail_w
        .iter()
        .zip(tail_x)
        .map(|(w, v)| half::f16::from_bits(*w).to_f32() * v)
        .sum();
    acc.iter().sum::<f32>() + tail
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn linear_map_matches_hand_product() {
        let m = LinearMap::new(3, 2, vec![1.0, 2.0, 3.0, -1.0, 0.5, 0.0], vec![0.5, -2.0]).unwrap();
        let mut out = [0.0; 2];
        m.apply(&[1.0, -1.0, 2.0], &mut out);
        assert_eq!(out, [0.5 + 1.0 - 2.0 + 6.0, -2.0 - 1.0 - 0.5]);
        assert!(LinearMap::new(3, 2, vec![0.0; 5], vec![0.0; 2]).is_err());
    }

    #[test]
    fn dot_matches_naive_sum_for_ragged_lengths() {
        for n in [0, 1, 7, 8, 9, 33] {
            let a: Vec<f32> = (0..n).map(|i| i as f32 * 0.5 - 3.0).collect();
            let b: Vec<f32> = (0..n).map(|i| (i as f32).sin()).collect();
            let naive: f32 = a.iter().zip(&b).map(|(x, y)| x * y).sum();
            assert!((dot(&a, &b) - naive).abs() < 1e-4);
        }
    }
}
