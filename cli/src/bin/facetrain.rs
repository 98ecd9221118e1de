//! facetrain: train SDM / GSDM landmark cascades and SCDM, and predict with them.

use clap::{Parser, Subcommand};
use facecap_cli::facetrain::{predict, scdm, train};

#[derive(Parser)]
#[command(
    name = "facetrain",
    version,
    about = "Train SDM, GSDM and SCDM landmark detectors and predict landmarks with them"
)]
struct Cli {
    /// Hide progress bars.
    #[arg(long, global = true)]
    quiet: bool,
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Train a plain SDM cascade (partition = none).
    Sdm(train::TrainArgs),
    /// Train a GSDM cascade (partition from the config or --partition).
    Gsdm(train::TrainArgs),
    /// Train SCDM, the supervised coordinate descent method with the 3D bilinear model.
    Scdm(scdm::ScdmArgs),
    /// Predict landmarks for a dataset and write .pts files.
    Predict(predict::PredictArgs),
}

fn main() -> std::process::ExitCode {
    facecap_cli::memory::return_freed_memory();
    let cli = Cli::parse();
    facecap::progress::set_quiet(cli.quiet);
    let result = match &cli.command {
        Command::Sdm(a) => train::run(a, true),
        Command::Gsdm(a) => train::run(a, false),
        Command::Scdm(a) => scdm::run(a),
        Command::Predict(a) => predict::run(a),
    };
    facecap_cli::exit::exit("facetrain", result)
}
