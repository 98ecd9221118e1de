//! What the per-face benches share: the first faces of a dataset, decoded once.

use facecap::io::{Dataset, DatasetOptions, SplitFilter};
use facecap::BBox;
use image::GrayImage;

/// Up to `n` faces (image and box) of `dataset`'s `split`, from `$var` or `default`; a missing
/// dataset stops the bench with a message naming the variable.
pub fn faces(var: &str, default: &str, split: SplitFilter, n: usize) -> Vec<(GrayImage, BBox)> {
    let dataset = std::env::var(var).unwrap_or_else(|_| default.into());
    let ds = match Dataset::open(&dataset, &DatasetOptions::new().split(split)) {
        Ok(d) => d,
        Err(e) => panic!("benchmark dataset: {e} (set {var})"),
    };
    ds.samples
        .iter()
        .take(n)
        .filter_map(|s| {
            facecap::io::load_gray(&s.image_path)
                .ok()
                .map(|img| (img, s.bbox))
        })
        .collect()
}
