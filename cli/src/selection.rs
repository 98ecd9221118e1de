//! The dataset flags every tool shares: which folder, which split, or the held-out part of a
//! seeded split of one folder (the images a model trained with `split = { fraction, seed }` did
//! not see). One definition, so `faceeval ced`, `faceeval partition` and `facetrain predict`
//! pick exactly the same faces for the same flags.

use anyhow::{bail, Context, Result};
use facecap::io::{Dataset, DatasetOptions, SplitFilter};
use std::path::PathBuf;

#[derive(Debug, Clone, clap::Args)]
pub struct DatasetSelection {
    /// Dataset folder (images beside .pts files) or manifest.csv.
    #[arg(long)]
    pub dataset: PathBuf,
    /// `train`, `test` or `all` (the folder's own split).
    #[arg(long, default_value = "all")]
    pub split: String,
    /// Use only the held-out part of a seeded split of the whole folder: FRACTION is the share
    /// used for training (as in facetrain's `split = { fraction, seed }`).
    #[arg(long, allow_negative_numbers = true, value_parser = crate::numbers::positive)]
    pub holdout_fraction: Option<f64>,
    /// Seed of the held-out split.
    #[arg(long, default_value_t = 7)]
    pub seed: u64,
    /// Leave out bad files (unreadable, landmarks or box far outside the image, ...) and list
    /// them, instead of stopping at the first.
    #[arg(long)]
    pub skip_bad: bool,
    /// Face boxes of images without one: `derived` (the project's rule) or `landmark-box-xS`
    /// (the tight landmark box scaled by S about its centre, e.g. landmark-box-x1.10).
    #[arg(long, default_value = "derived")]
    pub box_rule: String,
}

impl DatasetSelection {
    /// The parsed split filter and, when asked for, the held-out `(fraction, seed)`.
    pub fn resolve(&self) -> Result<(SplitFilter, Option<(f64, u64)>)> {
        let split: SplitFilter = self.split.parse().context("--split")?;
        let holdout = self.holdout_fraction.map(|f| (f, self.seed));
        if holdout.is_some() && split != SplitFilter::All {
            // facetrain's `split = { fraction, seed }` splits the whole folder; so must we.
            bail!("--holdout-fraction draws from the whole dataset: leave --split at `all`");
        }
        Ok((split, holdout))
    }

    /// Opens the dataset with `options` (its split replaced by `--split`) and returns it with
    /// the indices of the selected samples.
    pub fn open(&self, options: DatasetOptions) -> Result<(Dataset, Vec<usize>)> {
        let (split, holdout) = self.resolve()?;
        let skip_bad = self.skip_bad || options.skip_bad;
        let rule = facecap::io::DerivedBoxRule::from_name(&self.box_rule).context("--box-rule")?;
        let options = options.split(split).skip_bad(skip_bad).derived_box(rule);
        let ds = Dataset::open(&self.dataset, &options)
            .with_context(|| format!("opening dataset {}", self.dataset.display()))?;
        eprint!("{}", ds.skipped_report());
        let idx = match holdout {
            Some((fraction, seed)) => ds.split_seeded(fraction, seed).context("--holdout-fraction")?.1,
            None => (0..ds.len()).collect(),
        };
        Ok((ds, idx))
    }
}
