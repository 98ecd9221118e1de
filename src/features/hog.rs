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
    axis: Vec<AxisSplit>,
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
            .collect();
        PatchHog {
            patch_size: p.patch_size,
            n_bins: p.n_bins,
            cells,
            block: p.block_size,
            blocks: spec.blocks_per_side,
            clip: p.clip,
            axis,
        }
    }

    /// Values in a sampled patch: `(patch_size + 2)^2`, row-major, with a one-sample border.
    pub fn sampled_len(&self) -> usize {
        (self.patch_size + 2) * (self.patch_size + 2)
    }

    /// Values in the cell histogram scratch: `cells^2 * n_bins`.
    pub fn hist_len(&self) -> usize {
        self.cells * self.cells * self.n_bins
    }

    /// Values written per patch: `blocks^2 * block^2 * n_bins`.
    pub fn out_len(&self) -> usize {
        self.blocks * self.blocks * self.block * self.block * self.n_bins
    }

    /// The descriptor of one sampled patch. `patch` has [`sampled_len`](Self::sampled_len)
    /// values, `hist` at least [`hist_len`](Self::hist_len), `out` exactly
    /// [`out_len`](Self::out_len); block `(bx, by)` is written at `(by * blocks + bx) *
    /// block_len`, its cells row-major, each cell's bins in order.
    pub fn describe(&self, patch: &[f32], hist: &mut [f32], out: &mut [f32]) {
        let n = self.n_bins;
        let s = self.patch_size + 2;
        let hist = &mut hist[..self.hist_len()];
        hist.fill(0.0);
        let bins_per_radian = n as f32 / PI;
        for (v, ay) in self.axis.iter().enumerate() {
            let row = (v + 1) * s + 1;
            let above = &patch[row - s..row - s + self.patch_size];
            let below = &patch[row + s..row + s + self.patch_size];
            let centre = &patch[row - 1..row + self.patch_size + 1];
            for (u, ax) in self.axis.iter().enumerate() {
                let gx = centre[u + 2] - centre[u];
                let gy = below[u] - above[u];
                let mag = (gx * gx + gy * gy).sqrt();
                if mag == 0.0 {
                    continue;
                }
                // Bin k is centred at (k + 0.5) * pi / n; orientations wrap at pi.
                let b = unsigned_orientation(gx, gy) * bins_per_radian - 0.5;
                let lo = b.floor();
                let t = b - lo;
                let b0 = if lo < 0.0 { n - 1 } else { (lo as usize).min(n - 1) };
                let b1 = if b0 + 1 == n { 0 } else { b0 + 1 };
                let (m0, m1) = (mag * (1.0 - t), mag * t);
                for (cy, wy) in [(ay.c0, ay.w0), (ay.c1, ay.w1)] {
                    for (cx, wx) in [(ax.c0, ax.w0), (ax.c1, ax.w1)] {
                        let w = wy * wx;
                        let base = (cy * self.cells + cx) * n;
                        hist[base + b0] += w * m0;
                        hist[base + b1] += w * m1;
                    }
                }
            }
        }
        let block_len = self.block * self.block * n;
        for by in 0..self.blocks {
            for bx in 0..self.blocks {
                let dst = &mut out[(by * self.blocks + bx) * block_len..][..block_len];
                for dy in 0..self.block {
                    for dx in 0..self.block {
                        let src = ((by + dy) * self.cells + bx + dx) * n;
                        dst[(dy * self.block + dx) * n..][..n].copy_from_slice(&hist[src..src + n]);
                    }
                }
                l2_hys(dst, self.clip);
            }
        }
    }
}

/// L2 normalise, clip at `clip`, renormalise (Dalal & Triggs' L2-Hys).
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

/// Gradient orientation folded to [0, pi] (a gradient and its negation share a bin).
#[inline]
pub fn unsigned_orientation(gx: f32, gy: f32) -> f32 {
    let (x, y) = if gy < 0.0 { (-gx, -gy) } else { (gx, gy) };
    let ax = x.abs();
    let (num, den, steep) = if y > ax { (ax, y, true) } else { (y, ax, false) };
    if den == 0.0 {
        return 0.0;
    }
    let mut a = atan_unit(num / den);
    if steep {
        a = FRAC_PI_2 - a;
    }
    if x < 0.0 {
        a = PI - a;
    }
    a
}

/// arctan on [0, 1]: reduced to |w| <= tan(pi/8) by atan z = pi/4 + atan((z - 1)/(z + 1)), then
/// the odd Taylor series to w^13 (truncation error < 2e-7 rad), a few times cheaper than
/// `atan2` and far below the bin width.
#[inline]
fn atan_unit(z: f32) -> f32 {
    const TAN_PI_8: f32 = 0.414_213_57;
    let (w, base) = if z > TAN_PI_8 {
        ((z - 1.0) / (z + 1.0), FRAC_PI_4)
    } else {
        (z, 0.0)
    };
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
        for a in &k.axis {
            assert!(a.w0 + a.w1 <= 1.0 + 1e-6);
        }
        // Pixels between the two cell centres (4..12 for 8-sample cells) split fully.
        for a in &k.axis[4..12] {
            assert!((a.w0 + a.w1 - 1.0).abs() < 1e-6);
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
        let mut hist = vec![0.0; k.hist_len()];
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
