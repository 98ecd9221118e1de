//! Training configuration files (TOML) and their validation into a resolved run.
//!
//! Every table denies unknown keys; a bad key or value is reported with the file and the key
//! before any image is read.

use crate::features::FaceCrop;
use crate::features::HogParams;
use crate::io::{Dataset, DatasetOptions, DerivedBoxRule};
use crate::train::cascade::{CascadeParams, CascadeSpec};
use crate::train::cca::CcaParams;
use crate::train::partition::{CanonicalComponent, PartitionKind, PartitionParams};
use crate::train::perturb::PerturbParams;
use crate::train::ridge::{Lambda, RidgeParams};
use crate::train::scdm::{ScdmParams, ScdmSpec};
use crate::{Error, Result};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// Which samples of the dataset folder train the model.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(untagged)]
pub enum SplitConfig {
    /// `split = "train"` / `"test"` / `"all"`: the folder's own split.
    Named(String),
    /// `split = { fraction = 0.8, seed = 7 }`: a seeded share of a single folder; training takes
    /// the first part.
    Seeded { fraction: f64, seed: u64 },
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DatasetConfig {
    pub path: PathBuf,
    #[serde(default = "default_split")]
    pub split: SplitConfig,
    /// Keep only samples tagged with one of these subsets (empty = all).
    #[serde(default)]
    pub subsets: Vec<String>,
    /// Also train on horizontally mirrored faces.
    #[serde(default)]
    pub mirror: bool,
    /// Face boxes of samples without one: `derived` (the project's jittered square) or
    /// `landmark-box-xS` (the tight landmark box scaled by S, the peers' rule); see `bbox_rule`.
    #[serde(default = "default_box_rule")]
    pub box_rule: String,
    /// How far right of the pixel centre they mark the annotations sit, image pixels, as read
    /// (`.pts` x - 1). Only mirroring uses it: a flipped face keeps the offset, so mirrored faces
    /// follow the same convention as the originals (0 for synthetic faces).
    #[serde(default)]
    pub annotation_dx: f32,
}

fn default_box_rule() -> String {
    "derived".into()
}

fn default_split() -> SplitConfig {
    SplitConfig::Named("train".into())
}

impl DatasetConfig {
    /// Checks the folder and the split; errors name `source` and the key.
    pub fn check(&self, source: &Path) -> Result<()> {
        let cfg_err = |key: &str, msg: String| Error::Config {
            path: source.to_path_buf(),
            key: key.to_string(),
            msg,
        };
        if !self.path.exists() {
            return Err(cfg_err(
                "dataset.path",
                format!("dataset folder {} does not exist", self.path.display()),
            ));
        }
        DerivedBoxRule::from_name(&self.box_rule).map_err(|e| cfg_err("dataset.box_rule", e.to_string()))?;
        match &self.split {
            SplitConfig::Named(s) => {
                if !["train", "test", "all"].contains(&s.as_str()) {
                    return Err(cfg_err(
                        "dataset.split",
                        format!("`{s}`: expected train, test, all or {{ fraction, seed }}"),
                    ));
                }
            }
            SplitConfig::Seeded { fraction, .. } => {
                if !(*fraction > 0.0 && *fraction < 1.0) {
                    return Err(cfg_err(
                        "dataset.split.fraction",
                        format!("{fraction}: must be in (0, 1)"),
                    ));
                }
            }
        }
        Ok(())
    }

    /// Opens the dataset and returns the indices of the training samples.
    pub fn training_samples(&self) -> Result<(Dataset, Vec<usize>)> {
        self.training_samples_with(true)
    }

    /// [`training_samples`](Self::training_samples), keeping the sidecars' JSON or not (the 2D
    /// trainers do not read it; SCDM's ground-truth targets do).
    pub fn training_samples_with(&self, keep_meta: bool) -> Result<(Dataset, Vec<usize>)> {
        let mut opts = DatasetOptions::new()
            .derived_box(DerivedBoxRule::from_name(&self.box_rule)?)
            .keep_meta(keep_meta);
        if let SplitConfig::Named(s) = &self.split {
            opts = opts.split(s.parse()?);
        }
        let ds = Dataset::open(&self.path, &opts)?;
        let mut idx = match &self.split {
            SplitConfig::Seeded { fraction, seed } => ds.split_seeded(*fraction, *seed)?.0,
            SplitConfig::Named(_) => (0..ds.len()).collect(),
        };
        if !self.subsets.is_empty() {
            idx.retain(|&i| ds.samples[i].subsets.iter().any(|s| self.subsets.contains(s)));
        }
        if idx.is_empty() {
            return Err(Error::Dataset {
                path: self.path.clone(),
                msg: "no training samples after the split and subset filters".into(),
            });
        }
        Ok((ds, idx))
    }
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PerturbConfig {
    pub count: usize,
    pub scale_std: f64,
    pub translation_std: f64,
    pub rotation_std_deg: f64,
    pub truncate: f64,
}

impl Default for PerturbConfig {
    fn default() -> Self {
        let p = PerturbParams::default();
        PerturbConfig {
            count: p.count,
            scale_std: p.scale_std,
            translation_std: p.translation_std,
            rotation_std_deg: p.rotation_std_deg,
            truncate: p.truncate,
        }
    }
}

/// A number or the string "auto".
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(untagged)]
pub enum LambdaConfig {
    Value(f64),
    Word(String),
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TrainConfig {
    pub dataset: DatasetConfig,
    /// "none" (SDM), "pca" (GSDM-PCA) or "sign-correlation" (GSDM-SC).
    #[serde(default = "default_partition")]
    pub partition: PartitionKind,
    #[serde(default = "default_components")]
    pub components: usize,
    #[serde(default = "default_stages")]
    pub stages: usize,
    #[serde(default = "default_lambda")]
    pub lambda: LambdaConfig,
    /// Relative penalties `lambda = "auto"` chooses from, per stage and domain.
    #[serde(default = "default_lambda_grid")]
    pub lambda_grid: Vec<f64>,
    #[serde(default = "default_feature_components")]
    pub feature_components: usize,
    #[serde(default = "default_pca_samples")]
    pub pca_samples: usize,
    #[serde(default = "default_cca_reg")]
    pub cca_regularisation: f64,
    #[serde(default = "default_true")]
    pub remove_similarity: bool,
    /// Scale each feature component to unit variance before CCA (off: centred only, so the
    /// ridge shrinks the low-variance components most).
    #[serde(default = "default_true")]
    pub standardise_features: bool,
    /// `"first"` (the most correlated canonical pairs) or `"antisymmetric"` (the most
    /// correlated ones that change sign under the mirror image).
    #[serde(default = "default_canonical_component")]
    pub canonical_component: CanonicalComponent,
    #[serde(default = "default_min_domain")]
    pub min_domain_samples: usize,
    /// Partition only the first this-many stages; the rest use the global map. Default: all.
    #[serde(default)]
    pub partition_stages: Option<usize>,
    #[serde(default = "default_holdout")]
    pub holdout_fraction: f64,
    #[serde(default = "default_seed")]
    pub seed: u64,
    pub output: PathBuf,
    /// Store weights in f32 instead of f16.
    #[serde(default)]
    pub full_precision: bool,
    #[serde(default)]
    pub perturbations: PerturbConfig,
    #[serde(default)]
    pub features: HogParams,
    #[serde(default)]
    pub crop: FaceCrop,
}

fn default_partition() -> PartitionKind {
    PartitionKind::SignCorrelation
}
fn default_components() -> usize {
    1
}
fn default_stages() -> usize {
    4
}
fn default_lambda() -> LambdaConfig {
    LambdaConfig::Word("auto".into())
}
fn default_lambda_grid() -> Vec<f64> {
    RidgeParams::default().grid
}
fn default_feature_components() -> usize {
    192
}
fn default_pca_samples() -> usize {
    1500
}
fn default_cca_reg() -> f64 {
    1e-3
}
fn default_canonical_component() -> CanonicalComponent {
    CanonicalComponent::First
}
fn default_true() -> bool {
    true
}
fn default_min_domain() -> usize {
    40
}
fn default_holdout() -> f64 {
    0.15
}
fn default_seed() -> u64 {
    7
}

/// A validated run: the config as read plus the specs derived from it.
#[derive(Clone, Debug)]
pub struct ResolvedConfig {
    pub source: PathBuf,
    pub config: TrainConfig,
    pub cascade: CascadeSpec,
    pub perturb: PerturbParams,
}

/// A TOML or type error of a config file as an error naming the key: the dotted key of the line
/// the error points at (`perturbations.count`, `stages` for `stages = -1`), else the field serde
/// names (`missing field `output``). The message keeps TOML's own multi-line excerpt with the
/// caret under the offending text.
pub fn toml_error(text: &str, path: &Path, e: &toml::de::Error) -> Error {
    Error::Config {
        path: path.to_path_buf(),
        key: key_of_toml_error(text, e),
        msg: format!("\n{}", e.to_string().trim_end()),
    }
}

fn key_of_toml_error(text: &str, e: &toml::de::Error) -> String {
    // serde names the field in backticks: "unknown field `foo`", "missing field `bar`".
    let named = e.message().split('`').nth(1).map(str::to_string);
    let msg = e.message();
    let field_error = msg.starts_with("unknown field") || msg.starts_with("missing field");
    let at = e.span().map(|s| s.start.min(text.len()));
    let table_key = at.and_then(|at| key_at(text, at));
    match (field_error, named, table_key) {
        (true, Some(field), Some((table, _))) => join_key(&table, &field),
        (true, Some(field), None) => field,
        (_, _, Some((table, Some(key)))) => join_key(&table, &key),
        (_, Some(named), _) if !named.is_empty() => named,
        (_, _, Some((table, None))) if !table.is_empty() => table,
        _ => "(file)".to_string(),
    }
}

fn join_key(table: &str, key: &str) -> String {
    if table.is_empty() {
        key.to_string()
    } else {
        format!("{table}.{key}")
    }
}

/// The table (`[a.b]` header above byte `at`, "" for the top level) and the key of the
/// `key = value` line holding `at`, if that line is one.
fn key_at(text: &str, at: usize) -> Option<(String, Option<String>)> {
    let line_start = text[..at].rfind('\n').map_or(0, |i| i + 1);
    let line_end = text[at..].find('\n').map_or(text.len(), |i| at + i);
    let line = &text[line_start..line_end];
    let table = text[..line_start]
        .lines()
        .rev()
        .map(str::trim)
        .find(|l| l.starts_with('[') && !l.starts_with("[["))
        .map(|l| l.trim_matches(|c| c == '[' || c == ']').trim().to_string())
        .unwrap_or_default();
    let key = line
        .split_once('=')
        .map(|(k, _)| k.trim().trim_matches('"').to_string())
        .filter(|k| !k.is_empty() && !k.starts_with('#'));
    Some((table, key))
}

impl TrainConfig {
    pub fn read(path: &Path) -> Result<TrainConfig> {
        let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
        Self::parse(&text, path)
    }

    pub fn parse(text: &str, path: &Path) -> Result<TrainConfig> {
        toml::from_str(text).map_err(|e| toml_error(text, path, &e))
    }

    /// Whether the config file sets the top-level `partition` key itself (it defaults to
    /// sign-correlation), so a command that fixes the partition can refuse a file that disagrees.
    pub fn declares_partition(path: &Path) -> Result<bool> {
        let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
        let table: toml::Table = text.parse().map_err(|e| toml_error(&text, path, &e))?;
        Ok(table.contains_key("partition"))
    }

    /// Checks every value and that the dataset folder exists; `source` names the file in errors.
    pub fn resolve(&self, source: &Path) -> Result<ResolvedConfig> {
        let cfg_err = |key: &str, msg: String| Error::Config {
            path: source.to_path_buf(),
            key: key.to_string(),
            msg,
        };
        let named = |e: Error| match e {
            Error::InvalidParam { name, value, reason } => cfg_err(name, format!("{value}: {reason}")),
            other => cfg_err("?", other.to_string()),
        };
        self.dataset.check(source)?;
        let kind = self.partition;
        let lambda = match &self.lambda {
            LambdaConfig::Value(v) => Lambda::Fixed(*v),
            LambdaConfig::Word(w) if w == "auto" => Lambda::Auto,
            LambdaConfig::Word(w) => {
                return Err(cfg_err("lambda", format!("`{w}`: expected a number or \"auto\"")))
            }
        };
        let params = CascadeParams {
            stages: self.stages,
            partition: PartitionParams {
                kind,
                cca: CcaParams {
                    components: self.components,
                    regularisation: self.cca_regularisation,
                },
                remove_similarity: self.remove_similarity,
                standardise_features: self.standardise_features,
                component: self.canonical_component,
                mirror: vec![],
                min_domain_samples: self.min_domain_samples,
                partition_stages: self.partition_stages,
            },
            ridge: RidgeParams {
                lambda,
                grid: self.lambda_grid.clone(),
            },
            feature_components: self.feature_components,
            pca_samples: self.pca_samples,
            holdout_fraction: self.holdout_fraction,
            seed: self.seed,
            verbose: !crate::progress::quiet_requested(),
        };
        let cascade = params.check().map_err(named)?;
        let p = &self.perturbations;
        let perturb = PerturbParams {
            count: p.count,
            scale_std: p.scale_std,
            translation_std: p.translation_std,
            rotation_std_deg: p.rotation_std_deg,
            truncate: p.truncate,
        }
        .check()
        .map_err(named)?;
        self.features
            .check()
            .and_then(|_| self.features.check_stages(self.stages))
            .map_err(|e| match e {
                Error::InvalidParam { name, value, reason } => {
                    cfg_err(&format!("features.{name}"), format!("{value}: {reason}"))
                }
                other => cfg_err("features", other.to_string()),
            })?;
        self.crop.check().map_err(named)?;
        if self.output.as_os_str().is_empty() {
            return Err(cfg_err("output", "must name a file".into()));
        }
        Ok(ResolvedConfig {
            source: source.to_path_buf(),
            config: self.clone(),
            cascade,
            perturb,
        })
    }
}

impl ResolvedConfig {
    /// Opens the dataset and returns the indices of the training samples.
    pub fn training_samples(&self) -> Result<(Dataset, Vec<usize>)> {
        self.config.dataset.training_samples()
    }

    /// The model kind written to the file.
    pub fn kind(&self) -> &'static str {
        self.cascade.params.partition.kind.model_kind()
    }

    /// The resolved config as TOML (printed before training and stored in the model).
    pub fn to_toml(&self) -> String {
        toml::to_string_pretty(&self.config).unwrap_or_else(|e| format!("# cannot print config: {e}"))
    }
}

/// Where SCDM's training parameters `P*` come from.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum ScdmTargets {
    /// Per face: the ground truth where its sidecar has synthetic 3D parameters (rendered or
    /// profiled faces), else a fit (real photos).
    Auto,
    /// The synthetic ground truth (`params` in the facesynth sidecars).
    GroundTruth,
    /// Fit the bilinear model to the 2D annotations (Eq. 3.18-3.19).
    Fit,
}

/// `[perturbations]` of an SCDM config: the initial parameter sets per face.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ScdmPerturbConfig {
    pub count: usize,
    pub translation_std: f64,
    pub scale_std: f64,
    pub rotation_std_deg: f64,
    pub truncate: f64,
}

impl Default for ScdmPerturbConfig {
    fn default() -> Self {
        let p = ScdmParams::default();
        ScdmPerturbConfig {
            count: p.perturbations,
            translation_std: p.translation_std,
            scale_std: p.scale_std,
            rotation_std_deg: p.roll_std_deg,
            truncate: p.truncate,
        }
    }
}

/// `facetrain scdm --config FILE`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ScdmConfig {
    pub dataset: DatasetConfig,
    pub output: PathBuf,
    #[serde(default = "default_stages")]
    pub stages: usize,
    #[serde(default = "default_lambda")]
    pub lambda: LambdaConfig,
    #[serde(default = "default_scdm_components")]
    pub feature_components: usize,
    #[serde(default = "default_pca_samples")]
    pub pca_samples: usize,
    #[serde(default = "default_holdout")]
    pub holdout_fraction: f64,
    #[serde(default = "default_seed")]
    pub seed: u64,
    #[serde(default)]
    pub full_precision: bool,
    #[serde(default = "default_targets")]
    pub targets: ScdmTargets,
    /// Choose the expression and identity penalties by the landmark error they leave.
    #[serde(default = "default_true")]
    pub landmark_metric: bool,
    /// From the second stage on, two descent domains by the sign of the estimated yaw.
    #[serde(default = "default_true")]
    pub yaw_domains: bool,
    /// A descent domain with fewer training samples uses the stage's global map.
    #[serde(default = "default_scdm_min_domain")]
    pub min_domain_samples: usize,
    /// Nominal focal length in face-box sides, or "auto" (the median of the synthetic cameras,
    /// else 3).
    #[serde(default = "default_lambda")]
    pub focal: LambdaConfig,
    /// A face-model file (`facefit`'s format); absent: the procedural model named by the
    /// dataset's `facesynth.toml`, else the default procedural model.
    #[serde(default)]
    pub face_model: Option<PathBuf>,
    #[serde(default)]
    pub perturbations: ScdmPerturbConfig,
    #[serde(default)]
    pub features: HogParams,
    #[serde(default)]
    pub crop: FaceCrop,
}

fn default_scdm_components() -> usize {
    128
}
fn default_scdm_min_domain() -> usize {
    200
}
fn default_targets() -> ScdmTargets {
    ScdmTargets::Auto
}

/// A checked SCDM config.
#[derive(Clone, Debug)]
pub struct ResolvedScdm {
    pub source: PathBuf,
    pub config: ScdmConfig,
    pub spec: ScdmSpec,
    /// `None`: choose from the data.
    pub focal: Option<f64>,
}

impl ScdmConfig {
    pub fn read(path: &Path) -> Result<ScdmConfig> {
        let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
        Self::parse(&text, path)
    }

    pub fn parse(text: &str, path: &Path) -> Result<ScdmConfig> {
        toml::from_str(text).map_err(|e| toml_error(text, path, &e))
    }

    pub fn resolve(&self, source: &Path) -> Result<ResolvedScdm> {
        let cfg_err = |key: &str, msg: String| Error::Config {
            path: source.to_path_buf(),
            key: key.to_string(),
            msg,
        };
        self.dataset.check(source)?;
        if self.dataset.mirror {
            return Err(cfg_err(
                "dataset.mirror",
                "SCDM cannot mirror faces (the 3D targets would need a mirrored model)".into(),
            ));
        }
        let lambda = match &self.lambda {
            LambdaConfig::Value(v) => Lambda::Fixed(*v),
            LambdaConfig::Word(w) if w == "auto" => Lambda::Auto,
            LambdaConfig::Word(w) => {
                return Err(cfg_err("lambda", format!("`{w}`: expected a number or \"auto\"")))
            }
        };
        let focal = match &self.focal {
            LambdaConfig::Value(v) if v.is_finite() && *v > 0.1 && *v < 100.0 => Some(*v),
            LambdaConfig::Value(v) => {
                return Err(cfg_err("focal", format!("{v}: must be in (0.1, 100) box sides")))
            }
            LambdaConfig::Word(w) if w == "auto" => None,
            LambdaConfig::Word(w) => {
                return Err(cfg_err("focal", format!("`{w}`: expected a number or \"auto\"")))
            }
        };
        if let Some(f) = &self.face_model {
            if !f.exists() {
                return Err(cfg_err("face_model", format!("{} does not exist", f.display())));
            }
        }
        let p = &self.perturbations;
        let params = ScdmParams {
            stages: self.stages,
            feature_components: self.feature_components,
            pca_samples: self.pca_samples,
            ridge: RidgeParams {
                lambda,
                ..crate::train::scdm::scdm_ridge()
            },
            holdout_fraction: self.holdout_fraction,
            perturbations: p.count,
            translation_std: p.translation_std,
            scale_std: p.scale_std,
            roll_std_deg: p.rotation_std_deg,
            truncate: p.truncate,
            seed: self.seed,
            landmark_metric: self.landmark_metric,
            yaw_domains: self.yaw_domains,
            min_domain_samples: self.min_domain_samples,
            verbose: !crate::progress::quiet_requested(),
        };
        let spec = params.check().map_err(|e| match e {
            Error::InvalidParam { name, value, reason } => cfg_err(name, format!("{value}: {reason}")),
            other => cfg_err("?", other.to_string()),
        })?;
        self.features.check().map_err(|e| match e {
            Error::InvalidParam { name, value, reason } => {
                cfg_err(&format!("features.{name}"), format!("{value}: {reason}"))
            }
            other => cfg_err("features", other.to_string()),
        })?;
        if !self.features.stage_scales.is_empty() {
            return Err(cfg_err(
                "features.stage_scales",
                "SCDM samples every stage at the same scales; leave the key out".into(),
            ));
        }
        self.crop.check().map_err(|e| cfg_err("crop", e.to_string()))?;
        if self.output.as_os_str().is_empty() {
            return Err(cfg_err("output", "must name a file".into()));
        }
        Ok(ResolvedScdm {
            source: source.to_path_buf(),
            config: self.clone(),
            spec,
            focal,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn base(dir: &Path) -> String {
        format!(
            "output = \"{}/m.bin\"\n[dataset]\npath = \"{}\"\nsplit = {{ fraction = 0.8, seed = 7 }}\n",
            dir.display(),
            dir.display()
        )
    }

    #[test]
    fn unknown_key_is_named() {
        let dir = tempfile::tempdir().unwrap();
        let text = base(dir.path()) + "[perturbations]\ncount = 3\nwobble = 1\n";
        let e = TrainConfig::parse(&text, Path::new("c.toml")).unwrap_err();
        let s = e.to_string();
        assert!(s.contains("c.toml") && s.contains("wobble"), "{s}");
    }

    fn key_of(text: &str) -> String {
        match TrainConfig::parse(text, Path::new("c.toml")) {
            Err(Error::Config { key, msg, .. }) => {
                // TOML's excerpt stays multi-line, with the line number and a caret.
                assert!(
                    msg.contains("line ") && msg.contains('^') && msg.contains('\n'),
                    "{msg}"
                );
                key
            }
            other => panic!("expected a config error, got {other:?}"),
        }
    }

    #[test]
    fn type_errors_name_the_key_not_the_value() {
        // `stages = -1` used to report key `-1`; a wrong type reported key `?`.
        let dir = tempfile::tempdir().unwrap();
        let b = base(dir.path());
        assert_eq!(key_of(&format!("stages = -1\n{b}")), "stages");
        assert_eq!(key_of(&format!("stages = \"four\"\n{b}")), "stages");
        assert_eq!(
            key_of(&format!("{b}[perturbations]\ncount = 2.5\n")),
            "perturbations.count"
        );
        assert_eq!(
            key_of(&format!("{b}[features]\ncell_size = true\n")),
            "features.cell_size"
        );
        assert_eq!(key_of(&format!("{b}mirror = \"yes\"\n")), "dataset.mirror");
        assert_eq!(
            key_of(&format!("{b}[perturbations]\nwobble = 1\n")),
            "perturbations.wobble"
        );
        assert_eq!(key_of("[dataset]\npath = \"x\"\n"), "output");
        let scdm = ScdmConfig::parse(&format!("stages = -1\n{b}"), Path::new("s.toml"));
        assert!(matches!(scdm, Err(Error::Config { ref key, .. }) if key == "stages"));
    }

    #[test]
    fn missing_dataset_and_bad_values_are_named_before_work() {
        let dir = tempfile::tempdir().unwrap();
        let good = TrainConfig::parse(&base(dir.path()), Path::new("c.toml")).unwrap();
        assert!(good.resolve(Path::new("c.toml")).is_ok());
        let mut gone = good.clone();
        gone.dataset.path = dir.path().join("nope");
        let s = gone.resolve(Path::new("c.toml")).unwrap_err().to_string();
        assert!(s.contains("dataset.path") && s.contains("nope"), "{s}");
        let mut bad = good.clone();
        bad.stages = 0;
        assert!(bad
            .resolve(Path::new("c.toml"))
            .unwrap_err()
            .to_string()
            .contains("`stages`"));
        let mut bad = good.clone();
        bad.perturbations.rotation_std_deg = 90.0;
        let s = bad.resolve(Path::new("c.toml")).unwrap_err().to_string();
        assert!(s.contains("perturbations.rotation_std_deg"), "{s}");
        let s = TrainConfig::parse(
            "partition = \"kmeans\"\noutput = \"m.bin\"\n[dataset]\npath = \"d\"\n",
            Path::new("c.toml"),
        )
        .unwrap_err()
        .to_string();
        assert!(s.contains("partition") && s.contains("kmeans"), "{s}");
    }
}
