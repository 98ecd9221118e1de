//! The landmark error the field reports (300-W protocol), defined once for training logs and the
//! evaluator: the mean point-to-point Euclidean distance between prediction and ground truth,
//! divided by a normalising distance of the ground truth. It sits below `train` and `eval` (and
//! `eval::metrics` re-exports it), so both score a face with the same arithmetic.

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
    /// The default for a scheme: inter-pupil where it has pupils, else the box diagonal.
    pub fn for_scheme(scheme: &LandmarkScheme) -> Normalisation {
        if scheme.has_pupils() {
            Normalisation::InterPupil
        } else {
            Normalisation::BBoxDiagonal
        }
    }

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

/// The normalising distance of training logs: the scheme's default normalisation
/// ([`Normalisation::for_scheme`]), falling back to the landmark box diagonal (at least 1e-3 px)
/// where the annotation is degenerate, so a log never divides by zero.
pub fn normalising_distance(scheme: &LandmarkScheme, truth: &Shape) -> f64 {
    Normalisation::for_scheme(scheme)
        .distance(scheme, truth)
        .unwrap_or_else(|_| (truth.bbox().diagonal() as f64).max(1e-3))
}

/// NME of one face: the mean point-to-point distance (f64) divided by `distance`.
pub fn normalised_error(pred: &Shape, truth: &Shape, distance: f64) -> f64 {
    let sum: f64 = pred.points().zip(truth.points()).map(|(p, q)| dist(p, q)).sum();
    // Average in pixels first, divide once: a uniform shift d gives exactly d / distance.
    sum / pred.len().max(1) as f64 / distance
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
        let pixels = point_errors(pred, truth)?;
        let nme = normalised_error(pred, truth, d);
        let per_point: Vec<f64> = pixels.into_iter().map(|e| e / d).collect();
        Ok(LandmarkError {
            nme,
            per_point,
            norm_distance: d,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn training_distance_is_the_scheme_default_with_a_box_fallback() {
        let five = LandmarkScheme::five_point();
        let f = Shape::from_points(&[[0.0, 0.0], [3.0, 4.0], [1.0, 8.0], [0.0, 8.0], [3.0, 8.0]]);
        assert_eq!(normalising_distance(&five, &f), 5.0);
        // Coincident pupils: the box diagonal (3 x 8) instead of a zero distance.
        let g = Shape::from_points(&[[0.0, 0.0], [0.0, 0.0], [1.0, 8.0], [0.0, 8.0], [3.0, 8.0]]);
        assert_eq!(normalising_distance(&five, &g), (3.0f32.hypot(8.0)) as f64);
        let generic = LandmarkScheme::generic(5);
        assert_eq!(Normalisation::for_scheme(&generic), Normalisation::BBoxDiagonal);
        assert_eq!(normalising_distance(&generic, &f), (9.0f64 + 64.0).sqrt());
    }

    #[test]
    fn normalised_error_of_a_shifted_copy_by_hand() {
        let a = Shape::from_points(&[[0.0, 0.0], [10.0, 0.0]]);
        let b = Shape::from_points(&[[3.0, 4.0], [10.0, 0.0]]);
        // Distances 5 and 0: mean 2.5, over 10.
        assert_eq!(normalised_error(&b, &a, 10.0), 0.25);
    }
}
