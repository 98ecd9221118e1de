//! facedepth: per expression cluster of a tracked video, a depth map with the face as prior
//! (thesis Sec. 5.3), its point cloud and novel views.

use clap::Parser;
use std::process::ExitCode;

#[derive(Parser)]
#[command(
    name = "facedepth",
    version,
    about = "Depth maps of a tracked face video, one per expression cluster, with the tracked face as prior"
)]
struct Cli {
    /// Hide progress bars.
    #[arg(long)]
    quiet: bool,
    #[command(flatten)]
    args: facecap_cli::facedepth::Args,
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    facecap::progress::set_quiet(cli.quiet);
    facecap_cli::exit::exit("facedepth", facecap_cli::facedepth::run(&cli.args))
}
