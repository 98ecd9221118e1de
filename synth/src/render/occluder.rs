//! Occluders drawn in front of the face: hand-like blobs (a palm and five fingers) and bars.
//! They write colour and depth, and hide the landmarks under them.

use super::background::segment_distance;
use super::Canvas;
use serde::{Deserialize, Serialize};

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum OccluderShape {
    /// A palm of width `scale` pixels centred at `centre`, fingers pointing along `angle`
    /// (radians, 0 = up in the image).
    Hand {
        centre: [f32; 2],
        scale: f32,
        angle: f32,
    },
    /// A straight bar (a pen, a microphone, a strap) from `a` to `b`.
    Bar {
        a: [f32; 2],
        b: [f32; 2],
        half_width: f32,
    },
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Occluder {
    pub shape: OccluderShape,
    /// Linear RGB albedo.
    pub colour: [f32; 3],
    /// Camera-space depth written into the depth map (in front of the face).
    pub depth: f32,
}

/// Hand parts in palm-width units, fingers along -y: (segment start, end, radius).
const HAND: [([f32; 2], [f32; 2], f32); 6] = [
    ([0.0, -0.05], [0.0, 0.15], 0.42),
    ([-0.31, -0.35], [-0.35, -1.0], 0.085),
    ([-0.11, -0.4], [-0.12, -1.2], 0.09),
    ([0.11, -0.4], [0.12, -1.15], 0.09),
    ([0.31, -0.35], [0.35, -0.95], 0.085),
    ([0.4, 0.05], [0.8, -0.4], 0.12),
];

impl OccluderShape {
    /// Signed distance in pixels (negative inside), and a scale for the rounded shading.
    pub fn distance(&self, p: [f32; 2]) -> (f32, f32) {
        match *self {
            OccluderShape::Hand { centre, scale, angle } => {
                let (s, c) = angle.sin_cos();
                let d = [(p[0] - centre[0]) / scale, (p[1] - centre[1]) / scale];
                let q = [c * d[0] + s * d[1], -s * d[0] + c * d[1]];
                let dist = HAND
                    .iter()
                    .map(|(a, b, r)| segment_distance(q, *a, *b) - r)
                    .fold(f32::INFINITY, f32::min);
                (dist * scale, 0.12 * scale)
            }
            OccluderShape::Bar { a, b, half_width } => (segment_distance(p, a, b) - half_width, half_width),
        }
    }

    /// Whether the pixel centre `p` is covered.
    pub fn covers(&self, p: [f32; 2]) -> bool {
        self.distance(p).0 < 0.0
    }

    /// A conservative pixel box around the shape.
    fn bounds(&self) -> [f32; 4] {
        match *self {
            OccluderShape::Hand { centre, scale, .. } => {
                let r = 1.4 * scale;
                [centre[0] - r, centre[1] - r, centre[0] + r, centre[1] + r]
            }
            OccluderShape::Bar { a, b, half_width } => [
                a[0].min(b[0]) - half_width,
                a[1].min(b[1]) - half_width,
                a[0].max(b[0]) + half_width,
                a[1].max(b[1]) + half_width,
            ],
        }
    }
}

/// Draws the occluders over `canvas` in order, writes their depth into `depth`, and returns the
/// per-pixel mask of occluded pixels.
pub fn paint(occluders: &[Occluder], canvas: &mut Canvas, depth: &mut [f32]) -> Vec<bool> {
    let (w, h) = (canvas.width, canvas.height);
    let mut mask = vec![false; w * h];
    for occ in occluders {
        let b = occ.shape.bounds();
        let x0 = b[0].floor().max(0.0) as usize;
        let y0 = b[1].floor().max(0.0) as usize;
        let x1 = (b[2].ceil().max(0.0) as usize).min(w);
        let y1 = (b[3].ceil().max(0.0) as usize).min(h);
        for y in y0..y1 {
            for x in x0..x1 {
                let (d, round) = occ.shape.distance([x as f32, y as f32]);
                // Half a pixel of soft edge so outlines are not jagged.
                let alpha = (0.5 - d).clamp(0.0, 1.0);
                if alpha <= 0.0 {
                    continue;
                }
                let i = y * w + x;
                let bulge = (-d / round).clamp(0.0, 1.0).sqrt();
                let shade = 0.45 + 0.55 * bulge;
                let c = occ.colour.map(|v| v * shade);
                let px = &mut canvas.data[i];
                *px = [0, 1, 2].map(|k| px[k] + alpha * (c[k] - px[k]));
                if d < 0.0 {
                    mask[i] = true;
                    depth[i] = depth[i].min(occ.depth);
                }
            }
        }
    }
    mask
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_bar_covers_its_pixels_and_writes_its_depth() {
        let occ = Occluder {
            shape: OccluderShape::Bar {
                a: [2.0, 5.0],
                b: [17.0, 5.0],
                half_width: 1.5,
            },
            colour: [0.5; 3],
            depth: 42.0,
        };
        let mut canvas = Canvas::new(20, 10, [0.0; 3]);
        let mut depth = vec![f32::INFINITY; 200];
        let mask = paint(&[occ], &mut canvas, &mut depth);
        for y in 0..10 {
            for x in 0..20 {
                // The bar is a capsule: its rounded ends reach one pixel past a and b.
                let inside = (1..=18).contains(&x) && (4..=6).contains(&y);
                assert_eq!(mask[y * 20 + x], inside, "({x},{y})");
                assert_eq!(depth[y * 20 + x] == 42.0, inside);
            }
        }
    }

    #[test]
    fn a_hand_covers_its_palm_and_fingertips_but_not_between_fingers() {
        let hand = OccluderShape::Hand {
            centre: [50.0, 50.0],
            scale: 40.0,
            angle: 0.0,
        };
        assert!(hand.covers([50.0, 50.0]));
        assert!(hand.covers([50.0 - 0.12 * 40.0, 50.0 - 1.15 * 40.0]));
        assert!(!hand.covers([50.0, 50.0 - 1.1 * 40.0]));
        assert!(!hand.covers([50.0, 50.0 + 40.0]));
    }
}
