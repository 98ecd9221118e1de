//! Identities of the face3d numerics on small hand-made inputs.

use facecap::face3d::contour::distance_to_polygon;
use facecap::face3d::{sample_contour, BilinearCore, Camera, ContourRows, Pose, Tensor3};
use nalgebra::{DMatrix, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

fn random_tensor(dims: [usize; 3], seed: u64) -> Tensor3 {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let n = dims[0] * dims[1] * dims[2];
    Tensor3::from_vec(dims, (0..n).map(|_| rng.gen_range(-1.0f32..1.0)).collect()).unwrap()
}

fn max_abs_diff(a: &[f32], b: &[f32]) -> f32 {
    a.iter().zip(b).map(|(x, y)| (x - y).abs()).fold(0.0, f32::max)
}

#[test]
fn mode_product_matches_the_unfolding_identity() {
    // Kolda & Bader: (X ×_n M)_(n) = M X_(n).
    let t = random_tensor([4, 3, 5], 1);
    let mut rng = ChaCha8Rng::seed_from_u64(2);
    for mode in 0..3 {
        let m = DMatrix::from_fn(2, t.dims()[mode], |_, _| rng.gen_range(-1.0f32..1.0));
        let y = t.mode_product(mode, &m);
        let expected = &m * t.unfold(mode);
        assert_eq!(y.unfold(mode).shape(), expected.shape());
        assert!(
            max_abs_diff(y.unfold(mode).as_slice(), expected.as_slice()) < 1e-5,
            "mode {mode}"
        );
    }
}

#[test]
fn gram_equals_unfolding_times_its_transpose() {
    let t = random_tensor([6, 4, 3], 3);
    for mode in 0..3 {
        let x = t.unfold(mode);
        let expected = &x * x.transpose();
        let g = t.gram(mode);
        for i in 0..expected.nrows() {
            for j in 0..expected.ncols() {
                assert!((g[(i, j)] - expected[(i, j)] as f64).abs() < 1e-4);
            }
        }
    }
}

fn assert_orthonormal_columns(u: &DMatrix<f32>) {
    let g = u.transpose() * u;
    for i in 0..g.nrows() {
        for j in 0..g.ncols() {
            let want = if i == j { 1.0 } else { 0.0 };
            assert!((g[(i, j)] - want).abs() < 1e-5, "U^T U[{i},{j}] = {}", g[(i, j)]);
        }
    }
}

#[test]
fn full_rank_hosvd_reconstructs_the_tensor() {
    let t = random_tensor([3 * 7, 6, 5], 4);
    let core = BilinearCore::from_tensor(&t, 6, 5).unwrap();
    assert_orthonormal_columns(core.u_id());
    assert_orthonormal_columns(core.u_exp());
    let back = core
        .core()
        .mode_product(1, core.u_id())
        .mode_product(2, core.u_exp());
    let rel = max_abs_diff(back.data(), t.data()) / t.data().iter().fold(0.0f32, |m, v| m.max(v.abs()));
    assert!(rel < 1e-5, "relative reconstruction error {rel}");
    // identity_row / expression_row reproduce each slice through mesh().
    for i in 0..6 {
        for j in 0..5 {
            let mesh = core.mesh(&core.identity_row(i), &core.expression_row(j));
            let flat: Vec<f32> = mesh.concat();
            assert!(max_abs_diff(&flat, t.fibre(i, j)) < 1e-5);
            let v = core.vertex(3, &core.identity_row(i), &core.expression_row(j));
            assert!(max_abs_diff(&v, &t.fibre(i, j)[9..12]) < 1e-5);
        }
    }
    // Singular values descend and carry the tensor's energy.
    assert!(core.sigma_id().windows(2).all(|w| w[0] >= w[1]));
    let e: f64 = core.sigma_id().iter().map(|&s| (s as f64).powi(2)).sum();
    assert!((e.sqrt() - t.norm()).abs() < 1e-3 * t.norm());
}

#[test]
fn truncated_hosvd_rejects_bad_ranks_and_restricts_vertices() {
    let t = random_tensor([3 * 5, 4, 3], 5);
    assert!(BilinearCore::from_tensor(&t, 5, 2).is_err());
    assert!(BilinearCore::from_tensor(&t, 0, 2).is_err());
    let core = BilinearCore::from_tensor(&t, 2, 2).unwrap();
    let (u, e) = (core.identity_row(1), core.expression_row(2));
    let full = core.mesh(&u, &e);
    let sub = core.restrict(&[4, 0]);
    assert_eq!(sub.n_vertices(), 2);
    let part = sub.mesh(&u, &e);
    assert_eq!(part, vec![full[4], full[0]]);
    // Blendshape views agree with the direct mesh (Eq. 4.1, 4.2).
    let by_exp = core.expression_blendshapes(&u).apply(&e);
    let by_id = core.identity_blendshapes(&e).apply(&u);
    assert!(max_abs_diff(&by_exp.concat(), &full.concat()) < 1e-5);
    assert!(max_abs_diff(&by_id.concat(), &full.concat()) < 1e-5);
    // Ranges bound every row.
    for (k, &(lo, hi)) in core.expression_range().iter().enumerate() {
        assert!((0..3).all(|j| (lo..=hi).contains(&core.u_exp()[(j, k)])));
    }
}

#[test]
fn uncompressed_delta_blendshapes_reproduce_training_expressions() {
    let t = random_tensor([3 * 4, 3, 4], 6);
    let core = BilinearCore::from_tensor(&t, 3, 4).unwrap();
    let u = core.identity_row(2);
    let d = core.uncompressed_expression_blendshapes(&u);
    assert_eq!(d.n_shapes(), 3);
    assert!(max_abs_diff(&d.apply(&[0.0; 3]).concat(), t.fibre(2, 0)) < 1e-5);
    assert!(max_abs_diff(&d.apply(&[0.0, 1.0, 0.0]).concat(), t.fibre(2, 2)) < 1e-5);
}

#[test]
fn euler_angles_round_trip_and_follow_the_documented_convention() {
    for &(y, p, r) in &[
        (30.0f32, -10.0f32, 5.0f32),
        (-60.0, 25.0, -15.0),
        (0.0, 0.0, 90.0),
    ] {
        let pose = Pose::from_euler(y, p, r, Vector3::zeros());
        let (y2, p2, r2) = pose.euler();
        assert!(
            (y - y2).abs() < 1e-3 && (p - p2).abs() < 1e-3 && (r - r2).abs() < 1e-3,
            "{y} {p} {r} -> {y2} {p2} {r2}"
        );
    }
    let nose = [0.0, 0.0, -100.0];
    assert!(
        Pose::from_euler(20.0, 0.0, 0.0, Vector3::zeros()).apply(nose)[0] > 0.0,
        "yaw left: nose to image right"
    );
    assert!(
        Pose::from_euler(0.0, 20.0, 0.0, Vector3::zeros()).apply(nose)[1] < 0.0,
        "pitch up: nose to image top"
    );
    let crown = [0.0, -100.0, 0.0];
    assert!(
        Pose::from_euler(0.0, 0.0, 20.0, Vector3::zeros()).apply(crown)[0] > 0.0,
        "roll: crown to image right"
    );
}

#[test]
fn projection_jacobian_matches_finite_differences() {
    let cam = Camera {
        fx: 800.0,
        fy: 780.0,
        cx: 319.5,
        cy: 239.5,
        k1: -0.2,
        k2: 0.05,
    };
    let p = [40.0f32, -25.0, 600.0];
    let (uv, j) = cam.project_with_jacobian(p);
    assert_eq!(uv, cam.project(p));
    let h = 1e-2f32;
    for k in 0..3 {
        let (mut a, mut b) = (p, p);
        a[k] += h;
        b[k] -= h;
        let (pa, pb) = (cam.project(a), cam.project(b));
        for r in 0..2 {
            let fd = (pa[r] - pb[r]) / (2.0 * h);
            assert!(
                (fd - j[r][k]).abs() < 1e-3 * (1.0 + fd.abs()),
                "d{r}/d{k}: {fd} vs {}",
                j[r][k]
            );
        }
    }
    // Principal point and 0-based centre convention.
    let c = Camera::pinhole(500.0, 640, 480);
    assert_eq!(c.project([0.0, 0.0, 1.0]), [319.5, 239.5]);
}

#[test]
fn hull_sampling_on_a_regular_polygon_is_exact() {
    // 24 points on a circle (the hull) plus interior points; the contour runs from point 0 to
    // point 8 through point 4, so 9 samples fall exactly on points 0..=8.
    let n = 24;
    let mut pts: Vec<[f32; 2]> = (0..n)
        .map(|k| {
            let a = std::f32::consts::TAU * k as f32 / n as f32;
            [100.0 + 50.0 * a.cos(), 100.0 + 50.0 * a.sin()]
        })
        .collect();
    let interior: Vec<usize> = (0..10).map(|k| n + k).collect();
    for k in 0..10 {
        let a = 0.7 * k as f32;
        pts.push([100.0 + 20.0 * a.cos(), 100.0 + 10.0 * a.sin()]);
    }
    let rows = ContourRows {
        rows: vec![
            vec![0, 1, 2, interior[0], interior[1]],
            vec![interior[2], 3, 4, 5, interior[3]],
            vec![interior[4], 6, 7, 8],
        ],
    };
    let got = sample_contour(&rows, |v| pts[v], 9);
    assert_eq!(got, (0..9).collect::<Vec<_>>());
    // Reversing the order of rows runs the contour the other way.
    let rev = ContourRows {
        rows: rows
            .rows
            .iter()
            .rev()
            .map(|r| r.iter().rev().copied().collect())
            .collect(),
    };
    assert_eq!(
        sample_contour(&rev, |v| pts[v], 9),
        (0..9).rev().collect::<Vec<_>>()
    );
    // Samples lie on the hull.
    let hull: Vec<[f32; 2]> = facecap::face3d::convex_hull(&pts)
        .iter()
        .map(|&k| pts[k])
        .collect();
    assert_eq!(hull.len(), n);
    for v in got {
        assert!(distance_to_polygon(&hull, pts[v]) < 1e-3);
    }
}

#[test]
fn bad_sizes_are_errors_not_panics() {
    assert!(Tensor3::from_vec([2, 3, 4], vec![0.0; 23]).is_err());
    let t = random_tensor([3 * 2, 3, 2], 7);
    let c = BilinearCore::from_tensor(&t, 2, 2).unwrap();
    let err = BilinearCore::from_parts(
        c.core().clone(),
        c.u_id().clone(),
        c.u_exp().clone(),
        vec![1.0; 2],
        c.sigma_exp().to_vec(),
    )
    .unwrap_err();
    assert!(err.to_string().contains("sigma_id"), "{err}");
    let bad = DMatrix::<f32>::zeros(3, 1);
    assert!(BilinearCore::from_parts(
        c.core().clone(),
        bad,
        c.u_exp().clone(),
        c.sigma_id().to_vec(),
        c.sigma_exp().to_vec()
    )
    .is_err());
}

#[test]
fn mesh_writers_write_whole_files_and_refuse_bad_indices() {
    use facecap::face3d::{write_obj, write_ply};
    let dir = tempfile::tempdir().unwrap();
    let v = [
        [0.0f32, 0.0, 0.0],
        [1.0, 0.0, 0.0],
        [0.0, 1.0, 0.0],
        [0.0, 0.0, 1.0],
    ];
    let tris = [[0u32, 1, 2], [0, 3, 1]];
    let uv = [[0.0f32, 0.0], [1.0, 0.0], [0.0, 1.0], [0.5, 0.5]];
    let obj = dir.path().join("t.obj");
    write_obj(&obj, &v, &tris, Some(&uv)).unwrap();
    let text = std::fs::read_to_string(&obj).unwrap();
    assert_eq!(text.lines().filter(|l| l.starts_with("v ")).count(), 4);
    assert_eq!(text.lines().filter(|l| l.starts_with("vt ")).count(), 4);
    // OBJ faces are 1-based.
    assert!(text.lines().any(|l| l == "f 1/1 2/2 3/3"));
    let ply = dir.path().join("t.ply");
    write_ply(&ply, &v, &tris, Some(&[[255, 0, 0]; 4])).unwrap();
    let text = std::fs::read_to_string(&ply).unwrap();
    assert!(text.starts_with("ply\nformat ascii 1.0\nelement vertex 4"));
    assert!(text.trim_end().ends_with("3 0 3 1"));
    // An out-of-range index is refused before anything is written; no temporary is left behind.
    let bad = dir.path().join("bad.obj");
    assert!(write_obj(&bad, &v, &[[0, 1, 9]], None).is_err());
    assert!(!bad.exists());
    assert!(write_ply(&bad, &v, &tris, Some(&[[0, 0, 0]; 3])).is_err());
    let leftovers = std::fs::read_dir(dir.path())
        .unwrap()
        .filter(|e| e.as_ref().unwrap().file_name().to_string_lossy().contains(".tmp"))
        .count();
    assert_eq!(leftovers, 0);
}

#[test]
fn absurd_face_model_metadata_is_refused() {
    use facecap::face3d::{ContourRows, FaceModel, LandmarkMap};
    let t = random_tensor([3 * 3, 2, 2], 8);
    let core = BilinearCore::from_tensor(&t, 2, 2).unwrap();
    let lm = LandmarkMap {
        inner: vec![(0, 0), (1, 2)],
        contour_landmarks: vec![2],
        contour_rows: ContourRows {
            rows: vec![vec![0, 1, 2]],
        },
        n_landmarks: 3,
    };
    let model = FaceModel::new(core, vec![[0, 1, 2]], vec![[0.0, 0.0]; 3], lm).unwrap();
    let good = model.to_arrays();
    assert_eq!(FaceModel::from_arrays(&good).unwrap(), model);
    let mut huge = good.clone();
    huge.meta.n_vertices = usize::MAX / 2;
    assert!(FaceModel::from_arrays(&huge).is_err());
    let mut lm_bad = good;
    lm_bad.u32_arrays[1].1[1] = 99; // a landmark vertex past the mesh
    assert!(FaceModel::from_arrays(&lm_bad).is_err());
}
