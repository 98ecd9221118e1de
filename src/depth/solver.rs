//! The alternation of Eq. 5.20 (TV-Huber step on D with alpha fixed) and Eq. 5.21 (point-wise
//! search for alpha with D fixed) over a cost volume.

use super::cost_volume::Costs;
use super::params::DepthSpec;
use super::search::{search, search_pixel, PixelRange, SearchStep};
use super::tv::{energy, primal_dual_step, PrimalDual};
use super::Plane;
use crate::{Error, Result};
use rayon::prelude::*;

/// The solver settings of a [`DepthSpec`] that a cost volume of `levels` levels needs.
#[derive(Clone, Debug)]
pub struct DepthSolver {
    pub iterations: usize,
    pub tau: f32,
    pub sigma: f32,
    pub theta_start: f32,
    pub theta_end: f32,
    pub theta_decay: f32,
    pub lambda: f32,
    /// Huber eps in normalised inverse depth.
    pub eps: f32,
    pub skip_eps: f32,
    pub shrink: bool,
    /// Record Eq. 5.12's energy after every iteration (costs one more pass per iteration).
    pub record_energy: bool,
}

/// A solved depth map (normalised inverse depth) and its history.
#[derive(Clone, Debug)]
pub struct SolveResult {
    pub d: Plane,
    pub alpha: Plane,
    /// Eq. 5.12 after each iteration, with that iteration's theta (when recorded).
    pub energies: Vec<f64>,
}

impl DepthSolver {
    pub fn new(spec: &DepthSpec) -> DepthSolver {
        let p = &spec.params;
        DepthSolver {
            iterations: p.iterations,
            tau: p.tau,
            sigma: p.sigma,
            theta_start: p.theta_start,
            theta_end: p.theta_end,
            theta_decay: p.theta_decay,
            lambda: p.lambda,
            eps: p.huber_levels / (p.levels - 1) as f32,
            skip_eps: p.prior.skip_eps,
            shrink: p.shrink,
            record_energy: false,
        }
    }

    /// theta at iteration `n` (0-based).
    pub fn theta(&self, n: usize) -> f32 {
        (self.theta_start * self.theta_decay.powi(n as i32)).max(self.theta_end)
    }

    /// The starting D and alpha: the data term alone, the best level (with its Newton step)
    /// inside each pixel's range.
    pub fn initial(&self, costs: &Costs, ranges: &[PixelRange]) -> Result<Vec<f32>> {
        let n = costs.width * costs.height;
        if ranges.len() != n {
            return Err(Error::Dimension {
                context: "depth solver: search ranges against the cost volume".into(),
                expected: n,
                got: ranges.len(),
            });
        }
        let start = SearchStep {
            theta: f32::INFINITY,
            lambda: self.lambda,
            skip_eps: self.skip_eps,
            shrink: false,
        };
        Ok((0..n)
            .into_par_iter()
            .map(|i| {
                let r = &ranges[i];
                search_pixel(costs.pixel(i), 0.5 * (r.lo + r.hi), r, &start)
            })
            .collect())
    }

    /// The search settings of an iteration with coupling `theta`.
    pub fn step(&self, theta: f32) -> SearchStep {
        SearchStep {
            theta,
            lambda: self.lambda,
            skip_eps: self.skip_eps,
            shrink: self.shrink,
        }
    }

    /// Minimises Eq. 5.12 over `costs` with edge weights `g` and per-pixel search ranges.
    pub fn solve(&self, costs: &Costs, g: &Plane, ranges: &[PixelRange]) -> Result<SolveResult> {
        let n = costs.width * costs.height;
        if g.len() != n || ranges.len() != n {
            return Err(Error::Dimension {
                context: "depth solver: edge weights / search ranges against the cost volume".into(),
                expected: n,
                got: if g.len() != n { g.len() } else { ranges.len() },
            });
        }
        let init = self.initial(costs, ranges)?;
        let mut alpha = init.clone();
        let mut pd = PrimalDual::new(&Plane {
            width: costs.width,
            height: costs.height,
            data: init,
        });
        let mut energies = Vec::new();
        for it in 0..self.iterations {
            let theta = self.theta(it);
            primal_dual_step(&mut pd, &g.data, &alpha, self.tau, self.sigma, self.eps, theta);
            search(costs, &pd.d, ranges, &self.step(theta), &mut alpha);
            if self.record_energy {
                energies.push(energy(
                    &pd.d,
                    &alpha,
                    &g.data,
                    costs.width,
                    costs.height,
                    self.eps,
                    self.lambda,
                    theta,
                    |i, a| costs.at(i, a),
                ));
            }
        }
        Ok(SolveResult {
            d: Plane {
                width: costs.width,
                height: costs.height,
                data: pd.d,
            },
            alpha: Plane {
                width: costs.width,
                height: costs.height,
                data: alpha,
            },
            energies,
        })
    }
}
