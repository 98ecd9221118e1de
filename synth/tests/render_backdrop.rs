//! `[background] photos`: annotated photos placed behind the rendered face on its landmarks.
//! The photo shows where the background was (and only there), the face pixels and every piece of
//! ground truth stay as without it, only the training share of a seeded split is read, and bad
//! settings are named.

use facecap::io::pts::write_pts;
use facecap_synth::config::SynthConfig;
use facecap_synth::scene::test_head::TestHead;
use facecap_synth::scene::{self, SceneRanges};
use std::path::Path;

/// Three annotated "photos" (renders of the stand-in head, as PNG + iBUG .pts) in `dir`.
fn write_photos(dir: &Path) {
    let face = TestHead::default();
    let ranges = SceneRanges {
        width: 160,
        height: 180,
        ..SceneRanges::default()
    };
    for k in 0..3u64 {
        let r = scene::shoot(900 + k, &face, &ranges).expect("render photo");
        r.image.save(dir.join(format!("photo_{k}.png"))).expect("png");
        write_pts(dir.join(format!("photo_{k}.pts")), &r.landmarks).expect("pts");
    }
}

fn config(photos: &Path, extra: &str) -> String {
    format!(
        "[dataset]\nsize = 128\nface = \"test-head\"\n\
         [occlusion]\nprobability = 0.0\n\
         [degrade]\nblur_probability = 0.0\nnoise_sigma = [0.0, 0.0]\njpeg_probability = 0.0\n\
         [background]\nphotos = {:?}\n{extra}",
        photos.display().to_string()
    )
}

fn load(path: &Path, text: &str) -> (SynthConfig, facecap::Result<SceneRanges>) {
    std::fs::write(path, text).expect("write config");
    let cfg = SynthConfig::load(path).unwrap_or_else(|e| panic!("{e}"));
    let ranges = cfg.check(path).and_then(|mut r| {
        r.backdrops = cfg.backdrops(path)?;
        Ok(r)
    });
    (cfg, ranges)
}

#[test]
fn photos_replace_the_background_only_and_leave_the_ground_truth_alone() {
    let dir = tempfile::tempdir().expect("tempdir");
    let photos = dir.path().join("photos");
    std::fs::create_dir(&photos).expect("mkdir");
    write_photos(&photos);
    let path = dir.path().join("bg.toml");
    // A 2/3 seeded split: the photos of the test part must never appear.
    let split = "split = { fraction = 0.67, seed = 3, part = \"train\" }\n";
    let (_, ranges) = load(&path, &config(&photos, split));
    let with = ranges.unwrap_or_else(|e| panic!("{e}"));
    let backdrops = with.backdrops.get().expect("photos loaded");
    assert_eq!(backdrops.len(), 2, "round(0.67 * 3) photos of the training part");
    let ds = facecap::io::Dataset::open(&photos, &facecap::io::DatasetOptions::new()).expect("open");
    let (train, test) = ds.split_seeded(0.67, 3).expect("split");
    let train_keys: Vec<&str> = train.iter().map(|&i| ds.samples[i].key.as_str()).collect();
    let test_key = ds.samples[test[0]].key.clone();
    let without = SceneRanges {
        backdrops: Default::default(),
        ..with.clone()
    };
    let face = TestHead::default();
    let (mut compared, mut photo_pixels) = (0usize, 0usize);
    let (mut err_with, mut err_without) = (0.0f64, 0.0f64);
    for seed in 0..6u64 {
        let p = scene::sample(seed, &face, &with);
        let placement = p
            .background_photo
            .clone()
            .expect("probability 1 places every shot");
        assert!(
            train_keys.contains(&placement.photo.as_str()),
            "{}",
            placement.photo
        );
        assert_ne!(placement.photo, test_key);
        let plain = scene::sample(seed, &face, &without);
        assert!(plain.background_photo.is_none());
        let mut same = p.clone();
        same.background_photo = None;
        assert_eq!(same, plain, "the photo draws from a stream of its own");

        let a = scene::render(&face, &p, None, &with).expect("render");
        let b = scene::render(&face, &plain, None, &without).expect("render");
        assert_eq!(a.landmarks, b.landmarks);
        assert_eq!(a.visible, b.visible);
        assert_eq!(a.depth, b.depth);
        let (w, h) = (a.width(), a.height());
        // Face pixels whose whole 3x3 neighbourhood is face are untouched.
        let is_face = |x: usize, y: usize| a.materials[y * w + x].is_some();
        for y in 1..h - 1 {
            for x in 1..w - 1 {
                if (y - 1..=y + 1).all(|yy| (x - 1..=x + 1).all(|xx| is_face(xx, yy))) {
                    assert_eq!(
                        a.image.get_pixel(x as u32, y as u32),
                        b.image.get_pixel(x as u32, y as u32)
                    );
                    compared += 1;
                }
            }
        }
        // Background pixels inside the placed photo show the photo there.
        let sample = &ds.samples[ds.samples.iter().position(|s| s.key == placement.photo).unwrap()];
        let img = image::open(&sample.image_path).expect("photo").to_rgb8();
        let inv = placement.photo_to_image.inverse();
        for y in 0..h {
            for x in 0..w {
                if a.materials[y * w + x].is_some() {
                    continue;
                }
                let q = inv.apply([x as f32, y as f32]);
                let qx = if placement.mirrored {
                    img.width() as f32 - 1.0 - q[0]
                } else {
                    q[0]
                };
                let (qx, qy) = (qx.round(), q[1].round());
                if qx < 1.0 || qy < 1.0 || qx > img.width() as f32 - 2.0 || qy > img.height() as f32 - 2.0 {
                    continue;
                }
                let want = img.get_pixel(qx as u32, qy as u32).0;
                let diff = |px: &image::Rgb<u8>| {
                    (0..3)
                        .map(|c| (px.0[c] as f64 - want[c] as f64).abs())
                        .sum::<f64>()
                        / 3.0
                };
                err_with += diff(a.image.get_pixel(x as u32, y as u32));
                err_without += diff(b.image.get_pixel(x as u32, y as u32));
                photo_pixels += 1;
            }
        }
    }
    assert!(compared > 1000, "{compared} face pixels compared");
    assert!(photo_pixels > 5000, "{photo_pixels} photo pixels compared");
    let (mw, mo) = (err_with / photo_pixels as f64, err_without / photo_pixels as f64);
    // Nearest-pixel against bilinear resampling of smooth renders: a few grey levels.
    assert!(mw < 6.0, "mean difference from the photo {mw:.2} grey levels");
    assert!(
        mo > 4.0 * mw,
        "the procedural background differs from the photo: {mo:.2} vs {mw:.2}"
    );

    // Without [background] nothing is written: the sidecar of a plain shot has no photo key.
    let json = serde_json::to_string(&scene::sample(0, &face, &without)).expect("json");
    assert!(!json.contains("background_photo"));
    let json = serde_json::to_string(&scene::sample(0, &face, &with)).expect("json");
    assert!(json.contains("background_photo"));
    // A shot that names a photo cannot be drawn without the photos loaded.
    let p = scene::sample(0, &face, &with);
    let e = scene::render(&face, &p, None, &without)
        .err()
        .map(|e| e.to_string())
        .unwrap_or_default();
    assert!(
        e.contains("background photo") && e.contains(&p.background_photo.unwrap().photo),
        "{e}"
    );
}

#[test]
fn bad_background_settings_are_named() {
    let dir = tempfile::tempdir().expect("tempdir");
    let photos = dir.path().join("photos");
    std::fs::create_dir(&photos).expect("mkdir");
    write_photos(&photos);
    let path = dir.path().join("bad.toml");
    for (extra, key, what) in [
        ("probability = 1.5\n", "background.probability", "1.5"),
        ("candidates = 0\n", "background.candidates", "0"),
        ("split = \"middle\"\n", "background.split", "middle"),
        (
            "split = { fraction = 1.5, seed = 1, part = \"train\" }\n",
            "background.split.fraction",
            "1.5",
        ),
        (
            "split = { fraction = 0.5, seed = 1, part = \"val\" }\n",
            "background.split.part",
            "val",
        ),
    ] {
        let (_, r) = load(&path, &config(&photos, extra));
        let msg = r.err().map(|e| e.to_string()).unwrap_or_default();
        assert!(
            msg.contains("bad.toml") && msg.contains(key) && msg.contains(what),
            "{extra}: {msg}"
        );
    }
    let missing = dir.path().join("no-such-folder");
    let (_, r) = load(&path, &config(&missing, ""));
    let msg = r.err().map(|e| e.to_string()).unwrap_or_default();
    assert!(
        msg.contains("bad.toml") && msg.contains("background.photos") && msg.contains("no-such-folder"),
        "{msg}"
    );
    std::fs::write(&path, "[background]\nphoto = \"x\"\n").expect("write");
    let msg = SynthConfig::load(&path)
        .err()
        .map(|e| e.to_string())
        .unwrap_or_default();
    assert!(
        msg.contains("background.photo") && msg.contains("line 2"),
        "{msg}"
    );
}
