//! Training faces in the model's normalised crop, and the HOG feature function over them.

use crate::features::{transform_box, FaceCrop};
use crate::features::{PreparedImage, StageFeatures};
use crate::io::Sample;
use crate::scheme::LandmarkScheme;
use crate::shape::{BBox, Shape, Similarity2};
use crate::train::cascade::ShapeFeatures;
use crate::Result;
use rayon::prelude::*;
use std::sync::Arc;

/// A training crop kept in 16 bits over its own value range and expanded to f32 for each
/// extraction: the crops were the training's largest allocation (a 144 px f32 crop is 83 KB, so
/// a 300W-LP-sized set with mirrors would need 10 GB), and the quantisation step (range / 65535,
/// 1.5e-5 for 8-bit photos) is far below the 1/255 of the photos themselves. A mirrored face
/// shares its source's values and reads its rows reversed ([`CropImage::mirror`]): half the
/// crops' memory when training with mirrors, and the same values a stored flip would hold (the
/// flip changes neither the range nor any value's rounding).
#[derive(Clone, Debug, PartialEq)]
pub struct CropImage {
    width: usize,
    height: usize,
    lo: f32,
    step: f32,
    data: Arc<[u16]>,
    mirrored: bool,
}

impl CropImage {
    /// From row-major grayscale values; the checks (size, finite values) are `PreparedImage`'s.
    pub fn from_gray(width: usize, height: usize, data: Vec<f32>) -> Result<Self> {
        // Validate once, here, so `prepared` cannot fail on what was stored.
        PreparedImage::check_gray(width, height, &data)?;
        let lo = data.iter().copied().fold(f32::INFINITY, f32::min);
        let hi = data.iter().copied().fold(f32::NEG_INFINITY, f32::max);
        let step = if hi > lo { (hi - lo) / u16::MAX as f32 } else { 1.0 };
        let data = data.iter().map(|&v| ((v - lo) / step).round() as u16).collect();
        Ok(CropImage {
            width,
            height,
            lo,
            step,
            data,
            mirrored: false,
        })
    }

    /// The horizontal flip ([`crate::features::crop::flip_rows`]), sharing these values.
    pub fn mirror(&self) -> CropImage {
        CropImage {
            data: Arc::clone(&self.data),
            mirrored: !self.mirrored,
            ..*self
        }
    }

    pub fn width(&self) -> usize {
        self.width
    }

    pub fn height(&self) -> usize {
        self.height
    }

    /// The stored values, row-major.
    pub fn to_gray(&self) -> Vec<f32> {
        let value = |&q: &u16| self.lo + q as f32 * self.step;
        if !self.mirrored {
            return self.data.iter().map(value).collect();
        }
        let mut out = Vec::with_capacity(self.data.len());
        for row in self.data.chunks_exact(self.width) {
            out.extend(row.iter().rev().map(value));
        }
        out
    }

    /// The image the features are extracted from (checked when stored, not again here: this
    /// runs for every extraction).
    pub fn prepared(&self) -> Result<PreparedImage> {
        Ok(PreparedImage::from_checked_gray(
            self.width,
            self.height,
            self.to_gray(),
            usize::MAX,
        ))
    }
}

/// One face resampled into the crop: image, ground truth and box in crop pixels.
#[derive(Clone, Debug)]
pub struct CropFace {
    pub image: CropImage,
    pub truth: Shape,
    pub bbox: BBox,
    /// Whether this face is a horizontal mirror of its source.
    pub mirrored: bool,
    /// Index of the source sample.
    pub source: usize,
}

/// How training faces are mirrored: the scheme renumbers the points, `annotation_dx` is how far
/// right of the pixel centre they mark the dataset's annotations sit (image pixels), which a flip
/// must keep (see [`flip`]).
#[derive(Clone, Copy, Debug)]
pub struct Mirroring<'a> {
    pub scheme: &'a LandmarkScheme,
    pub annotation_dx: f32,
}

/// Crops (and, with `mirror`, also horizontally flips) the given samples, in parallel.
pub fn crop_faces(samples: &[&Sample], crop: &FaceCrop, mirror: Option<Mirroring>) -> Result<Vec<CropFace>> {
    let side = crop.side();
    let faces: Vec<Vec<CropFace>> = samples
        .par_iter()
        .enumerate()
        .map(|(i, s)| -> Result<Vec<CropFace>> {
            let img = crate::io::load_gray(&s.image_path)?;
            let (data, t) = crop.sample(&img, &s.bbox);
            let truth = s.shape.transformed(&t);
            let bbox = transform_box(&s.bbox, &t);
            let image = CropImage::from_gray(side, side, data)?;
            let mirrored = mirror.map(|m| {
                let (truth, bbox) = flip_labels(side, &truth, &bbox, m.scheme, m.annotation_dx * t.scale());
                CropFace {
                    image: image.mirror(),
                    truth,
                    bbox,
                    mirrored: true,
                    source: i,
                }
            });
            let face = CropFace {
                image,
                truth,
                bbox,
                mirrored: false,
                source: i,
            };
            Ok(std::iter::once(face).chain(mirrored).collect())
        })
        .collect::<Result<_>>()?;
    Ok(faces.into_iter().flatten().collect())
}

/// A horizontal flip of a square crop, its landmarks (renumbered by `scheme.mirror`) and box.
///
/// Pixel `i` goes to `side - 1 - i` (centres at integers), so content at `x` goes to
/// `side - 1 - x`. Annotations that sit `annotation_dx` crop pixels right of the content they
/// mark keep that offset: a label `x = c + d` becomes `side - 1 - c + d = side - 1 - x + 2 d`.
/// The box, derived from the labels, is flipped about the same axis.
pub fn flip(
    data: &[f32],
    side: usize,
    truth: &Shape,
    bbox: &BBox,
    scheme: &LandmarkScheme,
    annotation_dx: f32,
) -> (Vec<f32>, Shape, BBox) {
    let (truth, bbox) = flip_labels(side, truth, bbox, scheme, annotation_dx);
    (crate::features::crop::flip_rows(data, side), truth, bbox)
}

/// The landmarks and box of [`flip`], for a crop whose pixels are flipped elsewhere.
pub fn flip_labels(
    side: usize,
    truth: &Shape,
    bbox: &BBox,
    scheme: &LandmarkScheme,
    annotation_dx: f32,
) -> (Shape, BBox) {
    let w = side as f32 - 1.0 + 2.0 * annotation_dx;
    (truth.mirrored(w, &scheme.mirror), bbox.mirrored(w))
}

/// The shape-indexed HOG of each stage over a set of cropped faces.
pub struct HogFeatures<'a> {
    pub hog: &'a StageFeatures,
    pub faces: &'a [CropFace],
}

impl ShapeFeatures for HogFeatures<'_> {
    fn dim(&self) -> usize {
        self.hog.dim()
    }

    fn stage_sets(&self) -> usize {
        self.hog.count()
    }

    fn extract(&self, stage: usize, image: usize, shape: &Shape, out: &mut [f32]) -> Result<Similarity2> {
        self.hog
            .stage(stage)
            .extract(&self.faces[image].image.prepared()?, shape, out)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn crop_images_keep_their_values_to_half_a_step() {
        let data: Vec<f32> = (0..48).map(|v| 0.2 + (v as f32 * 0.37).sin() * 0.3).collect();
        let img = CropImage::from_gray(8, 6, data.clone()).unwrap();
        let (lo, hi) = (-0.1f32, 0.5f32);
        let half_step = (hi - lo) / 65535.0 * 0.5 + 1e-7;
        for (a, b) in img.to_gray().iter().zip(&data) {
            assert!((a - b).abs() <= half_step, "{a} vs {b}");
        }
        assert_eq!(img.prepared().unwrap().level(0).data().len(), 48);
        // A flat crop has no range to spread over: it comes back exactly.
        assert_eq!(
            CropImage::from_gray(2, 2, vec![0.25; 4]).unwrap().to_gray(),
            vec![0.25; 4]
        );
        let mut bad = data;
        bad[5] = f32::NAN;
        assert!(CropImage::from_gray(8, 6, bad).is_err());
        assert!(CropImage::from_gray(8, 5, vec![0.0; 48]).is_err());
    }

    #[test]
    fn a_mirrored_crop_holds_the_values_of_a_stored_flip() {
        let data: Vec<f32> = (0..35).map(|v| 0.1 + (v as f32 * 0.61).cos() * 0.4).collect();
        let img = CropImage::from_gray(7, 5, data.clone()).unwrap();
        let stored = CropImage::from_gray(7, 5, crate::features::crop::flip_rows(&data, 7)).unwrap();
        assert_eq!(img.mirror().to_gray(), stored.to_gray());
        assert_eq!(img.mirror().mirror(), img);
        let (a, b) = (img.mirror().prepared().unwrap(), stored.prepared().unwrap());
        assert_eq!(a.level(0).data(), b.level(0).data());
    }

    #[test]
    fn flipping_twice_is_the_identity() {
        let scheme = LandmarkScheme::five_point();
        let data: Vec<f32> = (0..16).map(|v| v as f32).collect();
        let s = Shape::from_points(&[[0.5, 1.0], [2.5, 1.0], [1.5, 2.0], [1.0, 3.0], [2.0, 3.0]]);
        let b = BBox::new(0.5, 1.0, 2.0, 2.0);
        let (d1, s1, b1) = flip(&data, 4, &s, &b, &scheme, 0.0);
        assert_eq!(d1[0], 3.0);
        // The image-left eye of the flip is the mirrored image-right eye.
        assert_eq!(s1.point(0), [3.0 - 2.5, 1.0]);
        let (d2, s2, b2) = flip(&d1, 4, &s1, &b1, &scheme, 0.0);
        assert_eq!(d2, data);
        assert_eq!(s2, s);
        assert_eq!(b2, b);
    }
}
