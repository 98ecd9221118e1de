//! Dataset input and file output: `.pts` landmark files, images, dataset folders and manifests,
//! and the atomic writer every output file in facecap goes through.

pub mod atomic;
pub mod bbox_rule;
pub mod csv_text;
pub mod dataset;
mod decimal;
pub mod image;
pub mod manifest;
pub mod pts;

pub use atomic::{create_dir_all, write_atomic, write_atomic_bytes};
pub use bbox_rule::DerivedBoxRule;
pub use csv_text::{csv_text, write_csv};
pub use dataset::{BBoxSource, Dataset, DatasetOptions, Sample, Skipped, SplitFilter, SYNTH_IN_PROGRESS};
pub use image::{image_dimensions, load_gray, load_rgb};
pub use pts::{format_pts, parse_pts, read_pts, write_pts};
