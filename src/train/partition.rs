//! Descent domain partition of one stage's samples (GSDM).
//!
//! * `Pca` (Xiong and De la Torre 2015): the signs of `dx` on its first two principal components
//!   and of `dphi` on its first give `2^(2+1)` domains. Training uses the true `dx`; at detection
//!   `dx` is unknown, so the rule uses the stage's global SDM estimate of it instead (Xiong's
//!   tracking variant would take the previous frame). The gap between the two assignments is
//!   reported as the rule's agreement.
//! * `SignCorrelation` (thesis Sec. 3.1.1): `dphi` and `dx` are standardised per dimension, CCA
//!   gives `P`, and the domain is the hyperoctant of `u = P dphi`: features only, so the same rule
//!   holds at training and at test time.
//!
//! Before CCA the similarity part of `dx` (the 4 generators of translation, scale and rotation
//! of the mean shape) is projected out (`remove_similarity`): otherwise the top canonical pair
//! tends to follow the perturbation's translation or scale, whose correlation with features is
//! nearly tied with the pose's, rather than the non-rigid (yaw) deformation. Trained on one source
//! of faces and applied to another the removal costs more than it gains (docs/landmark-accuracy.md
//! section 10), so it is a choice.
//!
//! Which canonical pairs are kept (`CanonicalComponent`): the most correlated ones (the thesis), or
//! the most correlated ones whose shape side is antisymmetric under the mirror image. Left- and
//! right-facing faces are mirror images of each other, so a split that follows yaw must change
//! sign with the mirror; with 5 points the first pair follows pitch (symmetric) and the second
//! yaw, with 68 points the first is already the antisymmetric one.

use crate::model::domain::DomainRule;
pub use crate::model::domain::PartitionKind;
use crate::shape::Shape;
use crate::train::cca::{standardise, Cca, CcaParams};
use crate::train::pca::Pca;
use crate::{Error, Result};

#[derive(Clone, Debug, PartialEq)]
pub struct PartitionParams {
    pub kind: PartitionKind,
    /// CCA settings (`components` = r, 2^r domains) for the sign-correlation rule.
    pub cca: CcaParams,
    /// Project the similarity part out of `dx` before CCA.
    pub remove_similarity: bool,
    /// Which canonical pairs make the domains (module doc; with `components` of them).
    pub component: CanonicalComponent,
    /// The scheme's left-right renumbering of the points (`LandmarkScheme::mirror`), which
    /// `CanonicalComponent::Antisymmetric` needs; the pipeline sets it from the dataset.
    pub mirror: Vec<usize>,
    /// Scale the feature residual to unit variance per dimension before CCA; off, it is only
    /// centred, so the CCA ridge (relative to the mean variance) shrinks its low-variance
    /// components most, the ones least likely to carry over to faces from another source.
    pub standardise_features: bool,
    /// Domains with fewer training samples use the stage's global map.
    pub min_domain_samples: usize,
    /// Only the first this-many stages are partitioned; later ones use the global map (SDM).
    /// `None`: every stage.
    pub partition_stages: Option<usize>,
}

impl Default for PartitionParams {
    fn default() -> Self {
        PartitionParams {
            kind: PartitionKind::SignCorrelation,
            cca: CcaParams::default(),
            remove_similarity: true,
            standardise_features: true,
            component: CanonicalComponent::First,
            mirror: vec![],
            min_domain_samples: 40,
            partition_stages: None,
        }
    }
}

/// Which canonical pairs of the sign-correlation CCA define the descent domains.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum CanonicalComponent {
    /// The `components` most correlated pairs (thesis Sec. 3.1.1).
    First,
    /// The most correlated pairs whose shape side changes sign under the mirror image (a face
    /// and its mirror then fall in opposite domains, as left- and right-facing faces should);
    /// the first symmetric pair, such as pitch, is passed over.
    Antisymmetric,
}

/// Canonical pairs searched for antisymmetric ones.
const ANTISYMMETRIC_SEARCH: usize = 4;

impl PartitionParams {
    pub fn check(&self) -> Result<PartitionParams> {
        self.cca.check()?;
        if self.min_domain_samples < 2 {
            return Err(Error::invalid(
                "min_domain_samples",
                self.min_domain_samples,
                "must be >= 2",
            ));
        }
        Ok(self.clone())
    }

    /// Whether stage `stage` (0-based) fits descent domains.
    pub fn partitions(&self, stage: usize) -> bool {
        self.kind != PartitionKind::None && self.partition_stages.is_none_or(|n| stage < n)
    }
}

/// A stage's partition: the rule, the training samples' domains and diagnostics.
#[derive(Clone, Debug)]
pub struct PartitionFit {
    pub rule: DomainRule,
    pub assignment: Vec<usize>,
    /// Canonical correlations of the kept pairs (sign-correlation only).
    pub correlations: Vec<f64>,
}

/// An orthonormal basis of the similarity increments of `mean` (flattened, `2p` long).
pub fn similarity_basis(mean: &Shape) -> Vec<Vec<f64>> {
    let c = mean.centroid();
    let n = mean.len();
    let mut gens: Vec<Vec<f64>> = vec![vec![0.0; 2 * n]; 4];
    for (i, p) in mean.points().enumerate() {
        let (x, y) = ((p[0] - c[0]) as f64, (p[1] - c[1]) as f64);
        gens[0][2 * i] = 1.0;
        gens[1][2 * i + 1] = 1.0;
        gens[2][2 * i] = x;
        gens[2][2 * i + 1] = y;
        gens[3][2 * i] = -y;
        gens[3][2 * i + 1] = x;
    }
    let mut basis: Vec<Vec<f64>> = vec![];
    for mut g in gens {
        for b in &basis {
            let ip: f64 = g.iter().zip(b).map(|(a, c)| a * c).sum();
            g.iter_mut().zip(b).for_each(|(a, c)| *a -= ip * c);
        }
        let norm = g.iter().map(|a| a * a).sum::<f64>().sqrt();
        if norm > 1e-9 {
            g.iter_mut().for_each(|a| *a /= norm);
            basis.push(g);
        }
    }
    basis
}

/// Projects the similarity part out of each row of `dx` in place.
pub fn remove_similarity(dx: &mut [f32], basis: &[Vec<f64>]) {
    let Some(n) = basis.first().map(|b| b.len()) else {
        return;
    };
    for row in dx.chunks_exact_mut(n) {
        for b in basis {
            let ip: f64 = row.iter().zip(b).map(|(a, c)| *a as f64 * c).sum();
            row.iter_mut().zip(b).for_each(|(a, c)| *a -= (ip * c) as f32);
        }
    }
}

/// Whether `perm` is a permutation that is its own inverse.
fn is_involution(perm: &[usize]) -> bool {
    perm.iter().enumerate().all(|(i, &j)| perm.get(j) == Some(&i))
}

/// How a shape-side functional `w` (on flattened increments, `x, y` per point) behaves under
/// the mirror image, `dx'_i = (-dx_x(mirror i), dx_y(mirror i))`: `w . M w / w . w`, +1 for a
/// symmetric functional, -1 for an antisymmetric one.
pub fn mirror_symmetry(w: &[f64], mirror: &[usize]) -> f64 {
    let mut num = 0.0;
    for (i, &j) in mirror.iter().enumerate() {
        num += w[2 * i] * -w[2 * j] + w[2 * i + 1] * w[2 * j + 1];
    }
    num / w.iter().map(|a| a * a).sum::<f64>().max(1e-300)
}

/// Fits the sign-correlation rule to `rows` residuals `z` (rows x m) and increments `dx`
/// (rows x n, canonical frame).
pub fn fit_sign_correlation(
    z: &[f32],
    dx: &[f32],
    rows: usize,
    m: usize,
    n: usize,
    mean_shape: &Shape,
    params: &PartitionParams,
) -> Result<PartitionFit> {
    let mut zs = z.to_vec();
    let (mean, mut inv_std) = standardise(&mut zs, rows, m);
    if !params.standardise_features {
        zs.copy_from_slice(z);
        let unit: Vec<f32> = inv_std
            .iter()
            .map(|&is| if is > 0.0 { 1.0 } else { 0.0 })
            .collect();
        for r in zs.chunks_exact_mut(m) {
            for ((v, mu), u) in r.iter_mut().zip(&mean).zip(&unit) {
                *v = (*v - mu) * u;
            }
        }
        inv_std = unit;
    }
    let mut ys = dx.to_vec();
    if params.remove_similarity {
        remove_similarity(&mut ys, &similarity_basis(mean_shape));
    }
    let (_, y_inv_std) = standardise(&mut ys, rows, n);
    let antisymmetric = params.component == CanonicalComponent::Antisymmetric;
    if antisymmetric && (2 * params.mirror.len() != n || !is_involution(&params.mirror)) {
        return Err(Error::invalid(
            "canonical_component",
            "antisymmetric",
            format!(
                "needs the landmark scheme's mirror permutation of the {} points (got {} entries)",
                n / 2,
                params.mirror.len()
            ),
        ));
    }
    let search = CcaParams {
        components: if antisymmetric {
            params.cca.components.max(ANTISYMMETRIC_SEARCH)
        } else {
            params.cca.components
        },
        ..params.cca.clone()
    };
    let cca = Cca::fit(&zs, &ys, rows, m, n, &search)?;
    let mut kept: Vec<usize> = (0..cca.r()).collect();
    if antisymmetric {
        // The functional on raw increments is q scaled by the standardisation (exact even where
        // the scales are not mirror-symmetric).
        let score = |j: usize| {
            let w: Vec<f64> = (0..n).map(|k| cca.q[j * n + k] * y_inv_std[k] as f64).collect();
            mirror_symmetry(&w, &params.mirror)
        };
        // Antisymmetric pairs first, each group in order of correlation.
        kept.sort_by_key(|&j| (score(j) >= 0.0, j));
    }
    kept.truncate(params.cca.components);
    let r = kept.len();
    // Fold the (tiny) CCA mean of the standardised rows into the stored mean.
    let mut p = vec![0.0f32; r * m];
    for (row, &j) in kept.iter().enumerate() {
        for i in 0..m {
            p[row * m + i] = cca.p[j * m + i] as f32;
        }
    }
    let mean: Vec<f32> = mean
        .iter()
        .zip(&inv_std)
        .zip(&cca.mean_x)
        .map(|((mu, is), cm)| if *is > 0.0 { mu + (*cm as f32) / is } else { *mu })
        .collect();
    let rule = DomainRule::SignCorrelation { mean, inv_std, p, r };
    let assignment = z.chunks_exact(m).map(|row| rule.domain_of(row, &[])).collect();
    Ok(PartitionFit {
        rule,
        assignment,
        correlations: kept.iter().map(|&j| cca.correlations[j]).collect(),
    })
}

/// Fits Xiong's PCA rule; the training assignment uses the true `dx`.
pub fn fit_pca(z: &[f32], dx: &[f32], rows: usize, m: usize, n: usize) -> Result<PartitionFit> {
    let shape = Pca::fit(dx, rows, n, 2)?;
    let feat = Pca::fit(z, rows, m, 1)?;
    if shape.k() < 2 {
        return Err(Error::numerical(
            "PCA partition",
            "shape increments span fewer than 2 dimensions",
        ));
    }
    let to32 = |v: &[f64]| v.iter().map(|&a| a as f32).collect::<Vec<f32>>();
    let rule = DomainRule::Pca {
        shape_mean: to32(&shape.mean),
        shape_pcs: to32(&shape.components),
        feature_mean: to32(&feat.mean),
        feature_pc: to32(feat.component(0)),
    };
    let assignment = z
        .chunks_exact(m)
        .zip(dx.chunks_exact(n))
        .map(|(zr, dr)| rule.domain_of(zr, dr))
        .collect();
    Ok(PartitionFit {
        rule,
        assignment,
        correlations: vec![],
    })
}

/// Share of correct labels of a two-way split against binary labels, maximised over the two
/// ways of naming the domains (thesis Table 3.1).
pub fn two_way_accuracy(domain_bit: &[bool], label: &[bool]) -> f64 {
    if label.is_empty() {
        return 0.0;
    }
    let same = domain_bit.iter().zip(label).filter(|(a, b)| a == b).count() as f64;
    let n = label.len() as f64;
    (same / n).max(1.0 - same / n)
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;
    use rand_distr::{Distribution, Normal};

    #[test]
    fn similarity_basis_is_orthonormal_and_removes_a_pure_similarity() {
        let mean = Shape::from_points(&[[0.0, 0.0], [1.0, 0.2], [0.4, 1.0], [-0.5, 0.7]]);
        let b = similarity_basis(&mean);
        assert_eq!(b.len(), 4);
        for i in 0..4 {
            for j in 0..4 {
                let ip: f64 = b[i].iter().zip(&b[j]).map(|(x, y)| x * y).sum();
                assert!((ip - if i == j { 1.0 } else { 0.0 }).abs() < 1e-12);
            }
        }
        let t = crate::shape::Similarity2::from_parts(1.1, 0.2, 0.3, -0.4);
        let moved = mean.transformed(&t);
        let mut d: Vec<f32> = moved
            .as_flat()
            .iter()
            .zip(mean.as_flat())
            .map(|(a, c)| a - c)
            .collect();
        remove_similarity(&mut d, &b);
        assert!(d.iter().all(|v| v.abs() < 1e-5), "{d:?}");
    }

    /// Two clusters (a latent sign s) drive both the feature residual and the shape increment;
    /// a stronger, independent "translation" factor moves features and shapes too, but only
    /// through the similarity part of `dx`.
    fn planted(rows: usize, seed: u64) -> (Vec<f32>, Vec<f32>, Vec<bool>, Shape) {
        let mean = Shape::from_points(&[[-1.0, -1.0], [1.0, -1.0], [0.0, 0.2], [-0.6, 1.0], [0.6, 1.0]]);
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let g = Normal::new(0.0, 1.0).unwrap();
        let (m, n) = (8, 10);
        let yaw_dx = [0.0f32, 0.0, 0.0, 0.0, 0.4, 0.0, 0.0, 0.0, 0.0, 0.0];
        let mut z = vec![0.0f32; rows * m];
        let mut dx = vec![0.0f32; rows * n];
        let mut label = vec![false; rows];
        for i in 0..rows {
            let s = if i % 2 == 0 { 1.0f32 } else { -1.0 };
            label[i] = s > 0.0;
            let mag = 1.0 + 0.3 * g.sample(&mut rng) as f32;
            let tx = 3.0 * g.sample(&mut rng) as f32;
            for j in 0..m {
                let yaw_feat = if j < 3 { s * mag } else { 0.0 };
                let trans_feat = if j >= 5 { tx } else { 0.0 };
                z[i * m + j] = yaw_feat + trans_feat + 0.3 * g.sample(&mut rng) as f32;
            }
            for j in 0..n {
                let trans = if j % 2 == 0 { tx } else { 0.0 };
                dx[i * n + j] = s * mag * yaw_dx[j] + trans + 0.05 * g.sample(&mut rng) as f32;
            }
        }
        (z, dx, label, mean)
    }

    #[test]
    fn sign_correlation_separates_a_planted_two_cluster_problem() {
        let (z, dx, label, mean) = planted(600, 3);
        let params = PartitionParams {
            cca: CcaParams {
                components: 1,
                regularisation: 1e-3,
            },
            ..PartitionParams::default()
        };
        let fit = fit_sign_correlation(&z, &dx, 600, 8, 10, &mean, &params).unwrap();
        assert_eq!(fit.rule.domain_count(), 2);
        let bits: Vec<bool> = fit.assignment.iter().map(|&d| d == 1).collect();
        let acc = two_way_accuracy(&bits, &label);
        assert!(acc > 0.95, "accuracy {acc}");
        // Without removing the similarity part, the translation factor wins the top pair.
        let raw = PartitionParams {
            remove_similarity: false,
            ..params
        };
        let fit_raw = fit_sign_correlation(&z, &dx, 600, 8, 10, &mean, &raw).unwrap();
        let bits: Vec<bool> = fit_raw.assignment.iter().map(|&d| d == 1).collect();
        assert!(two_way_accuracy(&bits, &label) < 0.75);
    }

    #[test]
    fn unstandardised_features_give_the_same_split_without_a_ridge() {
        // CCA is invariant to a per-dimension scaling of the features, so with no ridge the
        // split cannot depend on the standardisation, even with columns 1e-3..1e4 apart.
        let (mut z, dx, label, mean) = planted(600, 5);
        for r in z.chunks_exact_mut(8) {
            for (j, v) in r.iter_mut().enumerate() {
                *v *= 10f32.powi(j as i32 - 3);
            }
        }
        let params = |standardise_features| PartitionParams {
            cca: CcaParams {
                components: 1,
                regularisation: 0.0,
            },
            standardise_features,
            ..PartitionParams::default()
        };
        let std = fit_sign_correlation(&z, &dx, 600, 8, 10, &mean, &params(true)).unwrap();
        let raw = fit_sign_correlation(&z, &dx, 600, 8, 10, &mean, &params(false)).unwrap();
        let bits: Vec<bool> = raw.assignment.iter().map(|&d| d == 1).collect();
        assert!(two_way_accuracy(&bits, &label) > 0.95);
        let agree = std
            .assignment
            .iter()
            .zip(&raw.assignment)
            .filter(|(a, b)| a == b)
            .count();
        assert!(agree == 600 || agree == 0, "{agree} of 600 agree");
        let (a, b) = (std.correlations[0], raw.correlations[0]);
        assert!((a - b).abs() < 1e-4, "{a} against {b}");
        // Off, the stored rule only centres: unit scales.
        let DomainRule::SignCorrelation { inv_std, .. } = &raw.rule else {
            panic!("{:?}", raw.rule)
        };
        assert!(inv_std.iter().all(|&v| v == 1.0), "{inv_std:?}");
    }

    /// Five points, each sample with its mirror image: a strong "pitch" factor (the nose moves
    /// down, features 3-5; symmetric under the mirror) and a weaker "yaw" factor (the nose moves
    /// sideways, features 0-2; antisymmetric). Returns pitch and yaw labels.
    fn planted_pitch_and_yaw(pairs: usize, seed: u64) -> (Vec<f32>, Vec<f32>, Vec<bool>, Vec<bool>, Shape) {
        let mean = Shape::from_points(&[[-1.0, -1.0], [1.0, -1.0], [0.0, 0.2], [-0.6, 1.0], [0.6, 1.0]]);
        let mirror = [1usize, 0, 2, 4, 3];
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let g = Normal::new(0.0, 1.0).unwrap();
        let (m, n) = (8, 10);
        let (mut z, mut dx, mut pitch, mut yaw) = (vec![], vec![], vec![], vec![]);
        for i in 0..pairs {
            let sy = if i % 2 == 0 { 1.0f32 } else { -1.0 };
            let sp = if (i / 2) % 2 == 0 { 1.0f32 } else { -1.0 };
            let mut dr = vec![0.0f32; n];
            // The yaw features are the noisier ones, so pitch is the first canonical pair.
            let zr: Vec<f32> = (0..m)
                .map(|j| {
                    let (f, noise) = match j {
                        0..=2 => (sy, 1.0),
                        3..=5 => (sp, 0.4),
                        _ => (0.0, 0.6),
                    };
                    f + noise * g.sample(&mut rng) as f32
                })
                .collect();
            for v in dr.iter_mut() {
                *v = 0.05 * g.sample(&mut rng) as f32;
            }
            dr[4] += 0.2 * sy;
            dr[5] += 0.6 * sp;
            // The mirror image: features of the yaw factor change sign, increments are mirrored.
            let mut zm = zr.clone();
            zm[..3].iter_mut().for_each(|v| *v = -*v);
            let mut dm = vec![0.0f32; n];
            for (k, &j) in mirror.iter().enumerate() {
                dm[2 * j] = -dr[2 * k];
                dm[2 * j + 1] = dr[2 * k + 1];
            }
            z.extend(zr.iter().chain(&zm));
            dx.extend(dr.iter().chain(&dm));
            pitch.extend([sp > 0.0, sp > 0.0]);
            yaw.extend([sy > 0.0, sy < 0.0]);
        }
        (z, dx, pitch, yaw, mean)
    }

    #[test]
    fn the_antisymmetric_component_follows_yaw_where_the_first_follows_pitch() {
        let (z, dx, pitch, yaw, mean) = planted_pitch_and_yaw(400, 11);
        let rows = pitch.len();
        let params = |component| PartitionParams {
            component,
            mirror: vec![1, 0, 2, 4, 3],
            ..PartitionParams::default()
        };
        let acc = |fit: &PartitionFit, label: &[bool]| {
            let bits: Vec<bool> = fit.assignment.iter().map(|&d| d == 1).collect();
            two_way_accuracy(&bits, label)
        };
        let first =
            fit_sign_correlation(&z, &dx, rows, 8, 10, &mean, &params(CanonicalComponent::First)).unwrap();
        assert!(
            acc(&first, &pitch) > 0.95 && acc(&first, &yaw) < 0.6,
            "{} {}",
            acc(&first, &pitch),
            acc(&first, &yaw)
        );
        let anti = fit_sign_correlation(
            &z,
            &dx,
            rows,
            8,
            10,
            &mean,
            &params(CanonicalComponent::Antisymmetric),
        )
        .unwrap();
        assert!(
            acc(&anti, &yaw) > 0.95 && acc(&anti, &pitch) < 0.6,
            "{} {}",
            acc(&anti, &yaw),
            acc(&anti, &pitch)
        );
        // Each sample and its mirror land in opposite domains.
        let opposite = anti.assignment.chunks_exact(2).filter(|p| p[0] != p[1]).count();
        assert!(
            opposite as f64 > 0.95 * (rows / 2) as f64,
            "{opposite} of {}",
            rows / 2
        );
        // The kept pair is the weaker one.
        assert!(anti.correlations[0] < first.correlations[0]);
        // Without the scheme's mirror the choice cannot be made.
        let none = PartitionParams {
            mirror: vec![],
            ..params(CanonicalComponent::Antisymmetric)
        };
        let err = fit_sign_correlation(&z, &dx, rows, 8, 10, &mean, &none)
            .unwrap_err()
            .to_string();
        assert!(
            err.contains("canonical_component") && err.contains("mirror"),
            "{err}"
        );
    }

    #[test]
    fn mirror_symmetry_of_hand_made_functionals() {
        let mirror = [1usize, 0, 2];
        // The two outer points' x moving apart is symmetric; the middle point's x antisymmetric.
        assert!((mirror_symmetry(&[-1.0, 0.0, 1.0, 0.0, 0.0, 0.0], &mirror) - 1.0).abs() < 1e-12);
        assert!((mirror_symmetry(&[0.0, 0.0, 0.0, 0.0, 1.0, 0.0], &mirror) + 1.0).abs() < 1e-12);
        // Half and half: 0.
        assert!(mirror_symmetry(&[0.0, 1.0, 0.0, 0.0, 0.0, 0.0], &mirror).abs() < 1e-12);
    }

    #[test]
    fn pca_rule_gives_eight_domains_and_uses_true_dx_in_training() {
        let (z, dx, _, _) = planted(200, 4);
        let fit = fit_pca(&z, &dx, 200, 8, 10).unwrap();
        assert_eq!(fit.rule.domain_count(), 8);
        assert!(fit.assignment.iter().all(|&d| d < 8));
        let used: std::collections::BTreeSet<usize> = fit.assignment.iter().copied().collect();
        assert!(used.len() >= 4, "{used:?}");
    }

    #[test]
    fn two_way_accuracy_takes_the_better_labelling() {
        let bits = [true, true, false, false];
        assert_eq!(two_way_accuracy(&bits, &[false, false, true, true]), 1.0);
        assert_eq!(two_way_accuracy(&bits, &[true, false, true, false]), 0.5);
    }
}
