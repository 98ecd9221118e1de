//! A hand as 3D geometry: a flattened ellipsoid palm, four fingers and a thumb (elongated
//! ellipsoids), palm towards the camera. Unlike the flat hand occluder it is shaded by the
//! scene's light and enters the depth map with its own relief.

use super::{primitives, Material, RenderMesh};

/// Finger parts in palm-width units, hand frame (x across the palm, fingers along -y, z away
/// from the camera): (base point, direction angle from -y in radians, length, radius).
const FINGERS: [([f32; 2], f32, f32, f32); 5] = [
    ([-0.36, -0.38], -0.12, 0.78, 0.095),
    ([-0.12, -0.45], -0.04, 0.95, 0.105),
    ([0.12, -0.45], 0.04, 0.9, 0.105),
    ([0.36, -0.38], 0.12, 0.74, 0.095),
    // Thumb, from the palm's side, spread out.
    ([0.42, 0.1], 0.95, 0.65, 0.12),
];

/// Rotation by `a` in the image plane (about the camera's z).
fn rot(a: f32, p: [f32; 2]) -> [f32; 2] {
    let (s, c) = a.sin_cos();
    [c * p[0] - s * p[1], s * p[0] + c * p[1]]
}

/// A hand of palm width `size` (mm) with the palm's centre at `centre` (camera space), fingers
/// pointing along the image direction `angle` (radians, 0 = +x, pi/2 = +y i.e. down).
pub fn hand(centre: [f32; 3], size: f32, angle: f32) -> RenderMesh {
    // The hand frame's fingers point along -y; turn -y onto `angle`.
    let turn = angle + std::f32::consts::FRAC_PI_2;
    let mut local = RenderMesh::default();
    local.append(&primitives::ellipsoid(
        [0.0, 0.0, 0.0],
        [0.5 * size, 0.55 * size, 0.13 * size],
        12,
        20,
        Material::Hand,
    ));
    for (base, a, len, r) in FINGERS {
        let mut f = primitives::ellipsoid(
            [0.0, 0.0, 0.0],
            [r * size, 0.5 * len * size, 0.85 * r * size],
            8,
            12,
            Material::Hand,
        );
        // Along the finger's own axis, then to its base on the palm.
        let mid = rot(a, [0.0, -0.5 * len]);
        for p in &mut f.positions {
            let q = rot(a, [p[0], p[1]]);
            *p = [
                q[0] + (base[0] + mid[0]) * size,
                q[1] + (base[1] + mid[1]) * size,
                p[2] - 0.02 * size,
            ];
        }
        local.append(&f);
    }
    // Solid texture in the hand's own frame, so the skin noise moves with the hand.
    local.texcoords = local.positions.clone();
    for p in &mut local.positions {
        let q = rot(turn, [p[0], p[1]]);
        *p = [centre[0] + q[0], centre[1] + q[1], centre[2] + p[2]];
    }
    local
}

/// Half the hand's thickness along the camera axis (palm), millimetres, for a palm `size`.
pub fn half_thickness(size: f32) -> f32 {
    0.13 * size
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_hand_lies_around_its_centre_with_fingers_along_the_angle() {
        let c = [10.0, -5.0, 300.0];
        let size = 80.0;
        let h = hand(c, size, 0.0);
        let far_x = h.positions.iter().map(|p| p[0]).fold(f32::NEG_INFINITY, f32::max);
        let near_x = h.positions.iter().map(|p| p[0]).fold(f32::INFINITY, f32::min);
        // Fingers point to +x: the hand reaches about 1.4 palm widths that way, 0.55 the other.
        assert!(far_x - c[0] > 1.2 * size && far_x - c[0] < 1.5 * size, "{far_x}");
        assert!(c[0] - near_x < 0.7 * size, "{near_x}");
        let zmin = h.positions.iter().map(|p| p[2]).fold(f32::INFINITY, f32::min);
        let zmax = h.positions.iter().map(|p| p[2]).fold(f32::NEG_INFINITY, f32::max);
        assert!((c[2] - zmin - half_thickness(size)).abs() < 0.05 * size);
        assert!(zmax - c[2] <= half_thickness(size) + 1e-3);
        assert!(h.materials.iter().all(|&m| m == Material::Hand));
    }
}
