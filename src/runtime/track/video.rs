//! A whole video through the tracker: frames from a [`FrameSource`], outputs through a
//! [`TrackWriter`], progress on stderr. What the `facetrack` binary calls.

use super::output::{FrameRecord, OutputOptions, TrackWriter};
use super::tracker::{FrameStatus, TrackedFrame, Tracker};
use crate::io::video::{Frame, FrameSource};
use crate::stats::median;
use crate::Result;
use serde::Serialize;
use std::collections::HashMap;
use std::path::Path;
use std::time::Instant;

use crate::runtime::dense::video::{refine_frames, write_dense_outputs, DenseSummary};
use crate::runtime::dense::DenseSpec;

/// Counts and timings of a tracked video.
#[derive(Clone, Debug, Default, Serialize)]
pub struct TrackSummary {
    pub frames: usize,
    pub detected: usize,
    pub tracked: usize,
    pub redetected: usize,
    pub lost: usize,
    pub blurry: usize,
    pub unreadable: usize,
    /// Frames that could not be read or had the wrong size: `(frame, message)`.
    pub skipped: Vec<(usize, String)>,
    pub identity_versions: u32,
    pub identity_frozen: bool,
    pub final_focal: f64,
    /// Medians over the frames, milliseconds.
    pub median_decode_ms: f64,
    pub median_track_ms: f64,
    pub median_tracked_frame_ms: f64,
    pub median_detection_frame_ms: f64,
    pub adapt_total_ms: f64,
    pub wall_s: f64,
    /// The dense stage (`facetrack --dense`), when it ran.
    pub dense: Option<DenseSummary>,
}

/// Tracks every frame of `source` into `out`; unreadable frames and frames of another size are
/// recorded, reported and skipped, and tracking goes on.
pub fn track_video(
    source: &mut dyn FrameSource,
    tracker: &mut Tracker,
    out: &Path,
    options: OutputOptions,
    max_frames: Option<usize>,
) -> Result<(TrackSummary, Vec<FrameRecord>)> {
    track_video_with(source, tracker, out, options, max_frames, None)
}

/// [`track_video`], with the dense stage (`runtime::dense`, Algorithms 2-3) run over the
/// tracked frames before they are written when `dense` is given: the frames are held until the
/// video ends, and their pose, expression and landmarks are the dense results.
pub fn track_video_with(
    source: &mut dyn FrameSource,
    tracker: &mut Tracker,
    out: &Path,
    options: OutputOptions,
    max_frames: Option<usize>,
    dense: Option<&DenseSpec>,
) -> Result<(TrackSummary, Vec<FrameRecord>)> {
    let mut held: Vec<TrackedFrame> = Vec::new();
    let mut grays: HashMap<usize, image::GrayImage> = HashMap::new();
    let started = Instant::now();
    let mut writer = TrackWriter::create(out, options)?;
    let bar = crate::progress::bar(
        source
            .len_hint()
            .map_or(0, |n| max_frames.map_or(n, |m| m.min(n))) as u64,
        "tracking frames",
    );
    let mut summary = TrackSummary::default();
    let mut names: HashMap<usize, (String, Option<image::RgbImage>)> = HashMap::new();
    let mut decode_ms = Vec::new();
    let keep_images = writer.wants_images();
    let write_final = |frames: Vec<TrackedFrame>,
                       names: &mut HashMap<usize, (String, Option<image::RgbImage>)>,
                       writer: &mut TrackWriter,
                       tracker: &Tracker,
                       summary: &mut TrackSummary|
     -> Result<()> {
        for f in frames {
            let (name, image) = names
                .remove(&f.index)
                .unwrap_or_else(|| (format!("frame_{:05}", f.index), None));
            match f.status {
                FrameStatus::Detected => summary.detected += 1,
                FrameStatus::Tracked => summary.tracked += 1,
                FrameStatus::Redetected => summary.redetected += 1,
                FrameStatus::Lost => summary.lost += 1,
            }
            summary.blurry += f.blurry as usize;
            writer.write_frame(&f, &name, tracker.fitter(), image.as_ref())?;
        }
        Ok(())
    };
    loop {
        if max_frames.is_some_and(|m| summary.frames >= m) {
            break;
        }
        let t0 = Instant::now();
        let Some(next) = source.next_frame() else { break };
        summary.frames += 1;
        let Frame {
            name, image, gray, ..
        } = match next {
            Ok(f) => f,
            Err(e) => {
                let i = tracker.skip_frame();
                let msg = e.to_string();
                eprintln!("facetrack: frame {i} skipped: {msg}");
                writer.write_unreadable(i, &format!("frame_{i:05}"), &msg)?;
                summary.unreadable += 1;
                summary.skipped.push((i, msg));
                bar.inc(1);
                continue;
            }
        };
        decode_ms.push(t0.elapsed().as_secs_f64() * 1e3);
        names.insert(tracker.next_index(), (name.clone(), keep_images.then_some(image)));
        if dense.is_some() {
            grays.insert(tracker.next_index(), gray.clone());
        }
        match tracker.push(&gray) {
            Ok(done) if dense.is_some() => held.extend(done),
            Ok(done) => write_final(done, &mut names, &mut writer, tracker, &mut summary)?,
            Err(e) => {
                let i = tracker.next_index() - 1;
                names.remove(&i);
                let msg = e.to_string();
                eprintln!("facetrack: frame {i} ({name}) skipped: {msg}");
                writer.write_unreadable(i, &name, &msg)?;
                summary.unreadable += 1;
                summary.skipped.push((i, msg));
            }
        }
        bar.inc(1);
    }
    let done = tracker.finish()?;
    if let Some(spec) = dense {
        held.extend(done);
        bar.finish_and_clear();
        let (results, texture, dense_summary) = refine_frames(&mut held, &grays, tracker.fitter(), spec)?;
        let frame_names: Vec<String> = held
            .iter()
            .map(|f| {
                names
                    .get(&f.index)
                    .map_or_else(|| format!("frame_{:05}", f.index), |n| n.0.clone())
            })
            .collect();
        let size = grays.values().next().map_or((0, 0), |g| g.dimensions());
        write_dense_outputs(out, &frame_names, &results, &texture, &dense_summary, size)?;
        summary.dense = Some(dense_summary);
        write_final(
            std::mem::take(&mut held),
            &mut names,
            &mut writer,
            tracker,
            &mut summary,
        )?;
    } else {
        write_final(done, &mut names, &mut writer, tracker, &mut summary)?;
    }
    bar.finish_and_clear();
    summary.identity_versions = tracker.adaptation_events().len() as u32;
    summary.identity_frozen = tracker.identity_frozen();
    summary.final_focal = tracker.camera().fx;
    summary.median_decode_ms = median(decode_ms).unwrap_or(f64::NAN);
    summary.adapt_total_ms = tracker.adaptation_events().iter().map(|e| e.millis).sum();
    summary.wall_s = started.elapsed().as_secs_f64();
    let records_view: Vec<&FrameRecord> = writer
        .records()
        .iter()
        .filter(|r| r.status != "unreadable")
        .collect();
    summary.median_track_ms = median(
        records_view
            .iter()
            .map(|r| r.timings.total_ms - r.timings.adapt_ms),
    )
    .unwrap_or(f64::NAN);
    summary.median_tracked_frame_ms = median(
        records_view
            .iter()
            .filter(|r| r.status == "tracked")
            .map(|r| r.timings.total_ms - r.timings.adapt_ms),
    )
    .unwrap_or(f64::NAN);
    summary.median_detection_frame_ms = median(
        records_view
            .iter()
            .filter(|r| r.status != "tracked")
            .map(|r| r.timings.total_ms - r.timings.adapt_ms),
    )
    .unwrap_or(f64::NAN);
    let value = serde_json::to_value(&summary).unwrap_or(serde_json::Value::Null);
    let events = tracker.adaptation_events().to_vec();
    let records = writer.finish(&events, value)?;
    Ok((summary, records))
}
