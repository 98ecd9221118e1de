//! Lambertian + ambient lighting with an optional Blinn-Phong highlight, from one directional
//! light given in camera space.

use super::{dot, normalize};
use rand::Rng;
use serde::{Deserialize, Serialize};

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Light {
    /// Unit vector from the surface towards the light, camera space.
    pub direction: [f32; 3],
    pub colour: [f32; 3],
    pub ambient: f32,
    pub diffuse: f32,
    /// Blinn-Phong weight; 0 disables the highlight.
    pub specular: f32,
    pub shininess: f32,
}

impl Default for Light {
    fn default() -> Self {
        Light {
            direction: normalize([0.3, -0.4, -1.0]),
            colour: [1.0, 1.0, 1.0],
            ambient: 0.35,
            diffuse: 0.75,
            specular: 0.2,
            shininess: 24.0,
        }
    }
}

impl Light {
    /// A random light from the camera's hemisphere (the face is never lit only from behind).
    pub fn sample<R: Rng>(rng: &mut R, specular: bool) -> Self {
        let az = rng.gen_range(-1.2f32..1.2);
        let el = rng.gen_range(-0.9f32..0.7);
        // Camera looks along +z; the light sits towards -z (in front of the face), y is down.
        let direction = normalize([az.sin() * el.cos(), -el.sin(), -az.cos() * el.cos()]);
        let warm = rng.gen_range(-0.08f32..0.08);
        Light {
            direction,
            colour: [1.0 + warm, 1.0, 1.0 - warm],
            ambient: rng.gen_range(0.2..0.5),
            diffuse: rng.gen_range(0.5..0.9),
            specular: if specular { rng.gen_range(0.05..0.5) } else { 0.0 },
            shininess: rng.gen_range(8.0..48.0),
        }
    }

    /// Radiance leaving a surface point `p` (camera space) of unit normal `n` and albedo `albedo`.
    pub fn shade(&self, albedo: [f32; 3], n: [f32; 3], p: [f32; 3], specularity: f32) -> [f32; 3] {
        let view = normalize([-p[0], -p[1], -p[2]]);
        // Two-sided: a normal pointing away from the viewer is flipped (thin sheets, lips).
        let n = if dot(n, view) < 0.0 { n.map(|v| -v) } else { n };
        let lambert = dot(n, self.direction).max(0.0);
        let mut spec = 0.0;
        if self.specular > 0.0 && lambert > 0.0 {
            let h = normalize([
                self.direction[0] + view[0],
                self.direction[1] + view[1],
                self.direction[2] + view[2],
            ]);
            spec = self.specular * specularity * dot(n, h).max(0.0).powf(self.shininess);
        }
        let k = self.ambient + self.diffuse * lambert;
        [0, 1, 2].map(|c| (albedo[c] * k * self.colour[c] + spec * self.colour[c]).max(0.0))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lambert_term_follows_the_cosine() {
        let l = Light {
            direction: [0.0, 0.0, -1.0],
            colour: [1.0; 3],
            ambient: 0.1,
            diffuse: 0.8,
            specular: 0.0,
            shininess: 1.0,
        };
        let p = [0.0, 0.0, 100.0];
        let head_on = l.shade([0.5; 3], [0.0, 0.0, -1.0], p, 1.0);
        assert!((head_on[0] - 0.5 * 0.9).abs() < 1e-5);
        let tilted = l.shade([0.5; 3], normalize([1.0, 0.0, -1.0]), p, 1.0);
        assert!((tilted[1] - 0.5 * (0.1 + 0.8 * std::f32::consts::FRAC_1_SQRT_2)).abs() < 1e-5);
    }
}
