//! `facesynth` configuration files: TOML with every key documented in `configs/synth-*.toml`,
//! unknown keys rejected, and every value checked (naming its key) before any work starts.

use crate::mesh::MeanFace;
use crate::render::backdrop::{Backdrops, PhotoBackdrops};
use crate::scene::SceneRanges;
use crate::source::SourceSplit;
use crate::video::events::{EventsSpec, HandSpec, LeaveSpec, LightingSpec, MotionBlurSpec, Schedule};
use crate::video::talking::TalkingSpec;
use crate::video::VideoSpec;
use facecap::io::DatasetOptions;
use facecap::{Error, Result};
use serde::{Deserialize, Serialize};
use std::path::Path;
use std::path::PathBuf;

/// Which face the shots are rendered from.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum FaceKind {
    /// The procedural morphable model (bilinear core); what datasets are for.
    Morphable,
    /// The ellipsoid stand-in head (smoke tests of the pipeline only).
    TestHead,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct DatasetSection {
    pub train: usize,
    pub test: usize,
    pub size: u32,
    pub seed: u64,
    pub face: FaceKind,
    pub model_seed: u64,
    /// The mean face the model varies about: "template" or "300w" (landmarks laid out as 300-W
    /// annotators place them).
    pub mean_face: MeanFace,
    pub n_id: usize,
    pub n_exp: usize,
    pub bbox_jitter: f32,
}

/// The seed of the procedural face model every facesynth config renders with unless it says
/// otherwise; `facefit --synth-seed` defaults to it, so fitting synthetic landmarks uses the
/// model that drew them.
pub const DEFAULT_MODEL_SEED: u64 = 7;

impl Default for DatasetSection {
    fn default() -> Self {
        DatasetSection {
            train: 200,
            test: 100,
            size: 256,
            seed: 1,
            face: FaceKind::Morphable,
            model_seed: DEFAULT_MODEL_SEED,
            mean_face: MeanFace::Template,
            n_id: 50,
            n_exp: 25,
            bbox_jitter: 0.05,
        }
    }
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PoseSection {
    pub yaw: [f32; 2],
    pub pitch: [f32; 2],
    pub roll: [f32; 2],
}

impl Default for PoseSection {
    fn default() -> Self {
        let r = SceneRanges::default();
        PoseSection {
            yaw: r.yaw_deg,
            pitch: r.pitch_deg,
            roll: r.roll_deg,
        }
    }
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct CameraSection {
    pub fov: [f32; 2],
    pub k1: [f32; 2],
    pub k2: [f32; 2],
    pub principal_jitter: f32,
    pub face_fraction: [f32; 2],
    pub centre_jitter: f32,
}

impl Default for CameraSection {
    fn default() -> Self {
        let r = SceneRanges::default();
        CameraSection {
            fov: r.fov_deg,
            k1: r.k1,
            k2: r.k2,
            principal_jitter: r.principal_jitter,
            face_fraction: r.face_fraction,
            centre_jitter: r.centre_jitter,
        }
    }
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct FaceSection {
    pub identity_mix: usize,
    pub identity_noise: f32,
    pub expression_max: f32,
    pub expression_mix: usize,
    pub extreme_threshold: f32,
    pub specular: bool,
    pub visibility_tolerance: f32,
    /// Chance of a hair volume over the crown, sides and back (0 = bald heads).
    pub hair_probability: f32,
    /// Its thickness range, mm.
    pub hair_volume: [f32; 2],
    /// Chance of a hair fringe over the forehead.
    pub fringe_probability: f32,
    /// Chance of glasses frames.
    pub glasses_probability: f32,
}

impl Default for FaceSection {
    fn default() -> Self {
        let r = SceneRanges::default();
        FaceSection {
            identity_mix: r.identity_mix,
            identity_noise: r.identity_noise,
            expression_max: r.expression_max,
            expression_mix: r.expression_mix,
            extreme_threshold: r.extreme_threshold,
            specular: r.specular,
            visibility_tolerance: r.visibility_tolerance,
            hair_probability: r.hair_probability,
            hair_volume: r.hair_volume,
            fringe_probability: r.fringe_probability,
            glasses_probability: r.glasses_probability,
        }
    }
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct OcclusionSection {
    pub probability: f32,
    pub max_count: usize,
}

impl Default for OcclusionSection {
    fn default() -> Self {
        let r = SceneRanges::default();
        OcclusionSection {
            probability: r.occluder_probability,
            max_count: r.max_occluders,
        }
    }
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct DegradeSection {
    pub blur_probability: f32,
    pub blur_sigma: [f32; 2],
    pub noise_sigma: [f32; 2],
    pub jpeg_probability: f32,
    pub jpeg_quality: [u8; 2],
}

impl Default for DegradeSection {
    fn default() -> Self {
        let r = SceneRanges::default();
        DegradeSection {
            blur_probability: r.blur_probability,
            blur_sigma: r.blur_sigma,
            noise_sigma: r.noise_sigma,
            jpeg_probability: r.jpeg_probability,
            jpeg_quality: r.jpeg_quality,
        }
    }
}

/// `[background]`: real photos behind the faces (`facesynth dataset` only; videos keep the
/// procedural background).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct BackgroundSection {
    /// A 300-W folder of annotated photos (68 points); unset: procedural backgrounds only.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub photos: Option<PathBuf>,
    /// Which of its photos: `"all"`, `"train"`, `"test"` or `{ fraction, seed, part }` (the
    /// seeded split of `facetrain` / `faceeval`, so a held-out share never feeds training).
    pub split: SourceSplit,
    /// Share of images that get a photo.
    pub probability: f32,
    /// Photos tried per image; the one whose landmarks align best with the face's is used.
    pub candidates: usize,
}

impl Default for BackgroundSection {
    fn default() -> Self {
        BackgroundSection {
            photos: None,
            split: SourceSplit::default(),
            probability: 1.0,
            candidates: 8,
        }
    }
}

/// How the video's depth ground truth is stored.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum DepthFormat {
    /// 16-bit grey PNG, millimetres, 0 on the background.
    Png16,
    /// Little-endian f32 per pixel, row-major, `+inf` on the background.
    RawF32,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct VideoSection {
    pub frames: usize,
    pub fps: f32,
    pub seed: u64,
    /// Frame size in pixels; each defaults to the square `dataset.size`.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub width: Option<u32>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub height: Option<u32>,
    pub yaw_amplitude: f32,
    /// Stretch the yaw trajectory so the video reaches exactly -/+ `yaw_amplitude`.
    pub yaw_full_range: bool,
    pub pitch_amplitude: f32,
    pub roll_amplitude: f32,
    /// Largest weight of each animated expression row.
    pub expression_amplitude: f32,
    /// Number of expression rows animated together.
    pub expressions: usize,
    /// Slowest and fastest component of the trajectories, cycles per 100 frames.
    pub cycles_per_100_frames: [f32; 2],
    pub glasses: bool,
    pub fringe: bool,
    /// Hair over the crown, sides and back, standing off the scalp by up to this many mm.
    pub hair_volume: f32,
    pub depth: DepthFormat,
    pub talking: TalkingSection,
    pub hand: HandSection,
    pub leave: LeaveSection,
    pub motion_blur: MotionBlurSection,
    pub lighting: LightingSection,
}

impl Default for VideoSection {
    fn default() -> Self {
        VideoSection {
            frames: 120,
            fps: 30.0,
            seed: 1,
            width: None,
            height: None,
            yaw_amplitude: 35.0,
            yaw_full_range: false,
            pitch_amplitude: 12.0,
            roll_amplitude: 8.0,
            expression_amplitude: 0.9,
            expressions: 3,
            cycles_per_100_frames: [0.3, 1.5],
            glasses: true,
            fringe: true,
            hair_volume: 0.0,
            depth: DepthFormat::Png16,
            talking: TalkingSection::default(),
            hand: HandSection::default(),
            leave: LeaveSection::default(),
            motion_blur: MotionBlurSection::default(),
            lighting: LightingSection::default(),
        }
    }
}

/// `[video.talking]`: the speech-like mouth track.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct TalkingSection {
    pub enabled: bool,
    pub seed: u64,
    pub syllable_hz: [f32; 2],
    pub phrase_s: [f32; 2],
    pub pause_s: [f32; 2],
    pub jaw_open: f32,
    pub vowel: f32,
    pub smile: f32,
    pub brow: f32,
    pub slow_cycles_per_100_frames: [f32; 2],
}

impl Default for TalkingSection {
    fn default() -> Self {
        TalkingSection {
            enabled: false,
            seed: 1,
            syllable_hz: [3.0, 6.0],
            phrase_s: [1.2, 3.0],
            pause_s: [0.4, 1.2],
            jaw_open: 0.8,
            vowel: 0.5,
            smile: 0.5,
            brow: 0.4,
            slow_cycles_per_100_frames: [0.2, 1.0],
        }
    }
}

/// The schedule keys every event section shares.
macro_rules! event_section {
    ($(#[$doc:meta])* $name:ident { $($(#[$fdoc:meta])* $field:ident : $ty:ty = $default:expr),* $(,)? } duration = $dur:expr) => {
        $(#[$doc])*
        #[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
        #[serde(default, deny_unknown_fields)]
        pub struct $name {
            /// Explicit events as half-open frame ranges `[start, end)`.
            pub frames: Vec<[usize; 2]>,
            /// This many more events at random places, drawn from `seed`.
            pub count: usize,
            /// Length range of the random events, frames.
            pub duration: [usize; 2],
            pub seed: u64,
            $($(#[$fdoc])* pub $field: $ty,)*
        }

        impl Default for $name {
            fn default() -> Self {
                $name {
                    frames: Vec::new(),
                    count: 0,
                    duration: $dur,
                    seed: 1,
                    $($field: $default,)*
                }
            }
        }

        impl $name {
            fn schedule(&self) -> Schedule {
                Schedule {
                    frames: self.frames.clone(),
                    count: self.count,
                    duration: self.duration,
                    seed: self.seed,
                }
            }
        }
    };
}

event_section!(
    /// `[video.hand]`: a 3D hand passing in front of the face.
    HandSection {
        /// Gap between the palm's back and the face's nearest point, mm.
        distance: [f32; 2] = [25.0, 60.0],
        /// Palm width, mm.
        size: [f32; 2] = [75.0, 90.0],
        /// Landmarks (0-based iBUG) the hand passes over; one per event.
        targets: Vec<usize> = vec![30, 48, 54, 36, 45, 8],
    } duration = [25, 35]
);

event_section!(
    /// `[video.leave]`: the head slides out of the frame and back.
    LeaveSection {
        /// Frames taken to slide out, and again to come back.
        travel_frames: usize = 10,
    } duration = [40, 60]
);

event_section!(
    /// `[video.motion_blur]`: directional blur along the head's motion.
    MotionBlurSection {
        /// Blur length range, pixels.
        length_px: [f32; 2] = [6.0, 16.0],
    } duration = [1, 3]
);

event_section!(
    /// `[video.lighting]`: the light turns to a new direction and intensity and back.
    LightingSection {
        /// Diffuse intensity of the new light relative to the base light.
        intensity: [f32; 2] = [0.5, 1.5],
    } duration = [30, 60]
);

/// A whole `facesynth` config file.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SynthConfig {
    pub dataset: DatasetSection,
    pub pose: PoseSection,
    pub camera: CameraSection,
    pub face: FaceSection,
    pub occlusion: OcclusionSection,
    pub degrade: DegradeSection,
    pub background: BackgroundSection,
    pub video: VideoSection,
}

/// The key (`section.name`) on the line holding byte `offset` of `text`.
fn key_at(text: &str, offset: usize) -> (usize, String) {
    let offset = offset.min(text.len());
    let line_no = text[..offset].matches('\n').count() + 1;
    let mut section = String::new();
    let mut key = String::new();
    for (i, line) in text.lines().enumerate() {
        let t = line.trim();
        if i + 1 > line_no {
            break;
        }
        if t.starts_with('[') {
            section = t.trim_matches(|c| c == '[' || c == ']').trim().to_string();
            key.clear();
        }
        if i + 1 == line_no {
            key = t.split('=').next().unwrap_or("").trim().to_string();
        }
    }
    let full = match (section.is_empty(), key.is_empty() || key.starts_with('[')) {
        (_, true) => section,
        (true, false) => key,
        (false, false) => format!("{section}.{key}"),
    };
    (line_no, full)
}

/// Parses a TOML config into `T`; a bad key or value becomes `Error::Config` naming the key
/// (`section.name`) and its line. Every facesynth config (dataset, video, profile) reads
/// through here.
pub fn parse_toml<T: serde::de::DeserializeOwned>(text: &str, path: &Path) -> Result<T> {
    toml::from_str(text).map_err(|e| {
        let msg = e.message().to_string();
        // serde names an unknown key in backticks; otherwise find it from the error span.
        let (line, at_span) = e
            .span()
            .map(|s| key_at(text, s.start))
            .unwrap_or((0, String::new()));
        let key = if msg.starts_with("unknown field") {
            let named = msg.split('`').nth(1).unwrap_or("").to_string();
            match at_span.rsplit_once('.') {
                Some((section, _)) => format!("{section}.{named}"),
                None if at_span.is_empty() || at_span == named => named,
                None => format!("{at_span}.{named}"),
            }
        } else {
            at_span
        };
        Error::Config {
            path: path.to_path_buf(),
            key,
            msg: format!("line {line}: {msg}"),
        }
    })
}

impl SynthConfig {
    /// Parses TOML text; `path` is only used in error messages.
    pub fn parse(text: &str, path: &Path) -> Result<Self> {
        parse_toml(text, path)
    }

    pub fn load(path: &Path) -> Result<Self> {
        let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
        Self::parse(&text, path)
    }

    /// Checks every value and returns the scene ranges for images of `size` pixels.
    pub fn check(&self, path: &Path) -> Result<SceneRanges> {
        let bad = |key: &str, msg: String| Error::Config {
            path: path.to_path_buf(),
            key: key.to_string(),
            msg,
        };
        let range = |key: &str, r: [f32; 2], lo: f32, hi: f32| -> Result<()> {
            if !(r[0].is_finite() && r[1].is_finite()) || r[0] > r[1] || r[0] < lo || r[1] > hi {
                return Err(bad(
                    key,
                    format!(
                        "[{}, {}] must be an ordered range within [{lo}, {hi}]",
                        r[0], r[1]
                    ),
                ));
            }
            Ok(())
        };
        let within = |key: &str, v: f32, lo: f32, hi: f32| -> Result<()> {
            if !v.is_finite() || v < lo || v > hi {
                return Err(bad(key, format!("{v} must be within [{lo}, {hi}]")));
            }
            Ok(())
        };
        let d = &self.dataset;
        if !(32..=4096).contains(&d.size) {
            return Err(bad(
                "dataset.size",
                format!("{} must be within [32, 4096] pixels", d.size),
            ));
        }
        if d.train + d.test == 0 {
            return Err(bad("dataset.train", "train + test must be at least 1".into()));
        }
        if d.n_id < 2 {
            return Err(bad(
                "dataset.n_id",
                format!("{} must be at least 2 identity knobs", d.n_id),
            ));
        }
        if d.n_exp < 2 {
            return Err(bad(
                "dataset.n_exp",
                format!("{} must be at least 2 expression knobs", d.n_exp),
            ));
        }
        within("dataset.bbox_jitter", d.bbox_jitter, 0.0, 0.5)?;
        range("pose.yaw", self.pose.yaw, -90.0, 90.0)?;
        range("pose.pitch", self.pose.pitch, -60.0, 60.0)?;
        range("pose.roll", self.pose.roll, -90.0, 90.0)?;
        let c = &self.camera;
        range("camera.fov", c.fov, 5.0, 120.0)?;
        range("camera.k1", c.k1, -0.5, 0.5)?;
        range("camera.k2", c.k2, -0.5, 0.5)?;
        within("camera.principal_jitter", c.principal_jitter, 0.0, 0.2)?;
        range("camera.face_fraction", c.face_fraction, 0.05, 1.0)?;
        within("camera.centre_jitter", c.centre_jitter, 0.0, 0.3)?;
        let f = &self.face;
        if f.identity_mix == 0 {
            return Err(bad("face.identity_mix", "must be at least 1".into()));
        }
        within("face.identity_noise", f.identity_noise, 0.0, 1.0)?;
        within("face.expression_max", f.expression_max, 0.0, 2.0)?;
        within("face.extreme_threshold", f.extreme_threshold, 0.0, 2.0)?;
        within("face.visibility_tolerance", f.visibility_tolerance, 0.0, 100.0)?;
        within("face.hair_probability", f.hair_probability, 0.0, 1.0)?;
        range("face.hair_volume", f.hair_volume, 0.0, 80.0)?;
        within("face.fringe_probability", f.fringe_probability, 0.0, 1.0)?;
        within("face.glasses_probability", f.glasses_probability, 0.0, 1.0)?;
        within("occlusion.probability", self.occlusion.probability, 0.0, 1.0)?;
        if self.occlusion.max_count > 8 {
            return Err(bad(
                "occlusion.max_count",
                format!("{} must be at most 8", self.occlusion.max_count),
            ));
        }
        let g = &self.degrade;
        within("degrade.blur_probability", g.blur_probability, 0.0, 1.0)?;
        range("degrade.blur_sigma", g.blur_sigma, 0.0, 10.0)?;
        range("degrade.noise_sigma", g.noise_sigma, 0.0, 0.5)?;
        within("degrade.jpeg_probability", g.jpeg_probability, 0.0, 1.0)?;
        let q = g.jpeg_quality;
        if q[0] < 1 || q[1] > 100 || q[0] > q[1] {
            return Err(bad(
                "degrade.jpeg_quality",
                format!("[{}, {}] must be an ordered range within [1, 100]", q[0], q[1]),
            ));
        }
        let b = &self.background;
        within("background.probability", b.probability, 0.0, 1.0)?;
        if !(1..=64).contains(&b.candidates) {
            return Err(bad(
                "background.candidates",
                format!("{} must be within [1, 64]", b.candidates),
            ));
        }
        b.split.check(path, "background.split")?;
        let v = &self.video;
        if v.frames == 0 {
            return Err(bad("video.frames", "must be at least 1".into()));
        }
        within("video.fps", v.fps, 1.0, 1000.0)?;
        within("video.yaw_amplitude", v.yaw_amplitude, 0.0, 90.0)?;
        within("video.pitch_amplitude", v.pitch_amplitude, 0.0, 60.0)?;
        within("video.roll_amplitude", v.roll_amplitude, 0.0, 90.0)?;
        within("video.expression_amplitude", v.expression_amplitude, 0.0, 2.0)?;
        range("video.cycles_per_100_frames", v.cycles_per_100_frames, 0.0, 50.0)?;
        for (key, side) in [("video.width", v.width), ("video.height", v.height)] {
            if let Some(n) = side {
                if !(32..=4096).contains(&n) {
                    return Err(bad(key, format!("{n} must be within [32, 4096] pixels")));
                }
            }
        }
        within("video.hair_volume", v.hair_volume, 0.0, 80.0)?;
        let t = &v.talking;
        range("video.talking.syllable_hz", t.syllable_hz, 0.5, 15.0)?;
        range("video.talking.phrase_s", t.phrase_s, 0.1, 60.0)?;
        range("video.talking.pause_s", t.pause_s, 0.0, 60.0)?;
        within("video.talking.jaw_open", t.jaw_open, 0.0, 2.0)?;
        within("video.talking.vowel", t.vowel, 0.0, 2.0)?;
        within("video.talking.smile", t.smile, 0.0, 2.0)?;
        within("video.talking.brow", t.brow, 0.0, 2.0)?;
        range(
            "video.talking.slow_cycles_per_100_frames",
            t.slow_cycles_per_100_frames,
            0.0,
            50.0,
        )?;
        range("video.hand.distance", v.hand.distance, 0.0, 500.0)?;
        range("video.hand.size", v.hand.size, 20.0, 300.0)?;
        if v.hand.targets.is_empty() || v.hand.targets.iter().any(|&i| i >= 68) {
            return Err(bad(
                "video.hand.targets",
                format!(
                    "{:?} must be a non-empty list of landmark indices below 68",
                    v.hand.targets
                ),
            ));
        }
        range("video.motion_blur.length_px", v.motion_blur.length_px, 0.0, 200.0)?;
        range("video.lighting.intensity", v.lighting.intensity, 0.0, 5.0)?;
        if v.leave.travel_frames == 0 {
            return Err(bad("video.leave.travel_frames", "must be at least 1".into()));
        }
        for (key, s) in [
            ("video.hand", v.hand.schedule()),
            ("video.leave", v.leave.schedule()),
            ("video.motion_blur", v.motion_blur.schedule()),
            ("video.lighting", v.lighting.schedule()),
        ] {
            s.ranges(v.frames).map_err(|msg| {
                let field = if msg.starts_with("duration") || msg.starts_with("cannot place") {
                    "count"
                } else {
                    "frames"
                };
                bad(&format!("{key}.{field}"), msg)
            })?;
        }
        Ok(SceneRanges {
            width: d.size,
            height: d.size,
            yaw_deg: self.pose.yaw,
            pitch_deg: self.pose.pitch,
            roll_deg: self.pose.roll,
            fov_deg: c.fov,
            k1: c.k1,
            k2: c.k2,
            principal_jitter: c.principal_jitter,
            face_fraction: c.face_fraction,
            centre_jitter: c.centre_jitter,
            identity_mix: f.identity_mix,
            identity_noise: f.identity_noise,
            expression_max: f.expression_max,
            expression_mix: f.expression_mix,
            extreme_threshold: f.extreme_threshold,
            specular: f.specular,
            occluder_probability: self.occlusion.probability,
            max_occluders: self.occlusion.max_count,
            blur_probability: g.blur_probability,
            blur_sigma: g.blur_sigma,
            noise_sigma: g.noise_sigma,
            jpeg_probability: g.jpeg_probability,
            jpeg_quality: g.jpeg_quality,
            visibility_tolerance: f.visibility_tolerance,
            hair_probability: f.hair_probability,
            hair_volume: f.hair_volume,
            fringe_probability: f.fringe_probability,
            glasses_probability: f.glasses_probability,
            backdrops: Backdrops::default(),
        })
    }

    /// Reads the `[background]` photos (after `check`); empty without `background.photos`.
    /// Errors name the config file and the key.
    pub fn backdrops(&self, path: &Path) -> Result<Backdrops> {
        let b = &self.background;
        let Some(dir) = &b.photos else {
            return Ok(Backdrops::default());
        };
        let key_error = |key: &str, e: Error| Error::Config {
            path: path.to_path_buf(),
            key: key.into(),
            msg: format!("{}: {e}", dir.display()),
        };
        let selection = b.split.check(path, "background.split")?;
        let (ds, idx) = selection
            .open(dir, DatasetOptions::new())
            .map_err(|e| key_error("background.photos", e))?;
        let set = PhotoBackdrops::load(&ds, &idx, b.probability, b.candidates)
            .map_err(|e| key_error("background.photos", e))?;
        Ok(Backdrops(Some(std::sync::Arc::new(set))))
    }
}

impl SynthConfig {
    /// Checks every value and resolves the `[video]` job writing to `out`: the scene ranges
    /// at the video's frame size (`video.width` x `video.height`, default the square
    /// `dataset.size`), the talking track and the events.
    pub fn video_spec(&self, path: &Path, out: PathBuf) -> Result<VideoSpec> {
        let mut ranges = self.check(path)?;
        let v = &self.video;
        ranges.width = v.width.unwrap_or(self.dataset.size);
        ranges.height = v.height.unwrap_or(self.dataset.size);
        let t = &v.talking;
        Ok(VideoSpec {
            out,
            frames: v.frames,
            fps: v.fps,
            seed: v.seed,
            ranges,
            yaw_amplitude: v.yaw_amplitude,
            yaw_full_range: v.yaw_full_range,
            pitch_amplitude: v.pitch_amplitude,
            roll_amplitude: v.roll_amplitude,
            expression_amplitude: v.expression_amplitude,
            expressions: v.expressions,
            cycles_per_100_frames: v.cycles_per_100_frames,
            glasses: v.glasses,
            fringe: v.fringe,
            hair_volume: v.hair_volume,
            depth: v.depth,
            talking: t.enabled.then_some(TalkingSpec {
                seed: t.seed,
                syllable_hz: t.syllable_hz,
                phrase_s: t.phrase_s,
                pause_s: t.pause_s,
                jaw_open: t.jaw_open,
                vowel: t.vowel,
                smile: t.smile,
                brow: t.brow,
                slow_cycles_per_100_frames: t.slow_cycles_per_100_frames,
            }),
            events: EventsSpec {
                hand: HandSpec {
                    schedule: v.hand.schedule(),
                    distance: v.hand.distance,
                    size: v.hand.size,
                    targets: v.hand.targets.clone(),
                },
                leave: LeaveSpec {
                    schedule: v.leave.schedule(),
                    travel_frames: v.leave.travel_frames,
                },
                motion_blur: MotionBlurSpec {
                    schedule: v.motion_blur.schedule(),
                    length_px: v.motion_blur.length_px,
                },
                lighting: LightingSpec {
                    schedule: v.lighting.schedule(),
                    intensity: v.lighting.intensity,
                },
            },
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn key_of(err: Error) -> String {
        match err {
            Error::Config { key, .. } => key,
            other => format!("not a config error: {other}"),
        }
    }

    #[test]
    fn unknown_keys_are_named_with_their_section() {
        let p = Path::new("x.toml");
        let e = SynthConfig::parse("[dataset]\ntrain = 3\nbogus = 1\n", p).err();
        assert_eq!(e.map(key_of).as_deref(), Some("dataset.bogus"));
        let e = SynthConfig::parse("[nosuch]\na = 1\n", p).err();
        assert_eq!(e.map(key_of).as_deref(), Some("nosuch"));
    }

    #[test]
    fn wrong_types_and_bad_ranges_name_the_key() {
        let p = Path::new("x.toml");
        let e = SynthConfig::parse("[pose]\nyaw = \"wide\"\n", p).err();
        assert_eq!(e.map(key_of).as_deref(), Some("pose.yaw"));
        let c = SynthConfig::parse("[pose]\nyaw = [40, -40]\n", p).expect("parses");
        assert_eq!(c.check(p).err().map(key_of).as_deref(), Some("pose.yaw"));
        let c = SynthConfig::parse("[degrade]\njpeg_quality = [0, 90]\n", p).expect("parses");
        assert_eq!(
            c.check(p).err().map(key_of).as_deref(),
            Some("degrade.jpeg_quality")
        );
        let c = SynthConfig::parse("[dataset]\nsize = 8\n", p).expect("parses");
        assert_eq!(c.check(p).err().map(key_of).as_deref(), Some("dataset.size"));
    }

    #[test]
    fn the_mean_face_is_read_and_a_bad_one_named() {
        let p = Path::new("x.toml");
        assert_eq!(SynthConfig::default().dataset.mean_face, MeanFace::Template);
        let c = SynthConfig::parse("[dataset]\nmean_face = \"300w\"\n", p).expect("parses");
        assert_eq!(c.dataset.mean_face, MeanFace::Annotated300W);
        let e = SynthConfig::parse("[dataset]\nmean_face = \"300W-ish\"\n", p).err();
        assert_eq!(e.map(key_of).as_deref(), Some("dataset.mean_face"));
    }

    #[test]
    fn defaults_are_valid_and_sections_map_onto_the_ranges() {
        let p = Path::new("x.toml");
        // Parse and check must both succeed: a failure of either fails the test.
        let c = SynthConfig::parse("[dataset]\nsize = 128\n[pose]\nyaw = [-10, 20]\n", p).expect("parses");
        let r = c.check(p).expect("checks");
        assert_eq!((r.width, r.yaw_deg), (128, [-10.0, 20.0]));
        // The defaults differ from the values above, so the parse is what set them.
        let d = SynthConfig::default().check(p).expect("defaults check");
        assert_ne!((d.width, d.yaw_deg), (128, [-10.0, 20.0]));
    }

    #[test]
    fn every_synth_config_renders_with_the_one_default_model_seed() {
        // `facefit --synth-seed` defaults to DEFAULT_MODEL_SEED; the configs must draw with it.
        let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../configs");
        let mut seen = 0;
        for e in std::fs::read_dir(&dir).expect("configs/") {
            let path = e.expect("entry").path();
            let name = path
                .file_name()
                .and_then(|n| n.to_str())
                .unwrap_or_default()
                .to_string();
            if !(name.starts_with("synth-") && name.ends_with(".toml")) {
                continue;
            }
            let text = std::fs::read_to_string(&path).expect("readable");
            let c = SynthConfig::parse(&text, &path).unwrap_or_else(|e| panic!("{name}: {e}"));
            c.check(&path).unwrap_or_else(|e| panic!("{name}: {e}"));
            assert_eq!(c.dataset.model_seed, DEFAULT_MODEL_SEED, "{name}");
            seen += 1;
        }
        assert!(seen >= 2, "found {seen} synth configs");
    }

    #[test]
    fn video_keys_are_checked_by_name() {
        let p = Path::new("x.toml");
        let e = SynthConfig::parse("[video.hand]\nframes = [[1, 5]]\nwidth = 3\n", p).err();
        assert_eq!(e.map(key_of).as_deref(), Some("video.hand.width"));
        let e = SynthConfig::parse("[video.talking]\nrate = 3\n", p).err();
        assert_eq!(e.map(key_of).as_deref(), Some("video.talking.rate"));
        let check = |text: &str| {
            let c = SynthConfig::parse(text, p).unwrap_or_default();
            c.video_spec(p, PathBuf::from("out")).err().map(key_of)
        };
        assert_eq!(
            check("[video]\nframes = 100\n[video.hand]\nframes = [[90, 120]]\n").as_deref(),
            Some("video.hand.frames")
        );
        assert_eq!(
            check("[video]\nframes = 100\n[video.leave]\nframes = [[10, 40], [30, 60]]\n").as_deref(),
            Some("video.leave.frames")
        );
        assert_eq!(
            check("[video]\nframes = 50\n[video.motion_blur]\ncount = 40\nduration = [2, 3]\n").as_deref(),
            Some("video.motion_blur.count")
        );
        assert_eq!(check("[video]\nwidth = 8\n").as_deref(), Some("video.width"));
        assert_eq!(
            check("[video.talking]\nsyllable_hz = [6, 3]\n").as_deref(),
            Some("video.talking.syllable_hz")
        );
        assert_eq!(
            check("[video.hand]\ntargets = [70]\n").as_deref(),
            Some("video.hand.targets")
        );
        let ok = SynthConfig::parse("[dataset]\nsize = 200\n[video]\nwidth = 640\nheight = 360\n", p)
            .unwrap_or_default();
        let spec = ok.video_spec(p, PathBuf::from("out"));
        assert_eq!(
            spec.map(|s| (s.ranges.width, s.ranges.height)).ok(),
            Some((640, 360))
        );
        let square = SynthConfig::parse("[dataset]\nsize = 200\n", p).unwrap_or_default();
        let spec = square.video_spec(p, PathBuf::from("out"));
        assert_eq!(
            spec.map(|s| (s.ranges.width, s.ranges.height)).ok(),
            Some((200, 200))
        );
    }
}
