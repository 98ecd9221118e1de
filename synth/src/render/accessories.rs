//! Accessories outside the morphable model, built in model space around a face mesh: glasses
//! frames (two tori, a bridge and temples) and a hair fringe (a displaced sheet over the
//! forehead) and a hair volume (a shell over the crown, sides and back, standing off the scalp so
//! it widens the head's silhouette). They are drawn and enter the depth map, but the model
//! cannot explain them.

use super::{noise, primitives, Material, RenderMesh};

fn mean(verts: &[[f32; 3]], idx: &[usize]) -> [f32; 3] {
    let mut m = [0.0f32; 3];
    for &i in idx {
        for k in 0..3 {
            m[k] += verts[i][k] / idx.len() as f32;
        }
    }
    m
}

/// The nearest surface depth (smallest z, i.e. towards the viewer of a frontal face) among the
/// vertices within `radius` of `(x, y)`; the nearest vertex's depth when none is that close.
fn front_z(verts: &[[f32; 3]], x: f32, y: f32, radius: f32) -> f32 {
    let mut best = f32::INFINITY;
    let mut nearest = (f32::INFINITY, 0.0);
    for v in verts {
        let d2 = (v[0] - x).powi(2) + (v[1] - y).powi(2);
        if d2 < radius * radius {
            best = best.min(v[2]);
        }
        if d2 < nearest.0 {
            nearest = (d2, v[2]);
        }
    }
    if best.is_finite() {
        best
    } else {
        nearest.1
    }
}

/// Eye centres of the subject's right and left eye (iBUG 36-41, 42-47) and their distance.
fn eyes(verts: &[[f32; 3]], lm: &[usize]) -> ([f32; 3], [f32; 3], f32) {
    let r: Vec<usize> = lm[36..42].to_vec();
    let l: Vec<usize> = lm[42..48].to_vec();
    let (cr, cl) = (mean(verts, &r), mean(verts, &l));
    let d = ((cl[0] - cr[0]).powi(2) + (cl[1] - cr[1]).powi(2))
        .sqrt()
        .max(1.0);
    (cr, cl, d)
}

/// Glasses frames for a face with vertices `verts` (model space) and 68 landmark vertices `lm`.
pub fn glasses(verts: &[[f32; 3]], lm: &[usize]) -> RenderMesh {
    let (cr, cl, d) = eyes(verts, lm);
    let major = [0.36 * d, 0.26 * d];
    let tube = 0.025 * d;
    let mut z = f32::INFINITY;
    for c in [cr, cl] {
        z = z.min(front_z(verts, c[0], c[1], 0.45 * d));
    }
    let bridge_z = front_z(verts, 0.5 * (cr[0] + cl[0]), 0.5 * (cr[1] + cl[1]), 0.1 * d);
    let zf = z.min(bridge_z) - 0.12 * d;
    let mut m = RenderMesh::default();
    for c in [cr, cl] {
        let centre = [c[0], c[1] + 0.03 * d, zf];
        m.append(&primitives::torus(
            centre,
            [1.0, 0.0, 0.0],
            [0.0, 1.0, 0.0],
            major,
            tube,
            Material::Glasses,
        ));
    }
    let y = 0.5 * (cr[1] + cl[1]);
    m.append(&primitives::bar(
        [cr[0] + major[0], y, zf],
        [cl[0] - major[0], y, zf],
        tube,
        Material::Glasses,
    ));
    for (c, side) in [(cr, -1.0f32), (cl, 1.0)] {
        let x = c[0] + side * major[0];
        m.append(&primitives::bar(
            [x, y, zf],
            [x + side * 0.1 * d, y, zf + 1.2 * d],
            tube,
            Material::Glasses,
        ));
    }
    m
}

/// A fringe of hair over the forehead, from above the brows (iBUG 17-26) up, with uneven tips.
pub fn fringe(verts: &[[f32; 3]], lm: &[usize], seed: u32) -> RenderMesh {
    let (_, _, d) = eyes(verts, lm);
    let brows: Vec<usize> = lm[17..27].to_vec();
    let brow = mean(verts, &brows);
    let x0 = verts[lm[17]][0] - 0.35 * d;
    let x1 = verts[lm[26]][0] + 0.35 * d;
    let y_top = brow[1] - 1.0 * d;
    let seedf = (seed % 1000) as f32;
    primitives::sheet(
        12,
        48,
        |s, t| {
            let x = x0 + t * (x1 - x0);
            let strands = noise::value2(seed, 9.0 * t + seedf, 0.5);
            let tip = brow[1] - 0.35 * d + 0.3 * d * strands;
            let y = y_top + s * (tip - y_top);
            let lift = 0.04 * d + 0.03 * d * noise::value2(seed ^ 77, 20.0 * t, 3.0 * s);
            [x, y, front_z(verts, x, y, 0.12 * d) - lift]
        },
        Material::Hair,
    )
}

fn smoothstep(x: f32) -> f32 {
    let x = x.clamp(0.0, 1.0);
    x * x * (3.0 - 2.0 * x)
}

/// Hair over the crown, the sides above the ears and the back of the head: the scalp's own
/// triangles, each vertex pushed out along its normal by up to `thickness` (mm, with strand-like
/// noise from `seed`). The hairline runs from above the forehead (iBUG brows 17-26 minus 0.75
/// eye distances) down to the nape at the back.
pub fn hair_volume(
    verts: &[[f32; 3]],
    triangles: &[[u32; 3]],
    lm: &[usize],
    thickness: f32,
    seed: u32,
) -> RenderMesh {
    let (_, _, d) = eyes(verts, lm);
    let brow_y = mean(verts, &lm[17..27]);
    let eye_z = 0.5 * (verts[lm[36]][2] + verts[lm[45]][2]);
    let back_z = verts.iter().map(|v| v[2]).fold(f32::NEG_INFINITY, f32::max);
    let (front_line, back_line) = (brow_y[1] - 0.75 * d, brow_y[1] + 0.9 * d);
    let weight: Vec<f32> = verts
        .iter()
        .map(|v| {
            let t = smoothstep((v[2] - eye_z) / (back_z - eye_z).max(1e-3));
            let line = front_line + t * (back_line - front_line);
            smoothstep((line - v[1]) / (0.25 * d))
        })
        .collect();
    let scalp = RenderMesh {
        positions: verts.to_vec(),
        triangles: triangles.to_vec(),
        materials: vec![Material::Hair; verts.len()],
        texcoords: verts.to_vec(),
    };
    let normals = scalp.vertex_normals();
    let mut index = vec![u32::MAX; verts.len()];
    let mut m = RenderMesh::default();
    for t in triangles {
        if t.iter().any(|&i| weight[i as usize] < 0.02) {
            continue;
        }
        let mut tri = [0u32; 3];
        for (k, &i) in t.iter().enumerate() {
            let i = i as usize;
            if index[i] == u32::MAX {
                index[i] = m.positions.len() as u32;
                let v = verts[i];
                let strands = noise::value2(seed ^ 0x6861_6972, 0.08 * v[0], 0.02 * v[1] + 0.05 * v[2]);
                let lift = 1.0 + thickness * weight[i] * (0.7 + 0.3 * strands);
                m.positions.push([0, 1, 2].map(|k| v[k] + lift * normals[i][k]));
                m.texcoords.push(v);
                m.materials.push(Material::Hair);
            }
            tri[k] = index[i];
        }
        m.triangles.push(tri);
    }
    m
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene::{test_head::TestHead, FaceSource};

    #[test]
    fn glasses_sit_in_front_of_the_eyes_and_the_fringe_on_the_forehead() {
        let head = TestHead::default();
        let v = head.mesh(&[0.0; 3], &[0.0; 2]);
        let lm = head.landmark_vertices(&|i| [v[i][0], v[i][1]]);
        let g = glasses(&v, &lm);
        let eye_z = v[lm[36]][2].min(v[lm[45]][2]);
        let ring_front = g.positions.iter().map(|p| p[2]).fold(f32::INFINITY, f32::min);
        assert!(ring_front < eye_z, "glasses at {ring_front}, eyes at {eye_z}");
        let f = fringe(&v, &lm, 3);
        let brow_y = v[lm[19]][1];
        assert!(f.positions.iter().all(|p| p[1] < brow_y + 1.0));
        // Every fringe point floats just in front of the surface it covers.
        for p in &f.positions {
            let near = v.iter().filter(|q| (q[0] - p[0]).hypot(q[1] - p[1]) < 5.0);
            let z = near.map(|q| q[2]).fold(f32::INFINITY, f32::min);
            // Near the crown the test head is seen edge-on along z; check the forehead only.
            if z.is_finite() && p[1] > -75.0 {
                assert!(p[2] < z && p[2] > z - 25.0, "fringe point {p:?} vs surface {z}");
            }
        }
    }

    #[test]
    fn hair_volume_stands_off_the_crown_and_leaves_the_face_bare() {
        let head = TestHead::default();
        let v = head.mesh(&[0.0; 3], &[0.0; 2]);
        let lm = head.landmark_vertices(&|i| [v[i][0], v[i][1]]);
        let hair = hair_volume(&v, head.triangles(), &lm, 20.0, 5);
        assert!(!hair.triangles.is_empty());
        // The crown's hair is about `thickness` above the highest scalp point.
        let top = v.iter().map(|p| p[1]).fold(f32::INFINITY, f32::min);
        let hair_top = hair.positions.iter().map(|p| p[1]).fold(f32::INFINITY, f32::min);
        assert!(
            top - hair_top > 12.0 && top - hair_top < 22.0,
            "{top} vs {hair_top}"
        );
        // Nothing hangs over the eyes, nose or mouth.
        let brow_y = lm[17..27].iter().map(|&i| v[i][1]).fold(f32::INFINITY, f32::min);
        let eye_z = v[lm[36]][2];
        for p in &hair.positions {
            assert!(
                p[1] < brow_y || p[2] > eye_z + 10.0,
                "hair point {p:?} over the face"
            );
        }
    }
}
