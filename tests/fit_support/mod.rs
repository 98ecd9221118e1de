//! A small procedural bilinear face model for the fitting tests, benchmark and accuracy example:
//! a front-half ellipsoid head grid deformed by smooth random identity bumps and expression
//! "action units" whose strength depends on the identity (so the data are truly bilinear), then
//! compressed by face3d's HOSVD. 68 landmarks in the iBUG layout: 17 contour landmarks sampled
//! from horizontal contour rows (Fig. 4.1) and 51 inner landmarks on fixed vertices.
#![allow(dead_code)]

use facecap::face3d::{BilinearCore, Camera, ContourRows, FaceModel, LandmarkMap, Pose, Tensor3};
use nalgebra::Vector3;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

pub const N_THETA: usize = 29;
pub const N_PHI: usize = 19;
const THETA_MAX: f64 = 105.0;
const PHI_LO: f64 = -62.0;
const PHI_HI: f64 = 60.0;

fn grid_angles(it: usize, ip: usize) -> (f64, f64) {
    let th = -THETA_MAX + 2.0 * THETA_MAX * it as f64 / (N_THETA - 1) as f64;
    let ph = PHI_LO + (PHI_HI - PHI_LO) * ip as f64 / (N_PHI - 1) as f64;
    (th.to_radians(), ph.to_radians())
}

fn vid(it: usize, ip: usize) -> usize {
    ip * N_THETA + it
}

/// The grid vertex nearest to angles in degrees.
fn nearest_vertex(theta_deg: f64, phi_deg: f64) -> usize {
    let it = ((theta_deg + THETA_MAX) / (2.0 * THETA_MAX) * (N_THETA - 1) as f64).round() as usize;
    let ip = ((phi_deg - PHI_LO) / (PHI_HI - PHI_LO) * (N_PHI - 1) as f64).round() as usize;
    vid(it.min(N_THETA - 1), ip.min(N_PHI - 1))
}

/// Mean head surface in mm: x right, y down, z away from the camera (the face looks to -z),
/// with a nose ridge so the landmarks are far from coplanar.
fn mean_vertex(th: f64, ph: f64) -> Vector3<f64> {
    let (a, b, c) = (75.0, 100.0, 85.0);
    let nose = 28.0 * (-(th.powi(2) / 0.03) - (ph + 0.05).powi(2) / 0.08).exp();
    Vector3::new(
        a * th.sin() * ph.cos(),
        -b * ph.sin(),
        -(c * th.cos() * ph.cos() + nose),
    )
}

fn bump(th: f64, ph: f64, c: (f64, f64), width: f64) -> f64 {
    (-((th - c.0).powi(2) + (ph - c.1).powi(2)) / (width * width)).exp()
}

/// An expression action unit: displacement at grid angles (theta, phi).
type Unit = Box<dyn Fn(f64, f64) -> Vector3<f64>>;

/// Build the model from `n_identities x n_expressions` synthetic scans, keeping `n_id` x `n_exp` knobs.
pub fn synthetic_face(
    n_identities: usize,
    n_expressions: usize,
    n_id: usize,
    n_exp: usize,
    seed: u64,
) -> FaceModel {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let nv = N_THETA * N_PHI;
    let angles: Vec<(f64, f64)> = (0..nv).map(|v| grid_angles(v % N_THETA, v / N_THETA)).collect();
    // identities: global scales plus random smooth bumps
    let identities: Vec<Vec<Vector3<f64>>> = (0..n_identities)
        .map(|_| {
            let sx = rng.gen_range(0.88..1.12);
            let sy = rng.gen_range(0.9..1.1);
            let sz = rng.gen_range(0.9..1.1);
            let bumps: Vec<((f64, f64), f64, Vector3<f64>)> = (0..10)
                .map(|_| {
                    let c = (rng.gen_range(-1.5..1.5), rng.gen_range(-1.0..1.0));
                    let w = rng.gen_range(0.3..0.7);
                    let d = Vector3::new(
                        rng.gen_range(-6.0..6.0),
                        rng.gen_range(-6.0..6.0),
                        rng.gen_range(-8.0..8.0),
                    );
                    (c, w, d)
                })
                .collect();
            angles
                .iter()
                .map(|&(th, ph)| {
                    let m = mean_vertex(th, ph);
                    let mut p = Vector3::new(m.x * sx, m.y * sy, m.z * sz);
                    for (c, w, d) in &bumps {
                        p += d * bump(th, ph, *c, *w);
                    }
                    p
                })
                .collect()
        })
        .collect();
    let gains: Vec<f64> = (0..n_identities).map(|_| rng.gen_range(0.7..1.3)).collect();
    // action units: jaw drop, smile (mouth corners out and up), pucker, brow raise, cheek puff, eye squint
    let mut units: Vec<Unit> = vec![
        Box::new(|th, ph| {
            Vector3::new(0.0, 22.0, 4.0) * (1.0 / (1.0 + ((ph + 0.25) / 0.08).exp())) * th.cos().max(0.0)
        }),
        Box::new(|th, ph| {
            Vector3::new(12.0 * th.signum(), -6.0, 3.0) * bump(th.abs(), ph, (0.45, -0.45), 0.25)
        }),
        Box::new(|th, ph| {
            Vector3::new(-6.0 * th.signum(), 0.0, -10.0) * bump(th.abs(), ph, (0.15, -0.45), 0.25)
        }),
        Box::new(|th, ph| Vector3::new(0.0, -12.0, 0.0) * bump(th.abs(), ph, (0.35, 0.45), 0.3)),
        Box::new(|th, ph| Vector3::new(6.0 * th.signum(), 0.0, -8.0) * bump(th.abs(), ph, (0.7, -0.2), 0.35)),
        Box::new(|th, ph| Vector3::new(0.0, 5.0, 0.0) * bump(th.abs(), ph, (0.35, 0.25), 0.2)),
    ];
    // and local random units, so the expression space has as many knobs as a real one
    for _ in 0..22 {
        let c = (rng.gen_range(-1.0..1.0), rng.gen_range(-0.9..0.6));
        let w = rng.gen_range(0.2..0.45);
        let d = Vector3::new(
            rng.gen_range(-8.0..8.0),
            rng.gen_range(-8.0..8.0),
            rng.gen_range(-8.0..8.0),
        );
        units.push(Box::new(move |th, ph| d * bump(th, ph, c, w)));
    }
    let expressions: Vec<Vec<f64>> = (0..n_expressions)
        .map(|j| {
            if j == 0 {
                vec![0.0; units.len()]
            } else {
                (0..units.len())
                    .map(|_| {
                        if rng.gen_bool(0.4) {
                            rng.gen_range(0.0..1.0)
                        } else {
                            0.0
                        }
                    })
                    .collect()
            }
        })
        .collect();
    let mut data = Tensor3::zeros([3 * nv, n_identities, n_expressions]);
    for (i, id) in identities.iter().enumerate() {
        for (j, w) in expressions.iter().enumerate() {
            let fibre = data.fibre_mut(i, j);
            for (v, &(th, ph)) in angles.iter().enumerate() {
                let mut p = id[v];
                for (k, unit) in units.iter().enumerate() {
                    p += unit(th, ph) * (w[k] * gains[i]);
                }
                fibre[3 * v] = p.x as f32;
                fibre[3 * v + 1] = p.y as f32;
                fibre[3 * v + 2] = p.z as f32;
            }
        }
    }
    let core = BilinearCore::from_tensor(&data, n_id, n_exp).expect("synthetic HOSVD");
    let mut triangles = Vec::new();
    for ip in 0..N_PHI - 1 {
        for it in 0..N_THETA - 1 {
            let (a, b, c, d) = (vid(it, ip), vid(it + 1, ip), vid(it + 1, ip + 1), vid(it, ip + 1));
            triangles.push([a as u32, b as u32, c as u32]);
            triangles.push([a as u32, c as u32, d as u32]);
        }
    }
    let uv: Vec<[f32; 2]> = (0..nv)
        .map(|v| {
            [
                (v % N_THETA) as f32 / (N_THETA - 1) as f32,
                (v / N_THETA) as f32 / (N_PHI - 1) as f32,
            ]
        })
        .collect();
    FaceModel::new(core, triangles, uv, landmark_map()).expect("synthetic face model")
}

/// iBUG-68-like layout: landmarks 0..17 on the contour, 17..68 on fixed inner vertices.
fn landmark_map() -> LandmarkMap {
    // horizontal rows from ear level down to the chin and back up, so rows[0][0] is the
    // subject's right ear, the middle row is the chin and the last vertex the left ear
    let ear = (N_PHI - 1) / 2;
    let chin = 1;
    let down: Vec<usize> = (chin..=ear).rev().collect();
    let mut levels = down.clone();
    levels.extend(down.iter().rev().skip(1));
    let rows = levels
        .iter()
        .map(|&ip| (0..N_THETA).map(|it| vid(it, ip)).collect())
        .collect();
    let mut inner_angles: Vec<(f64, f64)> = Vec::new();
    // brows 17..27
    for k in 0..5 {
        inner_angles.push((-55.0 + 10.0 * k as f64, 32.0 + if k == 2 { 3.0 } else { 0.0 }));
    }
    for k in 0..5 {
        inner_angles.push((15.0 + 10.0 * k as f64, 32.0 + if k == 2 { 3.0 } else { 0.0 }));
    }
    // nose bridge 27..31 and base 31..36
    for k in 0..4 {
        inner_angles.push((0.0, 22.0 - 7.0 * k as f64));
    }
    for k in 0..5 {
        inner_angles.push((-14.0 + 7.0 * k as f64, -8.0 + if k == 2 { -3.0 } else { 0.0 }));
    }
    // eyes 36..48
    for side in [-1.0, 1.0] {
        for k in 0..6 {
            let a = std::f64::consts::PI * k as f64 / 3.0;
            inner_angles.push((side * 33.0 + 12.0 * a.cos(), 18.0 + 5.0 * a.sin()));
        }
    }
    // mouth 48..68: outer 12, inner 8
    for k in 0..12 {
        let a = std::f64::consts::PI * k as f64 / 6.0;
        inner_angles.push((24.0 * a.cos(), -30.0 + 9.0 * a.sin()));
    }
    for k in 0..8 {
        let a = std::f64::consts::PI * k as f64 / 4.0;
        inner_angles.push((14.0 * a.cos(), -30.0 + 4.0 * a.sin()));
    }
    assert_eq!(inner_angles.len(), 51);
    LandmarkMap {
        inner: inner_angles
            .iter()
            .enumerate()
            .map(|(k, &(t, p))| (17 + k, nearest_vertex(t, p)))
            .collect(),
        contour_landmarks: (0..17).collect(),
        contour_rows: ContourRows { rows },
        n_landmarks: 68,
    }
}

/// Coefficients strictly inside the model's box: a convex mix of three training rows.
pub fn mixed_rows(rows: &[Vec<f32>]) -> Vec<f64> {
    let w = [0.5, 0.3, 0.2];
    (0..rows[0].len())
        .map(|k| rows.iter().zip(w).map(|(r, w)| w * r[k] as f64).sum())
        .collect()
}

pub fn f32s(v: &[f64]) -> Vec<f32> {
    v.iter().map(|&x| x as f32).collect()
}

/// Head poses of the "large pose" benchmark: yaw up to +-60, pitch +-25, roll +-20 degrees.
pub fn random_pose(rng: &mut ChaCha8Rng, max_yaw: f64) -> Pose {
    Pose::from_euler(
        rng.gen_range(-max_yaw..max_yaw) as f32,
        rng.gen_range(-25.0..25.0),
        rng.gen_range(-20.0..20.0),
        Vector3::new(
            rng.gen_range(-20.0..20.0),
            rng.gen_range(-20.0..20.0),
            rng.gen_range(700.0..900.0),
        ),
    )
}

/// The 256x256 camera of the benchmark.
pub fn camera() -> Camera {
    Camera::pinhole(600.0, 256, 256)
}
