//! facesynth: synthetic 300-W-style datasets, videos and contact sheets.

use clap::{Parser, Subcommand};
use facecap_cli::facesynth::{dataset, profile, sheet, video};

#[derive(Parser)]
#[command(
    name = "facesynth",
    version,
    about = "Render synthetic faces with full ground truth"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Render a 300-W-style dataset (trainset/, testset/, .pts, JSON sidecars, manifest.csv).
    Dataset(dataset::Args),
    /// Render a video: a PNG frame sequence with per-frame landmarks, parameters and depth.
    Video(video::Args),
    /// Draw a contact sheet of a dataset's images with their landmarks.
    Sheet(sheet::Args),
    /// Re-pose annotated real photos on the fitted 3D model (face profiling, 300W-LP style).
    Profile(profile::Args),
}

fn main() -> std::process::ExitCode {
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Dataset(a) => dataset::run(a),
        Command::Video(a) => video::run(a),
        Command::Sheet(a) => sheet::run(a),
        Command::Profile(a) => profile::run(a),
    };
    facecap_cli::exit::exit("facesynth", result)
}
