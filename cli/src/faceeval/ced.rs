//! `faceeval ced`: score prediction folders on a dataset.

use super::{parse_model_arg, parse_pred_arg, run_job, EvalJob};
use anyhow::{Context, Result};
use clap::Args;
use facecap::eval::{EvalOptions, Normalisation};
use facecap::io::DatasetOptions;
use std::path::PathBuf;

#[derive(Args, Debug)]
pub struct CedArgs {
    #[command(flatten)]
    pub data: crate::selection::DatasetSelection,
    /// A method's predictions: NAME=DIR, .pts files named like the dataset's images (repeatable).
    #[arg(long = "pred", value_name = "NAME=DIR")]
    pub preds: Vec<String>,
    /// A landmark model (SDM, GSDM or SCDM, told apart by the file's kind) to run on the dataset's
    /// face boxes: FILE or NAME=FILE (repeatable).
    #[arg(long = "model", value_name = "[NAME=]FILE")]
    pub models: Vec<String>,
    /// A landmark cascade run on each face box and on its mirror image, the two shapes averaged
    /// (test-time mirroring, twice the time): FILE or NAME=FILE (repeatable).
    #[arg(long = "model-mirrored", value_name = "[NAME=]FILE")]
    pub mirrored_models: Vec<String>,
    /// Normalising distance: inter-pupil, inter-ocular or bbox.
    #[arg(long, default_value = "inter-pupil")]
    pub norm: String,
    /// Failure threshold on the normalised error (also the AUC limit).
    #[arg(long, default_value_t = 0.08, allow_negative_numbers = true, value_parser = crate::numbers::positive)]
    pub threshold: f64,
    /// Right end of the plotted CED (default 1.25 x threshold).
    #[arg(long, allow_negative_numbers = true, value_parser = crate::numbers::positive)]
    pub ced_max: Option<f64>,
    /// Output folder.
    #[arg(long)]
    pub out: PathBuf,
    /// Title of summary.md.
    #[arg(long, default_value = "Landmark evaluation")]
    pub title: String,
    /// Hide progress bars.
    #[arg(long)]
    pub quiet: bool,
}

pub fn run(args: &CedArgs) -> Result<()> {
    facecap::progress::set_quiet(args.quiet);
    let (split, holdout) = args.data.resolve()?;
    let norm: Normalisation = args.norm.parse().context("--norm")?;
    let mut options = EvalOptions::new().norm(norm).threshold(args.threshold);
    options.ced_max = args.ced_max;
    let spec = options.check().context("evaluation options")?;
    let mut methods = args
        .preds
        .iter()
        .map(|p| parse_pred_arg(p))
        .collect::<Result<Vec<_>>>()?;
    for m in &args.models {
        methods.push(parse_model_arg(m, false)?);
    }
    for m in &args.mirrored_models {
        methods.push(parse_model_arg(m, true)?);
    }
    let job = EvalJob {
        title: args.title.clone(),
        dataset: args.data.dataset.clone(),
        options: DatasetOptions::new()
            .split(split)
            .skip_bad(args.data.skip_bad)
            .derived_box(facecap::io::DerivedBoxRule::from_name(&args.data.box_rule).context("--box-rule")?),
        holdout,
        methods,
        spec,
        out: args.out.clone(),
    };
    run_job(&job).map(|_| ())
}
