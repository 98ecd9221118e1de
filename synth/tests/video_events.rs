//! Benchmark-video features on the morphable model: non-square frames, the talking track,
//! hand / leave / motion-blur / lighting events with their per-frame records, the label masks
//! against the depth map, hair volume, and the old config still rendering the old frames.

use facecap_synth::config::SynthConfig;
use facecap_synth::scene::morphable_face::MorphableFace;
use facecap_synth::scene::{self, FaceSource};
use facecap_synth::video::{self, labels, Video};
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

fn face() -> &'static MorphableFace {
    static FACE: OnceLock<MorphableFace> = OnceLock::new();
    FACE.get_or_init(|| MorphableFace::new(50, 25, 7).expect("morphable model"))
}

fn config(text: &str) -> video::VideoSpec {
    let p = Path::new("test.toml");
    let cfg = SynthConfig::parse(text, p).expect("config");
    cfg.video_spec(p, PathBuf::from("unused")).expect("valid config")
}

const EVENTS: &str = r#"
[dataset]
size = 256
[video]
frames = 40
seed = 5
width = 640
height = 360
yaw_amplitude = 20.0
glasses = true
fringe = true
[video.talking]
enabled = true
[video.hand]
frames = [[4, 16]]
distance = [30.0, 30.0]
targets = [30]
[video.leave]
frames = [[20, 34]]
travel_frames = 4
[video.motion_blur]
frames = [[2, 4]]
length_px = [10.0, 10.0]
[video.lighting]
frames = [[8, 30]]
[camera]
fov = [40.0, 40.0]
k1 = [0.0, 0.0]
k2 = [0.0, 0.0]
principal_jitter = 0.0
face_fraction = [0.45, 0.45]
centre_jitter = 0.0
[degrade]
blur_probability = 0.0
noise_sigma = [0.0, 0.0]
jpeg_probability = 0.0
"#;

#[test]
fn events_hand_masks_and_leaving_follow_their_frame_ranges() {
    let spec = config(EVENTS);
    let v = Video::plan(face(), &spec).expect("plan");
    let expect = |f: usize| {
        let mut e = Vec::new();
        if (2..4).contains(&f) {
            e.push("motion_blur");
        }
        if (4..16).contains(&f) {
            e.push("hand");
        }
        if (8..30).contains(&f) {
            e.push("lighting");
        }
        if (20..34).contains(&f) {
            e.push("leave");
        }
        e.sort();
        e
    };
    let face_only = |f: usize| {
        // The same frame with the accessories but without the hand: the surface behind it.
        let p = {
            let mut p = v.frame_params(f);
            p.seed = facecap_synth::dataset::image_seed(spec.seed, f);
            p
        };
        let extra = video::accessory_mesh(face(), &p);
        scene::render(face(), &p, extra.as_ref(), &spec.ranges).expect("render")
    };
    let base_light = v.frame_params(0).light;
    for f in 0..40 {
        let fr = v.render_frame(f).expect("frame");
        let mut got = fr.events.clone();
        got.sort();
        assert_eq!(got, expect(f), "frame {f}");
        let hand_px = fr.labels.iter().filter(|&&l| l == labels::HAND).count();
        if (4..16).contains(&f) {
            assert!(hand_px > 500, "frame {f}: {hand_px} hand pixels");
            // Hand pixels are nearer than the face surface behind them, and cover the face.
            let behind = face_only(f);
            let mut over_face = 0;
            for (i, &l) in fr.labels.iter().enumerate() {
                if l == labels::HAND {
                    assert!(fr.render.depth[i] < behind.depth[i], "frame {f} pixel {i}");
                    over_face += (labels::label_of(behind.materials[i]) == labels::FACE) as usize;
                }
            }
            if (8..12).contains(&f) {
                assert!(
                    over_face > 300,
                    "frame {f}: the hand covers {over_face} face pixels"
                );
                assert!(
                    fr.occluded_landmarks.contains(&30),
                    "frame {f}: nose tip not covered"
                );
            }
        } else {
            assert_eq!(hand_px, 0, "frame {f}");
        }
        assert_eq!(fr.motion_blur_px > 0.0, (2..4).contains(&f), "frame {f}");
        let lit_differently = fr.render.params.light != base_light;
        assert_eq!(lit_differently, (8..30).contains(&f), "frame {f}");
        // Out during the leave's hold, in before and after.
        if (24..30).contains(&f) {
            assert!(!fr.face_in_frame, "frame {f}");
            assert_eq!(fr.occluded_landmarks.len(), 68, "frame {f}");
            assert!(fr.labels.iter().all(|&l| l == labels::BACKGROUND), "frame {f}");
        }
        if !(20..34).contains(&f) {
            assert!(fr.face_in_frame, "frame {f}");
        }
        // Landmarks land where the face is drawn: the nose tip is on a face pixel.
        if expect(f).iter().all(|e| *e == "lighting") {
            let nose = fr.render.landmarks.points().nth(30).expect("68 points");
            let i = nose[1].round() as usize * 640 + nose[0].round() as usize;
            assert_eq!(fr.labels[i], labels::FACE, "frame {f}: nose at {nose:?}");
        }
    }
}

#[test]
fn talking_opens_the_mouth_in_the_model_and_stays_in_the_expression_box() {
    let spec = config(
        "[video]\nframes = 150\nseed = 9\nwidth = 160\nheight = 120\n[video.talking]\nenabled = true\njaw_open = 1.2\nsmile = 1.0\n",
    );
    let v = Video::plan(face(), &spec).expect("plan");
    let jaw = face().named_expression_row("jaw_open").expect("jaw_open");
    let n_rows = face().n_expression_rows();
    let rows: Vec<Vec<f32>> = (0..n_rows).map(|j| face().expression_row(j)).collect();
    let (mut weights, mut gaps) = (Vec::new(), Vec::new());
    for f in 0..150 {
        let p = v.frame_params(f);
        for (k, &e) in p.expression.iter().enumerate() {
            let lo = rows.iter().map(|r| r[k]).fold(f32::INFINITY, f32::min);
            let hi = rows.iter().map(|r| r[k]).fold(f32::NEG_INFINITY, f32::max);
            assert!(e >= lo - 1e-6 && e <= hi + 1e-6, "frame {f} coefficient {k}");
        }
        let w: f32 = p.expression_rows.iter().filter(|r| r.0 == jaw).map(|r| r.1).sum();
        // The inner lips (iBUG 62 top, 66 bottom) part when the jaw opens.
        let verts = face().mesh(&p.identity, &p.expression);
        let lm = face().landmark_vertices(&|i| [verts[i][0], verts[i][1]]);
        weights.push(w as f64);
        gaps.push((verts[lm[66]][1] - verts[lm[62]][1]) as f64);
    }
    let mean = |x: &[f64]| x.iter().sum::<f64>() / x.len() as f64;
    let (mw, mg) = (mean(&weights), mean(&gaps));
    let cov: f64 = weights.iter().zip(&gaps).map(|(a, b)| (a - mw) * (b - mg)).sum();
    let var = |x: &[f64], m: f64| x.iter().map(|a| (a - m).powi(2)).sum::<f64>();
    let corr = cov / (var(&weights, mw) * var(&gaps, mg)).sqrt();
    assert!(corr > 0.8, "lip gap against jaw weight: correlation {corr}");
    assert!(weights.iter().filter(|&&w| w == 0.0).count() > 10, "no pauses");
}

#[test]
fn portrait_frames_with_hair_volume_put_the_face_where_the_landmarks_are() {
    let text = "[video]\nframes = 2\nseed = 3\nwidth = 600\nheight = 800\nyaw_amplitude = 30.0\nhair_volume = 25.0\n";
    let spec = config(text);
    let v = Video::plan(face(), &spec).expect("plan");
    let fr = v.render_frame(1).expect("frame");
    assert_eq!((fr.render.width(), fr.render.height()), (600, 800));
    let nose = fr.render.landmarks.points().nth(30).expect("68 points");
    assert_eq!(
        fr.labels[nose[1].round() as usize * 600 + nose[0].round() as usize],
        labels::FACE
    );
    // The landmark box is centred in the portrait frame and about 45-50 % of its height.
    let b = fr.render.landmarks.bbox();
    assert!(
        (b.centre()[0] - 300.0).abs() < 60.0 && (b.centre()[1] - 400.0).abs() < 80.0,
        "{b:?}"
    );
    assert!(b.height > 0.3 * 800.0 && b.height < 0.6 * 800.0, "{b:?}");
    // The hair stands out of the bare head's silhouette and is in the depth map there.
    let mut bare = spec.clone();
    bare.hair_volume = 0.0;
    let v0 = Video::plan(face(), &bare).expect("plan");
    let fr0 = v0.render_frame(1).expect("frame");
    let outside = (0..fr.labels.len())
        .filter(|&i| fr.labels[i] == labels::HAIR && fr0.labels[i] == labels::BACKGROUND)
        .inspect(|&i| assert!(fr.render.depth[i].is_finite()))
        .count();
    assert!(outside > 2000, "hair widens the silhouette by {outside} pixels");
    assert_eq!(fr.render.landmarks, fr0.render.landmarks);
}

#[test]
fn the_old_video_config_renders_frame_0_byte_for_byte_as_before() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let path = root.join("configs/synth-video.toml");
    let mut cfg = SynthConfig::load(&path).expect("config");
    cfg.video.frames = 1;
    let dir = tempfile::tempdir().expect("tempdir");
    let spec = cfg.video_spec(&path, dir.path().to_path_buf()).expect("spec");
    video::generate(face(), &spec).expect("video");
    // Rendered by the code before frame sizes, events and talking existed (commit 47848d1).
    let fixtures = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures");
    let old = image::open(fixtures.join("synth-video-frame0.png"))
        .expect("fixture")
        .into_rgb8();
    let new = image::open(dir.path().join("frame_00000.png"))
        .expect("frame")
        .into_rgb8();
    assert_eq!(old.dimensions(), new.dimensions());
    assert!(old.as_raw() == new.as_raw(), "frame 0 changed");
    let old_pts = std::fs::read_to_string(fixtures.join("synth-video-frame0.pts")).expect("fixture");
    let new_pts = std::fs::read_to_string(dir.path().join("frame_00000.pts")).expect("pts");
    assert_eq!(old_pts, new_pts);
}
