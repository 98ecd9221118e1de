//! The multi-frame identity solve (identity, poses and expressions together): its gradient
//! against central differences, the Schur-complement step against the dense solve, the identity
//! box, and exact recovery from noise-free frames.

mod fit_support;

use facecap::face3d::FaceModel;
use facecap::fit::lm::{LeastSquares, NormalSystem};
use facecap::fit::multiframe::{IdentityFrame, MultiFrameProblem, MultiFrameState};
use facecap::fit::{CoefficientBox, CoefficientPrior, FitParams, LandmarkFitter, PinholeCamera, Rigid};
use facecap::Shape;
use fit_support::{camera, f32s, mixed_rows, random_pose};
use nalgebra::{DVector, Vector2};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

fn model() -> FaceModel {
    fit_support::synthetic_face(24, 16, 10, 12, 11)
}

struct Truth {
    shape: Shape,
    pose: Rigid,
    e: Vec<f64>,
}

/// Noise-free landmarks of identity `u` with a random expression mix and large pose.
fn frame(model: &FaceModel, rng: &mut ChaCha8Rng, u: &[f64]) -> Truth {
    let c = &model.core;
    let rows: Vec<Vec<f32>> = (0..3)
        .map(|_| c.expression_row(rng.gen_range(0..c.n_expressions())))
        .collect();
    let e = mixed_rows(&rows);
    let pose = random_pose(rng, 50.0);
    let shape = model.landmarks_2d(&f32s(u), &f32s(&e), &pose, &camera());
    let pose = Rigid {
        rotation: pose.rotation.matrix().map(|v| v as f64),
        translation: pose.translation.map(|v| v as f64),
    };
    Truth { shape, pose, e }
}

fn targets(s: &Shape) -> Vec<Vector2<f64>> {
    s.points()
        .map(|p| Vector2::new(p[0] as f64, p[1] as f64))
        .collect()
}

/// Three frames' data with every landmark on a fixed (inner-landmark-like) candidate vertex.
struct Setup {
    fitter: LandmarkFitter,
    targets: Vec<Vec<Vector2<f64>>>,
    locals: Vec<Vec<usize>>,
    state: MultiFrameState,
}

fn setup(seed: u64) -> Setup {
    let model = model();
    let c = &model.core;
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let person = mixed_rows(&[c.identity_row(3), c.identity_row(11), c.identity_row(17)]);
    let fitter = LandmarkFitter::new(model.clone(), &FitParams::new()).unwrap();
    let cam = PinholeCamera::from(&camera());
    let (mut all_targets, mut all_locals, mut frames) = (Vec::new(), Vec::new(), Vec::new());
    for _ in 0..3 {
        let t = frame(&model, &mut rng, &person);
        let fit = fitter.fit_frame(&t.shape, &cam, None, None).unwrap();
        all_locals.push(
            fit.landmark_vertices
                .iter()
                .map(|&v| fitter.core().local(v).unwrap())
                .collect::<Vec<_>>(),
        );
        all_targets.push(targets(&t.shape));
        // an interior state near the fit: no coefficient on a bound
        let e: Vec<f64> = fit
            .expression
            .iter()
            .zip(
                fitter
                    .expression_box()
                    .lower()
                    .iter()
                    .zip(fitter.expression_box().upper()),
            )
            .map(|(v, (l, u))| v.clamp(l + 0.1 * (u - l), u - 0.1 * (u - l)))
            .collect();
        frames.push((fit.pose, DVector::from_vec(e)));
    }
    let mean = &fitter.core().mean_identity;
    let ib = &fitter.core().identity_box;
    let u: Vec<f64> = mean
        .iter()
        .enumerate()
        .map(|(i, m)| {
            let (l, h) = (ib.lower()[i], ib.upper()[i]);
            (m + 0.05 * (h - l) * ((i as f64) * 1.7).sin()).clamp(l + 0.1 * (h - l), h - 0.1 * (h - l))
        })
        .collect();
    Setup {
        fitter,
        targets: all_targets,
        locals: all_locals,
        state: MultiFrameState {
            identity: DVector::from_vec(u),
            frames,
        },
    }
}

fn views<'a>(s: &'a Setup, cam: PinholeCamera) -> Vec<IdentityFrame<'a>> {
    s.targets
        .iter()
        .zip(&s.locals)
        .map(|(t, l)| IdentityFrame {
            targets: t,
            locals: l,
            camera: cam,
        })
        .collect()
}

fn priors(s: &Setup) -> (CoefficientPrior, CoefficientPrior) {
    let core = s.fitter.core();
    (
        CoefficientPrior {
            mean: core.mean_identity.clone(),
            weights: vec![40.0; core.n_id()],
        },
        CoefficientPrior {
            mean: core.neutral_expression.clone(),
            weights: vec![15.0; core.n_exp()],
        },
    )
}

/// The problem over `s`'s frames with both priors and the model's boxes.
fn with_priors<'a>(
    s: &'a Setup,
    frames: &'a [IdentityFrame<'a>],
    (ip, ep): &'a (CoefficientPrior, CoefficientPrior),
    delta: f64,
) -> MultiFrameProblem<'a> {
    MultiFrameProblem {
        core: s.fitter.core(),
        frames,
        identity_box: &s.fitter.core().identity_box,
        expression_box: s.fitter.expression_box(),
        delta,
        identity_prior: Some(ip),
        expression_prior: Some(ep),
    }
}

#[test]
fn gradient_matches_central_differences_of_the_huber_cost() {
    let s = setup(4);
    let cam = PinholeCamera::from(&camera());
    let frames = views(&s, cam);
    let priors = priors(&s);
    // small enough that most landmarks are in the linear part of the loss
    let problem = with_priors(&s, &frames, &priors, 0.5);
    let normal = problem.normal_equations(&s.state).unwrap();
    assert!((normal.cost() - problem.cost(&s.state)).abs() < 1e-9 * normal.cost());
    let g = normal.gradient();
    let n = g.len();
    assert_eq!(n, s.fitter.core().n_id() + 3 * (6 + s.fitter.core().n_exp()));
    let h = 1e-6;
    let mut worst: f64 = 0.0;
    for k in 0..n {
        let mut d = DVector::zeros(n);
        d[k] = h;
        let hi = problem.cost(&problem.retract(&s.state, &d));
        d[k] = -h;
        let lo = problem.cost(&problem.retract(&s.state, &d));
        let num = (hi - lo) / (2.0 * h);
        let err = (num - g[k]).abs() / (1.0 + num.abs());
        worst = worst.max(err);
        assert!(err < 1e-4, "variable {k}: numerical {num} vs analytic {}", g[k]);
    }
    assert!(
        g.amax() > 1.0,
        "a gradient that is ~0 checks nothing: {}",
        g.amax()
    );
    eprintln!("worst relative gradient error {worst:.2e}");
}

#[test]
fn schur_complement_step_equals_the_dense_damped_solve() {
    let s = setup(6);
    let cam = PinholeCamera::from(&camera());
    let frames = views(&s, cam);
    let priors = priors(&s);
    let problem = with_priors(&s, &frames, &priors, 3.0);
    let normal = problem.normal_equations(&s.state).unwrap();
    let dense = normal.to_dense();
    assert_eq!(dense.hessian, dense.hessian.transpose());
    for lambda in [1e-6, 1e-3, 1.0] {
        let block = normal.damped_step(lambda).unwrap();
        let full = dense.damped_step(lambda).unwrap();
        let err = (&block - &full).amax();
        assert!(
            err < 1e-7 * (1.0 + full.amax()),
            "lambda {lambda}: {err} vs {}",
            full.amax()
        );
        // and it is the solution of the damped system
        let mut damped = dense.hessian.clone();
        let scale = dense.hessian.diagonal().amax();
        for i in 0..damped.nrows() {
            damped[(i, i)] += lambda * dense.hessian[(i, i)].max(1e-9 * scale);
        }
        let res = &damped * &block + dense.gradient();
        assert!(
            res.amax() < 1e-7 * dense.gradient().amax(),
            "residual {}",
            res.amax()
        );
    }
}

#[test]
fn an_identity_coefficient_pushed_out_of_its_box_is_held_on_the_bound() {
    let s = setup(9);
    let cam = PinholeCamera::from(&camera());
    let core = s.fitter.core();
    // a box whose upper bound on coefficient 0 sits below the state's value by a wide margin:
    // clamped there, the data pull it back up, out of the box
    let mut lower = core.identity_box.lower().to_vec();
    let mut upper = core.identity_box.upper().to_vec();
    let u0 = s.state.identity[0];
    let span = upper[0] - lower[0];
    upper[0] = u0 - 0.3 * span;
    lower[0] = lower[0].min(upper[0] - span);
    let tight = CoefficientBox::new(lower, upper.clone()).unwrap();
    let frames = views(&s, cam);
    let problem = MultiFrameProblem {
        core,
        frames: &frames,
        identity_box: &tight,
        expression_box: s.fitter.expression_box(),
        delta: 3.0,
        identity_prior: None,
        expression_prior: None,
    };
    // the targets were made with u0 well above the new bound: pulled up at the bound
    let mut at_bound = s.state.clone();
    at_bound.identity[0] = upper[0];
    let normal = problem.normal_equations(&at_bound).unwrap();
    assert_eq!(normal.gradient()[0], 0.0, "held coefficient keeps a gradient");
    let step = normal.damped_step(1e-3).unwrap();
    assert_eq!(step[0], 0.0);
    assert!(step.amax() > 0.0);
    let next = problem.retract(&at_bound, &step);
    assert_eq!(next.identity[0], upper[0]);
    // the same state without the bound does want to move it up
    let free = MultiFrameProblem {
        identity_box: &core.identity_box,
        ..problem
    };
    assert!(free.normal_equations(&at_bound).unwrap().gradient()[0] < 0.0);
}

#[test]
fn noise_free_frames_are_reproduced_and_the_identity_recovered_on_the_landmarks() {
    let model = model();
    let c = &model.core;
    let mut rng = ChaCha8Rng::seed_from_u64(21);
    let person = mixed_rows(&[c.identity_row(5), c.identity_row(8), c.identity_row(22)]);
    let params = FitParams {
        identity_prior: 0.0,
        expression_prior: 0.0,
        identity_iterations: 200,
        tolerance: 1e-14,
        ..FitParams::new()
    };
    let fitter = LandmarkFitter::new(model.clone(), &params).unwrap();
    let cam = PinholeCamera::from(&camera());
    let truths: Vec<Truth> = (0..8).map(|_| frame(&model, &mut rng, &person)).collect();
    // start from fits with the mean identity, contour associated at the true pose
    let fits: Vec<_> = truths
        .iter()
        .map(|t| {
            let mut fit = fitter.fit_frame(&t.shape, &cam, None, None).unwrap();
            fit.landmark_vertices = fitter.associate(&t.pose, &person, &t.e, &cam);
            fit
        })
        .collect();
    let pairs: Vec<_> = fits.iter().zip(&truths).map(|(f, t)| (f, &t.shape)).collect();
    let start_rms = fits.iter().map(|f| f.rms_residual()).fold(0.0, f64::max);
    let joint = fitter
        .solve_identity_jointly(&pairs, &fitter.core().mean_identity)
        .unwrap();
    let (u, refined) = (joint.identity, joint.frames);
    let core = fitter.core();
    // worst reprojection (px) and worst camera-space landmark error after scale (mm)
    let errors = |u: &[f64], states: &[(Rigid, Vec<f64>)]| {
        let (mut worst_px, mut worst_mm, mut scales) = (0.0f64, 0.0f64, Vec::new());
        for ((fit, t), (pose, e)) in fits.iter().zip(&truths).zip(states) {
            let (mut ours, mut theirs) = (Vec::new(), Vec::new());
            for (&v, target) in fit.landmark_vertices.iter().zip(targets(&t.shape)) {
                let l = core.local(v).unwrap();
                let p = pose.apply(&core.point(l, u, e));
                worst_px = worst_px.max((cam.project(&p).unwrap() - target).norm());
                ours.push(p);
                theirs.push(t.pose.apply(&core.point(l, &person, &t.e)));
            }
            // a perspective camera cannot tell a face from a larger one farther away, and
            // scaling e_f scales frame f's face: compare after the best scale about the
            // optical centre
            let s = ours.iter().zip(&theirs).map(|(a, b)| a.dot(b)).sum::<f64>()
                / ours.iter().map(|a| a.norm_squared()).sum::<f64>();
            scales.push(s);
            for (a, b) in ours.iter().zip(&theirs) {
                worst_mm = worst_mm.max((a * s - b).norm());
            }
        }
        (worst_px, worst_mm, scales)
    };
    let start: Vec<(Rigid, Vec<f64>)> = fits.iter().map(|f| (f.pose, f.expression.clone())).collect();
    let (_, start_mm, _) = errors(&core.mean_identity, &start);
    let (worst_px, worst_mm, scales) = errors(&u, &refined);
    assert!(start_rms > 0.5, "the mean identity already fits: {start_rms} px");
    assert!(
        worst_px < 1e-3,
        "worst reprojection {worst_px} px (start rms {start_rms})"
    );
    assert!(
        worst_mm < 0.5 && start_mm > 5.0,
        "worst camera-space landmark error {worst_mm} mm after scale (from {start_mm} mm)"
    );
    // the scale is a per-frame gauge (the point is linear in e_f as well as in u), not an error
    assert!(
        scales.iter().all(|s| (0.8..1.25).contains(s)),
        "scales {scales:?}"
    );
}

#[test]
fn a_stronger_identity_prior_keeps_the_identity_nearer_the_mean_and_bad_weights_are_refused() {
    let model = model();
    let c = &model.core;
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let person = mixed_rows(&[c.identity_row(3), c.identity_row(11)]);
    let truths: Vec<Truth> = (0..6).map(|_| frame(&model, &mut rng, &person)).collect();
    let cam = PinholeCamera::from(&camera());
    let solve = |weight: f64| {
        let fitter = LandmarkFitter::new(model.clone(), &FitParams::new())
            .unwrap()
            .with_identity_prior(weight)
            .unwrap();
        let fits: Vec<_> = truths
            .iter()
            .map(|t| fitter.fit_frame(&t.shape, &cam, None, None).unwrap())
            .collect();
        let pairs: Vec<_> = fits.iter().zip(&truths).map(|(f, t)| (f, &t.shape)).collect();
        let mean = fitter.core().mean_identity.clone();
        let u = fitter.solve_identity_jointly(&pairs, &mean).unwrap().identity;
        u.iter()
            .zip(&mean)
            .map(|(a, b)| (a - b).powi(2))
            .sum::<f64>()
            .sqrt()
    };
    let (weak, strong) = (solve(0.01), solve(3.0));
    assert!(
        weak > 0.0 && strong < 0.5 * weak,
        "distance from the mean: {weak} (0.01), {strong} (3.0)"
    );
    for bad in [-0.1, f64::NAN, f64::INFINITY] {
        let err = LandmarkFitter::new(model.clone(), &FitParams::new())
            .unwrap()
            .with_identity_prior(bad)
            .err()
            .expect("refused");
        assert!(err.to_string().contains("identity_prior"), "{err}");
    }
}
