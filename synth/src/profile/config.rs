//! `facesynth profile` configuration: TOML (documented in `configs/profile-lfpw.toml`), unknown
//! keys rejected, every value checked into a [`ProfileSpec`] (naming its key) before any photo
//! is read.

use crate::config::parse_toml;
use facecap::io::DerivedBoxRule;
use facecap::{Error, Result};
use serde::{Deserialize, Serialize};
use std::path::Path;

pub use crate::source::{SourceSelection, SourceSplit};

#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SourceSection {
    pub split: SourceSplit,
    /// Profile at most this many photos (0 = all), the first ones in dataset order.
    pub limit: usize,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct FitSection {
    /// Seed and size of the procedural face model (as `facefit --synth-seed`).
    pub model_seed: u64,
    pub n_id: usize,
    pub n_exp: usize,
    /// Horizontal field of view assumed for the face crop, degrees.
    pub fov_deg: f32,
    /// Also fit the identity to the one photo (`facefit image --fit-identity`).
    pub fit_identity: bool,
    /// The mean face of the procedural model (`"template"` or `"300w"`, as facesynth's
    /// `dataset.mean_face`): where the model's own landmarks sit on the head.
    pub mean_face: crate::mesh::MeanFace,
}

impl Default for FitSection {
    fn default() -> Self {
        FitSection {
            model_seed: crate::config::DEFAULT_MODEL_SEED,
            n_id: 50,
            n_exp: 25,
            fov_deg: 30.0,
            fit_identity: true,
            mean_face: crate::mesh::MeanFace::Template,
        }
    }
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct CropSection {
    /// Side of the square crop around the face, in landmark-box sides.
    pub margin: f32,
    /// Side of the output images, pixels.
    pub size: u32,
}

impl Default for CropSection {
    fn default() -> Self {
        CropSection {
            margin: 2.0,
            size: 256,
        }
    }
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ViewsSection {
    /// New views per photo.
    pub count: usize,
    pub seed: u64,
    /// Target yaw, degrees: absolute (the head's yaw in the new image) unless `yaw_relative`.
    /// Views are spread over the range (one per equal slice, at random inside it).
    pub yaw: [f32; 2],
    /// `yaw` is an offset from the fitted yaw instead.
    pub yaw_relative: bool,
    /// The yaw's sign is drawn at random (`yaw = [45, 75]` gives 45-75 degrees to either side).
    pub both_sides: bool,
    /// Offsets added to the fitted pitch and roll, degrees.
    pub pitch: [f32; 2],
    pub roll: [f32; 2],
    /// Expression change: Gaussian steps of this many half-widths of the fitter's expression box
    /// added to the fitted coefficients (0 keeps the photo's expression).
    pub expression_jitter: f32,
    /// Identity change, the same way in the fitter's identity box (0 keeps the fitted identity):
    /// the photo's skin on another head shape.
    pub identity_jitter: f32,
    /// Inner landmarks (all but the jaw line) follow the surface point the annotation marks,
    /// found by casting the annotated pixel onto the fitted mesh, instead of the model's landmark
    /// vertex: a view at the photo's own pose then reproduces the annotation exactly, and every
    /// view keeps the annotators' convention rather than the model's. The jaw line always follows
    /// the model's silhouette (contour rule).
    pub anchor_landmarks: bool,
    /// Jaw-line convention: the photo's annotated-minus-model offset of each jaw point is added
    /// to the view's model jaw point, scaled by `max(0, 1 - angle / jaw_offset_fade_deg)` where
    /// `angle` is the head's rotation from the photo's pose (degrees), so near the photo's pose
    /// the jaw keeps the annotators' line and far from it the model's silhouette. 0: off.
    pub jaw_offset_fade_deg: f32,
}

impl Default for ViewsSection {
    fn default() -> Self {
        ViewsSection {
            count: 3,
            seed: 1,
            yaw: [-75.0, 75.0],
            yaw_relative: false,
            both_sides: false,
            pitch: [-10.0, 10.0],
            roll: [-10.0, 10.0],
            expression_jitter: 0.0,
            identity_jitter: 0.0,
            anchor_landmarks: true,
            jaw_offset_fade_deg: 0.0,
        }
    }
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct TextureSection {
    /// Side of the UV texture, texels.
    pub size: usize,
    /// A texel is seen when within this of the rendered depth (model units, mm) ...
    pub depth_tolerance: f32,
    /// ... and its surface faces the camera at least this much (cosine).
    pub min_cos_view: f32,
    /// Fill unseen texels from the mirrored side of the face.
    pub mirror: bool,
    /// A triangle is drawn in new views when at least this share of its texels is seen or
    /// mirrored; 0 draws the whole head (the far side in filled texture), so the jaw-line
    /// landmarks sit on a drawn silhouette at large yaw.
    pub draw_min_known: f32,
}

impl Default for TextureSection {
    fn default() -> Self {
        TextureSection {
            size: 512,
            depth_tolerance: 4.0,
            min_cos_view: 0.15,
            mirror: true,
            draw_min_known: 0.0,
        }
    }
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct CompositeSection {
    /// The original head's image region is grown by this share of the crop side before it is
    /// filled from its surroundings (the fitted mesh does not reach the real face's edge).
    pub cover_dilation: f32,
}

impl Default for CompositeSection {
    fn default() -> Self {
        CompositeSection { cover_dilation: 0.03 }
    }
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct QualitySection {
    /// Photos whose mean landmark fit residual exceeds this share of the outer-eye-corner
    /// distance are dropped.
    pub max_fit_residual: f32,
    /// Views whose rendered face has more than this share of invented texture (mirrored or
    /// filled) are dropped.
    pub max_invented_share: f32,
}

impl Default for QualitySection {
    fn default() -> Self {
        QualitySection {
            max_fit_residual: 0.08,
            max_invented_share: 0.7,
        }
    }
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct OutputSection {
    /// `train` (written to `trainset/`) or `test`.
    pub split: String,
    /// Face box in the manifest and sidecars (`derived` or `landmark-box-xS`, as `facetrain`'s
    /// `dataset.box_rule`).
    pub box_rule: String,
    /// Photos on the contact sheet (each beside its new views).
    pub sheet_faces: usize,
}

impl Default for OutputSection {
    fn default() -> Self {
        OutputSection {
            split: "train".into(),
            box_rule: "landmark-box-x1.10".into(),
            sheet_faces: 8,
        }
    }
}

/// A whole `facesynth profile` config file.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ProfileConfig {
    pub source: SourceSection,
    pub fit: FitSection,
    pub crop: CropSection,
    pub views: ViewsSection,
    pub texture: TextureSection,
    pub composite: CompositeSection,
    pub quality: QualitySection,
    pub output: OutputSection,
}

/// A checked profile job; code that receives it may assume every value is valid.
#[derive(Clone, Debug)]
pub struct ProfileSpec {
    pub config: ProfileConfig,
    pub source: SourceSelection,
    pub box_rule: DerivedBoxRule,
    pub split: &'static str,
}

impl ProfileConfig {
    pub fn parse(text: &str, path: &Path) -> Result<Self> {
        parse_toml(text, path)
    }

    pub fn load(path: &Path) -> Result<Self> {
        let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
        Self::parse(&text, path)
    }

    /// Checks every value; errors name `path` and the key.
    pub fn check(&self, path: &Path) -> Result<ProfileSpec> {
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
        let source = self.source.split.check(path, "source.split")?;
        let f = &self.fit;
        if f.n_id == 0 || f.n_exp == 0 {
            return Err(bad(
                "fit.n_id",
                format!("n_id {} and n_exp {} must be positive", f.n_id, f.n_exp),
            ));
        }
        within("fit.fov_deg", f.fov_deg, 5.0, 120.0)?;
        within("crop.margin", self.crop.margin, 1.0, 6.0)?;
        if !(32..=4096).contains(&self.crop.size) {
            return Err(bad(
                "crop.size",
                format!("{} must be within [32, 4096]", self.crop.size),
            ));
        }
        let v = &self.views;
        if v.count == 0 || v.count > 1000 {
            return Err(bad(
                "views.count",
                format!("{} must be within [1, 1000]", v.count),
            ));
        }
        if v.both_sides {
            range("views.yaw", v.yaw, 0.0, 90.0)?;
        } else {
            range("views.yaw", v.yaw, -90.0, 90.0)?;
        }
        range("views.pitch", v.pitch, -45.0, 45.0)?;
        range("views.roll", v.roll, -45.0, 45.0)?;
        within("views.expression_jitter", v.expression_jitter, 0.0, 2.0)?;
        within("views.identity_jitter", v.identity_jitter, 0.0, 2.0)?;
        within("views.jaw_offset_fade_deg", v.jaw_offset_fade_deg, 0.0, 180.0)?;
        let t = &self.texture;
        if !(64..=4096).contains(&t.size) {
            return Err(bad(
                "texture.size",
                format!("{} must be within [64, 4096]", t.size),
            ));
        }
        within("texture.depth_tolerance", t.depth_tolerance, 0.0, 100.0)?;
        within("texture.min_cos_view", t.min_cos_view, 0.0, 1.0)?;
        within("texture.draw_min_known", t.draw_min_known, 0.0, 1.0)?;
        within(
            "composite.cover_dilation",
            self.composite.cover_dilation,
            0.0,
            0.5,
        )?;
        within(
            "quality.max_fit_residual",
            self.quality.max_fit_residual,
            0.0,
            10.0,
        )?;
        within(
            "quality.max_invented_share",
            self.quality.max_invented_share,
            0.0,
            1.0,
        )?;
        let split = match self.output.split.as_str() {
            "train" => "train",
            "test" => "test",
            other => return Err(bad("output.split", format!("`{other}`: expected train or test"))),
        };
        let box_rule = DerivedBoxRule::from_name(&self.output.box_rule)
            .map_err(|e| bad("output.box_rule", e.to_string()))?;
        Ok(ProfileSpec {
            config: self.clone(),
            source,
            box_rule,
            split,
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
    fn bad_keys_and_values_name_the_key() {
        let p = Path::new("p.toml");
        let e = ProfileConfig::parse("[views]\ncount = 2\nbogus = 1\n", p).err();
        assert_eq!(e.map(key_of).as_deref(), Some("views.bogus"));
        let e = ProfileConfig::parse("[texture]\nsize = \"big\"\n", p).err();
        assert_eq!(e.map(key_of).as_deref(), Some("texture.size"));
        let c = ProfileConfig::parse("[views]\nyaw = [75, -75]\n", p).expect("parses");
        assert_eq!(c.check(p).err().map(key_of).as_deref(), Some("views.yaw"));
        let c = ProfileConfig::parse("[output]\nsplit = \"val\"\n", p).expect("parses");
        assert_eq!(c.check(p).err().map(key_of).as_deref(), Some("output.split"));
        let c = ProfileConfig::parse(
            "[source]\nsplit = { fraction = 0.8, seed = 7, part = \"dev\" }\n",
            p,
        )
        .expect("parses");
        assert_eq!(c.check(p).err().map(key_of).as_deref(), Some("source.split.part"));
        let c = ProfileConfig::parse("[quality]\nmax_invented_share = 1.5\n", p).expect("parses");
        assert_eq!(
            c.check(p).err().map(key_of).as_deref(),
            Some("quality.max_invented_share")
        );
        let c = ProfileConfig::parse("[views]\nidentity_jitter = -1.0\n", p).expect("parses");
        assert_eq!(
            c.check(p).err().map(key_of).as_deref(),
            Some("views.identity_jitter")
        );
        let e = ProfileConfig::parse("[fit]\nmean_face = \"average\"\n", p).err();
        assert_eq!(e.map(key_of).as_deref(), Some("fit.mean_face"));
        let c = ProfileConfig::parse("[fit]\nmean_face = \"300w\"\n", p).expect("parses");
        assert_eq!(c.fit.mean_face, crate::mesh::MeanFace::Annotated300W);
    }

    #[test]
    fn the_shipped_configs_check() {
        for name in [
            "profile-lfpw.toml",
            "profile-lfpw-test-45-75.toml",
            "profile-lfpw-varied.toml",
        ] {
            let path = Path::new(env!("CARGO_MANIFEST_DIR"))
                .join("../configs")
                .join(name);
            let c = ProfileConfig::load(&path).unwrap_or_else(|e| panic!("{name}: {e}"));
            c.check(&path).unwrap_or_else(|e| panic!("{name}: {e}"));
        }
        let varied = Path::new(env!("CARGO_MANIFEST_DIR")).join("../configs/profile-lfpw-varied.toml");
        let v = ProfileConfig::load(&varied).expect("parses").views;
        assert_eq!(
            (v.identity_jitter, v.expression_jitter, v.anchor_landmarks),
            (0.5, 0.3, false)
        );
    }
}
