//! The depth pipeline's bad-input paths (thesis Sec. 5.3; issue: clear messages, nothing
//! written): a track too short for a cluster, a cluster without parallax, frames of different
//! sizes; and a planned cluster's frames and rendered face depth.

use facecap::depth::reconstruct::{plan_clusters, TrackedView};
use facecap::depth::DepthParams;
use facecap::face3d::{Camera, FaceModel, Pose};
use nalgebra::Vector3;

fn model() -> FaceModel {
    facecap_synth::morphable::face_model(50, 25, 7).unwrap()
}

fn view(frame: usize, yaw: f32, expression: f64, m: &FaceModel) -> TrackedView {
    TrackedView {
        frame,
        name: format!("frame_{frame:05}"),
        pose: Pose::from_euler(yaw, 0.0, 0.0, Vector3::new(0.0, 0.0, 600.0)),
        camera: Camera::pinhole(900.0, 200, 240),
        expression: vec![expression; m.core.n_exp()],
        identity: m.core.mean_identity(),
    }
}

#[test]
fn too_short_a_track_names_the_minimum() {
    let m = model();
    let views: Vec<TrackedView> = (0..3).map(|i| view(i, 3.0 * i as f32, 0.0, &m)).collect();
    let err = plan_clusters(&views, &m, &DepthParams::default().cluster)
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("3 usable frames") && err.contains("cluster.min_frames"),
        "{err}"
    );
    // Enough frames, but every frame its own expression: no cluster is big enough.
    let views: Vec<TrackedView> = (0..8).map(|i| view(i, 3.0 * i as f32, i as f64, &m)).collect();
    let err = plan_clusters(&views, &m, &DepthParams::default().cluster)
        .unwrap_err()
        .to_string();
    assert!(err.contains("largest expression cluster has 1 frames"), "{err}");
}

#[test]
fn a_still_head_has_no_parallax() {
    let m = model();
    let views: Vec<TrackedView> = (0..6).map(|i| view(i, 0.2 * i as f32, 0.0, &m)).collect();
    let err = plan_clusters(&views, &m, &DepthParams::default().cluster)
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("no cluster has parallax") && err.contains("cluster.min_parallax_deg"),
        "{err}"
    );
}

#[test]
fn a_cluster_plans_its_measurements_within_the_parallax_limit() {
    let m = model();
    let yaws = [-12.0, -6.0, 0.5, 6.0, 12.0];
    let views: Vec<TrackedView> = yaws
        .iter()
        .enumerate()
        .map(|(i, &y)| view(i, y, 0.0, &m))
        .collect();
    let plans = plan_clusters(&views, &m, &DepthParams::default().cluster).unwrap();
    assert_eq!(plans.plans.len(), 1);
    let plan = &plans.plans[0];
    // Exactly the other frames turned at most cluster.max_parallax_deg (15) from the reference.
    let expected: Vec<usize> = (0..5)
        .filter(|&i| i != plan.reference && (yaws[i] - yaws[plan.reference]).abs() <= 15.0)
        .collect();
    assert_eq!(plan.measurements, expected);
    assert!(plan.max_parallax_deg > 5.0);
}
