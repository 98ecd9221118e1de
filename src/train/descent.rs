//! The cascade's stage loop, written once for every trained detector (menpofit's SDM shape):
//! per stage a PCA basis of the feature residual `Φ̄* - Φ`; then, per coordinate step, features
//! at the current landmarks reduced by that basis, the variant's regression targets and descent
//! domains, one ridge map per domain, and every sample moved by its domain's map, exactly as at
//! detection time.
//!
//! What differs between the variants is the [`DescentVariant`] they implement:
//! * SDM, GSDM-PCA, GSDM-SC (`train::cascade`): one step per stage whose target is the shape
//!   increment in the mean-shape frame (Eq. 3.3); the domains come from the partition rule
//!   (none, PCA signs, CCA sign correlation) fitted on the step's features and targets.
//! * SCDM (`train::scdm`): four steps per stage, the coordinate blocks M, D, e, u (Eq. 3.23),
//!   whose targets are the block's parameter residual `P* - P` (Eq. 3.24); the domains come
//!   from the sign of the yaw the parameters carry into the stage.
//!
//! Memory: per step only the reduced residuals (`samples x features`), the targets
//! (`samples x targets`) and the normal equations (`features x features` per domain) are held;
//! raw features are recomputed each step and never stored for all samples.

use crate::model::linear::Projection;
use crate::shape::{Shape, Similarity2};
use crate::train::pca::Pca;
use crate::train::ridge::{RidgeSpec, RidgeTrainer};
use crate::Result;
use rayon::prelude::*;
use std::time::Instant;

/// The feature function a cascade is trained over: stage `stage`'s shape-indexed features of
/// training image `image` at `shape`, returning the similarity from the image to the
/// mean-shape frame.
pub trait ShapeFeatures: Sync {
    fn dim(&self) -> usize;
    /// Distinct feature functions: 1 when every stage extracts the same features, else one per
    /// stage (coarse-to-fine sampling).
    fn stage_sets(&self) -> usize {
        1
    }
    fn extract(&self, stage: usize, image: usize, shape: &Shape, out: &mut [f32]) -> Result<Similarity2>;
}

/// One coordinate step's training data: the reduced feature residuals `z` of every sample
/// (`rows x features`), its regression targets (`rows x targets`, in the mean-shape frame) and
/// the image -> mean-shape similarity of every sample.
pub struct StepData {
    pub z: Vec<f32>,
    pub features: usize,
    pub targets: Vec<f32>,
    pub target_dim: usize,
    pub to_canonical: Vec<Similarity2>,
}

impl StepData {
    /// Row `i` of `z`.
    pub fn z_row(&self, i: usize) -> &[f32] {
        &self.z[i * self.features..(i + 1) * self.features]
    }
}

/// What a cascade variant plugs into the stage loop: its samples, its regression targets, its
/// descent-domain rule with the maps fitted per domain, and how a fitted step moves a sample.
pub trait DescentVariant: Sync {
    /// One fitted coordinate step (its domain rule and maps, and what to report of it).
    type Step;

    /// Coordinate steps per stage.
    fn steps(&self) -> usize;

    /// The training image of every sample (several samples share an image).
    fn images(&self) -> &[usize];

    /// The landmarks every sample has now, where its features are extracted.
    fn shapes(&self) -> Vec<Shape>;

    /// The rows and size of the stage's feature basis; `None` keeps the raw features.
    fn basis_plan(&self, stage: usize) -> Option<(BasisSubset, usize)>;

    /// The progress-bar label of a step's feature extraction.
    fn label(&self, stage: usize, step: usize) -> String;

    /// The regression targets of every sample (row-major) and their dimension.
    fn targets(&self, step: usize, shapes: &[Shape], to_canonical: &[Similarity2]) -> (Vec<f32>, usize);

    /// Descent domains and one map per domain for the step.
    fn fit_step(&mut self, stage: usize, step: usize, data: &StepData) -> Result<Self::Step>;

    /// Moves every sample by its domain's map.
    fn update(&mut self, step: usize, data: &StepData, fit: &Self::Step);

    /// Logs the step once the samples moved; `seconds` is the step's time.
    fn report(&mut self, stage: usize, step: usize, fit: &mut Self::Step, seconds: f64);

    /// Keeps a finished stage: its feature basis and its steps, in order.
    fn finish_stage(&mut self, projection: Option<Projection>, steps: Vec<Self::Step>) -> Result<()>;
}

/// While one lives, faer's decompositions and products run on one thread: left to the global
/// `Par::rayon(0)` they split their sums by the thread count, and the PCA and CCA bases (hence
/// every prediction) would change with it. The loop around them stays parallel. Counted, so
/// trainings running side by side (tests) keep the setting until the last one ends.
struct SequentialFaer;

static SEQUENTIAL_FAER: std::sync::Mutex<(usize, Option<faer::Par>)> = std::sync::Mutex::new((0, None));

impl SequentialFaer {
    fn new() -> SequentialFaer {
        let mut g = SEQUENTIAL_FAER.lock().unwrap_or_else(|e| e.into_inner());
        if g.0 == 0 {
            g.1 = Some(faer::get_global_parallelism());
            faer::set_global_parallelism(faer::Par::Seq);
        }
        g.0 += 1;
        SequentialFaer
    }
}

impl Drop for SequentialFaer {
    fn drop(&mut self) {
        let mut g = SEQUENTIAL_FAER.lock().unwrap_or_else(|e| e.into_inner());
        g.0 -= 1;
        if g.0 == 0 {
            if let Some(prev) = g.1.take() {
                faer::set_global_parallelism(prev);
            }
        }
    }
}

/// Runs `stages` stages of `variant` over `features` (`phi_star` is `Φ̄*`, one per feature set
/// of [`ShapeFeatures::stage_sets`]).
pub fn train_stages<V: DescentVariant, F: ShapeFeatures>(
    variant: &mut V,
    features: &F,
    phi_star: &[Vec<f32>],
    stages: usize,
) -> Result<()> {
    let _sequential = SequentialFaer::new();
    for k in 0..stages {
        let phi_star = &phi_star[k.min(phi_star.len() - 1)];
        let mut projection: Option<Projection> = None;
        let mut fits = Vec::with_capacity(variant.steps());
        for s in 0..variant.steps() {
            let ts = Instant::now();
            let shapes = variant.shapes();
            let images = variant.images();
            if s == 0 {
                projection = match variant.basis_plan(k) {
                    Some((subset, components)) => Some(residual_basis(
                        images.len(),
                        subset,
                        components,
                        phi_star,
                        |i, row| features.extract(k, images[i], &shapes[i], row).map(|_| ()),
                    )?),
                    None => None,
                };
            }
            let (z, to_canonical) = reduced_features(
                features,
                k,
                images,
                &shapes,
                phi_star,
                projection.as_ref(),
                &variant.label(k, s),
            )?;
            let (targets, target_dim) = variant.targets(s, &shapes, &to_canonical);
            let data = StepData {
                z,
                features: projection.as_ref().map_or(features.dim(), |p| p.rows),
                targets,
                target_dim,
                to_canonical,
            };
            let mut fit = variant.fit_step(k, s, &data)?;
            variant.update(s, &data, &fit);
            variant.report(k, s, &mut fit, ts.elapsed().as_secs_f64());
            fits.push(fit);
        }
        variant.finish_stage(projection, fits)?;
    }
    Ok(())
}

/// `z = B (Φ̄* - Φ)` (or the raw residual without a basis) for every sample at `shapes`, and
/// the image -> mean-shape similarity of each.
fn reduced_features<F: ShapeFeatures>(
    features: &F,
    stage: usize,
    images: &[usize],
    shapes: &[Shape],
    phi_star: &[f32],
    projection: Option<&Projection>,
    label: &str,
) -> Result<(Vec<f32>, Vec<Similarity2>)> {
    let d = features.dim();
    let m = projection.map_or(d, |p| p.rows);
    let rows = images.len();
    let mut z = vec![0.0f32; rows * m];
    let mut to_canonical = vec![Similarity2::identity(); rows];
    let bar = crate::progress::bar(rows as u64, label);
    z.par_chunks_mut(m)
        .zip(to_canonical.par_iter_mut())
        .enumerate()
        .try_for_each_init(
            || vec![0.0f32; d],
            |buf, (i, (zr, t))| -> Result<()> {
                *t = features.extract(stage, images[i], &shapes[i], buf)?;
                buf.iter_mut().zip(phi_star).for_each(|(v, s)| *v = s - *v);
                match projection {
                    Some(p) => p.apply(buf, zr),
                    None => zr.copy_from_slice(buf),
                }
                bar.inc(1);
                Ok(())
            },
        )?;
    bar.finish_and_clear();
    Ok((z, to_canonical))
}

/// A deterministic pseudo-random value in [0, 1) per (image, seed, salt), so held-out images
/// and basis subsets do not depend on thread scheduling.
pub(crate) fn seeded_uniform(image: usize, seed: u64, salt: u64) -> f64 {
    let mut h = (image as u64).wrapping_add(seed.wrapping_mul(0x9E37_79B9_7F4A_7C15)) ^ salt;
    h ^= h >> 33;
    h = h.wrapping_mul(0xff51_afd7_ed55_8ccd);
    h ^= h >> 33;
    h = h.wrapping_mul(0xc4ce_b9fe_1a85_ec53);
    h ^= h >> 33;
    (h >> 11) as f64 / (1u64 << 53) as f64
}

/// Which rows fit a stage's feature basis: about `samples` of them, chosen by a seeded hash.
pub struct BasisSubset {
    pub samples: usize,
    pub seed: u64,
    pub salt: u64,
}

/// A stage's PCA basis of the feature residual `Φ̄* - Φ` with `components` rows, fitted on the
/// subset of the `n` training rows; `extract(i, row)` writes row `i`'s features.
pub(crate) fn residual_basis(
    n: usize,
    subset: BasisSubset,
    components: usize,
    phi_star: &[f32],
    extract: impl Fn(usize, &mut [f32]) -> Result<()> + Sync,
) -> Result<Projection> {
    let d = phi_star.len();
    let share = subset.samples as f64 / n as f64;
    let chosen: Vec<usize> = (0..n)
        .filter(|&i| share >= 1.0 || seeded_uniform(i, subset.seed, subset.salt) < share)
        .collect();
    let mut rows = vec![0.0f32; chosen.len() * d];
    rows.par_chunks_mut(d)
        .zip(chosen.par_iter())
        .try_for_each(|(row, &i)| -> Result<()> {
            extract(i, row)?;
            row.iter_mut().zip(phi_star).for_each(|(v, s)| *v = s - *v);
            Ok(())
        })?;
    let pca = Pca::fit(&rows, chosen.len(), d, components)?;
    Ok(Projection {
        d_in: d,
        rows: pca.k(),
        basis: pca.components.iter().map(|&v| v as f32).collect(),
    })
}

/// Rows per ridge accumulation block: one block per (domain, held-out) pair keeps the f64
/// products in big GEMMs.
const BLOCK: usize = 256;

/// How a ridge fit splits its images into fitted and held-out ones (for the `auto` penalty).
#[derive(Clone, Copy, Debug)]
pub struct HeldOut {
    pub fraction: f64,
    pub seed: u64,
    pub salt: u64,
}

impl HeldOut {
    pub fn contains(&self, image: usize) -> bool {
        seeded_uniform(image, self.seed, self.salt) < self.fraction
    }
}

/// A regression problem `y ~ W z + b` over row-major samples.
#[derive(Clone, Copy)]
pub struct Regression<'a> {
    /// `rows x z_dim` inputs.
    pub z: &'a [f32],
    pub z_dim: usize,
    /// `rows x y_dim` targets.
    pub y: &'a [f32],
    pub y_dim: usize,
}

impl StepData {
    pub fn regression(&self) -> Regression<'_> {
        Regression {
            z: &self.z,
            z_dim: self.features,
            y: &self.targets,
            y_dim: self.target_dim,
        }
    }
}

/// The ridge normal equations of `domains` maps of `data`, accumulated over `rows` (sample
/// indices) in blocks of [`BLOCK`] in parallel: sample `r` feeds map `domain(r)`, in its
/// held-out part when its image `images[r]` is held out.
pub fn ridge_blocks(
    spec: &RidgeSpec,
    data: Regression<'_>,
    images: &[usize],
    rows: &[usize],
    domains: usize,
    domain: impl Fn(usize) -> usize + Sync,
    held_out: HeldOut,
) -> Vec<RidgeTrainer> {
    let Regression {
        z,
        z_dim: m,
        y,
        y_dim: n,
    } = data;
    let empty = || -> Vec<RidgeTrainer> { (0..domains).map(|_| RidgeTrainer::new(spec, m, n)).collect() };
    let add_block = |acc: &mut [RidgeTrainer], b: usize| {
        let block = &rows[b * BLOCK..((b + 1) * BLOCK).min(rows.len())];
        for (dom, trainer) in acc.iter_mut().enumerate() {
            for held in [false, true] {
                let idx: Vec<usize> = block
                    .iter()
                    .copied()
                    .filter(|&r| domain(r) == dom && held_out.contains(images[r]) == held)
                    .collect();
                if idx.is_empty() {
                    continue;
                }
                let x: Vec<f32> = idx
                    .iter()
                    .flat_map(|&r| z[r * m..(r + 1) * m].iter().copied())
                    .collect();
                let t: Vec<f32> = idx
                    .iter()
                    .flat_map(|&r| y[r * n..(r + 1) * n].iter().copied())
                    .collect();
                trainer.add_rows(&x, &t, idx.len(), held);
            }
        }
    };
    // A binary tree of blocks fixed by the row count alone: f64 sums are not associative, so the
    // order of the merges must not depend on how many threads run or which one steals what.
    fn tree(
        lo: usize,
        hi: usize,
        empty: &(impl Fn() -> Vec<RidgeTrainer> + Sync),
        add_block: &(impl Fn(&mut [RidgeTrainer], usize) + Sync),
    ) -> Vec<RidgeTrainer> {
        if hi - lo <= 1 {
            let mut acc = empty();
            (lo..hi).for_each(|b| add_block(&mut acc, b));
            return acc;
        }
        let mid = lo + (hi - lo) / 2;
        let (mut a, b) = rayon::join(
            || tree(lo, mid, empty, add_block),
            || tree(mid, hi, empty, add_block),
        );
        for (x, y) in a.iter_mut().zip(&b) {
            x.merge(y);
        }
        a
    }
    tree(0, rows.len().div_ceil(BLOCK), &empty, &add_block)
}

/// `Φ̄*`: per feature set, the mean feature at `(image, shape)` pairs (the ground truths),
/// extracted in parallel and summed in f64 in the pairs' order, so the sum does not depend on
/// the thread count.
pub fn mean_feature<F: ShapeFeatures>(features: &F, at: &[(usize, &Shape)]) -> Result<Vec<Vec<f32>>> {
    (0..features.stage_sets())
        .map(|stage| mean_stage_feature(features, stage, at))
        .collect()
}

fn mean_stage_feature<F: ShapeFeatures>(
    features: &F,
    stage: usize,
    at: &[(usize, &Shape)],
) -> Result<Vec<f32>> {
    let d = features.dim();
    let mut sum = vec![0.0f64; d];
    let mut rows = vec![0.0f32; BLOCK.min(at.len()) * d];
    for chunk in at.chunks(BLOCK) {
        rows.par_chunks_mut(d)
            .zip(chunk.par_iter())
            .try_for_each(|(row, &(image, shape))| features.extract(stage, image, shape, row).map(|_| ()))?;
        for row in rows.chunks_exact(d).take(chunk.len()) {
            sum.iter_mut().zip(row).for_each(|(a, b)| *a += *b as f64);
        }
    }
    let k = at.len().max(1) as f64;
    Ok(sum.iter().map(|v| (v / k) as f32).collect())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn seeded_uniform_is_uniform_enough() {
        let share = (0..10_000).filter(|&i| seeded_uniform(i, 7, 1) < 0.2).count();
        assert!((1800..2200).contains(&share), "{share}");
    }
}
