//! Dataset scanning: 300-W layout, synthetic sidecars, manifests, bad files, the real LFPW folder.

use facecap::io::{write_pts, BBoxSource, Dataset, DatasetOptions, SplitFilter};
use facecap::{BBox, Error, Shape};
use std::path::{Path, PathBuf};

fn face(n: usize, dx: f32) -> Shape {
    let pts: Vec<[f32; 2]> = (0..n)
        .map(|i| {
            let a = i as f32 / n as f32 * std::f32::consts::TAU;
            [50.0 + dx + 20.0 * a.cos(), 50.0 + 25.0 * a.sin()]
        })
        .collect();
    Shape::from_points(&pts)
}

fn png(path: &Path) {
    std::fs::create_dir_all(path.parent().unwrap()).unwrap();
    image::GrayImage::from_pixel(128, 128, image::Luma([90]))
        .save(path)
        .unwrap();
}

/// An image with its ground truth.
fn put(root: &Path, rel: &str, n: usize) -> PathBuf {
    let img = root.join(rel);
    png(&img);
    write_pts(img.with_extension("pts"), &face(n, rel.len() as f32)).unwrap();
    img
}

#[test]
fn three_hundred_w_layout_gives_splits_and_subsets() {
    let dir = tempfile::tempdir().unwrap();
    let r = dir.path();
    put(r, "lfpw/trainset/a.png", 68);
    put(r, "lfpw/testset/b.png", 68);
    put(r, "helen/testset/c.jpg", 68);
    put(r, "helen/trainset/d.png", 68);
    put(r, "ibug/e.png", 68);
    put(r, "afw/f.png", 68);
    std::fs::write(r.join("lfpw/testset/orphan.pts"), "ignored").unwrap();
    let ds = Dataset::open(r, &DatasetOptions::default()).unwrap();
    assert_eq!(ds.len(), 6);
    assert_eq!(ds.scheme.name, "ibug68");
    let keys: Vec<&str> = ds.samples.iter().map(|s| s.key.as_str()).collect();
    assert_eq!(
        keys,
        [
            "afw/f",
            "helen/testset/c",
            "helen/trainset/d",
            "ibug/e",
            "lfpw/testset/b",
            "lfpw/trainset/a"
        ]
    );
    assert_eq!(
        ds.subset_names(),
        ["afw", "challenging", "common", "full", "helen", "ibug", "lfpw"]
    );
    assert_eq!(ds.subset("common"), [1, 4]);
    assert_eq!(ds.subset("challenging"), [3]);
    assert_eq!(ds.subset("full"), [1, 3, 4]);
    assert_eq!(ds.samples[2].split.as_deref(), Some("train"));
    assert!(ds.samples.iter().all(|s| s.bbox_source == BBoxSource::Derived));
    assert_eq!(ds.samples[0].image_size, Some((128, 128)));

    let test = Dataset::open(r, &DatasetOptions::new().split(SplitFilter::Test)).unwrap();
    let keys: Vec<&str> = test.samples.iter().map(|s| s.key.as_str()).collect();
    assert_eq!(keys, ["helen/testset/c", "ibug/e", "lfpw/testset/b"]);
    assert_eq!(test.subset("full"), [0, 1, 2]);
    let train = Dataset::open(r, &DatasetOptions::new().split(SplitFilter::Train)).unwrap();
    assert_eq!(train.len(), 3);
    assert_eq!(train.samples[0].key, "afw/f");
    let train = Dataset::open(r.join("lfpw/trainset"), &DatasetOptions::default()).unwrap();
    assert_eq!(train.subset_names(), ["lfpw"]);
    assert_eq!(train.samples[0].split.as_deref(), Some("train"));
}

#[test]
fn synthetic_sidecars_give_boxes_tags_and_meta() {
    let dir = tempfile::tempdir().unwrap();
    let r = dir.path();
    let a = put(r, "testset/000001.png", 68);
    let b = put(r, "testset/000002.png", 68);
    put(r, "trainset/000003.png", 68);
    std::fs::write(
        a.with_extension("json"),
        r#"{"bbox": [10.5, 4, 30, 32], "subsets": ["common"], "pose": {"yaw": 0.3}}"#,
    )
    .unwrap();
    std::fs::write(
        b.with_extension("json"),
        r#"{"subsets": ["challenging"], "split": "test"}"#,
    )
    .unwrap();
    let ds = Dataset::open(r, &DatasetOptions::default()).unwrap();
    let s = &ds.samples[0];
    assert_eq!(s.bbox, BBox::new(10.5, 4.0, 30.0, 32.0));
    assert_eq!(s.bbox_source, BBoxSource::Sidecar);
    assert_eq!(s.subsets, ["common", "full"]);
    assert_eq!(s.meta.as_ref().unwrap()["pose"]["yaw"], 0.3);
    assert_eq!(ds.samples[1].bbox_source, BBoxSource::Derived);
    assert_eq!(ds.subset("full"), [0, 1]);
    assert_eq!(ds.subset("challenging"), [1]);
    assert_eq!(ds.samples[2].split.as_deref(), Some("train"));

    std::fs::write(b.with_extension("json"), r#"{"bbox": [1, 2, 3]}"#).unwrap();
    let e = Dataset::open(r, &DatasetOptions::default())
        .unwrap_err()
        .to_string();
    assert!(e.contains("000002.json") && e.contains("bbox"), "{e}");
    std::fs::write(b.with_extension("json"), "{\n  \"bbox\": [1, 2,\n").unwrap();
    let e = Dataset::open(r, &DatasetOptions::default()).unwrap_err();
    assert!(matches!(e, Error::Parse { line: 3, .. }), "{e}");
}

#[test]
fn manifest_lists_images_with_boxes_splits_and_tags() {
    let dir = tempfile::tempdir().unwrap();
    let r = dir.path();
    put(r, "imgs/x.png", 5);
    put(r, "imgs/y.png", 5);
    let z = r.join("imgs/z.png");
    png(&z);
    write_pts(r.join("gt/z_truth.pts"), &face(5, 0.0)).ok();
    std::fs::create_dir_all(r.join("gt")).unwrap();
    write_pts(r.join("gt/z_truth.pts"), &face(5, 0.0)).unwrap();
    put(r, "imgs/not_listed.png", 5);
    std::fs::write(
        r.join("manifest.csv"),
        "image,pts,split,subsets,x,y,w,h\n\
         imgs/y.png,,test,common;hard,1,2,30,40\n\
         imgs/x.png,,train,,,,,\n\
         imgs/z.png,gt/z_truth.pts,test,challenging,,,,\n",
    )
    .unwrap();
    let ds = Dataset::open(r, &DatasetOptions::default()).unwrap();
    assert_eq!(ds.len(), 3);
    assert_eq!(ds.scheme.name, "five");
    let y = &ds.samples[1];
    assert_eq!(y.key, "imgs/y");
    assert_eq!(y.bbox, BBox::new(1.0, 2.0, 30.0, 40.0));
    assert_eq!(y.bbox_source, BBoxSource::Manifest);
    assert_eq!(y.subsets, ["common", "full", "hard"]);
    assert_eq!(ds.samples[2].pts_path, r.join("gt/z_truth.pts"));
    assert_eq!(ds.subset("full"), [1, 2]);
    let test = Dataset::open(
        r.join("manifest.csv"),
        &DatasetOptions::new().split(SplitFilter::Test),
    )
    .unwrap();
    assert_eq!(test.len(), 2);

    std::fs::write(
        r.join("manifest.csv"),
        "image,split\nimgs/x.png,train\nimgs/y.png,validation\n",
    )
    .unwrap();
    match Dataset::open(r, &DatasetOptions::default()).unwrap_err() {
        Error::Parse { line, msg, .. } => {
            assert_eq!(line, 3);
            assert!(msg.contains("validation"));
        }
        other => panic!("{other}"),
    }
    std::fs::write(r.join("manifest.csv"), "image,colour\nimgs/x.png,red\n").unwrap();
    let e = Dataset::open(r, &DatasetOptions::default())
        .unwrap_err()
        .to_string();
    assert!(e.contains("colour"), "{e}");
    std::fs::write(r.join("manifest.csv"), "image\nimgs/missing.png\n").unwrap();
    let e = Dataset::open(r, &DatasetOptions::default())
        .unwrap_err()
        .to_string();
    assert!(e.contains("missing.png"), "{e}");
}

#[test]
fn bad_files_fail_by_name_or_are_all_collected_with_skip_bad() {
    let dir = tempfile::tempdir().unwrap();
    let r = dir.path();
    for i in 0..4 {
        put(r, &format!("good{i}.png"), 68);
    }
    let malformed = put(r, "malformed.png", 68);
    std::fs::write(
        malformed.with_extension("pts"),
        "version: 1\nn_points: 68\n{\n1 2\n3 q\n}\n",
    )
    .unwrap();
    png(&r.join("no_truth.png"));
    put(r, "odd_count.png", 21);
    let broken = put(r, "broken.png", 68);
    std::fs::write(&broken, b"\x89PNG\r\n\x1a\n garbage").unwrap();

    let e = Dataset::open(r, &DatasetOptions::default()).unwrap_err();
    let msg = e.to_string();
    assert!(
        msg.contains("broken.png"),
        "first bad file in sorted order: {msg}"
    );

    let ds = Dataset::open(r, &DatasetOptions::new().skip_bad(true)).unwrap();
    assert_eq!(ds.len(), 4);
    let names: Vec<String> = ds
        .skipped
        .iter()
        .map(|s| s.path.file_name().unwrap().to_string_lossy().into_owned())
        .collect();
    assert_eq!(
        names,
        ["broken.png", "malformed.pts", "no_truth.png", "odd_count.pts"]
    );
    assert!(ds.skipped[1].reason.contains(":5:"), "{}", ds.skipped[1].reason);
    assert!(
        ds.skipped[3].reason.contains("21 points"),
        "{}",
        ds.skipped[3].reason
    );
    assert_eq!(ds.skipped_report().lines().count(), 4);

    // Without the other bad files, the odd point count is named.
    for f in ["broken.png", "malformed.png", "no_truth.png"] {
        std::fs::remove_file(r.join(f)).unwrap();
    }
    let e = Dataset::open(r, &DatasetOptions::default())
        .unwrap_err()
        .to_string();
    assert!(e.contains("odd_count.pts") && e.contains("68"), "{e}");
}

#[test]
fn empty_folder_and_empty_split_are_clear_errors() {
    let dir = tempfile::tempdir().unwrap();
    let e = Dataset::open(dir.path(), &DatasetOptions::default())
        .unwrap_err()
        .to_string();
    assert!(e.contains("no images"), "{e}");
    put(dir.path(), "a.png", 5);
    let e = Dataset::open(dir.path(), &DatasetOptions::new().split(SplitFilter::Test))
        .unwrap_err()
        .to_string();
    assert!(e.contains("split `test`"), "{e}");
    let e = Dataset::open(dir.path().join("nope"), &DatasetOptions::default())
        .unwrap_err()
        .to_string();
    assert!(e.contains("nope"), "{e}");
}

#[test]
fn seeded_split_is_fixed_disjoint_and_complete() {
    let dir = tempfile::tempdir().unwrap();
    for i in 0..20 {
        put(dir.path(), &format!("img{i:02}.png"), 5);
    }
    let ds = Dataset::open(dir.path(), &DatasetOptions::default()).unwrap();
    let (train, test) = ds.split_seeded(0.8, 42).unwrap();
    assert_eq!((train.len(), test.len()), (16, 4));
    assert_eq!(ds.split_seeded(0.8, 42).unwrap(), (train.clone(), test.clone()));
    assert_ne!(ds.split_seeded(0.8, 43).unwrap().1, test);
    let mut all: Vec<usize> = train.iter().chain(&test).copied().collect();
    all.sort();
    assert_eq!(all, (0..20).collect::<Vec<_>>());
    assert!(ds.split_seeded(1.0, 1).is_err());
    let test_set = ds.select(&test).unwrap();
    assert_eq!(test_set.len(), 4);
    assert_eq!(test_set.samples[0], ds.samples[test[0]]);
    assert!(ds.select(&[20]).is_err());
    assert!(ds.split_seeded(f64::NAN, 1).is_err());
}

#[test]
#[cfg_attr(
    not(facecap_lfpw),
    ignore = "needs LFPW: $FACECAP_DATA/lfpw/trainset or ../shared/data/lfpw/trainset (looked up at build time)"
)]
fn real_lfpw_trainset_opens_with_805_faces_of_68_points() {
    let root = facecap::io::data_dir().join("lfpw/trainset");
    let ds = Dataset::open(&root, &DatasetOptions::default()).unwrap();
    assert_eq!(ds.len(), 805);
    assert_eq!(ds.n_points(), 68);
    assert!(ds.skipped.is_empty());
    assert_eq!(ds.subset_names(), ["lfpw"]);
    assert!(ds.samples.iter().all(|s| s.split.as_deref() == Some("train")));
    assert_eq!(ds.samples[0].key, "image_0001");
    // First point of image_0001.pts is `99.057 112.889` on disk (1-based).
    assert_eq!(ds.samples[0].shape.point(0), [98.057, 111.889]);
    for s in &ds.samples {
        let (w, h) = s.image_size.unwrap();
        let b = s.bbox;
        assert!(b.is_valid());
        // The derived box covers the face centre and lies mostly inside the crop.
        let c = s.shape.bbox().centre();
        assert!(c[0] > b.x && c[0] < b.x + b.width && c[1] > b.y && c[1] < b.y + b.height);
        assert!(b.width < w as f32 * 1.2 && b.height < h as f32 * 1.2, "{}", s.key);
    }
    let (train, test) = ds.split_seeded(0.8, 2026).unwrap();
    assert_eq!((train.len(), test.len()), (644, 161));
}

#[test]
fn two_images_sharing_one_pts_are_both_reported() {
    let dir = tempfile::tempdir().unwrap();
    let r = dir.path();
    put(r, "a.png", 5);
    png(&r.join("a.bmp"));
    put(r, "b.png", 5);
    let e = Dataset::open(r, &DatasetOptions::default())
        .unwrap_err()
        .to_string();
    assert!(e.contains("a.bmp") && e.contains("a.png"), "{e}");
    let ds = Dataset::open(r, &DatasetOptions::new().skip_bad(true)).unwrap();
    assert_eq!(ds.len(), 1);
    assert_eq!(ds.skipped.len(), 2);
}

#[test]
fn manifest_with_absolute_paths_keys_on_the_last_components() {
    let dir = tempfile::tempdir().unwrap();
    let data = dir.path().join("store/helen/testset");
    let img = put(&data, "x.png", 5);
    let m = dir.path().join("list");
    std::fs::create_dir_all(&m).unwrap();
    std::fs::write(
        m.join("manifest.csv"),
        format!("image,split\n{},test\n", img.display()),
    )
    .unwrap();
    let ds = Dataset::open(&m, &DatasetOptions::default()).unwrap();
    assert_eq!(ds.samples[0].key, "helen/testset/x");
    assert_eq!(ds.samples[0].subsets, ["common", "full", "helen"]);
}
