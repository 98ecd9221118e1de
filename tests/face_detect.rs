//! The SeetaFace detector on rendered faces, and the detector-to-landmark-box mapping: its fit
//! recovers a known mapping exactly, it round-trips through its file and bad files are refused.

use facecap::runtime::face_detect::{iou, BoxMapping, FaceDetector, FaceDetectorParams};
use facecap::{BBox, Shape};
use facecap_synth::scene::morphable_face::MorphableFace;
use facecap_synth::scene::{shoot_batch, SceneRanges};
use image::GrayImage;

/// Frontal faces (|yaw| <= 15 degrees), unoccluded, with their tight landmark boxes.
fn frontal_faces(seeds: std::ops::Range<u64>) -> Vec<(GrayImage, BBox)> {
    frontal_shapes(seeds)
        .into_iter()
        .map(|(g, s)| (g, s.bbox()))
        .collect()
}

/// Frontal faces with their landmarks.
fn frontal_shapes(seeds: std::ops::Range<u64>) -> Vec<(GrayImage, Shape)> {
    let face = MorphableFace::new(12, 8, 7).expect("face model");
    let ranges = SceneRanges {
        width: 256,
        height: 256,
        yaw_deg: [-15.0, 15.0],
        pitch_deg: [-10.0, 10.0],
        roll_deg: [-10.0, 10.0],
        occluder_probability: 0.0,
        ..SceneRanges::default()
    };
    let seeds: Vec<u64> = seeds.collect();
    shoot_batch(&seeds, &face, &ranges)
        .into_iter()
        .map(|r| {
            let r = r.expect("render");
            let gray = image::DynamicImage::ImageRgb8(r.image).to_luma8();
            (gray, r.landmarks)
        })
        .collect()
}

#[test]
fn detector_finds_rendered_frontal_faces_and_the_mapped_box_overlaps_the_landmark_box() {
    let det = FaceDetector::new(&FaceDetectorParams::default()).expect("embedded model loads");
    let faces = frontal_faces(5000..5060);
    let target = |b: &BBox| b.scaled(1.10);
    // The best detection whose centre lies in the landmark box is the face's.
    let found: Vec<Option<BBox>> = faces
        .iter()
        .map(|(img, lm)| {
            det.detect(img).into_iter().map(|c| c.bbox).find(|b| {
                let [cx, cy] = b.centre();
                cx >= lm.x && cx <= lm.x + lm.width && cy >= lm.y && cy <= lm.y + lm.height
            })
        })
        .collect();
    let (learn, measure) = faces.split_at(30);
    let pairs: Vec<(BBox, BBox)> = learn
        .iter()
        .zip(&found)
        .filter_map(|((_, lm), d)| d.map(|d| (d, target(lm))))
        .collect();
    let mapping = BoxMapping::fit("landmark-box-x1.10", &pairs).unwrap();
    let mut hits = 0;
    for ((_, lm), d) in measure.iter().zip(&found[30..]) {
        if let Some(d) = d {
            if iou(&mapping.apply(d), &target(lm)) > 0.5 {
                hits += 1;
            }
        }
    }
    let n_found = found.iter().filter(|d| d.is_some()).count();
    println!("found {n_found}/60, mapped IoU > 0.5 on {hits}/30 held-out faces; {mapping:?}");
    // Measured (these seeds, default settings): 54 of 60 found; after the mapping 26 of the 30
    // held-out faces have IoU > 0.5 with the landmark box x1.10. The bounds leave room for
    // rounding differences between machines, not for a regression.
    assert!(n_found >= 50, "found only {n_found} of 60 frontal faces");
    assert!(
        hits >= 24,
        "mapped box overlaps the landmark box on only {hits} of 30"
    );
    // Nothing is found in a flat image.
    assert!(det
        .detect(&GrayImage::from_pixel(256, 256, image::Luma([128])))
        .is_empty());
    assert!(det.detect(&GrayImage::new(10, 10)).is_empty());
}

#[test]
fn detections_come_best_first_and_respect_the_threshold() {
    let faces = frontal_faces(6000..6004);
    let loose = FaceDetector::new(&FaceDetectorParams::new().score_threshold(0.5)).unwrap();
    let strict = FaceDetector::new(&FaceDetectorParams::new().score_threshold(4.0)).unwrap();
    for (img, _) in &faces {
        let all = loose.detect(img);
        assert!(all.windows(2).all(|w| w[0].score >= w[1].score));
        assert!(all.iter().all(|c| c.score >= 0.5));
        let few = strict.detect(img);
        assert!(few.len() <= all.len());
        assert!(few.iter().all(|c| c.score >= 4.0));
    }
}

fn known() -> BoxMapping {
    BoxMapping::new("test", 0.03, 0.12, 1.3, 1.45)
}

#[test]
fn mapping_fit_recovers_a_known_mapping_exactly_and_ignores_a_minority_of_outliers() {
    let m = known();
    let mut pairs: Vec<(BBox, BBox)> = (0..21)
        .map(|i| {
            let d = BBox::new(
                10.0 + 7.0 * i as f32,
                40.0 - i as f32,
                50.0 + 3.0 * i as f32,
                50.0 + 3.0 * i as f32,
            );
            (d, m.apply(&d))
        })
        .collect();
    let fit = BoxMapping::fit("test", &pairs).unwrap();
    for (a, b) in [
        (fit.dx, m.dx),
        (fit.dy, m.dy),
        (fit.scale_x, m.scale_x),
        (fit.scale_y, m.scale_y),
    ] {
        assert!((a - b).abs() < 1e-5, "{a} vs {b}");
    }
    assert_eq!(fit.pairs, 21);
    // Ten wrong pairs (other faces) against eleven right ones leave the medians on the truth.
    for (i, p) in pairs.iter_mut().take(10).enumerate() {
        p.1 = BBox::new(300.0 + i as f32, 5.0, 20.0 + i as f32, 90.0);
    }
    let robust = BoxMapping::fit("test", &pairs).unwrap();
    assert!(
        (robust.scale_x - m.scale_x).abs() < 0.05 && (robust.dy - m.dy).abs() < 0.05,
        "{robust:?}"
    );
    assert!(BoxMapping::fit("test", &[]).is_err());
    // Applying is the forward definition: centre shifted by (dx w, dy h), sides scaled.
    let d = BBox::new(0.0, 0.0, 100.0, 100.0);
    let t = m.apply(&d);
    assert!((t.centre()[0] - 53.0).abs() < 1e-4 && (t.centre()[1] - 62.0).abs() < 1e-4);
    assert!((t.width - 130.0).abs() < 1e-4 && (t.height - 145.0).abs() < 1e-4);
}

#[test]
fn mapping_file_round_trips_and_bad_files_are_refused_naming_file_and_key() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("face-box.json");
    known().save(&path).unwrap();
    assert_eq!(BoxMapping::load(&path).unwrap(), known());
    let text = std::fs::read_to_string(&path).unwrap();
    for (name, content, needle) in [
        (
            "kind.json",
            text.replace("facecap-box-mapping", "something-else"),
            "kind",
        ),
        (
            "version.json",
            text.replace("\"version\": 1", "\"version\": 9"),
            "version",
        ),
        ("scale.json", text.replace("1.3,", "-1.3,"), "scale_x"),
        ("shift.json", text.replace("0.12", "40.0"), "dy"),
        ("extra.json", text.replacen('{', "{\n  \"bogus\": 1,", 1), "bogus"),
        ("junk.json", "not json".to_string(), "junk.json"),
    ] {
        let p = dir.path().join(name);
        std::fs::write(&p, content).unwrap();
        let e = BoxMapping::load(&p).unwrap_err().to_string();
        assert!(e.contains(name) && e.contains(needle), "{name}: {e}");
    }
    assert!(BoxMapping::load(&dir.path().join("missing.json"))
        .unwrap_err()
        .to_string()
        .contains("missing.json"));
}

#[test]
fn extra_roll_searches_find_rolled_faces_the_upright_search_misses() {
    use imageproc::geometric_transformations::{warp, Border, Interpolation, Projection};
    let upright = FaceDetector::new(&FaceDetectorParams::default()).unwrap();
    let with_rolls =
        FaceDetector::new(&FaceDetectorParams::new().extra_rolls_deg(vec![-35.0, 35.0])).unwrap();
    let (mut n_upright, mut n_rolled, mut n_right_angle) = (0, 0, 0);
    let faces = frontal_shapes(7000..7020);
    for (img, shape) in &faces {
        // Roll the face by 35 degrees clockwise about the image centre, landmarks with it.
        let p = Projection::translate(128.0, 128.0)
            * Projection::rotate(35f32.to_radians())
            * Projection::translate(-128.0, -128.0);
        let rolled = warp(
            img,
            p,
            Interpolation::Bilinear,
            Border::Constant(image::Luma([0])),
        );
        let pts: Vec<[f32; 2]> = shape
            .points()
            .map(|[x, y]| {
                let (u, v) = p * (x, y);
                [u, v]
            })
            .collect();
        let lm = Shape::from_points(&pts).bbox();
        let inside = |b: &BBox| {
            let [x, y] = b.centre();
            x >= lm.x && x <= lm.x + lm.width && y >= lm.y && y <= lm.y + lm.height
        };
        if upright.detect(&rolled).iter().any(|c| inside(&c.bbox)) {
            n_upright += 1;
        }
        if let Some(c) = with_rolls.detect(&rolled).into_iter().find(|c| inside(&c.bbox)) {
            n_rolled += 1;
            if c.search_roll_deg == -35.0 {
                n_right_angle += 1;
            }
        }
    }
    println!("35-degree rolled faces: upright search {n_upright}/20, with roll searches {n_rolled}/20 ({n_right_angle} by the -35 search)");
    // Measured: upright 5 of 20, with the roll searches 17 of 20, all 17 by the -35 search.
    assert!(
        n_rolled >= n_upright + 5,
        "roll searches found {n_rolled}, upright {n_upright}"
    );
    assert!(
        n_right_angle * 2 > n_rolled,
        "{n_right_angle} of {n_rolled} by the undoing angle"
    );
}
