//! Per-sample errors for the evaluator. The landmark error the field reports (300-W protocol)
//! is defined once in `crate::metrics`, below training and evaluation, and re-exported here.
//!
//! The [`SampleMetric`] trait keeps this layer open for other per-sample errors (mesh error, pose
//! error, depth RMSE): anything that maps one prediction and its truth to one non-negative number
//! feeds the same statistics, CED and tables.

pub use crate::metrics::{
    normalised_error, normalising_distance, point_errors, LandmarkError, LandmarkNme, Normalisation,
};
use crate::{Error, Result, Shape};

/// One per-sample error: a prediction and its truth to one non-negative number (smaller is better).
pub trait SampleMetric {
    type Truth;
    type Prediction;
    /// Column and axis name (`NME (inter-pupil)`, `mesh error (mm)`, ...).
    fn name(&self) -> String;
    fn error(&self, truth: &Self::Truth, pred: &Self::Prediction) -> Result<f64>;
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

/// Mean Euclidean distance between corresponding mesh vertices, in the mesh's units
/// (3D reconstruction error once both meshes share a frame).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct MeshVertexError;

impl SampleMetric for MeshVertexError {
    type Truth = Vec<[f32; 3]>;
    type Prediction = Vec<[f32; 3]>;

    fn name(&self) -> String {
        "mean vertex error".into()
    }

    fn error(&self, truth: &Vec<[f32; 3]>, pred: &Vec<[f32; 3]>) -> Result<f64> {
        if truth.len() != pred.len() || truth.is_empty() {
            return Err(Error::Dimension {
                context: "mesh vertices, prediction vs truth".into(),
                expected: truth.len(),
                got: pred.len(),
            });
        }
        let sum: f64 = truth
            .iter()
            .zip(pred)
            .map(|(a, b)| {
                (0..3)
                    .map(|k| (a[k] as f64 - b[k] as f64).powi(2))
                    .sum::<f64>()
                    .sqrt()
            })
            .sum();
        Ok(sum / truth.len() as f64)
    }
}

/// The mesh error of thesis Table 3.3: the mean distance between corresponding vertices once
/// both meshes are centred (with the focal length unknown, depth and hence translation are not
/// comparable; rotation, identity and expression are), divided by the ground truth's 3D
/// inter-pupil distance, the centroids of the `left_eye` and `right_eye` vertices.
pub fn centred_mesh_error(
    truth: &[[f32; 3]],
    pred: &[[f32; 3]],
    left_eye: &[usize],
    right_eye: &[usize],
) -> Result<f64> {
    if truth.len() != pred.len() || truth.is_empty() {
        return Err(Error::Dimension {
            context: "mesh vertices, prediction vs truth".into(),
            expected: truth.len(),
            got: pred.len(),
        });
    }
    let mean = |m: &[[f32; 3]], idx: &mut dyn Iterator<Item = usize>| -> Option<[f64; 3]> {
        let (mut acc, mut n) = ([0.0f64; 3], 0usize);
        for i in idx {
            let p = m.get(i)?;
            (0..3).for_each(|k| acc[k] += p[k] as f64);
            n += 1;
        }
        (n > 0).then(|| acc.map(|a| a / n as f64))
    };
    let eye = |idx: &[usize]| {
        mean(truth, &mut idx.iter().copied()).ok_or_else(|| {
            Error::invalid(
                "eye vertices",
                format!("{idx:?}"),
                "must be non-empty vertex indices",
            )
        })
    };
    let (l, r) = (eye(left_eye)?, eye(right_eye)?);
    let ipd = ((0..3).map(|k| (l[k] - r[k]).powi(2)).sum::<f64>()).sqrt();
    if ipd <= 0.0 {
        return Err(Error::numerical(
            "mesh error",
            "the eyes of the ground-truth mesh coincide",
        ));
    }
    Ok(centred_distance(truth, pred)? / ipd)
}

/// The mean distance between corresponding vertices once both meshes are centred, in the
/// meshes' units (the numerator of [`centred_mesh_error`]).
pub fn centred_distance(truth: &[[f32; 3]], pred: &[[f32; 3]]) -> Result<f64> {
    if truth.len() != pred.len() || truth.is_empty() {
        return Err(Error::Dimension {
            context: "mesh vertices, prediction vs truth".into(),
            expected: truth.len(),
            got: pred.len(),
        });
    }
    let centre = |m: &[[f32; 3]]| {
        let mut c = [0.0f64; 3];
        m.iter()
            .for_each(|p| (0..3).for_each(|k| c[k] += p[k] as f64 / m.len() as f64));
        c
    };
    let (ct, cp) = (centre(truth), centre(pred));
    let sum: f64 = truth
        .iter()
        .zip(pred)
        .map(|(a, b)| {
            (0..3)
                .map(|k| ((a[k] as f64 - ct[k]) - (b[k] as f64 - cp[k])).powi(2))
                .sum::<f64>()
                .sqrt()
        })
        .sum();
    Ok(sum / truth.len() as f64)
}

/// Geodesic angle between two rotations given as row-major 3x3 matrices, in degrees:
/// `acos((trace(R_t^T R_p) - 1) / 2)` (head-pose error).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct RotationError;

impl SampleMetric for RotationError {
    type Truth = [[f64; 3]; 3];
    type Prediction = [[f64; 3]; 3];

    fn name(&self) -> String {
        "rotation error (deg)".into()
    }

    fn error(&self, truth: &[[f64; 3]; 3], pred: &[[f64; 3]; 3]) -> Result<f64> {
        // trace(A^T B) = sum of elementwise products.
        let tr: f64 = (0..3)
            .flat_map(|i| (0..3).map(move |j| (i, j)))
            .map(|(i, j)| truth[i][j] * pred[i][j])
            .sum();
        let c = ((tr - 1.0) / 2.0).clamp(-1.0, 1.0);
        Ok(c.acos().to_degrees())
    }
}

/// Any metric over per-sample truths and optional predictions (`None` stays `None`, a missing
/// prediction), ready for [`super::ErrorStats`] and [`super::Ced`].
pub fn per_sample_errors<M: SampleMetric>(
    metric: &M,
    truths: &[M::Truth],
    preds: &[Option<M::Prediction>],
) -> Result<Vec<Option<f64>>> {
    if truths.len() != preds.len() {
        return Err(Error::Dimension {
            context: format!("{} predictions", metric.name()),
            expected: truths.len(),
            got: preds.len(),
        });
    }
    truths
        .iter()
        .zip(preds)
        .map(|(t, p)| p.as_ref().map(|p| metric.error(t, p)).transpose())
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::LandmarkScheme;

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
    fn centred_mesh_error_by_hand() {
        // Eyes 2 apart; the prediction is the truth shifted (ignored) with one vertex off by 1.
        let truth = vec![
            [-1.0, 0.0, 0.0],
            [1.0, 0.0, 0.0],
            [0.0, 1.0, 0.0],
            [0.0, -1.0, 0.0],
        ];
        let shifted: Vec<[f32; 3]> = truth.iter().map(|p| [p[0] + 5.0, p[1], p[2] - 3.0]).collect();
        assert!(centred_mesh_error(&truth, &shifted, &[0], &[1]).unwrap().abs() < 1e-12);
        let mut pred = truth.clone();
        pred[2][2] += 4.0;
        // Centroid moves by (0, 0, 1): vertex 2 is off by 3, the others by 1: mean 1.5, / 2.
        let e = centred_mesh_error(&truth, &pred, &[0], &[1]).unwrap();
        assert!((e - 0.75).abs() < 1e-12, "{e}");
        assert!(centred_mesh_error(&truth, &pred[..3], &[0], &[1]).is_err());
        assert!(centred_mesh_error(&truth, &pred, &[9], &[1]).is_err());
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
    fn three_d_metrics_by_hand() {
        let a = vec![[0.0, 0.0, 0.0], [1.0, 2.0, 2.0]];
        let b = vec![[3.0, 4.0, 0.0], [1.0, 2.0, 2.0]];
        assert_eq!(MeshVertexError.error(&a, &b).unwrap(), 2.5);
        assert!(MeshVertexError.error(&a, &b[..1].to_vec()).is_err());
        let id = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];
        let t = 30f64.to_radians();
        let rz = [[t.cos(), -t.sin(), 0.0], [t.sin(), t.cos(), 0.0], [0.0, 0.0, 1.0]];
        assert!(RotationError.error(&id, &id).unwrap().abs() < 1e-6);
        assert!((RotationError.error(&id, &rz).unwrap() - 30.0).abs() < 1e-9);
        let errs = per_sample_errors(&MeshVertexError, &[a.clone(), a], &[Some(b), None]).unwrap();
        assert_eq!(errs, [Some(2.5), None]);
        let stats = crate::eval::ErrorStats::new(&errs, 3.0);
        assert_eq!((stats.failure_rate, stats.n_missing), (0.5, 1));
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
