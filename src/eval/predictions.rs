//! Reading a method's predictions from a folder of `.pts` files (as written by facecap, dlib or
//! any other tool): a prediction is matched to a dataset image by relative path
//! (`<dir>/<key>.pts`), else by file stem when that stem is unique in the folder.

use super::benchmark::MethodPredictions;
use crate::io::{read_pts, Dataset};
use crate::{Error, Result};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// What loading a prediction folder found besides the predictions.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct PredictionLoad {
    /// `.pts` files in the folder that match no dataset image.
    pub unmatched: Vec<PathBuf>,
    /// The file each sample's prediction came from (`None` = missing).
    pub sources: Vec<Option<PathBuf>>,
}

fn pts_files(dir: &Path) -> Result<Vec<PathBuf>> {
    let mut out = Vec::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for entry in std::fs::read_dir(&d).map_err(|e| Error::io(&d, e))? {
            let entry = entry.map_err(|e| Error::io(&d, e))?;
            let path = entry.path();
            if entry.file_name().to_string_lossy().starts_with('.') {
                continue;
            }
            if path.is_dir() {
                stack.push(path);
            } else if path.extension().is_some_and(|e| e.eq_ignore_ascii_case("pts")) {
                out.push(path);
            }
        }
    }
    out.sort();
    Ok(out)
}

/// Loads the predictions in `dir` for every sample of `dataset`. A prediction with the wrong
/// number of points, or a file that does not parse, is an error naming the file.
pub fn load_prediction_folder(
    name: &str,
    dir: impl AsRef<Path>,
    dataset: &Dataset,
) -> Result<(MethodPredictions, PredictionLoad)> {
    let dir = dir.as_ref();
    if !dir.is_dir() {
        return Err(Error::Dataset {
            path: dir.to_path_buf(),
            msg: format!("prediction folder of method `{name}` does not exist"),
        });
    }
    let files = pts_files(dir)?;
    let mut by_stem: BTreeMap<String, Vec<&PathBuf>> = BTreeMap::new();
    for f in &files {
        if let Some(stem) = f.file_stem() {
            by_stem
                .entry(stem.to_string_lossy().into_owned())
                .or_default()
                .push(f);
        }
    }
    let mut used = vec![false; files.len()];
    let index: BTreeMap<&PathBuf, usize> = files.iter().enumerate().map(|(i, f)| (f, i)).collect();
    let mut preds = Vec::with_capacity(dataset.len());
    let mut sources = Vec::with_capacity(dataset.len());
    for sample in &dataset.samples {
        let by_path = dir.join(format!("{}.pts", sample.key));
        let source = if by_path.is_file() {
            Some(by_path)
        } else {
            match by_stem.get(sample.stem()).map(|v| v.as_slice()) {
                Some([one]) => Some((*one).clone()),
                Some(many) if many.len() > 1 => {
                    return Err(Error::Dataset {
                        path: dir.to_path_buf(),
                        msg: format!(
                            "method `{name}`: image {} matches {} files by stem ({}); lay the folder out like the dataset",
                            sample.key,
                            many.len(),
                            many.iter().map(|p| p.display().to_string()).collect::<Vec<_>>().join(", ")
                        ),
                    })
                }
                _ => None,
            }
        };
        let pred = match &source {
            None => None,
            Some(path) => {
                if let Some(&i) = index.get(path) {
                    used[i] = true;
                }
                let shape = read_pts(path)?;
                if shape.len() != dataset.n_points() {
                    return Err(Error::Dataset {
                        path: path.clone(),
                        msg: format!(
                            "method `{name}`: prediction has {} points, the dataset has {}",
                            shape.len(),
                            dataset.n_points()
                        ),
                    });
                }
                Some(shape)
            }
        };
        preds.push(pred);
        sources.push(source);
    }
    let unmatched = files
        .iter()
        .zip(&used)
        .filter(|(_, u)| !**u)
        .map(|(f, _)| f.clone())
        .collect();
    Ok((
        MethodPredictions {
            name: name.to_string(),
            preds,
        },
        PredictionLoad { unmatched, sources },
    ))
}
