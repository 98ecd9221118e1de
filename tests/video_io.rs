//! Video input: frame folders, y4m files (round trip through the writer, malformed streams) and
//! the ffmpeg path.

use facecap::io::load_gray;
use facecap::io::video::{open_video, FrameSource, Y4mChroma, Y4mWriter};
use image::{DynamicImage, ImageFormat, Rgb, RgbImage};
use std::path::Path;

/// A colourful, smooth test picture (chroma varies slowly so 4:2:0 loses little).
fn picture(w: u32, h: u32, seed: u32) -> RgbImage {
    RgbImage::from_fn(w, h, |x, y| {
        let r = 40 + (x * 150) / w + seed * 7;
        let g = 30 + (y * 180) / h + seed * 5;
        let b = 220 - ((x + y) * 150) / (w + h) - seed * 9;
        Rgb([r as u8, g as u8, b as u8])
    })
}

fn save(img: &RgbImage, path: &Path, format: ImageFormat) {
    DynamicImage::ImageRgb8(img.clone())
        .save_with_format(path, format)
        .unwrap();
}

fn collect(src: &mut dyn FrameSource) -> Vec<facecap::Result<facecap::io::video::Frame>> {
    std::iter::from_fn(|| src.next_frame()).collect()
}

#[test]
fn folder_frames_come_in_natural_order_and_skip_other_files() {
    let dir = tempfile::tempdir().unwrap();
    for (i, name) in ["frame_10.png", "frame_2.jpg", "frame_1.bmp", "frame_9.jpeg"]
        .iter()
        .enumerate()
    {
        let format = ImageFormat::from_path(name).unwrap();
        save(&picture(32, 24, i as u32), &dir.path().join(name), format);
    }
    std::fs::write(dir.path().join("frame_1.pts"), "version: 1\n").unwrap();
    std::fs::write(dir.path().join("frame_3.json"), "{}").unwrap();
    std::fs::create_dir(dir.path().join("depth")).unwrap();
    save(
        &picture(8, 8, 0),
        &dir.path().join("depth/frame_0.png"),
        ImageFormat::Png,
    );

    let mut src = open_video(dir.path()).unwrap();
    assert_eq!(src.len_hint(), Some(4));
    assert_eq!(src.size(), (32, 24));
    assert!(src.describe().contains("4 frames"), "{}", src.describe());
    let frames: Vec<_> = collect(src.as_mut()).into_iter().map(|f| f.unwrap()).collect();
    let names: Vec<_> = frames.iter().map(|f| f.name.as_str()).collect();
    assert_eq!(names, ["frame_1", "frame_2", "frame_9", "frame_10"]);
    assert_eq!(frames.iter().map(|f| f.index).collect::<Vec<_>>(), [0, 1, 2, 3]);
}

#[test]
fn folder_gray_is_exactly_the_dataset_loaders_gray() {
    let dir = tempfile::tempdir().unwrap();
    save(&picture(40, 30, 1), &dir.path().join("a_1.png"), ImageFormat::Png);
    save(
        &picture(40, 30, 2),
        &dir.path().join("a_2.jpg"),
        ImageFormat::Jpeg,
    );
    let gray_png = DynamicImage::ImageRgb8(picture(40, 30, 3)).into_luma8();
    DynamicImage::ImageLuma8(gray_png)
        .save(dir.path().join("a_3.png"))
        .unwrap();
    let mut src = open_video(dir.path()).unwrap();
    for (frame, file) in collect(src.as_mut())
        .into_iter()
        .zip(["a_1.png", "a_2.jpg", "a_3.png"])
    {
        let frame = frame.unwrap();
        let want = load_gray(dir.path().join(file)).unwrap();
        assert_eq!(frame.gray, want, "{file}");
        assert_eq!(frame.image.dimensions(), want.dimensions());
    }
}

#[test]
fn unreadable_and_odd_sized_frames_are_errors_naming_the_file_and_reading_goes_on() {
    let dir = tempfile::tempdir().unwrap();
    save(&picture(32, 24, 0), &dir.path().join("f_1.png"), ImageFormat::Png);
    std::fs::write(dir.path().join("f_2.png"), b"not a png at all").unwrap();
    save(&picture(30, 24, 0), &dir.path().join("f_3.png"), ImageFormat::Png);
    save(&picture(32, 24, 4), &dir.path().join("f_4.png"), ImageFormat::Png);
    let mut src = open_video(dir.path()).unwrap();
    let got = collect(src.as_mut());
    assert_eq!(got.len(), 4);
    assert_eq!(got[0].as_ref().unwrap().name, "f_1");
    let e = got[1].as_ref().unwrap_err().to_string();
    assert!(e.contains("f_2.png"), "{e}");
    let e = got[2].as_ref().unwrap_err().to_string();
    assert!(
        e.contains("f_3.png") && e.contains("30x24") && e.contains("32x24"),
        "{e}"
    );
    let last = got[3].as_ref().unwrap();
    assert_eq!((last.index, last.name.as_str()), (3, "f_4"));
}

#[test]
fn empty_or_imageless_folders_and_missing_paths_fail_at_open_naming_them() {
    let dir = tempfile::tempdir().unwrap();
    let empty = dir.path().join("empty_clip");
    std::fs::create_dir(&empty).unwrap();
    let e = open_video(&empty).err().unwrap().to_string();
    assert!(e.contains("empty_clip") && e.contains("no frames"), "{e}");
    let other = dir.path().join("only_pts");
    std::fs::create_dir(&other).unwrap();
    std::fs::write(other.join("a.pts"), "x").unwrap();
    std::fs::create_dir(other.join("sub")).unwrap();
    save(&picture(8, 8, 0), &other.join("sub/a.png"), ImageFormat::Png);
    let e = open_video(&other).err().unwrap().to_string();
    assert!(e.contains("only_pts") && e.contains("no frames"), "{e}");
    let broken = dir.path().join("broken");
    std::fs::create_dir(&broken).unwrap();
    std::fs::write(broken.join("a.png"), b"junk").unwrap();
    let e = open_video(&broken).err().unwrap().to_string();
    assert!(e.contains("broken") && e.contains("can be read"), "{e}");
    let e = open_video(&dir.path().join("nope.y4m"))
        .err()
        .unwrap()
        .to_string();
    assert!(e.contains("nope.y4m"), "{e}");
}

fn write_y4m(path: &Path, frames: &[RgbImage], chroma: Y4mChroma) {
    let (w, h) = frames[0].dimensions();
    let mut out = Y4mWriter::create(path, w, h, (25, 1), chroma).unwrap();
    for f in frames {
        out.write_frame(f).unwrap();
    }
    out.finish().unwrap();
}

/// Largest per-channel difference.
fn max_diff(a: &RgbImage, b: &RgbImage) -> i32 {
    a.pixels()
        .zip(b.pixels())
        .flat_map(|(p, q)| (0..3).map(move |c| (p.0[c] as i32 - q.0[c] as i32).abs()))
        .max()
        .unwrap()
}

#[test]
fn y4m_round_trips_through_writer_and_reader() {
    let dir = tempfile::tempdir().unwrap();
    // Odd sizes exercise the rounded-up chroma planes.
    let frames: Vec<_> = (0..3).map(|s| picture(37, 21, s)).collect();
    for (chroma, tol) in [(Y4mChroma::C444, 2), (Y4mChroma::C420, 12)] {
        let path = dir.path().join(format!("clip_{chroma:?}.y4m"));
        write_y4m(&path, &frames, chroma);
        let mut src = open_video(&path).unwrap();
        assert_eq!(src.size(), (37, 21));
        assert_eq!(src.fps(), Some(25.0));
        assert_eq!(src.len_hint(), Some(3));
        let got: Vec<_> = collect(src.as_mut()).into_iter().map(|f| f.unwrap()).collect();
        assert_eq!(got.len(), 3);
        for (g, want) in got.iter().zip(&frames) {
            assert_eq!(g.name, format!("frame_{:05}", g.index));
            let d = max_diff(&g.image, want);
            assert!(d <= tol, "{chroma:?}: colour differs by {d}");
            // The gray is BT.601 luma of the written colour, within the 8-bit Y rounding.
            for (p, q) in g.gray.pixels().zip(want.pixels()) {
                let luma = 0.299 * q.0[0] as f32 + 0.587 * q.0[1] as f32 + 0.114 * q.0[2] as f32;
                assert!((p.0[0] as f32 - luma).abs() <= 1.2, "{} vs {luma}", p.0[0]);
            }
        }
    }
    // A 4:2:0 picture of flat 2x2 blocks survives with no chroma loss.
    let blocky = RgbImage::from_fn(16, 8, |x, y| picture(8, 4, 5).get_pixel(x / 2, y / 2).to_owned());
    let path = dir.path().join("blocky.y4m");
    write_y4m(&path, std::slice::from_ref(&blocky), Y4mChroma::C420);
    let mut src = open_video(&path).unwrap();
    assert!(max_diff(&src.next_frame().unwrap().unwrap().image, &blocky) <= 2);
    assert!(src.next_frame().is_none());
}

/// A hand-built stream: header, then frames of raw planes.
fn raw_y4m(header: &str, frames: &[Vec<u8>]) -> Vec<u8> {
    let mut out = format!("{header}\n").into_bytes();
    for f in frames {
        out.extend_from_slice(b"FRAME\n");
        out.extend_from_slice(f);
    }
    out
}

#[test]
fn y4m_reads_every_chroma_layout_and_frame_parameters() {
    let dir = tempfile::tempdir().unwrap();
    // 4x2 frame, Y ramp; chroma neutral, so colour is gray and equals the stretched Y.
    let y: Vec<u8> = vec![16, 50, 100, 235, 16, 126, 200, 235];
    for (tag, chroma_len) in [
        ("420jpeg", 2 * 2),
        ("420paldv", 2 * 2),
        ("420mpeg2", 2 * 2),
        ("420", 2 * 2),
        ("422", 2 * 4),
        ("444", 2 * 8),
        ("mono", 0),
    ] {
        let mut planes = y.clone();
        planes.extend(vec![128u8; chroma_len]);
        let mut bytes = raw_y4m(
            &format!("YUV4MPEG2 W4 H2 F30:1 It A0:0 C{tag} XYSCSS=ANY"),
            &[planes.clone()],
        );
        // A frame header with parameters is allowed.
        bytes.extend_from_slice(b"FRAME Ixyz Xfoo=bar\n");
        bytes.extend_from_slice(&planes);
        let path = dir.path().join(format!("{tag}.y4m"));
        std::fs::write(&path, bytes).unwrap();
        let mut src = open_video(&path).unwrap();
        let frames: Vec<_> = collect(src.as_mut()).into_iter().map(|f| f.unwrap()).collect();
        assert_eq!(frames.len(), 2, "{tag}");
        for f in &frames {
            let gray: Vec<u8> = f.gray.pixels().map(|p| p.0[0]).collect();
            let want: Vec<u8> = y
                .iter()
                .map(|&v| (((v as f32 - 16.0) * 255.0 / 219.0).round()) as u8)
                .collect();
            assert_eq!(gray, want, "{tag}");
            for (p, g) in f.image.pixels().zip(&want) {
                assert!(
                    p.0.iter().all(|&c| (c as i32 - *g as i32).abs() <= 1),
                    "{tag}: {p:?} vs {g}"
                );
            }
        }
    }
    // Full range: Y is the gray as is.
    let path = dir.path().join("full.y4m");
    std::fs::write(
        &path,
        raw_y4m("YUV4MPEG2 W4 H2 Cmono XCOLORRANGE=FULL", std::slice::from_ref(&y)),
    )
    .unwrap();
    let f = open_video(&path).unwrap().next_frame().unwrap().unwrap();
    assert_eq!(f.gray.as_raw(), &y);
}

#[test]
fn truncated_and_garbage_y4m_are_errors_naming_file_and_frame() {
    let dir = tempfile::tempdir().unwrap();
    let frame = vec![100u8; 4 * 2 * 3 / 2];
    let mut bytes = raw_y4m(
        "YUV4MPEG2 W4 H2 C420",
        &[frame.clone(), frame.clone(), frame.clone()],
    );
    bytes.truncate(bytes.len() - 5);
    let path = dir.path().join("cut.y4m");
    std::fs::write(&path, &bytes).unwrap();
    let mut src = open_video(&path).unwrap();
    let got = collect(src.as_mut());
    assert_eq!(got.len(), 3);
    assert!(got[0].is_ok() && got[1].is_ok());
    let e = got[2].as_ref().unwrap_err().to_string();
    assert!(
        e.contains("cut.y4m") && e.contains("frame 2") && e.contains("truncated"),
        "{e}"
    );
    assert!(src.next_frame().is_none());

    let mut bad_frame = raw_y4m("YUV4MPEG2 W4 H2 C420", std::slice::from_ref(&frame));
    bad_frame.extend_from_slice(b"FRAMEX\n");
    bad_frame.extend_from_slice(&frame);
    let path = dir.path().join("badframe.y4m");
    std::fs::write(&path, &bad_frame).unwrap();
    let got = collect(open_video(&path).unwrap().as_mut());
    let e = got[1].as_ref().unwrap_err().to_string();
    assert!(
        e.contains("badframe.y4m") && e.contains("frame 1") && e.contains("FRAMEX"),
        "{e}"
    );

    for (name, content) in [
        ("garbage.y4m", b"\x89PNG\r\n\x1a\n binary junk".to_vec()),
        ("empty.y4m", Vec::new()),
        ("noline.y4m", vec![b'Y'; 10_000]),
        ("badsize.y4m", b"YUV4MPEG2 W-3 H2\n".to_vec()),
    ] {
        let path = dir.path().join(name);
        std::fs::write(&path, content).unwrap();
        let e = open_video(&path).err().unwrap().to_string();
        assert!(e.contains(name), "{e}");
    }
}

#[test]
fn writer_rejects_wrong_sizes_and_leaves_no_partial_file() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("out.y4m");
    let mut w = Y4mWriter::create(&path, 8, 8, (30, 1), Y4mChroma::C420).unwrap();
    w.write_frame(&picture(8, 8, 0)).unwrap();
    let e = w.write_frame(&picture(8, 6, 0)).unwrap_err().to_string();
    assert!(e.contains("out.y4m") && e.contains("8x6"), "{e}");
    drop(w);
    assert!(!path.exists());
    assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 0);
    assert!(Y4mWriter::create(&path, 8, 8, (30, 0), Y4mChroma::C444).is_err());
    assert!(Y4mWriter::create(&path, 8, 8, (30, 1), Y4mChroma::Mono).is_err());
}

fn ffmpeg_on_path() -> bool {
    std::process::Command::new("ffmpeg")
        .arg("-version")
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .status()
        .is_ok()
}

#[test]
fn other_video_files_go_through_ffmpeg_or_say_how_to_convert() {
    let dir = tempfile::tempdir().unwrap();
    let y4m = dir.path().join("a.y4m");
    let frames: Vec<_> = (0..2).map(|s| picture(32, 16, s)).collect();
    write_y4m(&y4m, &frames, Y4mChroma::C420);
    // ffmpeg probes the content, so a y4m stream under another name is a video it reads.
    let clip = dir.path().join("clip.avi");
    std::fs::copy(&y4m, &clip).unwrap();
    if ffmpeg_on_path() {
        let mut src = open_video(&clip).unwrap();
        assert_eq!(src.size(), (32, 16));
        let got: Vec<_> = collect(src.as_mut()).into_iter().map(|f| f.unwrap()).collect();
        assert_eq!(got.len(), 2);
        assert!(max_diff(&got[1].image, &frames[1]) <= 16);
        std::fs::write(dir.path().join("junk.mp4"), b"junk").unwrap();
        let e = open_video(&dir.path().join("junk.mp4"))
            .err()
            .unwrap()
            .to_string();
        assert!(e.contains("junk.mp4") && e.contains("ffmpeg"), "{e}");
    } else {
        let e = open_video(&clip).err().unwrap().to_string();
        assert!(e.contains("clip.avi"), "{e}");
        assert!(
            e.contains("ffmpeg -i") && e.contains("-f yuv4mpegpipe -pix_fmt yuv420p clip.y4m"),
            "{e}"
        );
        assert!(e.contains("clip_frames/frame_%05d.png"), "{e}");
    }
}
