//! The HOG kernel on one sampled patch (Dalal & Triggs 2005): central-difference gradients,
//! unsigned orientations soft-binned (linear in orientation, optionally bilinear in space) into
//! cells, then L2-Hys normalisation of every block of cells.

use super::params::HogSpec;
use std::f32::consts::{FRAC_PI_2, FRAC_PI_4, PI};

/// Regularises the block norm so a nearly flat block does not divide by zero.
const NORM_EPS: f32 = 1e-3;

/// How one patch row (or column) index spreads over cells: two cells and their weights.
/// A weight is zero where its cell falls outside the patch.
#[derive(Clone, Copy, Debug, PartialEq)]
struct AxisSplit {
    c0: usize,
    w0: f32,
    c1: usize,
    w1: f32,
}

/// The per-patch HOG computation, with its cell-weight tables precomputed from a spec.
#[derive(Clone, Debug)]
pub struct PatchHog {
    patch_size: usize,
    n_bins: usize,
    cells: usize,
    block: usize,
    blocks: usize,
    clip: f32,
    /// Per cell (row-major): the first pixel of its support in the row-major patch pixels
    /// and the spatial weights of the pixels from there on (whole rows).
    cell_support: Vec<(usize, std::ops::Range<usize>)>,
    cell_weights: Vec<f32>,
}

impl PatchHog {
    pub fn new(spec: &HogSpec) -> Self {
        let p = spec.params();
        let cells = spec.cells_per_side;
        let axis = (0..p.patch_size)
            .map(|u| {
                if !p.spatial_interpolation {
                    let c = u / p.cell_size;
                    return AxisSplit {
                        c0: c,
                        w0: 1.0,
                        c1: c,
                        w1: 0.0,
                    };
                }
                // Position in cell units relative to cell centres (cell c is centred at c).
                let f = (u as f32 + 0.5) / p.cell_size as f32 - 0.5;
                let lo = f.floor();
                let t = f - lo;
                let lo = lo as isize;
                let inside = |c: isize| c >= 0 && (c as usize) < cells;
                let (c0, w0) = if inside(lo) {
                    (lo as usize, 1.0 - t)
                } else {
                    (0, 0.0)
                };
                let (c1, w1) = if inside(lo + 1) {
                    ((lo + 1) as usize, t)
                } else {
                    (cells - 1, 0.0)
                };
                AxisSplit { c0, w0, c1, w1 }
            })
            .collect::<Vec<AxisSplit>>();
        // The separable weight w(v) w(u) of every pixel in every cell, kept only over the rows
        // where the cell's weight is non-zero.
        let size = p.patch_size;
        let axis_weight = |c: usize, a: &AxisSplit| {
            (if a.c0 == c { a.w0 } else { 0.0 }) + (if a.c1 == c { a.w1 } else { 0.0 })
        };
        let mut cell_support = Vec::with_capacity(cells * cells);
        let mut cell_weights = Vec::new();
        for cy in 0..cells {
            let rows: Vec<usize> = (0..size).filter(|&v| axis_weight(cy, &axis[v]) > 0.0).collect();
            let (r0, r1) = match (rows.first(), rows.last()) {
                (Some(&a), Some(&b)) => (a, b + 1),
                _ => (0, 0),
            };
            for cx in 0..cells {
                let start = cell_weights.len();
                for v in r0..r1 {
                    let wy = axis_weight(cy, &axis[v]);
                    cell_weights.extend(axis.iter().map(|a| wy * axis_weight(cx, a)));
                }
                cell_support.push((r0 * size, start..cell_weights.len()));
            }
        }
        PatchHog {
            patch_size: p.patch_size,
            n_bins: p.n_bins,
            cells,
            block: p.block_size,
            blocks: spec.blocks_per_side,
            clip: p.clip,
            cell_support,
            cell_weights,
        }
    }

    /// Values in a sampled patch: `(patch_size + 2)^2`, row-major, with a one-sample border.
    pub fn sampled_len(&self) -> usize {
        (self.patch_size + 2) * (self.patch_size + 2)
    }

    /// Values in the work buffer [`describe`](Self::describe) needs: per-pixel magnitudes
    /// and bin positions, one bin's row, its column sums per cell row, the cell histograms.
    pub fn work_len(&self) -> usize {
        let p = self.patch_size;
        3 * p * p + self.cells * self.cells * self.n_bins
    }

    /// Values written per patch: `blocks^2 * block^2 * n_bins`.
    pub fn out_len(&self) -> usize {
        self.blocks * self.blocks * self.block * self.block * self.n_bins
    }

    /// The descriptor of one sampled patch. `patch` has [`sampled_len`](Self::sampled_len)
    /// values, `work` at least [`work_len`](Self::work_len), `out` exactly
    /// [`out_len`](Self::out_len); block `(bx, by)` is written at `(by * blocks + bx) *
    /// block_len`, its cells row-major, each cell's bins in order.
    pub fn describe(&self, patch: &[f32], work: &mut [f32], out: &mut [f32]) {
        #[cfg(target_arch = "x86_64")]
        if super::simd_active() {
            if super::avx512_active() {
                // SAFETY: the CPU has just been checked for the features `describe_avx512`
                // enables.
                return unsafe { self.describe_avx512(patch, work, out) };
            }
            // SAFETY: the CPU has just been checked for the feature `describe_avx2` enables.
            return unsafe { self.describe_avx2(patch, work, out) };
        }
        self.describe_portable(patch, work, out)
    }

    /// The same code compiled for 8-wide vectors (the build targets baseline x86-64).
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    unsafe fn describe_avx2(&self, patch: &[f32], work: &mut [f32], out: &mut [f32]) {
        self.describe_portable(patch, work, out)
    }

    /// The same code again with 16-wide vectors where the compiler finds them: the per-pixel
    /// passes run over whole 16-sample rows. Lane for lane the same operations, so the same
    /// values (the dot products keep their eight partial sums).
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2,avx512f,avx512vl")]
    unsafe fn describe_avx512(&self, patch: &[f32], work: &mut [f32], out: &mut [f32]) {
        self.describe_portable(patch, work, out)
    }

    #[inline(always)]
    fn describe_portable(&self, patch: &[f32], work: &mut [f32], out: &mut [f32]) {
        let (n, size, cells) = (self.n_bins, self.patch_size, self.cells);
        let s = size + 2;
        let (mags, rest) = work.split_at_mut(size * size);
        let (bins, rest) = rest.split_at_mut(size * size);
        let (one_bin, rest) = rest.split_at_mut(size * size);
        let hist = &mut rest[..cells * cells * n];

        // Pass 1, branch-free so it vectorises: gradient magnitude and the orientation in bin
        // units, shifted by +1 so it is >= 0.5 (bin k is centred at (k + 0.5) pi / n).
        let bins_per_radian = n as f32 / PI;
        for v in 0..size {
            let row = (v + 1) * s + 1;
            let above = &patch[row - s..row - s + size];
            let below = &patch[row + s..row + s + size];
            let left = &patch[row - 1..row - 1 + size];
            let right = &patch[row + 1..row + 1 + size];
            let m = &mut mags[v * size..(v + 1) * size];
            let b = &mut bins[v * size..(v + 1) * size];
            let rows = m.iter_mut().zip(b.iter_mut());
            let grads = left.iter().zip(right).zip(above.iter().zip(below));
            for ((m, b), ((l, r), (a, d))) in rows.zip(grads) {
                let (gx, gy) = (r - l, d - a);
                *m = (gx * gx + gy * gy).sqrt();
                *b = unsigned_orientation(gx, gy) * bins_per_radian + 0.5;
            }
        }

        // Pass 2, one bin at a time so every loop runs over many pixels and vectorises (a
        // per-pixel scatter serialises on repeated stores to the same bins): the bin's
        // weighted magnitudes, then one dot product with each cell's spatial weights.
        let nf = n as f32;
        for k in 0..n {
            let centre = k as f32 + 1.0;
            for ((o, m), b) in one_bin.iter_mut().zip(mags.iter()).zip(bins.iter()) {
                // Linear orientation weight by circular distance (in bins) to bin k.
                let d = (b - centre).abs();
                *o = m * (1.0 - d.min(nf - d)).max(0.0);
            }
            for (c, (start, w)) in self.cell_support.iter().enumerate() {
                let weights = &self.cell_weights[w.clone()];
                hist[c * n + k] = dot(weights, &one_bin[*start..*start + weights.len()]);
            }
        }

        let block_len = self.block * self.block * n;
        for by in 0..self.blocks {
            for bx in 0..self.blocks {
                let dst = &mut out[(by * self.blocks + bx) * block_len..][..block_len];
                for dy in 0..self.block {
                    for dx in 0..self.block {
                        let src = ((by + dy) * cells + bx + dx) * n;
                        dst[(dy * self.block + dx) * n..][..n].copy_from_slice(&hist[src..src + n]);
                    }
                }
                l2_hys(dst, self.clip);
            }
        }
    }
}

/// Dot product with eight independent partial sums, so it vectorises (a plain `sum()` is one
/// sequential chain of dependent adds).
#[inline(always)]
fn dot(a: &[f32], b: &[f32]) -> f32 {
    let mut acc = [0.0f32; 8];
    let (ca, cb) = (a.chunks_exact(8), b.chunks_exact(8));
    let tail: f32 = ca
        .remainder()
        .iter()
        .zip(cb.remainder())
        .map(|(x, y)| x * y)
        .sum();
    for (x, y) in ca.zip(cb) {
        for j in 0..8 {
            acc[j] += x[j] * y[j];
        }
    }
    acc.iter().sum::<f32>() + tail
}

/// L2 normalise, clip at `clip`, renormalise (Dalal & Triggs' L2-Hys).
#[inline(always)]
fn l2_hys(v: &mut [f32], clip: f32) {
    let scale = 1.0 / (v.iter().map(|x| x * x).sum::<f32>() + NORM_EPS * NORM_EPS).sqrt();
    for x in v.iter_mut() {
        *x = (*x * scale).min(clip);
    }
    let scale = 1.0 / (v.iter().map(|x| x * x).sum::<f32>() + NORM_EPS * NORM_EPS).sqrt();
    for x in v.iter_mut() {
        *x *= scale;
    }
}

/// Gradient orientation folded to [0, pi] (a gradient and its negation share a bin); written
/// with selects only so the caller's loop vectorises.
#[inline(always)]
pub fn unsigned_orientation(gx: f32, gy: f32) -> f32 {
    let (ax, ay) = (gx.abs(), gy.abs());
    let (lo, hi) = (ax.min(ay), ax.max(ay));
    let a = atan_ratio(lo, hi);
    // atan2(|gy|, |gx|) in [0, pi/2], then into the second quadrant when the signs differ.
    let a = if ay > ax { FRAC_PI_2 - a } else { a };
    if (gx < 0.0) != (gy < 0.0) {
        PI - a
    } else {
        a
    }
}

/// arctan(lo / hi) for 0 <= lo <= hi: reduced to |w| <= tan(pi/8) by atan z = pi/4 + atan((z -
/// 1)/(z + 1)), with w formed as (lo - hi) / (lo + hi) so one division serves both branches,
/// then the odd Taylor series to w^13 (truncation error < 2e-7 rad), a few times cheaper than
/// `atan2` and far below the bin width.
#[inline(always)]
fn atan_ratio(lo: f32, hi: f32) -> f32 {
    const TAN_PI_8: f32 = 0.414_213_57;
    let reduce = lo > TAN_PI_8 * hi;
    let (num, den) = if reduce { (lo - hi, lo + hi) } else { (lo, hi) };
    let w = num / den.max(f32::MIN_POSITIVE);
    let base = if reduce { FRAC_PI_4 } else { 0.0 };
    let w2 = w * w;
    let series = w
        * (1.0
            + w2 * (-1.0 / 3.0
                + w2 * (1.0 / 5.0
                    + w2 * (-1.0 / 7.0 + w2 * (1.0 / 9.0 + w2 * (-1.0 / 11.0 + w2 * (1.0 / 13.0)))))));
    base + series
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::features::HogParams;

    #[test]
    fn orientation_matches_atan2_within_a_micro_radian() {
        let mut worst = 0.0f64;
        for i in 0..3600 {
            let t = i as f64 * std::f64::consts::PI * 2.0 / 3600.0 + 0.0001;
            let (gx, gy) = (t.cos() * 3.0, t.sin() * 3.0);
            let mut want = gy.atan2(gx);
            if want < 0.0 {
                want += std::f64::consts::PI;
            }
            let got = unsigned_orientation(gx as f32, gy as f32) as f64;
            let d = (got - want).abs();
            let d = d.min((d - std::f64::consts::PI).abs());
            worst = worst.max(d);
        }
        assert!(worst < 1e-6, "worst error {worst}");
        assert_eq!(unsigned_orientation(0.0, 0.0), 0.0);
        assert!((unsigned_orientation(0.0, -1.0) - FRAC_PI_2).abs() < 1e-6);
    }

    #[test]
    fn weights_of_each_pixel_sum_to_one_inside_the_cell_grid() {
        let spec = HogParams::new().check().unwrap();
        let k = PatchHog::new(&spec);
        let size = spec.params().patch_size;
        let mut total = vec![0.0f32; size * size];
        for (start, w) in &k.cell_support {
            for (i, wt) in k.cell_weights[w.clone()].iter().enumerate() {
                total[start + i] += wt;
            }
        }
        for v in 0..size {
            for u in 0..size {
                let t = total[v * size + u];
                assert!(t <= 1.0 + 1e-6);
                // Pixels between the outer cell centres (4..12 for 8-sample cells) split fully;
                // the border ones lose the weight of the cells outside the patch.
                if (4..12).contains(&u) && (4..12).contains(&v) {
                    assert!((t - 1.0).abs() < 1e-6, "({u}, {v}): {t}");
                } else {
                    assert!(t < 1.0);
                }
            }
        }
    }

    #[test]
    fn a_vertical_edge_lands_in_the_horizontal_gradient_bins() {
        // Intensity steps along x -> gradient along x -> orientation 0 -> split between the
        // first and last bin (bin centres at +-pi/16 for 8 bins).
        let spec = HogParams::new().scales(vec![1.0]).check().unwrap();
        let k = PatchHog::new(&spec);
        let s = 18;
        let patch: Vec<f32> = (0..s * s).map(|i| if i % s >= 9 { 1.0 } else { 0.0 }).collect();
        let mut hist = vec![0.0; k.work_len()];
        let mut out = vec![0.0; k.out_len()];
        k.describe(&patch, &mut hist, &mut out);
        let norm: f32 = out.iter().map(|v| v * v).sum::<f32>().sqrt();
        assert!((norm - 1.0).abs() < 1e-4);
        for cell in out.chunks(8) {
            for (b, v) in cell.iter().enumerate() {
                if b != 0 && b != 7 {
                    assert_eq!(*v, 0.0);
                }
            }
            assert!((cell[0] - cell[7]).abs() < 1e-6);
        }
    }

    #[test]
    fn l2_hys_clips_then_renormalises() {
        let mut v = vec![10.0, 0.1, 0.1, 0.1];
        l2_hys(&mut v, 0.2);
        let norm: f32 = v.iter().map(|x| x * x).sum::<f32>().sqrt();
        // NORM_EPS keeps the norm a hair below 1 for a block this small.
        assert!((norm - 1.0).abs() < 1e-4);
        // The dominant entry was clipped to 0.2 before renormalising: ratio 20, not 100.
        // (0.1 / |v| = 0.009998 after the first normalisation.)
        assert!((v[0] / v[1] - 20.0).abs() < 0.05, "{v:?}");
    }
}
