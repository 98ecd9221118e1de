//! The depth reconstruction's WGSL kernels (`shaders/depth_*.wgsl`) through wgpu (feature
//! `gpu`). The CPU code in [`super`] is the reference: every kernel here has a CPU twin with
//! the same arithmetic, and `tests/depth_gpu.rs` holds them together. [`GpuDepth::new`]
//! returns `None` without an adapter, and callers keep the CPU path.

pub mod context;

pub use context::{Binding, GpuContext, Kernel};

use super::cost_volume::{CostVolume, Costs, RelativePose};
use super::search::{PixelRange, SearchStep};
use super::solver::{DepthSolver, SolveResult};
use super::tv::PrimalDual;
use super::Plane;
use crate::face3d::Camera;
use crate::{Error, Result};
use bytemuck::{Pod, Zeroable};

const COST_VOLUME_WGSL: &str = include_str!("../../../shaders/depth_cost_volume.wgsl");
const SEARCH_WGSL: &str = include_str!("../../../shaders/depth_search.wgsl");
const PRIMAL_DUAL_WGSL: &str = include_str!("../../../shaders/depth_primal_dual.wgsl");

#[repr(C)]
#[derive(Clone, Copy, Pod, Zeroable)]
struct AccumulateParams {
    width: u32,
    height: u32,
    levels: u32,
    frame_width: u32,
    frame_height: u32,
    origin_x: u32,
    origin_y: u32,
    _pad0: u32,
    ref_cam: [f32; 4],
    tgt_cam: [f32; 4],
    r0: [f32; 4],
    r1: [f32; 4],
    r2: [f32; 4],
    t: [f32; 4],
    inv_far: f32,
    inv_span: f32,
    _pad1: [f32; 2],
}

#[repr(C)]
#[derive(Clone, Copy, Pod, Zeroable)]
struct SearchParams {
    width: u32,
    height: u32,
    levels: u32,
    shrink: u32,
    theta: f32,
    lambda: f32,
    skip_eps: f32,
    /// [`Costs::offset`] and [`Costs::scale`]: the kernel decodes the 16-bit costs itself.
    offset: f32,
    scale: f32,
    _pad: [f32; 3],
}

#[repr(C)]
#[derive(Clone, Copy, Pod, Zeroable)]
struct PrimalDualParams {
    width: u32,
    height: u32,
    _pad: [u32; 2],
    tau: f32,
    sigma: f32,
    eps: f32,
    theta: f32,
}

fn cam(c: &Camera) -> [f32; 4] {
    [c.fx, c.fy, c.cx, c.cy]
}

/// The 16-bit cost codes two to a `u32` (WGSL has no 16-bit storage type), low half first.
fn packed_codes(costs: &Costs) -> Vec<u32> {
    costs
        .codes
        .chunks(2)
        .map(|p| p[0] as u32 | (p.get(1).copied().unwrap_or(0) as u32) << 16)
        .collect()
}

fn flat_ranges(ranges: &[PixelRange]) -> Vec<f32> {
    ranges
        .iter()
        .flat_map(|r| [r.lo, r.hi, r.prior, r.cost_prior, r.cost_min, r.cost_max])
        .collect()
}

/// The four depth kernels on one device.
pub struct GpuDepth {
    pub ctx: GpuContext,
    accumulate: Kernel,
    search: Kernel,
    dual: Kernel,
    primal: Kernel,
}

impl GpuDepth {
    /// `Ok(None)` when wgpu finds no adapter.
    pub fn new() -> Result<Option<GpuDepth>> {
        let Some(ctx) = GpuContext::new()? else {
            return Ok(None);
        };
        use Binding::*;
        let accumulate = Kernel::new(
            &ctx,
            COST_VOLUME_WGSL,
            "accumulate",
            &[Uniform, Read, Read, ReadWrite, ReadWrite],
            [16, 16],
        );
        let search = Kernel::new(
            &ctx,
            SEARCH_WGSL,
            "search",
            &[Uniform, Read, Read, Read, ReadWrite],
            [16, 16],
        );
        let pd = [Uniform, ReadWrite, Read, ReadWrite, ReadWrite, Read];
        let dual = Kernel::new(&ctx, PRIMAL_DUAL_WGSL, "dual", &pd, [16, 16]);
        let primal = Kernel::new(&ctx, PRIMAL_DUAL_WGSL, "primal", &pd, [16, 16]);
        Ok(Some(GpuDepth {
            ctx,
            accumulate,
            search,
            dual,
            primal,
        }))
    }

    /// The adapter, as wgpu names it (e.g. "llvmpipe (LLVM 15.0.6, 256 bits)" for lavapipe).
    pub fn adapter(&self) -> String {
        format!("{} ({:?})", self.ctx.info.name, self.ctx.info.device_type)
    }

    /// Twin of [`CostVolume::accumulate`] for several measurement frames: the volume goes to
    /// the device once, every frame is added there, and the sums come back.
    pub fn accumulate(
        &self,
        volume: &mut CostVolume,
        frames: &[(&Plane, Camera, RelativePose)],
    ) -> Result<()> {
        let [fw, fh] = volume.frame_size;
        for (f, _, _) in frames {
            if f.width != fw || f.height != fh {
                return Err(Error::Dimension {
                    context: format!(
                        "measurement frame {}x{} against the reference {fw}x{fh}",
                        f.width, f.height
                    ),
                    expected: fw * fh,
                    got: f.len(),
                });
            }
        }
        let ctx = &self.ctx;
        let reference = ctx.storage("reference", &volume.reference.data)?;
        let sum = ctx.storage("cost sum", &volume.sum)?;
        let count = ctx.storage("cost count", &volume.count)?;
        let target = ctx.storage("target", &vec![0.0; fw * fh])?;
        let range = volume.range;
        for (img, camera, pose) in frames {
            ctx.write(&target, &img.data);
            let r = &pose.rotation;
            let params = AccumulateParams {
                width: volume.width as u32,
                height: volume.height as u32,
                levels: range.levels as u32,
                frame_width: fw as u32,
                frame_height: fh as u32,
                origin_x: volume.origin[0] as u32,
                origin_y: volume.origin[1] as u32,
                _pad0: 0,
                ref_cam: cam(&volume.camera),
                tgt_cam: cam(camera),
                r0: [r[0][0], r[0][1], r[0][2], 0.0],
                r1: [r[1][0], r[1][1], r[1][2], 0.0],
                r2: [r[2][0], r[2][1], r[2][2], 0.0],
                t: [pose.translation[0], pose.translation[1], pose.translation[2], 0.0],
                inv_far: 1.0 / range.far,
                inv_span: 1.0 / range.near - 1.0 / range.far,
                _pad1: [0.0; 2],
            };
            let u = ctx.uniform("accumulate params", &params);
            let group = self
                .accumulate
                .bind(ctx, &[&u, &reference, &target, &sum, &count]);
            context::submit(ctx, |pass| {
                self.accumulate
                    .dispatch(pass, &group, volume.width, volume.height)
            });
            // One frame at a time: the target buffer is rewritten for the next.
            ctx.wait()?;
            volume.frames += 1;
        }
        volume.sum = ctx.read(&sum, volume.sum.len())?;
        volume.count = ctx.read(&count, volume.count.len())?;
        Ok(())
    }

    fn search_params(costs: &Costs, s: &SearchStep) -> SearchParams {
        SearchParams {
            width: costs.width as u32,
            height: costs.height as u32,
            levels: costs.levels as u32,
            shrink: s.shrink as u32,
            theta: s.theta,
            lambda: s.lambda,
            skip_eps: s.skip_eps,
            offset: costs.offset,
            scale: costs.scale,
            _pad: [0.0; 3],
        }
    }

    /// Twin of [`super::search::search`].
    pub fn search(
        &self,
        costs: &Costs,
        d: &[f32],
        ranges: &[PixelRange],
        s: &SearchStep,
    ) -> Result<Vec<f32>> {
        let ctx = &self.ctx;
        let u = ctx.uniform("search params", &Self::search_params(costs, s));
        let c = ctx.storage("costs", &packed_codes(costs))?;
        let db = ctx.storage("depth", d)?;
        let rb = ctx.storage("ranges", &flat_ranges(ranges))?;
        let ab = ctx.storage("alpha", &vec![0.0; d.len()])?;
        let group = self.search.bind(ctx, &[&u, &c, &db, &rb, &ab]);
        context::submit(ctx, |pass| {
            self.search.dispatch(pass, &group, costs.width, costs.height)
        });
        ctx.read(&ab, d.len())
    }

    fn pd_params(w: usize, h: usize, tau: f32, sigma: f32, eps: f32, theta: f32) -> PrimalDualParams {
        PrimalDualParams {
            width: w as u32,
            height: h as u32,
            _pad: [0; 2],
            tau,
            sigma,
            eps,
            theta,
        }
    }

    /// Twin of [`super::tv::primal_dual_step`].
    #[allow(clippy::too_many_arguments)]
    pub fn primal_dual_step(
        &self,
        pd: &mut PrimalDual,
        g: &[f32],
        alpha: &[f32],
        tau: f32,
        sigma: f32,
        eps: f32,
        theta: f32,
    ) -> Result<()> {
        let ctx = &self.ctx;
        let (w, h) = (pd.width, pd.height);
        let u = ctx.uniform(
            "primal-dual params",
            &Self::pd_params(w, h, tau, sigma, eps, theta),
        );
        let d = ctx.storage("depth", &pd.d)?;
        let gb = ctx.storage("g", g)?;
        let qx = ctx.storage("qx", &pd.qx)?;
        let qy = ctx.storage("qy", &pd.qy)?;
        let ab = ctx.storage("alpha", alpha)?;
        let bufs = [&u, &d, &gb, &qx, &qy, &ab];
        let gd = self.dual.bind(ctx, &bufs);
        let gp = self.primal.bind(ctx, &bufs);
        context::submit(ctx, |pass| {
            self.dual.dispatch(pass, &gd, w, h);
            self.primal.dispatch(pass, &gp, w, h);
        });
        pd.d = ctx.read(&d, w * h)?;
        pd.qx = ctx.read(&qx, w * h)?;
        pd.qy = ctx.read(&qy, w * h)?;
        Ok(())
    }

    /// [`DepthSolver::solve`] with every iteration on the device: the costs, ranges and edge
    /// weights go up once, D comes back once (no energies are recorded).
    pub fn solve(
        &self,
        solver: &DepthSolver,
        costs: &Costs,
        g: &Plane,
        ranges: &[PixelRange],
    ) -> Result<SolveResult> {
        let ctx = &self.ctx;
        let (w, h) = (costs.width, costs.height);
        let init = solver.initial(costs, ranges)?;
        let d = ctx.storage("depth", &init)?;
        let ab = ctx.storage("alpha", &init)?;
        let gb = ctx.storage("g", &g.data)?;
        let zeros = vec![0.0; w * h];
        let qx = ctx.storage("qx", &zeros)?;
        let qy = ctx.storage("qy", &zeros)?;
        let c = ctx.storage("costs", &packed_codes(costs))?;
        let rb = ctx.storage("ranges", &flat_ranges(ranges))?;
        let mut groups = Vec::with_capacity(solver.iterations);
        for it in 0..solver.iterations {
            let theta = solver.theta(it);
            let up = ctx.uniform(
                "primal-dual params",
                &Self::pd_params(w, h, solver.tau, solver.sigma, solver.eps, theta),
            );
            let step = solver.step(theta);
            let us = ctx.uniform("search params", &Self::search_params(costs, &step));
            let pd = [&up, &d, &gb, &qx, &qy, &ab];
            groups.push((
                self.dual.bind(ctx, &pd),
                self.primal.bind(ctx, &pd),
                self.search.bind(ctx, &[&us, &c, &d, &rb, &ab]),
            ));
        }
        context::submit(ctx, |pass| {
            for (gd, gp, gs) in &groups {
                self.dual.dispatch(pass, gd, w, h);
                self.primal.dispatch(pass, gp, w, h);
                self.search.dispatch(pass, gs, w, h);
            }
        });
        let dv = ctx.read(&d, w * h)?;
        let av = ctx.read(&ab, w * h)?;
        Ok(SolveResult {
            d: Plane {
                width: w,
                height: h,
                data: dv,
            },
            alpha: Plane {
                width: w,
                height: h,
                data: av,
            },
            energies: Vec::new(),
        })
    }
}
