//! The frame-to-frame tracker: landmark model from the previous frame's shape, warm-started 3D
//! fit, failure and blur checks, re-detection, online user adaptation and temporal smoothing
//! (Algorithm 1, Sec. 4.2.2, 5.2.1).

use super::adapt::{AdaptEvent, UserAdaptation};
use super::params::{LandmarkOutput, SmoothingMode, TrackBox, TrackMode, TrackSpec};
use super::quality::{failure_score, inside_share, laplacian_std};
use super::smooth::{smooth_at, window};
use crate::fit::core::PersonBlendshapes;
use crate::fit::{FitResult, LandmarkFitter, PinholeCamera, Rigid};
use crate::runtime::any::AnyDetector;
use crate::runtime::face_detect::iou;
use crate::stats::median;
use crate::{BBox, Error, Result, Shape};
use image::GrayImage;
use serde::Serialize;
use std::collections::VecDeque;
use std::time::Instant;

/// Where face boxes come from when there is no track: a face detector (its boxes already
/// mapped to the landmark model's box convention) or given boxes.
pub trait FaceFinder {
    /// Candidate boxes for frame `index`, best first.
    fn find(&mut self, image: &GrayImage, index: usize) -> Result<Vec<BBox>>;
}

/// Boxes known per frame (a dataset's, say): the per-frame detection baseline.
pub struct GivenBoxes(pub Vec<Option<BBox>>);

impl FaceFinder for GivenBoxes {
    fn find(&mut self, _image: &GrayImage, index: usize) -> Result<Vec<BBox>> {
        Ok(self.0.get(index).copied().flatten().into_iter().collect())
    }
}

/// How a frame's face was found.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum FrameStatus {
    /// From a face box, with no earlier track.
    Detected,
    /// From the previous frame's shape.
    Tracked,
    /// From a face box (or the last good box) after the track was lost or failed.
    Redetected,
    /// No face that the 3D face explains.
    Lost,
}

impl FrameStatus {
    pub fn name(&self) -> &'static str {
        match self {
            FrameStatus::Detected => "detected",
            FrameStatus::Tracked => "tracked",
            FrameStatus::Redetected => "redetected",
            FrameStatus::Lost => "lost",
        }
    }
}

/// Milliseconds spent on each step of a frame.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, serde::Deserialize)]
pub struct StepTimes {
    pub blur_ms: f64,
    pub face_detect_ms: f64,
    pub landmarks_ms: f64,
    pub fit_ms: f64,
    pub adapt_ms: f64,
    pub total_ms: f64,
}

/// One tracked frame.
#[derive(Clone, Debug)]
pub struct TrackedFrame {
    pub index: usize,
    pub status: FrameStatus,
    /// The Laplacian deviation fell below the blur ratio of the running median (Sec. 4.2.2).
    pub blurry: bool,
    pub blur: f64,
    /// The box the landmark model ran in.
    pub bbox: Option<BBox>,
    /// The landmark model's output.
    pub detected: Option<Shape>,
    /// The frame's own 3D fit (before smoothing).
    pub fit: Option<FitResult>,
    /// The reported pose and expression (smoothed when smoothing is on).
    pub pose: Option<Rigid>,
    pub expression: Option<Vec<f64>>,
    /// The reported landmarks (`TrackParams::landmarks`).
    pub landmarks: Option<Shape>,
    /// The failure score in units of its threshold (above 1: failed), see `Tracker::attempt`.
    pub failure_score: Option<f64>,
    pub identity_version: u32,
    pub identity: Vec<f64>,
    pub camera: PinholeCamera,
    pub timings: StepTimes,
}

/// The mean shape of a landmark model in its box frame (`features::box_frame`): the
/// shape the model starts from inside a box, used to turn a tracked shape back into a box.
pub fn mean_in_box(detector: &AnyDetector) -> Shape {
    match detector {
        AnyDetector::Cascade(d) => d.model().mean_in_box.clone(),
        AnyDetector::Scdm(d) => {
            let m = d.model();
            let g = &m.geometry;
            let crop_shape = g.shape(
                &m.mean,
                &g.positions(&g.person(&m.mean.identity), &m.mean.expression),
            );
            // crop pixels back to the frame of a unit box centred at the origin
            let unit = BBox::new(-0.5, -0.5, 1.0, 1.0);
            crop_shape.transformed(&m.crop.image_to_crop(&unit).inverse())
        }
    }
}

/// The box whose box frame best places `mean_in_box` on `shape` (least squares over scale and
/// translation; boxes do not rotate).
pub fn box_from_shape(mean_in_box: &Shape, shape: &Shape) -> Option<BBox> {
    if mean_in_box.len() != shape.len() || shape.is_empty() || !shape.is_finite() {
        return None;
    }
    let (m, p) = (mean_in_box.centroid(), shape.centroid());
    let (mut num, mut den) = (0.0f64, 0.0f64);
    for (a, b) in mean_in_box.points().zip(shape.points()) {
        let (ax, ay) = ((a[0] - m[0]) as f64, (a[1] - m[1]) as f64);
        num += ax * (b[0] - p[0]) as f64 + ay * (b[1] - p[1]) as f64;
        den += ax * ax + ay * ay;
    }
    let s = (num / den) as f32;
    if !(s.is_finite() && s > 1.0) {
        return None;
    }
    let c = [p[0] - s * m[0], p[1] - s * m[1]];
    Some(BBox::new(c[0] - 0.5 * s, c[1] - 0.5 * s, s, s))
}

/// The training boxes' rule applied to `shape`: the square of side `scale` times the landmark
/// box's longer side on the landmark box's centre (facesynth's boxes and the peers' 1.10 rule).
pub fn landmark_box(shape: &Shape, scale: f64) -> Option<BBox> {
    if shape.is_empty() || !shape.is_finite() {
        return None;
    }
    let t = shape.bbox();
    let side = t.width.max(t.height) * scale as f32;
    if !(side.is_finite() && side > 1.0) {
        return None;
    }
    let c = t.centre();
    Some(BBox::new(c[0] - 0.5 * side, c[1] - 0.5 * side, side, side))
}

/// Boxes overlapping less than this are different places (the face detector's own rule for
/// separate faces).
const DISJOINT_IOU: f64 = 0.3;

/// The frames of the current run of consecutive fitted frames (for smoothing).
#[derive(Default)]
struct Run {
    /// Raw fitted pose and expression, from run position `offset` on.
    fits: Vec<(Rigid, Vec<f64>)>,
    offset: usize,
    len: usize,
}

/// A frame's landmarks and fit from one box, with its failure verdict.
struct Attempt {
    bbox: BBox,
    shape: Shape,
    fit: FitResult,
    score: f64,
    ok: bool,
}

/// Follows one face through a video.
pub struct Tracker {
    detector: AnyDetector,
    fitter: LandmarkFitter,
    finder: Option<Box<dyn FaceFinder>>,
    spec: TrackSpec,
    size: (u32, u32),
    mean_in_box: Shape,
    adapt: UserAdaptation,
    person: PersonBlendshapes,
    last_good: Option<(usize, Shape, FitResult)>,
    /// Landmark-box centre motion between the last two consecutive tracked frames, pixels.
    velocity: Option<[f32; 2]>,
    ever_found: bool,
    blur_history: VecDeque<f64>,
    run: Run,
    pending: VecDeque<(TrackedFrame, usize)>,
    next_index: usize,
}

fn millis(t: Instant) -> f64 {
    t.elapsed().as_secs_f64() * 1e3
}

impl Tracker {
    /// A tracker for `width` x `height` frames. The landmark model's scheme must be the one the
    /// face model's landmark map fits.
    pub fn new(
        detector: AnyDetector,
        fitter: LandmarkFitter,
        finder: Option<Box<dyn FaceFinder>>,
        spec: TrackSpec,
        width: u32,
        height: u32,
    ) -> Result<Tracker> {
        if width == 0 || height == 0 {
            return Err(Error::invalid(
                "frame size",
                format!("{width}x{height}"),
                "must be positive",
            ));
        }
        let mean = mean_in_box(&detector);
        if mean.len() != fitter.n_landmarks() {
            return Err(Error::Dimension {
                context: format!(
                    "landmarks of the {} model against the face model's landmark map (which it must fit)",
                    detector.kind()
                ),
                expected: fitter.n_landmarks(),
                got: mean.len(),
            });
        }
        let p = &spec.params;
        // only Algorithm 1's identity solves read the identity prior; per-frame fits hold it
        let fitter = fitter.with_identity_prior(p.adapt.identity_prior)?;
        let focal = p.initial_focal.unwrap_or(width as f64);
        let camera = PinholeCamera::centred(focal, width, height);
        let identity = fitter.core().mean_identity.clone();
        let person = fitter.core().person(&identity);
        let adapt = UserAdaptation::new(
            crate::runtime::track::params::AdaptParams {
                enabled: p.adapt.enabled && p.mode == TrackMode::Track,
                ..p.adapt.clone()
            },
            identity,
            camera,
        );
        Ok(Tracker {
            detector,
            fitter,
            finder,
            spec,
            size: (width, height),
            mean_in_box: mean,
            adapt,
            person,
            last_good: None,
            velocity: None,
            ever_found: false,
            blur_history: VecDeque::new(),
            run: Run::default(),
            pending: VecDeque::new(),
            next_index: 0,
        })
    }

    pub fn fitter(&self) -> &LandmarkFitter {
        &self.fitter
    }

    pub fn detector(&self) -> &AnyDetector {
        &self.detector
    }

    pub fn identity(&self) -> &[f64] {
        self.adapt.identity()
    }

    pub fn camera(&self) -> &PinholeCamera {
        self.adapt.camera()
    }

    pub fn adaptation_events(&self) -> &[AdaptEvent] {
        self.adapt.events()
    }

    pub fn identity_frozen(&self) -> bool {
        self.adapt.is_frozen()
    }

    /// The index the next pushed frame gets.
    pub fn next_index(&self) -> usize {
        self.next_index
    }

    /// The box the next frame is searched in, from this frame's landmarks.
    fn next_box(&self, shape: &Shape) -> Option<BBox> {
        match self.spec.params.track_box {
            TrackBox::LandmarkBox => landmark_box(shape, self.spec.params.box_scale),
            TrackBox::MeanShape => box_from_shape(&self.mean_in_box, shape),
        }
    }

    /// Counts a frame that could not be read, so frame indices stay those of the video; the
    /// track is kept (the next frame is compared with the last good one).
    pub fn skip_frame(&mut self) -> usize {
        let i = self.next_index;
        self.next_index += 1;
        i
    }

    fn attempt(
        &self,
        image: &GrayImage,
        bbox: BBox,
        warm: Option<&FitResult>,
        t: &mut StepTimes,
    ) -> Option<Attempt> {
        let t0 = Instant::now();
        // the appearance score comes from the crop the landmark model read
        let (shape, looks) = self.detector.detect_with_appearance(image, &bbox).ok()?;
        t.landmarks_ms += millis(t0);
        let t1 = Instant::now();
        let fit = self
            .fitter
            .fit_frame_person(
                &shape,
                self.adapt.camera(),
                self.adapt.identity(),
                &self.person,
                warm,
            )
            .ok();
        t.fit_ms += millis(t1);
        let fit = fit?;
        let p = &self.spec.params;
        // the failure score: the worse of the fit residual and the appearance, each in units
        // of its threshold
        let score = (failure_score(&fit, &shape) / p.failure_threshold)
            .max(looks.map_or(0.0, |a| a / p.appearance_threshold));
        let ok = score <= 1.0 && inside_share(&shape, self.size.0, self.size.1) >= p.min_inside_share;
        Some(Attempt {
            bbox,
            shape,
            fit,
            score,
            ok,
        })
    }

    /// Tracks one frame; returns the frames whose output is final (none, or several when a
    /// centred smoothing window completes or a run ends). A frame of the wrong size is an error
    /// for that frame only.
    pub fn push(&mut self, image: &GrayImage) -> Result<Vec<TrackedFrame>> {
        if image.dimensions() != self.size {
            let i = self.skip_frame();
            return Err(Error::Dimension {
                context: format!(
                    "frame {i}: {}x{} against the video's {}x{} (width shown)",
                    image.width(),
                    image.height(),
                    self.size.0,
                    self.size.1
                ),
                expected: self.size.0 as usize,
                got: image.width() as usize,
            });
        }
        let started = Instant::now();
        let index = self.next_index;
        self.next_index += 1;
        let p = self.spec.params.clone();
        let mut times = StepTimes::default();

        let t0 = Instant::now();
        let region = self.last_good.as_ref().and_then(|(_, s, _)| self.next_box(s));
        let blur = laplacian_std(image, region.as_ref());
        let blurry = median(self.blur_history.iter().copied()).is_some_and(|m| blur < p.blur_ratio * m);
        times.blur_ms = millis(t0);

        let tracking = p.mode == TrackMode::Track;
        let mut status = FrameStatus::Lost;
        let mut best: Option<Attempt> = None;
        let recent = self
            .last_good
            .as_ref()
            .filter(|(i, _, _)| index - i == 1)
            .cloned();
        if let (true, Some((_, shape, fit))) = (tracking, recent.as_ref()) {
            // constant velocity: a face that moves a third of its box per frame is otherwise
            // searched where it was
            let v = self.velocity.filter(|_| p.predict_motion).unwrap_or([0.0; 2]);
            if let Some(bbox) = self
                .next_box(shape)
                .map(|b| BBox::new(b.x + v[0], b.y + v[1], b.width, b.height))
            {
                let a = self.attempt(image, bbox, Some(fit), &mut times);
                if let Some(a) = a {
                    if a.ok {
                        status = FrameStatus::Tracked;
                    }
                    best = Some(a);
                }
            }
        }
        // right after a (re)detection the motion is not known yet: check the next frames too
        let young = self.run.len > 0 && self.run.len < p.check_after_detection + 1 && self.velocity.is_none();
        let periodic =
            tracking && ((p.redetect_every > 0 && index.is_multiple_of(p.redetect_every)) || young);
        if status == FrameStatus::Lost || periodic {
            let t1 = Instant::now();
            let boxes = match self.finder.as_mut() {
                Some(f) => f.find(image, index)?,
                None => Vec::new(),
            };
            times.face_detect_ms += millis(t1);
            // a tracked frame is re-fitted from a detection only when the two boxes disagree
            let tracked_box = best
                .as_ref()
                .filter(|_| status != FrameStatus::Lost)
                .map(|a| a.bbox);
            let agrees = |b: &BBox| tracked_box.is_some_and(|t| iou(&t, b) >= p.reanchor_iou);
            if !boxes.iter().any(agrees) {
                for bbox in boxes.into_iter().take(3) {
                    let Some(a) = self.attempt(image, bbox, None, &mut times) else {
                        continue;
                    };
                    if status != FrameStatus::Lost {
                        // re-anchoring: the detection wins by a lower failure score, or outright
                        // when the track is somewhere else entirely (the face moved faster than
                        // the track followed, and the failure score did not see it)
                        let elsewhere = tracked_box.is_some_and(|t| iou(&t, &bbox) < DISJOINT_IOU);
                        if a.ok && (elsewhere || best.as_ref().is_none_or(|b| a.score < b.score)) {
                            status = FrameStatus::Redetected;
                            best = Some(a);
                        }
                        continue;
                    }
                    let better = best.as_ref().is_none_or(|b| !b.ok && a.score < b.score);
                    if a.ok {
                        status = if self.ever_found {
                            FrameStatus::Redetected
                        } else {
                            FrameStatus::Detected
                        };
                        best = Some(a);
                        break;
                    }
                    if better {
                        best = Some(a);
                    }
                }
            }
        }
        if status == FrameStatus::Lost && tracking {
            // re-detection from the last good pose when the detector finds nothing
            let last = self
                .last_good
                .as_ref()
                .filter(|(i, _, _)| index - i <= p.retry_last_box + 1 && recent.is_none())
                .cloned();
            if let Some((_, shape, fit)) = last {
                if let Some(bbox) = self.next_box(&shape) {
                    if let Some(a) = self.attempt(image, bbox, Some(&fit), &mut times) {
                        if a.ok {
                            status = FrameStatus::Redetected;
                            best = Some(a);
                        }
                    }
                }
            }
        }

        let mut frame = TrackedFrame {
            index,
            status,
            blurry,
            blur,
            bbox: best.as_ref().map(|a| a.bbox),
            detected: best.as_ref().map(|a| a.shape.clone()),
            fit: None,
            pose: None,
            expression: None,
            landmarks: None,
            failure_score: best.as_ref().map(|a| a.score),
            identity_version: self.adapt.version(),
            identity: self.adapt.identity().to_vec(),
            camera: *self.adapt.camera(),
            timings: times,
        };
        let mut out = Vec::new();
        match (status, best) {
            (FrameStatus::Lost, _) | (_, None) => {
                frame.status = FrameStatus::Lost;
                // the run ends: every waiting frame is final with the windows it has
                self.flush(&mut out)?;
                self.run = Run::default();
                frame.timings.total_ms = millis(started);
                out.push(frame);
            }
            (status, Some(a)) => {
                if status != FrameStatus::Tracked {
                    // a fit from a new box starts a new run: smoothing across the jump would
                    // blend two unrelated poses
                    self.flush(&mut out)?;
                    self.run = Run::default();
                }
                // the baseline has no track to lose: every frame is a detection
                self.ever_found = tracking;
                if !blurry {
                    self.blur_history.push_back(blur);
                    if self.blur_history.len() > p.blur_history {
                        self.blur_history.pop_front();
                    }
                }
                if !blurry && tracking {
                    let t2 = Instant::now();
                    if self.adapt.offer(&self.fitter, index, &a.fit, &a.shape)? {
                        self.person = self.fitter.core().person(self.adapt.identity());
                    }
                    frame.timings.adapt_ms = millis(t2);
                }
                self.velocity = match (&self.last_good, status) {
                    (Some((i, prev, _)), FrameStatus::Tracked) if i + 1 == index => {
                        let (c0, c1) = (prev.bbox().centre(), a.shape.bbox().centre());
                        Some([c1[0] - c0[0], c1[1] - c0[1]])
                    }
                    _ => None,
                };
                self.last_good = Some((index, a.shape.clone(), a.fit.clone()));
                if !tracking {
                    // the baseline starts every frame afresh
                    self.last_good = None;
                }
                self.run.fits.push((a.fit.pose, a.fit.expression.clone()));
                self.run.len += 1;
                let position = self.run.len - 1;
                frame.fit = Some(a.fit);
                frame.timings.total_ms = millis(started);
                self.pending.push_back((frame, position));
                self.emit_ready(&mut out, false)?;
                // keep what the windows still need
                let keep = 2 * p.smoothing_window.max(1);
                if self.run.fits.len() > 2 * keep {
                    let drop = self.run.fits.len() - keep;
                    self.run.fits.drain(..drop);
                    self.run.offset += drop;
                }
            }
        }
        Ok(out)
    }

    /// Frames still waiting for their smoothing window.
    pub fn finish(&mut self) -> Result<Vec<TrackedFrame>> {
        let mut out = Vec::new();
        self.flush(&mut out)?;
        Ok(out)
    }

    fn flush(&mut self, out: &mut Vec<TrackedFrame>) -> Result<()> {
        self.emit_ready(out, true)
    }

    /// Finalises waiting frames whose window is complete (all of them when the run ended).
    fn emit_ready(&mut self, out: &mut Vec<TrackedFrame>, run_ended: bool) -> Result<()> {
        let p = &self.spec.params;
        let mode = if p.mode == TrackMode::PerFrame {
            SmoothingMode::Off
        } else {
            p.smoothing
        };
        let n = p.smoothing_window.max(1);
        while let Some((_, position)) = self.pending.front() {
            let position = *position;
            let needed = match mode {
                SmoothingMode::TwoSided => (position + n - n / 2).min(position + n),
                _ => position + 1,
            };
            if !run_ended && self.run.len < needed {
                break;
            }
            let (mut frame, _) = self.pending.pop_front().expect("front exists");
            let (start, end) = window(mode, n, position, self.run.len);
            let start = start.max(self.run.offset);
            let slice: Vec<(&Rigid, &[f64])> = self.run.fits[start - self.run.offset..end - self.run.offset]
                .iter()
                .map(|(r, e)| (r, e.as_slice()))
                .collect();
            let b = self.fitter.expression_box();
            let (pose, expression) = if mode == SmoothingMode::Off || p.smoothing_strength == 0.0 {
                let f = frame.fit.as_ref().expect("a fitted frame");
                (f.pose, f.expression.clone())
            } else {
                smooth_at(
                    &slice,
                    position - start,
                    p.smoothing_strength,
                    b.lower(),
                    b.upper(),
                )?
            };
            frame.landmarks = match p.landmarks {
                LandmarkOutput::Detector => frame.detected.clone(),
                LandmarkOutput::Fit => {
                    Some(
                        self.fitter
                            .project_landmarks(&self.person, &pose, &expression, &frame.camera)?,
                    )
                }
            };
            frame.pose = Some(pose);
            frame.expression = Some(expression);
            out.push(frame);
        }
        Ok(())
    }
}

/// The face detector as the tracker's start and re-start: its boxes mapped to the landmark
/// model's box convention (`BoxMapping`, learned on annotated faces by `faceeval detect`).
pub struct DetectorFinder {
    pub detector: crate::runtime::face_detect::FaceDetector,
    pub mapping: crate::runtime::face_detect::BoxMapping,
}

impl FaceFinder for DetectorFinder {
    fn find(&mut self, image: &GrayImage, _index: usize) -> Result<Vec<BBox>> {
        Ok(self
            .detector
            .detect(image)
            .into_iter()
            .map(|c| self.mapping.apply(&c.bbox))
            .collect())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::features::initial_shape;
    use crate::Similarity2;

    fn mean() -> Shape {
        // an asymmetric mean shape in the box frame (origin at the box centre, unit side)
        Shape::from_points(&[
            [-0.3, -0.2],
            [0.32, -0.18],
            [0.02, 0.05],
            [-0.2, 0.3],
            [0.25, 0.28],
        ])
    }

    fn close(a: &BBox, b: &BBox) -> bool {
        [(a.x, b.x), (a.y, b.y), (a.width, b.width), (a.height, b.height)]
            .iter()
            .all(|(p, q)| (p - q).abs() < 1e-3 * b.width)
    }

    #[test]
    fn the_mean_shape_in_a_box_gives_that_box_back() {
        let b = BBox::new(103.0, 57.5, 141.0, 141.0);
        let shape = initial_shape(&mean(), &b);
        let got = box_from_shape(&mean(), &shape).unwrap();
        assert!(close(&got, &b), "{got:?} against {b:?}");
    }

    #[test]
    fn the_landmark_box_is_the_scaled_square_on_the_landmarks() {
        // landmark box: x 10..70 (60 wide), y 20..60 (40 high); 1.1 x 60 = 66 on centre (40, 40)
        let shape = Shape::from_points(&[[10.0, 20.0], [70.0, 30.0], [40.0, 60.0], [50.0, 45.0]]);
        let got = landmark_box(&shape, 1.1).unwrap();
        assert!(close(&got, &BBox::new(7.0, 7.0, 66.0, 66.0)), "{got:?}");
        let moved = shape.transformed(&Similarity2::from_parts(1.5, 0.0, 12.0, -7.0));
        let got = landmark_box(&moved, 1.1).unwrap();
        let want = BBox::new(1.5 * 7.0 + 12.0, 1.5 * 7.0 - 7.0, 99.0, 99.0);
        assert!(close(&got, &want), "{got:?} against {want:?}");
        // inner points do not move it
        let mut inner = shape.clone();
        inner.set_point(3, [41.0, 31.0]);
        assert!(close(
            &landmark_box(&inner, 1.1).unwrap(),
            &BBox::new(7.0, 7.0, 66.0, 66.0)
        ));
        assert!(landmark_box(&Shape::zeros(5), 1.1).is_none());
    }
}
