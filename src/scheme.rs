//! Landmark schemes: how many points, their named groups, the points that define the
//! normalisation distances, and the left-right mirror permutation.
//!
//! iBUG 68 (0-based): jaw 0-16, right brow 17-21, left brow 22-26, nose bridge 27-30,
//! lower nose 31-35, right eye 36-41, left eye 42-47, outer lip 48-59, inner lip 60-67.
//! "Right"/"left" are the subject's, as in 300-W (the subject's right eye is on the image left).

use serde::{Deserialize, Serialize};
use std::ops::Range;

#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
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
#[serde(deny_unknown_fields)]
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

    /// Refuses a dataset whose ground truth follows another scheme than this model's (5-point
    /// annotations run through a 68-point model would be scored against the wrong points).
    pub fn check_dataset(
        &self,
        dataset: &LandmarkScheme,
        dataset_path: &std::path::Path,
    ) -> crate::Result<()> {
        if self.n_points == dataset.n_points && self.name == dataset.name {
            return Ok(());
        }
        Err(crate::Error::Dataset {
            path: dataset_path.to_path_buf(),
            msg: format!(
                "its ground truth has {} points (scheme `{}`) but the model predicts {} (scheme `{}`)",
                dataset.n_points, dataset.name, self.n_points, self.name
            ),
        })
    }

    pub fn group(&self, name: &str) -> Option<Range<usize>> {
        self.groups.iter().find(|g| g.name == name).map(|g| g.range())
    }

    pub fn has_pupils(&self) -> bool {
        !self.left_eye.is_empty() && !self.right_eye.is_empty()
    }

    /// Structural validity: a name, every index in range, groups named once and within the
    /// points, mirror a permutation.
    pub fn check(&self) -> crate::Result<()> {
        let n = self.n_points;
        let bad = |what: &str, i: usize| {
            crate::Error::invalid("scheme", &self.name, format!("{what} index {i} >= n_points {n}"))
        };
        if self.name.trim().is_empty() {
            return Err(crate::Error::invalid("scheme.name", "\"\"", "must not be empty"));
        }
        for (k, g) in self.groups.iter().enumerate() {
            if g.name.trim().is_empty() {
                return Err(crate::Error::invalid("scheme.groups", k, "group without a name"));
            }
            if g.start > g.end || g.end > n {
                return Err(crate::Error::invalid(
                    "scheme.groups",
                    &g.name,
                    format!("points {}..{} are not a range within 0..{n}", g.start, g.end),
                ));
            }
            if self.groups[..k].iter().any(|o| o.name == g.name) {
                return Err(crate::Error::invalid("scheme.groups", &g.name, "named twice"));
            }
        }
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
        // The mirror's length first: it bounds `n` by data actually present before `seen` is
        // allocated (a model file claiming n_points = 2^64 - 1 used to abort here).
        if self.mirror.len() != n {
            return Err(crate::Error::invalid(
                "scheme.mirror",
                self.mirror.len(),
                format!("must list {n} points"),
            ));
        }
        let mut seen = vec![false; n];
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
    fn builtin_schemes_are_valid_and_round_trip_through_json() {
        for s in [
            LandmarkScheme::ibug68(),
            LandmarkScheme::five_point(),
            LandmarkScheme::generic(29),
        ] {
            assert!(s.check().is_ok(), "{}: {:?}", s.name, s.check());
            let json = serde_json::to_string(&s).unwrap();
            assert_eq!(serde_json::from_str::<LandmarkScheme>(&json).unwrap(), s);
            // The mirror is an involution: flipping twice is the identity.
            assert!((0..s.n_points).all(|i| s.mirror[s.mirror[i]] == i), "{}", s.name);
        }
    }

    fn reason(s: &LandmarkScheme) -> String {
        s.check().expect_err("an invalid scheme was accepted").to_string()
    }

    #[test]
    fn group_ending_past_the_points_is_refused() {
        // A group ending at point 70 of 68 used to pass, since check() ignored groups.
        let mut s = LandmarkScheme::ibug68();
        s.groups[8].end = 70;
        assert!(reason(&s).contains("inner_lip") && reason(&s).contains("60..70"));
        let mut s = LandmarkScheme::ibug68();
        s.groups[0].start = 18;
        assert!(reason(&s).contains("18..17"));
        let mut s = LandmarkScheme::ibug68();
        s.groups[1].name = "jaw".into();
        assert!(reason(&s).contains("named twice"));
        let mut s = LandmarkScheme::five_point();
        s.groups[0].name = " ".into();
        assert!(reason(&s).contains("without a name"));
    }

    #[test]
    fn bad_indices_and_mirrors_are_refused() {
        let mut s = LandmarkScheme::ibug68();
        s.left_eye.push(68);
        assert!(reason(&s).contains("eye index 68"));
        let mut s = LandmarkScheme::ibug68();
        s.outer_corners = Some((36, 99));
        assert!(reason(&s).contains("outer corner index 99"));
        let mut s = LandmarkScheme::five_point();
        s.mirror = vec![1, 0, 2, 4, 4];
        assert!(reason(&s).contains("not a permutation"));
        let mut s = LandmarkScheme::five_point();
        s.mirror.pop();
        assert!(reason(&s).contains("must list 5"));
        let mut s = LandmarkScheme::generic(3);
        s.name.clear();
        assert!(reason(&s).contains("scheme.name"));
    }

    #[test]
    fn a_dataset_of_another_scheme_is_refused() {
        let model = LandmarkScheme::ibug68();
        let p = std::path::Path::new("data/five");
        let e = model
            .check_dataset(&LandmarkScheme::five_point(), p)
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("data/five") && e.contains("5 points") && e.contains("predicts 68"),
            "{e}"
        );
        assert!(model.check_dataset(&LandmarkScheme::generic(68), p).is_err());
        assert!(model
            .check_dataset(&LandmarkScheme::for_point_count(68), p)
            .is_ok());
    }

    #[test]
    fn a_huge_point_count_is_an_error_not_an_abort() {
        // Found by tests/loaders_fuzz.rs: `n_points = u64::MAX` in a model's metadata.
        let mut s = LandmarkScheme::five_point();
        s.n_points = usize::MAX;
        s.groups.clear();
        assert!(reason(&s).contains("must list"));
    }

    #[test]
    fn misspelled_keys_are_refused_when_read() {
        let json = serde_json::to_string(&LandmarkScheme::five_point()).unwrap();
        let typo = json.replace("\"left_eye\"", "\"left_eyes\"");
        assert!(serde_json::from_str::<LandmarkScheme>(&typo).is_err());
        let typo = json.replacen("\"start\"", "\"begin\"", 1);
        assert!(serde_json::from_str::<LandmarkScheme>(&typo).is_err());
        let extra = json.replacen('{', "{\"n_pionts\":5,", 1);
        let e = serde_json::from_str::<LandmarkScheme>(&extra).unwrap_err();
        assert!(e.to_string().contains("n_pionts"), "{e}");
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
