//! Per-image landmark error, the way the field reports it (300-W protocol): the mean
//! point-to-point Euclidean distance between prediction and ground truth, divided by a
//! normalising distance of the ground truth.
//!
//! The [`SampleMetric`] trait keeps this layer open for other per-sample errors (mesh error, pose
//! error, depth RMSE): anything that maps one prediction and its truth to one non-negative number
//! feeds the same statistics, CED and tables.

use crate::{Error, LandmarkScheme, Result, Shape};
use serde::{Deserialize, Serialize};

/// The distance a landmark error is divided by.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Normalisation {
    /// Between the pupils, each the mean of the scheme's eye points (iBUG 36-41 and 42-47).
    #[default]
    InterPupil,
    /// Between the outer eye corners (iBUG 36 and 45).
    InterOcular,
    /// Diagonal of the ground truth's tight landmark box.
    #[serde(rename = "bbox")]
    BBoxDiagonal,
}

impl Normalisation {
    pub fn name(&self) -> &'static str {
        match self {
            Normalisation::InterPupil => "inter-pupil",
            Normalisation::InterOcular => "inter-ocular",
            Normalisation::BBoxDiagonal => "bbox",
        }
    }

    /// A phrase for plot axes and reports.
    pub fn describe(&self) -> &'static str {
        match self {
            Normalisation::InterPupil => "inter-pupil distance",
            Normalisation::InterOcular => "outer eye-corner distance",
            Normalisation::BBoxDiagonal => "landmark box diagonal",
        }
    }

    /// Errors when `scheme` lacks the points this normalisation needs.
    pub fn check_scheme(&self, scheme: &LandmarkScheme) -> Result<()> {
        let ok = match self {
            Normalisation::InterPupil => scheme.has_pupils(),
            Normalisation::InterOcular => scheme.outer_corners.is_some(),
            Normalisation::BBoxDiagonal => true,
        };
        if ok {
            Ok(())
        } else {
            Err(Error::invalid(
                "norm",
                self.name(),
                format!("landmark scheme `{}` has no points for it; use bbox", scheme.name),
            ))
        }
    }

    /// The normalising distance of a ground-truth shape, in pixels.
    pub fn distance(&self, scheme: &LandmarkScheme, truth: &Shape) -> Result<f64> {
        self.check_scheme(scheme)?;
        if truth.len() != scheme.n_points {
            return Err(Error::Dimension {
                context: format!("ground truth for scheme {}", scheme.name),
                expected: scheme.n_points,
                got: truth.len(),
            });
        }
        let d = match self {
            Normalisation::InterPupil => {
                dist(truth.mean_of(&scheme.left_eye), truth.mean_of(&scheme.right_eye))
            }
            Normalisation::InterOcular => {
                let (a, b) = scheme.outer_corners.unwrap_or((0, 0));
                dist(truth.point(a), truth.point(b))
            }
            Normalisation::BBoxDiagonal => {
                let b = truth.bbox();
                (b.width as f64).hypot(b.height as f64)
            }
        };
        if d.is_finite() && d > 0.0 {
            Ok(d)
        } else {
            Err(Error::numerical(
                format!("{} normalisation", self.name()),
                format!("distance {d} is not positive"),
            ))
        }
    }
}

impl std::str::FromStr for Normalisation {
    type Err = Error;
    fn from_str(s: &str) -> Result<Self> {
        match s.to_ascii_lowercase().replace('_', "-").as_str() {
            "inter-pupil" | "ipd" | "pupil" => Ok(Normalisation::InterPupil),
            "inter-ocular" | "iod" | "ocular" => Ok(Normalisation::InterOcular),
            "bbox" | "bbox-diagonal" | "diagonal" => Ok(Normalisation::BBoxDiagonal),
            _ => Err(Error::invalid(
                "norm",
                s,
                "expected inter-pupil, inter-ocular or bbox",
            )),
        }
    }
}

fn dist(a: [f32; 2], b: [f32; 2]) -> f64 {
    (a[0] as f64 - b[0] as f64).hypot(a[1] as f64 - b[1] as f64)
}

/// Euclidean distance of every predicted point to its ground truth, in pixels (computed in f64).
pub fn point_errors(pred: &Shape, truth: &Shape) -> Result<Vec<f64>> {
    if pred.len() != truth.len() {
        return Err(Error::Dimension {
            context: "prediction vs ground truth".into(),
            expected: truth.len(),
            got: pred.len(),
        });
    }
    Ok(pred
        .points()
        .zip(truth.points())
        .map(|(p, q)| dist(p, q))
        .collect())
}

/// One per-sample error: a prediction and its truth to one non-negative number (smaller is better).
pub trait SampleMetric {
    type Truth;
    type Prediction;
    /// Column and axis name (`NME (inter-pupil)`, `mesh error (mm)`, ...).
    fn name(&self) -> String;
    fn error(&self, truth: &Self::Truth, pred: &Self::Prediction) -> Result<f64>;
}

/// Landmark error of one image: normalised mean and every point's normalised error.
#[derive(Clone, Debug, PartialEq)]
pub struct LandmarkError {
    pub nme: f64,
    /// Each point's distance divided by the normalising distance.
    pub per_point: Vec<f64>,
    /// The normalising distance in pixels.
    pub norm_distance: f64,
}

/// Normalised mean error of 2D landmarks (point-to-point, 300-W).
#[derive(Clone, Debug, PartialEq)]
pub struct LandmarkNme {
    pub scheme: LandmarkScheme,
    pub norm: Normalisation,
}

impl LandmarkNme {
    /// Errors when the scheme lacks the normalisation's points.
    pub fn new(scheme: LandmarkScheme, norm: Normalisation) -> Result<Self> {
        norm.check_scheme(&scheme)?;
        Ok(LandmarkNme { scheme, norm })
    }

    /// The full per-image result, per-point errors included.
    pub fn landmark_error(&self, truth: &Shape, pred: &Shape) -> Result<LandmarkError> {
        let d = self.norm.distance(&self.scheme, truth)?;
        let per_point: Vec<f64> = point_errors(pred, truth)?.into_iter().map(|e| e / d).collect();
        let nme = per_point.iter().sum::<f64>() / per_point.len().max(1) as f64;
        Ok(LandmarkError {
            nme,
            per_point,
            norm_distance: d,
        })
    }
}

impl SampleMetric for LandmarkNme {
    type Truth = Shape;
    type Prediction = Shape;

    fn name(&self) -> String {
        format!("NME ({})", self.norm.name())
    }

    fn error(&self, truth: &Shape, pred: &Shape) -> Result<f64> {
        Ok(self.landmark_error(truth, pred)?.nme)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A 68-point shape whose eyes are two unit squares' corners, so the pupils are known.
    fn ibug_face() -> Shape {
        let mut s = Shape::zeros(68);
        for i in 0..68 {
            s.set_point(i, [i as f32, 100.0 + (i % 7) as f32]);
        }
        // Eye points 36..42 around (30, 40), 42..48 around (70, 40).
        let ring = [
            [-5.0, 0.0],
            [-2.0, -3.0],
            [2.0, -3.0],
            [5.0, 0.0],
            [2.0, 3.0],
            [-2.0, 3.0],
        ];
        for (k, d) in ring.iter().enumerate() {
            s.set_point(36 + k, [30.0 + d[0], 40.0 + d[1]]);
            s.set_point(42 + k, [70.0 + d[0], 40.0 + d[1]]);
        }
        s
    }

    #[test]
    fn normalising_distances_by_hand() {
        let scheme = LandmarkScheme::ibug68();
        let s = ibug_face();
        assert_eq!(Normalisation::InterPupil.distance(&scheme, &s).unwrap(), 40.0);
        // Outer corners: 36 at (25, 40), 45 at (75, 40).
        assert_eq!(s.point(45), [75.0, 40.0]);
        assert_eq!(Normalisation::InterOcular.distance(&scheme, &s).unwrap(), 50.0);
        let five = LandmarkScheme::five_point();
        let f = Shape::from_points(&[[0.0, 0.0], [3.0, 4.0], [1.0, 8.0], [0.0, 8.0], [3.0, 8.0]]);
        assert_eq!(Normalisation::InterPupil.distance(&five, &f).unwrap(), 5.0);
        assert_eq!(
            Normalisation::BBoxDiagonal.distance(&five, &f).unwrap(),
            (9.0f64 + 64.0).sqrt()
        );
        assert!(Normalisation::InterOcular.distance(&five, &f).is_err());
        let generic = LandmarkScheme::generic(5);
        assert!(Normalisation::InterPupil.distance(&generic, &f).is_err());
        assert!(LandmarkNme::new(generic, Normalisation::InterPupil).is_err());
    }

    #[test]
    fn shifted_copy_has_error_shift_over_distance() {
        let scheme = LandmarkScheme::ibug68();
        let truth = ibug_face();
        let metric = LandmarkNme::new(scheme, Normalisation::InterPupil).unwrap();
        let shifted = truth.transformed(&crate::Similarity2 {
            a: 1.0,
            b: 0.0,
            tx: 3.0,
            ty: 4.0,
        });
        let e = metric.landmark_error(&truth, &shifted).unwrap();
        assert!((e.nme - 5.0 / 40.0).abs() < 1e-12, "{}", e.nme);
        assert!(e.per_point.iter().all(|&p| (p - 0.125).abs() < 1e-12));
        assert_eq!(metric.error(&truth, &truth).unwrap(), 0.0);
        assert!(metric.error(&truth, &Shape::zeros(5)).is_err());
    }

    #[test]
    fn parses_cli_names() {
        for (s, n) in [
            ("inter-pupil", Normalisation::InterPupil),
            ("inter-ocular", Normalisation::InterOcular),
            ("bbox", Normalisation::BBoxDiagonal),
        ] {
            assert_eq!(s.parse::<Normalisation>().unwrap(), n);
            assert_eq!(n.name().parse::<Normalisation>().unwrap(), n);
        }
        assert!("pupils-ish".parse::<Normalisation>().is_err());
    }
}
