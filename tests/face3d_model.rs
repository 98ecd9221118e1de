//! The bilinear face model built from the procedural morphable model: HOSVD quality,
//! landmark placement and the convex-hull contour under pose.

use facecap::face3d::contour::distance_to_polygon;
use facecap::face3d::{convex_hull, BilinearCore, Camera, FaceModel, Pose, Tensor3};
use facecap::LandmarkScheme;
use facecap_synth::morphable::MorphableModel;
use nalgebra::{DMatrix, Vector3};
use std::sync::OnceLock;

const SEED: u64 = 2026;

struct Built {
    tensor: Tensor3,
    core: BilinearCore,
    model: FaceModel,
}

/// Built once per test binary: 150 identities x 47 expressions, compressed to 50 x 25.
fn built() -> &'static Built {
    static B: OnceLock<Built> = OnceLock::new();
    B.get_or_init(|| {
        let t0 = std::time::Instant::now();
        let m = MorphableModel::new(SEED);
        let (tensor, _, _) = m.generate_tensor(150, 47, SEED).unwrap();
        let t1 = t0.elapsed();
        let core = BilinearCore::from_tensor(&tensor, 50, 25).unwrap();
        eprintln!(
            "tensor {:?} in {:?}, HOSVD in {:?}",
            tensor.dims(),
            t1,
            t0.elapsed() - t1
        );
        let topo = &m.topology;
        let model = FaceModel::new(
            core.clone(),
            topo.triangles.clone(),
            topo.uv.clone(),
            facecap_synth::landmarks::ibug68_landmark_map(topo),
        )
        .unwrap();
        Built { tensor, core, model }
    })
}

fn assert_orthonormal_columns(u: &DMatrix<f32>) {
    let g = u.transpose() * u;
    for i in 0..g.nrows() {
        for j in 0..g.ncols() {
            let want = if i == j { 1.0 } else { 0.0 };
            assert!((g[(i, j)] - want).abs() < 1e-4, "U^T U[{i},{j}] = {}", g[(i, j)]);
        }
    }
}

#[test]
fn truncated_hosvd_of_the_generated_tensor() {
    let b = built();
    assert_orthonormal_columns(b.core.u_id());
    assert_orthonormal_columns(b.core.u_exp());
    let back = b
        .core
        .core()
        .mode_product(1, b.core.u_id())
        .mode_product(2, b.core.u_exp());
    let err: f64 = back
        .data()
        .iter()
        .zip(b.tensor.data())
        .map(|(a, t)| ((a - t) as f64).powi(2))
        .sum::<f64>()
        .sqrt();
    let rel = err / b.tensor.norm();
    eprintln!(
        "50 x 25 relative reconstruction error {rel:.2e}; energy kept id {:.6} exp {:.6}",
        b.core.identity_energy_kept(),
        b.core.expression_energy_kept()
    );
    // Relative to the variation about the mean face, which is what the knobs must carry.
    let n0 = b.tensor.dims()[0];
    let (ni, ne) = (b.tensor.dims()[1], b.tensor.dims()[2]);
    let mut mean = vec![0.0f64; n0];
    for i in 0..ni {
        for j in 0..ne {
            for (m, &v) in mean.iter_mut().zip(b.tensor.fibre(i, j)) {
                *m += v as f64 / (ni * ne) as f64;
            }
        }
    }
    let spread: f64 = (0..ni)
        .flat_map(|i| (0..ne).map(move |j| (i, j)))
        .map(|(i, j)| {
            b.tensor
                .fibre(i, j)
                .iter()
                .zip(&mean)
                .map(|(&v, m)| (v as f64 - m).powi(2))
                .sum::<f64>()
        })
        .sum::<f64>()
        .sqrt();
    let rel_var = err / spread;
    eprintln!("relative to the spread about the mean face: {rel_var:.3}");
    // Measured with seed 2026: 1.65e-3 of the tensor norm, 0.021 of the spread about the mean.
    assert!(rel < 2e-3, "relative reconstruction error {rel}");
    assert!(rel_var < 0.1, "error relative to the spread {rel_var}");
    // identity_row / expression_row reproduce slices to within the truncation.
    for &(i, j) in &[(0, 0), (17, 5), (149, 46)] {
        let mesh = b
            .core
            .mesh(&b.core.identity_row(i), &b.core.expression_row(j))
            .concat();
        let f = b.tensor.fibre(i, j);
        let e = mesh
            .iter()
            .zip(f)
            .map(|(a, t)| (a - t).powi(2))
            .sum::<f32>()
            .sqrt()
            / f.iter().map(|t| t * t).sum::<f32>().sqrt();
        assert!(e < 5e-3, "slice ({i}, {j}) relative error {e}");
    }
    // The expression mode genuinely needs its knobs: a rank-5 truncation keeps less energy.
    assert!(b.core.sigma_exp()[5] > 1e-3 * b.core.sigma_exp()[0]);
}

fn frontal(yaw: f32) -> (Pose, Camera) {
    (
        Pose::from_euler(yaw, 0.0, 0.0, Vector3::new(0.0, 20.0, 800.0)),
        Camera::pinhole(1000.0, 640, 640),
    )
}

#[test]
fn landmarks_are_in_range_and_the_mean_face_is_mirror_symmetric() {
    let b = built();
    let m = &b.model;
    m.landmarks.check(m.n_vertices()).unwrap();
    let (pose, cam) = frontal(0.0);
    let (u, e) = (m.core.mean_identity(), m.core.neutral_expression());
    let s = m.landmarks_2d(&u, &e, &pose, &cam);
    assert_eq!(s.len(), 68);
    let scheme = LandmarkScheme::ibug68();
    let cx = cam.cx;
    let iod = (s.point(36)[0] - s.point(45)[0]).abs();
    for i in 0..68 {
        let (p, q) = (s.point(i), s.point(scheme.mirror[i]));
        let err = ((p[0] - cx) + (q[0] - cx)).abs().max((p[1] - q[1]).abs());
        assert!(
            err < 0.02 * iod,
            "landmark {i} vs mirror {}: {p:?} {q:?}",
            scheme.mirror[i]
        );
    }
    // iBUG order: subject's right (image left) eye first, brows above eyes above nose tip above mouth.
    assert!(
        s.point(36)[0] < s.point(39)[0] && s.point(39)[0] < s.point(42)[0] && s.point(42)[0] < s.point(45)[0]
    );
    assert!(
        s.point(19)[1] < s.point(37)[1] && s.point(37)[1] < s.point(30)[1] && s.point(30)[1] < s.point(51)[1]
    );
    assert!(s.point(51)[1] < s.point(57)[1] && s.point(57)[1] < s.point(8)[1]);
    assert!(s.point(0)[0] < s.point(8)[0] && s.point(8)[0] < s.point(16)[0]);
}

#[test]
fn contour_landmarks_follow_the_silhouette_under_yaw() {
    let b = built();
    let m = &b.model;
    let (u, e) = (m.core.mean_identity(), m.core.neutral_expression());
    let verts = m.core.mesh(&u, &e);
    let cand: Vec<usize> = m.landmarks.contour_rows.vertices().collect();
    let mut previous: Option<Vec<usize>> = None;
    for yaw in [0.0f32, 30.0] {
        let (pose, cam) = frontal(yaw);
        let project = |v: usize| pose.project(&cam, verts[v]);
        let lm = m.landmarks.vertices_for(project);
        let pts: Vec<[f32; 2]> = cand.iter().map(|&v| project(v)).collect();
        let hull: Vec<[f32; 2]> = convex_hull(&pts).iter().map(|&k| pts[k]).collect();
        let width = hull.iter().map(|p| p[0]).fold(f32::NEG_INFINITY, f32::max)
            - hull.iter().map(|p| p[0]).fold(f32::INFINITY, f32::min);
        for &v in &lm[..17] {
            let d = distance_to_polygon(&hull, project(v));
            assert!(
                d < 0.02 * width,
                "yaw {yaw}: contour vertex {v} is {d} px off the hull (width {width})"
            );
        }
        if let Some(prev) = &previous {
            // Turning to the subject's left, the far (left, image-right) jaw points change.
            let changed = (9..17).filter(|&k| prev[k] != lm[k]).count();
            assert!(changed >= 4, "only {changed} far-side contour vertices changed");
        }
        previous = Some(lm[..17].to_vec());
    }
}

#[test]
fn eye_points_average_to_the_eyeball_centre() {
    let b = built();
    let m = &b.model;
    let (u, e) = (m.core.mean_identity(), m.core.neutral_expression());
    let verts = m.core.mesh(&u, &e);
    let mm = MorphableModel::new(SEED);
    for (eye, range) in mm.topology.eyeballs.iter().enumerate() {
        // The eyeball's first vertex is its front pole, straight ahead of the centre.
        let pupil = verts[range.start];
        let idx: Vec<usize> = if eye == 0 {
            (36..42).collect()
        } else {
            (42..48).collect()
        };
        let lm: Vec<usize> = idx
            .iter()
            .map(|&l| m.landmarks.inner.iter().find(|p| p.0 == l).unwrap().1)
            .collect();
        let mean = lm.iter().fold([0.0f32; 2], |s, &v| {
            [s[0] + verts[v][0] / 6.0, s[1] + verts[v][1] / 6.0]
        });
        assert!(
            (mean[0] - pupil[0]).abs() < 0.6 && (mean[1] - pupil[1]).abs() < 0.6,
            "eye {eye}: {mean:?} vs pupil {pupil:?}"
        );
    }
}

#[test]
fn face_model_arrays_round_trip() {
    let b = built();
    let small = FaceModel::new(
        b.core.restrict(&(0..b.core.n_vertices()).collect::<Vec<_>>()),
        b.model.triangles.clone(),
        b.model.uv.clone(),
        b.model.landmarks.clone(),
    )
    .unwrap();
    let arrays = small.to_arrays();
    let back = FaceModel::from_arrays(&arrays).unwrap();
    assert_eq!(back, small);
    // A damaged array is refused with its name.
    let mut bad = arrays.clone();
    bad.f32_arrays.retain(|(n, _)| n != "u_exp");
    let err = FaceModel::from_arrays(&bad).unwrap_err().to_string();
    assert!(err.contains("u_exp"), "{err}");
    let mut short = arrays;
    short.u32_arrays[0].1.pop();
    assert!(FaceModel::from_arrays(&short).is_err());
}

#[test]
fn face_model_file_round_trip_and_damage() {
    use facecap::model::face_model_file::{load_face_model, save_face_model};
    let b = built();
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("face.fcm");
    save_face_model(&path, &b.model).unwrap();
    let back = load_face_model(&path).unwrap();
    assert_eq!(back, b.model);
    let mut bytes = std::fs::read(&path).unwrap();
    let k = bytes.len() / 2;
    bytes[k] ^= 0x5a;
    let damaged = dir.path().join("damaged.fcm");
    std::fs::write(&damaged, &bytes).unwrap();
    let err = load_face_model(&damaged).unwrap_err().to_string();
    assert!(err.contains("damaged.fcm"), "{err}");
}

#[test]
fn landmark_model_agrees_with_the_full_model() {
    use facecap::face3d::LandmarkModel;
    let b = built();
    let lm = LandmarkModel::new(&b.model);
    assert!(
        lm.vertices.len() < b.model.n_vertices() / 4,
        "{} subset vertices",
        lm.vertices.len()
    );
    let u = b.core.identity_row(3);
    let e = b.core.expression_row(7);
    for yaw in [-35.0f32, 0.0, 20.0] {
        let pose = Pose::from_euler(yaw, 10.0, -5.0, Vector3::new(5.0, 15.0, 700.0));
        let cam = Camera::pinhole(900.0, 640, 480);
        let full = b.model.landmarks_2d(&u, &e, &pose, &cam);
        let fast = lm.landmarks_2d(&u, &e, &pose, &cam);
        assert_eq!(
            b.model.landmark_vertices(&u, &e, &pose, &cam),
            lm.landmark_vertices(&u, &e, &pose, &cam)
        );
        for i in 0..68 {
            let (p, q) = (full.point(i), fast.point(i));
            assert!(
                (p[0] - q[0]).abs() < 1e-2 && (p[1] - q[1]).abs() < 1e-2,
                "landmark {i}: {p:?} vs {q:?}"
            );
        }
    }
}
