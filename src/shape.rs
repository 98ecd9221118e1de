//! Landmark shapes, bounding boxes and 2D similarity transforms.
//!
//! In-memory pixel convention (used everywhere in facecap): 0-based, x right, y down, the centre
//! of the top-left pixel is (0, 0). iBUG `.pts` files are 1-based (centre of the top-left pixel
//! is (1, 1)); `io::pts` converts once at the file boundary.

use serde::{Deserialize, Serialize};

/// A set of 2D landmarks, stored interleaved `[x0, y0, x1, y1, ...]` so it can be used directly
/// as a regression target vector.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Shape {
    coords: Vec<f32>,
}

impl Shape {
    pub fn from_points(points: &[[f32; 2]]) -> Self {
        Shape {
            coords: points.iter().flat_map(|p| [p[0], p[1]]).collect(),
        }
    }

    /// From interleaved coordinates; `None` when the length is odd.
    pub fn from_flat(coords: Vec<f32>) -> Option<Self> {
        coords.len().is_multiple_of(2).then_some(Shape { coords })
    }

    pub fn zeros(n_points: usize) -> Self {
        Shape {
            coords: vec![0.0; 2 * n_points],
        }
    }

    pub fn len(&self) -> usize {
        self.coords.len() / 2
    }

    pub fn is_empty(&self) -> bool {
        self.coords.is_empty()
    }

    pub fn point(&self, i: usize) -> [f32; 2] {
        [self.coords[2 * i], self.coords[2 * i + 1]]
    }

    pub fn set_point(&mut self, i: usize, p: [f32; 2]) {
        self.coords[2 * i] = p[0];
        self.coords[2 * i + 1] = p[1];
    }

    pub fn points(&self) -> impl Iterator<Item = [f32; 2]> + '_ {
        self.coords.chunks_exact(2).map(|c| [c[0], c[1]])
    }

    pub fn as_flat(&self) -> &[f32] {
        &self.coords
    }

    pub fn as_flat_mut(&mut self) -> &mut [f32] {
        &mut self.coords
    }

    pub fn into_flat(self) -> Vec<f32> {
        self.coords
    }

    pub fn centroid(&self) -> [f32; 2] {
        let n = self.len().max(1) as f32;
        let (sx, sy) = self
            .points()
            .fold((0.0, 0.0), |(sx, sy), p| (sx + p[0], sy + p[1]));
        [sx / n, sy / n]
    }

    /// Mean of the points with the given indices (an eye centre, say).
    pub fn mean_of(&self, idx: &[usize]) -> [f32; 2] {
        let n = idx.len().max(1) as f32;
        let (sx, sy) = idx.iter().fold((0.0, 0.0), |(sx, sy), &i| {
            let p = self.point(i);
            (sx + p[0], sy + p[1])
        });
        [sx / n, sy / n]
    }

    /// The tight axis-aligned box around the points.
    pub fn bbox(&self) -> BBox {
        let mut lo = [f32::INFINITY; 2];
        let mut hi = [f32::NEG_INFINITY; 2];
        for p in self.points() {
            for k in 0..2 {
                lo[k] = lo[k].min(p[k]);
                hi[k] = hi[k].max(p[k]);
            }
        }
        BBox::new(lo[0], lo[1], hi[0] - lo[0], hi[1] - lo[1])
    }

    pub fn transformed(&self, t: &Similarity2) -> Shape {
        Shape {
            coords: self
                .points()
                .flat_map(|p| {
                    let q = t.apply(p);
                    [q[0], q[1]]
                })
                .collect(),
        }
    }

    /// The shape of a horizontally flipped image: `x -> axis - x`, and point `i` renumbered to
    /// `mirror[i]` (the scheme's left-right permutation; points past its end keep their index).
    pub fn mirrored(&self, axis: f32, mirror: &[usize]) -> Shape {
        let mut out = self.clone();
        for i in 0..self.len() {
            let p = self.point(i);
            out.set_point(mirror.get(i).copied().unwrap_or(i), [axis - p[0], p[1]]);
        }
        out
    }

    /// Every coordinate finite (no NaN or infinity).
    pub fn is_finite(&self) -> bool {
        self.coords.iter().all(|v| v.is_finite())
    }
}

/// An axis-aligned box in pixels: top-left corner and size, 0-based as `Shape`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct BBox {
    pub x: f32,
    pub y: f32,
    pub width: f32,
    pub height: f32,
}

impl BBox {
    pub fn new(x: f32, y: f32, width: f32, height: f32) -> Self {
        BBox { x, y, width, height }
    }

    pub fn centre(&self) -> [f32; 2] {
        [self.x + 0.5 * self.width, self.y + 0.5 * self.height]
    }

    pub fn diagonal(&self) -> f32 {
        self.width.hypot(self.height)
    }

    /// The box scaled about its centre.
    pub fn scaled(&self, s: f32) -> BBox {
        let c = self.centre();
        let (w, h) = (self.width * s, self.height * s);
        BBox::new(c[0] - 0.5 * w, c[1] - 0.5 * h, w, h)
    }

    /// The box of a horizontally flipped image (`x -> axis - x`).
    pub fn mirrored(&self, axis: f32) -> BBox {
        BBox::new(axis - self.x - self.width, self.y, self.width, self.height)
    }

    pub fn is_valid(&self) -> bool {
        [self.x, self.y, self.width, self.height]
            .iter()
            .all(|v| v.is_finite())
            && self.width > 0.0
            && self.height > 0.0
    }
}

/// A 2D similarity `p' = s R(theta) p + t`, stored as `a = s cos(theta)`, `b = s sin(theta)`:
/// `x' = a x - b y + tx`, `y' = b x + a y + ty`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Similarity2 {
    pub a: f32,
    pub b: f32,
    pub tx: f32,
    pub ty: f32,
}

impl Default for Similarity2 {
    fn default() -> Self {
        Self::identity()
    }
}

impl Similarity2 {
    pub fn identity() -> Self {
        Similarity2 {
            a: 1.0,
            b: 0.0,
            tx: 0.0,
            ty: 0.0,
        }
    }

    pub fn from_parts(scale: f32, angle: f32, tx: f32, ty: f32) -> Self {
        Similarity2 {
            a: scale * angle.cos(),
            b: scale * angle.sin(),
            tx,
            ty,
        }
    }

    pub fn scale(&self) -> f32 {
        self.a.hypot(self.b)
    }

    pub fn angle(&self) -> f32 {
        self.b.atan2(self.a)
    }

    pub fn apply(&self, p: [f32; 2]) -> [f32; 2] {
        [
            self.a * p[0] - self.b * p[1] + self.tx,
            self.b * p[0] + self.a * p[1] + self.ty,
        ]
    }

    /// Only the rotation and scale (for displacement vectors).
    pub fn apply_linear(&self, v: [f32; 2]) -> [f32; 2] {
        [self.a * v[0] - self.b * v[1], self.b * v[0] + self.a * v[1]]
    }

    pub fn inverse(&self) -> Similarity2 {
        let d = self.a * self.a + self.b * self.b;
        let (ia, ib) = (self.a / d, -self.b / d);
        Similarity2 {
            a: ia,
            b: ib,
            tx: -(ia * self.tx - ib * self.ty),
            ty: -(ib * self.tx + ia * self.ty),
        }
    }

    /// `self.then(other)` applies `self` first, then `other`.
    pub fn then(&self, other: &Similarity2) -> Similarity2 {
        Similarity2 {
            a: other.a * self.a - other.b * self.b,
            b: other.b * self.a + other.a * self.b,
            tx: other.a * self.tx - other.b * self.ty + other.tx,
            ty: other.b * self.tx + other.a * self.ty + other.ty,
        }
    }

    /// The least-squares similarity taking `from` onto `to` (Umeyama / Procrustes, closed form).
    /// Falls back to the identity when `from` has no spread.
    pub fn fit(from: &Shape, to: &Shape) -> Similarity2 {
        debug_assert_eq!(from.len(), to.len());
        let cf = from.centroid();
        let ct = to.centroid();
        let (mut sxx, mut sab, mut sba) = (0.0f64, 0.0f64, 0.0f64);
        for (p, q) in from.points().zip(to.points()) {
            let (px, py) = ((p[0] - cf[0]) as f64, (p[1] - cf[1]) as f64);
            let (qx, qy) = ((q[0] - ct[0]) as f64, (q[1] - ct[1]) as f64);
            sxx += px * px + py * py;
            sab += px * qx + py * qy;
            sba += px * qy - py * qx;
        }
        if sxx <= f64::EPSILON {
            return Similarity2 {
                a: 1.0,
                b: 0.0,
                tx: ct[0] - cf[0],
                ty: ct[1] - cf[1],
            };
        }
        let a = (sab / sxx) as f32;
        let b = (sba / sxx) as f32;
        Similarity2 {
            a,
            b,
            tx: ct[0] - (a * cf[0] - b * cf[1]),
            ty: ct[1] - (b * cf[0] + a * cf[1]),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn close(a: [f32; 2], b: [f32; 2]) -> bool {
        (a[0] - b[0]).abs() < 1e-4 && (a[1] - b[1]).abs() < 1e-4
    }

    #[test]
    fn fit_recovers_a_known_similarity() {
        let from = Shape::from_points(&[[0.0, 0.0], [10.0, 0.0], [3.0, 7.0], [-2.0, 4.0]]);
        let t = Similarity2::from_parts(1.7, 0.4, 5.0, -3.0);
        let to = from.transformed(&t);
        let fit = Similarity2::fit(&from, &to);
        assert!((fit.scale() - 1.7).abs() < 1e-5);
        assert!((fit.angle() - 0.4).abs() < 1e-5);
        assert!((fit.tx - 5.0).abs() < 1e-4 && (fit.ty + 3.0).abs() < 1e-4);
    }

    #[test]
    fn inverse_and_compose_are_consistent() {
        let t = Similarity2::from_parts(0.6, -1.1, 2.0, 9.0);
        let u = Similarity2::from_parts(2.5, 0.3, -4.0, 1.0);
        let p = [3.5, -7.25];
        assert!(close(t.inverse().apply(t.apply(p)), p));
        assert!(close(t.then(&u).apply(p), u.apply(t.apply(p))));
    }

    #[test]
    fn bbox_and_centroid_of_a_square() {
        let s = Shape::from_points(&[[1.0, 2.0], [5.0, 2.0], [5.0, 6.0], [1.0, 6.0]]);
        assert_eq!(s.bbox(), BBox::new(1.0, 2.0, 4.0, 4.0));
        assert!(close(s.centroid(), [3.0, 4.0]));
        assert!(close(s.mean_of(&[0, 1]), [3.0, 2.0]));
    }
}
