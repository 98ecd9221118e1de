//! Fitted models and their file format.

pub mod cascade;
