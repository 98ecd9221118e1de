//! 300-W-style synthetic datasets: `trainset/` and `testset/` folders of PNG images with 1-based
//! iBUG `.pts` files, a JSON sidecar per image (every scene parameter, the subset tags and a
//! face-detector-like box), and a `manifest.csv` that `facecap::io::Dataset` reads.

use crate::scene::{self, FaceSource, Render, SceneParams, SceneRanges};
use facecap::io::atomic::{create_dir_all, write_atomic_bytes};
use facecap::io::pts::write_pts;
use facecap::{BBox, Error, Result};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// A validated dataset job.
#[derive(Clone, Debug)]
pub struct DatasetSpec {
    pub out: PathBuf,
    pub train: usize,
    pub test: usize,
    pub seed: u64,
    pub ranges: SceneRanges,
    /// Face-detector-like box noise: centre shift and size change, as a fraction of the box.
    pub bbox_jitter: f32,
}

/// The sidecar written beside each image.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Sidecar {
    pub image: String,
    pub split: String,
    /// `common` / `challenging` (300-W rule, see `scene::subset_tags`) and always `full`.
    pub subsets: Vec<String>,
    /// Face box `[x, y, w, h]`, 0-based pixels.
    pub bbox: [f32; 4],
    /// Per landmark: visible (not self-occluded, not under an occluder, inside the image).
    pub visible: Vec<bool>,
    pub landmark_vertices: Vec<usize>,
    pub params: SceneParams,
}

/// One row of `manifest.csv`.
#[derive(Clone, Debug, PartialEq)]
pub struct ManifestRow {
    pub image: String,
    pub pts: String,
    pub split: String,
    pub subsets: Vec<String>,
    pub bbox: BBox,
}

/// The seed of image `index` of a dataset seeded `seed` (SplitMix64, so neighbours differ).
pub fn image_seed(seed: u64, index: usize) -> u64 {
    let mut z = seed ^ (index as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// A face-detector-like square box: the landmarks' box enlarged, shifted and rescaled at random.
pub fn detector_box(landmarks: &facecap::Shape, jitter: f32, seed: u64) -> BBox {
    let tight = landmarks.bbox();
    let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0xB0B5);
    let side = tight.width.max(tight.height) * 1.1 * (1.0 + jitter * rng.gen_range(-1.0f32..1.0));
    let c = tight.centre();
    let cx = c[0] + jitter * side * rng.gen_range(-1.0f32..1.0);
    let cy = c[1] + jitter * side * rng.gen_range(-1.0f32..1.0);
    BBox::new(cx - 0.5 * side, cy - 0.5 * side, side, side)
}

/// The subset tags of a rendered shot, `full` included.
pub fn subsets_of(r: &Render) -> Vec<String> {
    let mut tags: Vec<String> =
        scene::subset_tags(r.params.yaw, r.is_occluded(), r.params.extreme_expression)
            .into_iter()
            .map(String::from)
            .collect();
    tags.push("full".into());
    tags
}

/// PNG bytes of an image (fast compression: datasets are big, disks are cheap).
pub fn png_bytes(img: &image::RgbImage, path: &Path) -> Result<Vec<u8>> {
    use image::codecs::png::{CompressionType, FilterType, PngEncoder};
    use image::ImageEncoder;
    let mut buf = Vec::new();
    PngEncoder::new_with_quality(&mut buf, CompressionType::Fast, FilterType::Sub)
        .write_image(
            img.as_raw(),
            img.width(),
            img.height(),
            image::ExtendedColorType::Rgb8,
        )
        .map_err(|e| Error::Image {
            path: path.to_path_buf(),
            msg: e.to_string(),
        })?;
    Ok(buf)
}

fn json_bytes<T: Serialize>(v: &T, path: &Path) -> Result<Vec<u8>> {
    serde_json::to_vec_pretty(v).map_err(|e| Error::Dataset {
        path: path.to_path_buf(),
        msg: format!("cannot encode JSON: {e}"),
    })
}

/// Renders and writes image `index` (its split is decided by `index < spec.train`).
pub fn write_one(face: &dyn FaceSource, spec: &DatasetSpec, index: usize) -> Result<ManifestRow> {
    let r = scene::shoot(image_seed(spec.seed, index), face, &spec.ranges)?;
    write_render(spec, index, r)
}

/// Writes the rendered image `index` with its `.pts`, sidecar and manifest row.
pub fn write_render(spec: &DatasetSpec, index: usize, r: Render) -> Result<ManifestRow> {
    let seed = image_seed(spec.seed, index);
    let bbox = detector_box(&r.landmarks, spec.bbox_jitter, seed);
    let subsets = subsets_of(&r);
    let sample = SampleFiles {
        split: if index < spec.train { "train" } else { "test" },
        stem: format!("synth_{index:05}"),
        subsets,
        bbox,
    };
    let (image, landmarks) = (r.image, r.landmarks);
    write_sample(&spec.out, &sample, &image, &landmarks, |image_name| Sidecar {
        image: image_name,
        split: sample.split.into(),
        subsets: sample.subsets.clone(),
        bbox: [bbox.x, bbox.y, bbox.width, bbox.height],
        visible: r.visible,
        landmark_vertices: r.landmark_vertices,
        params: r.params,
    })
}

/// What names and tags one image of a 300-W-style folder.
#[derive(Clone, Debug)]
pub struct SampleFiles {
    /// `train` (written to `trainset/`) or `test` (`testset/`).
    pub split: &'static str,
    pub stem: String,
    pub subsets: Vec<String>,
    pub bbox: BBox,
}

/// Writes one image of a 300-W-style folder under `out`: `<split>set/<stem>.png`, its 1-based
/// `.pts`, and the JSON sidecar `sidecar` builds from the image's manifest name; returns the
/// manifest row. Every file goes through the atomic writer. `facesynth dataset` and `facesynth
/// profile` both write through here.
pub fn write_sample<S: Serialize>(
    out: &Path,
    sample: &SampleFiles,
    image: &image::RgbImage,
    landmarks: &facecap::Shape,
    sidecar: impl FnOnce(String) -> S,
) -> Result<ManifestRow> {
    let folder = if sample.split == "train" {
        "trainset"
    } else {
        "testset"
    };
    let stem = &sample.stem;
    let dir = out.join(folder);
    let png = dir.join(format!("{stem}.png"));
    write_atomic_bytes(&png, &png_bytes(image, &png)?)?;
    write_pts(dir.join(format!("{stem}.pts")), landmarks)?;
    let image_name = format!("{folder}/{stem}.png");
    let json = dir.join(format!("{stem}.json"));
    write_atomic_bytes(&json, &json_bytes(&sidecar(image_name.clone()), &json)?)?;
    Ok(ManifestRow {
        image: image_name,
        pts: format!("{folder}/{stem}.pts"),
        split: sample.split.into(),
        subsets: sample.subsets.clone(),
        bbox: sample.bbox,
    })
}

/// A 300-W-style output folder being written: `begin` marks it incomplete
/// (`facecap::io::SYNTH_IN_PROGRESS`), removes an old manifest and the temporary files a killed
/// run left; `finish` writes the manifest last and removes the mark, so readers refuse a folder
/// whose run was interrupted.
pub struct DatasetFolder {
    out: PathBuf,
    marker: PathBuf,
    manifest: PathBuf,
}

impl DatasetFolder {
    pub fn begin(out: &Path, writer: &str) -> Result<DatasetFolder> {
        create_dir_all(out.join("trainset"))?;
        create_dir_all(out.join("testset"))?;
        let marker = out.join(facecap::io::SYNTH_IN_PROGRESS);
        write_atomic_bytes(&marker, format!("{writer} is writing this folder\n").as_bytes())?;
        let manifest = out.join(facecap::io::manifest::MANIFEST_NAME);
        if manifest.exists() {
            std::fs::remove_file(&manifest).map_err(|e| Error::io(&manifest, e))?;
        }
        for dir in [out.to_path_buf(), out.join("trainset"), out.join("testset")] {
            facecap::io::atomic::remove_stale_temporaries_in(&dir);
        }
        Ok(DatasetFolder {
            out: out.to_path_buf(),
            marker,
            manifest,
        })
    }

    pub fn out(&self) -> &Path {
        &self.out
    }

    /// Writes the manifest of `rows` and removes the in-progress mark.
    pub fn finish(self, rows: &[ManifestRow]) -> Result<()> {
        write_atomic_bytes(&self.manifest, manifest_csv(rows).as_bytes())?;
        std::fs::remove_file(&self.marker).map_err(|e| Error::io(&self.marker, e))
    }
}

/// The manifest as CSV text (columns of `facecap::io::manifest`), through `facecap::io::csv_text`
/// so a field with a comma or quote stays one field.
pub fn manifest_csv(rows: &[ManifestRow]) -> String {
    let header = ["image", "pts", "split", "subsets", "x", "y", "w", "h"].map(String::from);
    let body = rows.iter().map(|r| {
        let b = &r.bbox;
        [
            r.image.clone(),
            r.pts.clone(),
            r.split.clone(),
            r.subsets.join(";"),
            b.x.to_string(),
            b.y.to_string(),
            b.width.to_string(),
            b.height.to_string(),
        ]
    });
    facecap::io::csv_text(std::iter::once(header).chain(body))
}

/// Writes `rows` as `manifest.csv` at `path`, atomically.
pub fn write_manifest(path: &Path, rows: &[ManifestRow]) -> Result<()> {
    write_atomic_bytes(path, manifest_csv(rows).as_bytes())
}

/// Counts of what was written.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct DatasetSummary {
    pub train: usize,
    pub test: usize,
    pub common: usize,
    pub challenging: usize,
    /// Tagged both `common` and `challenging` (the tags overlap; they are not a partition).
    pub both: usize,
    /// Tagged neither (only `full`).
    pub neither: usize,
}

/// Renders the whole dataset in parallel (a progress bar unless quiet) and writes the manifest.
///
/// The manifest is written last, and `facecap::io::SYNTH_IN_PROGRESS` marks the folder until
/// then, so readers refuse a run that was killed midway; the next run removes the temporary files
/// such a run leaves and rewrites every image.
pub fn generate(face: &dyn FaceSource, spec: &DatasetSpec) -> Result<DatasetSummary> {
    let folder = DatasetFolder::begin(&spec.out, "facesynth dataset")?;
    let total = spec.train + spec.test;
    let bar = facecap::progress::bar(total as u64, "rendering faces");
    // Batches of 8 share one pass over the bilinear core when building their meshes.
    let indices: Vec<usize> = (0..total).collect();
    let rows: Vec<ManifestRow> = indices
        .par_chunks(8)
        .map(|chunk| {
            let seeds: Vec<u64> = chunk.iter().map(|&i| image_seed(spec.seed, i)).collect();
            let renders = scene::shoot_batch(&seeds, face, &spec.ranges);
            let rows = chunk
                .iter()
                .zip(renders)
                .map(|(&i, r)| {
                    bar.inc(1);
                    write_render(spec, i, r?)
                })
                .collect::<Result<Vec<_>>>();
            rows
        })
        .collect::<Result<Vec<Vec<_>>>>()?
        .into_iter()
        .flatten()
        .collect();
    bar.finish_and_clear();
    folder.finish(&rows)?;
    let has = |r: &ManifestRow, t: &str| r.subsets.iter().any(|s| s == t);
    let count = |f: &dyn Fn(&ManifestRow) -> bool| rows.iter().filter(|r| f(r)).count();
    Ok(DatasetSummary {
        train: spec.train,
        test: spec.test,
        common: count(&|r| has(r, "common")),
        challenging: count(&|r| has(r, "challenging")),
        both: count(&|r| has(r, "common") && has(r, "challenging")),
        neither: count(&|r| !has(r, "common") && !has(r, "challenging")),
    })
}
