//! The 68 iBUG landmarks on the template: 51 inner points (17-67) as fixed vertices placed
//! anatomically, and the 17 jaw points (0-16) sampled from horizontal rows of cheek and jaw
//! vertices by the convex-hull rule, so they follow the silhouette as the head turns.
//!
//! Vertices are chosen once on the mean face; left-right pairs use mirrored grid columns, so the
//! map is exactly symmetric. The six points of each eye average to the eyeball centre (the
//! pupil), as 300-W's eye-centre normalisation assumes.

use crate::mesh::{lower_lip_height, upper_lip_height, HeadTopology, MeanFace, VertexKind, COLS, MID_COL};
use facecap::face3d::{ContourRows, LandmarkMap};

/// The chin line is the row nearest this template height.
const CONTOUR_CHIN_Y: f32 = 106.0;

/// Where the landmarks that are placement choices go (mm on the mean face, template heights for
/// the contour): what differs between the template and the 300-W calibrated mean face.
struct Layout {
    /// Brow points 22..26 (mirrored 21..17), distance from the midline.
    brow_x: [f32; 5],
    /// Nose bridge top (27), height relative to the eyes.
    bridge_top_y: f32,
    /// Nose base (33), below the tip.
    subnasale_dy: f32,
    /// Nostril points 34 / 32 and 35 / 31: distance from the midline, height below the tip.
    nostril_inner: (f32, f32),
    nostril_outer: (f32, f32),
    /// Jaw landmarks start at this template height.
    contour_top_y: f32,
}

fn layout(mean_face: MeanFace) -> Layout {
    match mean_face {
        // the jaw from ear level, below the eyes
        MeanFace::Template => Layout {
            brow_x: [16.0, 25.0, 34.0, 43.0, 52.0],
            bridge_top_y: -3.0,
            subnasale_dy: 7.0,
            nostril_inner: (5.0, 7.0),
            nostril_outer: (10.0, 5.5),
            contour_top_y: 8.0,
        },
        // 300-W's jaw line starts at eye level; its brows run wider, its nose base lower
        MeanFace::Annotated300W => Layout {
            brow_x: [14.0, 24.5, 35.5, 46.5, 55.0],
            bridge_top_y: 1.0,
            subnasale_dy: 9.5,
            nostril_inner: (7.5, 8.0),
            nostril_outer: (14.0, 7.0),
            contour_top_y: -4.0,
        },
    }
}

/// The iBUG 68 landmark map of the template.
pub fn ibug68_landmark_map(topo: &HeadTopology) -> LandmarkMap {
    let mean = topo.mean_face.anatomy();
    let lay = layout(topo.mean_face);
    let (pos, anchors) = topo.neutral_skin(&mean);
    let front_grid =
        |v: usize| matches!(topo.kinds[v], VertexKind::Grid { lower: false, .. }) && pos[v][2] < -40.0;
    // Nearest front grid vertex (upper copy) to a frontal target on the subject's left.
    let pick = |x: f32, y: f32| -> usize {
        (0..topo.n_vertices())
            .filter(|&v| front_grid(v) && pos[v][0] >= -1e-3)
            .min_by(|&a, &b| {
                let d = |v: usize| (pos[v][0] - x).powi(2) + (pos[v][1] - y).powi(2);
                d(a).total_cmp(&d(b))
            })
            .unwrap_or(topo.pole)
    };
    let mirror = |v: usize| match topo.kinds[v] {
        VertexKind::Grid { row, col, lower } => topo.grid_vertex(row, COLS - col, lower),
        _ => v,
    };
    let midline = |y: f32| -> usize {
        (0..topo.n_rows())
            .map(|r| topo.grid_vertex(r, MID_COL, false))
            .min_by(|&a, &b| (pos[a][1] - y).abs().total_cmp(&(pos[b][1] - y).abs()))
            .unwrap_or(topo.pole)
    };
    let mut inner: Vec<(usize, usize)> = Vec::with_capacity(51);
    let pair = |left_landmark: usize, right_landmark: usize, v: usize, inner: &mut Vec<(usize, usize)>| {
        inner.push((left_landmark, v));
        inner.push((right_landmark, mirror(v)));
    };
    // Brows: 22..26 on the subject's left, inner to outer; 21..17 mirror them.
    for (k, &x) in lay.brow_x.iter().enumerate() {
        let y = anchors.brow_y - 5.0 * (1.0 - ((x - 33.0) / 22.0).powi(2)).max(0.0);
        pair(22 + k, 21 - k, pick(x, y), &mut inner);
    }
    // Nose bridge 27..30 down the midline to the tip; lower nose 31..35.
    let tip_y = mean.nose_length * mean.face_length;
    for (k, &y) in [lay.bridge_top_y, 0.33 * tip_y, 0.66 * tip_y, tip_y]
        .iter()
        .enumerate()
    {
        inner.push((27 + k, midline(y)));
    }
    inner.push((33, midline(tip_y + lay.subnasale_dy)));
    let (ix, iy) = lay.nostril_inner;
    pair(34, 32, pick(ix, tip_y + iy), &mut inner);
    let (ox, oy) = lay.nostril_outer;
    pair(35, 31, pick(ox, tip_y + oy), &mut inner);
    // Eyes from the slits.
    for (k, &v) in topo.eye_landmark_vertices(0).iter().enumerate() {
        inner.push((36 + k, v));
    }
    for (k, &v) in topo.eye_landmark_vertices(1).iter().enumerate() {
        inner.push((42 + k, v));
    }
    // Mouth: corners of the slit, outer contour on the vermilion border, inner on the slit.
    let m = &topo.mouth;
    let mw = anchors.mouth_half_width;
    let my = anchors.mouth_y;
    pair(
        54,
        48,
        topo.grid_vertex(m.row, m.corners.1 + 1, false),
        &mut inner,
    );
    pair(64, 60, topo.grid_vertex(m.row, m.corners.1, false), &mut inner);
    inner.push((51, midline(my - upper_lip_height(&mean, 0.0))));
    pair(
        52,
        50,
        pick(0.35 * mw, my - upper_lip_height(&mean, 0.35)),
        &mut inner,
    );
    pair(
        53,
        49,
        pick(0.7 * mw, my - upper_lip_height(&mean, 0.7)),
        &mut inner,
    );
    let below = |x: f32, y: f32| -> usize {
        let v = pick(x, y);
        match topo.kinds[v] {
            VertexKind::Grid { row, col, .. } => topo.grid_vertex(row, col, true),
            _ => v,
        }
    };
    inner.push((57, below(0.0, my + lower_lip_height(&mean, 0.0))));
    pair(
        56,
        58,
        below(0.35 * mw, my + lower_lip_height(&mean, 0.35)),
        &mut inner,
    );
    pair(
        55,
        59,
        below(0.7 * mw, my + lower_lip_height(&mean, 0.7)),
        &mut inner,
    );
    let slit_col = |x: f32| -> usize {
        m.inner_cols()
            .min_by(|&a, &b| {
                let d = |c: usize| (pos[topo.grid_vertex(m.row, c, false)][0] - x).abs();
                d(a).total_cmp(&d(b))
            })
            .unwrap_or(MID_COL)
    };
    inner.push((62, topo.grid_vertex(m.row, MID_COL, false)));
    inner.push((66, topo.grid_vertex(m.row, MID_COL, true)));
    let c = slit_col(0.45 * mw);
    pair(63, 61, topo.grid_vertex(m.row, c, false), &mut inner);
    pair(65, 67, topo.grid_vertex(m.row, c, true), &mut inner);
    inner.sort();

    LandmarkMap {
        inner,
        contour_landmarks: (0..17).collect(),
        contour_rows: jaw_contour_rows(topo),
        n_landmarks: 68,
    }
}

/// Horizontal lines of cheek and jaw vertices: the subject's right side from ear level down to
/// the chin (each line from the side toward the front), the chin line, then the left side from
/// the chin up (each line from the front toward the side).
pub fn jaw_contour_rows(topo: &HeadTopology) -> ContourRows {
    let top = layout(topo.mean_face).contour_top_y;
    let rows: Vec<usize> = (0..topo.n_rows())
        .filter(|&r| topo.row_y[r] >= top && topo.row_y[r] < CONTOUR_CHIN_Y - 2.0)
        .collect();
    let chin_row = (0..topo.n_rows())
        .min_by(|&a, &b| {
            (topo.row_y[a] - CONTOUR_CHIN_Y)
                .abs()
                .total_cmp(&(topo.row_y[b] - CONTOUR_CHIN_Y).abs())
        })
        .unwrap_or(0);
    let max_lon = |y: f32| -> f32 {
        let t = ((y - 75.0) / 33.0).clamp(0.0, 1.0);
        (95.0 + (25.0 - 95.0) * t).to_radians()
    };
    let min_lon = 10f32.to_radians();
    let skip = |r: usize, c: usize| r == topo.mouth.row && topo.mouth.inner_cols().contains(&c);
    let left_line = |r: usize| -> Vec<usize> {
        let lmax = max_lon(topo.row_y[r]);
        (MID_COL..=COLS)
            .filter(|&c| topo.col_lon[c] >= min_lon && topo.col_lon[c] <= lmax && !skip(r, c))
            .map(|c| topo.grid_vertex(r, c, false))
            .collect()
    };
    let right_line = |r: usize| -> Vec<usize> {
        let lmax = max_lon(topo.row_y[r]);
        (0..=MID_COL)
            .filter(|&c| -topo.col_lon[c] >= min_lon && -topo.col_lon[c] <= lmax && !skip(r, c))
            .map(|c| topo.grid_vertex(r, c, false))
            .collect()
    };
    let mut out: Vec<Vec<usize>> = rows.iter().map(|&r| right_line(r)).collect();
    let chin_lon = max_lon(topo.row_y[chin_row]);
    out.push(
        (0..=COLS)
            .filter(|&c| topo.col_lon[c].abs() <= chin_lon)
            .map(|c| topo.grid_vertex(chin_row, c, false))
            .collect(),
    );
    out.extend(rows.iter().rev().map(|&r| left_line(r)));
    ContourRows { rows: out }
}
