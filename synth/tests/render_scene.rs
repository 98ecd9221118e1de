//! Ground truth of rendered shots agrees with the image: landmarks on face pixels, depth at
//! the landmarks equal to the mesh's, occluded landmarks flagged, bit-exact determinism, and a
//! written dataset that `facecap::io::Dataset` reads back unchanged.

use facecap_synth::render::{Occluder, OccluderShape};
use facecap_synth::scene::test_head::TestHead;
use facecap_synth::scene::{self, rotation_from_euler, FaceSource, SceneParams, SceneRanges};

fn clean_ranges() -> SceneRanges {
    SceneRanges {
        occluder_probability: 0.0,
        blur_probability: 0.0,
        noise_sigma: [0.0, 0.0],
        jpeg_probability: 0.0,
        ..SceneRanges::default()
    }
}

fn with_pose(mut p: SceneParams, face: &dyn FaceSource, yaw: f32) -> SceneParams {
    // Re-aim the head but keep its centre where the sampler put it.
    let verts = face.mesh(&p.identity, &p.expression);
    let n = verts.len() as f32;
    let c = verts.iter().fold([0.0f32; 3], |a, v| {
        [a[0] + v[0] / n, a[1] + v[1] / n, a[2] + v[2] / n]
    });
    let old = scene::to_camera(&p.rotation, &p.translation, c);
    let r = rotation_from_euler(yaw, 0.0, 0.0);
    let m = r.matrix();
    p.rotation = [0, 1, 2].map(|i| [m[(i, 0)], m[(i, 1)], m[(i, 2)]]);
    let rc = scene::to_camera(&p.rotation, &[0.0; 3], c);
    p.translation = [old[0] - rc[0], old[1] - rc[1], old[2] - rc[2]];
    p.yaw = yaw;
    p.pitch = 0.0;
    p.roll = 0.0;
    p
}

#[test]
fn visible_landmarks_land_on_face_pixels_at_the_mesh_depth() {
    let face = TestHead::default();
    let ranges = clean_ranges();
    let (mut checked, mut depth_checked) = (0, 0);
    for seed in 0..6 {
        let p = scene::sample(seed, &face, &ranges);
        let r = scene::render(&face, &p, None, &ranges).expect("render");
        let (w, h) = (r.width(), r.height());
        for (i, pt) in r.landmarks.points().enumerate() {
            if !r.visible[i] {
                continue;
            }
            let (x, y) = (pt[0].round() as usize, pt[1].round() as usize);
            let z = r.mesh_camera[r.landmark_vertices[i]][2];
            let face_px = |xx: usize, yy: usize| r.materials[yy * w + xx].is_some_and(|m| m.is_face());
            let near: Vec<(usize, usize)> = (y.saturating_sub(1)..=(y + 1).min(h - 1))
                .flat_map(|yy| (x.saturating_sub(1)..=(x + 1).min(w - 1)).map(move |xx| (xx, yy)))
                .collect();
            assert!(
                near.iter().any(|&(xx, yy)| face_px(xx, yy)),
                "seed {seed} landmark {i} is off the face"
            );
            // The vertex depth lies within the depths of the four pixel centres around it
            // (where all four show the face; silhouette points have background among them).
            let (x0, y0) = (pt[0].floor() as usize, pt[1].floor() as usize);
            let quad = [(x0, y0), (x0 + 1, y0), (x0, y0 + 1), (x0 + 1, y0 + 1)];
            if quad.iter().all(|&(xx, yy)| xx < w && yy < h && face_px(xx, yy)) {
                let d: Vec<f32> = quad.iter().map(|&(xx, yy)| r.depth[yy * w + xx]).collect();
                let lo = d.iter().copied().fold(f32::INFINITY, f32::min);
                let hi = d.iter().copied().fold(f32::NEG_INFINITY, f32::max);
                assert!(
                    z > lo - 2.0 && z < hi + 2.0,
                    "seed {seed} landmark {i}: z {z} outside [{lo}, {hi}]"
                );
                depth_checked += 1;
            }
            checked += 1;
        }
    }
    assert!(checked > 150, "only {checked} visible landmarks checked");
    assert!(depth_checked > 100, "only {depth_checked} depths checked");
}

#[test]
fn rendering_is_bit_identical_for_a_seed_whatever_the_thread_count() {
    let face = TestHead::new(40, 60);
    let ranges = SceneRanges::default();
    let p = scene::sample(11, &face, &ranges);
    let one = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .expect("pool");
    let three = rayon::ThreadPoolBuilder::new()
        .num_threads(3)
        .build()
        .expect("pool");
    let a = one
        .install(|| scene::render(&face, &p, None, &ranges))
        .expect("render");
    let b = three
        .install(|| scene::render(&face, &scene::sample(11, &face, &ranges), None, &ranges))
        .expect("render");
    assert_eq!(a.image.as_raw(), b.image.as_raw());
    assert_eq!(
        a.depth.iter().map(|d| d.to_bits()).collect::<Vec<_>>(),
        b.depth.iter().map(|d| d.to_bits()).collect::<Vec<_>>()
    );
    assert_eq!(a.landmarks, b.landmarks);
    assert_eq!(a.visible, b.visible);
    let c = scene::render(&face, &scene::sample(12, &face, &ranges), None, &ranges).expect("render");
    assert_ne!(a.image.as_raw(), c.image.as_raw());
}

#[test]
fn an_occluder_over_a_landmark_hides_it_and_writes_its_depth() {
    let face = TestHead::default();
    let ranges = clean_ranges();
    let p = with_pose(scene::sample(3, &face, &ranges), &face, 0.0);
    let open = scene::render(&face, &p, None, &ranges).expect("render");
    let nose = 30;
    assert!(open.visible[nose]);
    let at = open.landmarks.point(nose);
    let mut q = p.clone();
    q.occluders = vec![Occluder {
        shape: OccluderShape::Bar {
            a: [at[0] - 20.0, at[1]],
            b: [at[0] + 20.0, at[1]],
            half_width: 4.0,
        },
        colour: [0.2, 0.3, 0.9],
        depth: 100.0,
    }];
    let hidden = scene::render(&face, &q, None, &ranges).expect("render");
    assert!(!hidden.visible[nose]);
    let w = hidden.width();
    let i = at[1].round() as usize * w + at[0].round() as usize;
    assert_eq!(hidden.depth[i], 100.0);
    // Landmarks far from the bar are untouched.
    assert_eq!(open.visible[36], hidden.visible[36]);
    assert_eq!(open.landmarks, hidden.landmarks);
}

#[test]
fn a_head_turned_away_hides_every_front_landmark() {
    let face = TestHead::default();
    let ranges = clean_ranges();
    let p = with_pose(scene::sample(5, &face, &ranges), &face, 180.0);
    let r = scene::render(&face, &p, None, &ranges).expect("render");
    assert!(r.visible[17..].iter().all(|v| !v), "{:?}", r.visible);
    let front = with_pose(p, &face, 0.0);
    let r = scene::render(&face, &front, None, &ranges).expect("render");
    assert!(r.visible[17..].iter().all(|&v| v), "{:?}", r.visible);
}

#[test]
fn a_written_dataset_reads_back_through_facecap_io() {
    let face = TestHead::new(40, 60);
    let dir = tempfile::tempdir().expect("tempdir");
    let spec = facecap_synth::dataset::DatasetSpec {
        out: dir.path().to_path_buf(),
        train: 3,
        test: 2,
        seed: 9,
        ranges: SceneRanges {
            width: 96,
            height: 96,
            ..SceneRanges::default()
        },
        bbox_jitter: 0.05,
    };
    let summary = facecap_synth::dataset::generate(&face, &spec).expect("dataset");
    assert_eq!((summary.train, summary.test), (3, 2));
    let ds = facecap::io::dataset::Dataset::open(dir.path(), &facecap::io::dataset::DatasetOptions::new())
        .expect("open");
    assert_eq!(ds.samples.len(), 5);
    for s in &ds.samples {
        let json = std::fs::read_to_string(s.image_path.with_extension("json")).expect("sidecar");
        let side: facecap_synth::dataset::Sidecar = serde_json::from_str(&json).expect("sidecar json");
        let again = scene::render(&face, &side.params, None, &spec.ranges).expect("render");
        for (a, b) in again.landmarks.points().zip(s.shape.points()) {
            assert!((a[0] - b[0]).abs() < 1e-3 && (a[1] - b[1]).abs() < 1e-3);
        }
        assert_eq!([s.bbox.x, s.bbox.y, s.bbox.width, s.bbox.height], side.bbox);
        let occluded = !side.params.occluders.is_empty();
        let mut want: Vec<String> =
            scene::subset_tags(side.params.yaw, occluded, side.params.extreme_expression)
                .into_iter()
                .map(String::from)
                .collect();
        want.push("full".into());
        want.sort();
        let mut got = s.subsets.clone();
        got.sort();
        got.dedup();
        assert_eq!(got, want, "{}", s.key);
    }
}

#[test]
fn batched_shots_equal_single_shots() {
    let face = TestHead::new(40, 60);
    let ranges = SceneRanges::default();
    let batch = scene::shoot_batch(&[4, 5, 6], &face, &ranges);
    for (seed, b) in [4u64, 5, 6].into_iter().zip(batch) {
        let b = b.expect("render");
        let s = scene::shoot(seed, &face, &ranges).expect("render");
        assert_eq!(b.image.as_raw(), s.image.as_raw());
        assert_eq!(b.params, s.params);
        assert_eq!(b.params, scene::sample(seed, &face, &ranges));
    }
}

#[test]
fn hair_fringe_and_glasses_come_from_their_own_stream_and_replay_from_the_parameters() {
    use facecap_synth::render::Material;
    let face = TestHead::default();
    let bald = clean_ranges();
    let dressed = SceneRanges {
        hair_probability: 1.0,
        hair_volume: [10.0, 20.0],
        fringe_probability: 1.0,
        glasses_probability: 1.0,
        ..clean_ranges()
    };
    for seed in 0..4u64 {
        let a = scene::sample(seed, &face, &dressed);
        let b = scene::sample(seed, &face, &bald);
        assert!(a.accessories.fringe && a.accessories.glasses);
        assert!(
            (10.0..=20.0).contains(&a.accessories.hair_volume),
            "{:?}",
            a.accessories
        );
        assert_eq!(b.accessories, Default::default());
        let mut same = a.clone();
        same.accessories = Default::default();
        assert_eq!(same, b, "the accessories draw from a stream of their own");

        let shot = scene::shoot(seed, &face, &dressed).expect("shoot");
        let plain = scene::shoot(seed, &face, &bald).expect("shoot");
        // The landmarks are the model's; accessories only hide some of them.
        assert_eq!(shot.landmarks, plain.landmarks);
        let count = |r: &scene::Render, m: Material| r.materials.iter().filter(|x| **x == Some(m)).count();
        assert!(count(&shot, Material::Hair) > 200, "seed {seed}: hair drawn");
        assert!(count(&shot, Material::Glasses) > 20, "seed {seed}: glasses drawn");
        assert_eq!(
            count(&plain, Material::Hair) + count(&plain, Material::Glasses),
            0
        );
        // A sidecar's parameters replay the image, accessories included.
        let replay = scene::render(&face, &shot.params, None, &dressed).expect("render");
        assert_eq!(replay.image, shot.image);
    }
}
