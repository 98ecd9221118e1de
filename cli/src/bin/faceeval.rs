//! faceeval: score landmark predictions on an annotated dataset (300-W protocol).

use clap::{Parser, Subcommand};
use facecap_cli::faceeval::{ced, exit_with, report};

#[derive(Parser)]
#[command(
    name = "faceeval",
    version,
    about = "Evaluate facial landmark predictions: NME, CED, AUC, failure rate"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Score prediction folders on a dataset and write CED plots, tables and per-image errors.
    Ced(ced::CedArgs),
    /// Write a full benchmark report described by a TOML config into reports/<name>/.
    Report(report::ReportArgs),
}

fn main() {
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Ced(args) => ced::run(&args),
        Command::Report(args) => report::run(&args),
    };
    exit_with(result);
}
