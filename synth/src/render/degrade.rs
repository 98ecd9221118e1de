//! Image degradations: Gaussian blur, sensor noise and a JPEG round trip.

use super::Canvas;
use rand::Rng;
use rand_distr::{Distribution, Normal};

/// Separable Gaussian blur with a kernel of radius `ceil(3 sigma)`, clamping at the borders.
pub fn gaussian_blur(canvas: &mut Canvas, sigma: f32) {
    if sigma <= 0.0 {
        return;
    }
    let r = (3.0 * sigma).ceil() as i64;
    let mut k: Vec<f32> = (-r..=r)
        .map(|i| (-(i * i) as f32 / (2.0 * sigma * sigma)).exp())
        .collect();
    let s: f32 = k.iter().sum();
    k.iter_mut().for_each(|v| *v /= s);
    let (w, h) = (canvas.width as i64, canvas.height as i64);
    let mut tmp = vec![[0.0f32; 3]; canvas.data.len()];
    for y in 0..h {
        for x in 0..w {
            let mut acc = [0.0f32; 3];
            for (j, kv) in k.iter().enumerate() {
                let xx = (x + j as i64 - r).clamp(0, w - 1);
                let p = canvas.data[(y * w + xx) as usize];
                for c in 0..3 {
                    acc[c] += kv * p[c];
                }
            }
            tmp[(y * w + x) as usize] = acc;
        }
    }
    for y in 0..h {
        for x in 0..w {
            let mut acc = [0.0f32; 3];
            for (j, kv) in k.iter().enumerate() {
                let yy = (y + j as i64 - r).clamp(0, h - 1);
                let p = tmp[(yy * w + x) as usize];
                for c in 0..3 {
                    acc[c] += kv * p[c];
                }
            }
            canvas.data[(y * w + x) as usize] = acc;
        }
    }
}

/// Linear motion blur: each pixel becomes the mean of the image along a segment of `length`
/// pixels centred on it at `angle` (radians, 0 = +x), sampled bilinearly about one pixel apart
/// with the borders clamped, as a camera or head moving during the exposure smears it.
pub fn motion_blur(canvas: &mut Canvas, length: f32, angle: f32) {
    if length.is_nan() || length <= 1.0 {
        return;
    }
    let n = length.ceil() as usize + 1;
    let (s, c) = angle.sin_cos();
    let offsets: Vec<[f32; 2]> = (0..n)
        .map(|k| {
            let t = length * (k as f32 / (n - 1) as f32 - 0.5);
            [t * c, t * s]
        })
        .collect();
    let (w, h) = (canvas.width, canvas.height);
    let src = canvas.data.clone();
    let at = |x: f32, y: f32| -> [f32; 3] {
        let x = x.clamp(0.0, (w - 1) as f32);
        let y = y.clamp(0.0, (h - 1) as f32);
        let (x0, y0) = (x.floor() as usize, y.floor() as usize);
        let (x1, y1) = ((x0 + 1).min(w - 1), (y0 + 1).min(h - 1));
        let (fx, fy) = (x - x0 as f32, y - y0 as f32);
        let p = |xx: usize, yy: usize| src[yy * w + xx];
        let (a, b, cc, d) = (p(x0, y0), p(x1, y0), p(x0, y1), p(x1, y1));
        [0, 1, 2]
            .map(|k| (a[k] * (1.0 - fx) + b[k] * fx) * (1.0 - fy) + (cc[k] * (1.0 - fx) + d[k] * fx) * fy)
    };
    use rayon::prelude::*;
    canvas.data.par_chunks_mut(w).enumerate().for_each(|(y, row)| {
        for (x, out) in row.iter_mut().enumerate() {
            let mut acc = [0.0f32; 3];
            for o in &offsets {
                let v = at(x as f32 + o[0], y as f32 + o[1]);
                for k in 0..3 {
                    acc[k] += v[k];
                }
            }
            *out = acc.map(|v| v / n as f32);
        }
    });
}

/// Additive Gaussian sensor noise of standard deviation `sigma` (linear units) per channel.
pub fn sensor_noise<R: Rng>(canvas: &mut Canvas, sigma: f32, rng: &mut R) {
    let Ok(normal) = Normal::new(0.0f32, sigma) else {
        return;
    };
    if sigma <= 0.0 {
        return;
    }
    for px in &mut canvas.data {
        for c in px.iter_mut() {
            *c = (*c + normal.sample(rng)).clamp(0.0, 1.0);
        }
    }
}

/// Encodes to JPEG at `quality` (1-100) and decodes again, to carry real block artefacts.
pub fn jpeg_round_trip(img: &image::RgbImage, quality: u8) -> facecap::Result<image::RgbImage> {
    let mut buf = Vec::new();
    let err = |e: image::ImageError| facecap::Error::Image {
        path: "<jpeg round trip>".into(),
        msg: e.to_string(),
    };
    image::codecs::jpeg::JpegEncoder::new_with_quality(&mut buf, quality.clamp(1, 100))
        .encode_image(img)
        .map_err(err)?;
    Ok(
        image::load_from_memory_with_format(&buf, image::ImageFormat::Jpeg)
            .map_err(err)?
            .to_rgb8(),
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn blur_preserves_a_constant_image_and_spreads_an_impulse_symmetrically() {
        let mut c = Canvas::new(9, 9, [0.4; 3]);
        gaussian_blur(&mut c, 1.2);
        assert!(c.data.iter().all(|p| (p[0] - 0.4).abs() < 1e-5));
        let mut d = Canvas::new(15, 15, [0.0; 3]);
        d.data[7 * 15 + 7] = [1.0; 3];
        gaussian_blur(&mut d, 1.0);
        let total: f32 = d.data.iter().map(|p| p[0]).sum();
        assert!((total - 1.0).abs() < 1e-4);
        assert!((d.data[7 * 15 + 6][0] - d.data[7 * 15 + 8][0]).abs() < 1e-6);
        assert!((d.data[6 * 15 + 7][0] - d.data[7 * 15 + 6][0]).abs() < 1e-6);
    }

    #[test]
    fn jpeg_round_trip_keeps_size_and_roughly_the_content() {
        let img = image::RgbImage::from_fn(32, 24, |x, y| image::Rgb([(x * 8) as u8, (y * 10) as u8, 128]));
        let out = jpeg_round_trip(&img, 60).unwrap_or_else(|_| image::RgbImage::new(1, 1));
        assert_eq!(out.dimensions(), (32, 24));
        let err: f64 = img
            .pixels()
            .zip(out.pixels())
            .map(|(a, b)| (a[0] as f64 - b[0] as f64).abs())
            .sum::<f64>()
            / (32.0 * 24.0);
        assert!(err < 12.0, "mean abs error {err}");
    }

    #[test]
    fn motion_blur_smears_along_its_direction_only() {
        // One bright pixel in the middle: a horizontal blur of 8 px spreads it over a row
        // segment, keeps its total, and leaves the rows above and below dark.
        let mut c = Canvas::new(31, 11, [0.0; 3]);
        c.data[5 * 31 + 15] = [1.0; 3];
        motion_blur(&mut c, 8.0, 0.0);
        let total: f32 = c.data.iter().map(|p| p[0]).sum();
        assert!((total - 1.0).abs() < 1e-4, "{total}");
        for y in [4usize, 6] {
            assert!(c.data[y * 31..(y + 1) * 31].iter().all(|p| p[0] == 0.0));
        }
        let lit = c.data[5 * 31..6 * 31].iter().filter(|p| p[0] > 0.0).count();
        assert!((8..=10).contains(&lit), "{lit} pixels lit");
        // Vertical: the same spread along the column.
        let mut v = Canvas::new(11, 31, [0.0; 3]);
        v.data[15 * 11 + 5] = [1.0; 3];
        motion_blur(&mut v, 8.0, std::f32::consts::FRAC_PI_2);
        let lit = (0..31).filter(|&y| v.data[y * 11 + 5][0] > 0.0).count();
        assert!((8..=10).contains(&lit), "{lit} pixels lit");
    }
}
