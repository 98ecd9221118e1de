//! SDM, GSDM-PCA and GSDM-SC as variants of the one stage loop (`train::descent`): one step per
//! stage whose target is the shape increment in the mean-shape frame (thesis Eq. 3.3), whose
//! descent domains come from the partition rule fitted on the stage's features and increments,
//! with one ridge map per domain plus the stage's global map.

use crate::metrics::normalised_error;
use crate::model::cascade::{apply_canonical_increment, Cascade, CascadeStage, StageSummary};
use crate::model::linear::{LinearMap, Projection};
use crate::shape::{Shape, Similarity2};
pub use crate::train::descent::ShapeFeatures;
use crate::train::descent::{
    mean_feature, ridge_blocks, train_stages, BasisSubset, DescentVariant, HeldOut, StepData,
};
use crate::train::partition::{fit_pca, fit_sign_correlation, PartitionFit, PartitionKind, PartitionParams};
use crate::train::ridge::{RidgeParams, RidgeSpec, RidgeTrainer};
use crate::{Error, Result};
use rayon::prelude::*;
use std::time::Instant;

/// One training sample: an image, its ground truth and one initial shape.
#[derive(Clone, Debug)]
pub struct TrainingSample {
    pub image: usize,
    pub truth: Shape,
    pub start: Shape,
    /// Normalising distance of the ground truth (`metrics::normalising_distance`), for logs.
    pub norm: f64,
}

#[derive(Clone, Debug, PartialEq)]
pub struct CascadeParams {
    pub stages: usize,
    pub partition: PartitionParams,
    pub ridge: RidgeParams,
    /// Size of the per-stage PCA basis of the feature residual; 0 keeps raw features.
    pub feature_components: usize,
    /// Samples the per-stage PCA basis is fitted on (a seeded subset).
    pub pca_samples: usize,
    /// Share of images held out to choose the ridge penalty when it is `auto`.
    pub holdout_fraction: f64,
    pub seed: u64,
    /// Print one line per stage (NME, domains, time) on standard error.
    pub verbose: bool,
}

impl Default for CascadeParams {
    fn default() -> Self {
        CascadeParams {
            stages: 5,
            partition: PartitionParams::default(),
            ridge: RidgeParams::default(),
            feature_components: 256,
            pca_samples: 4000,
            holdout_fraction: 0.15,
            seed: 7,
            verbose: false,
        }
    }
}

/// Validated cascade settings.
#[derive(Clone, Debug)]
pub struct CascadeSpec {
    pub params: CascadeParams,
    pub ridge: RidgeSpec,
}

/// The checks every trainer shares: the PCA basis sample count and the held-out share.
pub(crate) fn check_sampling(pca_samples: usize, holdout_fraction: f64) -> Result<()> {
    if pca_samples < 10 {
        return Err(Error::invalid("pca_samples", pca_samples, "must be >= 10"));
    }
    if !(0.0..0.9).contains(&holdout_fraction) {
        return Err(Error::invalid(
            "holdout_fraction",
            holdout_fraction,
            "must be in [0, 0.9)",
        ));
    }
    Ok(())
}

impl CascadeParams {
    pub fn check(&self) -> Result<CascadeSpec> {
        if !(1..=20).contains(&self.stages) {
            return Err(Error::invalid("stages", self.stages, "must be in 1..=20"));
        }
        self.partition.check()?;
        if let Some(n) = self
            .partition
            .partition_stages
            .filter(|&n| n == 0 || n > self.stages)
        {
            return Err(Error::invalid(
                "partition_stages",
                n,
                format!(
                    "must be in 1..={} (`stages`; partition = \"none\" trains SDM)",
                    self.stages
                ),
            ));
        }
        if self.feature_components > 4096 {
            return Err(Error::invalid(
                "feature_components",
                self.feature_components,
                "must be <= 4096",
            ));
        }
        check_sampling(self.pca_samples, self.holdout_fraction)?;
        Ok(CascadeSpec {
            params: self.clone(),
            ridge: self.ridge.check()?,
        })
    }
}

/// Mean / median / standard deviation of per-sample errors.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ErrorStats {
    pub mean: f64,
    pub median: f64,
    pub std: f64,
}

impl ErrorStats {
    pub fn of(values: &[f64]) -> ErrorStats {
        if values.is_empty() {
            return ErrorStats {
                mean: 0.0,
                median: 0.0,
                std: 0.0,
            };
        }
        let n = values.len() as f64;
        let mean = values.iter().sum::<f64>() / n;
        let std = (values.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / n).sqrt();
        let mut sorted = values.to_vec();
        sorted.sort_by(|a, b| a.total_cmp(b));
        let mid = sorted.len() / 2;
        let median = if sorted.len().is_multiple_of(2) {
            0.5 * (sorted[mid - 1] + sorted[mid])
        } else {
            sorted[mid]
        };
        ErrorStats { mean, median, std }
    }
}

/// What happened in one stage.
#[derive(Clone, Debug)]
pub struct StageReport {
    pub nme: ErrorStats,
    pub domain_sizes: Vec<usize>,
    pub fallback: Vec<bool>,
    pub canonical_correlations: Vec<f64>,
    /// Penalty chosen per domain (global last).
    pub lambdas: Vec<f64>,
    /// PCA rule only: share of samples whose feature-only domain equals the true-`dx` domain.
    pub rule_agreement: Option<f64>,
    pub seconds: f64,
}

impl StageReport {
    pub fn summary(&self) -> StageSummary {
        StageSummary {
            domain_sizes: self.domain_sizes.clone(),
            fallback: self.fallback.clone(),
            canonical_correlations: self.canonical_correlations.clone(),
            train_nme_mean: self.nme.mean,
            train_nme_median: self.nme.median,
            train_nme_std: self.nme.std,
            seconds: self.seconds,
        }
    }
}

#[derive(Clone, Debug)]
pub struct TrainingReport {
    pub initial_nme: ErrorStats,
    pub stages: Vec<StageReport>,
    pub seconds: f64,
}

/// Trains a cascade; `fit` returns the fitted `Cascade` (which only predicts) and a report.
#[derive(Clone, Debug)]
pub struct CascadeTrainer {
    spec: CascadeSpec,
}

impl CascadeTrainer {
    pub fn new(spec: CascadeSpec) -> Self {
        CascadeTrainer { spec }
    }

    pub fn spec(&self) -> &CascadeSpec {
        &self.spec
    }

    /// `mean_shape` is the shape of the canonical frame the features map to (used to remove
    /// the similarity part of increments before CCA).
    pub fn fit<F: ShapeFeatures>(
        &self,
        features: &F,
        mean_shape: &Shape,
        samples: &[TrainingSample],
    ) -> Result<(Cascade, TrainingReport)> {
        let t0 = Instant::now();
        let p = &self.spec.params;
        if samples.len() < 4 {
            return Err(Error::numerical(
                "cascade training",
                format!("needs at least 4 samples, got {}", samples.len()),
            ));
        }
        let n = 2 * mean_shape.len();
        if let Some(bad) = samples
            .iter()
            .find(|s| 2 * s.truth.len() != n || 2 * s.start.len() != n)
        {
            return Err(Error::Dimension {
                context: format!("training sample of image {}", bad.image),
                expected: mean_shape.len(),
                got: bad.truth.len(),
            });
        }
        let phi_star = mean_truth_features(features, samples)?;
        let mut variant = ShapeIncrements {
            spec: &self.spec,
            mean_shape,
            samples,
            images: samples.iter().map(|s| s.image).collect(),
            all_rows: (0..samples.len()).collect(),
            shapes: samples.iter().map(|s| s.start.clone()).collect(),
            feature_dim: features.dim(),
            stages: vec![],
            reports: vec![],
        };
        let initial_nme = variant.errors();
        if p.verbose {
            eprintln!(
                "stage 0 (initial): NME mean {:.2} % median {:.2} % std {:.2} %",
                100.0 * initial_nme.mean,
                100.0 * initial_nme.median,
                100.0 * initial_nme.std
            );
        }
        train_stages(&mut variant, features, &phi_star, p.stages)?;
        Ok((
            Cascade {
                phi_star,
                stages: variant.stages,
            },
            TrainingReport {
                initial_nme,
                stages: variant.reports,
                seconds: t0.elapsed().as_secs_f64(),
            },
        ))
    }
}

/// The (G)SDM variant of the stage loop: every sample is a shape, its target the increment to
/// its ground truth in the mean-shape frame.
struct ShapeIncrements<'a> {
    spec: &'a CascadeSpec,
    mean_shape: &'a Shape,
    samples: &'a [TrainingSample],
    images: Vec<usize>,
    all_rows: Vec<usize>,
    shapes: Vec<Shape>,
    feature_dim: usize,
    stages: Vec<CascadeStage>,
    reports: Vec<StageReport>,
}

impl ShapeIncrements<'_> {
    fn errors(&self) -> ErrorStats {
        let e: Vec<f64> = self
            .shapes
            .iter()
            .zip(self.samples)
            .map(|(s, t)| normalised_error(s, &t.truth, t.norm))
            .collect();
        ErrorStats::of(&e)
    }
}

impl DescentVariant for ShapeIncrements<'_> {
    type Step = (CascadeStage, StageReport);

    fn steps(&self) -> usize {
        1
    }

    fn images(&self) -> &[usize] {
        &self.images
    }

    fn shapes(&self) -> Vec<Shape> {
        self.shapes.clone()
    }

    fn basis_plan(&self, stage: usize) -> Option<(BasisSubset, usize)> {
        let p = &self.spec.params;
        (p.feature_components > 0 && p.feature_components < self.feature_dim).then(|| {
            (
                BasisSubset {
                    samples: p.pca_samples,
                    seed: p.seed,
                    salt: 0xA11CE + stage as u64,
                },
                p.feature_components,
            )
        })
    }

    fn label(&self, stage: usize, _step: usize) -> String {
        format!("stage {} features", stage + 1)
    }

    /// `dx = T (x* - x)`: the increment to the truth in the mean-shape frame.
    fn targets(&self, _step: usize, shapes: &[Shape], to_canonical: &[Similarity2]) -> (Vec<f32>, usize) {
        let n = 2 * self.mean_shape.len();
        let mut dx = vec![0.0f32; shapes.len() * n];
        dx.par_chunks_mut(n).enumerate().for_each(|(i, dr)| {
            let t = &to_canonical[i];
            for ((o, c), g) in dr
                .chunks_exact_mut(2)
                .zip(shapes[i].points())
                .zip(self.samples[i].truth.points())
            {
                let v = t.apply_linear([g[0] - c[0], g[1] - c[1]]);
                o[0] = v[0];
                o[1] = v[1];
            }
        });
        (dx, n)
    }

    fn fit_step(&mut self, stage: usize, _step: usize, data: &StepData) -> Result<Self::Step> {
        let p = &self.spec.params;
        let (rows, m, n) = (self.samples.len(), data.features, data.target_dim);
        let kind = if p.partition.partitions(stage) {
            p.partition.kind
        } else {
            PartitionKind::None
        };
        let partition = match kind {
            PartitionKind::None => PartitionFit {
                rule: crate::model::domain::DomainRule::Single,
                assignment: vec![0; rows],
                correlations: vec![],
            },
            PartitionKind::Pca => fit_pca(&data.z, &data.targets, rows, m, n)?,
            PartitionKind::SignCorrelation => {
                fit_sign_correlation(&data.z, &data.targets, rows, m, n, self.mean_shape, &p.partition)?
            }
        };
        self.fit_maps(data, partition)
    }

    /// Moves every shape with the feature-only rule, exactly as at detection time.
    fn update(&mut self, _step: usize, data: &StepData, (stage, _): &Self::Step) {
        let m = data.features;
        self.shapes.par_iter_mut().enumerate().for_each_init(
            || (Vec::new(), Vec::new()),
            |(dx, est), (i, shape)| {
                stage.increment_reduced(&data.z[i * m..(i + 1) * m], dx, est);
                apply_canonical_increment(shape, dx, &data.to_canonical[i]);
            },
        );
    }

    fn report(&mut self, stage: usize, _step: usize, (_, report): &mut Self::Step, seconds: f64) {
        let p = &self.spec.params;
        report.nme = self.errors();
        report.seconds = seconds;
        if p.verbose {
            eprintln!(
                "stage {} ({}): NME mean {:.2} % median {:.2} % std {:.2} %; domains {:?}{}{}{}; lambda {:?}; {:.1} s",
                stage + 1,
                p.partition.kind.name(),
                100.0 * report.nme.mean,
                100.0 * report.nme.median,
                100.0 * report.nme.std,
                report.domain_sizes,
                if report.fallback.iter().any(|&f| f) {
                    format!(" (fallback to global: {:?})", report.fallback)
                } else {
                    String::new()
                },
                report.rule_agreement.map_or(String::new(), |a| format!(
                    "; feature-only rule agrees on {:.1} %",
                    100.0 * a
                )),
                if report.canonical_correlations.is_empty() {
                    String::new()
                } else {
                    format!("; canonical correlations {:.3?}", report.canonical_correlations)
                },
                report.lambdas,
                report.seconds
            );
        }
    }

    fn finish_stage(&mut self, projection: Option<Projection>, steps: Vec<Self::Step>) -> Result<()> {
        for (mut stage, report) in steps {
            stage.projection = projection.clone();
            self.stages.push(stage);
            self.reports.push(report);
        }
        Ok(())
    }
}

impl ShapeIncrements<'_> {
    /// One ridge map per domain and the stage's global map (over all samples), which a domain
    /// with fewer than `min_domain_samples` samples falls back to.
    fn fit_maps(&self, data: &StepData, partition: PartitionFit) -> Result<(CascadeStage, StageReport)> {
        let p = &self.spec.params;
        let domains = partition.rule.domain_count();
        let (rows, m, n) = (self.samples.len(), data.features, data.target_dim);
        let trainers = ridge_blocks(
            &self.spec.ridge,
            data.regression(),
            &self.images,
            &self.all_rows,
            domains,
            |i| partition.assignment[i],
            HeldOut {
                fraction: p.holdout_fraction,
                seed: p.seed,
                salt: 0x4E1D,
            },
        );
        let mut global = RidgeTrainer::new(&self.spec.ridge, m, n);
        for t in &trainers {
            global.merge(t);
        }
        let global_fit = global.fit()?;
        let mut maps: Vec<Option<LinearMap>> = vec![];
        let mut lambdas = vec![];
        let mut sizes = vec![];
        let mut fallback = vec![];
        for t in &trainers {
            let count = t.samples() as usize;
            sizes.push(count);
            if domains > 1 && count >= p.partition.min_domain_samples.max(2) {
                let fit = t.fit()?;
                lambdas.push(fit.lambda);
                maps.push(Some(fit.map));
                fallback.push(false);
            } else {
                lambdas.push(global_fit.lambda);
                maps.push(None);
                fallback.push(domains > 1);
            }
        }
        lambdas.push(global_fit.lambda);
        let stage = CascadeStage {
            projection: None,
            rule: partition.rule,
            global: global_fit.map,
            domains: if domains > 1 { maps } else { vec![None] },
        };
        let rule_agreement = if stage.rule.needs_shape_estimate() {
            let same = (0..rows)
                .into_par_iter()
                .map_init(Vec::new, |est, i| {
                    usize::from(stage.domain_reduced(data.z_row(i), est) == partition.assignment[i])
                })
                .sum::<usize>();
            Some(same as f64 / rows as f64)
        } else {
            None
        };
        let report = StageReport {
            nme: ErrorStats::of(&[]),
            domain_sizes: sizes,
            fallback,
            canonical_correlations: partition.correlations,
            lambdas,
            rule_agreement,
            seconds: 0.0,
        };
        Ok((stage, report))
    }
}

/// `phi_mean*`: the mean feature at the ground-truth shapes, one vote per image.
fn mean_truth_features<F: ShapeFeatures>(features: &F, samples: &[TrainingSample]) -> Result<Vec<Vec<f32>>> {
    let mut seen = std::collections::HashSet::new();
    let firsts: Vec<(usize, &Shape)> = samples
        .iter()
        .filter(|s| seen.insert(s.image))
        .map(|s| (s.image, &s.truth))
        .collect();
    mean_feature(features, &firsts)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn error_stats_of_a_small_set() {
        let s = ErrorStats::of(&[1.0, 2.0, 3.0, 10.0]);
        assert_eq!(s.mean, 4.0);
        assert_eq!(s.median, 2.5);
        assert!((s.std - ((9.0f64 + 4.0 + 1.0 + 36.0) / 4.0).sqrt()).abs() < 1e-12);
    }

    /// Features linear in the landmark offset: `phi = A (x - x*)`, so `phi* = 0` and one ridge
    /// stage recovers `A^+` exactly.
    struct LinearFeatures {
        a: Vec<f32>,
        truths: Vec<Shape>,
        d: usize,
    }

    impl ShapeFeatures for LinearFeatures {
        fn dim(&self) -> usize {
            self.d
        }
        fn extract(
            &self,
            _stage: usize,
            image: usize,
            shape: &Shape,
            out: &mut [f32],
        ) -> Result<Similarity2> {
            let off: Vec<f32> = shape
                .as_flat()
                .iter()
                .zip(self.truths[image].as_flat())
                .map(|(a, b)| a - b)
                .collect();
            for (o, row) in out.iter_mut().zip(self.a.chunks_exact(off.len())) {
                *o = row.iter().zip(&off).map(|(p, q)| p * q).sum();
            }
            Ok(Similarity2::identity())
        }
    }

    fn linear_problem(images: usize) -> (LinearFeatures, Vec<TrainingSample>, Shape) {
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(9);
        let mean = Shape::from_points(&[[-1.0, -1.0], [1.0, -1.0], [0.0, 0.5], [0.0, 1.2]]);
        let d = 12;
        let a: Vec<f32> = (0..d * 8).map(|_| rng.gen_range(-1.0..1.0)).collect();
        let mut truths = vec![];
        let mut samples = vec![];
        for i in 0..images {
            let t: Vec<f32> = mean
                .as_flat()
                .iter()
                .map(|v| v + rng.gen_range(-0.1..0.1))
                .collect();
            let truth = Shape::from_flat(t).unwrap();
            for _ in 0..4 {
                let start: Vec<f32> = truth
                    .as_flat()
                    .iter()
                    .map(|v| v + rng.gen_range(-0.3..0.3))
                    .collect();
                samples.push(TrainingSample {
                    image: i,
                    truth: truth.clone(),
                    start: Shape::from_flat(start).unwrap(),
                    norm: 1.0,
                });
            }
            truths.push(truth);
        }
        (LinearFeatures { a, truths, d }, samples, mean)
    }

    #[test]
    fn one_stage_solves_a_linear_feature_problem() {
        let (f, samples, mean) = linear_problem(60);
        let params = CascadeParams {
            stages: 2,
            partition: PartitionParams {
                kind: PartitionKind::None,
                ..PartitionParams::default()
            },
            ridge: RidgeParams::new().lambda(1e-6),
            feature_components: 0,
            ..CascadeParams::default()
        };
        let (cascade, report) = CascadeTrainer::new(params.check().unwrap())
            .fit(&f, &mean, &samples)
            .unwrap();
        assert_eq!(cascade.stages.len(), 2);
        assert!(
            report.stages[0].nme.mean < 1e-3 * report.initial_nme.mean,
            "{:?}",
            report.stages[0].nme
        );
    }

    #[test]
    fn partition_stages_leaves_the_later_stages_on_the_global_map() {
        let (f, samples, mean) = linear_problem(60);
        let params = |partition_stages| CascadeParams {
            stages: 3,
            partition: PartitionParams {
                kind: PartitionKind::SignCorrelation,
                min_domain_samples: 2,
                partition_stages,
                ..PartitionParams::default()
            },
            ridge: RidgeParams::new().lambda(1e-3),
            feature_components: 6,
            pca_samples: 50,
            ..CascadeParams::default()
        };
        let (all, _) = CascadeTrainer::new(params(None).check().unwrap())
            .fit(&f, &mean, &samples)
            .unwrap();
        let (first, report) = CascadeTrainer::new(params(Some(1)).check().unwrap())
            .fit(&f, &mean, &samples)
            .unwrap();
        let kinds = |c: &Cascade| c.stages.iter().map(|s| s.rule.kind()).collect::<Vec<_>>();
        let sc = PartitionKind::SignCorrelation;
        assert_eq!(kinds(&all), vec![sc; 3]);
        assert_eq!(kinds(&first), vec![sc, PartitionKind::None, PartitionKind::None]);
        // The partitioned first stage is the same fit either way.
        assert_eq!(all.stages[0].global, first.stages[0].global);
        assert!(report.stages[1].canonical_correlations.is_empty());
        assert!(params(Some(0)).check().is_err());
        let too_many = params(Some(4)).check().unwrap_err().to_string();
        assert!(
            too_many.contains("partition_stages") && too_many.contains('3'),
            "{too_many}"
        );
    }

    #[test]
    fn tiny_domains_fall_back_to_the_global_map_and_say_so() {
        let (f, samples, mean) = linear_problem(30);
        let base = CascadeParams {
            stages: 1,
            ridge: RidgeParams::new().lambda(1e-3),
            feature_components: 6,
            pca_samples: 50,
            ..CascadeParams::default()
        };
        let sdm = CascadeParams {
            partition: PartitionParams {
                kind: PartitionKind::None,
                ..PartitionParams::default()
            },
            ..base.clone()
        };
        let starved = CascadeParams {
            partition: PartitionParams {
                kind: PartitionKind::SignCorrelation,
                min_domain_samples: 1_000_000,
                ..PartitionParams::default()
            },
            ..base
        };
        let (a, ra) = CascadeTrainer::new(sdm.check().unwrap())
            .fit(&f, &mean, &samples)
            .unwrap();
        let (b, rb) = CascadeTrainer::new(starved.check().unwrap())
            .fit(&f, &mean, &samples)
            .unwrap();
        assert_eq!(rb.stages[0].fallback, vec![true, true]);
        assert!(b.stages[0].domains.iter().all(|m| m.is_none()));
        assert_eq!(rb.stages[0].domain_sizes.iter().sum::<usize>(), samples.len());
        // With every domain on the global map the stage is plain SDM.
        assert_eq!(a.stages[0].global, b.stages[0].global);
        assert_eq!(ra.stages[0].nme, rb.stages[0].nme);
    }
}
