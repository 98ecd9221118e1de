//! faceeval: score landmark predictions on an annotated dataset (300-W protocol).

use clap::{Parser, Subcommand};
use facecap_cli::faceeval::{ced, depth, detect, mesh, partition, report, track};
use std::process::ExitCode;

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
    /// Per stage, how GSDM descent domains split left- from right-facing faces.
    Partition(partition::PartitionArgs),
    /// Landmark and 3D mesh error of SCDM and of 2D detectors followed by the model fit (thesis Table 3.3).
    Mesh(mesh::MeshArgs),
    /// Score tracked videos (facetrack output): per-frame NME, jitter, expression smoothness,
    /// mesh and identity error, recovery after the face returns.
    Track(track::TrackArgs),
    /// Face detector: detection rate, box error per yaw bin, speed, box mapping and its NME cost.
    Detect(detect::DetectArgs),
    /// Depth maps (facedepth's method, DTAM, the face model alone) against a synthetic
    /// video's ground-truth depth (thesis Table 5.2).
    Depth(depth::DepthArgs),
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Ced(args) => ced::run(&args),
        Command::Report(args) => report::run(&args),
        Command::Partition(args) => partition::run(&args),
        Command::Mesh(args) => mesh::run(&args),
        Command::Track(args) => track::run(&args),
        Command::Detect(args) => detect::run(&args),
        Command::Depth(args) => depth::run(&args),
    };
    facecap_cli::exit::exit("faceeval", result)
}
