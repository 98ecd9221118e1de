//! Face profiling (`facesynth profile`): a face re-rendered at its own fitted pose keeps its
//! annotation; the colour texture lifted from a rendered face recovers the face's albedo on the
//! seen half (and, through the mirror map, on the other half of a symmetric albedo); a profiled
//! folder loads as a dataset only once complete.

use facecap::face3d::Pose;
use facecap::io::{Dataset, DatasetOptions};
use facecap::render::uv::{render_depth, LiftParams};
use facecap::render::{rasterize, Cull, RasterParams, NO_TRIANGLE};
use facecap::Shape;
use facecap_synth::profile::config::ProfileConfig;
use facecap_synth::profile::texture::{lift_colour, mirror_fill, TexelSource};
use facecap_synth::profile::{profile_dataset, CropFrame, PhotoFit, Profiler, ViewParams};
use facecap_synth::scene::morphable_face::MorphableFace;
use facecap_synth::scene::{self, SceneRanges};
use std::path::Path;
use std::sync::OnceLock;

/// Mean landmark error of a face re-rendered at its own fitted pose, as a share of the
/// outer-eye-corner distance, per synthetic face drawn from the profiler's own model (measured
/// 0.0020-0.0042 on the four faces here: the inner landmarks are anchored on the annotation, so
/// the error is the jaw line's fit residual; the fit residual over all 68 is 0.005-0.009).
const OWN_POSE_NME_SYNTH: f64 = 0.008;
/// The mean over six real LFPW faces (measured 0.0097, against a fit residual of 0.031: the
/// model's silhouette does not reach every annotated jaw line).
const OWN_POSE_NME_LFPW: f64 = 0.02;
/// Seen texels' mean absolute colour error against the true albedo, 8-bit levels (measured
/// 0.42: bilinear resampling of the rendered photo and 8-bit rounding).
const SEEN_ALBEDO_ERROR: f64 = 1.5;
/// Mirrored texels' mean absolute error on a symmetric albedo (measured 0.55; the mirror map
/// matches vertices within 1 mm).
const MIRRORED_ALBEDO_ERROR: f64 = 2.0;

fn profiler() -> &'static Profiler {
    static P: OnceLock<Profiler> = OnceLock::new();
    P.get_or_init(|| {
        let p = Path::new("test.toml");
        let cfg = ProfileConfig::parse("", p).expect("empty config parses");
        Profiler::new(cfg.check(p).expect("defaults check")).expect("profiler")
    })
}

fn nme(a: &Shape, b: &Shape) -> f64 {
    let (l, r) = (b.point(36), b.point(45));
    let iod = (((l[0] - r[0]).powi(2) + (l[1] - r[1]).powi(2)) as f64).sqrt();
    let sum: f64 = a
        .points()
        .zip(b.points())
        .map(|(p, q)| (((p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2)) as f64).sqrt())
        .sum();
    sum / a.len() as f64 / iod
}

/// Errors of a face re-rendered at its own fitted pose and expression.
struct OwnPose {
    /// All 68 landmarks against the annotation (NME, outer eye corners).
    to_annotation: f64,
    /// Largest pixel distance of an anchored (inner) landmark from its annotation.
    inner_px: f64,
    /// Share of the inner landmarks anchored (the rest fall off the fitted mesh and follow the
    /// model's vertex).
    anchored: f64,
    /// Largest pixel distance of a jaw-line landmark from the fit's own projection.
    contour_px: f64,
    residual: f64,
}

/// The view a photo was taken from: its fitted pose and expression.
fn own_view(fit: &PhotoFit) -> ViewParams {
    let (yaw, pitch, roll) = fit.pose.euler();
    ViewParams {
        yaw,
        pitch,
        roll,
        expression: fit.expression.clone(),
        identity: None,
    }
}

fn own_pose_errors(photo: &image::RgbImage, annotation: &Shape) -> OwnPose {
    let p = profiler();
    let fit = p.fit_photo(photo, annotation).expect("fit");
    let view = own_view(&fit);
    let projected = p
        .model()
        .landmarks_2d(&fit.identity, &fit.expression, &fit.pose, &fit.camera);
    let annotation_crop = fit.landmarks.clone();
    let face = p.texture(fit);
    let v = p.render_view(&face, &view);
    let dist = |a: [f32; 2], b: [f32; 2]| (((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2)) as f64).sqrt();
    let contour = &p.model().landmarks.contour_landmarks;
    let (mut inner_px, mut contour_px) = (0.0f64, 0.0f64);
    let (mut inner, mut anchored) = (0usize, 0usize);
    for l in 0..v.landmarks.len() {
        if contour.contains(&l) {
            contour_px = contour_px.max(dist(v.landmarks.point(l), projected.point(l)));
        } else {
            inner += 1;
            if face.anchors[l].is_some() {
                anchored += 1;
                inner_px = inner_px.max(dist(v.landmarks.point(l), annotation_crop.point(l)));
            }
        }
    }
    OwnPose {
        to_annotation: nme(&v.landmarks, &annotation_crop),
        inner_px,
        anchored: anchored as f64 / inner.max(1) as f64,
        contour_px,
        residual: face.photo.residual_nme,
    }
}

/// Anchored landmarks land back on their annotation to rounding (crop pixels).
const ANCHOR_PX: f64 = 0.01;
/// At least this share of the 51 inner landmarks must fall on the fitted mesh.
const MIN_ANCHORED: f64 = 0.9;

#[test]
fn a_synthetic_face_re_rendered_at_its_own_pose_keeps_its_annotation() {
    let face = MorphableFace::new(50, 25, facecap_synth::config::DEFAULT_MODEL_SEED).expect("face");
    let ranges = SceneRanges {
        yaw_deg: [-30.0, 30.0],
        pitch_deg: [-15.0, 15.0],
        roll_deg: [-15.0, 15.0],
        occluder_probability: 0.0,
        blur_probability: 0.0,
        jpeg_probability: 0.0,
        ..SceneRanges::default()
    };
    let mut worst = 0.0f64;
    for seed in 0..4 {
        let r = scene::shoot(seed, &face, &ranges).expect("render");
        let e = own_pose_errors(&r.image, &r.landmarks);
        eprintln!(
            "synthetic seed {seed}: own-pose NME {:.4} (fit residual {:.4}); {:.0} % of the inner \
             landmarks anchored, {:.1e} px from the annotation; jaw line {:.1e} px from the fit's \
             projection",
            e.to_annotation,
            e.residual,
            100.0 * e.anchored,
            e.inner_px,
            e.contour_px
        );
        assert!(e.anchored >= MIN_ANCHORED, "seed {seed}: {}", e.anchored);
        // Inner landmarks are the annotation's surface points; the jaw line is the model's
        // contour rule at the same pose (the fit's own projection).
        assert!(e.inner_px < ANCHOR_PX, "seed {seed}: {}", e.inner_px);
        assert!(e.contour_px < 1e-2, "seed {seed}: {}", e.contour_px);
        assert!(
            e.to_annotation < OWN_POSE_NME_SYNTH,
            "seed {seed}: {}",
            e.to_annotation
        );
        worst = worst.max(e.to_annotation);
    }
    eprintln!("worst own-pose NME on synthetic faces: {worst:.4} (tolerance {OWN_POSE_NME_SYNTH})");
}

#[test]
fn lfpw_faces_re_rendered_at_their_own_pose_keep_their_annotation() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../shared/data/lfpw/trainset");
    if !dir.is_dir() {
        eprintln!(
            "SKIPPED: {} not found (the LFPW check needs ../shared)",
            dir.display()
        );
        return;
    }
    let ds = Dataset::open(&dir, &DatasetOptions::new()).expect("LFPW opens");
    let mut errors = Vec::new();
    for s in ds.samples.iter().take(6) {
        let photo = facecap::io::load_rgb(&s.image_path).expect("photo");
        let e = own_pose_errors(&photo, &s.shape);
        eprintln!(
            "{}: own-pose NME {:.4} (fit residual {:.4}), {:.0} % of the inner landmarks anchored, \
             {:.1e} px",
            s.key,
            e.to_annotation,
            e.residual,
            100.0 * e.anchored,
            e.inner_px
        );
        assert!(e.anchored >= MIN_ANCHORED, "{}: {}", s.key, e.anchored);
        assert!(e.inner_px < ANCHOR_PX, "{}: {}", s.key, e.inner_px);
        assert!(e.contour_px < 1e-2, "{}: {}", s.key, e.contour_px);
        errors.push(e.to_annotation);
    }
    let mean = errors.iter().sum::<f64>() / errors.len() as f64;
    eprintln!(
        "mean own-pose NME on {} LFPW faces: {mean:.4} (tolerance {OWN_POSE_NME_LFPW})",
        errors.len()
    );
    assert!(mean < OWN_POSE_NME_LFPW, "{mean}");
}

/// A left/right symmetric albedo with detail at a few millimetres: a function of the model-space
/// surface point (x mirrored through |x|), 8-bit levels.
fn albedo(p: [f32; 3]) -> [f32; 3] {
    let x = p[0].abs();
    [
        128.0 + 90.0 * (x / 7.0).sin(),
        128.0 + 90.0 * (p[1] / 9.0).sin(),
        128.0 + 70.0 * ((x + p[1] + p[2]) / 11.0).cos(),
    ]
}

#[test]
fn lifting_a_rendered_face_recovers_its_albedo_on_the_seen_half_and_by_symmetry() {
    let p = profiler();
    let model = p.model();
    let atlas = p.atlas();
    let size = 256usize;
    let u = model.core.mean_identity();
    let e = model.core.neutral_expression();
    let local = model.core.mesh(&u, &e);
    let camera = facecap::face3d::Camera::pinhole(
        facecap::face3d::Camera::focal_for_fov(size as u32, 30.0),
        size as u32,
        size as u32,
    );
    // Turned 35 degrees: one cheek seen, the other hidden behind the nose and grazing.
    let pose = Pose::from_euler(35.0, 5.0, 0.0, nalgebra::Vector3::new(0.0, 0.0, 650.0));
    let verts: Vec<[f32; 3]> = local.iter().map(|&q| pose.apply(q)).collect();
    // The "photo": every pixel shows the albedo of the model-space point it sees.
    let gb = rasterize(
        &verts,
        &model.triangles,
        &camera,
        size,
        size,
        &RasterParams {
            near: 1.0,
            cull: Cull::Back,
        },
    );
    let surface = |tri: usize, w: [f32; 3]| -> [f32; 3] {
        let t = model.triangles[tri];
        [0, 1, 2].map(|k| {
            w[0] * local[t[0] as usize][k] + w[1] * local[t[1] as usize][k] + w[2] * local[t[2] as usize][k]
        })
    };
    let photo = image::RgbImage::from_fn(size as u32, size as u32, |x, y| {
        let i = y as usize * size + x as usize;
        let c = if gb.triangle[i] == NO_TRIANGLE {
            [0.0; 3]
        } else {
            albedo(surface(gb.triangle[i] as usize, gb.bary[i]))
        };
        image::Rgb(c.map(|v| v.round().clamp(0.0, 255.0) as u8))
    });
    let depth = render_depth(model, &verts, &camera, size, size);
    let params = LiftParams {
        depth_tolerance: 4.0,
        min_cos_view: 0.3,
        edge_margin: 0,
        edge_depth_jump: f32::INFINITY,
    };
    let mut tex = lift_colour(atlas, model, &verts, &camera, &depth, &params, &photo);
    let error_of = |tex: &facecap_synth::profile::texture::ColourTexture, which: TexelSource| {
        let (mut sum, mut n) = (0.0f64, 0usize);
        for k in 0..atlas.len() {
            let t = atlas.texels[k] as usize;
            if tex.source[t] != which {
                continue;
            }
            let a = albedo(surface(atlas.triangle[k] as usize, atlas.bary[k]));
            sum += (0..3).map(|c| (tex.rgb[t][c] - a[c]).abs() as f64).sum::<f64>() / 3.0;
            n += 1;
        }
        (sum / n.max(1) as f64, n)
    };
    let (seen_err, seen_n) = error_of(&tex, TexelSource::Seen);
    let mirrored = mirror_fill(&mut tex, atlas, model, p.mirror_map());
    let (mirror_err, mirror_n) = error_of(&tex, TexelSource::Mirrored);
    eprintln!(
        "albedo recovery: {seen_n} seen texels, mean error {seen_err:.2} levels (tolerance \
         {SEEN_ALBEDO_ERROR}); {mirror_n} mirrored, {mirror_err:.2} (tolerance {MIRRORED_ALBEDO_ERROR})"
    );
    assert!(seen_n > 10_000, "too few seen texels: {seen_n}");
    assert!(seen_err < SEEN_ALBEDO_ERROR, "{seen_err}");
    assert_eq!(mirrored, mirror_n);
    assert!(mirror_n > 2_000, "too few mirrored texels: {mirror_n}");
    assert!(mirror_err < MIRRORED_ALBEDO_ERROR, "{mirror_err}");
}

#[test]
fn the_mirror_map_pairs_the_landmark_vertices_of_both_sides() {
    let p = profiler();
    let m = p.mirror_map();
    assert!(m.coverage() > 0.95, "coverage {}", m.coverage());
    assert!(m.max_error <= 1.0);
    let lm = &p.model().landmarks;
    let vertex = |l: usize| lm.inner.iter().find(|&&(k, _)| k == l).map(|&(_, v)| v);
    // Outer and inner eye corners, brow ends, mouth corners (iBUG 0-based).
    for (a, b) in [(36, 45), (39, 42), (17, 26), (48, 54), (31, 35)] {
        let (va, vb) = (vertex(a).expect("inner"), vertex(b).expect("inner"));
        let got = m.mirror[va].map(|v| v as usize);
        // A duplicated vertex (slit copy) sits on the same point; compare positions.
        let mean = p.model().mean_face();
        let q = got.map(|g| mean[g]).expect("mirrored");
        let d = ((q[0] - mean[vb][0]).powi(2) + (q[1] - mean[vb][1]).powi(2) + (q[2] - mean[vb][2]).powi(2))
            .sqrt();
        assert!(d < 1e-3, "landmarks {a}/{b}: {d}");
    }
}

#[test]
fn crop_frames_round_trip() {
    let s = Shape::from_points(&[[10.0, 20.0], [110.0, 70.0]]);
    let f = CropFrame::around(&s, 2.0, 256);
    for p in s.points() {
        let q = f.to_photo(f.to_crop(p));
        assert!((q[0] - p[0]).abs() < 1e-4 && (q[1] - p[1]).abs() < 1e-4);
    }
    // The box centre lands on the crop's centre.
    let c = f.to_crop([60.0, 45.0]);
    assert!(
        (c[0] - 127.5).abs() < 1e-3 && (c[1] - 127.5).abs() < 1e-3,
        "{c:?}"
    );
}

#[test]
fn a_profiled_folder_loads_as_a_dataset_with_quality_flags_and_a_sheet() {
    let tmp = tempfile::tempdir().expect("tempdir");
    let face = MorphableFace::new(50, 25, facecap_synth::config::DEFAULT_MODEL_SEED).expect("face");
    let src = tmp.path().join("src");
    let spec = facecap_synth::dataset::DatasetSpec {
        out: src.clone(),
        train: 3,
        test: 0,
        seed: 5,
        ranges: SceneRanges {
            yaw_deg: [-20.0, 20.0],
            occluder_probability: 0.0,
            ..SceneRanges::default()
        },
        bbox_jitter: 0.0,
    };
    facecap_synth::dataset::generate(&face, &spec).expect("source dataset");
    let path = Path::new("t.toml");
    let cfg = ProfileConfig::parse(
        "[views]\ncount = 2\nyaw = [40, 60]\nboth_sides = true\n[quality]\nmax_fit_residual = 1.0\nmax_invented_share = 1.0\n",
        path,
    )
    .expect("parses");
    let p = Profiler::new(cfg.check(path).expect("checks")).expect("profiler");
    let out = tmp.path().join("out");
    let s = profile_dataset(&p, &src, &out).expect("profile");
    assert_eq!(s.photos, 3);
    assert_eq!(s.views_written, 6, "{s:?}");
    let ds = Dataset::open(&out, &DatasetOptions::new()).expect("profiled folder opens");
    assert_eq!(ds.len(), 6);
    for sample in &ds.samples {
        let meta = sample.meta.as_ref().expect("sidecar");
        let yaw = meta["view"]["yaw"].as_f64().expect("yaw");
        assert!((40.0..=60.0).contains(&yaw.abs()), "{yaw}");
        assert!(sample.subsets.iter().any(|t| t == "challenging") == (yaw.abs() > 45.0));
        assert!(meta["source"]["image"].as_str().is_some());
    }
    let q = std::fs::read_to_string(out.join("quality.csv")).expect("quality.csv");
    assert_eq!(q.lines().count(), 1 + 6);
    assert!(q
        .lines()
        .next()
        .is_some_and(|h| h.contains("invented_share") && h.contains("fit_residual_nme")));
    assert!(out.join("sheet.png").is_file());
    // An interrupted run (the in-progress mark left behind) does not load as complete.
    std::fs::write(out.join(facecap::io::SYNTH_IN_PROGRESS), b"x").expect("mark");
    assert!(Dataset::open(&out, &DatasetOptions::new()).is_err());
}

#[test]
fn with_jaw_offsets_the_jaw_line_at_the_own_pose_is_the_annotation() {
    let path = Path::new("jaw.toml");
    let cfg = ProfileConfig::parse("[views]\njaw_offset_fade_deg = 45.0\n", path).expect("parses");
    let p = Profiler::new(cfg.check(path).expect("checks")).expect("profiler");
    let face = MorphableFace::new(50, 25, facecap_synth::config::DEFAULT_MODEL_SEED).expect("face");
    let ranges = SceneRanges {
        yaw_deg: [-30.0, 30.0],
        occluder_probability: 0.0,
        ..SceneRanges::default()
    };
    let r = scene::shoot(3, &face, &ranges).expect("render");
    let fit = p.fit_photo(&r.image, &r.landmarks).expect("fit");
    let annotation = fit.landmarks.clone();
    let own = own_view(&fit);
    let far = ViewParams {
        yaw: own.yaw + 50.0,
        ..own.clone()
    };
    let textured = p.texture(fit);
    let at_own = p.render_view(&textured, &own);
    let at_far = p.render_view(&textured, &far);
    let plain = profiler().render_view(&textured, &far);
    for l in p.model().landmarks.contour_landmarks.clone() {
        let (a, q) = (annotation.point(l), at_own.landmarks.point(l));
        let d = ((a[0] - q[0]).powi(2) + (a[1] - q[1]).powi(2)).sqrt();
        assert!(d < 0.01, "jaw landmark {l}: {d} px from the annotation");
        // 50 degrees away (past the 45-degree fade) the jaw is the model's silhouette again.
        assert_eq!(
            at_far.landmarks.point(l),
            plain.landmarks.point(l),
            "landmark {l}"
        );
    }
}

#[test]
fn identity_jitter_puts_the_photo_skin_on_another_head_whose_landmarks_are_the_model_s() {
    let path = Path::new("varied.toml");
    let text = "[views]\nidentity_jitter = 0.5\nexpression_jitter = 0.3\nanchor_landmarks = false\n";
    let cfg = ProfileConfig::parse(text, path).expect("parses");
    let p = Profiler::new(cfg.check(path).expect("checks")).expect("profiler");
    let face = MorphableFace::new(50, 25, facecap_synth::config::DEFAULT_MODEL_SEED).expect("face");
    let ranges = SceneRanges {
        yaw_deg: [-20.0, 20.0],
        occluder_probability: 0.0,
        ..SceneRanges::default()
    };
    let r = scene::shoot(5, &face, &ranges).expect("render");
    let fit = p.fit_photo(&r.image, &r.landmarks).expect("fit");
    let view = p.view_params(&fit, 0, 0);
    let identity = view.identity.clone().expect("a jittered identity");
    assert_eq!(identity.len(), fit.identity.len());
    let moved: f32 = identity
        .iter()
        .zip(&fit.identity)
        .map(|(a, b)| (a - b).abs())
        .sum();
    assert!(moved > 1e-3, "the identity changed ({moved})");
    assert_eq!(
        p.view_params(&fit, 0, 0),
        view,
        "a function of the photo and view index"
    );
    // The default keeps the fitted head.
    assert!(profiler().view_params(&fit, 0, 0).identity.is_none());

    let own = ViewParams {
        identity: None,
        ..view.clone()
    };
    let textured = p.texture(fit.clone());
    let varied = p.render_view(&textured, &view);
    let fitted = p.render_view(&textured, &own);
    // Without anchors every landmark is the model's own projection of the head it drew.
    let pose = Pose::from_euler(view.yaw, view.pitch, view.roll, fit.pose.translation);
    let expected = p
        .model()
        .landmarks_2d(&identity, &view.expression, &pose, &fit.camera);
    for (a, b) in varied.landmarks.points().zip(expected.points()) {
        assert!(
            (a[0] - b[0]).abs() < 1e-3 && (a[1] - b[1]).abs() < 1e-3,
            "{a:?} vs {b:?}"
        );
    }
    let shift = nme(&varied.landmarks, &fitted.landmarks);
    assert!(
        shift > 0.01,
        "another head moves the landmarks ({shift:.4} of the eye distance)"
    );
    assert!(shift < 0.3, "but keeps a face's layout ({shift:.4})");
    assert_ne!(varied.image, fitted.image);
}

#[test]
fn a_profiled_folder_names_its_face_model_through_profile_toml() {
    use facecap_synth::mesh::MeanFace;
    use facecap_synth::morphable::{face_model_for, face_model_with_mean_face};
    let dir = tempfile::tempdir().expect("tempdir");
    let out = dir.path().join("profiled");
    std::fs::create_dir_all(out.join("trainset")).expect("mkdir");
    let cfg = ProfileConfig::parse(
        "[fit]\nmodel_seed = 9\nmean_face = \"300w\"\n",
        Path::new("p.toml"),
    )
    .expect("parses");
    std::fs::write(out.join("profile.toml"), toml::to_string(&cfg).expect("encode")).expect("write");
    let want = face_model_with_mean_face(50, 25, 9, MeanFace::Annotated300W).expect("model");
    // The folder itself and its trainset/ (the parent is searched) name the same model.
    for root in [out.clone(), out.join("trainset")] {
        let got = face_model_for(None, &root).expect("model of the profiled folder");
        assert!(got.core == want.core, "{}", root.display());
    }
    let default = face_model_for(None, dir.path()).expect("default model");
    assert!(
        default.core != want.core,
        "a folder without profile.toml keeps the default model"
    );
    std::fs::write(out.join("profile.toml"), "[fit]\nmean_face = \"average\"\n").expect("write");
    let e = face_model_for(None, &out)
        .err()
        .map(|e| e.to_string())
        .unwrap_or_default();
    assert!(e.contains("profile.toml") && e.contains("fit.mean_face"), "{e}");
}
