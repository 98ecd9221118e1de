//! Sanity of the procedural template and morphable model: topology, winding, regions,
//! determinism, symmetry and what the named expressions do.

use facecap_synth::landmarks::ibug68_landmark_map;
use facecap_synth::mesh::{Region, VertexKind};
use facecap_synth::morphable::{
    training_expressions, IdentityParams, MorphableModel, EXPRESSIONS, IDENTITY_MODES,
};
use std::collections::HashMap;
use std::sync::OnceLock;

fn model() -> &'static MorphableModel {
    static M: OnceLock<MorphableModel> = OnceLock::new();
    M.get_or_init(|| MorphableModel::new(5))
}

fn sub(a: [f32; 3], b: [f32; 3]) -> [f32; 3] {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

fn cross(u: [f32; 3], v: [f32; 3]) -> [f32; 3] {
    [
        u[1] * v[2] - u[2] * v[1],
        u[2] * v[0] - u[0] * v[2],
        u[0] * v[1] - u[1] * v[0],
    ]
}

fn dot(u: [f32; 3], v: [f32; 3]) -> f32 {
    u[0] * v[0] + u[1] * v[1] + u[2] * v[2]
}

fn weights(name: &str, w: f32) -> [f32; EXPRESSIONS.len()] {
    let mut out = [0.0; EXPRESSIONS.len()];
    out[EXPRESSIONS.iter().position(|&n| n == name).unwrap()] = w;
    out
}

#[test]
fn template_has_about_4000_vertices_and_valid_triangles() {
    let t = &model().topology;
    let n = t.n_vertices();
    assert!((3500..=4500).contains(&n), "{n} vertices");
    assert_eq!(t.uv.len(), n);
    assert_eq!(t.regions.len(), n);
    assert!(t.triangles.iter().flatten().all(|&v| (v as usize) < n));
    assert!(t.uv.iter().flatten().all(|c| (0.0..=1.0).contains(c)));
    // Every vertex is used by some triangle.
    let mut used = vec![false; n];
    for &v in t.triangles.iter().flatten() {
        used[v as usize] = true;
    }
    assert!(used.iter().all(|&u| u));
}

#[test]
fn winding_is_consistent_across_every_shared_edge() {
    // In a consistently oriented surface each directed edge occurs once, and an interior edge's
    // two triangles traverse it in opposite directions.
    let t = &model().topology;
    let mut directed: HashMap<(u32, u32), usize> = HashMap::new();
    for tri in &t.triangles {
        for k in 0..3 {
            *directed.entry((tri[k], tri[(k + 1) % 3])).or_insert(0) += 1;
        }
    }
    let dup = directed.iter().filter(|(_, &c)| c > 1).count();
    assert_eq!(dup, 0, "{dup} directed edges used twice (flipped neighbours)");
}

#[test]
fn normals_point_outward_and_no_triangle_is_degenerate() {
    let m = model();
    let t = &m.topology;
    for (name, w) in [
        ("neutral", [0.0; EXPRESSIONS.len()]),
        ("jaw_open", weights("jaw_open", 1.0)),
        ("eyes_closed_left", weights("eyes_closed_left", 1.0)),
    ] {
        let p = m.face(&IdentityParams::mean(), &w);
        let (mut skin, mut skin_out) = (0, 0);
        for tri in &t.triangles {
            let [a, b, c] = tri.map(|v| v as usize);
            let n = cross(sub(p[b], p[a]), sub(p[c], p[a]));
            let area = 0.5 * dot(n, n).sqrt();
            assert!(area > 1e-3, "{name}: degenerate triangle {tri:?} (area {area})");
            let centroid = [
                (p[a][0] + p[b][0] + p[c][0]) / 3.0,
                (p[a][1] + p[b][1] + p[c][1]) / 3.0,
                (p[a][2] + p[b][2] + p[c][2]) / 3.0,
            ];
            match t.kinds[a] {
                VertexKind::Eyeball { eye, .. } => {
                    // The eyeballs do not rotate: the centre is one radius (12 on the mean face)
                    // behind the front pole, the eyeball's first vertex.
                    let front = p[t.eyeballs[eye].start];
                    let centre = [front[0], front[1], front[2] + 12.0];
                    assert!(
                        dot(n, sub(centroid, centre)) > 0.0,
                        "{name}: eyeball triangle {tri:?} faces in"
                    );
                }
                VertexKind::Cavity { .. } => {}
                _ if t.regions[a] == Region::MouthInterior => {}
                _ => {
                    // Away from the head's vertical axis (through the centre, slightly behind).
                    skin += 1;
                    let axis = [0.0, centroid[1], 5.0];
                    if dot(n, sub(centroid, axis)) > 0.0 || (centroid[1] < -90.0 && n[1] < 0.0) {
                        skin_out += 1;
                    }
                }
            }
        }
        let frac = skin_out as f32 / skin as f32;
        // A few triangles in the nose, lips and under the chin face sideways of the axis test.
        assert!(frac > 0.97, "{name}: only {frac} of skin triangles face outward");
    }
}

#[test]
fn every_region_is_present() {
    let t = &model().topology;
    for r in [
        Region::Skin,
        Region::Brow,
        Region::Lips,
        Region::Nostril,
        Region::MouthInterior,
        Region::Sclera,
        Region::Iris,
        Region::Pupil,
    ] {
        let count = t.regions.iter().filter(|&&x| x == r).count();
        assert!(count > 0, "no {r:?} vertices");
    }
}

#[test]
fn the_template_is_mirror_symmetric() {
    let m = model();
    let t = &m.topology;
    let p = m.neutral(&IdentityParams::mean());
    let map = ibug68_landmark_map(t);
    let scheme = facecap::LandmarkScheme::ibug68();
    let vertex = |l: usize| map.inner.iter().find(|x| x.0 == l).map(|x| x.1);
    for l in 17..68 {
        let (a, b) = (vertex(l).unwrap(), vertex(scheme.mirror[l]).unwrap());
        let (pa, pb) = (p[a], p[b]);
        assert!(
            (pa[0] + pb[0]).abs() < 1e-3 && (pa[1] - pb[1]).abs() < 1e-3 && (pa[2] - pb[2]).abs() < 1e-3,
            "landmark {l}: {pa:?} vs {pb:?}"
        );
    }
}

#[test]
fn the_model_is_deterministic_for_a_seed() {
    let a = MorphableModel::new(9);
    let b = MorphableModel::new(9);
    let c = MorphableModel::new(10);
    let (ta, ia, _) = a.generate_tensor(3, 5, 1).unwrap();
    let (tb, ib, _) = b.generate_tensor(3, 5, 1).unwrap();
    let (tc, _, _) = c.generate_tensor(3, 5, 1).unwrap();
    assert_eq!(ta, tb);
    assert_eq!(ia, ib);
    assert_ne!(ta, tc, "the model seed changes the random identity fields");
    assert!(a.generate_tensor(3, 48, 1).is_err());
    assert!(a.generate_tensor(0, 5, 1).is_err());
}

#[test]
fn the_expression_set_matches_facewarehouse() {
    let set = training_expressions();
    assert_eq!(set.len(), 47);
    assert!(set[0].iter().all(|&w| w == 0.0), "expression 0 is neutral");
    assert!(EXPRESSIONS.len() >= 20 && IDENTITY_MODES.len() >= 13);
    for (i, a) in set.iter().enumerate() {
        for b in &set[i + 1..] {
            assert_ne!(a, b, "duplicate training expression");
        }
    }
}

#[test]
fn named_expressions_do_what_they_say() {
    let m = model();
    let t = &m.topology;
    let map = ibug68_landmark_map(t);
    let vertex = |l: usize| map.inner.iter().find(|x| x.0 == l).map(|x| x.1).unwrap();
    let id = IdentityParams::mean();
    let neutral = m.neutral(&id);
    let gap = |p: &[[f32; 3]], a: usize, b: usize| p[vertex(b)][1] - p[vertex(a)][1];
    // Jaw open separates the lips.
    let open = m.face(&id, &weights("jaw_open", 1.0));
    assert!(gap(&neutral, 62, 66).abs() < 0.5);
    assert!(gap(&open, 62, 66) > 10.0, "lip gap {}", gap(&open, 62, 66));
    // Closing the left eye (landmarks 42-47) shuts it and leaves the right one open.
    let shut = m.face(&id, &weights("eyes_closed_left", 1.0));
    assert!(gap(&neutral, 44, 46) > 5.0 && gap(&neutral, 37, 41) > 5.0);
    assert!(
        gap(&shut, 44, 46).abs() < 0.8,
        "left eye gap {}",
        gap(&shut, 44, 46)
    );
    assert!((gap(&shut, 37, 41) - gap(&neutral, 37, 41)).abs() < 1e-3);
    // Smiling widens the mouth; kissing narrows it.
    let width = |p: &[[f32; 3]]| p[vertex(54)][0] - p[vertex(48)][0];
    assert!(width(&m.face(&id, &weights("smile", 1.0))) > width(&neutral) + 4.0);
    assert!(width(&m.face(&id, &weights("kiss", 1.0))) < width(&neutral) - 4.0);
    // Brow raise lifts the brows.
    let raised = m.face(&id, &weights("brow_raise", 1.0));
    assert!(raised[vertex(19)][1] < neutral[vertex(19)][1] - 3.0);
}

#[test]
fn expressions_depend_on_the_identity() {
    // The same named expression displaces different faces differently (so the data tensor is
    // not a product of an identity part and an expression part).
    let m = model();
    let ids = MorphableModel::sample_identities(2, 3);
    let w = weights("smile", 1.0);
    let delta = |id: &IdentityParams| -> Vec<f32> {
        m.face(id, &w)
            .iter()
            .zip(m.neutral(id))
            .flat_map(|(a, b)| sub(*a, b))
            .collect()
    };
    let (d0, d1) = (delta(&ids[0]), delta(&ids[1]));
    let diff: f32 = d0
        .iter()
        .zip(&d1)
        .map(|(a, b)| (a - b).powi(2))
        .sum::<f32>()
        .sqrt();
    let norm: f32 = d0.iter().map(|a| a * a).sum::<f32>().sqrt();
    assert!(diff > 0.05 * norm, "smile deltas differ by {diff} of {norm}");
    // The uncompressed blendshapes (Eq. 4.12) reproduce the faces they were built from.
    let b = m.named_blendshapes(&ids[0]);
    assert_eq!(b.n_shapes(), EXPRESSIONS.len());
    let mut mix = [0.0f32; EXPRESSIONS.len()];
    mix[1] = 1.0;
    let via = b.apply(&mix);
    let direct = m.face(&ids[0], &w);
    assert!(via.iter().zip(&direct).all(|(a, b)| (a[0] - b[0]).abs() < 1e-3
        && (a[1] - b[1]).abs() < 1e-3
        && (a[2] - b[2]).abs() < 1e-3));
}

#[test]
fn random_identities_wearing_every_training_expression_stay_valid() {
    // Regression guard for folds (the forehead slope once sheared the crown rows).
    let m = model();
    let t = &m.topology;
    let reference = m.neutral(&IdentityParams::mean());
    let normal = |p: &[[f32; 3]], tri: &[u32; 3]| {
        let [a, b, c] = tri.map(|v| v as usize);
        cross(sub(p[b], p[a]), sub(p[c], p[a]))
    };
    for id in MorphableModel::sample_identities(4, 21) {
        let prep = m.prepare(&id);
        for (j, w) in training_expressions().iter().enumerate() {
            let p = m.face_prepared(&prep, w);
            assert!(
                p.iter().flatten().all(|v| v.is_finite()),
                "expression {j}: non-finite vertex"
            );
            let mut flipped = 0;
            for tri in &t.triangles {
                let n = normal(&p, tri);
                assert!(
                    dot(n, n).sqrt() > 2e-3,
                    "expression {j}: degenerate triangle {tri:?}"
                );
                let is_skin = matches!(
                    t.kinds[tri[0] as usize],
                    VertexKind::Grid { .. } | VertexKind::Pole
                );
                if is_skin && dot(n, normal(&reference, tri)) < 0.0 {
                    flipped += 1;
                }
            }
            // Lid margins and nostrils turn steeply between faces; folds would be many more.
            assert!(
                flipped <= 12,
                "expression {j}: {flipped} skin triangles turned over"
            );
        }
    }
}
