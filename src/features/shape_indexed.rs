//! Shape-indexed HOG h(I, s): a HOG descriptor around every landmark of the current shape, at
//! every scale, computed in the canonical frame of the mean shape.
//!
//! The similarity `T` taking the current shape onto the canonical mean shape (least squares,
//! `Similarity2::fit`) defines the canonical frame. Each patch is a `(patch_size + 2)^2` grid
//! centred on the landmark in that frame, `scale` canonical pixels apart, mapped back into the
//! image by `T^-1` and sampled bilinearly from the pyramid level whose pitch matches the
//! spacing. Rotating, scaling or resizing the image therefore leaves the descriptor unchanged.

use super::hog::PatchHog;
use super::params::HogSpec;
use super::pyramid::PreparedImage;
use crate::{Error, Result, Shape, Similarity2};
use std::cell::RefCell;

/// Reusable buffers for one extraction; keep one per thread to stay allocation-free.
#[derive(Clone, Debug, Default)]
pub struct FeatureScratch {
    patch: Vec<f32>,
    hist: Vec<f32>,
}

impl FeatureScratch {
    pub fn new() -> Self {
        Self::default()
    }

    fn fit(&mut self, kernel: &PatchHog) {
        if self.patch.len() < kernel.sampled_len() {
            self.patch.resize(kernel.sampled_len(), 0.0);
        }
        if self.hist.len() < kernel.hist_len() {
            self.hist.resize(kernel.hist_len(), 0.0);
        }
    }
}

thread_local! {
    static SCRATCH: RefCell<FeatureScratch> = RefCell::new(FeatureScratch::new());
}

/// The shape-indexed multi-scale HOG feature function.
#[derive(Clone, Debug)]
pub struct ShapeIndexedHog {
    spec: HogSpec,
    kernel: PatchHog,
    canonical_mean: Shape,
}

impl ShapeIndexedHog {
    /// `mean_shape` may be in any frame; it is rescaled so its larger bounding-box side is
    /// `canonical_face_size` and centred on the origin, which defines the canonical frame.
    pub fn new(spec: HogSpec, mean_shape: &Shape) -> Result<Self> {
        if mean_shape.len() < 2 {
            return Err(Error::invalid(
                "mean shape",
                format!("{} points", mean_shape.len()),
                "shape-indexed features need at least 2 landmarks",
            ));
        }
        let b = mean_shape.bbox();
        let side = b.width.max(b.height);
        if !(mean_shape.is_finite() && side > 0.0) {
            return Err(Error::invalid(
                "mean shape",
                format!("bounding box {}x{}", b.width, b.height),
                "the mean shape must be finite with a non-zero extent",
            ));
        }
        let c = mean_shape.centroid();
        let s = spec.params().canonical_face_size / side;
        let to_canonical = Similarity2 {
            a: s,
            b: 0.0,
            tx: -s * c[0],
            ty: -s * c[1],
        };
        Ok(ShapeIndexedHog {
            kernel: PatchHog::new(&spec),
            canonical_mean: mean_shape.transformed(&to_canonical),
            spec,
        })
    }

    pub fn spec(&self) -> &HogSpec {
        &self.spec
    }

    pub fn n_landmarks(&self) -> usize {
        self.canonical_mean.len()
    }

    /// Descriptor length: landmarks x scales x values per patch.
    pub fn dim(&self) -> usize {
        self.spec.dim(self.n_landmarks())
    }

    /// The mean shape in the canonical frame (centroid at the origin).
    pub fn canonical_mean(&self) -> &Shape {
        &self.canonical_mean
    }

    /// The similarity from `shape`'s image frame to the canonical frame.
    pub fn to_canonical(&self, shape: &Shape) -> Similarity2 {
        Similarity2::fit(shape, &self.canonical_mean)
    }

    /// Offset of landmark `i`, scale `k` in the output: `(i * n_scales + k) * per_scale_len`.
    pub fn offset(&self, landmark: usize, scale: usize) -> usize {
        (landmark * self.spec.params().scales.len() + scale) * self.spec.per_scale_len
    }

    /// h(I, s) into `out` (length [`dim`](Self::dim)), laid out landmark-major then scale (see
    /// [`offset`](Self::offset)). Returns the image -> canonical similarity used. Uses a
    /// per-thread scratch, so it allocates only on a thread's first call.
    pub fn extract(&self, image: &PreparedImage, shape: &Shape, out: &mut [f32]) -> Result<Similarity2> {
        SCRATCH.with(|cell| match cell.try_borrow_mut() {
            Ok(mut scratch) => self.extract_with(&mut scratch, image, shape, out),
            Err(_) => self.extract_with(&mut FeatureScratch::new(), image, shape, out),
        })
    }

    /// As [`extract`](Self::extract) with caller-owned scratch buffers.
    pub fn extract_with(
        &self,
        scratch: &mut FeatureScratch,
        image: &PreparedImage,
        shape: &Shape,
        out: &mut [f32],
    ) -> Result<Similarity2> {
        if shape.len() != self.n_landmarks() {
            return Err(Error::Dimension {
                context: "shape-indexed HOG: landmarks in the shape".into(),
                expected: self.n_landmarks(),
                got: shape.len(),
            });
        }
        if out.len() != self.dim() {
            return Err(Error::Dimension {
                context: "shape-indexed HOG: output length".into(),
                expected: self.dim(),
                got: out.len(),
            });
        }
        let t = self.to_canonical(shape);
        scratch.fit(&self.kernel);
        let per = self.spec.per_scale_len;
        for (i, p) in shape.points().enumerate() {
            for (k, &scale) in self.spec.params().scales.iter().enumerate() {
                let patch = &mut scratch.patch[..self.kernel.sampled_len()];
                self.sample_patch(image, &t, p, scale, patch);
                let o = self.offset(i, k);
                self.kernel
                    .describe(patch, &mut scratch.hist, &mut out[o..o + per]);
            }
        }
        Ok(t)
    }

    /// Sample the `(patch_size + 2)^2` grid around image point `point` at `scale` into
    /// `patch` (row-major in the canonical frame: x right, y down). `to_canonical` is the
    /// similarity returned by [`to_canonical`](Self::to_canonical).
    pub fn sample_patch(
        &self,
        image: &PreparedImage,
        to_canonical: &Similarity2,
        point: [f32; 2],
        scale: f32,
        patch: &mut [f32],
    ) {
        let side = self.spec.sampled_side();
        let inv = to_canonical.inverse();
        let step = scale / to_canonical.scale();
        let level = image.level_for_step(step);
        let plane = image.level(level);
        // Level-k coordinates of a level-0 point: (x + 0.5) / 2^k - 0.5.
        let shrink = 1.0 / (1u32 << level) as f32;
        let half = 0.5 * (side - 1) as f32 * scale;
        let corner = inv.apply_linear([-half, -half]);
        let ox = (point[0] + corner[0] + 0.5) * shrink - 0.5;
        let oy = (point[1] + corner[1] + 0.5) * shrink - 0.5;
        let du = inv.apply_linear([scale * shrink, 0.0]);
        let dv = inv.apply_linear([0.0, scale * shrink]);
        let last = (side - 1) as f32;
        let xs = [
            ox,
            ox + last * du[0],
            ox + last * dv[0],
            ox + last * (du[0] + dv[0]),
        ];
        let ys = [
            oy,
            oy + last * du[1],
            oy + last * dv[1],
            oy + last * (du[1] + dv[1]),
        ];
        let (w, h) = (plane.width(), plane.height());
        // The grid is affine, so its extremes are at the corners; strictly inside means every
        // bilinear neighbour exists and the clamps can be skipped.
        let inside = xs.iter().all(|&x| x >= 0.0 && x < (w - 1) as f32)
            && ys.iter().all(|&y| y >= 0.0 && y < (h - 1) as f32);
        let data = plane.data();
        for (r, row) in patch[..side * side].chunks_exact_mut(side).enumerate() {
            let rx = ox + r as f32 * dv[0];
            let ry = oy + r as f32 * dv[1];
            if inside {
                for (c, v) in row.iter_mut().enumerate() {
                    let x = rx + c as f32 * du[0];
                    let y = ry + c as f32 * du[1];
                    let (x0, y0) = (x as usize, y as usize);
                    let (fx, fy) = (x - x0 as f32, y - y0 as f32);
                    let i = y0 * w + x0;
                    let top = data[i] + fx * (data[i + 1] - data[i]);
                    let bot = data[i + w] + fx * (data[i + w + 1] - data[i + w]);
                    *v = top + fy * (bot - top);
                }
            } else {
                for (c, v) in row.iter_mut().enumerate() {
                    *v = plane.sample(rx + c as f32 * du[0], ry + c as f32 * du[1]);
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::features::HogParams;

    fn square() -> Shape {
        Shape::from_points(&[[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0], [0.5, 0.5]])
    }

    #[test]
    fn canonical_mean_has_the_canonical_size() {
        let spec = HogParams::new().canonical_face_size(60.0).check().unwrap();
        let hog = ShapeIndexedHog::new(spec, &square()).unwrap();
        let b = hog.canonical_mean().bbox();
        assert!((b.width - 60.0).abs() < 1e-4 && (b.height - 60.0).abs() < 1e-4);
        let c = hog.canonical_mean().centroid();
        assert!(c[0].abs() < 1e-4 && c[1].abs() < 1e-4);
        assert_eq!(hog.dim(), 5 * 64);
    }

    #[test]
    fn degenerate_mean_shapes_and_wrong_sizes_are_errors() {
        let spec = HogParams::new().check().unwrap();
        assert!(ShapeIndexedHog::new(spec.clone(), &Shape::zeros(1)).is_err());
        assert!(ShapeIndexedHog::new(spec.clone(), &Shape::zeros(4)).is_err());
        let hog = ShapeIndexedHog::new(spec, &square()).unwrap();
        let img = PreparedImage::from_gray(20, 20, vec![0.5; 400]).unwrap();
        let mut out = vec![0.0; hog.dim()];
        assert!(hog.extract(&img, &Shape::zeros(4), &mut out).is_err());
        assert!(hog.extract(&img, &square(), &mut out[1..]).is_err());
        // A NaN shape is no panic.
        let nan = Shape::from_flat(vec![f32::NAN; 10]).unwrap();
        assert!(hog.extract(&img, &nan, &mut out).is_ok());
    }

    #[test]
    fn sampling_an_unrotated_face_at_unit_scale_reads_pixels() {
        // Mean shape already canonical (side 80 px), shape = mean shifted by whole pixels: the
        // patch samples land on pixel centres, so they equal the pixels.
        let spec = HogParams::new().check().unwrap();
        let mean = Shape::from_points(&[[0.0, 0.0], [80.0, 0.0], [80.0, 80.0], [0.0, 80.0]]);
        let hog = ShapeIndexedHog::new(spec, &mean).unwrap();
        let (w, h) = (120usize, 120usize);
        let data: Vec<f32> = (0..w * h).map(|i| ((i * 7919) % 251) as f32 / 251.0).collect();
        let img = PreparedImage::from_gray(w, h, data.clone()).unwrap();
        let shape = mean.transformed(&Similarity2::from_parts(1.0, 0.0, 20.0, 10.0));
        let t = hog.to_canonical(&shape);
        let mut patch = vec![0.0; 18 * 18];
        let p = shape.point(2);
        hog.sample_patch(&img, &t, p, 1.0, &mut patch);
        // Grid centre at the landmark: sample (r, c) sits at p + (c - 8.5, r - 8.5).
        // 8.5 is not whole, so compare against the average of neighbouring pixels.
        for r in 0..18 {
            for c in 0..18 {
                let x = p[0] + c as f32 - 8.5;
                let y = p[1] + r as f32 - 8.5;
                let want = img.level(0).sample(x, y);
                assert!((patch[r * 18 + c] - want).abs() < 1e-4, "({r},{c})");
            }
        }
    }
}
