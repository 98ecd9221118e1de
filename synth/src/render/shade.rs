//! Turns a G-buffer into colour: perspective-correct interpolation of normals, solid texture
//! coordinates and material, per-pixel albedo, lighting, composited over a background.

use super::albedo::{Appearance, Material};
use super::lighting::Light;
use super::raster::{GBuffer, NO_TRIANGLE};
use super::{cross, dot, normalize, sub, Canvas, RenderMesh};

/// How much light reaches the inside of the head through a gap.
const CAVITY: f32 = 0.25;
use rayon::prelude::*;

/// Everything the shading pass needs that does not change per pixel.
pub struct ShadeInputs<'a> {
    pub mesh: &'a RenderMesh,
    pub normals: &'a [[f32; 3]],
    pub appearance: &'a Appearance,
    pub light: &'a Light,
}

/// The material seen at each pixel (`None` on the background): the material of the vertex with
/// the largest barycentric weight.
pub fn material_map(gb: &GBuffer, mesh: &RenderMesh) -> Vec<Option<Material>> {
    gb.triangle
        .iter()
        .zip(&gb.bary)
        .map(|(&t, b)| {
            (t != NO_TRIANGLE).then(|| {
                let tri = mesh.triangles[t as usize];
                let k = if b[0] >= b[1] && b[0] >= b[2] {
                    0
                } else if b[1] >= b[2] {
                    1
                } else {
                    2
                };
                mesh.materials[tri[k] as usize]
            })
        })
        .collect()
}

/// Shades every covered pixel of `gb` onto `canvas` (which holds the background).
pub fn shade(gb: &GBuffer, inputs: &ShadeInputs, canvas: &mut Canvas) {
    let mesh = inputs.mesh;
    let width = gb.width;
    // The blotches vary over centimetres, far slower than the vertex spacing: evaluate them
    // once per vertex and interpolate.
    let coarse: Vec<f32> = mesh
        .texcoords
        .iter()
        .map(|&tc| inputs.appearance.coarse_noise(tc))
        .collect();
    canvas
        .data
        .par_chunks_mut(width)
        .enumerate()
        .for_each(|(y, row)| {
            for (x, out) in row.iter_mut().enumerate() {
                let i = y * width + x;
                let t = gb.triangle[i];
                if t == NO_TRIANGLE {
                    continue;
                }
                let tri = mesh.triangles[t as usize];
                let b = gb.bary[i];
                let [v0, v1, v2] = tri.map(|v| mesh.positions[v as usize]);
                if dot(cross(sub(v1, v0), sub(v2, v0)), v0) >= 0.0 {
                    // Seen from inside (through a slit or gap in the mesh): a dark cavity.
                    let m = mesh.materials[tri[0] as usize];
                    let a = inputs.appearance.albedo(m, mesh.texcoords[tri[0] as usize]);
                    *out = a.map(|c| c * CAVITY * inputs.light.ambient);
                    continue;
                }
                let lerp3 = |f: &dyn Fn(usize) -> [f32; 3]| {
                    let (a, c, d) = (f(tri[0] as usize), f(tri[1] as usize), f(tri[2] as usize));
                    [0, 1, 2].map(|k| b[0] * a[k] + b[1] * c[k] + b[2] * d[k])
                };
                let n = normalize(lerp3(&|v| inputs.normals[v]));
                let p = lerp3(&|v| mesh.positions[v]);
                let tc = lerp3(&|v| mesh.texcoords[v]);
                // Blend the three vertices' albedos so region borders (lips, brows) are soft.
                let fine = if tri.iter().any(|&v| mesh.materials[v as usize].has_fine_detail()) {
                    inputs.appearance.fine_noise(tc)
                } else {
                    0.5
                };
                let c = b[0] * coarse[tri[0] as usize]
                    + b[1] * coarse[tri[1] as usize]
                    + b[2] * coarse[tri[2] as usize];
                let noise = [c, fine];
                let mut albedo = [0.0f32; 3];
                let mut specularity = 0.0;
                for k in 0..3 {
                    let m = mesh.materials[tri[k] as usize];
                    let a = inputs.appearance.albedo_with(m, noise);
                    for c in 0..3 {
                        albedo[c] += b[k] * a[c];
                    }
                    specularity += b[k] * m.specularity();
                }
                *out = inputs.light.shade(albedo, n, p, specularity);
            }
        });
}
