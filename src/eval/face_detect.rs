//! How well the face detector starts a landmark model: detection rate, box error against the
//! box convention a model was trained with, per yaw bin, time per image, and the NME cost of
//! starting a landmark model from mapped detector boxes instead of the dataset's boxes.
//!
//! Protocol:
//! - Pairing: a face's detection is the best-scoring detection whose centre lies inside the
//!   face's tight landmark box (so a box of another convention still pairs, and a false alarm
//!   elsewhere does not). A face with none is *missed*.
//! - The [`BoxMapping`] is fitted on the paired faces of the learning part of
//!   `Dataset::split_seeded(learn_fraction, seed)` and everything else is measured on the
//!   other part (or on every face when a mapping is given).
//! - A face is *detected* when its mapped detection has IoU >= `iou_threshold` (0.5) with the
//!   target box. Box errors of paired faces, relative to the target box size `s = sqrt(w h)`:
//!   centre error `|c' - c| / s`, scale error `sqrt(w' h') / s - 1`.
//! - Time per image: wall time of `FaceDetector::detect` alone, images one after another.
//! - NME: the evaluator's [`LandmarkNme`] with the chosen normalisation.

use crate::eval::metrics::{LandmarkNme, Normalisation};
use crate::eval::table::{Cell, Table};
use crate::io::{load_gray, Dataset, Sample};
use crate::runtime::any::AnyDetector;
use crate::runtime::face_detect::{iou, BoxMapping, FaceCandidate, FaceDetector};
use crate::stats::median;
use crate::{BBox, Error, Result};

/// The box convention the detector's boxes are mapped to.
#[derive(Clone, Debug, PartialEq)]
pub enum BoxTarget {
    /// The dataset's own boxes (manifest, sidecar, or the derived box rule): what the landmark
    /// models trained on that dataset saw.
    Dataset,
    /// The tight landmark box scaled about its centre.
    LandmarkBox(f32),
}

impl BoxTarget {
    pub fn name(&self) -> String {
        match self {
            BoxTarget::Dataset => "dataset".into(),
            BoxTarget::LandmarkBox(s) => format!("landmark-box-x{s:.2}"),
        }
    }

    pub fn box_for(&self, sample: &Sample) -> BBox {
        match self {
            BoxTarget::Dataset => sample.bbox,
            BoxTarget::LandmarkBox(s) => sample.shape.bbox().scaled(*s),
        }
    }
}

impl std::str::FromStr for BoxTarget {
    type Err = Error;
    /// `dataset`, or `landmark-box-xS` / `landmark-xS` (S a scale, e.g. 1.10).
    fn from_str(s: &str) -> Result<Self> {
        if s == "dataset" {
            return Ok(BoxTarget::Dataset);
        }
        let scale = s
            .strip_prefix("landmark-box-x")
            .or_else(|| s.strip_prefix("landmark-x"))
            .and_then(|v| v.parse::<f32>().ok());
        match scale {
            Some(v) if v.is_finite() && v > 0.0 => Ok(BoxTarget::LandmarkBox(v)),
            _ => Err(Error::invalid(
                "target",
                s,
                "expected `dataset` or `landmark-box-xS` (S > 0, e.g. 1.10)",
            )),
        }
    }
}

/// What to measure.
#[derive(Clone, Debug)]
pub struct DetectEvalOptions {
    pub target: BoxTarget,
    /// Share of faces the mapping is learned on.
    pub learn_fraction: f64,
    pub seed: u64,
    pub iou_threshold: f64,
    /// Width of the |yaw| and |roll| bins, degrees.
    pub yaw_bin_deg: f64,
    /// Use this mapping instead of learning one (every face is then measured).
    pub mapping: Option<BoxMapping>,
    pub norm: Normalisation,
}

impl Default for DetectEvalOptions {
    fn default() -> Self {
        DetectEvalOptions {
            target: BoxTarget::Dataset,
            learn_fraction: 0.5,
            seed: 7,
            iou_threshold: 0.5,
            yaw_bin_deg: 15.0,
            mapping: None,
            norm: Normalisation::InterPupil,
        }
    }
}

impl DetectEvalOptions {
    pub fn check(&self) -> Result<()> {
        if !(self.learn_fraction > 0.0 && self.learn_fraction < 1.0) && self.mapping.is_none() {
            return Err(Error::invalid(
                "learn_fraction",
                self.learn_fraction,
                "must be in (0, 1)",
            ));
        }
        if !(self.iou_threshold > 0.0 && self.iou_threshold <= 1.0) {
            return Err(Error::invalid(
                "iou_threshold",
                self.iou_threshold,
                "must be in (0, 1]",
            ));
        }
        if !(self.yaw_bin_deg.is_finite() && self.yaw_bin_deg > 0.0) {
            return Err(Error::invalid("yaw_bin_deg", self.yaw_bin_deg, "must be > 0"));
        }
        Ok(())
    }
}

/// One face's outcome.
#[derive(Clone, Debug)]
pub struct FaceRow {
    pub key: String,
    /// Head yaw and roll in degrees, where the dataset's sidecar gives them.
    pub yaw: Option<f64>,
    pub roll: Option<f64>,
    /// Whether the mapping was learned on this face.
    pub learned_on: bool,
    pub candidates: usize,
    /// The paired detection.
    pub detection: Option<FaceCandidate>,
    pub target: BBox,
    /// The paired detection after the mapping.
    pub mapped: Option<BBox>,
    /// IoU of the raw detection with the tight landmark box.
    pub raw_iou: Option<f64>,
    pub iou: Option<f64>,
    pub centre_error: Option<f64>,
    pub scale_error: Option<f64>,
    pub detect_ms: f64,
    /// NME from the dataset's box and from the mapped detection (with a model).
    pub nme_dataset_box: Option<f64>,
    pub nme_detector_box: Option<f64>,
}

impl FaceRow {
    pub fn detected(&self, iou_threshold: f64) -> bool {
        self.iou.is_some_and(|v| v >= iou_threshold)
    }
}

/// The measurement.
#[derive(Clone, Debug)]
pub struct DetectEvaluation {
    pub mapping: BoxMapping,
    pub rows: Vec<FaceRow>,
    pub options: DetectEvalOptions,
    pub split: String,
}

/// A head angle from a synthetic face's sidecar (`params.yaw`, `params.roll`).
fn sample_angle(s: &Sample, key: &str) -> Option<f64> {
    s.meta.as_ref()?.get("params")?.get(key)?.as_f64()
}

/// The best-scoring candidate centred inside the tight landmark box.
pub fn pair_detection(candidates: &[FaceCandidate], landmark_box: &BBox) -> Option<FaceCandidate> {
    candidates.iter().copied().find(|c| {
        let [x, y] = c.bbox.centre();
        x >= landmark_box.x
            && x <= landmark_box.x + landmark_box.width
            && y >= landmark_box.y
            && y <= landmark_box.y + landmark_box.height
    })
}

/// Centre and scale error of `b` against `target`, as fractions of the target's size.
pub fn box_errors(b: &BBox, target: &BBox) -> (f64, f64) {
    let s = ((target.width * target.height) as f64).sqrt();
    let (c, t) = (b.centre(), target.centre());
    let centre = ((c[0] - t[0]) as f64).hypot((c[1] - t[1]) as f64) / s;
    let scale = ((b.width * b.height) as f64).sqrt() / s - 1.0;
    (centre, scale)
}

/// Detects faces in every image of `dataset`, fits (or takes) the mapping and measures; with a
/// `model`, also runs it from both boxes on the measured faces.
pub fn evaluate_detector(
    detector: &FaceDetector,
    dataset: &Dataset,
    model: Option<&AnyDetector>,
    options: &DetectEvalOptions,
) -> Result<DetectEvaluation> {
    options.check()?;
    let n = dataset.len();
    let (learn, split) = match &options.mapping {
        Some(_) => (
            Vec::new(),
            "every face measured with the given mapping".to_string(),
        ),
        None => {
            let (learn, measure) = dataset.split_seeded(options.learn_fraction, options.seed)?;
            let text = format!(
                "mapping learned on {} faces, measured on the other {} (Dataset::split_seeded({}, {}))",
                learn.len(),
                measure.len(),
                options.learn_fraction,
                options.seed
            );
            (learn, text)
        }
    };
    let mut is_learn = vec![false; n];
    for &i in &learn {
        is_learn[i] = true;
    }

    let bar = crate::progress::bar(n as u64, "detecting faces");
    let mut found = Vec::with_capacity(n);
    for s in &dataset.samples {
        let image = load_gray(&s.image_path)?;
        let start = std::time::Instant::now();
        let cands = detector.detect(&image);
        let ms = start.elapsed().as_secs_f64() * 1e3;
        found.push((cands, ms));
        bar.inc(1);
    }
    bar.finish_and_clear();

    let pairs: Vec<Option<FaceCandidate>> = dataset
        .samples
        .iter()
        .zip(&found)
        .map(|(s, (c, _))| pair_detection(c, &s.shape.bbox()))
        .collect();
    let mapping = match &options.mapping {
        Some(m) => m.clone(),
        None => {
            let train: Vec<(BBox, BBox)> = learn
                .iter()
                .filter_map(|&i| pairs[i].map(|d| (d.bbox, options.target.box_for(&dataset.samples[i]))))
                .collect();
            BoxMapping::fit(&options.target.name(), &train)?
        }
    };

    let metric = match model {
        Some(_) => Some(LandmarkNme::new(dataset.scheme.clone(), options.norm)?),
        None => None,
    };
    let bar = crate::progress::bar(n as u64, "measuring");
    let mut rows = Vec::with_capacity(n);
    for (i, s) in dataset.samples.iter().enumerate() {
        let target = options.target.box_for(s);
        let det = pairs[i];
        let mapped = det.map(|d| mapping.apply(&d.bbox));
        let errs = mapped.map(|m| box_errors(&m, &target));
        let mut row = FaceRow {
            key: s.key.clone(),
            yaw: sample_angle(s, "yaw"),
            roll: sample_angle(s, "roll"),
            learned_on: is_learn[i],
            candidates: found[i].0.len(),
            detection: det,
            target,
            mapped,
            raw_iou: det.map(|d| iou(&d.bbox, &s.shape.bbox())),
            iou: mapped.map(|m| iou(&m, &target)),
            centre_error: errs.map(|e| e.0),
            scale_error: errs.map(|e| e.1),
            detect_ms: found[i].1,
            nme_dataset_box: None,
            nme_detector_box: None,
        };
        if let (Some(model), Some(metric), false) = (model, &metric, row.learned_on) {
            let image = load_gray(&s.image_path)?;
            // A failed run (box far off the image, say) leaves the NME missing, counted below.
            row.nme_dataset_box = model
                .detect(&image, &s.bbox)
                .ok()
                .and_then(|p| metric.landmark_error(&s.shape, &p).ok())
                .map(|e| e.nme);
            if let Some(m) = mapped {
                row.nme_detector_box = model
                    .detect(&image, &m)
                    .ok()
                    .and_then(|p| metric.landmark_error(&s.shape, &p).ok())
                    .map(|e| e.nme);
            }
        }
        rows.push(row);
        bar.inc(1);
    }
    bar.finish_and_clear();
    Ok(DetectEvaluation {
        mapping,
        rows,
        options: options.clone(),
        split,
    })
}

/// Reads one head angle of a face row.
type HeadAngle = fn(&FaceRow) -> Option<f64>;

fn mean(v: &[f64]) -> f64 {
    if v.is_empty() {
        f64::NAN
    } else {
        v.iter().sum::<f64>() / v.len() as f64
    }
}

fn pct(v: f64) -> Cell {
    Cell::Number {
        value: 100.0 * v,
        decimals: 1,
    }
}

impl DetectEvaluation {
    /// The measured faces (not learned on).
    pub fn measured(&self) -> impl Iterator<Item = &FaceRow> {
        self.rows.iter().filter(|r| !r.learned_on)
    }

    /// Rate and box-error table over the measured faces: all, then by |yaw| and by |roll| bin.
    pub fn table(&self) -> Table {
        let mut t = Table::new(
            format!(
                "face detector against the `{}` box ({}; detected = mapped IoU >= {})",
                self.options.target.name(),
                self.split,
                self.options.iou_threshold
            ),
            [
                "faces",
                "faces",
                "paired %",
                "detected %",
                "median IoU",
                "median centre error %",
                "median |scale error| %",
                "median raw IoU (landmark box)",
            ]
            .map(String::from)
            .to_vec(),
        );
        t.columns[0] = "group".into();
        let measured: Vec<&FaceRow> = self.measured().collect();
        let mut groups: Vec<(String, Vec<&FaceRow>)> = vec![("all".into(), measured.clone())];
        let bin = self.options.yaw_bin_deg;
        let angles: [(&str, HeadAngle); 2] = [("yaw", |r| r.yaw), ("roll", |r| r.roll)];
        for (label, angle) in angles {
            if !measured.iter().any(|r| angle(r).is_some()) {
                continue;
            }
            let top = measured
                .iter()
                .filter_map(|r| angle(r))
                .map(f64::abs)
                .fold(0.0, f64::max);
            let n_bins = ((top / bin).floor() as usize) + 1;
            for k in 0..n_bins {
                let (lo, hi) = (k as f64 * bin, (k + 1) as f64 * bin);
                let rows: Vec<&FaceRow> = measured
                    .iter()
                    .copied()
                    .filter(|r| angle(r).is_some_and(|y| y.abs() >= lo && y.abs() < hi))
                    .collect();
                if !rows.is_empty() {
                    groups.push((format!("|{label}| {lo:.0}-{hi:.0}"), rows));
                }
            }
        }
        for (name, rows) in groups {
            let n = rows.len();
            let paired: Vec<&&FaceRow> = rows.iter().filter(|r| r.detection.is_some()).collect();
            let detected = rows
                .iter()
                .filter(|r| r.detected(self.options.iou_threshold))
                .count();
            t.push(vec![
                Cell::Text(name),
                Cell::Count(n),
                pct(paired.len() as f64 / n as f64),
                pct(detected as f64 / n as f64),
                Cell::Number {
                    value: median(paired.iter().filter_map(|r| r.iou).collect::<Vec<f64>>())
                        .unwrap_or(f64::NAN),
                    decimals: 3,
                },
                pct(
                    median(paired.iter().filter_map(|r| r.centre_error).collect::<Vec<f64>>())
                        .unwrap_or(f64::NAN),
                ),
                pct(median(
                    paired
                        .iter()
                        .filter_map(|r| r.scale_error.map(f64::abs))
                        .collect::<Vec<f64>>(),
                )
                .unwrap_or(f64::NAN)),
                Cell::Number {
                    value: median(paired.iter().filter_map(|r| r.raw_iou).collect::<Vec<f64>>())
                        .unwrap_or(f64::NAN),
                    decimals: 3,
                },
            ]);
        }
        t
    }

    /// NME from the dataset's boxes and from mapped detector boxes (rows with a model run).
    pub fn nme_table(&self) -> Option<Table> {
        let rows: Vec<&FaceRow> = self.measured().filter(|r| r.nme_dataset_box.is_some()).collect();
        if rows.is_empty() {
            return None;
        }
        let both: Vec<&&FaceRow> = rows.iter().filter(|r| r.nme_detector_box.is_some()).collect();
        let mut t = Table::new(
            format!(
                "landmark NME ({}) by starting box, measured faces",
                self.options.norm.name()
            ),
            ["start", "faces", "mean NME %", "median NME %"]
                .map(String::from)
                .to_vec(),
        );
        let line = |name: &str, v: Vec<f64>| {
            vec![
                Cell::Text(name.into()),
                Cell::Count(v.len()),
                pct(mean(&v)),
                pct(median(v).unwrap_or(f64::NAN)),
            ]
        };
        t.push(line(
            "dataset box, all measured faces",
            rows.iter().filter_map(|r| r.nme_dataset_box).collect(),
        ));
        t.push(line(
            "dataset box, faces the detector paired",
            both.iter().filter_map(|r| r.nme_dataset_box).collect(),
        ));
        t.push(line(
            "mapped detector box, same faces",
            both.iter().filter_map(|r| r.nme_detector_box).collect(),
        ));
        Some(t)
    }

    /// Median and mean milliseconds of one `detect` call over all images.
    pub fn detect_ms(&self) -> (f64, f64) {
        let v: Vec<f64> = self.rows.iter().map(|r| r.detect_ms).collect();
        (median(v.clone()).unwrap_or(f64::NAN), mean(&v))
    }

    /// One CSV row per face.
    pub fn per_face_csv(&self) -> Result<Vec<u8>> {
        let mut w = csv::Writer::from_writer(Vec::new());
        let opt = |v: Option<f64>| v.map(|x| x.to_string()).unwrap_or_default();
        let csv_err = |e: csv::Error| Error::numerical("per-face CSV", e.to_string());
        w.write_record([
            "key",
            "yaw",
            "roll",
            "learned_on",
            "candidates",
            "score",
            "det_x",
            "det_y",
            "det_w",
            "det_h",
            "mapped_x",
            "mapped_y",
            "mapped_w",
            "mapped_h",
            "target_x",
            "target_y",
            "target_w",
            "target_h",
            "iou",
            "raw_iou",
            "centre_error",
            "scale_error",
            "detect_ms",
            "nme_dataset_box",
            "nme_detector_box",
        ])
        .map_err(csv_err)?;
        for r in &self.rows {
            let b = |b: Option<BBox>| match b {
                Some(b) => [b.x, b.y, b.width, b.height].map(|v| v.to_string()),
                None => Default::default(),
            };
            let d = b(r.detection.map(|d| d.bbox));
            let m = b(r.mapped);
            let t = b(Some(r.target));
            let mut rec = vec![
                r.key.clone(),
                opt(r.yaw),
                opt(r.roll),
                r.learned_on.to_string(),
                r.candidates.to_string(),
                opt(r.detection.map(|d| d.score)),
            ];
            rec.extend(d);
            rec.extend(m);
            rec.extend(t);
            rec.extend([
                opt(r.iou),
                opt(r.raw_iou),
                opt(r.centre_error),
                opt(r.scale_error),
                r.detect_ms.to_string(),
                opt(r.nme_dataset_box),
                opt(r.nme_detector_box),
            ]);
            w.write_record(&rec).map_err(csv_err)?;
        }
        w.into_inner()
            .map_err(|e| Error::numerical("per-face CSV", e.to_string()))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn box_errors_of_hand_computed_boxes() {
        let t = BBox::new(0.0, 0.0, 100.0, 100.0);
        let (c, s) = box_errors(&BBox::new(3.0, 4.0, 100.0, 100.0), &t);
        assert!((c - 0.05).abs() < 1e-9 && s.abs() < 1e-9);
        let (c, s) = box_errors(&BBox::new(-10.0, -10.0, 120.0, 120.0), &t);
        assert!(c.abs() < 1e-9 && (s - 0.2).abs() < 1e-6);
    }

    #[test]
    fn pairing_takes_the_best_candidate_centred_in_the_landmark_box() {
        let lm = BBox::new(100.0, 100.0, 50.0, 50.0);
        let c = |x: f32, score: f64| FaceCandidate {
            bbox: BBox::new(x, 100.0, 40.0, 40.0),
            score,
            search_roll_deg: 0.0,
        };
        // Sorted best first as the detector returns them; the first lies outside.
        let cands = [c(0.0, 9.0), c(105.0, 5.0), c(110.0, 3.0)];
        assert_eq!(pair_detection(&cands, &lm), Some(cands[1]));
        assert_eq!(pair_detection(&cands[..1], &lm), None);
    }

    #[test]
    fn targets_parse() {
        assert_eq!("dataset".parse::<BoxTarget>().unwrap(), BoxTarget::Dataset);
        assert_eq!(
            "landmark-box-x1.10".parse::<BoxTarget>().unwrap(),
            BoxTarget::LandmarkBox(1.10)
        );
        assert!("landmark-box-x-1".parse::<BoxTarget>().is_err());
        assert!("tight".parse::<BoxTarget>().is_err());
    }
}
