//! Trainers of the landmark cascades: ridge regression, PCA, CCA, descent domain partition,
//! initial-shape perturbation and the (G)SDM cascade loop.

pub mod cascade;
pub mod cca;
pub mod config;
pub mod data;
pub mod partition;
pub mod pca;
pub mod perturb;
pub mod pipeline;
pub mod ridge;
