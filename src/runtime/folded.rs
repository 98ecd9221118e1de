//! Cascade stages folded for detection: a stage with a feature basis `B` maps the residual by
//! `dx = R_d (B dphi) + b_d` (thesis Eq. 3.3 on the reduced residual), so at detection time the
//! basis can be multiplied into the maps once, `dx = (R_d B) dphi + b_d`, and likewise into the
//! sign-correlation rule's projection. One pass over the 2,000-odd residual values with the
//! d_out = 136 rows of the chosen map replaces the pass with the basis's few hundred rows and the
//! small map after it: about half the multiply-adds per stage.
//!
//! The folded weights are rounded to f16 (as the model file stores its bases), so detection
//! agrees with the plain stage update to the f16 rounding of the products, not bit for bit.
//! Stages without a basis, and stages with the PCA rule (which needs the global map's estimate
//! first), keep the plain path.

use crate::model::cascade::CascadeStage;
use crate::model::domain::DomainRule;
use crate::model::linear::{HalfProjection, LinearMap, Projection};
use faer::linalg::matmul::matmul;
use faer::{Accum, MatMut, MatRef, Par};

/// A stage whose basis is multiplied into its rule and maps.
#[derive(Clone, Debug)]
pub struct FoldedStage {
    /// Sign-correlation rule on the raw residual: bit `j` of the domain is `(A dphi)_j > c_j`.
    rule: Option<(HalfProjection, Vec<f32>)>,
    /// The distinct maps a domain can use (a fallback domain shares the global one).
    maps: Vec<(HalfProjection, Vec<f32>)>,
    /// Per domain, its entry in `maps`.
    map_of_domain: Vec<usize>,
}

impl FoldedStage {
    /// `None` where the stage has no basis or its rule needs the shape estimate (PCA).
    pub fn fold(stage: &CascadeStage) -> Option<Self> {
        let basis = stage.projection.as_ref()?;
        let rule = match &stage.rule {
            DomainRule::Single => None,
            DomainRule::SignCorrelation { mean, inv_std, p, r } => {
                // u = P ((B dphi - mean) * inv_std) = (P diag(inv_std) B) dphi - P (mean * inv_std).
                let m = mean.len();
                let scaled: Vec<f32> = p
                    .chunks_exact(m)
                    .flat_map(|row| row.iter().zip(inv_std).map(|(a, s)| a * s))
                    .collect();
                let c = scaled
                    .chunks_exact(m)
                    .map(|row| row.iter().zip(mean).map(|(a, mu)| a * mu).sum())
                    .collect();
                Some((half(&times_basis(&scaled, *r, basis), *r, basis.d_in), c))
            }
            DomainRule::Pca { .. } => return None,
        };
        let mut maps: Vec<(&LinearMap, (HalfProjection, Vec<f32>))> = Vec::new();
        let mut map_of_domain = Vec::with_capacity(stage.rule.domain_count());
        for d in 0..stage.rule.domain_count() {
            let map = stage.map_of(d);
            let at = match maps.iter().position(|(m, _)| std::ptr::eq(*m, map)) {
                Some(i) => i,
                None => {
                    let w = times_basis(&map.w, map.d_out, basis);
                    maps.push((map, (half(&w, map.d_out, basis.d_in), map.b.clone())));
                    maps.len() - 1
                }
            };
            map_of_domain.push(at);
        }
        Some(FoldedStage {
            rule,
            maps: maps.into_iter().map(|(_, m)| m).collect(),
            map_of_domain,
        })
    }

    /// The increment of a raw residual `dphi` into `dx`; returns the domain used.
    pub fn increment(&self, dphi: &[f32], dx: &mut Vec<f32>, u: &mut Vec<f32>) -> usize {
        let mut d = 0;
        if let Some((a, c)) = &self.rule {
            u.resize(a.rows(), 0.0);
            a.apply(dphi, u);
            for (j, (v, c)) in u.iter().zip(c).enumerate() {
                if v > c {
                    d |= 1 << j;
                }
            }
        }
        let (w, b) = &self.maps[self.map_of_domain[d]];
        dx.resize(w.rows(), 0.0);
        w.apply(dphi, dx);
        dx.iter_mut().zip(b).for_each(|(v, b)| *v += b);
        d
    }
}

/// `M B` for a row-major `rows x basis.rows` matrix `M`: row-major `rows x basis.d_in`.
fn times_basis(m: &[f32], rows: usize, basis: &Projection) -> Vec<f32> {
    let (k, n) = (basis.rows, basis.d_in);
    let mut out = vec![0.0f32; rows * n];
    // Row-major matrices are the column-major transposes: (M B)^T = B^T M^T.
    matmul(
        MatMut::from_column_major_slice_mut(&mut out, n, rows),
        Accum::Replace,
        MatRef::from_column_major_slice(&basis.basis, n, k),
        MatRef::from_column_major_slice(m, k, rows),
        1.0f32,
        Par::Seq,
    );
    out
}

fn half(w: &[f32], rows: usize, d_in: usize) -> HalfProjection {
    HalfProjection::rounded(rows, d_in, w)
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    fn random(rng: &mut ChaCha8Rng, n: usize) -> Vec<f32> {
        (0..n).map(|_| rng.gen_range(-1.0..1.0)).collect()
    }

    /// A stage with a 12-row basis over 40 features, a two-component sign-correlation rule
    /// (four domains, domain 2 fallen back to the global map) and 6 outputs.
    fn stage(rng: &mut ChaCha8Rng) -> CascadeStage {
        let (d, k, out, r) = (40, 12, 6, 2);
        let map =
            |rng: &mut ChaCha8Rng| LinearMap::new(k, out, random(rng, k * out), random(rng, out)).unwrap();
        CascadeStage {
            projection: Some(Projection {
                d_in: d,
                rows: k,
                basis: random(rng, k * d),
            }),
            rule: DomainRule::SignCorrelation {
                mean: random(rng, k),
                inv_std: (0..k).map(|_| rng.gen_range(0.5..2.0)).collect(),
                p: random(rng, r * k),
                r,
            },
            global: map(rng),
            domains: vec![Some(map(rng)), Some(map(rng)), None, Some(map(rng))],
        }
    }

    #[test]
    fn folded_stage_picks_the_plain_domain_and_increment() {
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        let st = stage(&mut rng);
        let folded = FoldedStage::fold(&st).expect("a basis and a sign-correlation rule");
        // The fallback domain shares the global map: four domains, four distinct maps.
        assert_eq!(folded.maps.len(), 4);
        assert_eq!(folded.map_of_domain.len(), 4);
        let mut seen = [false; 4];
        let mut flips = 0;
        let (mut z, mut want, mut got, mut est, mut u) = (vec![], vec![], vec![], vec![], vec![]);
        for _ in 0..200 {
            let dphi = random(&mut rng, 40);
            st.reduce(&dphi, &mut z);
            let d_plain = st.increment_reduced(&z, &mut want, &mut est);
            let d = folded.increment(&dphi, &mut got, &mut u);
            // The rule's value is rounded through f16 weights: a residual within that rounding
            // of a domain boundary may land on the other side, but only there.
            if d != d_plain {
                flips += 1;
                continue;
            }
            seen[d] = true;
            let scale = want.iter().map(|v| v.abs()).fold(1.0f32, f32::max);
            for (g, w) in got.iter().zip(&want) {
                // f16 weights: relative rounding 2^-11 on each of the 40 products.
                assert!((g - w).abs() < 2e-3 * scale * 40f32.sqrt(), "{g} vs {w}");
            }
        }
        assert!(seen.iter().all(|&s| s), "every domain exercised: {seen:?}");
        assert!(flips <= 4, "{flips} of 200 residuals changed domain");
    }

    #[test]
    fn stages_without_a_basis_or_with_the_pca_rule_stay_plain() {
        let mut rng = ChaCha8Rng::seed_from_u64(6);
        let mut st = stage(&mut rng);
        st.rule = DomainRule::Pca {
            shape_mean: vec![0.0; 6],
            shape_pcs: vec![0.0; 12],
            feature_mean: vec![0.0; 12],
            feature_pc: vec![0.0; 12],
        };
        assert!(FoldedStage::fold(&st).is_none());
        st.rule = DomainRule::Single;
        assert!(FoldedStage::fold(&st).is_some());
        st.projection = None;
        assert!(FoldedStage::fold(&st).is_none());
    }
}
