//! Convex-hull contour landmark sampling (Section 4.1.1, Fig. 4.1): the jaw-line landmarks are
//! not fixed vertices but follow the silhouette as the head turns. A predefined set of contour
//! vertices, organised into horizontal lines, is projected; the convex hull of the projection is
//! sampled uniformly between the hull points closest to the first and last candidate, and each
//! sample takes the index of the closest candidate vertex.

use serde::{Deserialize, Serialize};

/// Candidate contour vertices as ordered horizontal lines. `rows[0][0]` is where the contour
/// starts (for iBUG, the subject's right at ear level), `rows.last().last()` where it ends, and
/// the middle row lies on the part of the hull the contour runs through (the chin).
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct ContourRows {
    pub rows: Vec<Vec<usize>>,
}

impl ContourRows {
    pub fn vertices(&self) -> impl Iterator<Item = usize> + '_ {
        self.rows.iter().flatten().copied()
    }

    pub fn len(&self) -> usize {
        self.rows.iter().map(Vec::len).sum()
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
}

fn cross(o: [f64; 2], a: [f64; 2], b: [f64; 2]) -> f64 {
    (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])
}

/// Convex hull (Andrew's monotone chain) as indices into `points`, counter-clockwise in a
/// y-up frame (clockwise on screen), collinear points dropped. Non-finite points are ignored.
pub fn convex_hull(points: &[[f32; 2]]) -> Vec<usize> {
    // Sorted on packed order-preserving integer keys (x major, y minor): a contiguous sort
    // without indirection, since the fitter builds this hull at every re-association and the
    // comparison sort through the points was a tenth of a frame fit. Equal keys are equal points
    // (-0 and +0 are merged first), which dedup then merges as before.
    let order_key = |v: f32| {
        let b = (v + 0.0).to_bits();
        if b >> 31 == 1 {
            !b
        } else {
            b | 1 << 31
        }
    };
    let mut keyed: Vec<(u64, usize)> = (0..points.len())
        .filter(|&i| points[i][0].is_finite() && points[i][1].is_finite())
        .map(|i| {
            (
                (u64::from(order_key(points[i][0])) << 32) | u64::from(order_key(points[i][1])),
                i,
            )
        })
        .collect();
    keyed.sort_unstable();
    keyed.dedup_by_key(|k| k.0);
    let idx: Vec<usize> = keyed.into_iter().map(|k| k.1).collect();
    let p = |i: usize| [points[i][0] as f64, points[i][1] as f64];
    if idx.len() < 3 {
        return idx;
    }
    let mut hull: Vec<usize> = Vec::with_capacity(2 * idx.len());
    for pass in 0..2 {
        let start = hull.len();
        let iter: Box<dyn Iterator<Item = &usize>> = if pass == 0 {
            Box::new(idx.iter())
        } else {
            Box::new(idx.iter().rev())
        };
        for &i in iter {
            while hull.len() >= start + 2
                && cross(p(hull[hull.len() - 2]), p(hull[hull.len() - 1]), p(i)) <= 0.0
            {
                hull.pop();
            }
            hull.push(i);
        }
        // The last point of each chain is the first of the next.
        hull.pop();
    }
    hull
}

fn dist2(a: [f32; 2], b: [f32; 2]) -> f32 {
    (a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2)
}

/// The first of the closest points (each distance computed once: this scan over all
/// candidates runs for every contour sample).
fn nearest(points: &[[f32; 2]], among: impl Iterator<Item = usize>, q: [f32; 2]) -> Option<usize> {
    let mut best: Option<(usize, f32)> = None;
    for i in among {
        let d = dist2(points[i], q);
        match best {
            Some((_, bd)) if !d.total_cmp(&bd).is_lt() => {}
            _ => best = Some((i, d)),
        }
    }
    best.map(|(i, _)| i)
}

/// The `n` contour vertices for the current projection (Fig. 4.1). Returns an empty vector
/// when `rows` has no vertices.
pub fn sample_contour(rows: &ContourRows, project: impl Fn(usize) -> [f32; 2], n: usize) -> Vec<usize> {
    let cand: Vec<usize> = rows.vertices().collect();
    if cand.is_empty() || n == 0 {
        return Vec::new();
    }
    let pts: Vec<[f32; 2]> = cand.iter().map(|&v| project(v)).collect();
    let hull = convex_hull(&pts);
    if hull.is_empty() {
        return vec![cand[0]; n];
    }
    let first = pts[0];
    let last = pts[pts.len() - 1];
    let mid_row = &rows.rows[rows.rows.len() / 2];
    let mid_offset: usize = rows.rows[..rows.rows.len() / 2].iter().map(Vec::len).sum();
    let mid = if mid_row.is_empty() {
        first
    } else {
        let s = (mid_offset..mid_offset + mid_row.len())
            .fold([0.0f32; 2], |s, k| [s[0] + pts[k][0], s[1] + pts[k][1]]);
        [s[0] / mid_row.len() as f32, s[1] / mid_row.len() as f32]
    };
    let m = hull.len();
    let pos = |target: [f32; 2]| {
        (0..m).min_by(|&a, &b| dist2(pts[hull[a]], target).total_cmp(&dist2(pts[hull[b]], target)))
    };
    let (Some(i_first), Some(i_last), Some(i_mid)) = (pos(first), pos(last), pos(mid)) else {
        return vec![cand[0]; n];
    };
    // Of the two hull arcs between the end points, take the one through the middle row.
    let forward: Vec<usize> = {
        let steps = (i_last + m - i_first) % m;
        let steps = if steps == 0 { m } else { steps };
        (0..=steps).map(|k| hull[(i_first + k) % m]).collect()
    };
    let backward: Vec<usize> = {
        let steps = (i_first + m - i_last) % m;
        let steps = if steps == 0 { m } else { steps };
        (0..=steps)
            .map(|k| hull[(i_first + m * (steps + 1) - k) % m])
            .collect()
    };
    let arc = if forward.contains(&hull[i_mid]) {
        forward
    } else {
        backward
    };

    let arc_pts: Vec<[f32; 2]> = arc.iter().map(|&k| pts[k]).collect();
    let mut cum = vec![0.0f32; arc_pts.len()];
    for k in 1..arc_pts.len() {
        cum[k] = cum[k - 1] + dist2(arc_pts[k - 1], arc_pts[k]).sqrt();
    }
    let total = cum[cum.len() - 1];
    (0..n)
        .map(|s| {
            let t = if n == 1 {
                0.0
            } else {
                total * s as f32 / (n - 1) as f32
            };
            let seg = cum.partition_point(|&c| c < t).clamp(1, arc_pts.len().max(2) - 1);
            let q = if arc_pts.len() == 1 {
                arc_pts[0]
            } else {
                let (c0, c1) = (cum[seg - 1], cum[seg]);
                let w = if c1 > c0 { (t - c0) / (c1 - c0) } else { 0.0 };
                let (a, b) = (arc_pts[seg - 1], arc_pts[seg]);
                [a[0] + w * (b[0] - a[0]), a[1] + w * (b[1] - a[1])]
            };
            let k = nearest(&pts, 0..pts.len(), q).unwrap_or(0);
            cand[k]
        })
        .collect()
}

/// Distance from `q` to the closed polygon through `poly` (for checks of hull membership).
pub fn distance_to_polygon(poly: &[[f32; 2]], q: [f32; 2]) -> f32 {
    let m = poly.len();
    if m == 0 {
        return f32::INFINITY;
    }
    if m == 1 {
        return dist2(poly[0], q).sqrt();
    }
    (0..m)
        .map(|k| {
            let (a, b) = (poly[k], poly[(k + 1) % m]);
            let (dx, dy) = (b[0] - a[0], b[1] - a[1]);
            let l2 = dx * dx + dy * dy;
            let w = if l2 > 0.0 {
                (((q[0] - a[0]) * dx + (q[1] - a[1]) * dy) / l2).clamp(0.0, 1.0)
            } else {
                0.0
            };
            dist2([a[0] + w * dx, a[1] + w * dy], q).sqrt()
        })
        .fold(f32::INFINITY, f32::min)
}
