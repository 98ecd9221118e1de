//! Landmark schemes: how many points, their named groups, the points that define the
//! normalisation distances, and the left-right mirror permutation.
//!
//! iBUG 68 (0-based): jaw 0-16, right brow 17-21, left brow 22-26, nose bridge 27-30,
//! lower nose 31-35, right eye 36-41, left eye 42-47, outer lip 48-59, inner lip 60-67.
//! "Right"/"left" are the subject's, as in 300-W (the subject's right eye is on the image left).

use serde::{Deserialize, Serialize};
use std::ops::Range;

#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct LandmarkGroup {
    pub name: String,
    pub start: usize,
    pub end: usize,
}

impl LandmarkGroup {
    fn new(name: &str, r: Range<usize>) -> Self {
        LandmarkGroup {
            name: name.to_string(),
            start: r.start,
            end: r.end,
        }
    }

    pub fn range(&self) -> Range<usize> {
        self.start..self.end
    }
}

#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct LandmarkScheme {
    pub name: String,
    pub n_points: usize,
    pub groups: Vec<LandmarkGroup>,
    /// Points whose mean is the pupil (eye centre) of the image-left eye.
    pub left_eye: Vec<usize>,
    /// Points whose mean is the pupil of the image-right eye.
    pub right_eye: Vec<usize>,
    /// Outer eye corners (inter-ocular normalisation), image-left then image-right.
    pub outer_corners: Option<(usize, usize)>,
    /// `mirror[i]` is the point that `i` becomes when the image is flipped horizontally.
    pub mirror: Vec<usize>,
}

impl LandmarkScheme {
    /// The 68-point iBUG / 300-W markup.
    pub fn ibug68() -> Self {
        let groups = vec![
            LandmarkGroup::new("jaw", 0..17),
            LandmarkGroup::new("right_brow", 17..22),
            LandmarkGroup::new("left_brow", 22..27),
            LandmarkGroup::new("nose_bridge", 27..31),
            LandmarkGroup::new("nose_lower", 31..36),
            LandmarkGroup::new("right_eye", 36..42),
            LandmarkGroup::new("left_eye", 42..48),
            LandmarkGroup::new("outer_lip", 48..60),
            LandmarkGroup::new("inner_lip", 60..68),
        ];
        LandmarkScheme {
            name: "ibug68".into(),
            n_points: 68,
            groups,
            left_eye: (36..42).collect(),
            right_eye: (42..48).collect(),
            outer_corners: Some((36, 45)),
            mirror: ibug68_mirror(),
        }
    }

    /// 5 points as in MTFL/AFLW: image-left eye centre, image-right eye centre, nose tip,
    /// image-left mouth corner, image-right mouth corner.
    pub fn five_point() -> Self {
        LandmarkScheme {
            name: "five".into(),
            n_points: 5,
            groups: vec![
                LandmarkGroup::new("eyes", 0..2),
                LandmarkGroup::new("nose", 2..3),
                LandmarkGroup::new("mouth", 3..5),
            ],
            left_eye: vec![0],
            right_eye: vec![1],
            outer_corners: None,
            mirror: vec![1, 0, 2, 4, 3],
        }
    }

    /// Any other point count: no named groups, no eye points; normalisation falls back to the
    /// bounding-box diagonal.
    pub fn generic(n_points: usize) -> Self {
        LandmarkScheme {
            name: format!("generic{n_points}"),
            n_points,
            groups: vec![LandmarkGroup::new("all", 0..n_points)],
            left_eye: vec![],
            right_eye: vec![],
            outer_corners: None,
            mirror: (0..n_points).collect(),
        }
    }

    /// The scheme that fits a point count: 68 -> iBUG, 5 -> five-point, else generic.
    pub fn for_point_count(n_points: usize) -> Self {
        match n_points {
            68 => Self::ibug68(),
            5 => Self::five_point(),
            n => Self::generic(n),
        }
    }

    pub fn group(&self, name: &str) -> Option<Range<usize>> {
        self.groups.iter().find(|g| g.name == name).map(|g| g.range())
    }

    pub fn has_pupils(&self) -> bool {
        !self.left_eye.is_empty() && !self.right_eye.is_empty()
    }

    /// Structural validity: every index in range, mirror a permutation.
    pub fn check(&self) -> crate::Result<()> {
        let n = self.n_points;
        let bad = |what: &str, i: usize| {
            crate::Error::invalid("scheme", &self.name, format!("{what} index {i} >= n_points {n}"))
        };
        for &i in self.left_eye.iter().chain(&self.right_eye) {
            if i >= n {
                return Err(bad("eye", i));
            }
        }
        if let Some((a, b)) = self.outer_corners {
            if a >= n || b >= n {
                return Err(bad("outer corner", a.max(b)));
            }
        }
        let mut seen = vec![false; n];
        if self.mirror.len() != n {
            return Err(crate::Error::invalid(
                "scheme.mirror",
                self.mirror.len(),
                format!("must list {n} points"),
            ));
        }
        for &m in &self.mirror {
            if m >= n || std::mem::replace(&mut seen[m], true) {
                return Err(crate::Error::invalid("scheme.mirror", m, "not a permutation"));
            }
        }
        Ok(())
    }
}

fn ibug68_mirror() -> Vec<usize> {
    let mut m: Vec<usize> = (0..68).collect();
    let mut pair = |a: usize, b: usize| {
        m[a] = b;
        m[b] = a;
    };
    for i in 0..8 {
        pair(i, 16 - i);
    }
    for i in 0..5 {
        pair(17 + i, 26 - i);
    }
    pair(31, 35);
    pair(32, 34);
    // Eyes: 36..41 (outer corner 36, upper 37 38, inner 39, lower 40 41) mirror 45 44 43 42 47 46.
    for (a, b) in [(36, 45), (37, 44), (38, 43), (39, 42), (40, 47), (41, 46)] {
        pair(a, b);
    }
    for (a, b) in [(48, 54), (49, 53), (50, 52), (55, 59), (56, 58)] {
        pair(a, b);
    }
    for (a, b) in [(60, 64), (61, 63), (65, 67)] {
        pair(a, b);
    }
    m
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn builtin_schemes_are_valid() {
        for s in [
            LandmarkScheme::ibug68(),
            LandmarkScheme::five_point(),
            LandmarkScheme::generic(29),
        ] {
            s.check().unwrap();
        }
    }

    #[test]
    fn ibug68_groups_cover_all_points_once() {
        let s = LandmarkScheme::ibug68();
        let mut count = vec![0; 68];
        for g in &s.groups {
            for i in g.range() {
                count[i] += 1;
            }
        }
        assert!(count.iter().all(|&c| c == 1));
        assert_eq!(s.group("jaw"), Some(0..17));
        // The mirror is an involution.
        assert!((0..68).all(|i| s.mirror[s.mirror[i]] == i));
    }
}
