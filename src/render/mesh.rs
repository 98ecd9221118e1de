//! Vector helpers on `[f32; 3]` and per-vertex normals of a triangle mesh.

pub fn sub(a: [f32; 3], b: [f32; 3]) -> [f32; 3] {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

pub fn cross(a: [f32; 3], b: [f32; 3]) -> [f32; 3] {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}

pub fn dot(a: [f32; 3], b: [f32; 3]) -> f32 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

/// `v / |v|`; a zero vector maps to `(0, 0, -1)` (towards the camera).
pub fn normalize(v: [f32; 3]) -> [f32; 3] {
    let l = dot(v, v).sqrt();
    if l > 0.0 {
        [v[0] / l, v[1] / l, v[2] / l]
    } else {
        [0.0, 0.0, -1.0]
    }
}

/// Area-weighted vertex normals, oriented by the triangles' winding.
pub fn vertex_normals(positions: &[[f32; 3]], triangles: &[[u32; 3]]) -> Vec<[f32; 3]> {
    let mut n = vec![[0.0f32; 3]; positions.len()];
    for t in triangles {
        let [a, b, c] = t.map(|i| positions[i as usize]);
        let fnorm = cross(sub(b, a), sub(c, a));
        for &i in t {
            let v = &mut n[i as usize];
            v[0] += fnorm[0];
            v[1] += fnorm[1];
            v[2] += fnorm[2];
        }
    }
    n.iter().map(|v| normalize(*v)).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn normals_of_a_square_facing_the_camera_point_to_minus_z() {
        // Counter-clockwise seen from the camera in y-down space: (b - a) x (c - a) is -z.
        let p = [[0.0, 0.0, 5.0], [0.0, 1.0, 5.0], [1.0, 1.0, 5.0], [1.0, 0.0, 5.0]];
        let n = vertex_normals(&p, &[[0, 1, 2], [0, 2, 3]]);
        for v in n {
            assert!((v[2] + 1.0).abs() < 1e-6 && v[0].abs() < 1e-6 && v[1].abs() < 1e-6);
        }
        assert_eq!(dot(cross([1.0, 0.0, 0.0], [0.0, 1.0, 0.0]), [0.0, 0.0, 1.0]), 1.0);
    }
}
