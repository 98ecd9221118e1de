//! Random cluttered backgrounds: a two-colour gradient, value-noise texture, and rectangles,
//! circles and lines. A background is a pure function of its seed.

use super::noise;
use super::Canvas;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;

enum Clutter {
    Rect {
        centre: [f32; 2],
        half: [f32; 2],
        /// Sine and cosine of the rotation.
        sin_cos: (f32, f32),
    },
    Circle {
        centre: [f32; 2],
        radius: f32,
    },
    Line {
        a: [f32; 2],
        b: [f32; 2],
        half_width: f32,
    },
}

impl Clutter {
    fn contains(&self, p: [f32; 2]) -> bool {
        match *self {
            Clutter::Rect {
                centre,
                half,
                sin_cos,
            } => {
                let (s, c) = sin_cos;
                let d = [p[0] - centre[0], p[1] - centre[1]];
                let u = c * d[0] + s * d[1];
                let v = -s * d[0] + c * d[1];
                u.abs() <= half[0] && v.abs() <= half[1]
            }
            Clutter::Circle { centre, radius } => {
                let d = [p[0] - centre[0], p[1] - centre[1]];
                d[0] * d[0] + d[1] * d[1] <= radius * radius
            }
            Clutter::Line { a, b, half_width } => segment_distance(p, a, b) <= half_width,
        }
    }
}

pub(crate) fn segment_distance(p: [f32; 2], a: [f32; 2], b: [f32; 2]) -> f32 {
    let ab = [b[0] - a[0], b[1] - a[1]];
    let ap = [p[0] - a[0], p[1] - a[1]];
    let len2 = ab[0] * ab[0] + ab[1] * ab[1];
    let t = if len2 > 0.0 {
        ((ap[0] * ab[0] + ap[1] * ab[1]) / len2).clamp(0.0, 1.0)
    } else {
        0.0
    };
    let d = [ap[0] - t * ab[0], ap[1] - t * ab[1]];
    (d[0] * d[0] + d[1] * d[1]).sqrt()
}

fn random_colour(rng: &mut ChaCha8Rng) -> [f32; 3] {
    let v = rng.gen_range(0.03f32..0.8);
    let sat = rng.gen_range(0.0f32..0.7);
    [0, 1, 2].map(|_| (v * (1.0 - sat + sat * rng.gen_range(0.0f32..2.0))).clamp(0.0, 1.0))
}

/// Fills `canvas` with the background of `seed`.
pub fn paint(seed: u64, canvas: &mut Canvas) {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let (w, h) = (canvas.width as f32, canvas.height as f32);
    let size = w.max(h);
    let c0 = random_colour(&mut rng);
    let c1 = random_colour(&mut rng);
    let angle = rng.gen_range(0.0f32..std::f32::consts::TAU);
    let dir = [angle.cos() / size, angle.sin() / size];
    let noise_seed: u32 = rng.gen();
    let noise_freq = rng.gen_range(2.0f32..12.0) / size;
    let noise_amp = rng.gen_range(0.0f32..0.35);
    let n_clutter = rng.gen_range(0..12);
    let clutter: Vec<(Clutter, [f32; 3])> = (0..n_clutter)
        .map(|_| {
            let centre = [rng.gen_range(0.0..w), rng.gen_range(0.0..h)];
            let shape = match rng.gen_range(0..3) {
                0 => Clutter::Rect {
                    centre,
                    half: [rng.gen_range(0.02..0.3) * size, rng.gen_range(0.02..0.3) * size],
                    sin_cos: rng.gen_range(0.0f32..std::f32::consts::PI).sin_cos(),
                },
                1 => Clutter::Circle {
                    centre,
                    radius: rng.gen_range(0.02..0.2) * size,
                },
                _ => Clutter::Line {
                    a: centre,
                    b: [rng.gen_range(0.0..w), rng.gen_range(0.0..h)],
                    half_width: rng.gen_range(0.003..0.02) * size,
                },
            };
            (shape, random_colour(&mut rng))
        })
        .collect();
    // The texture is smooth at the pixel scale: evaluate it on a 4-pixel lattice and
    // interpolate bilinearly.
    const STEP: usize = 4;
    let width = canvas.width;
    let (gw, gh) = (canvas.width / STEP + 2, canvas.height / STEP + 2);
    let grid: Vec<f32> = (0..gw * gh)
        .map(|k| {
            let (gx, gy) = ((k % gw * STEP) as f32, (k / gw * STEP) as f32);
            noise::fbm3(noise_seed, [gx * noise_freq, gy * noise_freq, 0.5], 3)
        })
        .collect();
    canvas
        .data
        .par_chunks_mut(width)
        .enumerate()
        .for_each(|(y, row)| {
            let (gy, fy) = (y / STEP, (y % STEP) as f32 / STEP as f32);
            for (x, out) in row.iter_mut().enumerate() {
                let p = [x as f32, y as f32];
                let t = (0.5 + (p[0] - 0.5 * w) * dir[0] + (p[1] - 0.5 * h) * dir[1]).clamp(0.0, 1.0);
                let mut c = [0, 1, 2].map(|k| c0[k] + (c1[k] - c0[k]) * t);
                for (shape, colour) in &clutter {
                    if shape.contains(p) {
                        c = *colour;
                    }
                }
                let (gx, fx) = (x / STEP, (x % STEP) as f32 / STEP as f32);
                let g = |i: usize, j: usize| grid[(gy + j) * gw + gx + i];
                let n = (1.0 - fy) * ((1.0 - fx) * g(0, 0) + fx * g(1, 0))
                    + fy * ((1.0 - fx) * g(0, 1) + fx * g(1, 1));
                let m = 1.0 + noise_amp * (2.0 * n - 1.0);
                *out = c.map(|v| (v * m).clamp(0.0, 1.0));
            }
        });
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn backgrounds_are_a_function_of_the_seed() {
        let mut a = Canvas::new(40, 30, [0.0; 3]);
        let mut b = Canvas::new(40, 30, [0.0; 3]);
        paint(9, &mut a);
        paint(9, &mut b);
        assert_eq!(a, b);
        paint(10, &mut b);
        assert_ne!(a, b);
        assert!(a.data.iter().all(|p| p.iter().all(|v| (0.0..=1.0).contains(v))));
    }

    #[test]
    fn segment_distance_by_hand() {
        assert!((segment_distance([1.0, 1.0], [0.0, 0.0], [2.0, 0.0]) - 1.0).abs() < 1e-6);
        assert!((segment_distance([5.0, 4.0], [0.0, 0.0], [2.0, 0.0]) - 5.0).abs() < 1e-6);
    }
}
