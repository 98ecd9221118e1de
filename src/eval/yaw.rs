//! The yaw-sign label of a face, the ground truth of the descent-domain table (thesis Table
//! 3.1): from the sample's sidecar JSON (`yaw`, or `pose.yaw`, degrees or radians: only the sign
//! is used) when present; otherwise estimated from the ground-truth landmarks: for iBUG 68
//! points, the nose tip (30) against the midpoint of the outer jaw points (0, 16), for 5 points
//! the nose (2) against the midpoint of the eyes. A face whose nose lies to the image-right of
//! the midline is labelled "right".

use crate::io::Sample;
use crate::LandmarkScheme;

/// The yaw sign of a sample: `Some(true)` when it faces image-right.
pub fn yaw_sign(sample: &Sample, scheme: &LandmarkScheme) -> Option<bool> {
    if let Some(meta) = &sample.meta {
        let yaw = meta
            .get("yaw")
            .or_else(|| meta.get("pose").and_then(|p| p.get("yaw")));
        if let Some(v) = yaw.and_then(|v| v.as_f64()) {
            return (v != 0.0).then_some(v > 0.0);
        }
    }
    let s = &sample.shape;
    let (nose, a, b) = match (scheme.name.as_str(), s.len()) {
        ("ibug68", 68) => (30, 0, 16),
        ("five", 5) => (2, 0, 1),
        _ => return None,
    };
    let mid = 0.5 * (s.point(a)[0] + s.point(b)[0]);
    let off = s.point(nose)[0] - mid;
    (off != 0.0).then_some(off > 0.0)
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
        assert_eq!(yaw_sign(&sample(s, None), &LandmarkScheme::generic(5)), None);
    }
}
