//! `facetrack` end to end on a rendered video: a small SDM trained here on rendered faces, a
//! short facesynth video with a leave-and-return, tracking against the per-frame baseline, the
//! outputs `faceeval track` reads, and the bad inputs a user hands it.

mod common;

use common::run_ok;
use std::path::Path;
use std::process::Command;

const DATASET: &str = "[dataset]\ntrain = 160\ntest = 0\nsize = 192\nseed = 3\nmodel_seed = 7\n\
[pose]\nyaw = [-40.0, 40.0]\npitch = [-15.0, 15.0]\nroll = [-10.0, 10.0]\n\
[camera]\nface_fraction = [0.45, 0.55]\ncentre_jitter = 0.03\n[occlusion]\nprobability = 0.0\n";

const MODEL: &str = "output = \"sdm.bin\"\nstages = 3\nlambda = 1.0\nfeature_components = 48\n\
pca_samples = 400\n[dataset]\npath = \"faces\"\nsplit = \"train\"\n[perturbations]\ncount = 4\n\
[features]\nscales = [1.0]\n";

const VIDEO: &str = "[dataset]\nsize = 192\nmodel_seed = 7\n[video]\nframes = 40\nseed = 5\n\
yaw_amplitude = 25.0\nglasses = false\nfringe = false\n[video.leave]\nframes = [[18, 26]]\n\
travel_frames = 3\n[camera]\nfov = [40.0, 40.0]\nface_fraction = [0.45, 0.5]\n";

fn facetrack(args: &[&str], cwd: &Path) -> (bool, String) {
    common::run(env!("CARGO_BIN_EXE_facetrack"), args, cwd)
}

fn records(dir: &Path) -> Vec<serde_json::Value> {
    std::fs::read_to_string(dir.join("track.jsonl"))
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect()
}

#[test]
fn tracks_a_rendered_video_and_reports_bad_input() {
    let dir = tempfile::tempdir().unwrap();
    let r = dir.path();
    std::fs::write(r.join("faces.toml"), DATASET).unwrap();
    std::fs::write(r.join("sdm.toml"), MODEL).unwrap();
    std::fs::write(r.join("video.toml"), VIDEO).unwrap();
    let synth = env!("CARGO_BIN_EXE_facesynth");
    run_ok(
        synth,
        &["dataset", "--config", "faces.toml", "--out", "faces", "--quiet"],
        r,
    );
    run_ok(
        env!("CARGO_BIN_EXE_facetrain"),
        &["--quiet", "sdm", "--config", "sdm.toml"],
        r,
    );
    run_ok(
        synth,
        &["video", "--config", "video.toml", "--out", "video", "--quiet"],
        r,
    );
    // An older run's landmarks for a frame this run loses (22) must not outlive it.
    std::fs::create_dir_all(r.join("tracked/pts")).unwrap();
    let stale = r.join("tracked/pts/frame_00022.pts");
    std::fs::write(&stale, "version: 1\nn_points: 1\n{\n1 1\n}\n").unwrap();

    let (ok, err) = facetrack(
        &[
            "--quiet",
            "--video",
            "video",
            "--model",
            "sdm.bin",
            "--boxes-from",
            "video",
            "--out",
            "tracked",
            "--overlay-every",
            "20",
            "--mesh-every",
            "20",
        ],
        r,
    );
    assert!(ok, "{err}");
    let (ok, err) = facetrack(
        &[
            "--quiet",
            "--video",
            "video",
            "--model",
            "sdm.bin",
            "--boxes-from",
            "video",
            "--out",
            "per-frame",
            "--per-frame",
        ],
        r,
    );
    assert!(ok, "{err}");
    let tracked = records(&r.join("tracked"));
    assert_eq!(tracked.len(), 40);
    let status: Vec<&str> = tracked.iter().map(|t| t["status"].as_str().unwrap()).collect();
    assert_eq!(status[0], "detected");
    // the face is out of the frame in the middle of the leave event: lost there, and found again
    // from the dataset's box once it is back
    assert_eq!(status[22], "lost", "{status:?}");
    assert!(
        status[30..].iter().all(|s| *s == "tracked" || *s == "redetected"),
        "{status:?}"
    );
    assert!(status[1..15].iter().all(|s| *s == "tracked"), "{status:?}");
    // a .pts for every frame with a face, none for lost ones (frame 22's, planted before the
    // first run as an older run's, is gone)
    for (t, s) in tracked.iter().zip(&status) {
        let pts = r
            .join("tracked/pts")
            .join(format!("{}.pts", t["name"].as_str().unwrap()));
        assert_eq!(pts.is_file(), *s != "lost", "{}", pts.display());
    }
    assert!(!stale.exists(), "an older run's .pts of a lost frame survived");
    assert!(r.join("tracked/overlay/frame_00000.png").is_file());
    // frame 20 is out of the frame: lost, so no mesh for it
    assert!(r.join("tracked/mesh/frame_00000.obj").is_file());
    assert!(!r.join("tracked/mesh/frame_00020.obj").exists());
    assert!(!r.join("tracked/track.jsonl.partial").exists());

    // scored like any prediction: tracking is smoother than per-frame detection and no worse
    let out = run_ok(
        env!("CARGO_BIN_EXE_faceeval"),
        &[
            "track",
            "--dataset",
            "video",
            "--pred",
            "tracked=tracked",
            "--pred",
            "per-frame=per-frame",
            "--out",
            "eval",
            "--mesh-every",
            "10",
        ],
        r,
    );
    let json: serde_json::Value =
        serde_json::from_slice(&std::fs::read(r.join("eval/tracks.json")).unwrap()).unwrap();
    let m = &json["methods"];
    let (t, p) = (&m[0], &m[1]);
    let f = |v: &serde_json::Value, k: &str| v[k].as_f64().unwrap_or(f64::NAN);
    assert!(
        f(t, "expression_change") < f(p, "expression_change"),
        "{}",
        String::from_utf8_lossy(&out.stdout)
    );
    assert!(
        f(t, "motion_error") < f(p, "motion_error"),
        "{}",
        String::from_utf8_lossy(&out.stdout)
    );
    assert!(
        f(t, "nme_mean") < f(p, "nme_mean") * 1.1,
        "{}",
        String::from_utf8_lossy(&out.stdout)
    );
    // the face returns once; the tracker is back on it within 3 frames
    let rec = t["recovery_frames"].as_array().unwrap();
    assert_eq!(rec.len(), 1, "{rec:?}");
    assert!(rec[0].as_u64().is_some_and(|n| n <= 3), "{rec:?}");
    // re-acquisition cannot come after the first accurate frame
    let back = t["reacquire_frames"].as_array().unwrap();
    assert_eq!(back.len(), 1, "{back:?}");
    assert!(
        back[0].as_u64().unwrap() <= rec[0].as_u64().unwrap(),
        "{back:?} {rec:?}"
    );

    // bad input: an unreadable frame in the middle and one of another size are skipped and
    // reported, tracking goes on
    let broken = r.join("broken");
    std::fs::create_dir_all(&broken).unwrap();
    for i in 0..12 {
        let name = format!("frame_{i:05}.png");
        std::fs::copy(r.join("video").join(&name), broken.join(&name)).unwrap();
    }
    std::fs::write(broken.join("frame_00005.png"), b"not a png").unwrap();
    image::RgbImage::new(64, 48)
        .save(broken.join("frame_00008.png"))
        .unwrap();
    let track_broken = |out: &str, extra: &[&str]| {
        let mut args = vec![
            "--quiet",
            "--video",
            "broken",
            "--model",
            "sdm.bin",
            "--boxes-from",
            "video",
            "--out",
            out,
        ];
        args.extend_from_slice(extra);
        facetrack(&args, r)
    };
    let (ok, err) = track_broken("broken-out", &[]);
    assert!(ok, "{err}");
    assert!(
        err.contains("frame_00005") && err.contains("frame_00008"),
        "{err}"
    );
    let rec = records(&r.join("broken-out"));
    assert_eq!(rec.len(), 12);
    assert_eq!(rec[5]["status"], "unreadable");
    assert_eq!(rec[8]["status"], "unreadable");
    assert!(
        ["tracked", "redetected"].contains(&rec[9]["status"].as_str().unwrap()),
        "{:?}",
        rec[9]
    );
    // the same with the dense stage, which holds every tracked frame until the video ends: the
    // skipped frames still sit at their place in track.jsonl
    let (ok, err) = track_broken("broken-dense", &["--dense"]);
    assert!(ok, "{err}");
    let rec = records(&r.join("broken-dense"));
    assert_eq!(rec.len(), 12);
    let frames: Vec<u64> = rec.iter().map(|x| x["frame"].as_u64().unwrap()).collect();
    assert_eq!(frames, (0..12).collect::<Vec<u64>>());
    assert_eq!(rec[5]["status"], "unreadable");
    assert_eq!(rec[8]["status"], "unreadable");

    // an empty folder, a missing model, a bad option: clear errors naming what is wrong
    std::fs::create_dir_all(r.join("empty")).unwrap();
    let (ok, err) = facetrack(&["--video", "empty", "--model", "sdm.bin", "--out", "x"], r);
    assert!(!ok && err.contains("empty"), "{err}");
    let (ok, err) = facetrack(&["--video", "video", "--model", "nope.bin", "--out", "x"], r);
    assert!(!ok && err.contains("nope.bin"), "{err}");
    std::fs::write(r.join("bad.toml"), "failure_threshold = -2.0\n").unwrap();
    let (ok, err) = facetrack(
        &[
            "--video", "video", "--model", "sdm.bin", "--config", "bad.toml", "--out", "x",
        ],
        r,
    );
    assert!(
        !ok && err.contains("failure_threshold") && err.contains("bad.toml"),
        "{err}"
    );
    assert!(!r.join("x/track.jsonl").exists());

    // an interrupted run (no final track.jsonl) is refused by the evaluator
    std::fs::create_dir_all(r.join("partial/pts")).unwrap();
    std::fs::write(r.join("partial/track.jsonl.partial"), "").unwrap();
    let out = Command::new(env!("CARGO_BIN_EXE_faceeval"))
        .args([
            "track",
            "--dataset",
            "video",
            "--pred",
            "p=partial",
            "--out",
            "e2",
        ])
        .current_dir(r)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success() && err.contains("did not finish"), "{err}");
}
