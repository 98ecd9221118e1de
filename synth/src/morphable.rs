//! The procedural morphable model: identities (named anatomical modes plus smooth random
//! fields), 20 named expression blendshapes in the FaceWarehouse spirit, the 47-expression
//! data tensor (neutral, the named shapes, and combinations), and the compressed `FaceModel`.
//!
//! Expressions are evaluated on each identity's own anatomy (anchored on its mouth corners,
//! brows, eyes and jaw hinge, scaled by its feature sizes; lids are laid on its eyeballs and
//! the jaw rotates about its hinge), so the data tensor is not separable into an identity part
//! times an expression part and the HOSVD has something to compress.

use crate::landmarks::ibug68_landmark_map;
use crate::mesh::{Anatomy, Anchors, HeadTopology, MeanFace, VertexKind};
use facecap::face3d::{BilinearCore, Blendshapes, DeltaBlendshapes, FaceModel, Tensor3};
use facecap::{Error, Result};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;
use rayon::prelude::*;

/// Named identity modes; an `IdentityParams` holds one standard-normal score per name.
pub const IDENTITY_MODES: [&str; 15] = [
    "face_width",
    "face_length",
    "jaw_width",
    "face_depth",
    "chin",
    "nose_length",
    "nose_width",
    "nose_height",
    "eye_spacing",
    "eye_size",
    "lip_thickness",
    "mouth_width",
    "brow_height",
    "cheek_fullness",
    "forehead_slope",
];

/// Smooth random identity fields on top of the named modes.
pub const N_RANDOM_MODES: usize = 20;

/// The named expression blendshapes (the neutral face is the zero weight vector).
pub const EXPRESSIONS: [&str; 20] = [
    "jaw_open",
    "smile",
    "smile_left",
    "smile_right",
    "kiss",
    "brow_raise",
    "brow_frown",
    "eyes_closed_left",
    "eyes_closed_right",
    "mouth_left",
    "mouth_right",
    "cheek_puff",
    "lip_funnel",
    "mouth_stretch",
    "sneer",
    "lower_lip_down",
    "upper_lip_up",
    "squint",
    "mouth_frown",
    "jaw_forward",
];

/// Number of training expressions per identity, as in FaceWarehouse.
pub const N_TRAINING_EXPRESSIONS: usize = 47;

/// Scores are clipped to this many standard deviations.
const SCORE_CLIP: f32 = 2.5;

/// Height of the crown above the eyes.
const CROWN_Y: f32 = 118.0;

/// One identity: standard-normal scores for the named modes and the random fields.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct IdentityParams {
    pub named: [f32; IDENTITY_MODES.len()],
    pub random: [f32; N_RANDOM_MODES],
}

impl IdentityParams {
    /// The mean identity (all scores zero).
    pub fn mean() -> Self {
        IdentityParams {
            named: [0.0; IDENTITY_MODES.len()],
            random: [0.0; N_RANDOM_MODES],
        }
    }

    pub fn sample(rng: &mut impl Rng) -> Self {
        let mut p = IdentityParams::mean();
        for v in p.named.iter_mut().chain(p.random.iter_mut()) {
            *v = rng
                .sample::<f32, _>(StandardNormal)
                .clamp(-SCORE_CLIP, SCORE_CLIP);
        }
        p
    }

    /// Score of a named mode; `None` for an unknown name.
    pub fn get(&self, name: &str) -> Option<f32> {
        IDENTITY_MODES
            .iter()
            .position(|&n| n == name)
            .map(|k| self.named[k])
    }

    /// The geometric parameters these scores stand for about the mean anatomy `m` (mean ± one
    /// standard deviation each).
    pub fn anatomy(&self, m: &Anatomy) -> Anatomy {
        let s = |name: &str| self.get(name).unwrap_or(0.0);
        Anatomy {
            head_half_width: m.head_half_width + 5.0 * s("face_width"),
            face_length: m.face_length * (1.0 + 0.06 * s("face_length")),
            jaw_width: m.jaw_width * (1.0 + 0.08 * s("jaw_width")),
            face_depth: m.face_depth + 3.0 * s("face_depth"),
            chin_protrusion: m.chin_protrusion + 2.5 * s("chin"),
            eye_spacing: m.eye_spacing * (1.0 + 0.05 * s("eye_spacing")),
            eye_size: m.eye_size * (1.0 + 0.1 * s("eye_size")),
            eyeball_radius: m.eyeball_radius,
            brow_offset: m.brow_offset - 2.0 * s("brow_height"),
            brow_ridge: m.brow_ridge,
            nose_length: m.nose_length + 3.0 * s("nose_length"),
            nose_protrusion: m.nose_protrusion + 3.0 * s("nose_height"),
            nose_half_width: m.nose_half_width + 1.8 * s("nose_width"),
            lip_thickness: m.lip_thickness * (1.0 + 0.22 * s("lip_thickness")),
            mouth_width: m.mouth_width * (1.0 + 0.08 * s("mouth_width")),
            cheek_fullness: m.cheek_fullness + 2.0 * s("cheek_fullness"),
            cheekbone: m.cheekbone,
            forehead_slope: m.forehead_slope + 4.0 * s("forehead_slope"),
        }
    }
}

/// A smooth random displacement along the head's outward direction: a sum of three
/// low-frequency plane waves in model space.
#[derive(Clone, Debug, PartialEq)]
struct RandomField {
    waves: [([f32; 3], f32, f32); 3],
}

impl RandomField {
    fn sample(rng: &mut ChaCha8Rng) -> Self {
        let mut wave = || {
            let k = [
                rng.gen_range(-2.5f32..2.5) / 75.0,
                rng.gen_range(-2.5f32..2.5) / 110.0,
                rng.gen_range(-1.5f32..1.5) / 90.0,
            ];
            (
                k,
                rng.gen_range(0.0f32..std::f32::consts::TAU),
                rng.gen_range(0.5f32..1.0),
            )
        };
        RandomField {
            waves: [wave(), wave(), wave()],
        }
    }

    /// Millimetres of displacement per unit score at `p`.
    fn amplitude(&self, p: [f32; 3]) -> f32 {
        1.2 * self
            .waves
            .iter()
            .map(|(k, phase, a)| a * (k[0] * p[0] + k[1] * p[1] + k[2] * p[2] + phase).cos())
            .sum::<f32>()
    }
}

/// One identity's skin before expressions, with its anchors.
#[derive(Clone, Debug)]
pub struct PreparedIdentity {
    pub anatomy: Anatomy,
    pub anchors: Anchors,
    skin: Vec<[f32; 3]>,
    /// Per named expression, the displaced vertices and their displacement at weight 1.
    fields: Vec<Vec<(usize, [f32; 3])>>,
    /// Vertices that move with the jaw and how much.
    jaw: Vec<(usize, f32)>,
}

/// The procedural morphable model. The random identity fields are fixed by the model seed.
#[derive(Clone, Debug)]
pub struct MorphableModel {
    pub topology: HeadTopology,
    fields: Vec<RandomField>,
}

/// Position of a named expression in `EXPRESSIONS` (and in a weight vector).
pub fn expression_index(name: &str) -> Option<usize> {
    EXPRESSIONS.iter().position(|&n| n == name)
}

/// The 47 training expressions as weights over `EXPRESSIONS`: neutral, each named shape, then
/// combinations (laugh, surprise, disgust, anger, ...), as FaceWarehouse's 47 blendshapes.
pub fn training_expressions() -> Vec<[f32; EXPRESSIONS.len()]> {
    let mix = |parts: &[(&str, f32)]| {
        let mut w = [0.0f32; EXPRESSIONS.len()];
        for &(n, v) in parts {
            debug_assert!(expression_index(n).is_some(), "unknown expression {n}");
            if let Some(k) = expression_index(n) {
                w[k] = v;
            }
        }
        w
    };
    let mut set = vec![[0.0f32; EXPRESSIONS.len()]];
    for k in 0..EXPRESSIONS.len() {
        let mut w = [0.0f32; EXPRESSIONS.len()];
        w[k] = 1.0;
        set.push(w);
    }
    let combos: [&[(&str, f32)]; 26] = [
        &[("jaw_open", 0.5)],
        &[("jaw_open", 0.5), ("smile", 0.7)],
        &[("jaw_open", 0.6), ("brow_raise", 1.0)],
        &[("sneer", 1.0), ("brow_frown", 0.7), ("upper_lip_up", 0.5)],
        &[("brow_frown", 1.0), ("mouth_frown", 0.6), ("squint", 0.5)],
        &[("mouth_frown", 0.8), ("brow_raise", 0.4), ("lower_lip_down", 0.3)],
        &[("brow_raise", 0.8), ("mouth_stretch", 0.8), ("jaw_open", 0.3)],
        &[("eyes_closed_left", 0.5), ("eyes_closed_right", 0.5)],
        &[("eyes_closed_left", 1.0), ("eyes_closed_right", 1.0)],
        &[("smile", 0.5)],
        &[("kiss", 0.5)],
        &[("smile", 1.0), ("squint", 0.6)],
        &[("jaw_open", 0.5), ("lip_funnel", 1.0)],
        &[("mouth_stretch", 0.7), ("jaw_open", 0.2)],
        &[("smile_left", 1.0), ("mouth_left", 0.5)],
        &[("smile_right", 1.0), ("mouth_right", 0.5)],
        &[("eyes_closed_left", 1.0), ("smile_left", 0.5)],
        &[("eyes_closed_right", 1.0), ("smile_right", 0.5)],
        &[("kiss", 0.8), ("mouth_left", 0.6)],
        &[("cheek_puff", 1.0), ("kiss", 0.5)],
        &[("jaw_open", 1.0), ("squint", 0.5), ("brow_raise", 0.3)],
        &[
            ("mouth_stretch", 1.0),
            ("upper_lip_up", 0.5),
            ("lower_lip_down", 0.5),
            ("brow_frown", 0.5),
        ],
        &[("jaw_forward", 0.8), ("jaw_open", 0.4)],
        &[("jaw_open", 1.0), ("brow_raise", 1.0), ("mouth_stretch", 0.5)],
        &[("smile", 1.0), ("upper_lip_up", 0.4), ("lower_lip_down", 0.4)],
        &[("mouth_frown", 0.8), ("lip_funnel", 0.4), ("brow_frown", 0.4)],
    ];
    set.extend(combos.iter().map(|c| mix(c)));
    set
}

/// The part of the face that moves with the jaw (0 above the mouth, 1 on the chin), with the
/// lip slit making the split sharp between the lips.
fn jaw_mask(side: f32, p: [f32; 3], a: &Anchors) -> f32 {
    let (x, y) = (p[0], p[1]);
    let my = a.mouth_y;
    let base = smooth(my - 10.0, my + 30.0, y);
    let inside = smooth(1.05, 0.7, x.abs() / a.mouth_half_width)
        * smooth(my + 35.0, my + 15.0, y)
        * smooth(my - 25.0, my - 10.0, y);
    let m = if side > 0.0 {
        base + (1.0 - base) * inside
    } else if side < 0.0 {
        base * (1.0 - inside)
    } else {
        base
    };
    // The jaw ends at the ears and above the throat.
    let front = smooth(20.0, -30.0, p[2]);
    // A long falloff down the throat: the hinge is far, so a short one would fold the skin.
    m * front * (1.0 - smooth(a.chin_y - 5.0, a.chin_y + 60.0, y))
}

fn smooth(e0: f32, e1: f32, x: f32) -> f32 {
    let t = ((x - e0) / (e1 - e0)).clamp(0.0, 1.0);
    t * t * (3.0 - 2.0 * t)
}

fn g2(dx: f32, dy: f32, sx: f32, sy: f32) -> f32 {
    (-0.5 * ((dx / sx).powi(2) + (dy / sy).powi(2))).exp()
}

/// Displacement of named expression `k` at skin point `p` (`side`: -1 above the mouth slit,
/// +1 below it, 0 on the corner row), anchored on this identity's features.
fn expression_field(k: usize, side: f32, p: [f32; 3], a: &Anchors) -> [f32; 3] {
    let (x, y) = (p[0], p[1]);
    let (mw, my) = (a.mouth_half_width, a.mouth_y);
    let sx = if x >= 0.0 { 1.0 } else { -1.0 };
    let corner = |s: f32, sxx: f32, syy: f32| g2(x - s * mw, y - my, sxx * mw, syy * mw);
    let scale = mw / 25.0;
    let smile_side = |s: f32| {
        let g = corner(s, 0.55, 0.5);
        let c = g2(x.abs() - 40.0, y - (my - 22.0), 12.0, 10.0) * if x * s > 0.0 { 1.0 } else { 0.0 };
        [
            g * s * 0.16 * mw,
            -g * 0.2 * mw - 3.0 * c,
            g * 0.08 * mw - 2.5 * c,
        ]
    };
    let lid_brow = |s: f32| {
        let g = g2(x.abs() - 32.0, y - a.brow_y, 15.0, 8.0) * if x * s > 0.0 { 1.0 } else { 0.0 };
        [0.0, 1.5 * g, 0.0]
    };
    match EXPRESSIONS[k] {
        "jaw_open" => {
            // The lower lip rolls forward a little as the jaw drops (the rotation is structural).
            let g = if side > 0.0 {
                g2(x, y - my, 0.8 * mw, 6.0)
            } else {
                0.0
            };
            [0.0, 0.0, -1.5 * g]
        }
        "smile" => {
            let (l, r) = (smile_side(1.0), smile_side(-1.0));
            [l[0] + r[0], l[1] + r[1], l[2] + r[2]]
        }
        "smile_left" => smile_side(1.0),
        "smile_right" => smile_side(-1.0),
        "kiss" => {
            let g = g2(x, y - my, 0.8 * mw, 0.5 * mw);
            [-0.35 * x * g, -0.08 * (y - my) * g, -9.0 * scale * g]
        }
        "brow_raise" => {
            let g = g2(x.abs() - 30.0, y - a.brow_y, 26.0, 12.0);
            [0.0, -6.0 * g, 0.0]
        }
        "brow_frown" => {
            let g = g2(x.abs() - 18.0, y - a.brow_y, 12.0, 8.0);
            [-sx * 3.0 * g, 3.5 * g, -1.5 * g]
        }
        "eyes_closed_left" => lid_brow(1.0),
        "eyes_closed_right" => lid_brow(-1.0),
        "mouth_left" | "mouth_right" => {
            let s = if EXPRESSIONS[k] == "mouth_left" { 1.0 } else { -1.0 };
            let g = g2(x, y - my, 1.1 * mw, 0.65 * mw);
            [s * 0.3 * mw * g, 0.0, 0.0]
        }
        "cheek_puff" => {
            let g = g2(x.abs() - (0.95 * mw + 10.0), y - my + 3.0, 14.0, 16.0);
            [sx * 7.0 * g, 0.0, -5.0 * g]
        }
        "lip_funnel" => {
            let g = g2(x, y - my, 0.85 * mw, 0.5 * mw);
            [-0.2 * x * g, side * 2.5 * scale * g, -7.0 * scale * g]
        }
        "mouth_stretch" => {
            let (l, r) = (corner(1.0, 0.6, 0.6), corner(-1.0, 0.6, 0.6));
            [(l - r) * 0.22 * mw, (l + r) * 0.12 * mw, (l + r) * 1.5]
        }
        "sneer" => {
            let g = g2(x.abs() - 11.0, y - (my - 14.0), 8.0, 7.0);
            let ala = g2(x.abs() - 13.0, y - a.nose_tip[1], 6.0, 6.0);
            [0.0, -4.0 * g - 2.0 * ala, -g]
        }
        "lower_lip_down" => {
            let g = if side > 0.0 {
                g2(x, y - (my + 6.0), 0.75 * mw, 8.0)
            } else {
                0.0
            };
            [0.0, 5.0 * scale * g, -1.5 * g]
        }
        "upper_lip_up" => {
            let g = if side < 0.0 {
                g2(x, y - (my - 5.0), 0.75 * mw, 7.0)
            } else {
                0.0
            };
            [0.0, -4.0 * scale * g, -1.5 * g]
        }
        "squint" => {
            let g = g2(
                x.abs() - a.eye_centre[1][0].abs(),
                y - (a.eye_y + 12.0),
                14.0,
                7.0,
            );
            [0.0, -2.5 * g, -1.5 * g]
        }
        "mouth_frown" => {
            let (l, r) = (corner(1.0, 0.5, 0.5), corner(-1.0, 0.5, 0.5));
            [0.0, (l + r) * 0.16 * mw, (l + r) * 0.5]
        }
        "jaw_forward" => {
            let m = jaw_mask(side, p, a);
            [0.0, 0.0, -5.0 * m]
        }
        _ => [0.0; 3],
    }
}

impl MorphableModel {
    /// The template topology with random identity fields drawn from `seed`.
    pub fn new(seed: u64) -> MorphableModel {
        MorphableModel::with_mean_face(seed, MeanFace::Template)
    }

    /// [`MorphableModel::new`] about another mean face (the identity fields are the same).
    pub fn with_mean_face(seed: u64, mean_face: MeanFace) -> MorphableModel {
        let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x6d6f_7270_6861_626c);
        MorphableModel {
            topology: HeadTopology::build_for(mean_face),
            fields: (0..N_RANDOM_MODES)
                .map(|_| RandomField::sample(&mut rng))
                .collect(),
        }
    }

    pub fn n_vertices(&self) -> usize {
        self.topology.n_vertices()
    }

    pub fn prepare(&self, id: &IdentityParams) -> PreparedIdentity {
        let anatomy = id.anatomy(&self.topology.mean_face.anatomy());
        let topo = &self.topology;
        let (skin, anchors) = topo.skin_with(&anatomy, |_, p| {
            // The crown is tapered out: its rows are close together around the pole.
            let taper = smooth(-CROWN_Y, -CROWN_Y + 45.0, p[1]);
            let a: f32 = taper
                * self
                    .fields
                    .iter()
                    .zip(&id.random)
                    .map(|(f, &s)| s * f.amplitude(p))
                    .sum::<f32>();
            // Outward: horizontally away from the head axis, a little vertically.
            let d = [p[0], 0.3 * p[1], p[2] - 5.0];
            let n = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt().max(1e-3);
            [a * d[0] / n, a * d[1] / n, a * d[2] / n]
        });
        // Expression fields and the jaw mask depend only on the identity: evaluate them once,
        // sparsely (most of the head is untouched by any one expression).
        let mut fields = vec![Vec::new(); EXPRESSIONS.len()];
        let mut jaw = Vec::new();
        for (v, kind) in topo.kinds.iter().enumerate() {
            if !matches!(kind, VertexKind::Grid { .. }) || skin[v][2] > 20.0 {
                continue;
            }
            let side = self.mouth_side(kind);
            for (k, field) in fields.iter_mut().enumerate() {
                let d = expression_field(k, side, skin[v], &anchors);
                if d.iter().any(|c| c.abs() > 1e-4) {
                    field.push((v, d));
                }
            }
            let m = jaw_mask(side, skin[v], &anchors);
            if m > 1e-4 {
                jaw.push((v, m));
            }
        }
        PreparedIdentity {
            anatomy,
            anchors,
            skin,
            fields,
            jaw,
        }
    }

    fn mouth_side(&self, kind: &VertexKind) -> f32 {
        let m = self.topology.mouth.row;
        match *kind {
            VertexKind::Grid { row, lower, col } if row == m => {
                if lower {
                    1.0
                } else if self.topology.mouth.inner_cols().contains(&col) {
                    -1.0
                } else {
                    0.0
                }
            }
            VertexKind::Grid { row, .. } if row > m => 1.0,
            _ => -1.0,
        }
    }

    /// The face of a prepared identity with expression weights over `EXPRESSIONS` (0 =
    /// neutral, 1 = the full shape). Panics when `weights.len() != EXPRESSIONS.len()`.
    pub fn face_prepared(&self, id: &PreparedIdentity, weights: &[f32]) -> Vec<[f32; 3]> {
        assert_eq!(
            weights.len(),
            EXPRESSIONS.len(),
            "one weight per named expression"
        );
        let topo = &self.topology;
        let a = &id.anchors;
        let mut pos = id.skin.clone();
        let active: Vec<(usize, f32)> = weights
            .iter()
            .copied()
            .enumerate()
            .filter(|&(_, w)| w != 0.0)
            .collect();
        for &(k, w) in &active {
            for &(v, d) in &id.fields[k] {
                let q = &mut pos[v];
                *q = [q[0] + w * d[0], q[1] + w * d[1], q[2] + w * d[2]];
            }
        }
        let weight = |name: &str| expression_index(name).map_or(0.0, |k| weights[k]);
        let jaw = weight("jaw_open");
        if jaw != 0.0 {
            // Jaw opening: rotation about the hinge, down and back at the chin.
            for &(v, m) in &id.jaw {
                let (s, c) = (jaw * m * 18f32.to_radians()).sin_cos();
                let q = &mut pos[v];
                let (dy, dz) = (q[1] - a.jaw_pivot[1], q[2] - a.jaw_pivot[2]);
                q[1] = a.jaw_pivot[1] + dy * c - dz * s;
                q[2] = a.jaw_pivot[2] + dy * s + dz * c;
            }
        }
        let squint = weight("squint");
        let open = |c: f32| (1.0 - c - 0.45 * squint).clamp(0.0, 1.0);
        topo.finish(
            a,
            &mut pos,
            [
                open(weight("eyes_closed_right")),
                open(weight("eyes_closed_left")),
            ],
        );
        pos
    }

    pub fn neutral(&self, id: &IdentityParams) -> Vec<[f32; 3]> {
        self.face(id, &[0.0; EXPRESSIONS.len()])
    }

    pub fn face(&self, id: &IdentityParams, weights: &[f32]) -> Vec<[f32; 3]> {
        self.face_prepared(&self.prepare(id), weights)
    }

    /// Eq. 4.12 for this identity: neutral plus one delta per named expression, uncompressed.
    pub fn named_blendshapes(&self, id: &IdentityParams) -> DeltaBlendshapes {
        let prep = self.prepare(id);
        let mut data = Vec::with_capacity(3 * self.n_vertices() * (EXPRESSIONS.len() + 1));
        let mut w = [0.0f32; EXPRESSIONS.len()];
        data.extend(self.face_prepared(&prep, &w).concat());
        for k in 0..EXPRESSIONS.len() {
            w = [0.0; EXPRESSIONS.len()];
            w[k] = 1.0;
            data.extend(self.face_prepared(&prep, &w).concat());
        }
        Blendshapes {
            n_vertices: self.n_vertices(),
            n_shapes: EXPRESSIONS.len() + 1,
            data,
        }
        .to_delta(0)
    }

    /// `n` identities drawn from `seed`, centred: for `n > 1` every score has zero mean over
    /// the set, so the data's mean face is (up to the model's mild nonlinearity) the symmetric
    /// template.
    pub fn sample_identities(n: usize, seed: u64) -> Vec<IdentityParams> {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let mut ids: Vec<IdentityParams> = (0..n).map(|_| IdentityParams::sample(&mut rng)).collect();
        if n > 1 {
            let mut mean = IdentityParams::mean();
            for id in &ids {
                for (m, v) in mean
                    .named
                    .iter_mut()
                    .zip(&id.named)
                    .chain(mean.random.iter_mut().zip(&id.random))
                {
                    *m += v / n as f32;
                }
            }
            for id in &mut ids {
                for (v, m) in id
                    .named
                    .iter_mut()
                    .zip(&mean.named)
                    .chain(id.random.iter_mut().zip(&mean.random))
                {
                    *v -= m;
                }
            }
        }
        ids
    }

    /// The data tensor (3V coordinates × identities × expressions) with the identities and the
    /// expression weights it was made from. Expression 0 is neutral; `n_expressions` takes the
    /// first entries of `training_expressions()`.
    pub fn generate_tensor(
        &self,
        n_identities: usize,
        n_expressions: usize,
        seed: u64,
    ) -> Result<(Tensor3, Vec<IdentityParams>, Vec<Vec<f32>>)> {
        if n_identities == 0 {
            return Err(Error::invalid("n_identities", n_identities, "must be at least 1"));
        }
        let all = training_expressions();
        if n_expressions == 0 || n_expressions > all.len() {
            return Err(Error::invalid(
                "n_expressions",
                n_expressions,
                format!("must be between 1 and {}", all.len()),
            ));
        }
        let exprs: Vec<Vec<f32>> = all[..n_expressions].iter().map(|w| w.to_vec()).collect();
        let ids = Self::sample_identities(n_identities, seed);
        let n0 = 3 * self.n_vertices();
        // Identities are built in parallel a chunk at a time (each an n0 x expressions slab),
        // then interleaved into the tensor layout, so the peak extra memory stays small.
        let mut t = Tensor3::zeros([n0, n_identities, n_expressions]);
        for (c, chunk) in ids.chunks(16).enumerate() {
            let slabs: Vec<Vec<f32>> = chunk
                .par_iter()
                .map(|id| {
                    let prep = self.prepare(id);
                    exprs
                        .iter()
                        .flat_map(|w| self.face_prepared(&prep, w).concat())
                        .collect()
                })
                .collect();
            for (k, slab) in slabs.iter().enumerate() {
                for j in 0..n_expressions {
                    t.fibre_mut(16 * c + k, j)
                        .copy_from_slice(&slab[j * n0..(j + 1) * n0]);
                }
            }
        }
        Ok((t, ids, exprs))
    }

    /// The compressed model: `n_id × n_exp` knobs from a tensor of `n_identities` identities
    /// and all 47 training expressions.
    pub fn face_model(&self, n_identities: usize, n_id: usize, n_exp: usize, seed: u64) -> Result<FaceModel> {
        let (t, _, _) = self.generate_tensor(n_identities, N_TRAINING_EXPRESSIONS, seed)?;
        let core = BilinearCore::from_tensor(&t, n_id, n_exp)?;
        let topo = &self.topology;
        FaceModel::new(
            core,
            topo.triangles.clone(),
            topo.uv.clone(),
            ibug68_landmark_map(topo),
        )
    }
}

/// The default data tensor: `n_identities` (150) × `n_expressions` (47) from model seed `seed`.
pub fn generate_tensor(
    n_identities: usize,
    n_expressions: usize,
    seed: u64,
) -> Result<(Tensor3, Vec<IdentityParams>, Vec<Vec<f32>>)> {
    MorphableModel::new(seed).generate_tensor(n_identities, n_expressions, seed)
}

/// The default face model: 150 identities × 47 expressions compressed to `n_id` (50) × `n_exp`
/// (25) knobs.
pub fn face_model(n_id: usize, n_exp: usize, seed: u64) -> Result<FaceModel> {
    face_model_with_mean_face(n_id, n_exp, seed, MeanFace::Template)
}

/// [`face_model`] about another mean face.
pub fn face_model_with_mean_face(
    n_id: usize,
    n_exp: usize,
    seed: u64,
    mean_face: MeanFace,
) -> Result<FaceModel> {
    MorphableModel::with_mean_face(seed, mean_face).face_model(150, n_id, n_exp, seed)
}

/// The face model that goes with a dataset or video folder: the file `explicit` names, else the
/// procedural model its `facesynth.toml` was rendered with (same parser and defaults as
/// facesynth), else the model a `facesynth profile` folder's `profile.toml` fitted with (its
/// `[fit]`; the folder and its parent are searched, as a user may name `out/trainset`), else the
/// default procedural model (the configs' defaults, model seed 7).
pub fn face_model_for(
    explicit: Option<&std::path::Path>,
    dataset_root: &std::path::Path,
) -> Result<FaceModel> {
    if let Some(p) = explicit {
        return facecap::model::face_model_file::load_face_model(p);
    }
    let synth_cfg = dataset_root.join("facesynth.toml");
    if !synth_cfg.exists() {
        let profile = std::iter::once(dataset_root)
            .chain(dataset_root.parent().filter(|p| !p.as_os_str().is_empty()))
            .map(|d| d.join("profile.toml"))
            .find(|p| p.is_file());
        if let Some(profile) = profile {
            let f = crate::profile::config::ProfileConfig::load(&profile)?.fit;
            return face_model_with_mean_face(f.n_id, f.n_exp, f.model_seed, f.mean_face);
        }
    }
    let d = if synth_cfg.exists() {
        crate::config::SynthConfig::load(&synth_cfg)?.dataset
    } else {
        crate::config::SynthConfig::default().dataset
    };
    if d.face != crate::config::FaceKind::Morphable {
        return Err(Error::Config {
            path: synth_cfg,
            key: "dataset.face".into(),
            msg: "the dataset's face has no bilinear model; this needs face = \"morphable\"".into(),
        });
    }
    face_model_with_mean_face(d.n_id, d.n_exp, d.model_seed, d.mean_face)
}
