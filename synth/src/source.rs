//! Which photos of an annotated 300-W folder a job reads: the folder's own split, or one part of
//! the seeded split `facetrain` and `faceeval` make (`fraction`, `seed`), so that jobs fed by
//! real photos (profiling, photo backgrounds) can keep to the training share.

use facecap::io::{Dataset, DatasetOptions, SplitFilter};
use facecap::{Error, Result};
use serde::{Deserialize, Serialize};
use std::path::Path;

/// The `split` key as written in a config.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(untagged)]
pub enum SourceSplit {
    /// `"train"` / `"test"` / `"all"`: the folder's own split.
    Named(String),
    /// `{ fraction = 0.8, seed = 7, part = "train" }`: one part of the seeded split that
    /// `facetrain`'s `dataset.split = { fraction, seed }` makes of the same folder.
    Seeded { fraction: f64, seed: u64, part: String },
}

impl Default for SourceSplit {
    fn default() -> Self {
        SourceSplit::Named("all".into())
    }
}

/// A checked [`SourceSplit`].
#[derive(Clone, Debug, PartialEq)]
pub enum SourceSelection {
    Named(SplitFilter),
    Seeded { fraction: f64, seed: u64, train: bool },
}

impl SourceSplit {
    /// Checks the value of config key `key` (errors name `path` and the key).
    pub fn check(&self, path: &Path, key: &str) -> Result<SourceSelection> {
        let bad = |k: String, msg: String| Error::Config {
            path: path.to_path_buf(),
            key: k,
            msg,
        };
        match self {
            SourceSplit::Named(s) => s.parse().map(SourceSelection::Named).map_err(|_| {
                bad(
                    key.to_string(),
                    format!("`{s}`: expected train, test, all or {{ fraction, seed, part }}"),
                )
            }),
            SourceSplit::Seeded { fraction, seed, part } => {
                if !(*fraction > 0.0 && *fraction < 1.0) {
                    return Err(bad(
                        format!("{key}.fraction"),
                        format!("{fraction}: must be in (0, 1)"),
                    ));
                }
                let train = match part.as_str() {
                    "train" => true,
                    "test" => false,
                    other => {
                        return Err(bad(
                            format!("{key}.part"),
                            format!("`{other}`: expected train or test"),
                        ))
                    }
                };
                Ok(SourceSelection::Seeded {
                    fraction: *fraction,
                    seed: *seed,
                    train,
                })
            }
        }
    }
}

impl SourceSelection {
    /// Opens `root` with `options` narrowed to this selection's named split, and returns the
    /// selected sample indices in dataset order.
    pub fn open(&self, root: &Path, options: DatasetOptions) -> Result<(Dataset, Vec<usize>)> {
        let options = match self {
            SourceSelection::Named(filter) => options.split(*filter),
            SourceSelection::Seeded { .. } => options,
        };
        let ds = Dataset::open(root, &options)?;
        let idx = self.indices(&ds)?;
        Ok((ds, idx))
    }

    /// The selected sample indices of `ds` (opened with the named split already applied).
    pub fn indices(&self, ds: &Dataset) -> Result<Vec<usize>> {
        Ok(match *self {
            SourceSelection::Named(_) => (0..ds.len()).collect(),
            SourceSelection::Seeded {
                fraction,
                seed,
                train,
            } => {
                let (a, b) = ds.split_seeded(fraction, seed)?;
                if train {
                    a
                } else {
                    b
                }
            }
        })
    }
}
