//! The descent-domain rules a fitted (G)SDM stage applies (thesis Sec. 3.1.1): which domain's
//! map moves a sample, decided from its features alone. `train::partition` fits them.

use serde::{Deserialize, Serialize};

/// The descent-domain partition of a (G)SDM: the one name a config's `partition`, a model
/// file's stage layout and its kind all derive from.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum PartitionKind {
    /// Plain SDM: one domain.
    None,
    /// GSDM-PCA (Xiong and De la Torre 2015).
    Pca,
    /// GSDM-SC (thesis Sec. 3.1.1).
    SignCorrelation,
}

impl PartitionKind {
    pub const ALL: [PartitionKind; 3] = [
        PartitionKind::None,
        PartitionKind::Pca,
        PartitionKind::SignCorrelation,
    ];

    /// The name in configs and stage layouts (`none`, `pca`, `sign-correlation`).
    pub const fn name(self) -> &'static str {
        match self {
            PartitionKind::None => "none",
            PartitionKind::Pca => "pca",
            PartitionKind::SignCorrelation => "sign-correlation",
        }
    }

    /// The kind of the model file a cascade with this partition is (`sdm`, `gsdm-pca`,
    /// `gsdm-sc`).
    pub const fn model_kind(self) -> &'static str {
        match self {
            PartitionKind::None => "sdm",
            PartitionKind::Pca => "gsdm-pca",
            PartitionKind::SignCorrelation => "gsdm-sc",
        }
    }

    /// The partition of a configured name.
    pub fn parse(s: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|k| k.name() == s)
    }

    /// The partition of a model file's kind.
    pub fn of_model_kind(kind: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|k| k.model_kind() == kind)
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

    pub fn kind(&self) -> PartitionKind {
        match self {
            DomainRule::Single => PartitionKind::None,
            DomainRule::SignCorrelation { .. } => PartitionKind::SignCorrelation,
            DomainRule::Pca { .. } => PartitionKind::Pca,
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
    fn partition_names_round_trip_through_serde_and_model_kinds() {
        for k in PartitionKind::ALL {
            let json = serde_json::to_value(k).unwrap();
            assert_eq!(json, serde_json::json!(k.name()));
            assert_eq!(serde_json::from_value::<PartitionKind>(json).unwrap(), k);
            assert_eq!(PartitionKind::parse(k.name()), Some(k));
            assert_eq!(PartitionKind::of_model_kind(k.model_kind()), Some(k));
        }
        assert!(serde_json::from_value::<PartitionKind>(serde_json::json!("kmeans")).is_err());
        assert_eq!(PartitionKind::parse("gsdm-sc"), None);
        assert_eq!(PartitionKind::of_model_kind("scdm"), None);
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
        assert_eq!(rule.kind(), PartitionKind::SignCorrelation);
    }
}
