//! The synthetic images do not change when the rasteriser moves (or is edited): CRC-32 of a
//! dataset face and of video frames at fixed seeds, with hands, glasses and a fringe, pinned to
//! the values the synth-owned rasteriser produced before it moved into `facecap::render`
//! (commit 88f4cf5). A change to any rendered pixel or depth value changes a checksum.

use facecap_synth::config::DepthFormat;
use facecap_synth::scene::morphable_face::MorphableFace;
use facecap_synth::scene::{self, SceneRanges};
use facecap_synth::video::events::EventsSpec;
use facecap_synth::video::{Video, VideoSpec};

/// CRC-32 over the 8-bit image, then the depth map's f32 bits (background `+inf` included).
fn checksum(image: &image::RgbImage, depth: &[f32]) -> u32 {
    let mut h = crc32fast::Hasher::new();
    h.update(image.as_raw());
    for d in depth {
        h.update(&d.to_bits().to_le_bytes());
    }
    h.finalize()
}

fn face() -> MorphableFace {
    MorphableFace::new(12, 8, 7).expect("morphable model")
}

fn dataset_checksums(face: &MorphableFace) -> Vec<u32> {
    // Default ranges: occluders, blur, noise and JPEG all possible.
    let ranges = SceneRanges {
        width: 160,
        height: 160,
        ..SceneRanges::default()
    };
    (0..3u64)
        .map(|seed| {
            let p = scene::sample(seed, face, &ranges);
            let r = scene::render(face, &p, None, &ranges).expect("render");
            checksum(&r.image, &r.depth)
        })
        .collect()
}

fn video_checksums(face: &MorphableFace) -> Vec<u32> {
    let spec = VideoSpec {
        out: std::env::temp_dir(),
        frames: 40,
        fps: 30.0,
        seed: 5,
        ranges: SceneRanges {
            width: 192,
            height: 128,
            blur_probability: 0.0,
            jpeg_probability: 0.0,
            ..SceneRanges::default()
        },
        yaw_amplitude: 30.0,
        yaw_full_range: false,
        pitch_amplitude: 8.0,
        roll_amplitude: 5.0,
        expression_amplitude: 0.6,
        expressions: 2,
        cycles_per_100_frames: [0.3, 1.2],
        glasses: true,
        fringe: true,
        hair_volume: 0.0,
        depth: DepthFormat::Png16,
        talking: None,
        events: {
            // A hand over the face in frames 10-25 (frame 17 shows it).
            let mut e = EventsSpec::default();
            e.hand.schedule.frames = vec![[10, 25]];
            e
        },
    };
    let video = Video::plan(face, &spec).expect("plan");
    [0usize, 17, 39]
        .iter()
        .map(|&f| {
            let fr = video.render_frame(f).expect("frame");
            checksum(&fr.render.image, &fr.render.depth)
        })
        .collect()
}

#[test]
fn rendered_images_match_the_checksums_from_before_the_rasteriser_moved() {
    let face = face();
    let d = dataset_checksums(&face);
    let v = video_checksums(&face);
    eprintln!("dataset {d:08x?} video {v:08x?}");
    assert_eq!(d, DATASET, "dataset faces changed");
    assert_eq!(v, VIDEO, "video frames changed");
}

#[test]
fn the_checksum_sees_a_one_level_change_in_one_pixel_and_one_depth_ulp() {
    let face = face();
    let ranges = SceneRanges {
        width: 160,
        height: 160,
        ..SceneRanges::default()
    };
    let p = scene::sample(0, &face, &ranges);
    let r = scene::render(&face, &p, None, &ranges).expect("render");
    let base = checksum(&r.image, &r.depth);
    let mut img = r.image.clone();
    let px = img.get_pixel_mut(80, 80);
    px[1] ^= 1;
    assert_ne!(checksum(&img, &r.depth), base);
    let mut depth = r.depth.clone();
    let k = depth.iter().position(|d| d.is_finite()).expect("face pixel");
    depth[k] = f32::from_bits(depth[k].to_bits() + 1);
    assert_ne!(checksum(&r.image, &depth), base);
}

const DATASET: [u32; 3] = [0xd974_2db1, 0x3b8e_b9f1, 0x15b3_a03e];
const VIDEO: [u32; 3] = [0x17f8_e484, 0x36f0_1484, 0x18b8_0457];
