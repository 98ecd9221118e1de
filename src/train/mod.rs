//! Trainers of the landmark cascades: ridge regression, PCA, CCA, descent domain partition,
//! initial-shape perturbation and the (G)SDM cascade loop.
//!
//! * [`ridge`]: streamed normal equations (f64), Cholesky solve, penalty relative to the mean
//!   feature variance, chosen on held-out images when `auto`.
//! * [`descent`]: the stage loop written once (basis -> features -> targets and domains ->
//!   per-domain ridge -> update) and the one ridge-block accumulation; [`cascade`] (SDM,
//!   GSDM-PCA, GSDM-SC, which differ only in the [`partition::PartitionKind`]) and [`scdm`] are
//!   its variants.
//! * [`partition`]: the descent domain rules. GSDM-SC partitions by the sign of the *first*
//!   canonical component of the standardised feature residual (thesis Sec. 3.1.2: two domains
//!   suffice), after the similarity part of `dx` is projected out, so the top pair follows the
//!   non-rigid pose change rather than the perturbation's translation / scale. GSDM-PCA uses
//!   Xiong's 2^(2+1) signs, with the stage's global SDM estimate standing in for the unknown `dx`
//!   at detection time.
//! * [`config`], [`data`], [`pipeline`]: TOML configs, face crops, and the whole training run.

pub mod bias;
pub mod cascade;
pub mod cca;
pub mod config;
pub mod data;
pub mod descent;
pub mod partition;
pub mod pca;
pub mod perturb;
pub mod pipeline;
pub mod ridge;
pub mod scdm;
