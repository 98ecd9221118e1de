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
pub mod video;

pub use atomic::{create_dir_all, write_atomic, write_atomic_bytes, AtomicFile};
pub use bbox_rule::DerivedBoxRule;
pub use csv_text::{csv_text, write_csv};
pub use dataset::{BBoxSource, Dataset, DatasetOptions, Sample, Skipped, SplitFilter, SYNTH_IN_PROGRESS};
pub use image::{image_dimensions, load_gray, load_rgb};
pub use pts::{format_pts, parse_pts, read_pts, write_pts};

/// The environment variable naming the folder that holds the public datasets (`lfpw/trainset`,
/// `300W/...`) for tests, benchmarks and scripts.
pub const DATA_ENV: &str = "FACECAP_DATA";

/// Where the public datasets are looked for: `$FACECAP_DATA`, else `../shared/data` beside this
/// checkout (the layout the configs' `../shared/data/...` paths assume), or two levels up for a
/// worktree under `wt/`.
pub fn data_dir() -> std::path::PathBuf {
    if let Some(d) = std::env::var_os(DATA_ENV).filter(|d| !d.is_empty()) {
        return d.into();
    }
    let repo = std::path::Path::new(env!("CARGO_MANIFEST_DIR"));
    let beside = repo.join("../shared/data");
    [beside.clone(), repo.join("../../shared/data")]
        .into_iter()
        .find(|d| d.is_dir())
        .unwrap_or(beside)
}
