//! facefit: fit the 3D bilinear face model to 2D landmarks (one image or a sequence).

use clap::Parser;
use facecap_cli::facefit::{self, Command};
use std::process::ExitCode;

#[derive(Parser)]
#[command(
    name = "facefit",
    version,
    about = "Fit the 3D bilinear face model to 2D landmarks"
)]
struct Cli {
    /// Hide progress bars.
    #[arg(long, global = true)]
    quiet: bool,
    #[command(subcommand)]
    command: Command,
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    facecap::progress::set_quiet(cli.quiet);
    facecap_cli::exit::exit("facefit", facefit::run(cli.command))
}
