//! The fitted cascade of a (G)SDM detector: per stage an optional feature basis, the descent
//! domain rule and one linear descent map per domain (plus the stage's global map).
//!
//! A stage maps the feature residual `dphi = phi_mean* - phi_k` to a shape increment in the
//! mean-shape (canonical) frame, `dx = R_d dphi + b_d` (thesis Eq. 3.3), where `d` is the
//! descent domain chosen from features alone. The increment is mapped back to the image with
//! the inverse of the similarity the feature extractor returned.

use crate::features::HogParams;
use crate::model::file::{ModelFile, ModelFileWriter};
use crate::scheme::LandmarkScheme;
use crate::shape::{BBox, Shape, Similarity2};
use crate::{Error, Result};
use serde::{Deserialize, Serialize};
use std::path::Path;

/// `y = W x + b`; `w` is row-major `d_out x d_in` so each output is one contiguous dot product.
#[derive(Clone, Debug, PartialEq)]
pub struct LinearMap {
    pub d_in: usize,
    pub d_out: usize,
    pub w: Vec<f32>,
    pub b: Vec<f32>,
}

impl LinearMap {
    pub fn new(d_in: usize, d_out: usize, w: Vec<f32>, b: Vec<f32>) -> Result<Self> {
        if w.len() != d_in * d_out {
            return Err(Error::Dimension {
                context: "linear map weights".into(),
                expected: d_in * d_out,
                got: w.len(),
            });
        }
        if b.len() != d_out {
            return Err(Error::Dimension {
                context: "linear map bias".into(),
                expected: d_out,
                got: b.len(),
            });
        }
        Ok(LinearMap { d_in, d_out, w, b })
    }

    /// `out = W x + b`.
    pub fn apply(&self, x: &[f32], out: &mut [f32]) {
        debug_assert_eq!(x.len(), self.d_in);
        debug_assert_eq!(out.len(), self.d_out);
        for ((o, row), bias) in out.iter_mut().zip(self.w.chunks_exact(self.d_in)).zip(&self.b) {
            *o = bias + dot(row, x);
        }
    }
}

/// A dot product written in eight independent lanes so the compiler vectorises it.
pub fn dot(a: &[f32], b: &[f32]) -> f32 {
    let mut acc = [0.0f32; 8];
    let (ca, cb) = (a.chunks_exact(8), b.chunks_exact(8));
    let (ra, rb) = (ca.remainder(), cb.remainder());
    for (x, y) in ca.zip(cb) {
        for k in 0..8 {
            acc[k] += x[k] * y[k];
        }
    }
    let tail: f32 = ra.iter().zip(rb).map(|(x, y)| x * y).sum();
    acc.iter().sum::<f32>() + tail
}

/// Rows of a linear projection without offset (a PCA basis applied to a feature difference, whose
/// mean cancels).
#[derive(Clone, Debug, PartialEq)]
pub struct Projection {
    pub d_in: usize,
    pub rows: usize,
    /// Row-major `rows x d_in`.
    pub basis: Vec<f32>,
}

impl Projection {
    pub fn apply(&self, x: &[f32], out: &mut [f32]) {
        for (o, row) in out.iter_mut().zip(self.basis.chunks_exact(self.d_in)) {
            *o = dot(row, x);
        }
    }
}

/// A [`Projection`] whose weights are all exactly representable in f16 (as in every model file
/// written without `full_precision`), kept in f16: the projection streams its whole basis for
/// every face and stage, so halving the bytes read nearly halves its time. f16 -> f32 is exact
/// and the products are summed in the same lanes and order as [`dot`], so the result equals
/// [`Projection::apply`] on the expanded weights.
#[derive(Clone, Debug, PartialEq)]
pub struct HalfProjection {
    d_in: usize,
    rows: usize,
    /// Row-major `rows x d_in` f16 bit patterns.
    bits: Vec<u16>,
}

impl HalfProjection {
    /// `None` when some weight is not an f16 value (a full-precision or freshly trained basis).
    pub fn from_projection(p: &Projection) -> Option<Self> {
        if p.basis.len() != p.rows * p.d_in {
            return None;
        }
        let mut bits = Vec::with_capacity(p.basis.len());
        for &v in &p.basis {
            let h = half::f16::from_f32(v);
            // NaN never compares equal, so a NaN weight keeps the f32 path (and its NaNs).
            if h.to_f32() != v {
                return None;
            }
            bits.push(h.to_bits());
        }
        Some(HalfProjection {
            d_in: p.d_in,
            rows: p.rows,
            bits,
        })
    }

    pub fn d_in(&self) -> usize {
        self.d_in
    }

    pub fn rows(&self) -> usize {
        self.rows
    }

    /// `out = B x`, with F16C conversion where the CPU has it.
    pub fn apply(&self, x: &[f32], out: &mut [f32]) {
        debug_assert_eq!(x.len(), self.d_in);
        debug_assert_eq!(out.len(), self.rows);
        #[cfg(target_arch = "x86_64")]
        if crate::features::simd_active()
            && std::arch::is_x86_feature_detected!("avx")
            && std::arch::is_x86_feature_detected!("f16c")
        {
            // SAFETY: the CPU has just been checked for both features `apply_f16c` enables.
            unsafe { self.apply_f16c(x, out) };
            return;
        }
        self.apply_portable(x, out)
    }

    /// The fallback for CPUs without F16C (public so tests can compare both paths).
    pub fn apply_portable(&self, x: &[f32], out: &mut [f32]) {
        let n = x.len().min(self.d_in);
        for (o, row) in out.iter_mut().zip(self.bits.chunks_exact(self.d_in.max(1))) {
            let mut acc = [0.0f32; 8];
            let (cw, cx) = (row[..n].chunks_exact(8), x[..n].chunks_exact(8));
            let (rw, rx) = (cw.remainder(), cx.remainder());
            for (w, v) in cw.zip(cx) {
                for k in 0..8 {
                    acc[k] += half::f16::from_bits(w[k]).to_f32() * v[k];
                }
            }
            *o = finish_dot(&acc, rw, rx);
        }
    }

    /// Eight rows at a time so each load of `x` serves eight weight streams; lane `k` of a row's
    /// accumulator is `acc[k]` of [`dot`].
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx,f16c")]
    unsafe fn apply_f16c(&self, x: &[f32], out: &mut [f32]) {
        use std::arch::x86_64::*;
        const GROUP: usize = 8;
        let d = self.d_in.min(x.len());
        let chunks = d / 8;
        let rows = self.rows.min(out.len());
        let row_ptr = |r: usize| self.bits.as_ptr().add(r * self.d_in);
        let finish = |r: usize, acc: __m256, out: &mut [f32]| {
            let mut lanes = [0.0f32; 8];
            _mm256_storeu_ps(lanes.as_mut_ptr(), acc);
            let row = &self.bits[r * self.d_in..(r + 1) * self.d_in];
            out[r] = finish_dot(&lanes, &row[chunks * 8..d], &x[chunks * 8..d]);
        };
        let mut r = 0;
        while r + GROUP <= rows {
            let mut acc = [_mm256_setzero_ps(); GROUP];
            let base: [*const u16; GROUP] = std::array::from_fn(|g| row_ptr(r + g));
            for c in 0..chunks {
                // SAFETY: c * 8 + 8 <= d <= d_in and rows r..r + GROUP exist, so every read
                // stays inside `x` and `bits`.
                let v = _mm256_loadu_ps(x.as_ptr().add(c * 8));
                for g in 0..GROUP {
                    let h = _mm_loadu_si128(base[g].add(c * 8) as *const __m128i);
                    acc[g] = _mm256_add_ps(acc[g], _mm256_mul_ps(_mm256_cvtph_ps(h), v));
                }
            }
            for (g, a) in acc.iter().enumerate() {
                finish(r + g, *a, out);
            }
            r += GROUP;
        }
        while r < rows {
            let mut acc = _mm256_setzero_ps();
            let base = row_ptr(r);
            for c in 0..chunks {
                // SAFETY: as above, for the single row r < rows.
                let v = _mm256_loadu_ps(x.as_ptr().add(c * 8));
                let h = _mm_loadu_si128(base.add(c * 8) as *const __m128i);
                acc = _mm256_add_ps(acc, _mm256_mul_ps(_mm256_cvtph_ps(h), v));
            }
            finish(r, acc, out);
            r += 1;
        }
    }
}

/// The end of [`dot`]: the eight lanes summed in order, plus the ragged tail.
#[inline(always)]
fn finish_dot(acc: &[f32; 8], tail_w: &[u16], tail_x: &[f32]) -> f32 {
    let tail: f32 = tail_w
        .iter()
        .zip(tail_x)
        .map(|(w, v)| half::f16::from_bits(*w).to_f32() * v)
        .sum();
    acc.iter().sum::<f32>() + tail
}

/// How a stage picks the descent domain of a sample from its features.
#[derive(Clone, Debug, PartialEq)]
pub enum DomainRule {
    /// Plain SDM: one domain.
    Single,
    /// GSDM-SC (thesis Sec. 3.1.1): the domain is the hyperoctant of `u = P z`, where
    /// `z = (dphi - mean) * inv_std` is the normalised feature residual; bit `j` is `u_j > 0`.
    SignCorrelation {
        mean: Vec<f32>,
        inv_std: Vec<f32>,
        /// Row-major `r x dim(dphi)`.
        p: Vec<f32>,
        r: usize,
    },
    /// GSDM-PCA (Xiong and De la Torre 2015): two bits from the signs of the shape increment on
    /// the first two principal components of `dx` and one from `dphi` on its first component.
    /// At detection time the true `dx` is unknown, so the stage's global map predicts it.
    Pca {
        shape_mean: Vec<f32>,
        /// Row-major `2 x dim(dx)`.
        shape_pcs: Vec<f32>,
        feature_mean: Vec<f32>,
        feature_pc: Vec<f32>,
    },
}

impl DomainRule {
    pub fn domain_count(&self) -> usize {
        match self {
            DomainRule::Single => 1,
            DomainRule::SignCorrelation { r, .. } => 1 << r,
            DomainRule::Pca { .. } => 8,
        }
    }

    pub fn kind(&self) -> &'static str {
        match self {
            DomainRule::Single => "none",
            DomainRule::SignCorrelation { .. } => "sign-correlation",
            DomainRule::Pca { .. } => "pca",
        }
    }

    /// Whether the rule needs the global map's prediction of `dx`.
    pub fn needs_shape_estimate(&self) -> bool {
        matches!(self, DomainRule::Pca { .. })
    }

    /// The domain of a sample from its feature residual and (for the PCA rule) an estimate of
    /// its shape increment in the canonical frame.
    pub fn domain_of(&self, dphi: &[f32], dx_estimate: &[f32]) -> usize {
        match self {
            DomainRule::Single => 0,
            DomainRule::SignCorrelation { mean, inv_std, p, r } => {
                let m = mean.len();
                let mut d = 0;
                for j in 0..*r {
                    let row = &p[j * m..(j + 1) * m];
                    let u: f32 = row
                        .iter()
                        .zip(dphi.iter().zip(mean.iter().zip(inv_std)))
                        .map(|(pj, (x, (mu, is)))| pj * (x - mu) * is)
                        .sum();
                    if u > 0.0 {
                        d |= 1 << j;
                    }
                }
                d
            }
            DomainRule::Pca {
                shape_mean,
                shape_pcs,
                feature_mean,
                feature_pc,
            } => {
                let n = shape_mean.len();
                let centred = |x: &[f32], mu: &[f32], pc: &[f32]| -> f32 {
                    x.iter().zip(mu).zip(pc).map(|((a, m), c)| (a - m) * c).sum()
                };
                let mut d = 0;
                for j in 0..2 {
                    if centred(dx_estimate, shape_mean, &shape_pcs[j * n..(j + 1) * n]) > 0.0 {
                        d |= 1 << j;
                    }
                }
                if centred(dphi, feature_mean, feature_pc) > 0.0 {
                    d |= 1 << 2;
                }
                d
            }
        }
    }
}

/// One cascade stage.
#[derive(Clone, Debug, PartialEq)]
pub struct CascadeStage {
    /// Reduces the raw feature residual before the rule and the maps (shared per-stage basis).
    pub projection: Option<Projection>,
    pub rule: DomainRule,
    /// Trained on all samples of the stage; used for empty or tiny domains.
    pub global: LinearMap,
    /// One map per domain; `None` where the domain fell back to `global`.
    pub domains: Vec<Option<LinearMap>>,
}

/// Scratch buffers for applying stages without allocating per face.
#[derive(Clone, Debug, Default)]
pub struct StageScratch {
    dphi: Vec<f32>,
    reduced: Vec<f32>,
    estimate: Vec<f32>,
    pub dx: Vec<f32>,
}

impl CascadeStage {
    /// Dimension of the residual the rule and the maps act on.
    pub fn reduced_dim(&self) -> usize {
        self.global.d_in
    }

    /// The residual the rule and the maps see: the raw one through the stage basis, if any.
    pub fn reduce(&self, dphi: &[f32], out: &mut Vec<f32>) {
        match &self.projection {
            Some(p) => {
                out.resize(p.rows, 0.0);
                p.apply(dphi, out);
            }
            None => {
                out.clear();
                out.extend_from_slice(dphi);
            }
        }
    }

    /// The descent domain of a reduced residual `z`.
    pub fn domain_reduced(&self, z: &[f32], estimate: &mut Vec<f32>) -> usize {
        if self.rule.needs_shape_estimate() {
            estimate.resize(self.global.d_out, 0.0);
            self.global.apply(z, estimate);
        }
        self.rule.domain_of(z, estimate)
    }

    /// The map used for domain `d` (the global one where the domain fell back).
    pub fn map_of(&self, d: usize) -> &LinearMap {
        self.domains
            .get(d)
            .and_then(|m| m.as_ref())
            .unwrap_or(&self.global)
    }

    /// The canonical-frame increment of a reduced residual into `dx`; returns the domain used.
    pub fn increment_reduced(&self, z: &[f32], dx: &mut Vec<f32>, estimate: &mut Vec<f32>) -> usize {
        let d = self.domain_reduced(z, estimate);
        let map = self.map_of(d);
        dx.resize(map.d_out, 0.0);
        map.apply(z, dx);
        d
    }

    /// `shape += T^-1 (R_d (phi_star - phi) + b_d)`, where `to_canonical` maps the image to the
    /// mean-shape frame. Returns the domain used.
    pub fn update(
        &self,
        phi: &[f32],
        phi_star: &[f32],
        to_canonical: &Similarity2,
        shape: &mut Shape,
        scratch: &mut StageScratch,
    ) -> usize {
        scratch.dphi.clear();
        scratch.dphi.extend(phi_star.iter().zip(phi).map(|(a, b)| a - b));
        let mut z = std::mem::take(&mut scratch.reduced);
        self.reduce(&scratch.dphi, &mut z);
        let d = self.increment_reduced(&z, &mut scratch.dx, &mut scratch.estimate);
        scratch.reduced = z;
        apply_canonical_increment(shape, &scratch.dx, to_canonical);
        d
    }
}

/// Adds a canonical-frame increment to an image-frame shape.
pub fn apply_canonical_increment(shape: &mut Shape, dx: &[f32], to_canonical: &Similarity2) {
    let back = to_canonical.inverse();
    for (p, d) in shape.as_flat_mut().chunks_exact_mut(2).zip(dx.chunks_exact(2)) {
        let v = back.apply_linear([d[0], d[1]]);
        p[0] += v[0];
        p[1] += v[1];
    }
}

/// The regression part of a detector: the stages and the mean ground-truth feature.
#[derive(Clone, Debug, PartialEq)]
pub struct Cascade {
    /// `phi_mean*`, the mean feature at the ground-truth shapes (thesis Eq. 3.3).
    pub phi_star: Vec<f32>,
    pub stages: Vec<CascadeStage>,
}

/// Per-domain bookkeeping kept with the model, for reports.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct StageSummary {
    pub domain_sizes: Vec<usize>,
    pub fallback: Vec<bool>,
    pub canonical_correlations: Vec<f64>,
    pub train_nme_mean: f64,
    pub train_nme_median: f64,
    pub train_nme_std: f64,
    pub seconds: f64,
}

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

/// A fitted (G)SDM landmark detector: everything inference needs.
#[derive(Clone, Debug, PartialEq)]
pub struct CascadeModel {
    /// "sdm", "gsdm-pca" or "gsdm-sc".
    pub kind: String,
    pub scheme: LandmarkScheme,
    /// The mean training shape in the box frame (`train::perturb::box_frame`): the initial shape.
    pub mean_in_box: Shape,
    pub hog: HogParams,
    pub crop: FaceCrop,
    pub cascade: Cascade,
    /// Resolved training config, data summary and per-stage training logs.
    pub info: serde_json::Value,
}

/// One named array of a model file, f16-eligible or kept in f32.
#[derive(Clone, Debug, PartialEq)]
pub struct NamedArray {
    pub name: String,
    pub shape: Vec<usize>,
    pub data: Vec<f32>,
    /// Large weight arrays, stored in f16 unless f32 is asked for.
    pub compressible: bool,
}

/// The layout header of a cascade in the model file's metadata.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CascadeLayout {
    pub scheme: LandmarkScheme,
    pub hog: HogParams,
    pub crop: FaceCrop,
    pub stages: Vec<StageLayout>,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StageLayout {
    /// "none", "pca" or "sign-correlation".
    pub rule: String,
    pub components: usize,
    pub projected: bool,
    /// Which domains have their own map.
    pub domains: Vec<bool>,
}

impl CascadeModel {
    /// The layout header and the arrays, in a fixed order (see `from_parts`).
    pub fn to_parts(&self) -> (CascadeLayout, Vec<NamedArray>) {
        let mut arrays = vec![];
        let mut push = |name: String, shape: Vec<usize>, data: &[f32], compressible: bool| {
            arrays.push(NamedArray {
                name,
                shape,
                data: data.to_vec(),
                compressible,
            })
        };
        push(
            "mean_in_box".into(),
            vec![self.mean_in_box.len(), 2],
            self.mean_in_box.as_flat(),
            false,
        );
        push(
            "phi_star".into(),
            vec![self.cascade.phi_star.len()],
            &self.cascade.phi_star,
            false,
        );
        let mut stages = vec![];
        for (k, st) in self.cascade.stages.iter().enumerate() {
            let pre = format!("stage{k}");
            if let Some(p) = &st.projection {
                push(format!("{pre}.basis"), vec![p.rows, p.d_in], &p.basis, true);
            }
            let mut map = |name: String, m: &LinearMap| {
                push(format!("{name}.w"), vec![m.d_out, m.d_in], &m.w, true);
                push(format!("{name}.b"), vec![m.d_out], &m.b, false);
            };
            map(format!("{pre}.global"), &st.global);
            for (d, m) in st.domains.iter().enumerate() {
                if let Some(m) = m {
                    map(format!("{pre}.domain{d}"), m);
                }
            }
            let components = match &st.rule {
                DomainRule::Single => 0,
                DomainRule::SignCorrelation { mean, inv_std, p, r } => {
                    push(format!("{pre}.sc.mean"), vec![mean.len()], mean, false);
                    push(format!("{pre}.sc.inv_std"), vec![inv_std.len()], inv_std, false);
                    push(format!("{pre}.sc.p"), vec![*r, mean.len()], p, false);
                    *r
                }
                DomainRule::Pca {
                    shape_mean,
                    shape_pcs,
                    feature_mean,
                    feature_pc,
                } => {
                    push(
                        format!("{pre}.pca.shape_mean"),
                        vec![shape_mean.len()],
                        shape_mean,
                        false,
                    );
                    push(
                        format!("{pre}.pca.shape_pcs"),
                        vec![2, shape_mean.len()],
                        shape_pcs,
                        false,
                    );
                    push(
                        format!("{pre}.pca.feature_mean"),
                        vec![feature_mean.len()],
                        feature_mean,
                        false,
                    );
                    push(
                        format!("{pre}.pca.feature_pc"),
                        vec![feature_pc.len()],
                        feature_pc,
                        false,
                    );
                    3
                }
            };
            stages.push(StageLayout {
                rule: st.rule.kind().into(),
                components,
                projected: st.projection.is_some(),
                domains: st.domains.iter().map(|m| m.is_some()).collect(),
            });
        }
        let layout = CascadeLayout {
            scheme: self.scheme.clone(),
            hog: self.hog.clone(),
            crop: self.crop,
            stages,
        };
        (layout, arrays)
    }

    /// Rebuilds a model from its layout and an array lookup (`get(name)` -> shape, values).
    pub fn from_parts(
        kind: &str,
        layout: CascadeLayout,
        info: serde_json::Value,
        mut get: impl FnMut(&str) -> Result<(Vec<usize>, Vec<f32>)>,
    ) -> Result<CascadeModel> {
        layout.scheme.check()?;
        let mut vector = |name: &str, len: Option<usize>| -> Result<Vec<f32>> {
            let (_, v) = get(name)?;
            if let Some(l) = len {
                if v.len() != l {
                    return Err(Error::Dimension {
                        context: format!("model array `{name}`"),
                        expected: l,
                        got: v.len(),
                    });
                }
            }
            Ok(v)
        };
        let n = 2 * layout.scheme.n_points;
        let mean = vector("mean_in_box", Some(n))?;
        let phi_star = vector("phi_star", None)?;
        let d = phi_star.len();
        let mut stages = vec![];
        for (k, sl) in layout.stages.iter().enumerate() {
            let pre = format!("stage{k}");
            let projection = if sl.projected {
                let basis = vector(&format!("{pre}.basis"), None)?;
                let rows = basis.len() / d.max(1);
                if rows * d != basis.len() {
                    return Err(Error::Dimension {
                        context: format!("model array `{pre}.basis`"),
                        expected: d,
                        got: basis.len(),
                    });
                }
                Some(Projection { d_in: d, rows, basis })
            } else {
                None
            };
            let m = projection.as_ref().map_or(d, |p| p.rows);
            let mut map = |name: String| -> Result<LinearMap> {
                let w = vector(&format!("{name}.w"), Some(n * m))?;
                let b = vector(&format!("{name}.b"), Some(n))?;
                LinearMap::new(m, n, w, b)
            };
            let global = map(format!("{pre}.global"))?;
            let mut domains = vec![];
            for (dd, &has) in sl.domains.iter().enumerate() {
                domains.push(if has {
                    Some(map(format!("{pre}.domain{dd}"))?)
                } else {
                    None
                });
            }
            let rule = match sl.rule.as_str() {
                "none" => DomainRule::Single,
                "sign-correlation" => {
                    let r = sl.components;
                    DomainRule::SignCorrelation {
                        mean: vector(&format!("{pre}.sc.mean"), Some(m))?,
                        inv_std: vector(&format!("{pre}.sc.inv_std"), Some(m))?,
                        p: vector(&format!("{pre}.sc.p"), Some(r * m))?,
                        r,
                    }
                }
                "pca" => DomainRule::Pca {
                    shape_mean: vector(&format!("{pre}.pca.shape_mean"), Some(n))?,
                    shape_pcs: vector(&format!("{pre}.pca.shape_pcs"), Some(2 * n))?,
                    feature_mean: vector(&format!("{pre}.pca.feature_mean"), Some(m))?,
                    feature_pc: vector(&format!("{pre}.pca.feature_pc"), Some(m))?,
                },
                other => {
                    return Err(Error::invalid(
                        "stage rule",
                        other,
                        "expected none, pca or sign-correlation",
                    ));
                }
            };
            if domains.len() != rule.domain_count() {
                return Err(Error::Dimension {
                    context: format!("{pre} domains"),
                    expected: rule.domain_count(),
                    got: domains.len(),
                });
            }
            stages.push(CascadeStage {
                projection,
                rule,
                global,
                domains,
            });
        }
        let mean_in_box =
            Shape::from_flat(mean).ok_or_else(|| Error::invalid("mean_in_box", "odd", "coordinates"))?;
        Ok(CascadeModel {
            kind: kind.to_string(),
            scheme: layout.scheme,
            mean_in_box,
            hog: layout.hog,
            crop: layout.crop,
            cascade: Cascade { phi_star, stages },
            info,
        })
    }
}

/// Writes a model through the model-file container: metadata `{"layout": ..., "info": ...}`,
/// weight arrays in f16 unless `full_precision`, small vectors always f32. Returns the bytes.
pub fn write_model(model: &CascadeModel, path: &Path, full_precision: bool) -> Result<u64> {
    let (layout, arrays) = model.to_parts();
    let layout_json = serde_json::to_value(&layout).map_err(|e| Error::ModelFile {
        path: path.to_path_buf(),
        msg: format!("layout: {e}"),
    })?;
    let meta = serde_json::json!({ "layout": layout_json, "info": model.info });
    let mut w = ModelFileWriter::new(&model.kind, meta);
    for a in &arrays {
        if a.compressible && !full_precision {
            w.add_f16(&a.name, &a.shape, &a.data)?;
        } else {
            w.add_f32(&a.name, &a.shape, &a.data)?;
        }
    }
    let bytes = w.to_bytes()?;
    w.write(path)?;
    Ok(bytes.len() as u64)
}

/// The kinds of cascade model files.
pub const CASCADE_KINDS: [&str; 3] = ["sdm", "gsdm-pca", "gsdm-sc"];

/// Reads a model written by [`write_model`].
pub fn read_model(path: &Path) -> Result<CascadeModel> {
    let file = ModelFile::read(path)?;
    if !CASCADE_KINDS.contains(&file.kind()) {
        return Err(Error::ModelFile {
            path: path.to_path_buf(),
            msg: format!(
                "kind `{}` is not a landmark cascade (expected one of {CASCADE_KINDS:?})",
                file.kind()
            ),
        });
    }
    let meta = file.metadata();
    let layout: CascadeLayout = serde_json::from_value(meta.get("layout").cloned().unwrap_or_default())
        .map_err(|e| Error::ModelFile {
            path: path.to_path_buf(),
            msg: format!("metadata key `layout`: {e}"),
        })?;
    let info = meta.get("info").cloned().unwrap_or_default();
    CascadeModel::from_parts(file.kind(), layout, info, |name| file.array_f32(name))
        .map_err(|e| match e {
            Error::ModelFile { .. } => e,
            other => Error::ModelFile {
                path: path.to_path_buf(),
                msg: other.to_string(),
            },
        })
        .and_then(|model| super::validate::validated(&file, model))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn linear_map_matches_hand_product() {
        let m = LinearMap::new(3, 2, vec![1.0, 2.0, 3.0, -1.0, 0.5, 0.0], vec![0.5, -2.0]).unwrap();
        let mut out = [0.0; 2];
        m.apply(&[1.0, -1.0, 2.0], &mut out);
        assert_eq!(out, [0.5 + 1.0 - 2.0 + 6.0, -2.0 - 1.0 - 0.5]);
        assert!(LinearMap::new(3, 2, vec![0.0; 5], vec![0.0; 2]).is_err());
    }

    #[test]
    fn dot_matches_naive_sum_for_ragged_lengths() {
        for n in [0, 1, 7, 8, 9, 33] {
            let a: Vec<f32> = (0..n).map(|i| i as f32 * 0.5 - 3.0).collect();
            let b: Vec<f32> = (0..n).map(|i| (i as f32).sin()).collect();
            let naive: f32 = a.iter().zip(&b).map(|(x, y)| x * y).sum();
            assert!((dot(&a, &b) - naive).abs() < 1e-4);
        }
    }

    #[test]
    fn sign_correlation_rule_sets_one_bit_per_component() {
        let rule = DomainRule::SignCorrelation {
            mean: vec![1.0, 0.0],
            inv_std: vec![1.0, 2.0],
            p: vec![1.0, 0.0, 0.0, -1.0],
            r: 2,
        };
        assert_eq!(rule.domain_count(), 4);
        assert_eq!(rule.domain_of(&[2.0, 1.0], &[]), 0b01);
        assert_eq!(rule.domain_of(&[0.0, -1.0], &[]), 0b10);
        assert_eq!(rule.domain_of(&[3.0, -1.0], &[]), 0b11);
    }

    #[test]
    fn canonical_increment_is_mapped_back_through_the_inverse_similarity() {
        let t = Similarity2::from_parts(0.5, 0.3, 4.0, -2.0);
        let mut s = Shape::from_points(&[[10.0, 20.0]]);
        apply_canonical_increment(&mut s, &[1.0, 0.0], &t);
        let v = t.inverse().apply_linear([1.0, 0.0]);
        assert!((s.point(0)[0] - 10.0 - v[0]).abs() < 1e-5);
        assert!((s.point(0)[1] - 20.0 - v[1]).abs() < 1e-5);
        // A canonical unit step is 1/scale pixels in the image.
        assert!((v[0].hypot(v[1]) - 2.0).abs() < 1e-5);
    }
}
