//! Scoring depth reconstructions against a synthetic video's ground-truth depth (the Table 5.2
//! analogue): depth RMSE in mm over the face region and over the accessories (glasses, hair)
//! separately, for the tracked face model alone, generic DTAM and the face-prior method, all on
//! the same pixels of each cluster's reference frame.

use crate::depth::output::{depth_image, error_image};
use crate::depth::reconstruct::{plan_clusters, prepare, tracked_views, Prepared, TrackedView};
use crate::depth::video::read_frames;
use crate::depth::DepthSpec;
use crate::face3d::FaceModel;
use crate::runtime::track::output::read_track;
use crate::{Error, Result};
use image::RgbImage;
use serde::Serialize;
use std::collections::HashSet;
use std::path::Path;

/// Label values of a facesynth video's `masks/` (synth's `video::labels`).
pub const LABEL_FACE: u8 = 1;
pub const LABEL_GLASSES: u8 = 3;
pub const LABEL_HAIR: u8 = 4;

/// Sum of squared errors and the pixel count of one region.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct SquaredError {
    pub sum_sq: f64,
    pub n: usize,
}

impl SquaredError {
    pub fn add(&mut self, e: f64) {
        self.sum_sq += e * e;
        self.n += 1;
    }
    pub fn merge(&mut self, o: &SquaredError) {
        self.sum_sq += o.sum_sq;
        self.n += o.n;
    }
    pub fn rmse(&self) -> f64 {
        if self.n == 0 {
            f64::NAN
        } else {
            (self.sum_sq / self.n as f64).sqrt()
        }
    }
}

/// One method's errors by region.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct RegionErrors {
    pub face: SquaredError,
    pub glasses: SquaredError,
    pub hair: SquaredError,
}

impl RegionErrors {
    pub fn accessories(&self) -> SquaredError {
        let mut a = self.glasses;
        a.merge(&self.hair);
        a
    }
    pub fn overall(&self) -> SquaredError {
        let mut a = self.accessories();
        a.merge(&self.face);
        a
    }
    pub fn merge(&mut self, o: &RegionErrors) {
        self.face.merge(&o.face);
        self.glasses.merge(&o.glasses);
        self.hair.merge(&o.hair);
    }
}

/// Errors of `est` against `truth` (mm) on the pixels where `scored` holds, by label.
pub fn region_errors(est: &[f32], truth: &[f32], labels: &[u8], scored: &[bool]) -> RegionErrors {
    let mut r = RegionErrors::default();
    for i in 0..truth.len() {
        if !scored[i] {
            continue;
        }
        let e = (est[i] - truth[i]) as f64;
        match labels[i] {
            LABEL_FACE => r.face.add(e),
            LABEL_GLASSES => r.glasses.add(e),
            LABEL_HAIR => r.hair.add(e),
            _ => {}
        }
    }
    r
}

/// `est` times the one factor that makes its median ratio to `truth` over the scored face
/// pixels 1, and that factor. Monocular landmarks fix a face's distance only up to its size
/// (a larger face further away projects almost alike), so a depth map from tracked poses
/// carries the person's size error; scoring after this factor separates it from the method's.
pub fn scale_aligned(est: &[f32], truth: &[f32], labels: &[u8], scored: &[bool]) -> (Vec<f32>, f64) {
    let ratios = (0..truth.len())
        .filter(|&i| scored[i] && labels[i] == LABEL_FACE && est[i] > 0.0)
        .map(|i| truth[i] as f64 / est[i] as f64);
    let s = crate::stats::median(ratios).unwrap_or(1.0);
    (est.iter().map(|&e| (e as f64 * s) as f32).collect(), s)
}

/// The three methods on one cluster.
#[derive(Clone, Debug, Serialize)]
pub struct ClusterScore {
    pub cluster: usize,
    pub reference: String,
    pub measurements: usize,
    pub parallax_deg: f64,
    pub model: RegionErrors,
    pub dtam: RegionErrors,
    pub prior: RegionErrors,
    /// The same after one scale factor per map ([`scale_aligned`]), and the factors.
    pub model_scaled: RegionErrors,
    pub dtam_scaled: RegionErrors,
    pub prior_scaled: RegionErrors,
    pub scales: [f64; 3],
    pub dtam_ms: f64,
    pub prior_ms: f64,
    /// The accumulation of the measurement frames, their pose refinement included.
    pub volume_ms: f64,
    pub alignment: Option<crate::depth::align::AlignmentSummary>,
    /// The measurement frames' relative rotations against the video's true ones; `None` when
    /// the video has no per-frame parameters.
    pub relative_rotation: Option<RelativeRotationErrors>,
}

/// Medians over a cluster's measurement frames of the angle between the relative rotation
/// (reference to measurement) and the true one: as tracked, and as used in the cost volume
/// (refined, or as tracked when the refinement is off or kept the tracked pose).
#[derive(Clone, Copy, Debug, Serialize)]
pub struct RelativeRotationErrors {
    pub tracked_median_deg: f64,
    pub used_median_deg: f64,
}

/// [`RelativeRotationErrors`] of a cluster, from the video's `frame_NNNNN.json` parameters.
pub fn relative_rotation_errors(
    video: &Path,
    views: &[TrackedView],
    prep: &Prepared,
) -> Result<RelativeRotationErrors> {
    use nalgebra::{Matrix3, Rotation3, Vector3};
    let truth = |i: usize| -> Result<Matrix3<f64>> {
        Ok(crate::eval::dense::true_frame(video, &views[i].name)?
            .pose
            .rotation)
    };
    let tracked = |i: usize| -> Matrix3<f64> { views[i].pose.rotation.matrix().cast::<f64>() };
    let angle = |m: Matrix3<f64>| ((m.trace() - 1.0) * 0.5).clamp(-1.0, 1.0).acos().to_degrees();
    let r = prep.plan.reference;
    let (true_ref, tracked_ref) = (truth(r)?, tracked(r));
    let mut before = Vec::new();
    let mut after = Vec::new();
    for (k, &m) in prep.plan.measurements.iter().enumerate() {
        let true_rel = truth(m)? * true_ref.transpose();
        let tracked_rel = tracked(m) * tracked_ref.transpose();
        let correction = prep.alignments.get(k).map_or(Matrix3::identity(), |a| {
            let w = a.correction_axis_angle;
            Rotation3::from_scaled_axis(Vector3::new(w[0], w[1], w[2])).into_inner()
        });
        before.push(angle(tracked_rel * true_rel.transpose()));
        after.push(angle(correction * tracked_rel * true_rel.transpose()));
    }
    let median = |v: Vec<f64>| crate::stats::median(v).unwrap_or(f64::NAN);
    Ok(RelativeRotationErrors {
        tracked_median_deg: median(before),
        used_median_deg: median(after),
    })
}

/// A video's clusters and their sums.
#[derive(Clone, Debug, Serialize)]
pub struct VideoScore {
    pub clusters: Vec<ClusterScore>,
    pub n_clusters: usize,
    pub tracked_frames: usize,
    pub model: RegionErrors,
    pub dtam: RegionErrors,
    pub prior: RegionErrors,
    pub model_scaled: RegionErrors,
    pub dtam_scaled: RegionErrors,
    pub prior_scaled: RegionErrors,
}

/// Panels of the first cluster: depth (truth, model, DTAM, prior) and errors.
pub struct VideoPanels {
    pub depth: RgbImage,
    pub errors: RgbImage,
}

fn read_u16(path: &Path) -> Result<Vec<f32>> {
    Ok(crate::depth::output::read_depth_png16(path)?.2)
}

fn read_labels(path: &Path) -> Result<Vec<u8>> {
    let img = image::open(path).map_err(|e| Error::Image {
        path: path.to_path_buf(),
        msg: e.to_string(),
    })?;
    Ok(img.to_luma8().into_raw())
}

fn crop(img: &[f32], p: &Prepared) -> Vec<f32> {
    let fw = p.frame_size[0];
    let mut out = Vec::with_capacity(p.size[0] * p.size[1]);
    for y in 0..p.size[1] {
        for x in 0..p.size[0] {
            out.push(img[(y + p.origin[1]) * fw + x + p.origin[0]]);
        }
    }
    out
}

fn side_by_side(panels: &[RgbImage]) -> RgbImage {
    let w: u32 = panels.iter().map(|p| p.width()).sum::<u32>() + 4 * (panels.len() as u32 - 1);
    let h = panels.iter().map(|p| p.height()).max().unwrap_or(0);
    let mut out = RgbImage::from_pixel(w, h, image::Rgb([255, 255, 255]));
    let mut x0 = 0;
    for p in panels {
        image::imageops::overlay(&mut out, p, x0 as i64, 0);
        x0 += p.width() + 4;
    }
    out
}

/// Scores the `max_clusters` largest clusters of a tracked synthetic video. `spec` is the
/// face-prior configuration; DTAM runs with the same settings in DTAM mode.
pub fn score_video(
    video: &Path,
    track_dir: &Path,
    model: &FaceModel,
    spec: &DepthSpec,
    max_clusters: usize,
) -> Result<(VideoScore, Option<VideoPanels>)> {
    let records = read_track(&track_dir.join("track.jsonl"))?;
    let size = crate::io::video::open_video(video)?.size();
    let views: Vec<TrackedView> = tracked_views(&records, size.0, size.1);
    let plans = plan_clusters(&views, model, &spec.params.cluster)?;
    let mut chosen = plans.plans.clone();
    chosen.sort_by(|a, b| {
        b.frames
            .len()
            .cmp(&a.frames.len())
            .then(a.cluster.cmp(&b.cluster))
    });
    chosen.truncate(max_clusters);
    let wanted: HashSet<usize> = chosen
        .iter()
        .flat_map(|p| std::iter::once(p.reference).chain(p.measurements.iter().copied()))
        .map(|i| views[i].frame)
        .collect();
    let (luma, _, _) = read_frames(video, &wanted)?;
    let dtam_spec = spec.params.dtam().check()?;
    let mut clusters = Vec::new();
    let mut panels = None;
    let (mut tm, mut td, mut tp) = (
        RegionErrors::default(),
        RegionErrors::default(),
        RegionErrors::default(),
    );
    let mut scaled_totals = [
        RegionErrors::default(),
        RegionErrors::default(),
        RegionErrors::default(),
    ];
    for plan in &chosen {
        let t0 = std::time::Instant::now();
        let prep = prepare(plan, &views, &luma, model, spec)?;
        let volume_ms = t0.elapsed().as_secs_f64() * 1e3;
        let name = &views[plan.reference].name;
        let truth = read_u16(&video.join("depth").join(format!("{name}.png")))?;
        let labels = read_labels(&video.join("masks").join(format!("{name}.png")))?;
        if truth.len() != prep.frame_size[0] * prep.frame_size[1] || labels.len() != truth.len() {
            return Err(Error::Dimension {
                context: format!("{}: ground-truth depth / mask of {name}", video.display()),
                expected: prep.frame_size[0] * prep.frame_size[1],
                got: truth.len().min(labels.len()),
            });
        }
        let t1 = std::time::Instant::now();
        let prior_d = prep.solve(spec)?.d;
        let prior_ms = t1.elapsed().as_secs_f64() * 1e3;
        let t2 = std::time::Instant::now();
        let dtam_d = prep.solve(&dtam_spec)?.d;
        let dtam_ms = t2.elapsed().as_secs_f64() * 1e3;
        let model_mm = prep.model_only_mm();
        let prior_mm = prep.depth_mm(&prior_d);
        let dtam_mm = prep.depth_mm(&dtam_d);
        // The same pixels for every method: in the domain, on the head (truth), filled by all.
        let scored: Vec<bool> = (0..truth.len())
            .map(|i| truth[i] > 0.0 && model_mm[i] > 0.0 && prior_mm[i] > 0.0 && dtam_mm[i] > 0.0)
            .collect();
        let (m, d, p) = (
            region_errors(&model_mm, &truth, &labels, &scored),
            region_errors(&dtam_mm, &truth, &labels, &scored),
            region_errors(&prior_mm, &truth, &labels, &scored),
        );
        tm.merge(&m);
        td.merge(&d);
        tp.merge(&p);
        let mut scales = [1.0; 3];
        let mut scaled = [
            RegionErrors::default(),
            RegionErrors::default(),
            RegionErrors::default(),
        ];
        for (k, est) in [&model_mm, &dtam_mm, &prior_mm].into_iter().enumerate() {
            let (aligned, s) = scale_aligned(est, &truth, &labels, &scored);
            scales[k] = s;
            scaled[k] = region_errors(&aligned, &truth, &labels, &scored);
            scaled_totals[k].merge(&scaled[k]);
        }
        if panels.is_none() {
            let (w, h) = (prep.size[0], prep.size[1]);
            let (near, far) = (prep.range.near, prep.range.far);
            let sc = {
                let s: Vec<f32> = scored.iter().map(|&b| b as u8 as f32).collect();
                crop(&s, &prep)
                    .into_iter()
                    .map(|v| v > 0.0)
                    .collect::<Vec<bool>>()
            };
            let t = crop(&truth, &prep);
            let maps = [&truth, &model_mm, &dtam_mm, &prior_mm].map(|m| crop(m, &prep));
            panels = Some(VideoPanels {
                depth: side_by_side(&maps.clone().map(|m| depth_image(&m, w, h, near, far))),
                errors: side_by_side(
                    &maps[1..]
                        .iter()
                        .map(|m| error_image(m, &t, &sc, w, h, 20.0))
                        .collect::<Vec<_>>(),
                ),
            });
        }
        clusters.push(ClusterScore {
            cluster: plan.cluster,
            reference: name.clone(),
            measurements: plan.measurements.len(),
            parallax_deg: plan.max_parallax_deg,
            model: m,
            dtam: d,
            prior: p,
            model_scaled: scaled[0],
            dtam_scaled: scaled[1],
            prior_scaled: scaled[2],
            scales,
            dtam_ms,
            prior_ms,
            volume_ms,
            alignment: crate::depth::align::AlignmentSummary::of(&prep.alignments),
            relative_rotation: relative_rotation_errors(video, &views, &prep).ok(),
        });
    }
    Ok((
        VideoScore {
            clusters,
            n_clusters: plans.n_clusters,
            tracked_frames: views.len(),
            model: tm,
            dtam: td,
            prior: tp,
            model_scaled: scaled_totals[0],
            dtam_scaled: scaled_totals[1],
            prior_scaled: scaled_totals[2],
        },
        panels,
    ))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn region_errors_split_by_label_and_pool() {
        let est = [10.0, 12.0, 0.0, 5.0, 7.0];
        let truth = [11.0, 10.0, 3.0, 5.0, 4.0];
        let labels = [LABEL_FACE, LABEL_FACE, LABEL_HAIR, LABEL_GLASSES, 0];
        let scored = [true, true, true, true, true];
        let r = region_errors(&est, &truth, &labels, &scored);
        assert_eq!(r.face.n, 2);
        assert!((r.face.rmse() - (2.5f64).sqrt()).abs() < 1e-12);
        assert_eq!(r.accessories().n, 2);
        assert!((r.accessories().rmse() - (4.5f64).sqrt()).abs() < 1e-12);
        assert_eq!(r.overall().n, 4);
    }

    #[test]
    fn scale_alignment_removes_one_size_factor_and_only_that() {
        let truth = [600.0f32, 610.0, 620.0, 630.0, 900.0];
        let labels = [LABEL_FACE, LABEL_FACE, LABEL_FACE, LABEL_FACE, LABEL_HAIR];
        let scored = [true, true, true, true, true];
        // A map 20 % short everywhere plus a bump on one pixel: the factor is 1 / 0.8 from the
        // median, and only the bump is left.
        let mut est: Vec<f32> = truth.iter().map(|t| 0.8 * t).collect();
        est[3] += 8.0;
        let (aligned, s) = scale_aligned(&est, &truth, &labels, &scored);
        assert!((s - 1.25).abs() < 1e-6, "{s}");
        for i in [0, 1, 2, 4] {
            assert!((aligned[i] - truth[i]).abs() < 1e-3, "{i}: {}", aligned[i]);
        }
        assert!((aligned[3] - truth[3] - 10.0).abs() < 1e-3);
        // Pixels off the face do not vote.
        let (_, s) = scale_aligned(&[1.0, 1.0, 1.0, 1.0, 1.0], &truth, &[0; 5], &scored);
        assert_eq!(s, 1.0);
    }
}
