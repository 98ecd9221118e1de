//! SCDM training (thesis Sec. 3.2.1, Eq. 3.23-3.24): per stage a PCA basis of the feature
//! residual, then four ridge maps learned in sequence, pose, displacement, expression,
//! identity, each from HOG features re-extracted at the landmarks `s(P)` of the parameters
//! updated by the maps before it.
//!
//! Training targets `P*` come from the synthetic ground truth ([`targets_from_truth`]) or, for
//! faces annotated in 2D only, from fitting the bilinear model to the annotations
//! ([`targets_by_fitting`], Eq. 3.18-3.19). In both, `D*` is what the projection leaves, so
//! `s(P*)` is the annotation exactly.

use crate::face3d::Pose;
use crate::features::FaceCrop;
use crate::features::{HogParams, ShapeIndexedHog, StageFeatures};
use crate::fit::{fit_single_image, LandmarkFitter, PinholeCamera};
use crate::io::Sample;
use crate::metrics::{normalised_error, normalising_distance};
use crate::model::linear::{LinearMap, Projection};
use crate::model::scdm::{
    rotation_vector, yaw_domain, Block, FaceParams, ScdmGeometry, ScdmModel, ScdmStage,
};
use crate::scheme::LandmarkScheme;
use crate::shape::{Shape, Similarity2};
use crate::train::cascade::{check_sampling, ErrorStats};
use crate::train::data::{CropFace, HogFeatures};
use crate::train::descent::{
    mean_feature, ridge_blocks, train_stages, BasisSubset, DescentVariant, HeldOut, Regression, StepData,
};
use crate::train::ridge::{RidgeParams, RidgeSpec};
use crate::{Error, Result};
use nalgebra::{DMatrix, DVector, Matrix3, Rotation3, SymmetricEigen, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;
use rayon::prelude::*;
use serde::Serialize;
use std::time::Instant;

/// SCDM hyperparameters.
#[derive(Clone, Debug, PartialEq)]
pub struct ScdmParams {
    pub stages: usize,
    /// Size of the per-stage PCA basis of the feature residual (shared by the four steps).
    pub feature_components: usize,
    pub pca_samples: usize,
    pub ridge: RidgeParams,
    pub holdout_fraction: f64,
    /// Initial parameter sets per training face: the mean, shifted, scaled and rolled.
    pub perturbations: usize,
    /// Standard deviation of the centre shift, as a fraction of the face box.
    pub translation_std: f64,
    /// Standard deviation of the relative scale (applied to the depth).
    pub scale_std: f64,
    /// Standard deviation of the in-plane roll, degrees.
    pub roll_std_deg: f64,
    /// Draws are truncated at this many standard deviations.
    pub truncate: f64,
    pub seed: u64,
    /// Choose the expression and identity penalties by the landmark error they leave rather than
    /// by the coefficient error (see [`VisibleMetric`]).
    pub landmark_metric: bool,
    /// From the second stage on, two descent domains by the sign of the estimated yaw.
    pub yaw_domains: bool,
    /// A domain with fewer training samples uses the stage's map over all samples.
    pub min_domain_samples: usize,
    pub verbose: bool,
}

impl Default for ScdmParams {
    fn default() -> Self {
        ScdmParams {
            stages: 4,
            feature_components: 128,
            pca_samples: 1500,
            ridge: scdm_ridge(),
            holdout_fraction: 0.15,
            perturbations: 5,
            translation_std: 0.04,
            scale_std: 0.05,
            roll_std_deg: 5.0,
            truncate: 2.5,
            seed: 7,
            landmark_metric: true,
            yaw_domains: true,
            min_domain_samples: 200,
            verbose: false,
        }
    }
}

/// The ridge settings of every SCDM map: the default penalty grid extended upwards, since the
/// displacement, expression and identity steps move landmarks by a pixel or less and their
/// held-out optimum sits at strong penalties.
pub fn scdm_ridge() -> RidgeParams {
    let mut r = RidgeParams::default();
    r.grid.extend([3.0, 10.0, 30.0]);
    r
}

/// Validated [`ScdmParams`].
#[derive(Clone, Debug)]
pub struct ScdmSpec {
    pub params: ScdmParams,
    pub ridge: RidgeSpec,
}

impl ScdmParams {
    pub fn check(&self) -> Result<ScdmSpec> {
        if !(1..=12).contains(&self.stages) {
            return Err(Error::invalid("stages", self.stages, "must be in 1..=12"));
        }
        if !(1..=1024).contains(&self.feature_components) {
            return Err(Error::invalid(
                "feature_components",
                self.feature_components,
                "must be in 1..=1024",
            ));
        }
        check_sampling(self.pca_samples, self.holdout_fraction)?;
        if !(1..=100).contains(&self.perturbations) {
            return Err(Error::invalid(
                "perturbations.count",
                self.perturbations,
                "must be in 1..=100",
            ));
        }
        for (name, v, hi) in [
            ("perturbations.translation_std", self.translation_std, 0.5),
            ("perturbations.scale_std", self.scale_std, 0.5),
            ("perturbations.rotation_std_deg", self.roll_std_deg, 45.0),
        ] {
            if !(v.is_finite() && (0.0..=hi).contains(&v)) {
                return Err(Error::invalid(name, v, format!("must be in [0, {hi}]")));
            }
        }
        if !(self.truncate.is_finite() && self.truncate > 0.0) {
            return Err(Error::invalid(
                "perturbations.truncate",
                self.truncate,
                "must be positive",
            ));
        }
        Ok(ScdmSpec {
            params: self.clone(),
            ridge: self.ridge.check()?,
        })
    }
}

/// What one coordinate step did on the training set.
#[derive(Clone, Debug, Serialize)]
pub struct StepReport {
    pub stage: usize,
    pub block: &'static str,
    /// Landmark NME of `s(P)` after the step (normalised as the scheme says).
    pub nme: f64,
    /// RMS of the block's residual `P* - P` after the step.
    pub residual_rms: f64,
    /// Penalty of the first domain's map.
    pub lambda: f64,
    /// Training samples per descent domain.
    pub domain_sizes: Vec<usize>,
    /// A run fact, not stored in the model (so a retrain reproduces its bytes).
    #[serde(skip)]
    pub seconds: f64,
}

#[derive(Clone, Debug, Serialize)]
pub struct ScdmReport {
    pub initial_nme: f64,
    pub steps: Vec<StepReport>,
    /// A run fact, not stored in the model.
    #[serde(skip)]
    pub seconds: f64,
}

pub struct ScdmTrainer {
    spec: ScdmSpec,
}

/// The landmark metric of a coefficient block: `M = J^T J / L`, `J = ds/db` at the mean
/// parameters (central differences), and its square root `S` (plus a tiny ridge, so it inverts).
///
/// Most directions of the expression and identity spaces barely move the 2D landmarks (the
/// first expression direction is a global scale, which the pose's depth already took; others
/// change depth only), so the held-out error in coefficient units is dominated by what no image
/// feature can see, and the ridge penalty it picks shrinks every prediction to nothing. Fitting
/// the ridge to `S Δb` and mapping the solution back by `S^-1` gives exactly the coefficient-space
/// ridge (ridge regression commutes with a linear change of the targets); only the penalty is
/// then chosen by the landmark error it leaves.
struct VisibleMetric {
    sqrt: DMatrix<f64>,
    inv_sqrt: DMatrix<f64>,
}

impl VisibleMetric {
    fn at(g: &ScdmGeometry, mean: &FaceParams, b: Block) -> Result<VisibleMetric> {
        let n = mean.block_len(b);
        let positions = |q: &FaceParams| g.positions(&g.person(&q.identity), &q.expression);
        // Association frozen at the mean so the differences stay smooth.
        let (_, subset) = g.projected(mean, &positions(mean));
        let project = |q: &FaceParams| -> Vec<f32> {
            let pos = positions(q);
            let pose = g.pose(q);
            let cam = g.camera();
            subset.iter().flat_map(|&k| pose.project(&cam, pos[k])).collect()
        };
        let h = 1e-3f32;
        let rows = 2 * subset.len();
        let mut jac = DMatrix::<f64>::zeros(rows, n);
        for k in 0..n {
            let mut step = vec![0.0f32; n];
            step[k] = h;
            let (mut a, mut c) = (mean.clone(), mean.clone());
            a.apply(b, &step);
            step[k] = -h;
            c.apply(b, &step);
            for (r, (pa, pc)) in project(&a).iter().zip(project(&c)).enumerate() {
                jac[(r, k)] = (pa - pc) as f64 / (2.0 * h as f64);
            }
        }
        let m = jac.transpose() * &jac / subset.len().max(1) as f64;
        let eig = SymmetricEigen::new(m);
        let top = eig.eigenvalues.iter().copied().fold(0.0f64, f64::max);
        if !(top.is_finite() && top > 0.0) {
            return Err(Error::numerical(
                format!("SCDM {} metric", b.name()),
                "the landmarks do not move with these coefficients",
            ));
        }
        let floor = 1e-8 * top;
        let root = eig.eigenvalues.map(|v| v.max(0.0).sqrt() + floor.sqrt());
        let v = &eig.eigenvectors;
        Ok(VisibleMetric {
            sqrt: v * DMatrix::from_diagonal(&root) * v.transpose(),
            inv_sqrt: v * DMatrix::from_diagonal(&root.map(|r| 1.0 / r)) * v.transpose(),
        })
    }

    fn whiten(&self, rows: &mut [f32], n: usize) {
        for row in rows.chunks_exact_mut(n) {
            let y = &self.sqrt * DVector::from_iterator(n, row.iter().map(|&v| v as f64));
            row.iter_mut().zip(y.iter()).for_each(|(o, &v)| *o = v as f32);
        }
    }

    /// `W = S^-1 W_S`, `b = S^-1 b_S`.
    fn unwhiten(&self, map: LinearMap) -> Result<LinearMap> {
        let w = DMatrix::from_row_slice(map.d_out, map.d_in, &map.w).map(|v| v as f64);
        let w = &self.inv_sqrt * w;
        let b = &self.inv_sqrt * DVector::from_iterator(map.d_out, map.b.iter().map(|&v| v as f64));
        let mut flat = Vec::with_capacity(map.d_out * map.d_in);
        for r in 0..map.d_out {
            flat.extend((0..map.d_in).map(|c| w[(r, c)] as f32));
        }
        LinearMap::new(map.d_in, map.d_out, flat, b.iter().map(|&v| v as f32).collect())
    }
}

impl ScdmTrainer {
    pub fn new(spec: ScdmSpec) -> Self {
        ScdmTrainer { spec }
    }

    /// Trains on cropped faces and their target parameters (one per face, in the crop frame of
    /// `geometry`).
    pub fn fit(
        &self,
        faces: &[CropFace],
        targets: &[FaceParams],
        geometry: ScdmGeometry,
        scheme: &LandmarkScheme,
        hog_params: &HogParams,
        crop: FaceCrop,
    ) -> Result<(ScdmModel, ScdmReport)> {
        let t0 = Instant::now();
        if !hog_params.stage_scales.is_empty() {
            return Err(Error::invalid(
                "features.stage_scales",
                format!("{:?}", hog_params.stage_scales),
                "SCDM samples every stage at the same scales; leave the key out",
            ));
        }
        let p = &self.spec.params;
        if faces.len() != targets.len() || faces.len() < 4 {
            return Err(Error::numerical(
                "SCDM training",
                format!(
                    "needs at least 4 faces with one target each, got {} faces / {} targets",
                    faces.len(),
                    targets.len()
                ),
            ));
        }
        let g = &geometry;
        let mean = FaceParams::mean(targets)?;
        let mean_positions = g.positions(&g.person(&mean.identity), &mean.expression);
        let mean_shape = g.shape(&mean, &mean_positions);
        let hog = StageFeatures::shared(ShapeIndexedHog::new(hog_params.check()?, &mean_shape)?);
        let d = hog.dim();
        // Φ̄*: the mean feature at the annotations, which `s(P*)` reproduces.
        let features = HogFeatures { hog: &hog, faces };
        let truths: Vec<(usize, &Shape)> = faces.iter().enumerate().map(|(i, f)| (i, &f.truth)).collect();
        let phi_star = mean_feature(&features, &truths)?;
        let shared_phi_star = phi_star[0].clone();
        let norms: Vec<f64> = faces
            .iter()
            .map(|f| normalising_distance(scheme, &f.truth))
            .collect();

        // Samples: every face times its initial parameter sets.
        let owner: Vec<usize> = (0..faces.len())
            .flat_map(|i| std::iter::repeat_n(i, p.perturbations))
            .collect();
        let params: Vec<FaceParams> = owner
            .par_iter()
            .enumerate()
            .map(|(k, &i)| perturbed_start(&mean, &faces[i], k % p.perturbations, i, p))
            .collect();
        let positions: Vec<Vec<[f32; 3]>> = vec![mean_positions.clone(); params.len()];
        let metrics: Vec<Option<VisibleMetric>> = Block::ALL
            .iter()
            .map(|&b| {
                (p.landmark_metric && matches!(b, Block::Expression | Block::Identity))
                    .then(|| VisibleMetric::at(g, &mean, b))
                    .transpose()
            })
            .collect::<Result<_>>()?;
        let mut variant = CoordinateSteps {
            trainer: self,
            g,
            faces,
            targets,
            norms,
            owner,
            params,
            positions,
            metrics,
            domain: vec![],
            domain_sizes: vec![],
            stages: vec![],
            steps: vec![],
        };
        let initial_nme = variant.nme();
        if p.verbose {
            eprintln!(
                "SCDM: {} faces x {} starts, {} HOG dims, initial NME {:.2} %",
                faces.len(),
                p.perturbations,
                d,
                100.0 * initial_nme
            );
        }
        train_stages(&mut variant, &features, &phi_star, p.stages)?;
        let CoordinateSteps { stages, steps, .. } = variant;
        let report = ScdmReport {
            initial_nme,
            steps,
            seconds: t0.elapsed().as_secs_f64(),
        };
        let model = ScdmModel {
            scheme: scheme.clone(),
            hog: hog_params.clone(),
            crop,
            geometry,
            mean,
            phi_star: shared_phi_star,
            stages,
            info: serde_json::to_value(&report).unwrap_or_default(),
        };
        Ok((model, report))
    }

    /// One block's ridge map over the samples `chosen`; the penalty is chosen on held-out images
    /// when `auto`.
    fn ridge(&self, data: Regression<'_>, owner: &[usize], chosen: &[usize]) -> Result<(LinearMap, f64)> {
        let p = &self.spec.params;
        let held_out = HeldOut {
            fraction: p.holdout_fraction,
            seed: p.seed,
            salt: 0x5CD,
        };
        let trainers = ridge_blocks(&self.spec.ridge, data, owner, chosen, 1, |_| 0, held_out);
        let fit = trainers[0].fit()?;
        Ok((fit.map, fit.lambda))
    }
}

/// The SCDM variant of the stage loop: every sample is a parameter set `P`, each stage takes
/// four coordinate steps (Eq. 3.23) whose targets are the block's residual `P* - P` in the
/// mean-shape frame (Eq. 3.24), and the descent domains are the signs of the yaw `P` carries
/// into the stage.
struct CoordinateSteps<'a> {
    trainer: &'a ScdmTrainer,
    g: &'a ScdmGeometry,
    faces: &'a [CropFace],
    targets: &'a [FaceParams],
    norms: Vec<f64>,
    /// The face of every sample.
    owner: Vec<usize>,
    params: Vec<FaceParams>,
    /// The landmark-vertex positions of every sample's identity and expression.
    positions: Vec<Vec<[f32; 3]>>,
    /// The landmark metric each block's targets are whitened by, if any.
    metrics: Vec<Option<VisibleMetric>>,
    /// The current stage's domain of every sample, and the domain sizes.
    domain: Vec<usize>,
    domain_sizes: Vec<usize>,
    stages: Vec<ScdmStage>,
    steps: Vec<StepReport>,
}

impl CoordinateSteps<'_> {
    fn nme(&self) -> f64 {
        let (g, faces) = (self.g, self.faces);
        let errs: Vec<f64> = self
            .params
            .par_iter()
            .zip(self.positions.par_iter())
            .zip(self.owner.par_iter())
            .map(|((q, pos), &i)| normalised_error(&g.shape(q, pos), &faces[i].truth, self.norms[i]))
            .collect();
        ErrorStats::of(&errs).mean
    }
}

/// One SCDM coordinate step: its map and penalty per domain, and its report.
struct CoordinateStep {
    fits: Vec<(LinearMap, f64)>,
    report: Option<StepReport>,
}

impl DescentVariant for CoordinateSteps<'_> {
    type Step = CoordinateStep;

    fn steps(&self) -> usize {
        Block::ALL.len()
    }

    fn images(&self) -> &[usize] {
        &self.owner
    }

    fn shapes(&self) -> Vec<Shape> {
        self.params
            .par_iter()
            .zip(self.positions.par_iter())
            .map(|(q, pos)| self.g.shape(q, pos))
            .collect()
    }

    fn basis_plan(&self, stage: usize) -> Option<(BasisSubset, usize)> {
        let p = &self.trainer.spec.params;
        Some((
            BasisSubset {
                samples: p.pca_samples,
                seed: p.seed,
                salt: 0xBA515 + stage as u64,
            },
            p.feature_components,
        ))
    }

    fn label(&self, stage: usize, step: usize) -> String {
        format!("stage {} {} features", stage + 1, Block::ALL[step].name())
    }

    fn targets(&self, step: usize, _shapes: &[Shape], frames: &[Similarity2]) -> (Vec<f32>, usize) {
        let b = Block::ALL[step];
        let n = self.params[0].block_len(b);
        let mut y = vec![0.0f32; self.params.len() * n];
        y.par_chunks_mut(n)
            .zip(self.params.par_iter())
            .zip(self.owner.par_iter().zip(frames.par_iter()))
            .for_each(|((row, q), (&i, t))| {
                let mut delta = q.difference(&self.targets[i], b);
                b.to_canonical(&mut delta, t);
                row.copy_from_slice(&delta);
            });
        if let Some(metric) = &self.metrics[step] {
            metric.whiten(&mut y, n);
        }
        (y, n)
    }

    fn fit_step(&mut self, stage: usize, step: usize, data: &StepData) -> Result<CoordinateStep> {
        let p = &self.trainer.spec.params;
        if step == 0 {
            // Descent domains from the yaw the parameters entering the stage carry; the first
            // stage starts everyone at the mean, so it has one.
            let n_dom = if p.yaw_domains && stage > 0 { 2 } else { 1 };
            self.domain = self.params.par_iter().map(|q| yaw_domain(n_dom, q)).collect();
            self.domain_sizes = vec![0usize; n_dom];
            self.domain.iter().for_each(|&d| self.domain_sizes[d] += 1);
        }
        let mut fits = vec![];
        for (d, &size) in self.domain_sizes.iter().enumerate() {
            // A domain too small for its own map shares the stage's global one.
            let rows: Vec<usize> = if size >= p.min_domain_samples {
                (0..self.params.len()).filter(|&r| self.domain[r] == d).collect()
            } else {
                (0..self.params.len()).collect()
            };
            let (map, lambda) = self.trainer.ridge(data.regression(), &self.owner, &rows)?;
            let map = match &self.metrics[step] {
                Some(metric) => metric.unwhiten(map)?,
                None => map,
            };
            fits.push((map, lambda));
        }
        Ok(CoordinateStep { fits, report: None })
    }

    /// Moves every sample with the learned map, exactly as at detection time.
    fn update(&mut self, step: usize, data: &StepData, fit: &CoordinateStep) {
        let b = Block::ALL[step];
        let (g, m) = (self.g, data.features);
        let n = self.params[0].block_len(b);
        let domain = &self.domain;
        self.params
            .par_iter_mut()
            .zip(self.positions.par_iter_mut())
            .enumerate()
            .for_each(|(r, (q, pos))| {
                let mut delta = vec![0.0f32; n];
                fit.fits[domain[r]]
                    .0
                    .apply(&data.z[r * m..(r + 1) * m], &mut delta);
                b.from_canonical(&mut delta, &data.to_canonical[r]);
                q.apply(b, &delta);
                if matches!(b, Block::Expression | Block::Identity) {
                    *pos = g.positions(&g.person(&q.identity), &q.expression);
                }
            });
    }

    fn report(&mut self, stage: usize, step: usize, fit: &mut CoordinateStep, seconds: f64) {
        let b = Block::ALL[step];
        let n = self.params[0].block_len(b);
        let residual_rms = {
            // Per sample in parallel, summed in order: independent of the thread count.
            let per_sample: Vec<f64> = self
                .params
                .par_iter()
                .zip(self.owner.par_iter())
                .map(|(q, &i)| {
                    q.difference(&self.targets[i], b)
                        .iter()
                        .map(|v| (*v as f64).powi(2))
                        .sum::<f64>()
                })
                .collect();
            let sse: f64 = per_sample.iter().sum();
            (sse / (self.params.len() * n) as f64).sqrt()
        };
        let report = StepReport {
            stage: stage + 1,
            block: b.name(),
            nme: self.nme(),
            residual_rms,
            lambda: fit.fits[0].1,
            domain_sizes: self.domain_sizes.clone(),
            seconds,
        };
        if self.trainer.spec.params.verbose {
            eprintln!(
                "stage {} {:>12}: NME {:.2} %; residual RMS {:.4}; lambda {:.3e}; domains {:?}; {:.1} s",
                report.stage,
                report.block,
                100.0 * report.nme,
                report.residual_rms,
                report.lambda,
                report.domain_sizes,
                report.seconds
            );
        }
        fit.report = Some(report);
    }

    fn finish_stage(&mut self, projection: Option<Projection>, steps: Vec<CoordinateStep>) -> Result<()> {
        let mut maps: Vec<Vec<LinearMap>> = vec![vec![]; self.domain_sizes.len()];
        for step in steps {
            self.steps.extend(step.report);
            for (d, (map, _)) in step.fits.into_iter().enumerate() {
                maps[d].push(map);
            }
        }
        self.stages.push(ScdmStage {
            projection: projection
                .ok_or_else(|| Error::numerical("SCDM training", "every stage fits a feature basis"))?,
            domains: maps,
        });
        Ok(())
    }
}

/// Initial parameters number `k` of face `image`: the mean, shifted, scaled and rolled about
/// the optical axis (the first start of each face is the mean itself, as at detection time).
fn perturbed_start(mean: &FaceParams, face: &CropFace, k: usize, image: usize, p: &ScdmParams) -> FaceParams {
    let mut q = mean.clone();
    if k == 0 {
        return q;
    }
    let mut rng = ChaCha8Rng::seed_from_u64(
        p.seed
            ^ (image as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15)
            ^ (k as u64).wrapping_mul(0xD1B5_4A32_D192_ED03),
    );
    let t = p.truncate;
    let mut draw = || -> f64 {
        let v: f64 = rng.sample(StandardNormal);
        v.clamp(-t, t)
    };
    let size = (face.bbox.width * face.bbox.height).sqrt() as f64;
    let roll = (p.roll_std_deg * draw()).to_radians() as f32;
    let scale = (1.0 + p.scale_std * draw()).max(0.5);
    let (dx, dy) = (
        p.translation_std * size * draw(),
        p.translation_std * size * draw(),
    );
    let r = Rotation3::from_axis_angle(&Vector3::z_axis(), roll) * q.rotation_matrix();
    let v = rotation_vector(&r);
    q.rotation = [v.x, v.y, v.z];
    q.centre[0] += dx as f32;
    q.centre[1] += dy as f32;
    // A face `scale` times larger is that much closer.
    q.log_depth -= (scale as f32).ln();
    q
}

/// The nominal focal length in crop pixels: `focal_box` face-box sides when given, else the
/// median of the synthetic cameras (sidecar `params.camera.fx`) seen through the crop, else 3
/// box sides.
pub fn nominal_focal(focal_box: Option<f64>, crop: &FaceCrop, samples: &[&Sample]) -> f32 {
    if let Some(f) = focal_box {
        return (f * crop.face_size as f64) as f32;
    }
    let mut f: Vec<f32> = samples
        .iter()
        .filter_map(|s| {
            let fx = s
                .meta
                .as_ref()?
                .get("params")?
                .get("camera")?
                .get("fx")?
                .as_f64()? as f32;
            Some(fx * crop.image_to_crop(&s.bbox).scale())
        })
        .collect();
    if f.is_empty() {
        return 3.0 * crop.face_size;
    }
    f.sort_by(f32::total_cmp);
    f[f.len() / 2]
}

/// The 3D ground truth in a facesynth sidecar's `params`.
#[derive(Clone, Debug, PartialEq)]
pub struct SyntheticTruth {
    pub rotation: Rotation3<f32>,
    /// Camera-space translation.
    pub translation: [f32; 3],
    pub identity: Vec<f32>,
    pub expression: Vec<f32>,
    /// The rendering camera's focal length, pixels, when recorded.
    pub focal: Option<f32>,
}

impl SyntheticTruth {
    /// Reads `params.{rotation (3x3 rows), translation, identity, expression, camera.fx}`;
    /// an error names the missing or malformed key.
    pub fn from_meta(meta: &serde_json::Value) -> Result<SyntheticTruth> {
        let params = meta.get("params").ok_or_else(|| {
            Error::invalid(
                "sidecar",
                "no `params`",
                "3D ground truth needs synthetic parameters",
            )
        })?;
        let floats = |key: &'static str| -> Result<Vec<f32>> {
            serde_json::from_value::<Vec<f32>>(params.get(key).cloned().unwrap_or_default())
                .map_err(|e| Error::invalid("sidecar params", key, format!("expected numbers: {e}")))
        };
        let rows: Vec<Vec<f32>> = serde_json::from_value(params.get("rotation").cloned().unwrap_or_default())
            .map_err(|e| {
                Error::invalid(
                    "sidecar params",
                    "rotation",
                    format!("expected a 3x3 matrix: {e}"),
                )
            })?;
        if rows.len() != 3 || rows.iter().any(|r| r.len() != 3) {
            return Err(Error::invalid(
                "sidecar params",
                "rotation",
                "expected a 3x3 matrix",
            ));
        }
        let t = floats("translation")?;
        let translation: [f32; 3] = t
            .as_slice()
            .try_into()
            .map_err(|_| Error::invalid("sidecar params", "translation", "expected 3 numbers"))?;
        Ok(SyntheticTruth {
            rotation: Rotation3::from_matrix(&Matrix3::from_fn(|i, j| rows[i][j])),
            translation,
            identity: floats("identity")?,
            expression: floats("expression")?,
            focal: params
                .get("camera")
                .and_then(|c| c.get("fx"))
                .and_then(|v| v.as_f64())
                .map(|v| v as f32),
        })
    }
}

/// `P*` from a synthetic face's ground truth (the sidecar's `params`: rotation, translation,
/// camera, identity, expression): `R*`, `u*`, `e*` are taken as they are; the translation is
/// re-solved under the nominal crop camera (the true focal length is unknown at detection time)
/// by Gauss-Newton on the landmark reprojection, and `D*` is what remains (Eq. 3.19).
pub fn targets_from_truth(
    g: &ScdmGeometry,
    meta: &serde_json::Value,
    to_crop: &Similarity2,
    truth: &Shape,
) -> Result<FaceParams> {
    let SyntheticTruth {
        rotation,
        translation: t_true,
        identity,
        expression,
        focal: fx_true,
    } = SyntheticTruth::from_meta(meta)?;
    if identity.len() != g.n_id() || expression.len() != g.n_exp() {
        return Err(Error::Dimension {
            context: "sidecar identity / expression vs the face model".into(),
            expected: g.n_id() + g.n_exp(),
            got: identity.len() + expression.len(),
        });
    }
    let positions = g.positions(&g.person(&identity), &expression);
    // Start from the true translation rescaled to the nominal focal (same projected size).
    let fx_true = fx_true.unwrap_or(g.focal / to_crop.scale());
    let depth = t_true[2] * g.focal / (fx_true * to_crop.scale());
    let mut t = Vector3::new(
        t_true[0] * depth / t_true[2],
        t_true[1] * depth / t_true[2],
        depth,
    );
    let cam = g.camera();
    for _ in 0..15 {
        let pose = Pose::new(rotation, t);
        let subset = g.landmarks.landmark_indices(&positions, &pose, &cam);
        // Gauss-Newton on the 3 translation parameters.
        let (mut jtj, mut jtr) = (Matrix3::<f64>::zeros(), Vector3::<f64>::zeros());
        for (l, &k) in subset.iter().enumerate() {
            let q = pose.apply(positions[k]);
            let (pix, jac) = cam.project_with_jacobian(q);
            let target = truth.point(l);
            let res = [target[0] - pix[0], target[1] - pix[1]];
            for a in 0..2 {
                let row = Vector3::new(jac[a][0] as f64, jac[a][1] as f64, jac[a][2] as f64);
                jtj += row * row.transpose();
                jtr += row * res[a] as f64;
            }
        }
        let Some(step) = (jtj + Matrix3::identity() * 1e-9)
            .cholesky()
            .map(|c| c.solve(&jtr))
        else {
            break;
        };
        t += step.map(|v| v as f32);
        if t.z <= 1e-3 {
            return Err(Error::numerical(
                "SCDM ground-truth targets",
                "the face fell behind the camera",
            ));
        }
        if step.norm() < 1e-4 {
            break;
        }
    }
    let (rot, centre, log_depth) = g.pose_params(&rotation, &t);
    let q = FaceParams {
        rotation: rot,
        centre,
        log_depth,
        displacement: vec![0.0; 2 * g.n_landmarks()],
        expression,
        identity,
    };
    Ok(with_residual_displacement(g, q, &positions, truth))
}

/// `P*` for a face annotated in 2D only (Eq. 3.18-3.19): pose and expression fitted with the
/// mean identity, the identity solved on this one face, then pose and expression refitted with
/// it, all under the nominal crop camera; `D*` is the remaining reprojection residual.
pub fn targets_by_fitting(g: &ScdmGeometry, fitter: &LandmarkFitter, truth: &Shape) -> Result<FaceParams> {
    let fit = fit_single_image(fitter, truth, &PinholeCamera::from(&g.camera()))?;
    let r = fit.face3d_pose();
    let (rot, centre, log_depth) = g.pose_params(&r.rotation, &r.translation);
    let q = FaceParams {
        rotation: rot,
        centre,
        log_depth,
        displacement: vec![0.0; 2 * g.n_landmarks()],
        expression: fit.expression.iter().map(|&v| v as f32).collect(),
        identity: fit.identity.iter().map(|&v| v as f32).collect(),
    };
    let positions = g.positions(&g.person(&q.identity), &q.expression);
    Ok(with_residual_displacement(g, q, &positions, truth))
}

/// `D* = s - Π(...)`: what the projection of `q` leaves of the annotation, so `s(P*) = s`.
fn with_residual_displacement(
    g: &ScdmGeometry,
    mut q: FaceParams,
    positions: &[[f32; 3]],
    truth: &Shape,
) -> FaceParams {
    let (projected, _) = g.projected(&q, positions);
    q.displacement = truth
        .as_flat()
        .iter()
        .zip(projected.as_flat())
        .map(|(a, b)| a - b)
        .collect();
    q
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::train::ridge::Lambda;

    /// Ridge regression commutes with a linear change of the targets, so fitting `S y` and
    /// mapping back by `S^-1` is the coefficient-space ridge at the same penalty.
    #[test]
    fn whitened_ridge_maps_back_to_the_plain_ridge() {
        let (rows, m, n) = (60, 5, 3);
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let z: Vec<f32> = (0..rows * m)
            .map(|_| rng.sample::<f64, _>(StandardNormal) as f32)
            .collect();
        let y: Vec<f32> = (0..rows * n)
            .map(|_| rng.sample::<f64, _>(StandardNormal) as f32)
            .collect();
        let a = DMatrix::from_fn(n, n, |i, j| if i == j { 2.0 + i as f64 } else { 0.3 });
        let spd = &a * a.transpose();
        let eig = SymmetricEigen::new(spd);
        let root = eig.eigenvalues.map(f64::sqrt);
        let v = &eig.eigenvectors;
        let metric = VisibleMetric {
            sqrt: v * DMatrix::from_diagonal(&root) * v.transpose(),
            inv_sqrt: v * DMatrix::from_diagonal(&root.map(|r| 1.0 / r)) * v.transpose(),
        };
        let spec = ScdmParams {
            ridge: RidgeParams {
                lambda: Lambda::Fixed(0.1),
                ..RidgeParams::default()
            },
            ..ScdmParams::default()
        }
        .check()
        .unwrap();
        let trainer = ScdmTrainer::new(spec);
        let owner: Vec<usize> = (0..rows).collect();
        let (plain, _) = trainer
            .ridge(
                Regression {
                    z: &z,
                    z_dim: m,
                    y: &y,
                    y_dim: n,
                },
                &owner,
                &owner,
            )
            .unwrap();
        let mut yw = y.clone();
        metric.whiten(&mut yw, n);
        let (white, _) = trainer
            .ridge(
                Regression {
                    z: &z,
                    z_dim: m,
                    y: &yw,
                    y_dim: n,
                },
                &owner,
                &owner,
            )
            .unwrap();
        let back = metric.unwhiten(white).unwrap();
        for (p, q) in plain.w.iter().chain(&plain.b).zip(back.w.iter().chain(&back.b)) {
            assert!((p - q).abs() < 1e-4, "{p} vs {q}");
        }
    }
}
