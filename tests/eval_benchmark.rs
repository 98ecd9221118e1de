//! The evaluator end to end on small datasets with known answers.

use facecap::eval::report::{write_report, ReportContext};
use facecap::eval::table::{overview_table, subset_table};
use facecap::eval::{evaluate, load_prediction_folder, EvalOptions, MethodPredictions, Normalisation};
use facecap::io::{write_pts, Dataset, DatasetOptions};
use facecap::{Shape, Similarity2};
use std::path::Path;

/// A 68-point face with pupils 40 px apart (exact in f32), scaled by `s`.
fn face(s: f32) -> Shape {
    let mut f = Shape::zeros(68);
    for i in 0..68 {
        f.set_point(i, [s * (10.0 + i as f32), s * (100.0 + (i % 5) as f32)]);
    }
    let ring = [
        [-5.0, 0.0],
        [-2.0, -3.0],
        [2.0, -3.0],
        [5.0, 0.0],
        [2.0, 3.0],
        [-2.0, 3.0],
    ];
    for (k, d) in ring.iter().enumerate() {
        f.set_point(36 + k, [s * (30.0 + d[0]), s * (40.0 + d[1])]);
        f.set_point(42 + k, [s * (70.0 + d[0]), s * (40.0 + d[1])]);
    }
    f
}

fn shift(s: &Shape, dx: f32, dy: f32) -> Shape {
    s.transformed(&Similarity2 {
        a: 1.0,
        b: 0.0,
        tx: dx,
        ty: dy,
    })
}

/// Four faces (IPD 40, 80, 40, 80 px) in a 300-W-like tree: two in lfpw/testset, two in ibug.
fn dataset(root: &Path) -> Dataset {
    for (i, rel) in [
        "lfpw/testset/a.png",
        "lfpw/testset/b.png",
        "ibug/c.png",
        "ibug/d.png",
    ]
    .iter()
    .enumerate()
    {
        let img = root.join(rel);
        std::fs::create_dir_all(img.parent().unwrap()).unwrap();
        image::GrayImage::new(256, 256).save(&img).unwrap();
        write_pts(img.with_extension("pts"), &face(1.0 + (i % 2) as f32)).unwrap();
    }
    Dataset::open(root, &DatasetOptions::default()).unwrap()
}

#[test]
fn ground_truth_scores_zero_and_a_shift_scores_d_over_ipd() {
    let dir = tempfile::tempdir().unwrap();
    let ds = dataset(dir.path());
    let spec = EvalOptions::default().check().unwrap();
    let truth = MethodPredictions {
        name: "truth".into(),
        preds: ds.samples.iter().map(|s| Some(s.shape.clone())).collect(),
    };
    // Shift by (3, 4): every point is 5 px off, so NME = 5 / IPD exactly.
    let shifted = MethodPredictions {
        name: "shifted".into(),
        preds: ds
            .samples
            .iter()
            .map(|s| Some(shift(&s.shape, 3.0, 4.0)))
            .collect(),
    };
    let eval = evaluate(&ds, &[truth, shifted], &spec).unwrap();
    let all: Vec<usize> = (0..4).collect();
    let zero = eval.methods[0].stats(&all, 0.08);
    assert_eq!(
        (zero.mean, zero.median, zero.std, zero.failure_rate, zero.auc),
        (0.0, 0.0, 0.0, 0.0, 1.0)
    );
    let nmes: Vec<f64> = eval.methods[1]
        .nmes(&all)
        .into_iter()
        .map(Option::unwrap)
        .collect();
    assert_eq!(nmes, [5.0 / 40.0, 5.0 / 80.0, 5.0 / 40.0, 5.0 / 80.0]);
    let s = eval.methods[1].stats(&all, 0.08);
    assert_eq!(s.mean, (0.125 + 0.0625) / 2.0);
    assert_eq!(s.failure_rate, 0.5);
    // Two images at 0.0625 below the threshold: AUC = 2 (0.08 - 0.0625) / (4 * 0.08).
    assert!((s.auc - 2.0 * (0.08 - 0.0625) / 0.32).abs() < 1e-15);
    // Per landmark: every landmark has the same mean error.
    assert!(eval.methods[1]
        .per_landmark_mean(&all)
        .iter()
        .all(|&e| (e - s.mean).abs() < 1e-15));

    // Inter-ocular: the outer corners are 50 (or 100) px apart.
    let spec_io = EvalOptions::new()
        .norm(Normalisation::InterOcular)
        .check()
        .unwrap();
    let shifted = MethodPredictions {
        name: "shifted".into(),
        preds: ds
            .samples
            .iter()
            .map(|s| Some(shift(&s.shape, 3.0, 4.0)))
            .collect(),
    };
    let e = evaluate(&ds, &[shifted], &spec_io).unwrap();
    assert_eq!(e.methods[0].nmes(&[0, 1]), [Some(0.1), Some(0.05)]);
}

#[test]
fn missing_predictions_are_failures_and_the_ced_ends_below_one() {
    let dir = tempfile::tempdir().unwrap();
    let ds = dataset(dir.path());
    let spec = EvalOptions::default().check().unwrap();
    let mut preds: Vec<Option<Shape>> = ds
        .samples
        .iter()
        .map(|s| Some(shift(&s.shape, 0.0, 1.0)))
        .collect();
    // Samples are in path order: ibug/c, ibug/d, lfpw/testset/a, lfpw/testset/b.
    preds[0] = None;
    let mut diverged = shift(&ds.samples[1].shape, 0.0, 0.0);
    diverged.set_point(0, [f32::NAN, 0.0]);
    preds[1] = Some(diverged);
    let eval = evaluate(
        &ds,
        &[MethodPredictions {
            name: "m".into(),
            preds,
        }],
        &spec,
    )
    .unwrap();
    let all: Vec<usize> = (0..4).collect();
    let m = &eval.methods[0];
    let s = m.stats(&all, 0.08);
    assert_eq!((s.n, s.n_missing), (4, 2));
    assert_eq!(s.failure_rate, 0.5);
    assert_eq!(m.missing(&all), [0, 1]);
    let ced = m.ced(&all);
    let sampled = ced.sampled(1.0, 1000);
    assert!(
        sampled.windows(2).all(|w| w[1].1 >= w[0].1),
        "CED must not decrease"
    );
    assert_eq!(sampled.last().unwrap().1, 0.5);
    assert_eq!(ced.fraction_at(f64::MAX), 0.5);
    // Subsets of the 300-W layout: common = lfpw testset, challenging = ibug, full = both.
    let names: Vec<&str> = eval.subsets.iter().map(|s| s.name.as_str()).collect();
    assert_eq!(names, ["full", "common", "challenging", "ibug", "lfpw"]);
    let challenging = eval.subset("challenging").unwrap();
    assert_eq!(m.stats(&challenging.indices, 0.08).failure_rate, 1.0);
    let common = eval.subset("common").unwrap();
    assert_eq!(m.stats(&common.indices, 0.08).failure_rate, 0.0);
}

#[test]
fn wrong_point_count_and_duplicate_names_are_errors() {
    let dir = tempfile::tempdir().unwrap();
    let ds = dataset(dir.path());
    let spec = EvalOptions::default().check().unwrap();
    let mut preds: Vec<Option<Shape>> = ds.samples.iter().map(|s| Some(s.shape.clone())).collect();
    preds[3] = Some(Shape::zeros(5));
    let e = evaluate(
        &ds,
        &[MethodPredictions {
            name: "m".into(),
            preds,
        }],
        &spec,
    )
    .unwrap_err();
    assert!(e.to_string().contains("lfpw/testset/b"), "{e}");
    let ok = MethodPredictions {
        name: "m".into(),
        preds: vec![None; 4],
    };
    assert!(evaluate(&ds, &[ok.clone(), ok], &spec).is_err());
    assert!(EvalOptions::new().threshold(0.0).check().is_err());
    assert!(EvalOptions::new().threshold(0.08).ced_max(0.05).check().is_err());
}

#[test]
fn prediction_folders_match_by_path_or_stem_and_reports_are_complete() {
    let dir = tempfile::tempdir().unwrap();
    let ds = dataset(&dir.path().join("data"));
    let gt = |key: &str| ds.samples.iter().find(|s| s.key == key).unwrap().shape.clone();
    // By relative path for a, by stem for b (flat folder) and c (`c.png.pts`); d missing; one stray.
    let pred = dir.path().join("pred");
    std::fs::create_dir_all(pred.join("lfpw/testset")).unwrap();
    std::fs::create_dir_all(pred.join("ibug")).unwrap();
    write_pts(
        pred.join("lfpw/testset/a.pts"),
        &shift(&gt("lfpw/testset/a"), 3.0, 4.0),
    )
    .unwrap();
    write_pts(pred.join("b.pts"), &gt("lfpw/testset/b")).unwrap();
    write_pts(pred.join("ibug/c.png.pts"), &gt("ibug/c")).unwrap();
    write_pts(pred.join("stray.pts"), &gt("ibug/c")).unwrap();
    let (m, load) = load_prediction_folder("m", &pred, &ds).unwrap();
    assert_eq!(
        m.preds.iter().map(Option::is_some).collect::<Vec<_>>(),
        [true, false, true, true]
    );
    assert_eq!(load.unmatched, [pred.join("stray.pts")]);

    let spec = EvalOptions::default().check().unwrap();
    let eval = evaluate(&ds, &[m], &spec).unwrap();
    let md = subset_table(&eval, eval.subset("common").unwrap()).to_markdown();
    // a: 5/40 = 12.50 %, b: 0 -> mean 6.25 %, median 6.25 %, std 6.25 %, failure 50 %.
    assert!(
        md.contains("|         6.25 |           6.25 |        6.25 |            50.00 |"),
        "{md}"
    );
    let overview = overview_table(&eval).to_csv();
    // Columns full, common, challenging, ibug, lfpw; full = mean of 12.5 %, 0, 0 (d missing).
    let full = 100.0 * ((0.125f64 + 0.0 + 0.0) / 3.0);
    assert_eq!(
        overview.lines().next().unwrap(),
        "method,full,common,challenging,ibug,lfpw"
    );
    assert_eq!(
        overview.lines().nth(1).unwrap(),
        format!("m,{full},6.25,0,0,6.25")
    );

    let out = dir.path().join("report");
    let summary = write_report(&out, &eval, &ReportContext::default()).unwrap();
    let text = std::fs::read_to_string(summary).unwrap();
    assert!(text.contains("1 missing: ibug/d"), "{text}");
    for f in [
        "ced.png",
        "ced.svg",
        "ced_common.png",
        "table_full.md",
        "table_full.csv",
        "table_common.json",
        "overview.md",
        "per_image.csv",
        "per_landmark.csv",
    ] {
        assert!(out.join(f).is_file(), "{f} missing");
    }
    // Full = c (0), a (12.5 %), b (0), d missing: the CED is 0.5 up to 12.5 %, then 0.75.
    let ced = std::fs::read_to_string(out.join("ced.csv")).unwrap();
    assert_eq!(ced.lines().next().unwrap(), "error,m");
    assert_eq!(ced.lines().nth(1).unwrap(), "0,0.5");
    assert_eq!(ced.lines().count(), 2 + 100);
    assert!(ced.lines().all(|l| !l.ends_with(",0.75")));
    let per_image = std::fs::read_to_string(out.join("per_image.csv")).unwrap();
    assert_eq!(per_image.lines().count(), 5);
    assert!(per_image.contains("ibug/d,m,,missing"));
    assert!(per_image.contains("lfpw/testset/a,m,0.125,failure"));

    // A prediction with the wrong point count names the file.
    write_pts(pred.join("ibug/d.pts"), &Shape::zeros(67)).unwrap();
    let e = load_prediction_folder("m", &pred, &ds).unwrap_err().to_string();
    assert!(e.contains("d.pts") && e.contains("67"), "{e}");
}

#[test]
fn written_prediction_folders_load_back_identically() {
    let dir = tempfile::tempdir().unwrap();
    let ds = dataset(&dir.path().join("data"));
    let mut preds: Vec<Option<Shape>> = ds
        .samples
        .iter()
        .map(|s| Some(shift(&s.shape, 0.3, -1.7)))
        .collect();
    preds[2] = None;
    let m = MethodPredictions {
        name: "m".into(),
        preds,
    };
    let out = dir.path().join("pred");
    assert_eq!(facecap::eval::write_prediction_folder(&out, &ds, &m).unwrap(), 3);
    assert!(out.join("ibug/c.pts").is_file() && !out.join("lfpw/testset/a.pts").exists());
    let (back, load) = load_prediction_folder("m", &out, &ds).unwrap();
    assert_eq!(back, m);
    assert!(load.unmatched.is_empty());
}
