//! The face prior of Sec. 5.3: per-pixel search ranges from the tracked face model's depth in
//! the reference frame.
//!
//! * Rule 1 (Eq. 5.14): the radius grows with the photometric tracking error. The error is the
//!   cost volume at the model's depth, `C(u, r)`: the measurement frames warped into the
//!   reference view through the model's surface, compared with the reference (a synthesised
//!   view against the real one), so it is large exactly where the model misses geometry.
//! * Rule 2: where the best cost is within `skip_eps` of `C(u, r)`, alpha stays at `r` (in
//!   [`super::search::search_pixel`]).
//! * Rule 3: only the visible side, `d < r` (in front of the model), plus `behind_mm` for the
//!   model's own tracking error; off the model, the model's depth span around its mid depth.

use super::cost_volume::{Costs, InverseDepthRange};
use super::params::PriorParams;
use super::search::{with_costs, PixelRange};
use super::Plane;
use rayon::prelude::*;

/// The model's depth in the reference frame (mm, 0 off the model) and what the rules derive.
#[derive(Clone, Debug)]
pub struct FacePrior {
    pub depth: Plane,
    /// Nearest and farthest model depth, mm.
    pub near: f32,
    pub far: f32,
}

impl FacePrior {
    /// `None` when no pixel is on the model.
    pub fn new(depth: Plane) -> Option<FacePrior> {
        let mut near = f32::INFINITY;
        let mut far = 0.0f32;
        for &z in depth.data.iter().filter(|z| **z > 0.0) {
            near = near.min(z);
            far = far.max(z);
        }
        (far > 0.0).then_some(FacePrior { depth, near, far })
    }

    /// The cost volume's range: the model's depths with the margins.
    pub fn volume_range(
        &self,
        near_margin: f32,
        far_margin: f32,
        levels: usize,
    ) -> crate::Result<InverseDepthRange> {
        InverseDepthRange::new((self.near - near_margin).max(1.0), self.far + far_margin, levels)
    }

    /// Rules 1 and 3: the search range of every pixel.
    pub fn ranges(&self, costs: &Costs, range: &InverseDepthRange, p: &PriorParams) -> Vec<PixelRange> {
        let mid = 0.5 * (self.near + self.far);
        let span = self.far - self.near;
        let off_model = (
            range.normalised(mid + span).clamp(0.0, 1.0),
            range.normalised(mid - span).clamp(0.0, 1.0),
        );
        (0..costs.width * costs.height)
            .into_par_iter()
            .map(|i| {
                let c = costs.pixel(i);
                let z = self.depth.data[i];
                let r = if z > 0.0 {
                    let prior = range.normalised(z).clamp(0.0, 1.0);
                    let e = super::search::interpolate(c, prior);
                    let s = (p.radius_min_mm + p.radius_gain_mm * e).min(span);
                    PixelRange {
                        lo: range.normalised(z + p.behind_mm).clamp(0.0, 1.0),
                        hi: range.normalised((z - s).max(range.near)).clamp(0.0, 1.0),
                        prior,
                        cost_prior: 0.0,
                        cost_min: 0.0,
                        cost_max: 0.0,
                    }
                } else {
                    PixelRange {
                        lo: off_model.0,
                        hi: off_model.1,
                        prior: super::search::NO_PRIOR,
                        cost_prior: 0.0,
                        cost_min: 0.0,
                        cost_max: 0.0,
                    }
                };
                with_costs(r, c)
            })
            .collect()
    }
}

/// Generic DTAM: the whole volume for every pixel.
pub fn full_ranges(costs: &Costs) -> Vec<PixelRange> {
    (0..costs.width * costs.height)
        .into_par_iter()
        .map(|i| PixelRange::full(costs.pixel(i)))
        .collect()
}
