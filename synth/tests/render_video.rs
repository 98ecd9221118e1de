//! A short video: smooth motion, per-frame ground truth on disk, accessories in the depth map
//! but not in the model's mesh, and the folder opening as a dataset.

use facecap_synth::config::DepthFormat;
use facecap_synth::scene::test_head::TestHead;
use facecap_synth::scene::{self, SceneRanges};
use facecap_synth::video::events::EventsSpec;
use facecap_synth::video::{self, VideoSpec};

fn spec(out: &std::path::Path, glasses: bool, fringe: bool) -> VideoSpec {
    VideoSpec {
        out: out.to_path_buf(),
        frames: 3,
        fps: 30.0,
        seed: 2,
        ranges: SceneRanges {
            width: 96,
            height: 96,
            blur_probability: 0.0,
            jpeg_probability: 0.0,
            noise_sigma: [0.0, 0.0],
            ..SceneRanges::default()
        },
        yaw_amplitude: 20.0,
        yaw_full_range: false,
        pitch_amplitude: 5.0,
        roll_amplitude: 5.0,
        expression_amplitude: 0.8,
        expressions: 2,
        cycles_per_100_frames: [0.3, 1.5],
        glasses,
        fringe,
        hair_volume: 0.0,
        depth: DepthFormat::Png16,
        talking: None,
        events: EventsSpec::default(),
    }
}

#[test]
fn frames_carry_landmarks_parameters_and_millimetre_depth() {
    let face = TestHead::new(40, 60);
    let dir = tempfile::tempdir().expect("tempdir");
    let s = spec(dir.path(), true, true);
    assert_eq!(video::generate(&face, &s).expect("video"), 3);
    for f in 0..3 {
        let stem = dir.path().join(format!("frame_{f:05}"));
        let pts = facecap::io::pts::read_pts(stem.with_extension("pts")).expect("pts");
        assert_eq!(pts.len(), 68);
        let depth = image::open(dir.path().join("depth").join(format!("frame_{f:05}.png")))
            .expect("depth")
            .into_luma16();
        assert_eq!(depth.dimensions(), (96, 96));
        // The stored depth is the rendered depth, rounded to millimetres.
        let json = std::fs::read_to_string(stem.with_extension("json")).expect("json");
        let v: serde_json::Value = serde_json::from_str(&json).expect("json");
        let params: scene::SceneParams = serde_json::from_value(v["params"].clone()).expect("params");
        let extra = video::accessory_mesh(&face, &params);
        assert!(extra.is_some());
        let r = scene::render(&face, &params, extra.as_ref(), &s.ranges).expect("render");
        for (d, px) in r.depth.iter().zip(depth.pixels()) {
            let want = if d.is_finite() { d.round() as u16 } else { 0 };
            assert_eq!(px[0], want);
        }
    }
}

#[test]
fn the_video_folder_opens_as_a_dataset_and_as_a_prediction_folder() {
    let face = TestHead::new(40, 60);
    let dir = tempfile::tempdir().expect("tempdir");
    let mut s = spec(dir.path(), true, true);
    s.frames = 5;
    video::generate(&face, &s).expect("video");
    let opts = facecap::io::DatasetOptions::new();
    let ds = facecap::io::Dataset::open(dir.path(), &opts).expect("video as dataset");
    assert_eq!(ds.len(), 5);
    assert_eq!(ds.n_points(), 68);
    let keys: Vec<&str> = ds.samples.iter().map(|x| x.key.as_str()).collect();
    assert_eq!(
        keys,
        [
            "frame_00000",
            "frame_00001",
            "frame_00002",
            "frame_00003",
            "frame_00004"
        ]
    );
    assert!(ds.samples.iter().all(|x| x.split.as_deref() == Some("test")));
    assert_eq!(ds.subset("full").len(), 5);
    // `faceeval ced --pred tracked=DIR` on a folder of frame-named .pts: the truth scores 0.
    let (preds, load) =
        facecap::eval::predictions::load_prediction_folder("truth", dir.path(), &ds).expect("preds");
    assert!(load.unmatched.is_empty());
    for (p, sample) in preds.preds.iter().zip(&ds.samples) {
        let p = p.as_ref().expect("a prediction per frame");
        let err = facecap::eval::metrics::point_errors(p, &sample.shape).expect("errors");
        assert!(err.iter().all(|&e| e == 0.0));
    }
}

#[test]
fn accessories_change_depth_but_not_the_landmarks() {
    let face = TestHead::new(40, 60);
    let a = tempfile::tempdir().expect("tempdir");
    let b = tempfile::tempdir().expect("tempdir");
    video::generate(&face, &spec(a.path(), true, true)).expect("video");
    video::generate(&face, &spec(b.path(), false, false)).expect("video");
    let with = image::open(a.path().join("depth/frame_00001.png"))
        .expect("depth")
        .into_luma16();
    let without = image::open(b.path().join("depth/frame_00001.png"))
        .expect("depth")
        .into_luma16();
    let nearer = with
        .pixels()
        .zip(without.pixels())
        .filter(|(p, q)| p[0] != 0 && (q[0] == 0 || p[0] < q[0]))
        .count();
    assert!(nearer > 20, "accessories cover only {nearer} pixels");
    let la = facecap::io::pts::read_pts(a.path().join("frame_00001.pts")).expect("pts");
    let lb = facecap::io::pts::read_pts(b.path().join("frame_00001.pts")).expect("pts");
    assert_eq!(la, lb);
}

#[test]
fn motion_is_smooth_from_frame_to_frame() {
    let face = TestHead::new(40, 60);
    let dir = tempfile::tempdir().expect("tempdir");
    let mut s = spec(dir.path(), false, false);
    s.frames = 6;
    video::generate(&face, &s).expect("video");
    let yaw: Vec<f64> = (0..6)
        .map(|f| {
            let json = std::fs::read_to_string(dir.path().join(format!("frame_{f:05}.json"))).expect("json");
            let v: serde_json::Value = serde_json::from_str(&json).expect("json");
            v["params"]["yaw"].as_f64().unwrap_or(f64::NAN)
        })
        .collect();
    // At most 1.5 cycles per 100 frames of a 20-degree swing: under 2 degrees per frame.
    for w in yaw.windows(2) {
        assert!((w[1] - w[0]).abs() < 2.0, "{yaw:?}");
    }
}
