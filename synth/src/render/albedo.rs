//! Procedural albedo: a skin tone per identity, darker brows, lips, the eye's sclera / iris /
//! pupil, dark nostrils and mouth interior, and smooth skin noise.

use super::noise;
use rand::Rng;
use serde::{Deserialize, Serialize};

/// What a surface is made of; decides its base colour and specularity.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum Material {
    Skin,
    Brow,
    Lips,
    Sclera,
    Iris,
    Pupil,
    Nostril,
    MouthInterior,
    Teeth,
    Hair,
    Glasses,
    /// A hand in front of the face (the person's skin, not part of the face model).
    Hand,
}

impl Material {
    /// Whether the albedo uses the fine noise (worth evaluating per pixel).
    pub fn has_fine_detail(self) -> bool {
        matches!(self, Material::Brow | Material::Iris | Material::Hair)
    }

    /// Whether pixels of this material count as "face" for landmark checks.
    pub fn is_face(self) -> bool {
        !matches!(self, Material::Hair | Material::Glasses | Material::Hand)
    }

    /// Blinn-Phong specular weight: wet and shiny parts shine more than skin.
    pub fn specularity(self) -> f32 {
        match self {
            Material::Skin | Material::Hand => 0.25,
            Material::Lips => 0.4,
            Material::Sclera | Material::Iris | Material::Pupil => 0.9,
            Material::Glasses => 0.8,
            Material::Teeth => 0.3,
            _ => 0.05,
        }
    }
}

/// Per-identity colours, linear RGB in [0, 1].
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Appearance {
    pub skin: [f32; 3],
    pub brow: [f32; 3],
    pub lips: [f32; 3],
    pub iris: [f32; 3],
    pub hair: [f32; 3],
    pub glasses: [f32; 3],
    /// Amplitude of the low-frequency skin blotches (0 = flat).
    pub skin_noise: f32,
    pub noise_seed: u32,
}

/// Skin tones from very light to very dark (linear RGB); identities mix two neighbours.
const SKIN_TONES: [[f32; 3]; 6] = [
    [0.93, 0.76, 0.66],
    [0.86, 0.64, 0.52],
    [0.76, 0.54, 0.42],
    [0.60, 0.40, 0.29],
    [0.43, 0.27, 0.19],
    [0.27, 0.17, 0.12],
];

const IRIS: [[f32; 3]; 5] = [
    [0.30, 0.18, 0.09],
    [0.16, 0.09, 0.05],
    [0.25, 0.40, 0.55],
    [0.30, 0.42, 0.25],
    [0.42, 0.38, 0.28],
];

fn mix(a: [f32; 3], b: [f32; 3], t: f32) -> [f32; 3] {
    [
        a[0] + (b[0] - a[0]) * t,
        a[1] + (b[1] - a[1]) * t,
        a[2] + (b[2] - a[2]) * t,
    ]
}

fn scale(a: [f32; 3], s: f32) -> [f32; 3] {
    a.map(|v| (v * s).clamp(0.0, 1.0))
}

impl Appearance {
    /// A random identity's colours.
    pub fn sample<R: Rng>(rng: &mut R) -> Self {
        let t = rng.gen_range(0.0..(SKIN_TONES.len() - 1) as f32);
        let i = t.floor() as usize;
        let mut skin = mix(SKIN_TONES[i], SKIN_TONES[i + 1], t - i as f32);
        // A little hue jitter so no two identities share a tone exactly.
        skin[0] *= rng.gen_range(0.95..1.05);
        skin[2] *= rng.gen_range(0.9..1.1);
        let hair_dark = rng.gen_range(0.05..0.6f32);
        let hair = mix([0.05, 0.04, 0.03], [0.55, 0.40, 0.22], hair_dark);
        let lips = mix(scale(skin, 0.75), [0.55, 0.22, 0.22], rng.gen_range(0.25..0.6));
        let iris = IRIS[rng.gen_range(0..IRIS.len())];
        let glasses = mix([0.02, 0.02, 0.02], [0.5, 0.3, 0.1], rng.gen_range(0.0..1.0));
        Appearance {
            skin: skin.map(|v| v.clamp(0.0, 1.0)),
            brow: mix(hair, scale(skin, 0.5), 0.3),
            lips,
            iris,
            hair,
            glasses,
            skin_noise: rng.gen_range(0.04..0.14),
            noise_seed: rng.gen(),
        }
    }

    /// Coarse skin blotches at solid texture coordinate `tc` (model units, millimetres).
    pub fn coarse_noise(&self, tc: [f32; 3]) -> f32 {
        noise::fbm3(self.noise_seed, tc.map(|v| v / 25.0), 3)
    }

    /// Fine streaks (brow hairs, iris fibres) at `tc`.
    pub fn fine_noise(&self, tc: [f32; 3]) -> f32 {
        noise::value3(self.noise_seed ^ 0x5bd1_e995, tc.map(|v| v / 1.5))
    }

    /// The two noise values that modulate albedo at `tc`: `[coarse, fine]`.
    pub fn surface_noise(&self, tc: [f32; 3]) -> [f32; 2] {
        [self.coarse_noise(tc), self.fine_noise(tc)]
    }

    /// The albedo of `material` given `surface_noise` at the point.
    pub fn albedo_with(&self, material: Material, noise: [f32; 2]) -> [f32; 3] {
        let coarse = |amp: f32, base: [f32; 3]| scale(base, 1.0 + amp * (2.0 * noise[0] - 1.0));
        let fine = |amp: f32, base: [f32; 3]| scale(base, 1.0 + amp * (2.0 * noise[1] - 1.0));
        match material {
            Material::Skin => coarse(self.skin_noise, self.skin),
            Material::Brow => fine(0.35, self.brow),
            Material::Lips => coarse(0.1, self.lips),
            Material::Sclera => [0.82, 0.78, 0.74],
            Material::Iris => fine(0.3, self.iris),
            Material::Pupil => [0.02, 0.02, 0.02],
            Material::Nostril => scale(self.skin, 0.25),
            Material::MouthInterior => [0.22, 0.07, 0.07],
            Material::Teeth => [0.85, 0.82, 0.72],
            Material::Hair => fine(0.4, self.hair),
            Material::Glasses => self.glasses,
            Material::Hand => coarse(self.skin_noise, scale(self.skin, 0.97)),
        }
    }

    /// The albedo of `material` at solid texture coordinate `tc`.
    pub fn albedo(&self, material: Material, tc: [f32; 3]) -> [f32; 3] {
        self.albedo_with(material, self.surface_noise(tc))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    #[test]
    fn albedos_stay_in_range_and_features_are_darker_than_skin() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
        for _ in 0..50 {
            let a = Appearance::sample(&mut rng);
            let lum = |c: [f32; 3]| 0.3 * c[0] + 0.59 * c[1] + 0.11 * c[2];
            let tc = [3.0, -20.0, 40.0];
            for m in [
                Material::Skin,
                Material::Brow,
                Material::Lips,
                Material::Iris,
                Material::Hair,
            ] {
                assert!(a.albedo(m, tc).iter().all(|v| (0.0..=1.0).contains(v)));
            }
            assert!(lum(a.albedo(Material::Pupil, tc)) < lum(a.albedo(Material::Sclera, tc)));
            assert!(lum(a.albedo(Material::Nostril, tc)) < lum(a.albedo(Material::Skin, tc)));
        }
    }
}
