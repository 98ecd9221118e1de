//! Smooth value noise: random values on an integer lattice, blended with a quintic fade.
//! Pure functions of (seed, position), so textures are deterministic and thread-independent.

fn hash(seed: u32, x: i32, y: i32, z: i32) -> u32 {
    let mut h = seed ^ 0x9E37_79B9;
    for v in [x as u32, y as u32, z as u32] {
        h ^= v.wrapping_mul(0x85EB_CA6B);
        h = h.rotate_left(13).wrapping_mul(0xC2B2_AE35);
        h ^= h >> 16;
    }
    h ^= h >> 15;
    h = h.wrapping_mul(0x2C1B_3C6D);
    h ^ (h >> 12)
}

fn lattice(seed: u32, x: i32, y: i32, z: i32) -> f32 {
    (hash(seed, x, y, z) >> 8) as f32 / (1u32 << 24) as f32
}

fn fade(t: f32) -> f32 {
    t * t * t * (t * (t * 6.0 - 15.0) + 10.0)
}

fn lerp(a: f32, b: f32, t: f32) -> f32 {
    a + (b - a) * t
}

/// Value noise in [0, 1] at a 3D point (lattice spacing 1).
pub fn value3(seed: u32, p: [f32; 3]) -> f32 {
    let f = p.map(f32::floor);
    let i = f.map(|v| v as i32);
    let t = [fade(p[0] - f[0]), fade(p[1] - f[1]), fade(p[2] - f[2])];
    let c = |dx: i32, dy: i32, dz: i32| lattice(seed, i[0] + dx, i[1] + dy, i[2] + dz);
    let x00 = lerp(c(0, 0, 0), c(1, 0, 0), t[0]);
    let x10 = lerp(c(0, 1, 0), c(1, 1, 0), t[0]);
    let x01 = lerp(c(0, 0, 1), c(1, 0, 1), t[0]);
    let x11 = lerp(c(0, 1, 1), c(1, 1, 1), t[0]);
    lerp(lerp(x00, x10, t[1]), lerp(x01, x11, t[1]), t[2])
}

/// Value noise in [0, 1] at a 2D point.
pub fn value2(seed: u32, x: f32, y: f32) -> f32 {
    value3(seed, [x, y, 0.5])
}

/// Fractal sum of `octaves` octaves (each twice the frequency, half the amplitude), in [0, 1].
pub fn fbm3(seed: u32, p: [f32; 3], octaves: u32) -> f32 {
    let (mut sum, mut amp, mut norm, mut freq) = (0.0, 1.0, 0.0, 1.0);
    for o in 0..octaves {
        sum += amp * value3(seed.wrapping_add(o * 7919), p.map(|v| v * freq));
        norm += amp;
        amp *= 0.5;
        freq *= 2.0;
    }
    if norm > 0.0 {
        sum / norm
    } else {
        0.5
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn noise_is_bounded_continuous_and_interpolates_the_lattice() {
        for i in 0..200 {
            let p = [i as f32 * 0.137, i as f32 * 0.071 - 3.0, 1.7];
            let v = value3(5, p);
            assert!((0.0..=1.0).contains(&v));
            let w = value3(5, [p[0] + 1e-3, p[1], p[2]]);
            assert!((v - w).abs() < 0.01, "jump at {p:?}");
        }
        assert_eq!(value3(3, [2.0, -1.0, 4.0]), lattice(3, 2, -1, 4));
        assert_ne!(value3(3, [0.5, 0.5, 0.5]), value3(4, [0.5, 0.5, 0.5]));
    }
}
