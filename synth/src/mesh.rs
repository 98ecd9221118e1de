//! The procedural head template: one fixed topology (about 4,000 vertices) whose geometry is a
//! function of an `Anatomy`.
//!
//! The skin is a grid over a parametric head surface: columns are longitudes (denser over the
//! face), rows are heights (denser from forehead to chin), the crown is one pole vertex and the
//! neck is left open. The eye and mouth openings are slits in the grid: along the slit row the
//! vertices between the corners are duplicated, the upper lid / lip using the originals and the
//! lower lid / lip the copies, so lids can close and the jaw can open. A cavity strip behind the
//! lips (`Region::MouthInterior`) shows a dark mouth when it opens; two eyeballs (sclera, iris,
//! pupil by polar angle) sit behind the eye slits.
//!
//! Units are millimetre-like (the head is about 150 wide). Axes are facecap's camera axes for a
//! frontal face: +x to the subject's left (image right), +y down, +z from the face toward the
//! back of the head; the origin is the head centre at eye height. Triangles wind so that the
//! right-handed `(b - a) × (c - a)` points out of the surface (the mouth cavity faces into the
//! mouth). UVs: the skin is a longitude × height chart in `u ∈ [0, 0.9]` (the back seam column
//! is duplicated so the chart does not wrap), each eyeball a small polar disc beyond it.

use std::f32::consts::PI;

/// What a vertex is made of, for the renderer's albedo.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
pub enum Region {
    Skin,
    Brow,
    Lips,
    Nostril,
    MouthInterior,
    Sclera,
    Iris,
    Pupil,
}

/// Where a vertex sits in the template's construction.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum VertexKind {
    /// Grid vertex at `(row, col)`; `lower` marks the copy on a slit row (lower lid / lip).
    Grid { row: usize, col: usize, lower: bool },
    /// The crown.
    Pole,
    /// Mouth cavity vertex `step` (1..=CAVITY_STEPS) behind mouth column `col`.
    Cavity { col: usize, step: usize },
    /// Eyeball vertex; `eye` 0 is the subject's right (x < 0), `dir` the unit direction from the
    /// eyeball centre (front is -z).
    Eyeball { eye: usize, dir: [f32; 3] },
}

/// Grid columns around the head (one more column duplicates the back seam for the UVs).
pub const COLS: usize = 60;
/// The front midline column.
pub const MID_COL: usize = COLS / 2;
/// Row spacing over the face, in template millimetres; the mouth slit row is 18 steps below
/// the eye row.
const ROW_STEP: f32 = 62.0 / 18.0;
const CAP_ROWS: usize = 6;
const UPPER_ROWS: usize = 17;
const LOWER_ROWS: usize = 35;
const NECK_Y: [f32; 3] = [130.0, 142.0, 155.0];
const CRANIUM_HALF_HEIGHT: f32 = 118.0;
pub const CAVITY_STEPS: usize = 4;
const EYE_RINGS: [f32; 11] = [0.09, 0.17, 0.3, 0.42, 0.5, 0.65, 0.85, 1.1, 1.4, 1.7, 1.92];
const EYE_SEGMENTS: usize = 12;
const PUPIL_ANGLE: f32 = 0.17;
const IRIS_ANGLE: f32 = 0.5;

/// The mean face the procedural model varies about: the hand-built template, or the template
/// recalibrated so its landmarks sit where 300-W annotators put them (the mean eye-aligned
/// shape of the 805 LFPW annotations; reports/synth-to-real/procedural.md).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub enum MeanFace {
    #[default]
    #[serde(rename = "template")]
    Template,
    #[serde(rename = "300w")]
    Annotated300W,
}

impl MeanFace {
    /// The mean anatomy: identities vary about it.
    pub fn anatomy(self) -> Anatomy {
        let template = Anatomy::default();
        match self {
            MeanFace::Template => template,
            // a longer lower face, a wider jaw, lower brows, a narrower mouth: the offsets of the
            // template's mean landmarks from LFPW's (chin and mouth ~10 % of the inter-pupil
            // distance high, brows ~12 % high, mouth corners ~8 % wide)
            MeanFace::Annotated300W => Anatomy {
                face_length: 1.07,
                jaw_width: 1.12,
                brow_offset: 5.0,
                mouth_width: 0.93,
                ..template
            },
        }
    }
}

/// Geometric parameters of one face (millimetres unless noted). `Anatomy::default()` is the
/// mean face; `morphable` maps identity parameters onto these.
#[derive(Clone, Debug, PartialEq)]
pub struct Anatomy {
    /// Half width of the head at eye height.
    pub head_half_width: f32,
    /// Scale of every height below the eyes (face length).
    pub face_length: f32,
    /// Scale of the half width over the jaw (rows between mouth and chin).
    pub jaw_width: f32,
    /// Forward depth of the face at the midline.
    pub face_depth: f32,
    pub chin_protrusion: f32,
    /// Horizontal scale about the midline around the eyes.
    pub eye_spacing: f32,
    /// Scale of the eye opening and eyeball.
    pub eye_size: f32,
    pub eyeball_radius: f32,
    /// Brow height offset (negative is higher).
    pub brow_offset: f32,
    pub brow_ridge: f32,
    /// Nose tip height below the eyes.
    pub nose_length: f32,
    pub nose_protrusion: f32,
    pub nose_half_width: f32,
    /// Lip thickness scale.
    pub lip_thickness: f32,
    /// Horizontal scale about the midline around the mouth.
    pub mouth_width: f32,
    pub cheek_fullness: f32,
    pub cheekbone: f32,
    /// Backward slope of the forehead (mm per 100 mm above the brow).
    pub forehead_slope: f32,
}

impl Default for Anatomy {
    fn default() -> Self {
        Anatomy {
            head_half_width: 75.0,
            face_length: 1.0,
            jaw_width: 1.0,
            face_depth: 86.0,
            chin_protrusion: 6.0,
            eye_spacing: 1.0,
            eye_size: 1.0,
            eyeball_radius: 12.0,
            brow_offset: 0.0,
            brow_ridge: 4.0,
            nose_length: 36.0,
            nose_protrusion: 22.0,
            nose_half_width: 16.0,
            lip_thickness: 1.0,
            mouth_width: 1.0,
            cheek_fullness: 3.0,
            cheekbone: 4.0,
            forehead_slope: 8.0,
        }
    }
}

/// The eye and mouth openings: corner columns on a slit row.
#[derive(Clone, Debug, PartialEq)]
pub struct Slit {
    pub row: usize,
    /// Corner columns, smaller column first.
    pub corners: (usize, usize),
}

impl Slit {
    /// Columns strictly between the corners (the ones with a lower copy).
    pub fn inner_cols(&self) -> std::ops::Range<usize> {
        self.corners.0 + 1..self.corners.1
    }
}

/// The fixed topology and per-vertex attributes.
#[derive(Clone, Debug)]
pub struct HeadTopology {
    pub kinds: Vec<VertexKind>,
    pub regions: Vec<Region>,
    pub uv: Vec<[f32; 2]>,
    pub triangles: Vec<[u32; 3]>,
    /// Template height of each grid row (before face-length scaling).
    pub row_y: Vec<f32>,
    /// Longitude of each grid column (0 = front midline, positive toward the subject's left).
    pub col_lon: Vec<f32>,
    /// `grid[row][col]` upper / original vertex.
    grid: Vec<Vec<usize>>,
    /// Lower copies on slit rows, keyed by (row, col).
    lower_copy: std::collections::HashMap<(usize, usize), usize>,
    pub pole: usize,
    /// Eye slits: 0 is the subject's right (x < 0), 1 the subject's left.
    pub eyes: [Slit; 2],
    pub mouth: Slit,
    pub eye_row: usize,
    /// `cavity[k][step - 1]` for mouth column `mouth.corners.0 + k`.
    cavity: Vec<Vec<usize>>,
    /// Vertex ranges of the two eyeballs.
    pub eyeballs: [std::ops::Range<usize>; 2],
    /// The mean face the openings and regions were placed on.
    pub mean_face: MeanFace,
}

fn smoothstep(e0: f32, e1: f32, x: f32) -> f32 {
    let t = ((x - e0) / (e1 - e0)).clamp(0.0, 1.0);
    t * t * (3.0 - 2.0 * t)
}

/// Piecewise-linear interpolation through `(x, y)` knots sorted by x, flat outside.
fn interp(knots: &[(f32, f32)], x: f32) -> f32 {
    if x <= knots[0].0 {
        return knots[0].1;
    }
    for w in knots.windows(2) {
        let ((x0, y0), (x1, y1)) = (w[0], w[1]);
        if x <= x1 {
            return y0 + (y1 - y0) * (x - x0) / (x1 - x0);
        }
    }
    knots[knots.len() - 1].1
}

fn gauss2(dx: f32, dy: f32, sx: f32, sy: f32) -> f32 {
    (-0.5 * ((dx / sx).powi(2) + (dy / sy).powi(2))).exp()
}

/// Column longitude: denser over the face (cubic warp of a uniform parameter).
fn column_longitude(col: usize) -> f32 {
    let t = 2.0 * col as f32 / COLS as f32 - 1.0;
    PI * (0.4 * t + 0.6 * t * t * t)
}

fn row_heights() -> Vec<f32> {
    let mut y = Vec::new();
    let top_phi = (UPPER_ROWS as f32 * ROW_STEP / CRANIUM_HALF_HEIGHT).acos();
    for j in 1..=CAP_ROWS {
        let phi = top_phi * j as f32 / (CAP_ROWS + 1) as f32;
        y.push(-CRANIUM_HALF_HEIGHT * phi.cos());
    }
    for k in (1..=UPPER_ROWS).rev() {
        y.push(-ROW_STEP * k as f32);
    }
    y.push(0.0);
    for k in 1..=LOWER_ROWS {
        y.push(ROW_STEP * k as f32);
    }
    y.extend_from_slice(&NECK_Y);
    y
}

/// Template half width of the face front, half width of the back / neck, and front / back
/// depth at template height `y` (mm, below the eyes; the cranium above is an ellipsoid).
fn cross_section(y: f32) -> (f32, f32, f32, f32) {
    if y < 0.0 {
        let s = (1.0 - (y / CRANIUM_HALF_HEIGHT).powi(2)).max(0.0).sqrt();
        return (75.0 * s, 75.0 * s, 86.0 * s, 100.0 * s);
    }
    const W_FACE: [(f32, f32); 12] = [
        (0.0, 75.0),
        (15.0, 74.0),
        (30.0, 72.0),
        (45.0, 69.0),
        (60.0, 65.0),
        (75.0, 59.0),
        (90.0, 48.0),
        (100.0, 36.0),
        (108.0, 24.0),
        (115.0, 32.0),
        (125.0, 46.0),
        (140.0, 50.0),
    ];
    const W_BACK: [(f32, f32); 8] = [
        (0.0, 75.0),
        (15.0, 74.0),
        (30.0, 72.0),
        (45.0, 68.0),
        (60.0, 64.0),
        (75.0, 60.0),
        (100.0, 53.0),
        (120.0, 50.0),
    ];
    const F_FACE: [(f32, f32); 9] = [
        (0.0, 86.0),
        (45.0, 87.0),
        (60.0, 88.0),
        (75.0, 86.0),
        (95.0, 83.0),
        (106.0, 74.0),
        (115.0, 58.0),
        (125.0, 48.0),
        (140.0, 46.0),
    ];
    const F_BACK: [(f32, f32); 7] = [
        (0.0, 100.0),
        (15.0, 97.0),
        (30.0, 92.0),
        (45.0, 86.0),
        (60.0, 78.0),
        (90.0, 60.0),
        (115.0, 52.0),
    ];
    (
        interp(&W_FACE, y),
        interp(&W_BACK, y),
        interp(&F_FACE, y),
        interp(&F_BACK, y),
    )
}

/// Per-identity anchors derived while building the neutral skin.
#[derive(Clone, Debug, PartialEq)]
pub struct Anchors {
    /// Eye centres (pupils), subject's right first.
    pub eye_centre: [[f32; 3]; 2],
    /// Eye half widths (corner to corner / 2) and the x midway between the corners.
    pub eye_half_width: [f32; 2],
    pub eye_slit_x: [f32; 2],
    pub eye_y: f32,
    pub mouth_y: f32,
    /// Mouth corner half width.
    pub mouth_half_width: f32,
    pub nose_tip: [f32; 3],
    pub chin_y: f32,
    pub brow_y: f32,
    /// Jaw hinge (rotation centre of jaw opening).
    pub jaw_pivot: [f32; 3],
    /// Upper / lower eye opening heights (mm) at the centre of the slit.
    pub lid_up: f32,
    pub lid_down: f32,
    pub eyeball_radius: f32,
}

impl HeadTopology {
    /// The template topology about the template mean face.
    pub fn build() -> HeadTopology {
        HeadTopology::build_for(MeanFace::Template)
    }

    /// The topology with its openings and regions placed on `mean_face`.
    pub fn build_for(mean_face: MeanFace) -> HeadTopology {
        let row_y = row_heights();
        let col_lon: Vec<f32> = (0..=COLS).map(column_longitude).collect();
        let rows = row_y.len();
        let eye_row = CAP_ROWS + UPPER_ROWS;
        let mouth_row = eye_row + 18;
        let mean = mean_face.anatomy();
        // Corner columns of the openings on the mean face.
        let col_x = |row: usize, col: usize| {
            let (wf, wb, _, _) = cross_section(row_y[row]);
            let lon = col_lon[col];
            let b = smoothstep(55f32.to_radians(), 115f32.to_radians(), lon.abs());
            lon.sin() * (wf + (wb - wf) * b)
        };
        let nearest_col = |row: usize, x: f32| {
            (MID_COL..=COLS)
                .filter(|&c| col_lon[c] <= PI / 2.0)
                .min_by(|&a, &b| (col_x(row, a) - x).abs().total_cmp(&(col_x(row, b) - x).abs()))
                .unwrap_or(MID_COL)
        };
        let eye_inner = nearest_col(eye_row, 20.0);
        let eye_outer = nearest_col(eye_row, 44.0);
        let mouth_corner = nearest_col(mouth_row, 25.0 * mean.mouth_width);
        let mirror = |c: usize| COLS - c;
        let eyes = [
            Slit {
                row: eye_row,
                corners: (mirror(eye_outer), mirror(eye_inner)),
            },
            Slit {
                row: eye_row,
                corners: (eye_inner, eye_outer),
            },
        ];
        let mouth = Slit {
            row: mouth_row,
            corners: (mirror(mouth_corner), mouth_corner),
        };

        let mut kinds = Vec::new();
        let mut uv = Vec::new();
        let pole = 0;
        kinds.push(VertexKind::Pole);
        uv.push([0.5 * SKIN_U, 0.0]);
        let mut grid = vec![vec![0usize; COLS + 1]; rows];
        for (r, row) in grid.iter_mut().enumerate() {
            for (c, slot) in row.iter_mut().enumerate() {
                *slot = kinds.len();
                kinds.push(VertexKind::Grid {
                    row: r,
                    col: c,
                    lower: false,
                });
                uv.push([
                    SKIN_U * c as f32 / COLS as f32,
                    (r + 1) as f32 / (rows + 1) as f32,
                ]);
            }
        }
        let mut lower_copy = std::collections::HashMap::new();
        for slit in eyes.iter().chain(std::iter::once(&mouth)) {
            for c in slit.inner_cols() {
                lower_copy.insert((slit.row, c), kinds.len());
                kinds.push(VertexKind::Grid {
                    row: slit.row,
                    col: c,
                    lower: true,
                });
                uv.push(uv[grid[slit.row][c]]);
            }
        }
        let mut cavity = Vec::new();
        for c in mouth.corners.0..=mouth.corners.1 {
            let mut strip = Vec::new();
            for step in 1..=CAVITY_STEPS {
                strip.push(kinds.len());
                kinds.push(VertexKind::Cavity { col: c, step });
                uv.push(uv[grid[mouth.row][c]]);
            }
            cavity.push(strip);
        }
        let mut eyeballs = [0..0, 0..0];
        for (eye, range) in eyeballs.iter_mut().enumerate() {
            let start = kinds.len();
            kinds.push(VertexKind::Eyeball {
                eye,
                dir: [0.0, 0.0, -1.0],
            });
            uv.push(eye_uv(eye, 0.0, 0.0));
            for &theta in &EYE_RINGS {
                for s in 0..EYE_SEGMENTS {
                    let phi = 2.0 * PI * s as f32 / EYE_SEGMENTS as f32;
                    let dir = [theta.sin() * phi.cos(), theta.sin() * phi.sin(), -theta.cos()];
                    kinds.push(VertexKind::Eyeball { eye, dir });
                    uv.push(eye_uv(eye, theta, phi));
                }
            }
            *range = start..kinds.len();
        }

        let mut topo = HeadTopology {
            mean_face,
            regions: vec![Region::Skin; kinds.len()],
            kinds,
            uv,
            triangles: Vec::new(),
            row_y,
            col_lon,
            grid,
            lower_copy,
            pole,
            eyes,
            mouth,
            eye_row,
            cavity,
            eyeballs,
        };
        topo.triangles = topo.make_triangles();
        topo.regions = topo.make_regions();
        topo
    }

    pub fn n_vertices(&self) -> usize {
        self.kinds.len()
    }

    pub fn n_rows(&self) -> usize {
        self.row_y.len()
    }

    /// The grid vertex at `(row, col)`; `below` picks the lower copy on a slit row.
    pub fn grid_vertex(&self, row: usize, col: usize, below: bool) -> usize {
        if below {
            if let Some(&v) = self.lower_copy.get(&(row, col)) {
                return v;
            }
        }
        self.grid[row][col]
    }

    /// Cavity vertices behind mouth column `col` (front to back to front).
    pub fn cavity_column(&self, col: usize) -> &[usize] {
        &self.cavity[col - self.mouth.corners.0]
    }

    fn make_triangles(&self) -> Vec<[u32; 3]> {
        let mut tris = Vec::new();
        let mut quad = |a: usize, b: usize, c: usize, d: usize| {
            // a = (r, c), b = (r, c + 1), c = (r + 1, c), d = (r + 1, c + 1) in a frame where
            // columns run +x and rows +y on a surface facing -z.
            tris.push([a as u32, c as u32, b as u32]);
            tris.push([b as u32, c as u32, d as u32]);
        };
        for r in 0..self.n_rows() - 1 {
            for c in 0..COLS {
                quad(
                    self.grid_vertex(r, c, true),
                    self.grid_vertex(r, c + 1, true),
                    self.grid_vertex(r + 1, c, false),
                    self.grid_vertex(r + 1, c + 1, false),
                );
            }
        }
        // Cavity strip: upper lip line, cavity steps, lower lip line.
        let strip = |k: usize| -> Vec<usize> {
            let c = self.mouth.corners.0 + k;
            let mut s = vec![self.grid_vertex(self.mouth.row, c, false)];
            s.extend_from_slice(&self.cavity[k]);
            s.push(self.grid_vertex(self.mouth.row, c, true));
            s
        };
        for k in 0..self.cavity.len() - 1 {
            let (s0, s1) = (strip(k), strip(k + 1));
            for t in 0..s0.len() - 1 {
                quad(s0[t], s1[t], s0[t + 1], s1[t + 1]);
            }
        }
        // Crown fan: the first row runs +x at the front, the pole sits above (-y).
        for c in 0..COLS {
            tris.push([
                self.pole as u32,
                self.grid[0][c] as u32,
                self.grid[0][c + 1] as u32,
            ]);
        }
        // Eyeballs: pole fan then ring quads; rings run counter-clockwise about -z.
        for range in &self.eyeballs {
            let s0 = range.start;
            let ring = |i: usize, s: usize| s0 + 1 + i * EYE_SEGMENTS + s % EYE_SEGMENTS;
            for s in 0..EYE_SEGMENTS {
                tris.push([s0 as u32, ring(0, s + 1) as u32, ring(0, s) as u32]);
            }
            for i in 0..EYE_RINGS.len() - 1 {
                for s in 0..EYE_SEGMENTS {
                    let (a, b, c, d) = (ring(i, s), ring(i, s + 1), ring(i + 1, s), ring(i + 1, s + 1));
                    tris.push([a as u32, b as u32, c as u32]);
                    tris.push([b as u32, d as u32, c as u32]);
                }
            }
        }
        tris
    }

    fn make_regions(&self) -> Vec<Region> {
        let mean = self.mean_face.anatomy();
        let (pos, anchors) = self.neutral_skin(&mean);
        let mut regions = vec![Region::Skin; self.n_vertices()];
        for (v, kind) in self.kinds.iter().enumerate() {
            regions[v] = match *kind {
                VertexKind::Pole => Region::Skin,
                VertexKind::Cavity { .. } => Region::MouthInterior,
                VertexKind::Eyeball { dir, .. } => {
                    let theta = (-dir[2]).clamp(-1.0, 1.0).acos();
                    if theta <= PUPIL_ANGLE + 1e-3 {
                        Region::Pupil
                    } else if theta <= IRIS_ANGLE + 1e-3 {
                        Region::Iris
                    } else {
                        Region::Sclera
                    }
                }
                VertexKind::Grid { row, col, lower } => {
                    let [x, y, z] = pos[v];
                    let front = z < -40.0 && self.col_lon[col].abs() < 1.4;
                    let mw = anchors.mouth_half_width;
                    let dy = y - anchors.mouth_y;
                    let s = (x / mw).abs();
                    let brow_y = anchors.brow_y - 5.0 * (1.0 - ((x.abs() - 33.0) / 22.0).powi(2)).max(0.0);
                    let nostril = [-1.0f32, 1.0].iter().any(|&side| {
                        let (nx, ny) = (side * 0.42 * mean.nose_half_width, anchors.nose_tip[1] + 5.0);
                        gauss2(x - nx, y - ny, 3.0, 2.0) > 0.45
                    });
                    let on_mouth_row =
                        row == self.mouth.row && col > self.mouth.corners.0 && col < self.mouth.corners.1;
                    if !front {
                        Region::Skin
                    } else if s <= 1.0
                        && ((dy <= 0.0 && !lower && -dy <= upper_lip_height(&mean, s) + 0.5)
                            || ((dy >= 0.0 || lower) && dy <= lower_lip_height(&mean, s) + 0.5))
                        || on_mouth_row
                    {
                        Region::Lips
                    } else if nostril {
                        Region::Nostril
                    } else if x.abs() > 12.0 && x.abs() < 56.0 && (y - brow_y).abs() < 3.6 {
                        Region::Brow
                    } else {
                        Region::Skin
                    }
                }
            };
        }
        regions
    }

    /// Neutral positions of every vertex for `anat` (lids at rest, mouth closed) and the
    /// anchors. `displace` adds identity detail to grid vertices before lids, cavity and
    /// eyeballs are fitted to the skin.
    pub fn neutral_skin(&self, anat: &Anatomy) -> (Vec<[f32; 3]>, Anchors) {
        self.neutral_with(anat, |_, _| [0.0; 3])
    }

    /// As `neutral_skin`, with an extra displacement `displace(vertex, base position)` on grid
    /// vertices (low-frequency identity fields).
    pub fn neutral_with(
        &self,
        anat: &Anatomy,
        displace: impl Fn(usize, [f32; 3]) -> [f32; 3],
    ) -> (Vec<[f32; 3]>, Anchors) {
        let (mut pos, anchors) = self.skin_with(anat, displace);
        self.finish(&anchors, &mut pos, [1.0, 1.0]);
        (pos, anchors)
    }

    /// The skin before `finish`: grid and pole placed, lids shut on the slit rows, cavity and
    /// eyeballs not yet placed. Expressions displace these positions and then call `finish`.
    pub fn skin_with(
        &self,
        anat: &Anatomy,
        displace: impl Fn(usize, [f32; 3]) -> [f32; 3],
    ) -> (Vec<[f32; 3]>, Anchors) {
        let n = self.n_vertices();
        let mut pos = vec![[0.0f32; 3]; n];
        let anchors = self.anchors(anat);
        for (v, kind) in self.kinds.iter().enumerate() {
            match *kind {
                VertexKind::Grid { row, col, .. } => {
                    let p = self.skin_point(anat, &anchors, row, col);
                    let d = displace(v, p);
                    pos[v] = [p[0] + d[0], p[1] + d[1], p[2] + d[2]];
                }
                VertexKind::Pole => {
                    let d = displace(v, [0.0, -CRANIUM_HALF_HEIGHT, 0.0]);
                    pos[v] = [d[0], -CRANIUM_HALF_HEIGHT + d[1], d[2]];
                }
                _ => {}
            }
        }
        let anchors = self.place_eyes(anchors, &pos);
        (pos, anchors)
    }

    /// Anchors that follow from the anatomy alone (eye centres are refined from the skin).
    fn anchors(&self, anat: &Anatomy) -> Anchors {
        let mouth_y = 62.0 * anat.face_length;
        let chin_y = 106.0 * anat.face_length;
        Anchors {
            eye_centre: [[-32.0, 0.0, -70.0], [32.0, 0.0, -70.0]],
            eye_half_width: [15.0, 15.0],
            eye_slit_x: [-32.0, 32.0],
            eye_y: 0.0,
            mouth_y,
            mouth_half_width: 25.0 * anat.mouth_width,
            nose_tip: [
                0.0,
                anat.nose_length * anat.face_length,
                -anat.face_depth - anat.nose_protrusion,
            ],
            chin_y,
            brow_y: -22.0 + anat.brow_offset,
            jaw_pivot: [0.0, 12.0 * anat.face_length, 5.0],
            lid_up: 5.0 * anat.eye_size,
            lid_down: 3.5 * anat.eye_size,
            eyeball_radius: anat.eyeball_radius * anat.eye_size.sqrt(),
        }
    }

    /// The base head surface plus the identity's anatomical features, at a grid node.
    fn skin_point(&self, anat: &Anatomy, a: &Anchors, row: usize, col: usize) -> [f32; 3] {
        let yt = self.row_y[row];
        let lon = self.col_lon[col];
        let (mut wf, wb, mut ff, fb) = cross_section(yt);
        let width = anat.head_half_width / 75.0;
        wf *= width;
        let wb = wb * width;
        if yt > 45.0 {
            wf *= 1.0
                + (anat.jaw_width - 1.0) * smoothstep(45.0, 75.0, yt) * (1.0 - smoothstep(108.0, 125.0, yt));
        }
        ff *= anat.face_depth / 86.0;
        let b = smoothstep(55f32.to_radians(), 115f32.to_radians(), lon.abs());
        let mut x = lon.sin() * (wf + (wb - wf) * b);
        let y = if yt > 0.0 { yt * anat.face_length } else { yt };
        let mut z = if lon.abs() <= PI / 2.0 {
            -lon.cos() * ff
        } else {
            -lon.cos() * fb
        };
        // Eye spacing and mouth width are horizontal scalings about the midline near them.
        x *= 1.0 + (anat.eye_spacing - 1.0) * gauss2(0.0, y - a.eye_y, 1.0, 22.0);
        x *= 1.0 + (anat.mouth_width - 1.0) * gauss2(0.0, y - a.mouth_y, 1.0, 12.0);
        let front = smoothstep(0.25, 0.75, lon.cos());
        if front > 0.0 {
            let d = self.features(anat, a, x, y);
            x += front * d[0];
            z += front * d[2];
            // Features never push in-plane heights, so rows stay ordered.
            return [x, y + front * d[1], z];
        }
        [x, y, z]
    }

    /// Anatomical relief in the face plane: displacement at frontal position `(x, y)`.
    fn features(&self, anat: &Anatomy, a: &Anchors, x: f32, y: f32) -> [f32; 3] {
        let ax = x.abs();
        let sx = x.signum();
        let mut d = [0.0f32; 3];
        // Eye sockets, pushed back around the eyes.
        d[2] += 9.0 * gauss2(ax - 32.0 * anat.eye_spacing, y - a.eye_y, 15.0, 10.0);
        // Brow ridge over the sockets.
        let brow_y = a.brow_y - 5.0 * (1.0 - ((ax - 33.0) / 22.0).powi(2)).max(0.0);
        d[2] -= anat.brow_ridge * gauss2(0.0, y - brow_y - 3.0, 1.0, 5.0) * smoothstep(62.0, 40.0, ax);
        // Forehead slope above the brow.
        // Forehead slope above the brow, fading out toward the crown where the rows converge.
        let above = ((brow_y - 8.0 - y) / 100.0).clamp(0.0, 0.6);
        d[2] += anat.forehead_slope
            * above
            * above
            * 2.5
            * smoothstep(-CRANIUM_HALF_HEIGHT, -CRANIUM_HALF_HEIGHT + 50.0, y);
        // Nose: a ridge from the root to the tip, widening into the alae.
        let root_y = a.eye_y - 6.0;
        let tip_y = a.nose_tip[1];
        let t = ((y - root_y) / (tip_y - root_y)).clamp(0.0, 1.0);
        let ridge = if y < root_y {
            5.0 * (-((y - root_y) / 6.0).powi(2)).exp()
        } else if y <= tip_y {
            5.0 + (anat.nose_protrusion - 5.0) * t.powf(1.4)
        } else {
            anat.nose_protrusion * (-((y - tip_y) / 5.5).powi(2)).exp()
        };
        let half = 6.0 + (anat.nose_half_width * 0.55 - 6.0) * t;
        d[2] -= ridge
            * (-(x / half).powi(2)).exp()
            * if y < root_y {
                smoothstep(-40.0, -14.0, y)
            } else {
                1.0
            };
        // Alae beside the tip, nostrils under it.
        d[2] -= 7.0 * gauss2(ax - anat.nose_half_width * 0.7, y - tip_y - 3.0, 4.5, 4.0);
        d[2] += 4.0 * gauss2(ax - anat.nose_half_width * 0.42, y - tip_y - 5.0, 2.5, 1.8);
        // Cheekbones and cheeks.
        d[2] -= anat.cheekbone * gauss2(ax - 44.0, y - 16.0, 13.0, 9.0);
        d[0] += sx * anat.cheekbone * 0.5 * gauss2(ax - 55.0, y - 16.0, 10.0, 10.0);
        d[2] -= anat.cheek_fullness * gauss2(ax - 40.0, y - (a.mouth_y - 12.0), 13.0, 14.0);
        d[0] += sx * anat.cheek_fullness * 0.8 * gauss2(ax - 52.0, y - (a.mouth_y - 10.0), 12.0, 16.0);
        // Muzzle, lips, philtrum and the fold under the lower lip.
        let mw = a.mouth_half_width;
        d[2] -= 7.0 * gauss2(x, y - a.mouth_y, mw * 1.1, 16.0);
        let s = (x / mw).clamp(-1.2, 1.2);
        let up = upper_lip_height(anat, s.abs());
        let down = lower_lip_height(anat, s.abs());
        let across = (1.0 - s * s).max(0.0).sqrt();
        d[2] -= 3.5
            * anat.lip_thickness
            * across
            * gauss2(0.0, y - (a.mouth_y - up * 0.5), 1.0, (up * 0.55).max(0.5));
        d[2] -= 4.0
            * anat.lip_thickness
            * across
            * gauss2(0.0, y - (a.mouth_y + down * 0.45), 1.0, (down * 0.55).max(0.5));
        d[2] += 1.5 * gauss2(x, y - (a.mouth_y - up - 5.0), 2.5, 4.0);
        d[2] += 2.5 * gauss2(x, y - (a.mouth_y + down + 5.0), mw * 0.7, 3.0);
        // Chin.
        d[2] -= anat.chin_protrusion * gauss2(x, y - (a.chin_y - 12.0), 15.0, 9.0);
        d
    }

    /// Eye centres from the skin: (x, y) at the mean of the six iBUG eye points (300-W's pupil),
    /// depth just behind the skin at the socket.
    fn place_eyes(&self, mut a: Anchors, pos: &[[f32; 3]]) -> Anchors {
        for (e, slit) in self.eyes.iter().enumerate() {
            let pts = self.eye_landmark_vertices(e);
            let (c0, c1) = (
                pos[self.grid_vertex(slit.row, slit.corners.0, false)],
                pos[self.grid_vertex(slit.row, slit.corners.1, false)],
            );
            let cx = 0.5 * (c0[0] + c1[0]);
            let half = 0.5 * (c1[0] - c0[0]).abs();
            let mean_x = pts.iter().map(|&v| pos[v][0]).sum::<f32>() / pts.len() as f32;
            // Lid offsets the landmark points will get from the opening profile (see `finish`).
            let mean_y = pts
                .iter()
                .map(|&v| {
                    let p = pos[v];
                    let prof = lid_profile((p[0] - cx) / half);
                    match self.kinds[v] {
                        VertexKind::Grid { lower: true, .. } => p[1] + a.lid_down * prof,
                        VertexKind::Grid { row, .. } if row == slit.row && prof > 0.0 => {
                            p[1] - a.lid_up * prof
                        }
                        _ => p[1],
                    }
                })
                .sum::<f32>()
                / pts.len() as f32;
            let mid = pos[self.grid_vertex(slit.row, (slit.corners.0 + slit.corners.1) / 2, false)];
            let r = a.eyeball_radius;
            a.eye_centre[e] = [mean_x, mean_y, mid[2] - 1.0 + r];
            a.eye_half_width[e] = half;
            a.eye_slit_x[e] = cx;
        }
        a.eye_y = 0.5 * (a.eye_centre[0][1] + a.eye_centre[1][1]);
        a
    }

    /// The six iBUG points of eye `e` in iBUG order for that eye: for the subject's right eye
    /// (e = 0) outer corner, upper outer, upper inner, inner corner, lower inner, lower outer;
    /// for the subject's left eye (e = 1) inner corner, upper inner, upper outer, outer corner,
    /// lower outer, lower inner.
    pub fn eye_landmark_vertices(&self, e: usize) -> [usize; 6] {
        let slit = &self.eyes[e];
        let (c0, c1) = slit.corners;
        let span = (c1 - c0) as f32;
        let a = c0 + (span / 3.0).round() as usize;
        let b = c1 - (span / 3.0).round() as usize;
        let r = slit.row;
        // Columns run toward the subject's left: c0 is the image-left corner of either eye.
        [
            self.grid_vertex(r, c0, false),
            self.grid_vertex(r, a, false),
            self.grid_vertex(r, b, false),
            self.grid_vertex(r, c1, false),
            self.grid_vertex(r, b, true),
            self.grid_vertex(r, a, true),
        ]
    }

    /// Fits the parts that follow the skin: opens the lids by `openness` (1 = at rest, 0 =
    /// closed; subject's right eye first) and lays them on the eyeball, rebuilds the mouth cavity
    /// behind the lips and places the eyeballs.
    pub fn finish(&self, a: &Anchors, pos: &mut [[f32; 3]], openness: [f32; 2]) {
        for (e, slit) in self.eyes.iter().enumerate() {
            let c = a.eye_centre[e];
            let half = a.eye_half_width[e];
            let r = a.eyeball_radius + 1.2;
            // Closed lids meet a little below the slit row.
            let up = a.lid_up * openness[e] - (1.0 - openness[e]) * 0.6 * a.lid_down;
            let down = a.lid_down * (0.4 + 0.6 * openness[e]);
            for (v, kind) in self.kinds.iter().enumerate() {
                let VertexKind::Grid { row, lower, .. } = *kind else {
                    continue;
                };
                let p = pos[v];
                let s = (p[0] - a.eye_slit_x[e]) / half;
                if s.abs() > 1.6 {
                    continue;
                }
                let prof = lid_profile(s);
                let dist = self.row_y[row] - self.row_y[slit.row];
                let fall = (-(dist / 11.0).powi(2)).exp();
                let below = lower || row > slit.row;
                let dy = if row == slit.row && !lower {
                    -up * prof
                } else if below {
                    down * prof * fall
                } else {
                    -up * prof * fall
                };
                let mut q = [p[0], p[1] + dy, p[2]];
                // Lids lie on the eyeball (Eq.-free geometry: keep skin outside the ball).
                let (dx, dyc) = (q[0] - c[0], q[1] - c[1]);
                let inside = r * r - dx * dx - dyc * dyc;
                if inside > 0.0 && q[2] < c[2] {
                    // The lid margins wrap onto the ball (deep at the corners), the skin
                    // around them follows part of the way.
                    let front = c[2] - inside.sqrt();
                    let w = smoothstep(1.6, 1.0, s.abs()) * (-(dist / 6.0).powi(2)).exp();
                    q[2] = if q[2] > front {
                        front
                    } else {
                        q[2] + w * (front - q[2])
                    };
                }
                pos[v] = q;
            }
        }
        // Mouth cavity: an S-shaped pocket from the upper lip back and down to the lower lip.
        let depth = 16.0;
        let height = 7.0;
        for (k, strip) in self.cavity.iter().enumerate() {
            let col = self.mouth.corners.0 + k;
            let u = pos[self.grid_vertex(self.mouth.row, col, false)];
            let l = pos[self.grid_vertex(self.mouth.row, col, true)];
            let n = strip.len() + 1;
            let edge = if k == 0 || k + 1 == self.cavity.len() {
                0.5
            } else {
                1.0
            };
            for (i, &v) in strip.iter().enumerate() {
                let s = (i + 1) as f32 / n as f32;
                pos[v] = [
                    u[0] + (l[0] - u[0]) * s,
                    u[1] + (l[1] - u[1]) * s - height * edge * (2.0 * PI * s).sin(),
                    u[2] + (l[2] - u[2]) * s + depth * edge * (PI * s).sin(),
                ];
            }
        }
        for (e, range) in self.eyeballs.iter().enumerate() {
            let c = a.eye_centre[e];
            for v in range.clone() {
                if let VertexKind::Eyeball { dir, .. } = self.kinds[v] {
                    pos[v] = [
                        c[0] + a.eyeball_radius * dir[0],
                        c[1] + a.eyeball_radius * dir[1],
                        c[2] + a.eyeball_radius * dir[2],
                    ];
                }
            }
        }
    }
}

/// The skin's UV chart spans `u` in `[0, SKIN_U]`; each eyeball has a disc in the strip beyond.
const SKIN_U: f32 = 0.9;

/// Polar UV disc of eyeball `eye` (centre = pupil).
fn eye_uv(eye: usize, theta: f32, phi: f32) -> [f32; 2] {
    let r = 0.024 * theta / EYE_RINGS[EYE_RINGS.len() - 1];
    let centre = [SKIN_U + 0.05, 0.25 + 0.5 * eye as f32];
    [centre[0] + r * phi.cos(), centre[1] + r * phi.sin()]
}

/// Shape of the eye opening across the slit: 1 at the centre, 0 at the corners.
pub fn lid_profile(s: f32) -> f32 {
    (1.0 - s * s).max(0.0).powf(0.7)
}

/// Upper lip height above the mouth line at relative position `s` = |x| / half width.
pub fn upper_lip_height(anat: &Anatomy, s: f32) -> f32 {
    // Cupid's bow: a dip at the midline, peaks at s ~ 0.25.
    let bow = 1.0 + 0.18 * (-((s - 0.28) / 0.16).powi(2)).exp() - 0.12 * (-(s / 0.1).powi(2)).exp();
    7.5 * anat.lip_thickness * (1.0 - s * s).max(0.0).sqrt() * bow
}

pub fn lower_lip_height(anat: &Anatomy, s: f32) -> f32 {
    9.0 * anat.lip_thickness * (1.0 - s * s).max(0.0).powf(0.6)
}
