// Eq. 5.21: the point-wise exhaustive search for the auxiliary variable with the range
// shrinking of Eq. 5.15-5.16, rule 2 of the face prior and one Newton step (Eq. 5.13).
// GPU twin of `facecap::depth::search::search_pixel`.

struct Params {
    width: u32,
    height: u32,
    levels: u32,
    shrink: u32,
    theta: f32,
    lambda: f32,
    skip_eps: f32,
    // cost = offset + code * scale
    offset: f32,
    scale: f32,
    _pad0: f32,
    _pad1: f32,
    _pad2: f32,
}

// lo, hi, prior (-1: none), cost_prior, cost_min, cost_max.
struct Range {
    lo: f32,
    hi: f32,
    prior: f32,
    cost_prior: f32,
    cost_min: f32,
    cost_max: f32,
}

@group(0) @binding(0) var<uniform> p: Params;
// 16-bit cost codes, two to a word, low half first (pixel-major like the CPU's).
@group(0) @binding(1) var<storage, read> costs: array<u32>;
@group(0) @binding(2) var<storage, read> depth: array<f32>;
@group(0) @binding(3) var<storage, read> ranges: array<Range>;
@group(0) @binding(4) var<storage, read_write> alpha: array<f32>;

fn code(k: u32) -> f32 {
    let word = costs[k >> 1u];
    return f32(select(word & 0xffffu, word >> 16u, (k & 1u) == 1u));
}

fn level_energy(base: u32, l: u32, d: f32, step: f32) -> f32 {
    let x = f32(l) * step;
    // as the CPU twin: one reciprocal of 2 theta, not a division per level, and the codes'
    // offset (the same at every level) left out
    return (p.lambda * p.scale) * code(base + l) + (d - x) * (d - x) * (0.5 / p.theta);
}

@compute @workgroup_size(16, 16, 1)
fn search(@builtin(global_invocation_id) gid: vec3<u32>) {
    if (gid.x >= p.width || gid.y >= p.height) {
        return;
    }
    let i = gid.y * p.width + gid.x;
    let r = ranges[i];
    let d = depth[i];
    let base = i * p.levels;
    let n = f32(p.levels - 1u);
    let step = 1.0 / n;
    var lo = r.lo;
    var hi = r.hi;
    if (p.shrink != 0u) {
        let bound = min(r.cost_max, r.cost_prior);
        let radius = sqrt(2.0 * p.theta * p.lambda * max(bound - r.cost_min, 0.0));
        lo = max(lo, d - radius);
        hi = min(hi, d + radius);
        if (lo > hi) {
            let m = clamp(d, r.lo, r.hi);
            lo = m;
            hi = m;
        }
    }
    var l0 = u32(ceil(clamp(lo, 0.0, 1.0) * n));
    var l1 = u32(floor(clamp(hi, 0.0, 1.0) * n));
    if (l0 > l1) {
        let m = u32(round(clamp(0.5 * (lo + hi), 0.0, 1.0) * n));
        l0 = m;
        l1 = m;
    }
    l1 = min(l1, p.levels - 1u);
    var best = l0;
    var e_best = level_energy(base, l0, d, step);
    for (var l = l0 + 1u; l <= l1; l = l + 1u) {
        let e = level_energy(base, l, d, step);
        if (e < e_best) {
            best = l;
            e_best = e;
        }
    }
    if (r.prior >= 0.0 && abs(p.offset + code(base + best) * p.scale - r.cost_prior) < p.skip_eps) {
        alpha[i] = r.prior;
        return;
    }
    let x = f32(best) * step;
    if (best == 0u || best + 1u >= p.levels) {
        alpha[i] = x;
        return;
    }
    let em = level_energy(base, best - 1u, d, step);
    let ep = level_energy(base, best + 1u, d, step);
    let curvature = ep - 2.0 * e_best + em;
    if (curvature > 0.0) {
        let delta = clamp(0.5 * (ep - em) / curvature, -1.0, 1.0);
        alpha[i] = x - delta * step;
    } else {
        alpha[i] = x;
    }
}
