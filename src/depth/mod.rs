//! Dynamic depth reconstruction with the tracked face as prior (thesis Sec. 5.3).
//!
//! The video is split into expression clusters ([`cluster`]); per cluster, the frames other than
//! the reference, each with its tracked relative pose refined photometrically ([`align`]), are
//! accumulated into an inverse-depth photometric cost volume ([`cost_volume`],
//! Eq. 5.10), which the TV-Huber energy of Eq. 5.12 regularises ([`tv`]) through the primal-dual
//! scheme of Eq. 5.17-5.21 with a point-wise search for the auxiliary variable ([`search`]). The
//! face prior ([`prior`]) restricts that search around the rendered face (rules 1-3, Eq.
//! 5.14-5.16); without it the same code is generic DTAM (Newcombe et al. 2011). [`solver`] runs
//! the iterations; [`params`] holds the hyperparameters.
//!
//! Every map is a [`Plane`]: row-major `f32`, `width * height` values, pixel `(x, y)` at
//! `y * width + x`. Depth values inside the solver are *normalised inverse depth*: 0 at the far
//! end of the cost volume, 1 at its near end (see [`cost_volume::InverseDepthRange`]).

pub mod align;
pub mod cluster;
pub mod cost_volume;
#[cfg(feature = "gpu")]
pub mod gpu;
pub mod output;
pub mod params;
pub mod prior;
pub mod reconstruct;
pub mod search;
pub mod solver;
pub mod tv;
pub mod video;

pub use cluster::{Cluster, ExpressionClusters};
pub use cost_volume::{CostVolume, InverseDepthRange, RelativePose};
pub use params::{DepthParams, DepthSpec, SearchMode};
pub use prior::FacePrior;
pub use search::PixelRange;
pub use solver::{DepthSolver, SolveResult};

/// A row-major `f32` image.
#[derive(Clone, Debug, PartialEq)]
pub struct Plane {
    pub width: usize,
    pub height: usize,
    pub data: Vec<f32>,
}

impl Plane {
    pub fn new(width: usize, height: usize, value: f32) -> Plane {
        Plane {
            width,
            height,
            data: vec![value; width * height],
        }
    }

    pub fn from_fn(width: usize, height: usize, f: impl Fn(usize, usize) -> f32) -> Plane {
        let mut data = Vec::with_capacity(width * height);
        for y in 0..height {
            for x in 0..width {
                data.push(f(x, y));
            }
        }
        Plane { width, height, data }
    }

    pub fn len(&self) -> usize {
        self.data.len()
    }

    pub fn is_empty(&self) -> bool {
        self.data.is_empty()
    }

    pub fn at(&self, x: usize, y: usize) -> f32 {
        self.data[y * self.width + x]
    }

    /// Bilinear sample at 0-based pixel coordinates; `None` outside the pixel centres' hull.
    pub fn bilinear(&self, x: f32, y: f32) -> Option<f32> {
        if !(x >= 0.0 && y >= 0.0) {
            return None;
        }
        // x, y >= 0: the cast truncates, which is floor (and `floor` is a library call without
        // SSE4.1, a tenth of the cost-volume accumulation)
        let (x0, y0) = (x as usize, y as usize);
        if x0 + 1 >= self.width || y0 + 1 >= self.height {
            return None;
        }
        let (fx, fy) = (x - x0 as f32, y - y0 as f32);
        let i = y0 * self.width + x0;
        let (a, b) = (self.data[i], self.data[i + 1]);
        let (c, d) = (self.data[i + self.width], self.data[i + self.width + 1]);
        let top = a + fx * (b - a);
        let bottom = c + fx * (d - c);
        Some(top + fy * (bottom - top))
    }

    /// Luma in [0, 1] of an RGB image (Rec. 601 weights).
    pub fn from_rgb(img: &image::RgbImage) -> Plane {
        let (w, h) = img.dimensions();
        Plane {
            width: w as usize,
            height: h as usize,
            data: img
                .pixels()
                .map(|p| (0.299 * p[0] as f32 + 0.587 * p[1] as f32 + 0.114 * p[2] as f32) / 255.0)
                .collect(),
        }
    }
}
