//! A frame as the dense stage reads it: grey levels as f32 with bilinear sampling, and its
//! 3x3 Sobel gradients (Eq. 5.9's `grad F`, through imageproc).

use image::GrayImage;

/// A single-channel f32 image, row-major, grey levels 0-255.
#[derive(Clone, Debug, PartialEq)]
pub struct GrayF32 {
    pub width: usize,
    pub height: usize,
    pub data: Vec<f32>,
}

impl GrayF32 {
    pub fn new(width: usize, height: usize, fill: f32) -> GrayF32 {
        GrayF32 {
            width,
            height,
            data: vec![fill; width * height],
        }
    }

    pub fn from_gray(img: &GrayImage) -> GrayF32 {
        GrayF32 {
            width: img.width() as usize,
            height: img.height() as usize,
            data: img.as_raw().iter().map(|&v| v as f32).collect(),
        }
    }

    pub fn get(&self, x: usize, y: usize) -> f32 {
        self.data[y * self.width + x]
    }

    /// Bilinear value at a 0-based pixel position; `None` outside the pixel centres or where
    /// a neighbour is not finite (unrendered pixels are NaN).
    pub fn sample(&self, x: f32, y: f32) -> Option<f32> {
        if !(x >= 0.0 && y >= 0.0) {
            return None;
        }
        // x, y >= 0: the cast truncates, which is floor (and not a libm call)
        let (x0, y0) = (x as usize, y as usize);
        if x0 + 1 >= self.width || y0 + 1 >= self.height {
            // The last row / column itself is still sampled (no neighbour needed).
            if x0 < self.width && y0 < self.height && x == x0 as f32 && y == y0 as f32 {
                let v = self.get(x0, y0);
                return v.is_finite().then_some(v);
            }
            return None;
        }
        self.lerp(y0 * self.width + x0, x - x0 as f32, y - y0 as f32)
    }

    /// The bilinear blend of the cell whose top-left pixel is `i`, at fractions `fx`, `fy`;
    /// `None` when not finite.
    #[inline]
    fn lerp(&self, i: usize, fx: f32, fy: f32) -> Option<f32> {
        let (a, b, c, d) = (
            self.data[i],
            self.data[i + 1],
            self.data[i + self.width],
            self.data[i + self.width + 1],
        );
        let v = (a * (1.0 - fx) + b * fx) * (1.0 - fy) + (c * (1.0 - fx) + d * fx) * fy;
        v.is_finite().then_some(v)
    }

    /// Bilinear values of the `(2 r + 1)^2` unit-spaced window centred at `(x, y)`, row-major,
    /// into `out`: [`GrayF32::sample`] at every position (NaN where it gives `None`), with the
    /// bilinear weights found once, since they are the same at integer offsets.
    pub fn sample_window(&self, x: f32, y: f32, r: usize, out: &mut Vec<f32>) {
        out.clear();
        let n = 2 * r + 1;
        let (lx, ly) = (x - r as f32, y - r as f32);
        let inside =
            lx >= 0.0 && ly >= 0.0 && (lx as usize) + n < self.width && (ly as usize) + n < self.height;
        if !inside {
            // near the border, position by position (also the exact last-row / column case)
            for dy in 0..n {
                for dx in 0..n {
                    out.push(self.sample(lx + dx as f32, ly + dy as f32).unwrap_or(f32::NAN));
                }
            }
            return;
        }
        let (x0, y0) = (lx as usize, ly as usize);
        let (fx, fy) = (lx - x0 as f32, ly - y0 as f32);
        for dy in 0..n {
            let row = &self.data[(y0 + dy) * self.width + x0..];
            let next = &self.data[(y0 + dy + 1) * self.width + x0..];
            for dx in 0..n {
                let (a, b, c, d) = (row[dx], row[dx + 1], next[dx], next[dx + 1]);
                out.push((a * (1.0 - fx) + b * fx) * (1.0 - fy) + (c * (1.0 - fx) + d * fx) * fy);
            }
        }
    }

    /// Half-resolution copy (2x2 box filter): one level of an image pyramid.
    pub fn half(&self) -> GrayF32 {
        let (w, h) = ((self.width / 2).max(1), (self.height / 2).max(1));
        let mut out = GrayF32::new(w, h, 0.0);
        for y in 0..h {
            for x in 0..w {
                let (x0, y0) = ((2 * x).min(self.width - 1), (2 * y).min(self.height - 1));
                let (x1, y1) = ((x0 + 1).min(self.width - 1), (y0 + 1).min(self.height - 1));
                out.data[y * w + x] =
                    0.25 * (self.get(x0, y0) + self.get(x1, y0) + self.get(x0, y1) + self.get(x1, y1));
            }
        }
        out
    }
}

/// A frame with its Sobel gradients, ready for the photometric solve.
#[derive(Clone, Debug)]
pub struct GradientFrame {
    pub image: GrayF32,
    /// d/dx and d/dy in grey levels per pixel: imageproc's 3x3 Sobel responses divided by 8,
    /// over the whole frame or over a window of it (see `origin`).
    pub gx: GrayF32,
    pub gy: GrayF32,
    /// The frame pixel at the gradients' (0, 0); zero where they cover the whole frame.
    pub origin: [usize; 2],
}

impl GradientFrame {
    pub fn new(img: &GrayImage) -> GradientFrame {
        let (gx, gy) = sobel_f32(img);
        GradientFrame {
            image: GrayF32::from_gray(img),
            gx,
            gy,
            origin: [0, 0],
        }
    }

    /// The frame `img` (whose grey levels `image` holds) with its gradients only inside
    /// `window = [x0, y0, x1, y1)`: the face's part of the frame, where the solve samples. The
    /// Sobel filter reads each pixel's eight neighbours, so the crop it runs on keeps one more
    /// pixel on every side the frame has; inside the window the gradients equal the whole
    /// frame's, and outside it they are not sampled (`None`). An empty window takes the whole
    /// frame.
    pub fn within(img: &GrayImage, image: GrayF32, window: [usize; 4]) -> GradientFrame {
        let (w, h) = (img.width() as usize, img.height() as usize);
        let [x0, y0] = [window[0].min(w), window[1].min(h)];
        let [x1, y1] = [window[2].min(w), window[3].min(h)];
        if x1 <= x0 || y1 <= y0 || (x1 - x0 == w && y1 - y0 == h) {
            let (gx, gy) = sobel_f32(img);
            return GradientFrame {
                image,
                gx,
                gy,
                origin: [0, 0],
            };
        }
        let (cx0, cy0) = (x0.saturating_sub(1), y0.saturating_sub(1));
        let (cx1, cy1) = ((x1 + 1).min(w), (y1 + 1).min(h));
        let crop = image::imageops::crop_imm(
            img,
            cx0 as u32,
            cy0 as u32,
            (cx1 - cx0) as u32,
            (cy1 - cy0) as u32,
        )
        .to_image();
        let (cgx, cgy) = sobel_f32(&crop);
        let inner = |g: &GrayF32| {
            let mut out = GrayF32::new(x1 - x0, y1 - y0, 0.0);
            for (y, row) in out.data.chunks_exact_mut(x1 - x0).enumerate() {
                let from = (y + y0 - cy0) * g.width + (x0 - cx0);
                row.copy_from_slice(&g.data[from..from + (x1 - x0)]);
            }
            out
        };
        GradientFrame {
            image,
            gx: inner(&cgx),
            gy: inner(&cgy),
            origin: [x0, y0],
        }
    }

    /// The frame blurred by a Gaussian of `sigma` pixels first (imageproc): the coarse level
    /// of the coarse-to-fine solve, whose wider basin takes a landmark track's start.
    pub fn blurred(img: &GrayImage, sigma: f32) -> GradientFrame {
        GradientFrame::new(&imageproc::filter::gaussian_blur_f32(img, sigma))
    }

    /// Value and gradient at a pixel position.
    pub fn sample(&self, x: f32, y: f32) -> Option<(f32, [f32; 2])> {
        // Inside all three grids the bilinear weights are shared: `x - origin` is exact (both
        // are multiples of x's ulp), so its fraction and cell are x's. The values equal the
        // three separate samples below, which take the borders.
        if x >= 0.0 && y >= 0.0 {
            let (x0, y0) = (x as usize, y as usize);
            let [ox, oy] = self.origin;
            let (w, h) = (self.gx.width, self.gx.height);
            if x0 + 1 < self.image.width
                && y0 + 1 < self.image.height
                && x0 >= ox
                && y0 >= oy
                && x0 - ox + 1 < w
                && y0 - oy + 1 < h
            {
                let (fx, fy) = (x - x0 as f32, y - y0 as f32);
                let gi = (y0 - oy) * w + (x0 - ox);
                return Some((
                    self.image.lerp(y0 * self.image.width + x0, fx, fy)?,
                    [self.gx.lerp(gi, fx, fy)?, self.gy.lerp(gi, fx, fy)?],
                ));
            }
        }
        let (gx, gy) = (x - self.origin[0] as f32, y - self.origin[1] as f32);
        Some((
            self.image.sample(x, y)?,
            [self.gx.sample(gx, gy)?, self.gy.sample(gx, gy)?],
        ))
    }
}

/// The 3x3 Sobel responses of `img` divided by 8: grey levels per pixel ([`crate::gradient::sobel`]).
fn sobel_f32(img: &GrayImage) -> (GrayF32, GrayF32) {
    let (w, h) = (img.width() as usize, img.height() as usize);
    let (gx, gy) = crate::gradient::sobel(w, h, img.as_raw().iter().map(|&v| v as f32).collect());
    let wrap = |data| GrayF32 {
        width: w,
        height: h,
        data,
    };
    (wrap(gx), wrap(gy))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn separable_sobel_equals_imageprocs_3x3_sobel() {
        // Noise with saturated patches and the border: every value must agree exactly.
        let img = GrayImage::from_fn(37, 23, |x, y| {
            let v = (x * 97 + y * 61 + x * y * 13) % 256;
            image::Luma([if (x + y) % 11 == 0 {
                255
            } else if x % 7 == 0 {
                0
            } else {
                v as u8
            }])
        });
        let (gx, gy) = sobel_f32(&img);
        let hx = imageproc::gradients::horizontal_sobel(&img);
        let hy = imageproc::gradients::vertical_sobel(&img);
        assert_eq!((gx.width, gx.height), (37, 23));
        for (i, (&a, &b)) in gx.data.iter().zip(hx.as_raw()).enumerate() {
            assert_eq!(a, b as f32 / 8.0, "gx at {i}");
        }
        for (i, (&a, &b)) in gy.data.iter().zip(hy.as_raw()).enumerate() {
            assert_eq!(a, b as f32 / 8.0, "gy at {i}");
        }
        assert!(gx.data.iter().any(|&v| v.abs() > 20.0) && gy.data.iter().any(|&v| v < -20.0));
    }

    #[test]
    fn gradients_in_a_window_equal_the_whole_frames_there() {
        let img = GrayImage::from_fn(41, 33, |x, y| {
            image::Luma([((x * 37 + y * 91 + x * y * 7) % 251) as u8])
        });
        let full = GradientFrame::new(&img);
        // An interior window, one on the frame's corner and one past its edge.
        for window in [[5, 7, 30, 25], [0, 0, 12, 9], [30, 20, 60, 50]] {
            let part = GradientFrame::within(&img, GrayF32::from_gray(&img), window);
            let [x1, y1] = [window[2].min(41), window[3].min(33)];
            let mut inside = 0;
            for yi in 0..66 {
                for xi in 0..82 {
                    let (x, y) = (xi as f32 * 0.5 + 0.25, yi as f32 * 0.5);
                    let got = part.sample(x, y);
                    let in_window = x >= window[0] as f32
                        && y >= window[1] as f32
                        && x + 1.0 < x1 as f32
                        && y + 1.0 < y1 as f32;
                    if in_window {
                        assert_eq!(got, full.sample(x, y), "{window:?} at ({x}, {y})");
                        inside += 1;
                    } else if x < window[0] as f32 || y < window[1] as f32 {
                        assert_eq!(got, None, "{window:?} at ({x}, {y})");
                    }
                }
            }
            assert!(inside > 50, "{window:?}: {inside}");
        }
        // The shared-weight path equals three separate samples everywhere, borders, unrendered
        // (NaN) pixels and positions off the window included.
        let mut part = GradientFrame::within(&img, GrayF32::from_gray(&img), [5, 7, 30, 25]);
        for i in [300, 301, 555, 900] {
            part.image.data[i] = f32::NAN;
        }
        let mut some = 0;
        for yi in 0..140 {
            for xi in 0..180 {
                let (x, y) = (xi as f32 * 0.2361 - 1.0, yi as f32 * 0.2417 - 0.5);
                let [gx, gy] = [x - part.origin[0] as f32, y - part.origin[1] as f32];
                let separate = (|| {
                    Some((
                        part.image.sample(x, y)?,
                        [part.gx.sample(gx, gy)?, part.gy.sample(gx, gy)?],
                    ))
                })();
                let got = part.sample(x, y);
                assert_eq!(
                    got.map(|v| (v.0.to_bits(), v.1.map(f32::to_bits))),
                    separate.map(|v| (v.0.to_bits(), v.1.map(f32::to_bits))),
                    "at ({x}, {y})"
                );
                some += usize::from(got.is_some());
            }
        }
        assert!(some > 1000 && some < 140 * 180 / 2, "{some}");
        // An empty window keeps the whole frame's gradients.
        let empty = GradientFrame::within(&img, GrayF32::from_gray(&img), [0, 0, 0, 0]);
        assert_eq!(empty.origin, [0, 0]);
        assert_eq!(empty.gx, full.gx);
    }

    #[test]
    fn bilinear_and_sobel_are_exact_on_a_linear_ramp() {
        // I(x, y) = 3x + 2y: bilinear sampling is exact, the Sobel gradient is (3, 2) inside.
        let img = GrayImage::from_fn(12, 10, |x, y| image::Luma([(3 * x + 2 * y) as u8]));
        let f = GradientFrame::new(&img);
        let (v, g) = f.sample(4.25, 5.5).expect("inside");
        assert!((v - (3.0 * 4.25 + 2.0 * 5.5)).abs() < 1e-4);
        assert!((g[0] - 3.0).abs() < 1e-5 && (g[1] - 2.0).abs() < 1e-5);
        assert!(f.image.sample(-0.1, 2.0).is_none());
        assert!(f.image.sample(11.5, 2.0).is_none());
        // the window sampler agrees with sampling position by position, inside and at borders
        let mut w = Vec::new();
        for &(x, y) in &[(4.25f32, 5.5f32), (1.3, 1.7), (10.2, 8.6), (0.4, 3.0)] {
            f.image.sample_window(x, y, 1, &mut w);
            let mut k = 0;
            for dy in -1..=1 {
                for dx in -1..=1 {
                    let one = f.image.sample(x + dx as f32, y + dy as f32);
                    match one {
                        Some(v) => assert!((w[k] - v).abs() < 1e-4, "({x}, {y}) {dx} {dy}: {} {v}", w[k]),
                        None => assert!(w[k].is_nan(), "({x}, {y}) {dx} {dy}: {}", w[k]),
                    }
                    k += 1;
                }
            }
        }
        // Pixels (2..4, 2..4) hold 10, 13, 12, 15.
        assert_eq!(f.image.half().get(1, 1), 12.5);
    }
}
