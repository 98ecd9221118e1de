//! The fitted cascade of a (G)SDM detector: per stage an optional feature basis, the descent
//! domain rule and one linear descent map per domain (plus the stage's global map).
//!
//! A stage maps the feature residual `dphi = phi_mean* - phi_k` to a shape increment in the
//! mean-shape (canonical) frame, `dx = R_d dphi + b_d` (thesis Eq. 3.3), where `d` is the
//! descent domain chosen from features alone. The increment is mapped back to the image with
//! the inverse of the similarity the feature extractor returned.

use crate::shape::{Shape, Similarity2};
use crate::{Error, Result};
use serde::{Deserialize, Serialize};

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

/// How a stage picks the descent domain of a sample from its features.
#[derive(Clone, Debug, PartialEq)]
pub enum DomainRule {
    /// Plain SDM: one domain.
    Single,
    /// GSDM-SC (thesis Sec. 3.1.1): the domain is the hyperoctant of `u = P z`, where
    /// `z = (dphi - mean) * inv_std` is the normalised feature residual; bit `j` is `u_j > 0`.
    SignCorrelation {
        mean: Vec<f32>,
        inv_std: Vec<f32>,
        /// Row-major `r x dim(dphi)`.
        p: Vec<f32>,
        r: usize,
    },
    /// GSDM-PCA (Xiong and De la Torre 2015): two bits from the signs of the shape increment on
    /// the first two principal components of `dx` and one from `dphi` on its first component.
    /// At detection time the true `dx` is unknown, so the stage's global map predicts it.
    Pca {
        shape_mean: Vec<f32>,
        /// Row-major `2 x dim(dx)`.
        shape_pcs: Vec<f32>,
        feature_mean: Vec<f32>,
        feature_pc: Vec<f32>,
    },
}

impl DomainRule {
    pub fn domain_count(&self) -> usize {
        match self {
            DomainRule::Single => 1,
            DomainRule::SignCorrelation { r, .. } => 1 << r,
            DomainRule::Pca { .. } => 8,
        }
    }

    pub fn kind(&self) -> &'static str {
        match self {
            DomainRule::Single => "none",
            DomainRule::SignCorrelation { .. } => "sign-correlation",
            DomainRule::Pca { .. } => "pca",
        }
    }

    /// Whether the rule needs the global map's prediction of `dx`.
    pub fn needs_shape_estimate(&self) -> bool {
        matches!(self, DomainRule::Pca { .. })
    }

    /// The domain of a sample from its feature residual and (for the PCA rule) an estimate of
    /// its shape increment in the canonical frame.
    pub fn domain_of(&self, dphi: &[f32], dx_estimate: &[f32]) -> usize {
        match self {
            DomainRule::Single => 0,
            DomainRule::SignCorrelation { mean, inv_std, p, r } => {
                let m = mean.len();
                let mut d = 0;
                for j in 0..*r {
                    let row = &p[j * m..(j + 1) * m];
                    let u: f32 = row
                        .iter()
                        .zip(dphi.iter().zip(mean.iter().zip(inv_std)))
                        .map(|(pj, (x, (mu, is)))| pj * (x - mu) * is)
                        .sum();
                    if u > 0.0 {
                        d |= 1 << j;
                    }
                }
                d
            }
            DomainRule::Pca {
                shape_mean,
                shape_pcs,
                feature_mean,
                feature_pc,
            } => {
                let n = shape_mean.len();
                let centred = |x: &[f32], mu: &[f32], pc: &[f32]| -> f32 {
                    x.iter().zip(mu).zip(pc).map(|((a, m), c)| (a - m) * c).sum()
                };
                let mut d = 0;
                for j in 0..2 {
                    if centred(dx_estimate, shape_mean, &shape_pcs[j * n..(j + 1) * n]) > 0.0 {
                        d |= 1 << j;
                    }
                }
                if centred(dphi, feature_mean, feature_pc) > 0.0 {
                    d |= 1 << 2;
                }
                d
            }
        }
    }
}

/// One cascade stage.
#[derive(Clone, Debug, PartialEq)]
pub struct CascadeStage {
    /// Reduces the raw feature residual before the rule and the maps (shared per-stage basis).
    pub projection: Option<Projection>,
    pub rule: DomainRule,
    /// Trained on all samples of the stage; used for empty or tiny domains.
    pub global: LinearMap,
    /// One map per domain; `None` where the domain fell back to `global`.
    pub domains: Vec<Option<LinearMap>>,
}

/// Scratch buffers for applying stages without allocating per face.
#[derive(Clone, Debug, Default)]
pub struct StageScratch {
    dphi: Vec<f32>,
    reduced: Vec<f32>,
    estimate: Vec<f32>,
    pub dx: Vec<f32>,
}

impl CascadeStage {
    /// Dimension of the residual the rule and the maps act on.
    pub fn reduced_dim(&self) -> usize {
        self.global.d_in
    }

    /// The residual the rule and the maps see: the raw one through the stage basis, if any.
    pub fn reduce(&self, dphi: &[f32], out: &mut Vec<f32>) {
        match &self.projection {
            Some(p) => {
                out.resize(p.rows, 0.0);
                p.apply(dphi, out);
            }
            None => {
                out.clear();
                out.extend_from_slice(dphi);
            }
        }
    }

    /// The descent domain of a reduced residual `z`.
    pub fn domain_reduced(&self, z: &[f32], estimate: &mut Vec<f32>) -> usize {
        if self.rule.needs_shape_estimate() {
            estimate.resize(self.global.d_out, 0.0);
            self.global.apply(z, estimate);
        }
        self.rule.domain_of(z, estimate)
    }

    /// The map used for domain `d` (the global one where the domain fell back).
    pub fn map_of(&self, d: usize) -> &LinearMap {
        self.domains
            .get(d)
            .and_then(|m| m.as_ref())
            .unwrap_or(&self.global)
    }

    /// The canonical-frame increment of a reduced residual into `dx`; returns the domain used.
    pub fn increment_reduced(&self, z: &[f32], dx: &mut Vec<f32>, estimate: &mut Vec<f32>) -> usize {
        let d = self.domain_reduced(z, estimate);
        let map = self.map_of(d);
        dx.resize(map.d_out, 0.0);
        map.apply(z, dx);
        d
    }

    /// `shape += T^-1 (R_d (phi_star - phi) + b_d)`, where `to_canonical` maps the image to the
    /// mean-shape frame. Returns the domain used.
    pub fn update(
        &self,
        phi: &[f32],
        phi_star: &[f32],
        to_canonical: &Similarity2,
        shape: &mut Shape,
        scratch: &mut StageScratch,
    ) -> usize {
        scratch.dphi.clear();
        scratch.dphi.extend(phi_star.iter().zip(phi).map(|(a, b)| a - b));
        let mut z = std::mem::take(&mut scratch.reduced);
        self.reduce(&scratch.dphi, &mut z);
        let d = self.increment_reduced(&z, &mut scratch.dx, &mut scratch.estimate);
        scratch.reduced = z;
        apply_canonical_increment(shape, &scratch.dx, to_canonical);
        d
    }
}

/// Adds a canonical-frame increment to an image-frame shape.
pub fn apply_canonical_increment(shape: &mut Shape, dx: &[f32], to_canonical: &Similarity2) {
    let back = to_canonical.inverse();
    for (p, d) in shape.as_flat_mut().chunks_exact_mut(2).zip(dx.chunks_exact(2)) {
        let v = back.apply_linear([d[0], d[1]]);
        p[0] += v[0];
        p[1] += v[1];
    }
}

/// The regression part of a detector: the stages and the mean ground-truth feature.
#[derive(Clone, Debug, PartialEq)]
pub struct Cascade {
    /// `phi_mean*`, the mean feature at the ground-truth shapes (thesis Eq. 3.3).
    pub phi_star: Vec<f32>,
    pub stages: Vec<CascadeStage>,
}

/// Per-domain bookkeeping kept with the model, for reports.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct StageSummary {
    pub domain_sizes: Vec<usize>,
    pub fallback: Vec<bool>,
    pub canonical_correlations: Vec<f64>,
    pub train_nme_mean: f64,
    pub train_nme_median: f64,
    pub train_nme_std: f64,
    pub seconds: f64,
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

    #[test]
    fn sign_correlation_rule_sets_one_bit_per_component() {
        let rule = DomainRule::SignCorrelation {
            mean: vec![1.0, 0.0],
            inv_std: vec![1.0, 2.0],
            p: vec![1.0, 0.0, 0.0, -1.0],
            r: 2,
        };
        assert_eq!(rule.domain_count(), 4);
        assert_eq!(rule.domain_of(&[2.0, 1.0], &[]), 0b01);
        assert_eq!(rule.domain_of(&[0.0, -1.0], &[]), 0b10);
        assert_eq!(rule.domain_of(&[3.0, -1.0], &[]), 0b11);
    }

    #[test]
    fn canonical_increment_is_mapped_back_through_the_inverse_similarity() {
        let t = Similarity2::from_parts(0.5, 0.3, 4.0, -2.0);
        let mut s = Shape::from_points(&[[10.0, 20.0]]);
        apply_canonical_increment(&mut s, &[1.0, 0.0], &t);
        let v = t.inverse().apply_linear([1.0, 0.0]);
        assert!((s.point(0)[0] - 10.0 - v[0]).abs() < 1e-5);
        assert!((s.point(0)[1] - 20.0 - v[1]).abs() < 1e-5);
        // A canonical unit step is 1/scale pixels in the image.
        assert!((v[0].hypot(v[1]) - 2.0).abs() < 1e-5);
    }
}
