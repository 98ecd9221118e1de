//! Ground-truth visibility labels: per pixel, what the camera sees there (the face model's
//! surface, the hand, the glasses, hair, a flat occluder, or nothing). The dense tracker's
//! occlusion test is scored against these.

use crate::render::Material;
use crate::scene::Render;

pub const BACKGROUND: u8 = 0;
/// Any surface of the face model (skin, lips, brows, eyes, mouth interior).
pub const FACE: u8 = 1;
pub const HAND: u8 = 2;
pub const GLASSES: u8 = 3;
/// The fringe and the hair volume.
pub const HAIR: u8 = 4;
/// A flat 2D occluder of the dataset kind (bars, hand blobs); off in the video configs.
pub const OCCLUDER: u8 = 5;

/// The label names by value, as written to `video.json`.
pub const NAMES: [(u8, &str); 6] = [
    (BACKGROUND, "background"),
    (FACE, "face"),
    (HAND, "hand"),
    (GLASSES, "glasses"),
    (HAIR, "hair"),
    (OCCLUDER, "occluder"),
];

pub fn label_of(material: Option<Material>) -> u8 {
    match material {
        None => BACKGROUND,
        Some(Material::Hand) => HAND,
        Some(Material::Glasses) => GLASSES,
        Some(Material::Hair) => HAIR,
        Some(_) => FACE,
    }
}

/// The label image of a rendered frame, row-major.
pub fn labels(r: &Render) -> Vec<u8> {
    r.materials
        .iter()
        .zip(&r.occluded)
        .map(|(&m, &occ)| if occ { OCCLUDER } else { label_of(m) })
        .collect()
}
