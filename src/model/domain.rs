//! The descent-domain rules a fitted (G)SDM stage applies (thesis Sec. 3.1.1): which domain's
//! map moves a sample, decided from its features alone. `train::partition` fits them.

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

#[cfg(test)]
mod tests {
    use super::*;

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
}
