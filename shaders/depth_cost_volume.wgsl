// Eq. 5.10: adds one measurement frame to the inverse-depth photometric cost volume.
// GPU twin of `facecap::depth::cost_volume::CostVolume::accumulate` (same arithmetic, f32).
// One invocation per reference pixel of the window; layout pixel-major, `i * levels + l`.

struct Params {
    width: u32,
    height: u32,
    levels: u32,
    frame_width: u32,
    frame_height: u32,
    origin_x: u32,
    origin_y: u32,
    _pad0: u32,
    // fx, fy, cx, cy of the reference and the measurement camera.
    ref_cam: vec4<f32>,
    tgt_cam: vec4<f32>,
    // Rows of the relative rotation, and the translation (w unused).
    r0: vec4<f32>,
    r1: vec4<f32>,
    r2: vec4<f32>,
    t: vec4<f32>,
    // Inverse depth at normalised x: inv_far + x * inv_span.
    inv_far: f32,
    inv_span: f32,
    _pad1: f32,
    _pad2: f32,
}

@group(0) @binding(0) var<uniform> p: Params;
@group(0) @binding(1) var<storage, read> reference: array<f32>;
@group(0) @binding(2) var<storage, read> target_img: array<f32>;
@group(0) @binding(3) var<storage, read_write> cost_sum: array<f32>;
@group(0) @binding(4) var<storage, read_write> cost_count: array<f32>;

// Bilinear sample of the measurement frame; w < 0 marks a sample outside it.
fn bilinear(x: f32, y: f32) -> vec2<f32> {
    if (!(x >= 0.0 && y >= 0.0)) {
        return vec2<f32>(0.0, -1.0);
    }
    let x0 = u32(floor(x));
    let y0 = u32(floor(y));
    if (x0 + 1u >= p.frame_width || y0 + 1u >= p.frame_height) {
        return vec2<f32>(0.0, -1.0);
    }
    let fx = x - f32(x0);
    let fy = y - f32(y0);
    let i = y0 * p.frame_width + x0;
    let a = target_img[i];
    let b = target_img[i + 1u];
    let c = target_img[i + p.frame_width];
    let d = target_img[i + p.frame_width + 1u];
    let top = a + fx * (b - a);
    let bottom = c + fx * (d - c);
    return vec2<f32>(top + fy * (bottom - top), 1.0);
}

@compute @workgroup_size(16, 16, 1)
fn accumulate(@builtin(global_invocation_id) gid: vec3<u32>) {
    if (gid.x >= p.width || gid.y >= p.height) {
        return;
    }
    let i = gid.y * p.width + gid.x;
    let f_r = reference[i];
    let ray = vec3<f32>(
        (f32(gid.x + p.origin_x) - p.ref_cam.z) / p.ref_cam.x,
        (f32(gid.y + p.origin_y) - p.ref_cam.w) / p.ref_cam.y,
        1.0,
    );
    let base = i * p.levels;
    let n = f32(p.levels - 1u);
    for (var l = 0u; l < p.levels; l = l + 1u) {
        let rho = p.inv_far + (f32(l) / n) * p.inv_span;
        // X_t = R ray / rho + t, scaled by rho > 0.
        let bx = p.r0.x * ray.x + p.r0.y * ray.y + p.r0.z * ray.z + rho * p.t.x;
        let by = p.r1.x * ray.x + p.r1.y * ray.y + p.r1.z * ray.z + rho * p.t.y;
        let bz = p.r2.x * ray.x + p.r2.y * ray.y + p.r2.z * ray.z + rho * p.t.z;
        if (bz <= 0.0) {
            continue;
        }
        let u = p.tgt_cam.x * bx / bz + p.tgt_cam.z;
        let v = p.tgt_cam.y * by / bz + p.tgt_cam.w;
        let s = bilinear(u, v);
        if (s.y > 0.0) {
            cost_sum[base + l] = cost_sum[base + l] + abs(f_r - s.x);
            cost_count[base + l] = cost_count[base + l] + 1.0;
        }
    }
}
