//! `manifest.csv`: an explicit list of a dataset's images instead of a folder scan.
//!
//! Columns (header row required, any order; only `image` is required):
//! `image` (path relative to the manifest's folder), `pts` (default: the image's stem + `.pts`),
//! `split` (`train` / `test`), `subsets` (tags separated by `;`, e.g. `common;full`),
//! `x`, `y`, `w`, `h` (face box, 0-based pixels; all four or none).

use crate::{BBox, Error, Result};
use std::path::{Path, PathBuf};

/// The file name a dataset folder is checked for before scanning.
pub const MANIFEST_NAME: &str = "manifest.csv";

#[derive(Clone, Debug, PartialEq)]
pub struct ManifestEntry {
    /// 1-based line in the manifest, for error messages.
    pub line: usize,
    pub image: PathBuf,
    pub pts: Option<PathBuf>,
    pub split: Option<String>,
    pub subsets: Vec<String>,
    pub bbox: Option<BBox>,
}

const COLUMNS: [&str; 8] = ["image", "pts", "split", "subsets", "x", "y", "w", "h"];

/// Reads a manifest; paths stay relative to its folder.
pub fn read_manifest(path: &Path) -> Result<Vec<ManifestEntry>> {
    let mut reader = csv::ReaderBuilder::new()
        .trim(csv::Trim::All)
        .flexible(false)
        .from_path(path)
        .map_err(|e| csv_error(path, e))?;
    let headers = reader.headers().map_err(|e| csv_error(path, e))?.clone();
    let mut col = [None; 8];
    for (i, h) in headers.iter().enumerate() {
        match COLUMNS.iter().position(|c| c.eq_ignore_ascii_case(h)) {
            Some(k) if col[k].is_none() => col[k] = Some(i),
            Some(_) => return Err(Error::parse(path, 1, format!("column `{h}` appears twice"))),
            None => {
                return Err(Error::parse(
                    path,
                    1,
                    format!("unknown column `{h}` (expected some of {})", COLUMNS.join(", ")),
                ))
            }
        }
    }
    if col[0].is_none() {
        return Err(Error::parse(path, 1, "missing required column `image`"));
    }
    let box_cols = col[4..8].iter().filter(|c| c.is_some()).count();
    if box_cols != 0 && box_cols != 4 {
        return Err(Error::parse(
            path,
            1,
            "box columns x, y, w, h must appear all four or not at all",
        ));
    }

    let mut entries = Vec::new();
    for record in reader.records() {
        let record = record.map_err(|e| csv_error(path, e))?;
        let line = record.position().map(|p| p.line() as usize).unwrap_or(0);
        let field = |k: usize| col[k].and_then(|i| record.get(i)).filter(|s| !s.is_empty());
        let Some(image) = field(0) else {
            return Err(Error::parse(path, line, "empty `image`"));
        };
        let split = field(2).map(|s| {
            normalise_split(s)
                .ok_or_else(|| Error::parse(path, line, format!("split `{s}` is not train or test")))
        });
        let split = split.transpose()?;
        let subsets = field(3)
            .map(|s| {
                s.split(';')
                    .map(str::trim)
                    .filter(|t| !t.is_empty())
                    .map(str::to_string)
                    .collect()
            })
            .unwrap_or_default();
        let vals: Vec<Option<&str>> = (4..8).map(field).collect();
        let bbox = match vals.iter().filter(|v| v.is_some()).count() {
            0 => None,
            4 => {
                let mut v = [0f32; 4];
                for (k, s) in vals.iter().enumerate() {
                    let s = s.unwrap_or_default();
                    v[k] = s.parse::<f32>().ok().filter(|x| x.is_finite()).ok_or_else(|| {
                        Error::parse(
                            path,
                            line,
                            format!("`{}` = `{s}` is not a finite number", COLUMNS[4 + k]),
                        )
                    })?;
                }
                let b = BBox::new(v[0], v[1], v[2], v[3]);
                if !b.is_valid() {
                    return Err(Error::parse(path, line, format!("box {v:?} has no area")));
                }
                Some(b)
            }
            _ => return Err(Error::parse(path, line, "box needs all of x, y, w, h or none")),
        };
        entries.push(ManifestEntry {
            line,
            image: PathBuf::from(image),
            pts: field(1).map(PathBuf::from),
            split,
            subsets,
            bbox,
        });
    }
    Ok(entries)
}

/// `train` / `training` / `trainset` -> `train`, likewise for test.
pub fn normalise_split(s: &str) -> Option<String> {
    match s.trim().to_ascii_lowercase().as_str() {
        "train" | "training" | "trainset" => Some("train".into()),
        "test" | "testing" | "testset" => Some("test".into()),
        _ => None,
    }
}

fn csv_error(path: &Path, e: csv::Error) -> Error {
    let line = e.position().map(|p| p.line() as usize).unwrap_or(0);
    match e.kind() {
        csv::ErrorKind::Io(_) => Error::Dataset {
            path: path.to_path_buf(),
            msg: e.to_string(),
        },
        _ => Error::parse(path, line, e.to_string()),
    }
}
