//! Subcommands of `facetrain`: `sdm` and `gsdm` train a cascade from a config, `predict` runs a
//! model over a dataset and writes `.pts` files.

pub mod predict;
pub mod train;
