//! The normalised face crop every feature of a cascade is computed on, its resampler, and the
//! box geometry around it (the box frame the mean shape is placed in, boxes through the crop
//! transform).

use crate::shape::{BBox, Shape, Similarity2};
use crate::{Error, Result};
use serde::{Deserialize, Serialize};

/// The box frame: origin at the box centre, unit = `sqrt(width * height)`.
pub fn box_frame(bbox: &BBox) -> Similarity2 {
    let size = (bbox.width * bbox.height).sqrt();
    let c = bbox.centre();
    Similarity2::from_parts(size, 0.0, c[0], c[1])
}

/// The mean shape (in the box frame) placed in an image box: the unperturbed initial shape.
pub fn initial_shape(mean_in_box: &Shape, bbox: &BBox) -> Shape {
    mean_in_box.transformed(&box_frame(bbox))
}

/// A box through a similarity without rotation (the crop transform).
pub fn transform_box(b: &BBox, t: &Similarity2) -> BBox {
    let p = t.apply([b.x, b.y]);
    let s = t.scale();
    BBox::new(p[0], p[1], b.width * s, b.height * s)
}

/// The normalised face crop every feature of a cascade is computed on: a square of side
/// `margin * sqrt(w h)` about the box centre, resampled to `margin * face_size` pixels. Training
/// and detection use the same crop, so the sampling statistics agree and detection cost does not
/// grow with the image.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct FaceCrop {
    pub margin: f32,
    /// Face box size in crop pixels.
    pub face_size: f32,
}

impl Default for FaceCrop {
    fn default() -> Self {
        FaceCrop {
            margin: 2.0,
            face_size: 96.0,
        }
    }
}

impl FaceCrop {
    pub fn check(&self) -> Result<FaceCrop> {
        if !(self.margin.is_finite() && (1.0..=4.0).contains(&self.margin)) {
            return Err(Error::invalid("crop.margin", self.margin, "must be in [1, 4]"));
        }
        if !(self.face_size.is_finite() && (16.0..=512.0).contains(&self.face_size)) {
            return Err(Error::invalid(
                "crop.face_size",
                self.face_size,
                "must be in [16, 512]",
            ));
        }
        Ok(*self)
    }

    /// Crop side in pixels.
    pub fn side(&self) -> usize {
        (self.margin * self.face_size).round().max(8.0) as usize
    }

    /// The similarity from image pixels to crop pixels for a face box.
    pub fn image_to_crop(&self, bbox: &BBox) -> Similarity2 {
        let size = (bbox.width * bbox.height).sqrt().max(1e-3);
        let s = self.face_size / size;
        let c = bbox.centre();
        let half = 0.5 * (self.side() as f32 - 1.0);
        Similarity2::from_parts(s, 0.0, half - s * c[0], half - s * c[1])
    }

    /// Resamples the crop (bilinear, borders clamped) as row-major values in [0, 1].
    pub fn sample(&self, image: &image::GrayImage, bbox: &BBox) -> (Vec<f32>, Similarity2) {
        let t = self.image_to_crop(bbox);
        let inv = t.inverse();
        let n = self.side();
        let (w, h) = (image.width() as usize, image.height() as usize);
        let mut out = vec![0.0f32; n * n];
        if w == 0 || h == 0 {
            return (out, t);
        }
        let step = inv.apply_linear([1.0, 0.0]);
        // Without rotation x depends only on the column and y only on the row, so the taps and
        // weights are computed once per column and per row from the very same expressions
        // (`start[0]` and `step[1] * i` do not vary then), and every sample is bit-identical to
        // the per-pixel form below.
        if inv.b == 0.0 && step[1] == 0.0 {
            sample_separable(image, &inv, step, n, &mut out);
            return (out, t);
        }
        let raw = image.as_raw();
        let px = |x: usize, y: usize| raw[y * w + x] as f32 * (1.0 / 255.0);
        let (wm, hm) = ((w - 1) as f32, (h - 1) as f32);
        for (j, row) in out.chunks_exact_mut(n).enumerate() {
            let start = inv.apply([0.0, j as f32]);
            for (i, o) in row.iter_mut().enumerate() {
                let x = (start[0] + step[0] * i as f32).clamp(0.0, wm);
                let y = (start[1] + step[1] * i as f32).clamp(0.0, hm);
                let (x0, y0) = (x.floor() as usize, y.floor() as usize);
                let (x1, y1) = ((x0 + 1).min(w - 1), (y0 + 1).min(h - 1));
                let (fx, fy) = (x - x0 as f32, y - y0 as f32);
                let top = px(x0, y0) * (1.0 - fx) + px(x1, y0) * fx;
                let bottom = px(x0, y1) * (1.0 - fx) + px(x1, y1) * fx;
                *o = top * (1.0 - fy) + bottom * fy;
            }
        }
        (out, t)
    }
}

/// A row-major image of `width` columns flipped horizontally: pixel `i` of a row goes to
/// `width - 1 - i` (centres at integers), so content at `x` goes to `width - 1 - x`.
pub fn flip_rows(data: &[f32], width: usize) -> Vec<f32> {
    let mut out = vec![0.0f32; data.len()];
    for (o, r) in out.chunks_exact_mut(width).zip(data.chunks_exact(width)) {
        for (a, b) in o.iter_mut().zip(r.iter().rev()) {
            *a = *b;
        }
    }
    out
}

/// [`FaceCrop::sample`] for an axis-aligned crop: per column taps, per source row one
/// horizontal pass (shared by consecutive output rows), then one vertical blend per row.
fn sample_separable(image: &image::GrayImage, inv: &Similarity2, step: [f32; 2], n: usize, out: &mut [f32]) {
    let (w, h) = (image.width() as usize, image.height() as usize);
    let raw = image.as_raw();
    let (wm, hm) = ((w - 1) as f32, (h - 1) as f32);
    let start_x = inv.apply([0.0, 0.0])[0];
    let mut x0s = Vec::with_capacity(n);
    let mut x1s = Vec::with_capacity(n);
    let mut fxs = Vec::with_capacity(n);
    for i in 0..n {
        let x = (start_x + step[0] * i as f32).clamp(0.0, wm);
        let x0 = x.floor() as usize;
        x0s.push(x0);
        x1s.push((x0 + 1).min(w - 1));
        fxs.push(x - x0 as f32);
    }
    let horizontal = |y: usize, dst: &mut [f32]| {
        let src = &raw[y * w..(y + 1) * w];
        let px = |x: usize| src[x] as f32 * (1.0 / 255.0);
        for (((d, &x0), &x1), &fx) in dst.iter_mut().zip(&x0s).zip(&x1s).zip(&fxs) {
            *d = px(x0) * (1.0 - fx) + px(x1) * fx;
        }
    };
    // Two cached source rows: (row index, horizontally interpolated values).
    let (mut top, mut bottom) = (vec![0.0f32; n], vec![0.0f32; n]);
    let (mut top_y, mut bottom_y) = (usize::MAX, usize::MAX);
    for (j, row) in out.chunks_exact_mut(n).enumerate() {
        let start = inv.apply([0.0, j as f32]);
        let y = (start[1] + step[1] * 0.0).clamp(0.0, hm);
        let y0 = y.floor() as usize;
        let y1 = (y0 + 1).min(h - 1);
        let fy = y - y0 as f32;
        if y0 != top_y {
            if y0 == bottom_y {
                std::mem::swap(&mut top, &mut bottom);
                std::mem::swap(&mut top_y, &mut bottom_y);
            } else {
                horizontal(y0, &mut top);
                top_y = y0;
            }
        }
        if y1 != bottom_y {
            if y1 == top_y {
                bottom.copy_from_slice(&top);
            } else {
                horizontal(y1, &mut bottom);
            }
            bottom_y = y1;
        }
        for ((o, &t), &b) in row.iter_mut().zip(&top).zip(&bottom) {
            *o = t * (1.0 - fy) + b * fy;
        }
    }
}
