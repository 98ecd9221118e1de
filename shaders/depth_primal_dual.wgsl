// Eq. 5.20: one primal-dual step of the TV-Huber regulariser with the auxiliary variable fixed.
// GPU twins of `facecap::depth::tv::dual_step_at` and `primal_step_at`: forward differences
// with a Neumann boundary for the gradient (Eq. 5.17), backward differences for the divergence
// (Eq. 5.18), weighted operator K = G grad with adjoint -div(G q). Run `dual` over the image,
// then `primal` (two dispatches: the primal step reads the neighbours' new q).

struct Params {
    width: u32,
    height: u32,
    _pad0: u32,
    _pad1: u32,
    tau: f32,
    sigma: f32,
    eps: f32,
    theta: f32,
}

@group(0) @binding(0) var<uniform> p: Params;
@group(0) @binding(1) var<storage, read_write> depth: array<f32>;
@group(0) @binding(2) var<storage, read> g: array<f32>;
@group(0) @binding(3) var<storage, read_write> qx: array<f32>;
@group(0) @binding(4) var<storage, read_write> qy: array<f32>;
@group(0) @binding(5) var<storage, read> alpha: array<f32>;

@compute @workgroup_size(16, 16, 1)
fn dual(@builtin(global_invocation_id) gid: vec3<u32>) {
    if (gid.x >= p.width || gid.y >= p.height) {
        return;
    }
    let i = gid.y * p.width + gid.x;
    var dx = 0.0;
    var dy = 0.0;
    if (gid.x + 1u < p.width) {
        dx = depth[i + 1u] - depth[i];
    }
    if (gid.y + 1u < p.height) {
        dy = depth[i + p.width] - depth[i];
    }
    let s = 1.0 / (1.0 + p.sigma * p.eps);
    let ax = (qx[i] + p.sigma * g[i] * dx) * s;
    let ay = (qy[i] + p.sigma * g[i] * dy) * s;
    let m = max(sqrt(ax * ax + ay * ay), 1.0);
    qx[i] = ax / m;
    qy[i] = ay / m;
}

@compute @workgroup_size(16, 16, 1)
fn primal(@builtin(global_invocation_id) gid: vec3<u32>) {
    if (gid.x >= p.width || gid.y >= p.height) {
        return;
    }
    let i = gid.y * p.width + gid.x;
    var div = 0.0;
    if (p.width > 1u) {
        if (gid.x == 0u) {
            div = div + qx[i] * g[i];
        } else if (gid.x + 1u == p.width) {
            div = div - qx[i - 1u] * g[i - 1u];
        } else {
            div = div + (qx[i] * g[i] - qx[i - 1u] * g[i - 1u]);
        }
    }
    if (p.height > 1u) {
        if (gid.y == 0u) {
            div = div + qy[i] * g[i];
        } else if (gid.y + 1u == p.height) {
            div = div - qy[i - p.width] * g[i - p.width];
        } else {
            div = div + (qy[i] * g[i] - qy[i - p.width] * g[i - p.width]);
        }
    }
    depth[i] = (depth[i] + p.tau * (div + alpha[i] / p.theta)) / (1.0 + p.tau / p.theta);
}
