//! `facedepth` end to end on a rendered portrait video with glasses and hair: the oracle track
//! written from the video's ground truth (as `scripts/truth_track.py` does), depth maps for
//! the face prior and generic DTAM checked against the rendered depth, the outputs a user gets
//! (16-bit PNG, JSON sidecar, PLY, novel views, summary), and the bad inputs of issue 13.

mod common;

use common::run_ok;
use nalgebra::{Matrix3, Rotation3};
use std::path::Path;

const VIDEO: &str = "[dataset]\nsize = 192\nmodel_seed = 7\n[video]\nframes = 30\nseed = 31\n\
width = 180\nheight = 240\nyaw_amplitude = 30.0\nyaw_full_range = true\npitch_amplitude = 4.0\n\
roll_amplitude = 2.0\nexpression_amplitude = 0.1\nglasses = true\nfringe = true\n\
hair_volume = 20.0\ndepth = \"png16\"\n[camera]\nfov = [32.0, 32.0]\n\
face_fraction = [0.42, 0.44]\ncentre_jitter = 0.0\n";

fn facedepth(args: &[&str], cwd: &Path) -> (bool, String) {
    common::run(env!("CARGO_BIN_EXE_facedepth"), args, cwd)
}

/// `track.jsonl` from the sidecars of `video`'s first `frames` frames: true pose, focal,
/// expression and identity.
fn truth_track(video: &Path, out: &Path, frames: usize) {
    perturbed_track(video, out, frames, 0.0)
}

/// [`truth_track`] with each frame's head turned by `yaw_error_deg * sin(1.7 i)` more about
/// the camera's vertical axis than it is: a tracker's rotation error.
fn perturbed_track(video: &Path, out: &Path, frames: usize, yaw_error_deg: f64) {
    std::fs::create_dir_all(out).unwrap();
    let mut lines = String::new();
    for i in 0..frames {
        let name = format!("frame_{i:05}");
        let g: serde_json::Value = read_json(&video.join(format!("{name}.json")));
        let p = &g["params"];
        let m: Vec<f64> = (0..9)
            .map(|k| p["rotation"][k / 3][k % 3].as_f64().unwrap())
            .collect();
        let error =
            Rotation3::from_euler_angles(0.0, (yaw_error_deg * (1.7 * i as f64).sin()).to_radians(), 0.0);
        let w = (error * Rotation3::from_matrix_unchecked(Matrix3::from_row_slice(&m))).scaled_axis();
        let record = serde_json::json!({
            "frame": i, "name": name, "status": "tracked", "blurry": false, "blur": 0.0,
            "bbox": g["bbox"], "rotation": [w.x, w.y, w.z],
            "euler_deg": [g["pose"]["yaw"], g["pose"]["pitch"], g["pose"]["roll"]],
            "translation": p["translation"], "focal": g["camera"]["focal"][0],
            "expression": p["expression"], "identity_version": 1, "identity": p["identity"],
            "fit_residual_px": 0.0, "failure_score": 0.0,
            "timings": {"blur_ms": 0.0, "face_detect_ms": 0.0, "landmarks_ms": 0.0,
                        "fit_ms": 0.0, "adapt_ms": 0.0, "total_ms": 0.0},
            "error": null,
        });
        lines += &format!("{record}\n");
    }
    std::fs::write(out.join("track.jsonl"), lines).unwrap();
}

fn read_json(path: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
}

fn vector(v: &serde_json::Value) -> nalgebra::Vector3<f64> {
    let a: Vec<f64> = v
        .as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect();
    nalgebra::Vector3::new(a[0], a[1], a[2])
}

fn read_u16(path: &Path) -> (u32, u32, Vec<u16>) {
    let img = image::open(path).unwrap().into_luma16();
    (img.width(), img.height(), img.into_raw())
}

/// Median absolute error (mm) of `map` against the rendered depth on pixels both know, and
/// how many those are.
fn median_error(map: &[u16], truth: &[u16]) -> (f64, usize) {
    let mut e: Vec<f64> = map
        .iter()
        .zip(truth)
        .filter(|(m, t)| **m > 0 && **t > 0)
        .map(|(m, t)| (*m as f64 - *t as f64).abs())
        .collect();
    e.sort_by(f64::total_cmp);
    (e[e.len() / 2], e.len())
}

#[test]
fn reconstructs_a_rendered_video_and_reports_bad_input() {
    let dir = tempfile::tempdir().unwrap();
    let r = dir.path();
    std::fs::write(r.join("video.toml"), VIDEO).unwrap();
    run_ok(
        env!("CARGO_BIN_EXE_facesynth"),
        &["video", "--config", "video.toml", "--out", "video", "--quiet"],
        r,
    );
    truth_track(&r.join("video"), &r.join("track"), 30);

    let mut medians = Vec::new();
    for (out, extra) in [("prior", None), ("dtam", Some("--dtam"))] {
        let mut args = vec!["--quiet", "--video", "video", "--track", "track", "--out", out];
        args.extend(extra);
        let (ok, err) = facedepth(&args, r);
        assert!(ok, "facedepth {out}: {err}");
        let summary: serde_json::Value = read_json(&r.join(out).join("summary.json"));
        let clusters = summary["clusters_reconstructed"].as_array().unwrap();
        assert!(!clusters.is_empty(), "{summary}");
        let c = &clusters[0];
        let dir = r
            .join(out)
            .join(format!("cluster_{:03}", c["cluster"].as_u64().unwrap()));
        let sidecar: serde_json::Value = read_json(&dir.join("depth.json"));
        assert_eq!(sidecar, *c, "the sidecar is the summary's entry");
        assert_eq!(
            (sidecar["width"].as_u64(), sidecar["height"].as_u64()),
            (Some(180), Some(240))
        );
        let n_measurements = sidecar["measurement_frames"].as_array().unwrap().len();
        assert!(n_measurements >= 3, "{sidecar}");
        // The default refines every measurement frame's pose and says how.
        assert_eq!(
            sidecar["measurement_alignment"].as_array().unwrap().len(),
            n_measurements
        );
        let reference = sidecar["reference_frame"].as_str().unwrap().to_string();
        let (w, h, map) = read_u16(&dir.join("depth.png"));
        assert_eq!((w, h), (180, 240));
        let known = map.iter().filter(|&&d| d > 0).count();
        assert_eq!(known as u64, sidecar["known_pixels"].as_u64().unwrap());
        let (_, _, truth) = read_u16(&r.join("video").join("depth").join(format!("{reference}.png")));
        let (median, both) = median_error(&map, &truth);
        let head = truth.iter().filter(|&&t| t > 0).count();
        assert!(
            both > head / 2,
            "{out}: {both} of {head} head pixels reconstructed"
        );
        medians.push(median);
        // The point cloud holds one vertex per known pixel.
        let ply = std::fs::read(dir.join("points.ply")).unwrap();
        let header = String::from_utf8_lossy(&ply[..ply.len().min(400)]).into_owned();
        assert!(header.contains(&format!("element vertex {known}")), "{header}");
        for view in ["view_left.png", "view_right.png", "reference.png"] {
            let img = image::open(dir.join(view)).unwrap();
            assert_eq!((img.width(), img.height()), (180, 240), "{view}");
        }
    }
    // Measured: prior 4 mm, DTAM 12 mm median error.
    assert!(medians[0] < 6.0, "face prior median error {} mm", medians[0]);
    assert!(
        medians[0] < medians[1],
        "prior {} mm against DTAM {} mm",
        medians[0],
        medians[1]
    );

    // A track whose head turns are off by up to 2 degrees (up to 4 between two frames): the
    // photometric refinement brings the relative poses closer to the true ones. Measured: mean
    // error 1.68 -> 0.78 degrees over the five measurement frames.
    perturbed_track(&r.join("video"), &r.join("rough"), 30, 2.0);
    let rotation = |track: &str, name: &str| -> Rotation3<f64> {
        let text = std::fs::read_to_string(r.join(track).join("track.jsonl")).unwrap();
        let line = text.lines().find(|l| l.contains(&format!("\"{name}\""))).unwrap();
        let v: serde_json::Value = serde_json::from_str(line).unwrap();
        Rotation3::from_scaled_axis(vector(&v["rotation"]))
    };
    let mut errors = [0.0f64; 2];
    for (k, (out, extra)) in [
        ("rough-aligned", None),
        ("rough-tracked", Some("--tracked-poses")),
    ]
    .into_iter()
    .enumerate()
    {
        let mut args = vec!["--quiet", "--video", "video", "--track", "rough", "--out", out];
        args.extend(extra);
        let (ok, err) = facedepth(&args, r);
        assert!(ok, "facedepth {out}: {err}");
        let summary: serde_json::Value = read_json(&r.join(out).join("summary.json"));
        let c = &summary["clusters_reconstructed"][0];
        let refined = c["measurement_alignment"].as_array().unwrap();
        let frames = c["measurement_frames"].as_array().unwrap();
        assert_eq!(
            refined.len(),
            if extra.is_some() { 0 } else { frames.len() },
            "{c}"
        );
        let reference = c["reference_frame"].as_str().unwrap();
        for (i, m) in frames.iter().enumerate() {
            let m = m.as_str().unwrap();
            let truth = rotation("track", m) * rotation("track", reference).inverse();
            let tracked = rotation("rough", m) * rotation("rough", reference).inverse();
            let correction = refined.get(i).map_or(Rotation3::identity(), |a| {
                Rotation3::from_scaled_axis(vector(&a["correction_axis_angle"]))
            });
            errors[k] += (correction * tracked * truth.inverse()).angle().to_degrees() / frames.len() as f64;
        }
    }
    assert!(
        errors[1] > 1.0 && errors[0] < 0.6 * errors[1],
        "mean relative rotation error: refined {:.2}, tracked {:.2} degrees",
        errors[0],
        errors[1]
    );
    // `faceeval depth` scores the same track against the video's truth and reports the same
    // relative-rotation errors (medians there, means here: both must fall). Measured: median
    // 1.73 -> 0.88 degrees.
    run_ok(
        env!("CARGO_BIN_EXE_faceeval"),
        &[
            "depth",
            "--video",
            "video=rough",
            "--out",
            "eval",
            "--max-clusters",
            "1",
        ],
        r,
    );
    let report = read_json(&r.join("eval").join("depth.json"));
    let text = report.to_string();
    let rotation_errors = report
        .pointer("/0/1/clusters/0/relative_rotation")
        .unwrap_or_else(|| panic!("no relative_rotation in {}", &text[..text.len().min(600)]));
    let (before, after) = (
        rotation_errors["tracked_median_deg"].as_f64().unwrap(),
        rotation_errors["used_median_deg"].as_f64().unwrap(),
    );
    assert!(before > 0.5 && after < 0.75 * before, "{rotation_errors}");
    assert!(std::fs::read_to_string(r.join("eval").join("depth.md"))
        .unwrap()
        .contains(&format!("{before:.2} -> {after:.2}")));

    // Too short a track for a cluster: a clear message and no output.
    truth_track(&r.join("video"), &r.join("short"), 2);
    let (ok, err) = facedepth(
        &["--quiet", "--video", "video", "--track", "short", "--out", "bad1"],
        r,
    );
    assert!(!ok && err.contains("cluster.min_frames = 4"), "{err}");
    assert!(!r.join("bad1").exists());
    // A frame of another size.
    let frame = r.join("video").join("frame_00003.png");
    image::open(&frame)
        .unwrap()
        .resize_exact(90, 120, image::imageops::FilterType::Triangle)
        .save(&frame)
        .unwrap();
    let (ok, err) = facedepth(
        &["--quiet", "--video", "video", "--track", "track", "--out", "bad2"],
        r,
    );
    assert!(
        !ok && err.contains("frame_00003.png") && err.contains("90x120"),
        "{err}"
    );
    assert!(!r.join("bad2").exists());
}
