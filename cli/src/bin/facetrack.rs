//! facetrack: follow a face through a video: per-frame landmarks, head pose, expression, the
//! person's identity and focal length, meshes and overlays.

use clap::Parser;
use std::process::ExitCode;

#[derive(Parser)]
#[command(
    name = "facetrack",
    version,
    about = "Track a face through a video: landmarks, head pose, expression, identity and meshes per frame"
)]
struct Cli {
    /// Hide progress bars.
    #[arg(long)]
    quiet: bool,
    #[command(flatten)]
    args: facecap_cli::facetrack::Args,
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    facecap::progress::set_quiet(cli.quiet);
    facecap_cli::exit::exit("facetrack", facecap_cli::facetrack::run(&cli.args))
}
