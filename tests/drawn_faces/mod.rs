//! Small procedurally drawn faces shared by the cascade tests: dark blobs at the landmarks of a
//! 9-point face on a noisy background, turned left or right by a planted yaw.

#![allow(dead_code)]

use facecap::{BBox, Shape, Similarity2};
use image::GrayImage;
use rand::Rng;
use rand_chacha::ChaCha8Rng;

pub const SIDE: u32 = 128;

/// Face points in a unit frame: outline (4), eyes (2), nose, mouth corners (2).
pub fn face_points(yaw: f32) -> Vec<[f32; 2]> {
    // Yaw moves the inner features sideways and squeezes the far cheek.
    let s = 0.18 * yaw;
    vec![
        [-0.5 + 0.1 * yaw.max(0.0), 0.0],
        [0.5 + 0.1 * yaw.min(0.0), 0.0],
        [0.0 + 0.5 * s, 0.55],
        [0.0, -0.55],
        [-0.22 + s, -0.15],
        [0.22 + s, -0.15],
        [0.0 + 1.6 * s, 0.1],
        [-0.18 + s, 0.3],
        [0.18 + s, 0.3],
    ]
}

pub struct Drawn {
    pub image: GrayImage,
    pub truth: Shape,
    pub bbox: BBox,
    pub yaw: f32,
}

pub fn draw(rng: &mut ChaCha8Rng, yaw: f32) -> Drawn {
    let size = rng.gen_range(50.0..60.0f32);
    let angle = rng.gen_range(-0.1..0.1f32);
    let c = [
        64.0 + rng.gen_range(-4.0..4.0f32),
        64.0 + rng.gen_range(-4.0..4.0f32),
    ];
    let t = Similarity2::from_parts(size, angle, c[0], c[1]);
    let pts: Vec<[f32; 2]> = face_points(yaw)
        .iter()
        .map(|p| {
            t.apply([
                p[0] + rng.gen_range(-0.01..0.01),
                p[1] + rng.gen_range(-0.01..0.01),
            ])
        })
        .collect();
    let truth = Shape::from_points(&pts);
    let mut image = GrayImage::new(SIDE, SIDE);
    for (x, y, px) in image.enumerate_pixels_mut() {
        let (fx, fy) = (x as f32, y as f32);
        let mut v = 200.0 + rng.gen_range(-10.0..10.0f32);
        for (k, p) in pts.iter().enumerate() {
            let r = if k < 4 { 3.0 } else { 2.5 };
            let d2 = (fx - p[0]).powi(2) + (fy - p[1]).powi(2);
            v -= 150.0 * (-d2 / (2.0 * r * r)).exp();
        }
        px.0 = [v.clamp(0.0, 255.0) as u8];
    }
    let b = truth.bbox();
    let bbox = BBox::new(b.x - 2.0, b.y - 2.0, b.width + 4.0, b.height + 4.0);
    Drawn {
        image,
        truth,
        bbox,
        yaw,
    }
}

/// A face turned left or right (random sign) by 0.4-1.0 of the planted yaw.
pub fn draw_random(rng: &mut ChaCha8Rng) -> Drawn {
    let yaw = if rng.gen::<bool>() { 1.0 } else { -1.0 } * rng.gen_range(0.4..1.0f32);
    draw(rng, yaw)
}
