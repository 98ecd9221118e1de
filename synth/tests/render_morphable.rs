//! The morphable face model through the renderer: a frontal face shows all its landmarks on
//! face pixels at the mesh's depth, and the recorded (u, e) rebuild the rendered mesh.

use facecap_synth::scene::morphable_face::MorphableFace;
use facecap_synth::scene::{self, FaceSource, SceneRanges};

#[test]
fn frontal_morphable_faces_show_every_inner_landmark_on_the_face() {
    let face = MorphableFace::new(12, 8, 7).expect("morphable model");
    let ranges = SceneRanges {
        yaw_deg: [0.0, 0.0],
        pitch_deg: [0.0, 0.0],
        roll_deg: [-10.0, 10.0],
        occluder_probability: 0.0,
        ..SceneRanges::default()
    };
    for seed in 0..3 {
        let p = scene::sample(seed, &face, &ranges);
        let r = scene::render(&face, &p, None, &ranges).expect("render");
        assert_eq!(r.landmarks.len(), 68);
        assert!(r.visible[17..].iter().all(|&v| v), "seed {seed}: {:?}", r.visible);
        let (w, h) = (r.width(), r.height());
        let mut depth_checked = 0;
        for (i, pt) in r.landmarks.points().enumerate().skip(17) {
            let k = pt[1].round() as usize * w + pt[0].round() as usize;
            assert!(r.materials[k].is_some(), "seed {seed} landmark {i} off the face");
            // Where the four pixel centres around the landmark see one smooth surface (no depth
            // step, as at the lips' inner edge), the vertex depth lies within theirs.
            let z = r.mesh_camera[r.landmark_vertices[i]][2];
            let (x0, y0) = (pt[0].floor() as usize, pt[1].floor() as usize);
            if x0 + 1 >= w || y0 + 1 >= h {
                continue;
            }
            let d = [(x0, y0), (x0 + 1, y0), (x0, y0 + 1), (x0 + 1, y0 + 1)].map(|(x, y)| r.depth[y * w + x]);
            let lo = d.iter().copied().fold(f32::INFINITY, f32::min);
            let hi = d.iter().copied().fold(f32::NEG_INFINITY, f32::max);
            if hi - lo < 3.0 {
                assert!(
                    z > lo - 2.0 && z < hi + 2.0,
                    "seed {seed} landmark {i}: z {z} outside [{lo}, {hi}]"
                );
                depth_checked += 1;
            }
        }
        assert!(
            depth_checked > 30,
            "seed {seed}: only {depth_checked} depths checked"
        );
        // The parameters are the ground truth: rebuilding the mesh from (u, e, R, t) gives
        // the rendered camera-space vertices.
        let v = face.mesh(&p.identity, &p.expression);
        for (a, b) in v.iter().zip(&r.mesh_camera).step_by(97) {
            let c = scene::to_camera(&p.rotation, &p.translation, *a);
            assert!((0..3).all(|k| (c[k] - b[k]).abs() < 1e-3));
        }
    }
}
