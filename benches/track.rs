//! Tracking speed at 640x360 on one core (`cargo bench --bench track`): frame-to-frame tracking
//! (landmark model from the previous shape + warm-started 3D fit) against per-frame detection +
//! cold fit from the ground-truth boxes, in the same run; decoding timed apart, and the
//! detection-path frames and the online adaptation reported separately.
//!
//! Needs a rendered benchmark video and the tracking model:
//!   bash scripts/make-benchmark-videos.sh track-video-1
//!   target/release/facesynth dataset --config configs/synth-track.toml --out data/synth-track
//!   target/release/facetrain gsdm --config configs/gsdm-sc-track.toml
//! `FACECAP_TRACK_VIDEO` and `FACECAP_TRACK_MODEL` point elsewhere; `FACECAP_TRACK_FRAMES`
//! (default 120) and `FACECAP_TRACK_ROUNDS` (default 5) size the run.

use facecap::fit::{FitParams, LandmarkFitter};
use facecap::io::dataset::{Dataset, DatasetOptions};
use facecap::io::video::{open_video, Frame};
use facecap::runtime::any::AnyDetector;
use facecap::runtime::track::{FrameStatus, GivenBoxes, TrackMode, TrackParams, Tracker};
use std::path::PathBuf;
use std::time::Instant;

fn env_or(key: &str, default: &str) -> String {
    std::env::var(key).unwrap_or_else(|_| default.to_string())
}

fn median(mut v: Vec<f64>) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn main() -> anyhow::Result<()> {
    rayon::ThreadPoolBuilder::new().num_threads(1).build_global()?;
    let video = PathBuf::from(env_or("FACECAP_TRACK_VIDEO", "data/videos/track-video-1"));
    let model = PathBuf::from(env_or("FACECAP_TRACK_MODEL", "models/gsdm-sc-track.bin"));
    let n: usize = env_or("FACECAP_TRACK_FRAMES", "120").parse()?;
    let rounds: usize = env_or("FACECAP_TRACK_ROUNDS", "5").parse()?;
    anyhow::ensure!(
        video.is_dir(),
        "{}: render it first (see the header of benches/track.rs)",
        video.display()
    );
    anyhow::ensure!(
        model.is_file(),
        "{}: train it first (see the header of benches/track.rs)",
        model.display()
    );

    let mut source = open_video(&video)?;
    let mut frames: Vec<Frame> = Vec::new();
    let mut decode = Vec::new();
    while frames.len() < n {
        let t = Instant::now();
        let Some(f) = source.next_frame() else { break };
        decode.push(t.elapsed().as_secs_f64() * 1e3);
        frames.push(f?);
    }
    let (w, h) = source.size();
    let ds = Dataset::open(&video, &DatasetOptions::new())?;
    let mut boxes = std::collections::HashMap::new();
    for s in &ds.samples {
        boxes.insert(
            s.image_path.file_stem().unwrap().to_string_lossy().into_owned(),
            s.bbox,
        );
    }
    let given: Vec<Option<facecap::BBox>> = frames.iter().map(|f| boxes.get(&f.name).copied()).collect();
    let face = facecap_synth::morphable::face_model(50, 25, 7)?;

    let run = |mode: TrackMode, adapt: bool| -> anyhow::Result<(Vec<f64>, Vec<f64>, f64)> {
        let mut p = TrackParams {
            mode,
            ..TrackParams::default()
        };
        p.adapt.enabled = adapt;
        let tracker_fitter = LandmarkFitter::new(face.clone(), &FitParams::default())?;
        let mut tracker = Tracker::new(
            AnyDetector::load(&model)?,
            tracker_fitter,
            Some(Box::new(GivenBoxes(given.clone()))),
            p.check()?,
            w,
            h,
        )?;
        let (mut tracked, mut detection) = (Vec::new(), Vec::new());
        let mut adapt_ms = 0.0;
        for f in &frames {
            for t in tracker.push(&f.gray)? {
                let ms = t.timings.total_ms - t.timings.adapt_ms;
                adapt_ms += t.timings.adapt_ms;
                match t.status {
                    FrameStatus::Tracked => tracked.push(ms),
                    FrameStatus::Lost => {}
                    _ => detection.push(ms),
                }
            }
        }
        for t in tracker.finish()? {
            let ms = t.timings.total_ms - t.timings.adapt_ms;
            adapt_ms += t.timings.adapt_ms;
            match t.status {
                FrameStatus::Tracked => tracked.push(ms),
                FrameStatus::Lost => {}
                _ => detection.push(ms),
            }
        }
        Ok((tracked, detection, adapt_ms))
    };
    let mut rows = Vec::new();
    for round in 0..rounds {
        // interleaved, so load on the shared machine hits both alike
        let (tr, det, _) = run(TrackMode::Track, false)?;
        let (_, per, _) = run(TrackMode::PerFrame, false)?;
        let (_, _, adapt) = run(TrackMode::Track, true)?;
        eprintln!(
            "round {round}: tracked {:.3} ms ({} frames), detection path {:.3} ms ({}), per-frame {:.3} ms ({}), adaptation {:.0} ms in all",
            median(tr.clone()),
            tr.len(),
            median(det.clone()),
            det.len(),
            median(per.clone()),
            per.len(),
            adapt
        );
        rows.push((median(tr), median(det), median(per), adapt));
    }
    let col = |k: usize| median(rows.iter().map(|r| [r.0, r.1, r.2, r.3][k]).collect());
    let tracked = col(0);
    println!(
        "video {} ({}x{}, {} frames), model {}, one thread, {} rounds (medians of round medians)",
        video.display(),
        w,
        h,
        frames.len(),
        model.display(),
        rounds
    );
    println!("decode (png -> rgb + gray): {:.3} ms per frame", median(decode));
    println!(
        "tracking, per tracked frame: {:.3} ms = {:.0} frames/s",
        tracked,
        1e3 / tracked
    );
    println!("tracking, detection-path frames: {:.3} ms", col(1));
    println!(
        "per-frame detection + cold fit: {:.3} ms = {:.0} frames/s",
        col(2),
        1e3 / col(2)
    );
    println!("online adaptation (identity), whole run: {:.0} ms", col(3));
    Ok(())
}
