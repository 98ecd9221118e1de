//! The point-wise exhaustive search for the auxiliary variable (Eq. 5.21) with the single
//! Newton step of Eq. 5.13, the range shrinking of Eq. 5.15-5.16 and the prior's skip (rule 2).
//!
//! Each pixel is independent: this is the kernel the GPU runs per pixel, and its CPU form here
//! is the reference the GPU twin is tested against.

use super::cost_volume::{Costs, PixelCosts};
use rayon::prelude::*;

/// [`PixelRange::prior`] of a pixel off the face model.
pub const NO_PRIOR: f32 = -1.0;

/// Where one pixel may search, in normalised inverse depth, and the numbers the bounds of Eq.
/// 5.15-5.16 need (fixed for a cost volume, so computed once).
#[derive(Clone, Copy, Debug, PartialEq)]
#[repr(C)]
pub struct PixelRange {
    /// The search interval `[lo, hi]` (rules 1 and 3 for the prior; `[0, 1]` for DTAM).
    pub lo: f32,
    pub hi: f32,
    /// The face model's normalised inverse depth `r` (in [0, 1]), or -1 off the model (no rule
    /// 2; a negative flag rather than NaN because WGSL cannot test for NaN reliably).
    pub prior: f32,
    /// The cost at the prior, `C(u, r)`; the pixel's highest cost where there is no prior.
    pub cost_prior: f32,
    /// Lowest and highest cost inside `[lo, hi]`.
    pub cost_min: f32,
    pub cost_max: f32,
}

impl PixelRange {
    /// The whole volume with no prior: generic DTAM.
    pub fn full(costs: PixelCosts<'_>) -> PixelRange {
        let (mn, mx) = min_max(costs, 0, costs.len() - 1);
        PixelRange {
            lo: 0.0,
            hi: 1.0,
            prior: NO_PRIOR,
            cost_prior: mx,
            cost_min: mn,
            cost_max: mx,
        }
    }

    pub fn has_prior(&self) -> bool {
        self.prior >= 0.0
    }
}

fn min_max(c: PixelCosts<'_>, l0: usize, l1: usize) -> (f32, f32) {
    let run = &c.codes[l0..=l1];
    let (mn, mx) = (run.iter().min().unwrap(), run.iter().max().unwrap());
    (c.offset + *mn as f32 * c.scale, c.offset + *mx as f32 * c.scale)
}

/// The level interval of `[lo, hi]` (at least one level).
#[inline]
pub fn level_span(lo: f32, hi: f32, levels: usize) -> (usize, usize) {
    let n = (levels - 1) as f32;
    // on values >= 0 the cast truncates, which is floor; without SSE4.1 `ceil` and `floor` are
    // library calls, a measurable share of the search
    let (a, b) = (lo.clamp(0.0, 1.0) * n, hi.clamp(0.0, 1.0) * n);
    let l0 = a as usize + usize::from((a as usize as f32) < a);
    let l1 = b as usize;
    if l0 <= l1 {
        (l0, l1.min(levels - 1))
    } else {
        let m = ((0.5 * (lo + hi)).clamp(0.0, 1.0) * n).round() as usize;
        (m, m)
    }
}

/// Fills in the cost numbers of a range from the pixel's costs.
pub fn with_costs(mut r: PixelRange, costs: PixelCosts<'_>) -> PixelRange {
    let (l0, l1) = level_span(r.lo, r.hi, costs.len());
    let (mn, mx) = min_max(costs, l0, l1);
    r.cost_min = mn;
    r.cost_max = mx;
    r.cost_prior = if r.has_prior() {
        interpolate(costs, r.prior)
    } else {
        mx
    };
    r
}

/// Linear interpolation of one pixel's costs at normalised inverse depth `x` (clamped).
#[inline]
pub fn interpolate(c: PixelCosts<'_>, x: f32) -> f32 {
    let n = c.len() - 1;
    let f = x.clamp(0.0, 1.0) * n as f32;
    let l = (f.floor() as usize).min(n - 1);
    let a = f - l as f32;
    c.get(l) + a * (c.get(l + 1) - c.get(l))
}

/// Settings of one search pass.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SearchStep {
    pub theta: f32,
    pub lambda: f32,
    /// Rule 2: keep the prior where `|C(u, alpha) - C(u, r)|` is below this.
    pub skip_eps: f32,
    /// Narrow the search by Eq. 5.15-5.16.
    pub shrink: bool,
}

/// Eq. 5.21 at one pixel: the level minimising `lambda C(u, alpha) + (D - alpha)^2 / (2 theta)`
/// inside the pixel's range, then rule 2 or one Newton step (Eq. 5.13) on the same energy by
/// central differences. Returns the new `alpha` (normalised inverse depth).
#[inline]
pub fn search_pixel(c: PixelCosts<'_>, d: f32, r: &PixelRange, s: &SearchStep) -> f32 {
    let levels = c.len();
    let step = 1.0 / (levels - 1) as f32;
    let (mut lo, mut hi) = (r.lo, r.hi);
    if s.shrink {
        // Eq. 5.15-5.16: a solution must satisfy lambda C_min + (D - alpha)^2 / (2 theta) <=
        // lambda min(C_max, C(u, r)); the coupling is quadratic, hence the square root.
        let bound = r.cost_max.min(r.cost_prior);
        let radius = (2.0 * s.theta * s.lambda * (bound - r.cost_min).max(0.0)).sqrt();
        lo = lo.max(d - radius);
        hi = hi.min(d + radius);
        if lo > hi {
            let m = d.clamp(r.lo, r.hi);
            lo = m;
            hi = m;
        }
    }
    let (l0, l1) = level_span(lo, hi, levels);
    // one division per pixel rather than per level (theta = inf: the data term alone); the
    // codes' offset is the same at every level, so the comparisons and the Newton step drop it
    let coupling = 0.5 / s.theta;
    let (codes, weight) = (c.codes, s.lambda * c.scale);
    let energy = |l: usize| {
        let x = l as f32 * step;
        weight * codes[l] as f32 + (d - x) * (d - x) * coupling
    };
    let mut best = l0;
    let mut e_best = energy(l0);
    for l in l0 + 1..=l1 {
        let e = energy(l);
        if e < e_best {
            best = l;
            e_best = e;
        }
    }
    if r.has_prior() && (c.get(best) - r.cost_prior).abs() < s.skip_eps {
        return r.prior;
    }
    let x = best as f32 * step;
    if best == 0 || best + 1 >= levels {
        return x;
    }
    let (em, ep) = (energy(best - 1), energy(best + 1));
    let curvature = ep - 2.0 * e_best + em;
    if curvature > 0.0 {
        let delta = (0.5 * (ep - em) / curvature).clamp(-1.0, 1.0);
        x - delta * step
    } else {
        x
    }
}

/// Eq. 5.21 over the image.
pub fn search(costs: &Costs, d: &[f32], ranges: &[PixelRange], s: &SearchStep, alpha: &mut [f32]) {
    alpha.par_iter_mut().enumerate().for_each(|(i, a)| {
        *a = search_pixel(costs.pixel(i), d[i], &ranges[i], s);
    });
}

#[cfg(test)]
mod tests {
    use super::*;

    fn one_pixel(values: Vec<f32>) -> Costs {
        Costs::quantize(1, 1, values.len(), &values, vec![1.0]).unwrap()
    }

    fn parabola(levels: usize, centre: f32) -> Costs {
        one_pixel(
            (0..levels)
                .map(|l| {
                    let x = l as f32 / (levels - 1) as f32;
                    (x - centre).powi(2)
                })
                .collect(),
        )
    }

    #[test]
    fn newton_step_finds_the_minimum_between_levels() {
        // A quadratic cost: the Newton step on samples is exact.
        let costs = parabola(33, 0.4137);
        let r = PixelRange::full(costs.pixel(0));
        let s = SearchStep {
            theta: 1e6,
            lambda: 1.0,
            skip_eps: 0.0,
            shrink: false,
        };
        let a = search_pixel(costs.pixel(0), 0.5, &r, &s);
        assert!((a - 0.4137).abs() < 1e-4, "{a}");
    }

    #[test]
    fn coupling_pulls_alpha_towards_d() {
        let costs = parabola(65, 0.2);
        let r = PixelRange::full(costs.pixel(0));
        // Energy (x - 0.2)^2 + (0.8 - x)^2 / (2 * 0.5): minimum at x = 0.5.
        let s = SearchStep {
            theta: 0.5,
            lambda: 1.0,
            skip_eps: 0.0,
            shrink: false,
        };
        let a = search_pixel(costs.pixel(0), 0.8, &r, &s);
        assert!((a - 0.5).abs() < 1e-3, "{a}");
    }

    #[test]
    fn rule_two_keeps_the_prior_when_its_cost_is_as_low() {
        let mut values = vec![1.0; 17];
        values[8] = 0.1;
        values[9] = 0.1005;
        let costs = one_pixel(values);
        let prior = 9.0 / 16.0;
        let r = with_costs(
            PixelRange {
                lo: 0.0,
                hi: 1.0,
                prior,
                cost_prior: 0.0,
                cost_min: 0.0,
                cost_max: 0.0,
            },
            costs.pixel(0),
        );
        let s = SearchStep {
            theta: 1e6,
            lambda: 1.0,
            skip_eps: 0.01,
            shrink: false,
        };
        assert_eq!(search_pixel(costs.pixel(0), 0.5, &r, &s), prior);
        let s = SearchStep { skip_eps: 1e-5, ..s };
        assert!((search_pixel(costs.pixel(0), 0.5, &r, &s) - 0.5).abs() < 0.5 / 16.0);
    }

    #[test]
    fn the_search_stays_inside_its_range() {
        let costs = parabola(65, 0.9);
        let r = with_costs(
            PixelRange {
                lo: 0.1,
                hi: 0.3,
                prior: NO_PRIOR,
                cost_prior: 0.0,
                cost_min: 0.0,
                cost_max: 0.0,
            },
            costs.pixel(0),
        );
        let s = SearchStep {
            theta: 1e6,
            lambda: 1.0,
            skip_eps: 0.0,
            shrink: true,
        };
        let a = search_pixel(costs.pixel(0), 0.2, &r, &s);
        // The best level is the range's top; the Newton step may move at most one level.
        assert!((0.28..=0.3 + 1.0 / 64.0).contains(&a), "{a}");
    }
}
