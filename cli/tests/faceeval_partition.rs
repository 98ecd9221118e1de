//! `faceeval partition` on rendered faces whose yaw is known exactly (the sidecar's): every face
//! and its mirror image are listed with opposite sides and the same angle, the accuracy rows are
//! what the per-face domains give, and a GSDM-SC's first-stage split follows the yaw sign of the
//! turned faces. Renders 120 faces and trains a one-stage GSDM-SC with the binaries (~5 s).

mod common;

use common::run_ok as run;
use std::collections::BTreeMap;

#[test]
fn partition_lists_faces_and_mirrors_and_its_split_follows_yaw() {
    let dir = tempfile::tempdir().unwrap();
    let r = dir.path();
    std::fs::write(
        r.join("synth.toml"),
        "[dataset]\ntrain = 80\ntest = 40\nsize = 128\nseed = 3\n\
         [pose]\nyaw = [-40.0, 40.0]\npitch = [-10.0, 10.0]\nroll = [-10.0, 10.0]\n",
    )
    .unwrap();
    std::fs::write(
        r.join("gsdm.toml"),
        "output = \"sc.bin\"\npartition = \"sign-correlation\"\nstages = 1\nlambda = 1.0\n\
         feature_components = 32\npca_samples = 400\n\
         [dataset]\npath = \"faces/trainset\"\nmirror = true\n[perturbations]\ncount = 3\n",
    )
    .unwrap();
    run(
        env!("CARGO_BIN_EXE_facesynth"),
        &["dataset", "--config", "synth.toml", "--out", "faces"],
        r,
    );
    run(
        env!("CARGO_BIN_EXE_facetrain"),
        &["--quiet", "gsdm", "--config", "gsdm.toml"],
        r,
    );
    run(
        env!("CARGO_BIN_EXE_faceeval"),
        &[
            "partition",
            "--model",
            "sc.bin",
            "--dataset",
            "faces/testset",
            "--mirror",
            "--min-yaw",
            "0,15",
            "--out",
            "p",
        ],
        r,
    );

    // The sidecar's yaw of every test face.
    let mut truth = BTreeMap::new();
    for e in std::fs::read_dir(r.join("faces/testset")).unwrap() {
        let p = e.unwrap().path();
        if p.extension().is_some_and(|x| x == "json") {
            let v: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&p).unwrap()).unwrap();
            let yaw = v["params"]["yaw"].as_f64().expect("sidecar params.yaw");
            truth.insert(p.file_stem().unwrap().to_string_lossy().to_string(), yaw);
        }
    }
    assert_eq!(truth.len(), 40);

    let mut faces = csv::Reader::from_path(r.join("p/partition_faces.csv")).unwrap();
    let header: Vec<String> = faces.headers().unwrap().iter().map(String::from).collect();
    assert_eq!(
        header,
        ["model", "face", "mirrored", "side", "yaw_deg", "stage1_domain"]
    );
    // face -> [(mirrored, right, degrees, domain)]
    let mut by_face: BTreeMap<String, Vec<(bool, bool, f64, usize)>> = BTreeMap::new();
    for row in faces.records() {
        let row = row.unwrap();
        by_face.entry(row[1].to_string()).or_default().push((
            row[2].parse().unwrap(),
            &row[3] == "right",
            row[4].parse().unwrap(),
            row[5].parse().unwrap(),
        ));
    }
    assert_eq!(by_face.len(), 40);
    let mut rows = vec![];
    for (key, views) in &by_face {
        let yaw = truth[key.rsplit('/').next().unwrap()];
        assert_eq!(views.len(), 2, "{key}: the face and its mirror");
        let (plain, mirror) = (views[0], views[1]);
        assert!(!plain.0 && mirror.0, "{key}: {views:?}");
        assert_eq!(plain.1, yaw > 0.0, "{key}: side of yaw {yaw}");
        assert_eq!(mirror.1, !plain.1, "{key}: the mirror faces the other way");
        assert!(
            (plain.2 - yaw.abs()).abs() < 0.01 && plain.2 == mirror.2,
            "{key}: {views:?} against {yaw}"
        );
        rows.extend([plain, mirror]);
    }

    // The accuracy rows, recomputed: naming chosen on all faces, kept for the turned ones.
    let agree = |sub: &[&(bool, bool, f64, usize)]| {
        sub.iter().filter(|v| (v.3 & 1 == 1) == v.1).count() as f64 / sub.len() as f64
    };
    let all: Vec<_> = rows.iter().collect();
    let flip = agree(&all) < 0.5;
    let turned: Vec<_> = rows.iter().filter(|v| v.2 >= 15.0).collect();
    let expect = |sub: &[&(bool, bool, f64, usize)]| if flip { 1.0 - agree(sub) } else { agree(sub) };
    let mut acc = csv::Reader::from_path(r.join("p/partition.csv")).unwrap();
    let got: Vec<(f64, usize, f64)> = acc
        .records()
        .map(|row| {
            let row = row.unwrap();
            (
                row[3].parse().unwrap(),
                row[4].parse().unwrap(),
                row[5].parse().unwrap(),
            )
        })
        .collect();
    assert_eq!(got.len(), 2, "{got:?}");
    assert_eq!((got[0].0, got[0].1), (0.0, 80));
    assert_eq!((got[1].0, got[1].1), (15.0, turned.len()));
    assert!((got[0].2 - expect(&all)).abs() < 1e-4, "{got:?}");
    assert!((got[1].2 - expect(&turned)).abs() < 1e-4, "{got:?}");
    // The first canonical direction follows yaw on the faces turned 15 degrees or more.
    assert!(turned.len() >= 30 && got[1].2 >= 0.8, "{got:?}");
}
