//! Shape-indexed HOG h(I, s): a HOG descriptor around every landmark of the current shape, at
//! every scale, computed in the canonical frame of the mean shape.
//!
//! The similarity `T` taking the current shape onto the canonical mean shape (least squares,
//! `Similarity2::fit`) defines the canonical frame. Each patch is a `(patch_size + 2)^2` grid
//! centred on the landmark in that frame, `scale` canonical pixels apart, mapped back into the
//! image by `T^-1` and sampled bilinearly from the pyramid level whose pitch matches the
//! spacing. Rotating, scaling or resizing the image therefore leaves the descriptor unchanged.

use super::hog::PatchHog;
use super::params::{HogParams, HogSpec};
use super::pyramid::{Plane, PreparedImage};
use crate::{Error, Result, Shape, Similarity2};
use std::cell::RefCell;

/// Reusable buffers for one extraction; keep one per thread to stay allocation-free.
#[derive(Clone, Debug, Default)]
pub struct FeatureScratch {
    patch: Vec<f32>,
    work: Vec<f32>,
}

impl FeatureScratch {
    pub fn new() -> Self {
        Self::default()
    }

    fn fit(&mut self, kernel: &PatchHog) {
        if self.patch.len() < kernel.sampled_len() {
            self.patch.resize(kernel.sampled_len(), 0.0);
        }
        if self.work.len() < kernel.work_len() {
            self.work.resize(kernel.work_len(), 0.0);
        }
    }
}

thread_local! {
    static SCRATCH: RefCell<FeatureScratch> = RefCell::new(FeatureScratch::new());
}

/// The shape-indexed HOG of every cascade stage: one extractor the stages share, or one per
/// stage where the parameters' `stage_scales` sample coarse to fine. Every extractor has the
/// same length and the same canonical frame.
#[derive(Clone, Debug)]
pub struct StageFeatures {
    hogs: Vec<ShapeIndexedHog>,
}

impl StageFeatures {
    /// The extractors of a `stages`-stage cascade (see [`HogParams::at_stage`]).
    pub fn new(params: &HogParams, stages: usize, mean_shape: &Shape) -> Result<Self> {
        params.check_stages(stages)?;
        let hogs = if params.stage_scales.is_empty() {
            vec![ShapeIndexedHog::new(params.check()?, mean_shape)?]
        } else {
            params.check()?;
            (0..stages)
                .map(|k| ShapeIndexedHog::new(params.at_stage(k).check()?, mean_shape))
                .collect::<Result<_>>()?
        };
        Ok(StageFeatures { hogs })
    }

    /// One extractor for every stage.
    pub fn shared(hog: ShapeIndexedHog) -> Self {
        StageFeatures { hogs: vec![hog] }
    }

    /// The extractor of stage `k`.
    pub fn stage(&self, k: usize) -> &ShapeIndexedHog {
        &self.hogs[k.min(self.hogs.len() - 1)]
    }

    /// Distinct extractors: 1 when the stages share one, else one per stage.
    pub fn count(&self) -> usize {
        self.hogs.len()
    }

    pub fn dim(&self) -> usize {
        self.hogs[0].dim()
    }

    /// The mean shape in the canonical frame (the same for every stage).
    pub fn canonical_mean(&self) -> &Shape {
        self.hogs[0].canonical_mean()
    }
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
                    .describe(patch, &mut scratch.work, &mut out[o..o + per]);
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
        // The grid is affine, so its extremes are at the corners; with the corners at least
        // INSIDE_MARGIN inside, every sample (whatever its f32 rounding) has all four bilinear
        // neighbours in the plane and the clamps can be skipped.
        let (xmax, ymax) = ((w - 1) as f32 - INSIDE_MARGIN, (h - 1) as f32 - INSIDE_MARGIN);
        let inside = w <= MAX_UNCLAMPED_SIDE
            && h <= MAX_UNCLAMPED_SIDE
            && xs.iter().all(|&x| x >= INSIDE_MARGIN && x <= xmax)
            && ys.iter().all(|&y| y >= INSIDE_MARGIN && y <= ymax);
        let grid = Grid { ox, oy, du, dv, side };
        let patch = &mut patch[..side * side];
        #[cfg(target_arch = "x86_64")]
        if inside && super::simd_active() {
            if super::avx512_active() {
                // SAFETY: the CPU has just been checked for the feature `sample_inside_avx512`
                // enables.
                unsafe { sample_inside_avx512(plane, &grid, patch) };
                return;
            }
            // SAFETY: the CPU has just been checked for the feature `sample_inside_avx2` enables.
            unsafe { sample_inside_avx2(plane, &grid, patch) };
            return;
        }
        if inside {
            sample_inside(plane, &grid, patch);
        } else {
            for (r, row) in patch.chunks_exact_mut(side).enumerate() {
                let rx = ox + r as f32 * dv[0];
                let ry = oy + r as f32 * dv[1];
                for (c, v) in row.iter_mut().enumerate() {
                    *v = plane.sample(rx + c as f32 * du[0], ry + c as f32 * du[1]);
                }
            }
        }
    }
}

/// An affine sampling grid in level coordinates: sample (r, c) at o + c du + r dv.
struct Grid {
    ox: f32,
    oy: f32,
    du: [f32; 2],
    dv: [f32; 2],
    side: usize,
}

/// Corners of a grid sampled without clamping stay this far (level pixels) inside the plane:
/// more than the rounding of the few f32 operations behind any sample position (2 ulp of
/// 32768 = 0.008) in a plane of at most `MAX_UNCLAMPED_SIDE` pixels a side.
const INSIDE_MARGIN: f32 = 1.0 / 64.0;
/// Larger planes are always sampled with clamping (this also keeps indices within i32).
const MAX_UNCLAMPED_SIDE: usize = 1 << 15;

/// Bilinear sampling of a grid whose corners lie `INSIDE_MARGIN` inside the plane.
#[inline(always)]
fn sample_inside(plane: &Plane, g: &Grid, patch: &mut [f32]) {
    debug_assert!(plane.width() <= MAX_UNCLAMPED_SIDE && plane.height() <= MAX_UNCLAMPED_SIDE);
    let w = plane.width() as i32;
    for (r, row) in patch.chunks_exact_mut(g.side).enumerate() {
        let start = [g.ox + r as f32 * g.dv[0], g.oy + r as f32 * g.dv[1]];
        // SAFETY: the caller checked that the grid lies inside the plane (see `sample_row_from`).
        unsafe { sample_row_from(plane.data(), w, start, g.du, 0, row) };
    }
}

/// Samples `from..` of one grid row starting at `start` (level coordinates), one at a time.
///
/// # Safety
/// The grid's corners, hence (the grid being affine) every sample up to rounding below
/// INSIDE_MARGIN, lie in [0, width - 1) x [0, height - 1) of the `w`-wide plane `data`; so x
/// and y are finite and non-negative, truncate to x0 <= width - 2, y0 <= height - 2, and
/// i + w + 1 < data.len().
#[inline(always)]
unsafe fn sample_row_from(data: &[f32], w: i32, start: [f32; 2], du: [f32; 2], from: usize, row: &mut [f32]) {
    for (k, v) in row.iter_mut().enumerate().skip(from) {
        let x = start[0] + k as f32 * du[0];
        let y = start[1] + k as f32 * du[1];
        // 32-bit indices (planes are at most 2^15 pixels a side here).
        let x0 = x.to_int_unchecked::<i32>();
        let y0 = y.to_int_unchecked::<i32>();
        let (fx, fy) = (x - x0 as f32, y - y0 as f32);
        let i = y0 * w + x0;
        let at = |k: i32| *data.get_unchecked(k as usize);
        let (p00, p01) = (at(i), at(i + 1));
        let (p10, p11) = (at(i + w), at(i + w + 1));
        let top = p00 + fx * (p01 - p00);
        let bot = p10 + fx * (p11 - p10);
        *v = top + fy * (bot - top);
    }
}

/// [`sample_inside`] eight samples at a time with AVX2 gathers (the compiler will not emit
/// gathers itself for baseline-tuned code). Each sample's two horizontal neighbours are adjacent
/// floats, so they are gathered as one 64-bit element: four gathers of four pairs per eight
/// samples instead of four of eight floats (a gather costs about per element); the arithmetic
/// is `sample_inside`'s, value for value.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn sample_inside_avx2(plane: &Plane, g: &Grid, patch: &mut [f32]) {
    use std::arch::x86_64::*;
    let data = plane.data();
    let w = plane.width() as i32;
    let base = data.as_ptr() as *const f64;
    let lanes = _mm256_setr_ps(0.0, 1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0);
    let (dux, duy) = (_mm256_set1_ps(g.du[0]), _mm256_set1_ps(g.du[1]));
    let wv = _mm256_set1_epi32(w);
    // Samples 0, 1, 4, 5 to one gather and 2, 3, 6, 7 to the other, so that one in-lane
    // shuffle of the two results puts the left (right) neighbours back in sample order.
    let split = _mm256_setr_epi32(0, 1, 4, 5, 2, 3, 6, 7);
    for (r, row) in patch.chunks_exact_mut(g.side).enumerate() {
        let rx = g.ox + r as f32 * g.dv[0];
        let ry = g.oy + r as f32 * g.dv[1];
        let mut c = 0;
        while c + 8 <= g.side {
            let cc = _mm256_add_ps(_mm256_set1_ps(c as f32), lanes);
            let x = _mm256_add_ps(_mm256_set1_ps(rx), _mm256_mul_ps(cc, dux));
            let y = _mm256_add_ps(_mm256_set1_ps(ry), _mm256_mul_ps(cc, duy));
            let x0 = _mm256_cvttps_epi32(x);
            let y0 = _mm256_cvttps_epi32(y);
            let fx = _mm256_sub_ps(x, _mm256_cvtepi32_ps(x0));
            let fy = _mm256_sub_ps(y, _mm256_cvtepi32_ps(y0));
            let i = _mm256_permutevar8x32_epi32(_mm256_add_epi32(_mm256_mullo_epi32(y0, wv), x0), split);
            let iw = _mm256_add_epi32(i, wv);
            // SAFETY: as in `sample_inside`, every index and its right neighbour lie in
            // 0..data.len(); a 64-bit gather at float offset k reads floats k and k + 1 (the
            // scale is 4 bytes, so unaligned pairs are fine).
            let pair = |idx: __m128i| _mm256_castpd_ps(_mm256_i32gather_pd::<4>(base, idx));
            let (ta, tb) = (
                pair(_mm256_castsi256_si128(i)),
                pair(_mm256_extracti128_si256::<1>(i)),
            );
            let (ba, bb) = (
                pair(_mm256_castsi256_si128(iw)),
                pair(_mm256_extracti128_si256::<1>(iw)),
            );
            let p00 = _mm256_shuffle_ps::<0b10_00_10_00>(ta, tb);
            let p01 = _mm256_shuffle_ps::<0b11_01_11_01>(ta, tb);
            let p10 = _mm256_shuffle_ps::<0b10_00_10_00>(ba, bb);
            let p11 = _mm256_shuffle_ps::<0b11_01_11_01>(ba, bb);
            let top = _mm256_add_ps(p00, _mm256_mul_ps(fx, _mm256_sub_ps(p01, p00)));
            let bot = _mm256_add_ps(p10, _mm256_mul_ps(fx, _mm256_sub_ps(p11, p10)));
            let v = _mm256_add_ps(top, _mm256_mul_ps(fy, _mm256_sub_ps(bot, top)));
            _mm256_storeu_ps(row.as_mut_ptr().add(c), v);
            c += 8;
        }
        sample_row_from(data, w, [rx, ry], g.du, c, row);
    }
}

/// [`sample_inside_avx2`] sixteen samples at a time with AVX-512: two gathers of eight pixel
/// pairs per row of neighbours, one two-source permute to split each into left and right
/// neighbours; the arithmetic is `sample_inside`'s, value for value.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f")]
unsafe fn sample_inside_avx512(plane: &Plane, g: &Grid, patch: &mut [f32]) {
    use std::arch::x86_64::*;
    let data = plane.data();
    let w = plane.width() as i32;
    let base = data.as_ptr() as *const f64;
    let lanes = _mm512_setr_ps(
        0.0, 1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0, 9.0, 10.0, 11.0, 12.0, 13.0, 14.0, 15.0,
    );
    let (dux, duy) = (_mm512_set1_ps(g.du[0]), _mm512_set1_ps(g.du[1]));
    let wv = _mm512_set1_epi32(w);
    // Of the 32 floats of two gathers (pairs of samples 0-7, then 8-15): the even ones are the
    // left neighbours in sample order, the odd ones the right.
    let even = _mm512_setr_epi32(0, 2, 4, 6, 8, 10, 12, 14, 16, 18, 20, 22, 24, 26, 28, 30);
    let odd = _mm512_setr_epi32(1, 3, 5, 7, 9, 11, 13, 15, 17, 19, 21, 23, 25, 27, 29, 31);
    for (r, row) in patch.chunks_exact_mut(g.side).enumerate() {
        let rx = g.ox + r as f32 * g.dv[0];
        let ry = g.oy + r as f32 * g.dv[1];
        let mut c = 0;
        while c + 16 <= g.side {
            let cc = _mm512_add_ps(_mm512_set1_ps(c as f32), lanes);
            let x = _mm512_add_ps(_mm512_set1_ps(rx), _mm512_mul_ps(cc, dux));
            let y = _mm512_add_ps(_mm512_set1_ps(ry), _mm512_mul_ps(cc, duy));
            let x0 = _mm512_cvttps_epi32(x);
            let y0 = _mm512_cvttps_epi32(y);
            let fx = _mm512_sub_ps(x, _mm512_cvtepi32_ps(x0));
            let fy = _mm512_sub_ps(y, _mm512_cvtepi32_ps(y0));
            let i = _mm512_add_epi32(_mm512_mullo_epi32(y0, wv), x0);
            let iw = _mm512_add_epi32(i, wv);
            // SAFETY: as in `sample_inside`, every index and its right neighbour lie in
            // 0..data.len(); a 64-bit gather at float offset k reads floats k and k + 1.
            let pairs = |idx: __m512i| {
                let lo = _mm512_castpd_ps(_mm512_i32gather_pd::<4>(_mm512_castsi512_si256(idx), base));
                let hi = _mm512_castpd_ps(_mm512_i32gather_pd::<4>(
                    _mm512_extracti64x4_epi64::<1>(idx),
                    base,
                ));
                (
                    _mm512_permutex2var_ps(lo, even, hi),
                    _mm512_permutex2var_ps(lo, odd, hi),
                )
            };
            let (p00, p01) = pairs(i);
            let (p10, p11) = pairs(iw);
            let top = _mm512_add_ps(p00, _mm512_mul_ps(fx, _mm512_sub_ps(p01, p00)));
            let bot = _mm512_add_ps(p10, _mm512_mul_ps(fx, _mm512_sub_ps(p11, p10)));
            let v = _mm512_add_ps(top, _mm512_mul_ps(fy, _mm512_sub_ps(bot, top)));
            _mm512_storeu_ps(row.as_mut_ptr().add(c), v);
            c += 16;
        }
        sample_row_from(data, w, [rx, ry], g.du, c, row);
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
    fn tiny_images_and_far_away_shapes_give_finite_features() {
        let hog = ShapeIndexedHog::new(HogParams::new().check().unwrap(), &square()).unwrap();
        let mut out = vec![0.0; hog.dim()];
        for (w, h) in [(1, 1), (1, 5), (3, 2)] {
            let data = (0..w * h).map(|i| i as f32 * 0.1).collect();
            let img = PreparedImage::from_gray(w, h, data).unwrap();
            let shape = square().transformed(&Similarity2::from_parts(50.0, 0.3, -500.0, 9e3));
            hog.extract(&img, &shape, &mut out).unwrap();
            assert!(out.iter().all(|v| v.is_finite()));
        }
    }

    #[test]
    fn one_scratch_serves_extractors_of_different_sizes() {
        let data: Vec<f32> = (0..90 * 70).map(|i| ((i * 37) % 101) as f32 / 101.0).collect();
        let img = PreparedImage::from_gray(90, 70, data).unwrap();
        let shape = square().transformed(&Similarity2::from_parts(40.0, 0.2, 25.0, 15.0));
        let small = ShapeIndexedHog::new(HogParams::new().check().unwrap(), &square()).unwrap();
        let large = ShapeIndexedHog::new(
            HogParams::new().patch_size(32).cell_size(4).check().unwrap(),
            &square(),
        )
        .unwrap();
        let mut scratch = FeatureScratch::new();
        for hog in [&small, &large, &small] {
            let mut shared = vec![0.0; hog.dim()];
            let mut fresh = vec![0.0; hog.dim()];
            hog.extract_with(&mut scratch, &img, &shape, &mut shared).unwrap();
            hog.extract_with(&mut FeatureScratch::new(), &img, &shape, &mut fresh)
                .unwrap();
            assert_eq!(shared, fresh);
            assert!(shared.iter().any(|&v| v > 0.0));
        }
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
