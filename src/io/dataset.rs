//! Annotated face datasets: images beside same-stem `.pts` files, in a folder tree or listed in a
//! `manifest.csv`.
//!
//! Face box, in order of preference: the manifest's `x y w h`, a sidecar `<stem>.json` with
//! `"bbox": [x, y, w, h]` (0-based, as facesynth writes), else [`DerivedBoxRule`] applied to the
//! landmarks (see `bbox_rule` for the exact rule).
//!
//! Split and subset tags follow the 300-W folder convention: a path component `trainset` /
//! `testset` gives the split (`afw` is all train, `ibug` all test, as in 300-W); `lfpw`,
//! `helen`, `afw`, `ibug` name the database (also a tag);
//! `common` = lfpw + helen testsets, `challenging` = ibug, `full` = both. A sidecar's
//! `"subsets"` and `"split"` keys and a manifest's columns are honoured too (manifest first, then
//! sidecar, then folders), and any sample tagged `common` or `challenging` is also in `full`.
//! Only the last two components of the dataset root and the components below it are read, so
//! the folder the project lives in does not leak tags.

use super::bbox_rule::DerivedBoxRule;
use super::image::{image_dimensions, is_image_path};
use super::manifest::{normalise_split, read_manifest, MANIFEST_NAME};
use super::pts::read_pts;
use crate::{BBox, Error, LandmarkScheme, Result, Shape};
use rand::seq::SliceRandom;
use rand::SeedableRng;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

/// Which part of a dataset to keep.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum SplitFilter {
    Train,
    Test,
    #[default]
    All,
}

impl SplitFilter {
    fn keeps(&self, split: Option<&str>) -> bool {
        match self {
            SplitFilter::All => true,
            SplitFilter::Train => split == Some("train"),
            SplitFilter::Test => split == Some("test"),
        }
    }

    pub fn name(&self) -> &'static str {
        match self {
            SplitFilter::Train => "train",
            SplitFilter::Test => "test",
            SplitFilter::All => "all",
        }
    }
}

impl std::str::FromStr for SplitFilter {
    type Err = Error;
    fn from_str(s: &str) -> Result<Self> {
        match s.to_ascii_lowercase().as_str() {
            "all" => Ok(SplitFilter::All),
            other => match normalise_split(other).as_deref() {
                Some("train") => Ok(SplitFilter::Train),
                Some("test") => Ok(SplitFilter::Test),
                _ => Err(Error::invalid("split", s, "expected train, test or all")),
            },
        }
    }
}

/// How a dataset is opened.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DatasetOptions {
    /// Keep only this split (`All` keeps every sample).
    pub split: SplitFilter,
    /// Collect bad files in [`Dataset::skipped`] instead of failing on the first.
    pub skip_bad: bool,
    /// Read every image's header while opening, so unreadable images are caught up front.
    pub check_images: bool,
    /// Box rule for samples without a given box.
    pub derived_box: DerivedBoxRule,
    /// Keep each sidecar's JSON in [`Sample::meta`]. A facesynth sidecar parsed into a JSON
    /// value takes about 25 KB, so a 61k-image folder held 1.5 GB of it; the 2D trainers need none.
    pub keep_meta: bool,
}

impl Default for DatasetOptions {
    fn default() -> Self {
        DatasetOptions {
            split: SplitFilter::All,
            skip_bad: false,
            check_images: true,
            derived_box: DerivedBoxRule::default(),
            keep_meta: true,
        }
    }
}

impl DatasetOptions {
    pub fn new() -> Self {
        Self::default()
    }

    /// Keep only this split.
    pub fn split(mut self, split: SplitFilter) -> Self {
        self.split = split;
        self
    }

    /// Collect bad files instead of failing.
    pub fn skip_bad(mut self, skip: bool) -> Self {
        self.skip_bad = skip;
        self
    }

    /// Read image headers while opening.
    pub fn keep_meta(mut self, keep: bool) -> Self {
        self.keep_meta = keep;
        self
    }

    pub fn check_images(mut self, check: bool) -> Self {
        self.check_images = check;
        self
    }

    /// The box rule for samples without a box.
    pub fn derived_box(mut self, rule: DerivedBoxRule) -> Self {
        self.derived_box = rule;
        self
    }
}

/// Where a sample's face box came from.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum BBoxSource {
    Manifest,
    Sidecar,
    Derived,
}

/// One annotated image.
#[derive(Clone, Debug, PartialEq)]
pub struct Sample {
    pub image_path: PathBuf,
    pub pts_path: PathBuf,
    /// The image's path relative to the dataset root, without extension, `/`-separated
    /// (`testset/image_0001`); predictions are matched on it.
    pub key: String,
    /// Ground-truth landmarks, 0-based.
    pub shape: Shape,
    pub bbox: BBox,
    pub bbox_source: BBoxSource,
    /// Subset tags, sorted (`common`, `full`, `lfpw`, ...).
    pub subsets: Vec<String>,
    /// The sidecar JSON, whole (3D parameters of synthetic faces, ...).
    pub meta: Option<serde_json::Value>,
    /// `train` or `test` when known.
    pub split: Option<String>,
    /// Width and height, when headers were checked.
    pub image_size: Option<(u32, u32)>,
}

impl Sample {
    /// The image's file stem (`image_0001`).
    pub fn stem(&self) -> &str {
        self.key.rsplit('/').next().unwrap_or(&self.key)
    }
}

/// A file left out with `skip_bad`, and why.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Skipped {
    pub path: PathBuf,
    pub reason: String,
}

#[derive(Clone, Debug)]
pub struct Dataset {
    pub root: PathBuf,
    pub samples: Vec<Sample>,
    pub scheme: LandmarkScheme,
    /// Bad files left out (only with `skip_bad`); empty otherwise.
    pub skipped: Vec<Skipped>,
}

/// An image to be read, before its files are parsed.
struct Candidate {
    image: PathBuf,
    pts: PathBuf,
    key: String,
    split: Option<String>,
    subsets: Vec<String>,
    bbox: Option<BBox>,
}

const DATABASES: [&str; 4] = ["lfpw", "helen", "afw", "ibug"];

/// Marker that `facesynth dataset` keeps in its output folder while it writes, removed after the
/// manifest (written last): a folder holding it is an interrupted run and is refused.
pub const SYNTH_IN_PROGRESS: &str = ".facesynth-incomplete";

/// A sidecar key only facesynth writes: its folders are complete only with their manifest.
const SYNTH_SIDECAR_KEY: &str = "landmark_vertices";

/// The folder and its parent (a user may open `out/trainset` of a facesynth `out`).
fn folder_and_parent(root: &Path) -> impl Iterator<Item = &Path> {
    std::iter::once(root).chain(root.parent().filter(|p| !p.as_os_str().is_empty()))
}

fn interrupted_synth(root: &Path, why: &str) -> Error {
    Error::Dataset {
        path: root.to_path_buf(),
        msg: format!("{why}: an interrupted `facesynth dataset` run; run it again to complete the folder"),
    }
}

impl Dataset {
    /// Opens the dataset under `root` (a folder, or a `manifest.csv` file).
    pub fn open(root: impl AsRef<Path>, options: &DatasetOptions) -> Result<Dataset> {
        let given = root.as_ref();
        let rule = options.derived_box.check()?;
        let (root, manifest) = if given.is_file() {
            let dir = given.parent().unwrap_or(Path::new(".")).to_path_buf();
            (dir, Some(given.to_path_buf()))
        } else if given.is_dir() {
            let m = given.join(MANIFEST_NAME);
            let manifest = m.is_file().then_some(m);
            (given.to_path_buf(), manifest)
        } else {
            return Err(Error::Dataset {
                path: given.to_path_buf(),
                msg: "no such folder or manifest".into(),
            });
        };
        if let Some(dir) = folder_and_parent(&root).find(|d| d.join(SYNTH_IN_PROGRESS).exists()) {
            return Err(interrupted_synth(dir, &format!("{SYNTH_IN_PROGRESS} is present")));
        }
        let root_tags = root_components(&root);

        let mut skipped = Vec::new();
        let candidates = {
            let mut bad = |path: PathBuf, reason: String| -> Result<()> {
                if options.skip_bad {
                    skipped.push(Skipped { path, reason });
                    Ok(())
                } else {
                    Err(Error::Dataset { path, msg: reason })
                }
            };
            match &manifest {
                Some(m) => from_manifest(&root, m)?,
                None => scan(&root, &mut bad)?,
            }
        };
        if candidates.is_empty() {
            return Err(Error::Dataset {
                path: given.to_path_buf(),
                msg: format!("no images ({}) found", super::image::IMAGE_EXTENSIONS.join(", ")),
            });
        }

        let bar = crate::progress::bar(candidates.len() as u64, "reading annotations");
        let parsed: Vec<Result<(Sample, bool)>> = candidates
            .into_par_iter()
            .map(|c| {
                let r = read_sample(c, &root_tags, options.check_images, options.keep_meta, &rule);
                bar.inc(1);
                r
            })
            .collect();
        bar.finish_and_clear();

        let mut samples = Vec::with_capacity(parsed.len());
        let mut synth_sidecar = false;
        for r in parsed {
            match r {
                Ok((s, synth)) => {
                    synth_sidecar |= synth;
                    samples.push(s)
                }
                Err(e) => {
                    let path = error_path(&e);
                    if options.skip_bad {
                        skipped.push(Skipped {
                            path,
                            reason: e.to_string(),
                        });
                    } else {
                        return Err(e);
                    }
                }
            }
        }

        if manifest.is_none()
            && synth_sidecar
            && !folder_and_parent(&root).any(|d| d.join(MANIFEST_NAME).is_file())
        {
            return Err(interrupted_synth(
                &root,
                &format!("facesynth images without their {MANIFEST_NAME}"),
            ));
        }

        // The point count of most files is the reference; the others are the odd ones.
        let mut counts: BTreeMap<usize, usize> = BTreeMap::new();
        for s in &samples {
            *counts.entry(s.shape.len()).or_default() += 1;
        }
        let n_points = counts
            .iter()
            .max_by_key(|(n, c)| (**c, std::cmp::Reverse(**n)))
            .map(|(n, _)| *n)
            .unwrap_or(0);
        if counts.len() > 1 {
            let mut kept = Vec::with_capacity(samples.len());
            for s in samples {
                if s.shape.len() == n_points {
                    kept.push(s);
                    continue;
                }
                let reason = format!(
                    "{} points, but the dataset's other files have {n_points}",
                    s.shape.len()
                );
                if options.skip_bad {
                    skipped.push(Skipped {
                        path: s.pts_path,
                        reason,
                    });
                } else {
                    return Err(Error::Dataset {
                        path: s.pts_path,
                        msg: reason,
                    });
                }
            }
            samples = kept;
        }
        if samples.is_empty() {
            return Err(Error::Dataset {
                path: given.to_path_buf(),
                msg: format!("no usable samples ({} bad files skipped)", skipped.len()),
            });
        }

        let total = samples.len();
        let present: BTreeSet<String> = samples.iter().filter_map(|s| s.split.clone()).collect();
        samples.retain(|s| options.split.keeps(s.split.as_deref()));
        if samples.is_empty() {
            return Err(Error::Dataset {
                path: given.to_path_buf(),
                msg: format!(
                    "split `{}` selects none of the {total} samples (splits present: {})",
                    options.split.name(),
                    if present.is_empty() {
                        "none".to_string()
                    } else {
                        present.into_iter().collect::<Vec<_>>().join(", ")
                    }
                ),
            });
        }
        skipped.sort_by(|a, b| a.path.cmp(&b.path));
        Ok(Dataset {
            root,
            samples,
            scheme: LandmarkScheme::for_point_count(n_points),
            skipped,
        })
    }

    pub fn len(&self) -> usize {
        self.samples.len()
    }

    pub fn is_empty(&self) -> bool {
        self.samples.is_empty()
    }

    pub fn n_points(&self) -> usize {
        self.scheme.n_points
    }

    /// Every subset tag present, sorted.
    pub fn subset_names(&self) -> Vec<String> {
        let names: BTreeSet<&String> = self.samples.iter().flat_map(|s| &s.subsets).collect();
        names.into_iter().cloned().collect()
    }

    /// Indices of the samples tagged `name`, in dataset order.
    pub fn subset(&self, name: &str) -> Vec<usize> {
        (0..self.samples.len())
            .filter(|&i| self.samples[i].subsets.iter().any(|t| t == name))
            .collect()
    }

    /// A fixed, seeded split of all samples: `round(fraction * len)` go to the first list (train),
    /// the rest to the second; both sorted. The same seed gives the same split on every machine
    /// (ChaCha8).
    pub fn split_seeded(&self, fraction: f64, seed: u64) -> Result<(Vec<usize>, Vec<usize>)> {
        if !(fraction > 0.0 && fraction < 1.0) {
            return Err(Error::invalid("fraction", fraction, "must be in (0, 1)"));
        }
        let mut idx: Vec<usize> = (0..self.samples.len()).collect();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        idx.shuffle(&mut rng);
        let n_train = ((fraction * idx.len() as f64).round() as usize).min(idx.len());
        let mut test = idx.split_off(n_train);
        idx.sort_unstable();
        test.sort_unstable();
        Ok((idx, test))
    }

    /// A dataset of the samples at `indices` (in that order), sharing root, scheme and skipped
    /// list; for a seeded train / test split of a folder like LFPW.
    pub fn select(&self, indices: &[usize]) -> Result<Dataset> {
        let samples = indices
            .iter()
            .map(|&i| {
                self.samples.get(i).cloned().ok_or_else(|| Error::Dimension {
                    context: format!("sample index into dataset {}", self.root.display()),
                    expected: self.samples.len(),
                    got: i,
                })
            })
            .collect::<Result<Vec<_>>>()?;
        Ok(Dataset {
            root: self.root.clone(),
            samples,
            scheme: self.scheme.clone(),
            skipped: self.skipped.clone(),
        })
    }

    /// A one-line-per-file account of the skipped files.
    pub fn skipped_report(&self) -> String {
        self.skipped
            .iter()
            .map(|s| format!("skipped {}: {}\n", s.path.display(), s.reason))
            .collect()
    }
}

fn error_path(e: &Error) -> PathBuf {
    match e {
        Error::Io { path, .. }
        | Error::Parse { path, .. }
        | Error::Image { path, .. }
        | Error::Dataset { path, .. }
        | Error::Config { path, .. }
        | Error::ModelFile { path, .. } => path.clone(),
        _ => PathBuf::new(),
    }
}

/// The last two components of the root, lower case (`lfpw`, `trainset` for `.../lfpw/trainset`).
fn root_components(root: &Path) -> Vec<String> {
    let abs = std::fs::canonicalize(root).unwrap_or_else(|_| root.to_path_buf());
    let mut parts: Vec<String> = abs
        .components()
        .rev()
        .take(2)
        .filter_map(|c| match c {
            std::path::Component::Normal(s) => Some(s.to_string_lossy().to_ascii_lowercase()),
            _ => None,
        })
        .collect();
    parts.reverse();
    parts
}

/// Relative path without extension, `/`-separated; for an absolute manifest path only its
/// last three components (`lfpw/testset/image_0001`), so keys stay short and no tags leak in
/// from the folders above the dataset.
fn key_of(rel: &Path) -> String {
    let no_ext = rel.with_extension("");
    let parts: Vec<String> = no_ext
        .components()
        .filter_map(|c| match c {
            std::path::Component::Normal(s) => Some(s.to_string_lossy().into_owned()),
            _ => None,
        })
        .collect();
    let keep = if rel.is_absolute() { 3 } else { parts.len() };
    parts[parts.len().saturating_sub(keep)..].join("/")
}

/// Every image under `root`, sorted by path, hidden entries ignored.
fn scan(root: &Path, bad: &mut dyn FnMut(PathBuf, String) -> Result<()>) -> Result<Vec<Candidate>> {
    let mut images = Vec::new();
    let mut stack = vec![root.to_path_buf()];
    while let Some(dir) = stack.pop() {
        let entries = std::fs::read_dir(&dir).map_err(|e| Error::io(&dir, e))?;
        for entry in entries {
            let entry = entry.map_err(|e| Error::io(&dir, e))?;
            let path = entry.path();
            if entry.file_name().to_string_lossy().starts_with('.') {
                continue;
            }
            let ft = entry.file_type().map_err(|e| Error::io(&path, e))?;
            if ft.is_dir() || (ft.is_symlink() && path.is_dir()) {
                stack.push(path);
            } else if is_image_path(&path) {
                images.push(path);
            }
        }
    }
    images.sort();
    let mut by_stem: BTreeMap<PathBuf, Vec<PathBuf>> = BTreeMap::new();
    for image in &images {
        by_stem
            .entry(image.with_extension("pts"))
            .or_default()
            .push(image.clone());
    }
    let mut out = Vec::with_capacity(images.len());
    for image in images {
        let pts = image.with_extension("pts");
        let same_stem = &by_stem[&pts];
        if same_stem.len() > 1 {
            let others: Vec<String> = same_stem
                .iter()
                .filter(|p| **p != image)
                .map(|p| p.display().to_string())
                .collect();
            bad(
                image.clone(),
                format!(
                    "ambiguous ground truth: {} is shared with {}",
                    pts.display(),
                    others.join(", ")
                ),
            )?;
            continue;
        }
        let rel = image.strip_prefix(root).unwrap_or(&image);
        out.push(Candidate {
            key: key_of(rel),
            pts,
            image,
            split: None,
            subsets: Vec::new(),
            bbox: None,
        });
    }
    Ok(out)
}

fn from_manifest(root: &Path, manifest: &Path) -> Result<Vec<Candidate>> {
    let entries = read_manifest(manifest)?;
    let mut out: Vec<Candidate> = Vec::with_capacity(entries.len());
    let mut keys = BTreeMap::new();
    for e in entries {
        let image = root.join(&e.image);
        let pts = match &e.pts {
            Some(p) => root.join(p),
            None => image.with_extension("pts"),
        };
        let key = key_of(&e.image);
        if let Some(line) = keys.insert(key.clone(), e.line) {
            return Err(Error::parse(
                manifest,
                e.line,
                format!("image `{}` already listed on line {line}", e.image.display()),
            ));
        }
        out.push(Candidate {
            image,
            pts,
            key,
            split: e.split,
            subsets: e.subsets,
            bbox: e.bbox,
        });
    }
    out.sort_by(|a, b| a.image.cmp(&b.image));
    Ok(out)
}

/// The optional `<stem>.json` beside an image.
struct Sidecar {
    value: serde_json::Value,
    bbox: Option<BBox>,
    subsets: Vec<String>,
    split: Option<String>,
}

fn read_sidecar(path: &Path) -> Result<Option<Sidecar>> {
    if !path.is_file() {
        return Ok(None);
    }
    let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
    let value: serde_json::Value =
        serde_json::from_str(&text).map_err(|e| Error::parse(path, e.line(), e.to_string()))?;
    let key_err = |key: &str, msg: &str| Error::Config {
        path: path.to_path_buf(),
        key: key.to_string(),
        msg: msg.to_string(),
    };
    let bbox = match value.get("bbox") {
        None | Some(serde_json::Value::Null) => None,
        Some(v) => {
            let nums: Option<Vec<f32>> = v
                .as_array()
                .filter(|a| a.len() == 4)
                .map(|a| a.iter().filter_map(|x| x.as_f64()).map(|x| x as f32).collect());
            match nums {
                Some(n) if n.len() == 4 => {
                    let b = BBox::new(n[0], n[1], n[2], n[3]);
                    if !b.is_valid() {
                        return Err(key_err(
                            "bbox",
                            "box must be finite with positive width and height",
                        ));
                    }
                    Some(b)
                }
                _ => return Err(key_err("bbox", "expected [x, y, w, h], four numbers")),
            }
        }
    };
    let subsets = match value.get("subsets") {
        None | Some(serde_json::Value::Null) => Vec::new(),
        Some(v) => v
            .as_array()
            .and_then(|a| {
                a.iter()
                    .map(|t| t.as_str().map(str::to_string))
                    .collect::<Option<Vec<_>>>()
            })
            .ok_or_else(|| key_err("subsets", "expected an array of strings"))?,
    };
    let split = match value.get("split") {
        None | Some(serde_json::Value::Null) => None,
        Some(v) => {
            let s = v.as_str().ok_or_else(|| key_err("split", "expected a string"))?;
            Some(normalise_split(s).ok_or_else(|| key_err("split", "expected train or test"))?)
        }
    };
    Ok(Some(Sidecar {
        value,
        bbox,
        subsets,
        split,
    }))
}

/// Ground truth and box must belong to the image: a landmark may leave the frame (a tracked face
/// does, fully, in a video's leave-and-return), but not by more than four image sizes, and the
/// face box's centre must lie within the same reach.
fn check_inside_image(shape: &Shape, bbox: &BBox, (w, h): (u32, u32)) -> std::result::Result<(), String> {
    let (w, h) = (w as f32, h as f32);
    let near = |v: f32, size: f32| v >= -4.0 * size && v <= 5.0 * size;
    if let Some((i, p)) = shape
        .points()
        .enumerate()
        .find(|(_, p)| !(near(p[0], w) && near(p[1], h)))
    {
        return Err(format!(
            "landmark {} at ({}, {}) lies more than four image sizes outside",
            i + 1,
            p[0],
            p[1]
        ));
    }
    let c = bbox.centre();
    if !(near(c[0], w) && near(c[1], h)) {
        return Err(format!(
            "face box [{}, {}, {}, {}] lies more than four image sizes outside",
            bbox.x, bbox.y, bbox.width, bbox.height
        ));
    }
    Ok(())
}

/// One sample, and whether its sidecar is a facesynth one.
fn read_sample(
    c: Candidate,
    root_tags: &[String],
    check_images: bool,
    keep_meta: bool,
    rule: &DerivedBoxRule,
) -> Result<(Sample, bool)> {
    if !c.image.is_file() {
        return Err(Error::Dataset {
            path: c.image.clone(),
            msg: "image file is missing".into(),
        });
    }
    if !c.pts.is_file() {
        return Err(Error::Dataset {
            path: c.image.clone(),
            msg: format!("no ground truth: {} is missing", c.pts.display()),
        });
    }
    let shape = read_pts(&c.pts)?;
    if shape.is_empty() {
        return Err(Error::parse(&c.pts, 2, "n_points is 0"));
    }
    let sidecar = read_sidecar(&c.image.with_extension("json"))?;
    let image_size = if check_images {
        Some(image_dimensions(&c.image)?)
    } else {
        None
    };

    // 300-W folder convention.
    let mut parts: Vec<String> = root_tags.to_vec();
    parts.extend(
        c.key
            .split('/')
            .rev()
            .skip(1)
            .collect::<Vec<_>>()
            .into_iter()
            .rev()
            .map(|s| s.to_ascii_lowercase()),
    );
    let folder_split = parts.iter().rev().find_map(|p| match p.as_str() {
        "trainset" => Some("train".to_string()),
        "testset" => Some("test".to_string()),
        _ => None,
    });
    let database = parts.iter().find(|p| DATABASES.contains(&p.as_str())).cloned();
    // 300-W has no trainset/testset under afw (all training) or ibug (all test).
    let folder_split = folder_split.or_else(|| match database.as_deref() {
        Some("afw") => Some("train".to_string()),
        Some("ibug") => Some("test".to_string()),
        _ => None,
    });

    let split = c
        .split
        .clone()
        .or_else(|| sidecar.as_ref().and_then(|s| s.split.clone()))
        .or(folder_split);
    let mut tags: BTreeSet<String> = c.subsets.iter().cloned().collect();
    if let Some(s) = &sidecar {
        tags.extend(s.subsets.iter().cloned());
    }
    if let Some(db) = &database {
        tags.insert(db.clone());
        if (db == "lfpw" || db == "helen") && split.as_deref() == Some("test") {
            tags.insert("common".into());
        }
        if db == "ibug" {
            tags.insert("challenging".into());
        }
    }
    if tags.contains("common") || tags.contains("challenging") {
        tags.insert("full".into());
    }

    let file_name = c
        .image
        .file_name()
        .map(|f| f.to_string_lossy().into_owned())
        .unwrap_or_default();
    let (bbox, bbox_source) = if let Some(b) = c.bbox {
        (b, BBoxSource::Manifest)
    } else if let Some(b) = sidecar.as_ref().and_then(|s| s.bbox) {
        (b, BBoxSource::Sidecar)
    } else {
        (rule.derive(&shape, &file_name), BBoxSource::Derived)
    };
    if let Some(size) = image_size {
        check_inside_image(&shape, &bbox, size).map_err(|msg| Error::Dataset {
            path: c.pts.clone(),
            msg: format!("{msg} of the {}x{} image {}", size.0, size.1, c.image.display()),
        })?;
    }
    let meta = sidecar.map(|s| s.value);
    let synth = meta.as_ref().is_some_and(|m| m.get(SYNTH_SIDECAR_KEY).is_some());
    let sample = Sample {
        image_path: c.image,
        pts_path: c.pts,
        key: c.key,
        shape,
        bbox,
        bbox_source,
        subsets: tags.into_iter().collect(),
        meta: meta.filter(|_| keep_meta),
        split,
        image_size,
    };
    Ok((sample, synth))
}
