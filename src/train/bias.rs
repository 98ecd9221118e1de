//! Signed landmark offsets per landmark group: the systematic part of the error that the NME
//! hides. A horizontal mirroring bias (flipped training faces whose annotations follow another
//! pixel convention than the originals) shows as the same-signed horizontal offset in every
//! group.

use crate::scheme::LandmarkScheme;
use crate::shape::Shape;
use crate::{Error, Result};
use serde::Serialize;

/// The mean signed offset `prediction - truth` of one group, in pixels and as a fraction of
/// the faces' normalising distance.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct GroupOffset {
    pub group: String,
    /// Mean of `x_pred - x_truth` over the group's points and all faces, pixels.
    pub dx: f64,
    /// Mean of `y_pred - y_truth`, pixels.
    pub dy: f64,
    /// The same, each face's offset divided by its normalising distance (a fraction).
    pub dx_norm: f64,
    pub dy_norm: f64,
}

/// Mean signed offsets per group of `scheme` over `(prediction, truth, normalising distance)`
/// triples; the last row, `all`, averages every point.
pub fn group_offsets(scheme: &LandmarkScheme, faces: &[(Shape, Shape, f64)]) -> Result<Vec<GroupOffset>> {
    if faces.is_empty() {
        return Err(Error::invalid(
            "faces",
            0,
            "need at least one face to average offsets",
        ));
    }
    for (p, t, _) in faces {
        if p.len() != scheme.n_points || t.len() != scheme.n_points {
            return Err(Error::Dimension {
                context: format!("signed offsets for scheme {}", scheme.name),
                expected: scheme.n_points,
                got: p.len().min(t.len()),
            });
        }
    }
    let mut groups: Vec<(String, std::ops::Range<usize>)> = scheme
        .groups
        .iter()
        .map(|g| (g.name.clone(), g.range()))
        .collect();
    groups.push(("all".into(), 0..scheme.n_points));
    Ok(groups
        .into_iter()
        .map(|(name, range)| {
            let (mut dx, mut dy, mut nx, mut ny) = (0.0, 0.0, 0.0, 0.0);
            for (p, t, norm) in faces {
                for i in range.clone() {
                    let (a, b) = (p.point(i), t.point(i));
                    let (ex, ey) = ((a[0] - b[0]) as f64, (a[1] - b[1]) as f64);
                    dx += ex;
                    dy += ey;
                    nx += ex / *norm;
                    ny += ey / *norm;
                }
            }
            let n = (faces.len() * range.len()).max(1) as f64;
            GroupOffset {
                group: name,
                dx: dx / n,
                dy: dy / n,
                dx_norm: nx / n,
                dy_norm: ny / n,
            }
        })
        .collect())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn offsets_are_the_mean_signed_differences_per_group() {
        let scheme = LandmarkScheme::five_point();
        let truth = Shape::from_points(&[[0.0, 0.0], [10.0, 0.0], [5.0, 5.0], [2.0, 9.0], [8.0, 9.0]]);
        // Face 1 moved by (+1, -2), face 2 by (+3, 0) on its first point only.
        let mut a = truth.clone();
        a.as_flat_mut().chunks_exact_mut(2).for_each(|p| {
            p[0] += 1.0;
            p[1] -= 2.0;
        });
        let mut b = truth.clone();
        b.set_point(0, [3.0, 0.0]);
        let rows = group_offsets(&scheme, &[(a, truth.clone(), 10.0), (b, truth, 20.0)]).unwrap();
        let all = rows.last().unwrap();
        assert_eq!(all.group, "all");
        assert!((all.dx - (5.0 + 3.0) / 10.0).abs() < 1e-12);
        assert!((all.dy - (-10.0) / 10.0).abs() < 1e-12);
        assert!((all.dx_norm - (5.0 / 10.0 + 3.0 / 20.0) / 10.0).abs() < 1e-12);
        assert!(group_offsets(&scheme, &[]).is_err());
    }
}
