//! Per-frame quality: the blur measure of Sec. 4.2.2 and the tracking-failure score.

use crate::fit::FitResult;
use crate::{BBox, Shape};
use image::GrayImage;

/// Longest side the face region is resampled to before the Laplacian: the measure then costs
/// the same for a 1080p face as for a 360p one, and compares across face sizes.
const BLUR_SIDE: u32 = 96;

/// Standard deviation of the Laplacian over `region` (clipped to the image; the whole image
/// when `None`), after resampling the region to at most [`BLUR_SIDE`] pixels: low values mean
/// few edges, a blurry or featureless frame (Sec. 4.2.2).
pub fn laplacian_std(image: &GrayImage, region: Option<&BBox>) -> f64 {
    let (w, h) = image.dimensions();
    if w < 3 || h < 3 {
        return 0.0;
    }
    let (x0, y0, x1, y1) = match region {
        Some(b) if b.is_valid() => (
            b.x.floor().clamp(0.0, w as f32) as u32,
            b.y.floor().clamp(0.0, h as f32) as u32,
            (b.x + b.width).ceil().clamp(0.0, w as f32) as u32,
            (b.y + b.height).ceil().clamp(0.0, h as f32) as u32,
        ),
        _ => (0, 0, w, h),
    };
    if x1 < x0 + 3 || y1 < y0 + 3 {
        return 0.0;
    }
    let view = image::imageops::crop_imm(image, x0, y0, x1 - x0, y1 - y0).to_image();
    let long = view.width().max(view.height());
    let small = if long > BLUR_SIDE {
        let s = BLUR_SIDE as f32 / long as f32;
        let (sw, sh) = (
            ((view.width() as f32 * s).round() as u32).max(3),
            ((view.height() as f32 * s).round() as u32).max(3),
        );
        image::imageops::resize(&view, sw, sh, image::imageops::FilterType::Triangle)
    } else {
        view
    };
    let lap = imageproc::filter::laplacian_filter(&small);
    // the one-pixel border replicates edges: leave it out
    let (lw, lh) = lap.dimensions();
    let (mut n, mut sum, mut sum2) = (0.0f64, 0.0f64, 0.0f64);
    for y in 1..lh - 1 {
        for x in 1..lw - 1 {
            let v = lap.get_pixel(x, y)[0] as f64;
            n += 1.0;
            sum += v;
            sum2 += v * v;
        }
    }
    if n < 1.0 {
        return 0.0;
    }
    let mean = sum / n;
    (sum2 / n - mean * mean).max(0.0).sqrt()
}

/// Share of the landmarks inside a `width` x `height` frame.
pub fn inside_share(shape: &Shape, width: u32, height: u32) -> f64 {
    if shape.is_empty() {
        return 0.0;
    }
    let inside = shape
        .points()
        .filter(|p| p[0] >= 0.0 && p[1] >= 0.0 && p[0] <= (width - 1) as f32 && p[1] <= (height - 1) as f32)
        .count();
    inside as f64 / shape.len() as f64
}

/// The tracking-failure score: the fit's RMS reprojection residual over the face size (the
/// square root of the landmark box area). A landmark model pushed off the face still returns
/// a face-like shape, but not one the 3D face under the tracked identity and camera explains.
pub fn failure_score(fit: &FitResult, landmarks: &Shape) -> f64 {
    let b = landmarks.bbox();
    let size = (b.width as f64 * b.height as f64).sqrt().max(1.0);
    fit.rms_residual() / size
}

#[cfg(test)]
mod tests {
    use super::*;

    fn checker(size: u32, cell: u32) -> GrayImage {
        GrayImage::from_fn(size, size, |x, y| {
            image::Luma([if ((x / cell) + (y / cell)).is_multiple_of(2) {
                40
            } else {
                200
            }])
        })
    }

    #[test]
    fn blur_lowers_the_laplacian_deviation() {
        let sharp = checker(200, 8);
        let blurred = image::imageops::blur(&sharp, 3.0);
        let (s, b) = (laplacian_std(&sharp, None), laplacian_std(&blurred, None));
        assert!(b < 0.3 * s, "sharp {s}, blurred {b}");
        // a flat image has none
        let flat = GrayImage::from_pixel(50, 50, image::Luma([90]));
        assert_eq!(laplacian_std(&flat, None), 0.0);
        // the region is clipped to the image and a region off the image measures nothing
        let r = BBox::new(-50.0, -50.0, 120.0, 120.0);
        assert!(laplacian_std(&sharp, Some(&r)) > 0.0);
        assert_eq!(
            laplacian_std(&sharp, Some(&BBox::new(500.0, 500.0, 10.0, 10.0))),
            0.0
        );
    }

    #[test]
    fn blur_measure_compares_across_face_sizes() {
        // the same smooth pattern drawn at two sizes measures about the same after resampling
        let pattern = |n: u32| {
            GrayImage::from_fn(n, n, |x, y| {
                let (u, v) = (x as f64 / n as f64, y as f64 / n as f64);
                let t = std::f64::consts::TAU * 6.0;
                image::Luma([(128.0 + 80.0 * (t * u).sin() * (t * v).sin()).round() as u8])
            })
        };
        let (a, b) = (
            laplacian_std(&pattern(96), None),
            laplacian_std(&pattern(384), None),
        );
        assert!(a > 0.0 && (a - b).abs() < 0.2 * a, "{a} vs {b}");
    }

    #[test]
    fn inside_share_counts_points_in_the_frame() {
        let s = Shape::from_points(&[[1.0, 1.0], [-1.0, 5.0], [9.0, 9.0], [10.0, 2.0]]);
        assert_eq!(inside_share(&s, 10, 10), 0.5);
    }
}
