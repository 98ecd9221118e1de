//! The image as features see it: grayscale f32 and a pyramid of anti-aliased 2x reductions,
//! so a face much larger than the canonical size is sampled from a level whose pixel pitch
//! matches the sample spacing.
//!
//! Level `k` pixel `(i, j)` has its centre at level-0 position `(2^k (i + 0.5) - 0.5, ...)`,
//! keeping facecap's convention (centre of the top-left pixel at (0, 0)) on every level.

use crate::{Error, Result};
use std::sync::OnceLock;

/// Levels stop once a side would drop below this many pixels.
const MIN_LEVEL_SIDE: usize = 8;

/// One grayscale image plane, row-major.
#[derive(Clone, Debug, PartialEq)]
pub struct Plane {
    width: usize,
    height: usize,
    data: Vec<f32>,
}

impl Plane {
    pub fn width(&self) -> usize {
        self.width
    }

    pub fn height(&self) -> usize {
        self.height
    }

    pub fn data(&self) -> &[f32] {
        &self.data
    }

    /// The pixel at integer coordinates (row-major), caller keeps them in range.
    pub fn at(&self, x: usize, y: usize) -> f32 {
        self.data[y * self.width + x]
    }

    /// Bilinear interpolation with the border clamped (coordinates outside the image take the
    /// nearest edge value). Non-finite coordinates give the top-left pixel.
    #[inline]
    pub fn sample(&self, x: f32, y: f32) -> f32 {
        let xm = (self.width - 1) as f32;
        let ym = (self.height - 1) as f32;
        // `max`/`min` map NaN to the bound, so a NaN shape cannot index out of range.
        let x = x.max(0.0).min(xm);
        let y = y.max(0.0).min(ym);
        let x0 = x as usize;
        let y0 = y as usize;
        let x1 = (x0 + 1).min(self.width - 1);
        let y1 = (y0 + 1).min(self.height - 1);
        let fx = x - x0 as f32;
        let fy = y - y0 as f32;
        let r0 = y0 * self.width;
        let r1 = y1 * self.width;
        let top = self.data[r0 + x0] + fx * (self.data[r0 + x1] - self.data[r0 + x0]);
        let bot = self.data[r1 + x0] + fx * (self.data[r1 + x1] - self.data[r1 + x0]);
        top + fy * (bot - top)
    }

    /// The next level: separable [1 3 3 1]/8 filter centred between pixel pairs, then every
    /// second sample (the binomial anti-alias filter for a 2x reduction).
    fn reduce(&self) -> Plane {
        let (w, h) = (self.width, self.height);
        let (nw, nh) = (w / 2, h / 2);
        let clamp = |i: isize, n: usize| i.clamp(0, n as isize - 1) as usize;
        // Same sum, in the same order, as the clamped form at the borders; the interior just
        // skips the clamps so it runs without branches or bounds checks.
        let tap = |a: f32, b: f32, c: f32, d: f32| (a + 3.0 * b + 3.0 * c + d) * 0.125;
        let mut rows = vec![0.0f32; nw * h];
        for (src, dst) in self.data.chunks_exact(w).zip(rows.chunks_exact_mut(nw)) {
            for (i, o) in dst.iter_mut().enumerate() {
                let c = 2 * i;
                *o = if c >= 1 && c + 2 < w {
                    let q = &src[c - 1..c + 3];
                    tap(q[0], q[1], q[2], q[3])
                } else {
                    let c = c as isize;
                    tap(
                        src[clamp(c - 1, w)],
                        src[clamp(c, w)],
                        src[clamp(c + 1, w)],
                        src[clamp(c + 2, w)],
                    )
                };
            }
        }
        let mut data = vec![0.0f32; nw * nh];
        for (j, dst) in data.chunks_exact_mut(nw).enumerate() {
            let c = 2 * j as isize;
            let r = [clamp(c - 1, h), clamp(c, h), clamp(c + 1, h), clamp(c + 2, h)];
            let row = |k: usize| &rows[r[k] * nw..(r[k] + 1) * nw];
            let (r0, r1, r2, r3) = (row(0), row(1), row(2), row(3));
            for (i, o) in dst.iter_mut().enumerate() {
                *o = tap(r0[i], r1[i], r2[i], r3[i]);
            }
        }
        Plane {
            width: nw,
            height: nh,
            data,
        }
    }
}

/// A grayscale image (intensities in [0, 1] when made from 8-bit data) with its pyramid.
///
/// The coarser levels are reduced on first use: a cascade whose samples stay about one pixel
/// apart (every single-scale model) reads only level 0, and building the rest cost it 7 % of
/// its detection time.
#[derive(Clone, Debug)]
pub struct PreparedImage {
    base: Plane,
    /// Levels 1.. (how many is fixed by the size); each is reduced from the one above.
    coarser: Vec<OnceLock<Plane>>,
}

impl PartialEq for PreparedImage {
    /// Every level is a function of level 0.
    fn eq(&self, other: &Self) -> bool {
        self.base == other.base && self.coarser.len() == other.coarser.len()
    }
}

impl PreparedImage {
    /// From row-major grayscale values; builds every pyramid level whose sides stay >= 8 px.
    pub fn from_gray(width: usize, height: usize, data: Vec<f32>) -> Result<Self> {
        Self::from_gray_levels(width, height, data, usize::MAX)
    }

    /// As [`from_gray`](Self::from_gray) with at most `max_levels` levels (1 = no pyramid).
    pub fn from_gray_levels(width: usize, height: usize, data: Vec<f32>, max_levels: usize) -> Result<Self> {
        Self::check_gray(width, height, &data)?;
        Ok(Self::from_checked_gray(width, height, data, max_levels))
    }

    /// [`from_gray_levels`](Self::from_gray_levels) for values that already passed
    /// [`check_gray`](Self::check_gray) (a stored training crop, expanded for every extraction).
    pub(crate) fn from_checked_gray(width: usize, height: usize, data: Vec<f32>, max_levels: usize) -> Self {
        // The sizes `reduce` gives: every side halves (rounding down) per level.
        let (mut w, mut h, mut n) = (width, height, 1usize);
        while n < max_levels.max(1) && w / 2 >= MIN_LEVEL_SIDE && h / 2 >= MIN_LEVEL_SIDE {
            (w, h, n) = (w / 2, h / 2, n + 1);
        }
        PreparedImage {
            base: Plane { width, height, data },
            coarser: (1..n).map(|_| OnceLock::new()).collect(),
        }
    }

    /// The checks `from_gray` makes: a non-empty `width x height` of finite values.
    pub fn check_gray(width: usize, height: usize, data: &[f32]) -> Result<()> {
        if width == 0 || height == 0 {
            return Err(Error::invalid(
                "image size",
                format!("{width}x{height}"),
                "an image needs at least one pixel",
            ));
        }
        let expected = width
            .checked_mul(height)
            .ok_or_else(|| Error::invalid("image size", format!("{width}x{height}"), "too large"))?;
        if data.len() != expected {
            return Err(Error::Dimension {
                context: format!("grayscale image {width}x{height}"),
                expected,
                got: data.len(),
            });
        }
        if let Some(i) = data.iter().position(|v| !v.is_finite()) {
            return Err(Error::invalid(
                "pixel",
                format!("({}, {}) = {}", i % width, i / width, data[i]),
                "pixel values must be finite",
            ));
        }
        Ok(())
    }

    /// From an 8-bit grayscale image, intensities scaled to [0, 1].
    pub fn from_luma8(img: &image::GrayImage) -> Result<Self> {
        let (w, h) = img.dimensions();
        let data = img.as_raw().iter().map(|&v| v as f32 / 255.0).collect();
        Self::from_gray(w as usize, h as usize, data)
    }

    /// From any decoded image, converted to luma in [0, 1].
    pub fn from_dynamic(img: &image::DynamicImage) -> Result<Self> {
        let gray = img.to_luma32f();
        let (w, h) = gray.dimensions();
        Self::from_gray(w as usize, h as usize, gray.into_raw())
    }

    pub fn width(&self) -> usize {
        self.base.width
    }

    pub fn height(&self) -> usize {
        self.base.height
    }

    pub fn n_levels(&self) -> usize {
        1 + self.coarser.len()
    }

    /// Level `k` (0 = full resolution); `k` is clamped to the coarsest level.
    pub fn level(&self, k: usize) -> &Plane {
        match k.min(self.coarser.len()) {
            0 => &self.base,
            k => self.coarser[k - 1].get_or_init(|| self.level(k - 1).reduce()),
        }
    }

    /// The level to sample when samples are `step` level-0 pixels apart: the coarsest level
    /// whose pixel pitch does not exceed the step, so no level is sampled sparser than once
    /// per pixel.
    pub fn level_for_step(&self, step: f32) -> usize {
        if !(step.is_finite() && step >= 2.0) {
            return 0;
        }
        let k = step.log2().floor() as usize;
        k.min(self.coarser.len())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bilinear_is_exact_on_a_linear_ramp_and_clamps() {
        let (w, h) = (7, 5);
        let data = (0..w * h)
            .map(|i| 2.0 * (i % w) as f32 + 0.5 * (i / w) as f32)
            .collect();
        let img = PreparedImage::from_gray_levels(w, h, data, 1).unwrap();
        let p = img.level(0);
        assert!((p.sample(2.25, 3.5) - (4.5 + 1.75)).abs() < 1e-5);
        assert!((p.sample(-3.0, 1.0) - 0.5).abs() < 1e-6);
        assert!((p.sample(100.0, 100.0) - (12.0 + 2.0)).abs() < 1e-6);
        assert_eq!(p.sample(f32::NAN, f32::NAN), p.at(0, 0));
    }

    #[test]
    fn pyramid_keeps_pixel_centres_aligned() {
        // A linear ramp stays a linear ramp under the symmetric filter (away from borders), and
        // level-1 pixel i sits at level-0 position 2 i + 0.5.
        let (w, h) = (32, 20);
        let data = (0..w * h).map(|i| (i % w) as f32 * 0.1).collect();
        let img = PreparedImage::from_gray(w, h, data).unwrap();
        assert_eq!(img.n_levels(), 2);
        let l1 = img.level(1);
        assert_eq!((l1.width(), l1.height()), (16, 10));
        for i in 1..15 {
            assert!((l1.at(i, 4) - (2.0 * i as f32 + 0.5) * 0.1).abs() < 1e-5);
        }
    }

    #[test]
    fn constant_image_stays_constant_on_every_level() {
        let img = PreparedImage::from_gray(100, 64, vec![0.25; 6400]).unwrap();
        assert_eq!(img.n_levels(), 4);
        for k in 0..img.n_levels() {
            assert!(img.level(k).data().iter().all(|&v| (v - 0.25).abs() < 1e-6));
        }
    }

    #[test]
    fn level_choice() {
        let img = PreparedImage::from_gray(256, 256, vec![0.0; 65536]).unwrap();
        assert_eq!(img.level_for_step(0.5), 0);
        assert_eq!(img.level_for_step(1.9), 0);
        assert_eq!(img.level_for_step(2.0), 1);
        assert_eq!(img.level_for_step(5.0), 2);
        assert_eq!(img.level_for_step(1e9), img.n_levels() - 1);
        assert_eq!(img.level_for_step(f32::NAN), 0);
    }

    #[test]
    fn eight_bit_and_colour_images_become_unit_range_luma() {
        let gray = image::GrayImage::from_fn(16, 10, |x, y| image::Luma([(x * 16 + y) as u8]));
        let img = PreparedImage::from_luma8(&gray).unwrap();
        assert_eq!((img.width(), img.height()), (16, 10));
        assert!((img.level(0).at(3, 2) - 50.0 / 255.0).abs() < 1e-6);
        let rgb = image::RgbImage::from_pixel(12, 12, image::Rgb([255, 255, 255]));
        let img = PreparedImage::from_dynamic(&image::DynamicImage::ImageRgb8(rgb)).unwrap();
        assert!(img.level(0).data().iter().all(|&v| (v - 1.0).abs() < 1e-5));
    }

    #[test]
    fn bad_images_are_errors() {
        assert!(PreparedImage::from_gray(0, 3, vec![]).is_err());
        assert!(matches!(
            PreparedImage::from_gray(3, 3, vec![0.0; 8]),
            Err(Error::Dimension {
                expected: 9,
                got: 8,
                ..
            })
        ));
        let mut d = vec![0.0; 9];
        d[4] = f32::NAN;
        let e = PreparedImage::from_gray(3, 3, d).unwrap_err().to_string();
        assert!(e.contains("(1, 1)"), "{e}");
    }
}
