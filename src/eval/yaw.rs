//! The yaw label of a face, the ground truth of the descent-domain table (thesis Table 3.1):
//! from the sample's sidecar JSON (`yaw`, `params.yaw` as `facesynth` writes it, or `pose.yaw`;
//! degrees) when present; otherwise estimated from the ground-truth landmarks: for iBUG 68
//! points, the nose tip (30) against the midpoint of the outer jaw points (0, 16), for 5 points
//! the nose (2) against the midpoint of the eyes. A face whose nose lies to the image-right of
//! the midline is labelled "right".
//!
//! The landmark estimate of the angle reads the nose's offset `r` from the midline, in units of
//! half the jaw (or eye) width, as `r = k sin(yaw)`: a nose tip standing in front of the jaw
//! line. `k` was fitted against the yaw of the project's 3D fit of the same 68 annotations on
//! the 805 faces of `../shared/data/lfpw/trainset` (docs/landmark-accuracy.md section 10): 1.53
//! for the jaw (median 1.8 degrees from the fit, 90th percentile 5.4), 1.47 for the eyes (4.1 and
//! 12.7 degrees). It sorts faces into near-frontal and turned ones; it is not a pose estimator.

use crate::io::Sample;
use crate::LandmarkScheme;

/// Nose offset per unit of `sin(yaw)` (module doc), iBUG 68 (jaw) and 5 points (eyes).
const NOSE_DEPTH_JAW: f64 = 1.53;
const NOSE_DEPTH_EYES: f64 = 1.47;

/// A face's yaw: the side it faces and, where it can be told, by how much.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct YawLabel {
    /// Faces image-right (sidecar: positive yaw).
    pub right: bool,
    /// |yaw| in degrees: the sidecar's, or the landmark estimate (module doc).
    pub degrees: f64,
}

/// The yaw sign of a sample: `Some(true)` when it faces image-right.
pub fn yaw_sign(sample: &Sample, scheme: &LandmarkScheme) -> Option<bool> {
    yaw_label(sample, scheme).map(|l| l.right)
}

/// The yaw label of a sample; `None` when neither the sidecar nor the scheme tells it, or the
/// face is exactly frontal.
pub fn yaw_label(sample: &Sample, scheme: &LandmarkScheme) -> Option<YawLabel> {
    if let Some(meta) = &sample.meta {
        let yaw = meta.get("yaw").or_else(|| {
            ["params", "pose"]
                .iter()
                .find_map(|k| meta.get(*k).and_then(|p| p.get("yaw")))
        });
        if let Some(v) = yaw.and_then(|v| v.as_f64()) {
            return (v != 0.0).then_some(YawLabel {
                right: v > 0.0,
                degrees: v.abs(),
            });
        }
    }
    let s = &sample.shape;
    let (nose, a, b, k) = match (scheme.name.as_str(), s.len()) {
        ("ibug68", 68) => (30, 0, 16, NOSE_DEPTH_JAW),
        ("five", 5) => (2, 0, 1, NOSE_DEPTH_EYES),
        _ => return None,
    };
    let (xa, xb) = (s.point(a)[0] as f64, s.point(b)[0] as f64);
    let off = s.point(nose)[0] as f64 - 0.5 * (xa + xb);
    let half = 0.5 * (xb - xa).abs();
    if off == 0.0 || half <= 0.0 {
        return None;
    }
    Some(YawLabel {
        right: off > 0.0,
        degrees: (off.abs() / (k * half)).min(1.0).asin().to_degrees(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::io::BBoxSource;
    use crate::{BBox, Shape};

    fn sample(shape: Shape, meta: Option<serde_json::Value>) -> Sample {
        Sample {
            image_path: "a.png".into(),
            pts_path: "a.pts".into(),
            key: "a".into(),
            shape,
            bbox: BBox::new(0.0, 0.0, 1.0, 1.0),
            bbox_source: BBoxSource::Derived,
            subsets: vec![],
            meta,
            split: None,
            image_size: None,
        }
    }

    #[test]
    fn sidecar_yaw_wins_and_the_nose_decides_otherwise() {
        let five = LandmarkScheme::five_point();
        // Eyes at x = 0 and 10, nose at 7: right of the midline.
        let s = Shape::from_points(&[[0.0, 0.0], [10.0, 0.0], [7.0, 5.0], [2.0, 8.0], [8.0, 8.0]]);
        assert_eq!(yaw_sign(&sample(s.clone(), None), &five), Some(true));
        let left = serde_json::json!({ "pose": { "yaw": -0.3 } });
        assert_eq!(yaw_sign(&sample(s.clone(), Some(left)), &five), Some(false));
        assert_eq!(
            yaw_sign(&sample(s.clone(), Some(serde_json::json!({ "yaw": 0.0 }))), &five),
            None
        );
        let centred = Shape::from_points(&[[0.0, 0.0], [10.0, 0.0], [5.0, 5.0], [2.0, 8.0], [8.0, 8.0]]);
        assert_eq!(yaw_sign(&sample(centred, None), &five), None);
        assert_eq!(
            yaw_sign(&sample(s.clone(), None), &LandmarkScheme::generic(5)),
            None
        );
        // Nose 2 px right of the midline, half eye width 5: asin(0.4 / 1.47) = 15.79 degrees.
        let l = yaw_label(&sample(s.clone(), None), &five).unwrap();
        assert!(l.right && (l.degrees - 15.79).abs() < 0.01, "{l:?}");
        let sidecar = serde_json::json!({ "params": { "yaw": -31.5 } });
        assert_eq!(
            yaw_label(&sample(s, Some(sidecar)), &five),
            Some(YawLabel {
                right: false,
                degrees: 31.5
            })
        );
    }
}
