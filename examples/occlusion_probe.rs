//! The ceiling of the occlusion test on a synthetic video: every frame tracked by one
//! `track_frame` call started at the true parameters, against the true texture (the median of
//! the hand-free frames lifted with the true parameters), so what remains is the test's own
//! error, not the track's. Prints, per label of `masks/` (face, hand, glasses, hair), the
//! quantiles of two per-vertex cues (the point residual |T_i s + b - F(x_i)| and the window
//! difference after the flow), the precision / recall of a threshold on each, and of the
//! tracker's own flags (`docs/dense.md`, "Occlusion").
//!
//!   cargo run --release --example occlusion_probe -- data/videos/track-video-1
//!
//! Environment: `PROBE_REGION=th,blur,open,close[,inner[,keep]]` sets the region rule (and
//! the inner solves); `PROBE_ONLY_REGION=1` turns the flow and window rules off;
//! `PROBE_TRUE=1` takes the point residual at the true parameters instead of the solved ones;
//! `PROBE_GRID=1` also scores a grid of region settings on the residual image of the solved
//! parameters; `PROBE_DUMP=frame_00135,...` writes those frames' residual and flag images to
//! out/occlusion-probe/ (flags: 110 hit, 255 false alarm, 60 miss, 25 kept).

use anyhow::{bail, Context, Result};
use facecap::eval::dense::{frame_names, true_frame, true_texture};
use facecap::runtime::dense::image::{GradientFrame, GrayF32};
use facecap::runtime::dense::photometric::FrameParams;
use facecap::runtime::dense::{DenseParams, DenseTracker};
use std::path::PathBuf;

/// One frame of the probe: hand event, residual image, per visible vertex (pixel, label).
type ProbeFrame = (bool, image::GrayImage, Vec<([f32; 2], u8)>);

fn main() -> Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let Some(video) = args.first() else {
        bail!("usage: occlusion_probe VIDEO");
    };
    let video = PathBuf::from(video);
    let model = facecap_synth::morphable::face_model_for(None, &video)?;
    let mut params = DenseParams::default();
    params.occlusion.enabled = true;
    params.occlusion.patch_excess = 0.0;
    if let Ok(r) = std::env::var("PROBE_REGION") {
        let v: Vec<f64> = r
            .split(',')
            .map(|x| x.trim().parse::<f64>())
            .collect::<Result<_, _>>()
            .with_context(|| format!("PROBE_REGION={r}: th,blur,open,close[,inner[,keep]]"))?;
        if v.len() < 4 {
            bail!("PROBE_REGION={r}: th,blur,open,close[,inner[,keep]]");
        }
        params.occlusion.region_threshold = v[0];
        params.occlusion.region_blur = v[1] as u32;
        params.occlusion.region_open = v[2] as u8;
        params.occlusion.region_close = v[3] as u8;
        if let Some(&k) = v.get(5) {
            params.occlusion.region_keep = k;
        }
        if let Some(&it) = v.get(4) {
            params.occlusion.inner_iterations = it as usize;
            params.occlusion.flow_threshold = 0.0;
        }
    }
    if std::env::var("PROBE_ONLY_REGION").is_ok() {
        params.occlusion.max_forward_backward = 1e9;
        params.occlusion.max_flow = 1e9;
        params.occlusion.max_patch_difference = 1e9;
    }
    let spec = params.check()?;
    let names = frame_names(&video)?;
    let truth = true_texture(&model, &video, &names, 5, &spec)?;
    let first = true_frame(&video, &names[0])?;
    let tracker = DenseTracker::new(&model, &first.identity, first.camera, spec.clone());
    let verts = tracker.vertex_data_for(&truth);
    let dump_dir = PathBuf::from("out/occlusion-probe");
    if std::env::var("PROBE_DUMP").is_ok() {
        std::fs::create_dir_all(&dump_dir)?;
    }
    // (label, hand frame, point residual, window difference)
    let mut rows: Vec<(u8, bool, f32, f32)> = Vec::new();
    // The tracker's own flags: [hand frames, all frames] x [tp, fp, fn].
    let mut own = [[0usize; 3]; 2];
    let mut frames: Vec<ProbeFrame> = Vec::new();
    for name in &names {
        let t = true_frame(&video, name)?;
        let mask_path = video.join("masks").join(format!("{name}.png"));
        if !mask_path.is_file() {
            continue;
        }
        let mask = image::open(&mask_path)?.into_luma8();
        let img = image::open(video.join(format!("{name}.png")))?.into_luma8();
        let frame = GradientFrame::new(&img);
        let gray = GrayF32::from_gray(&img);
        let p = FrameParams::new(t.pose, t.expression);
        let f = tracker.track_frame(&frame, None, &truth, &verts, &p, &p, 0.0, None);
        let fp0 = f.params.clone().context("track_frame returned no parameters")?;
        let (rend, _) = tracker.render_frame(&truth, &fp0, img.width() as usize, img.height() as usize);
        let mut resid = image::GrayImage::new(img.width(), img.height());
        for (k, px) in resid.pixels_mut().enumerate() {
            let r = rend.data[k];
            if r.is_finite() {
                px[0] = (r - gray.data[k]).abs().min(255.0) as u8;
            }
        }
        if let Ok(dump) = std::env::var("PROBE_DUMP") {
            if dump.split(',').any(|d| d == name) {
                let vis = imageproc::map::map_subpixels(&resid, |v: u8| v.saturating_mul(4));
                vis.save(dump_dir.join(format!("resid_{name}.png")))?;
            }
        }
        let mut vis_v = image::GrayImage::new(img.width(), img.height());
        let mut vv = Vec::new();
        for (i, v) in verts.iter().enumerate() {
            if !f.visible[i] {
                continue;
            }
            let Some(v) = v else { continue };
            let q = f.pixels[i];
            let (x, y) = (q[0].round() as i64, q[1].round() as i64);
            if x < 0 || y < 0 || x >= mask.width() as i64 || y >= mask.height() as i64 {
                continue;
            }
            let label = mask.get_pixel(x as u32, y as u32)[0];
            if label == 0 {
                continue;
            }
            let fp = if std::env::var("PROBE_TRUE").is_ok() {
                &p
            } else {
                &fp0
            };
            let n = fp.pose.rotation * nalgebra::Vector3::from(v.normal);
            let pred = v.texture * fp.shading([n.x, n.y, n.z]) + fp.bias;
            let r = gray
                .sample(q[0], q[1])
                .map(|s| (s as f64 - pred).abs() as f32)
                .unwrap_or(f32::NAN);
            rows.push((label, t.hand, r, f.patch_difference[i]));
            for (k, on) in [(0usize, t.hand), (1, true)] {
                match (on, label >= 2, f.occluded[i]) {
                    (true, true, true) => own[k][0] += 1,
                    (true, false, true) => own[k][1] += 1,
                    (true, true, false) => own[k][2] += 1,
                    _ => {}
                }
            }
            vv.push((q, label));
            vis_v.put_pixel(
                x as u32,
                y as u32,
                image::Luma([match (label >= 2, f.occluded[i]) {
                    (true, true) => 110u8,
                    (false, true) => 255,
                    (true, false) => 60,
                    (false, false) => 25,
                }]),
            );
        }
        if let Ok(dump) = std::env::var("PROBE_DUMP") {
            if dump.split(',').any(|d| d == name) {
                vis_v.save(dump_dir.join(format!("flags_{name}.png")))?;
            }
        }
        frames.push((t.hand, resid, vv));
    }
    let pr = |c: [usize; 3]| {
        (
            c[0] as f64 / (c[0] + c[1]).max(1) as f64,
            c[0] as f64 / (c[0] + c[2]).max(1) as f64,
        )
    };
    println!(
        "tracker's own flags: hand P/R {:.3}/{:.3}  all P/R {:.3}/{:.3}",
        pr(own[0]).0,
        pr(own[0]).1,
        pr(own[1]).0,
        pr(own[1]).1
    );
    if std::env::var("PROBE_GRID").is_err() {
        return Ok(());
    }
    use imageproc::distance_transform::Norm;
    let grid: Vec<(u32, u8, u8, u8)> = {
        let mut g = Vec::new();
        for b in [1u32, 2, 3] {
            for th in [6u8, 8, 10, 12, 16] {
                for ko in [0u8, 2, 3] {
                    for kc in [0u8, 3, 6] {
                        g.push((b, th, ko, kc));
                    }
                }
            }
        }
        g
    };
    for (b, th, ko, kc) in grid {
        let mut c = [[0usize; 3]; 2];
        for (hand, resid, vv) in &frames {
            let blurred = imageproc::filter::box_filter(resid, b, b);
            let mut m = imageproc::map::map_subpixels(&blurred, |v: u8| if v > th { 255u8 } else { 0 });
            if ko > 0 {
                m = imageproc::morphology::open(&m, Norm::LInf, ko);
            }
            if kc > 0 {
                m = imageproc::morphology::close(&m, Norm::LInf, kc);
            }
            for &(q, label) in vv {
                let flag = m.get_pixel(q[0].round() as u32, q[1].round() as u32)[0] > 0;
                let occ = label >= 2;
                for (s, on) in [(0usize, *hand), (1, true)] {
                    if !on {
                        continue;
                    }
                    match (occ, flag) {
                        (true, true) => c[s][0] += 1,
                        (false, true) => c[s][1] += 1,
                        (true, false) => c[s][2] += 1,
                        _ => {}
                    }
                }
            }
        }
        let (hp, hr) = pr(c[0]);
        let (ap, ar) = pr(c[1]);
        println!(
            "region blur {b} th {th} open {ko} close {kc}: hand P/R {hp:.3}/{hr:.3}  all P/R {ap:.3}/{ar:.3}"
        );
    }
    for (set, hand_only) in [("hand frames", true), ("all frames", false)] {
        let sel: Vec<_> = rows.iter().filter(|r| !hand_only || r.1).collect();
        println!("== {set}: {} visible vertex samples", sel.len());
        for label in 1..=5u8 {
            let n = sel.iter().filter(|r| r.0 == label).count();
            if n == 0 {
                continue;
            }
            let mut res: Vec<f32> = sel
                .iter()
                .filter(|r| r.0 == label)
                .map(|r| r.2)
                .filter(|v| v.is_finite())
                .collect();
            let mut win: Vec<f32> = sel
                .iter()
                .filter(|r| r.0 == label)
                .map(|r| r.3)
                .filter(|v| v.is_finite())
                .collect();
            res.sort_by(f32::total_cmp);
            win.sort_by(f32::total_cmp);
            let q = |v: &[f32], p: f64| {
                v.get(((v.len() as f64 - 1.0) * p) as usize)
                    .copied()
                    .unwrap_or(f32::NAN)
            };
            println!(
                "label {label}: {n} samples; point residual p10/50/90 {:.1}/{:.1}/{:.1}; window p10/50/90 {:.1}/{:.1}/{:.1}",
                q(&res, 0.1),
                q(&res, 0.5),
                q(&res, 0.9),
                q(&win, 0.1),
                q(&win, 0.5),
                q(&win, 0.9)
            );
        }
        for (cue, idx) in [("point", 2usize), ("window", 3)] {
            for th in [4.0f32, 6.0, 8.0, 10.0, 14.0, 20.0, 30.0] {
                let (mut tp, mut fp, mut fnn) = (0usize, 0usize, 0usize);
                for r in &sel {
                    let v = if idx == 2 { r.2 } else { r.3 };
                    let flag = v.is_finite() && v > th;
                    let occ = r.0 >= 2;
                    match (occ, flag) {
                        (true, true) => tp += 1,
                        (false, true) => fp += 1,
                        (true, false) => fnn += 1,
                        _ => {}
                    }
                }
                println!(
                    "{cue} > {th}: precision {:.3} recall {:.3}",
                    tp as f64 / (tp + fp).max(1) as f64,
                    tp as f64 / (tp + fnn).max(1) as f64
                );
            }
        }
    }
    Ok(())
}
