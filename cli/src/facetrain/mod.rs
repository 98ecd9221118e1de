//! Subcommands of `facetrain`: `sdm` and `gsdm` train a cascade from a config, `scdm` trains the
//! supervised coordinate descent method; `predict` runs a model over a dataset and writes `.pts`
//! files.

pub mod predict;
pub mod scdm;
pub mod train;
