//! `lumetric`: structured light and multi-view imaging to trusted 3D measurements.

mod decode;
mod patterns;
mod util;

use std::process::ExitCode;

use clap::{Parser, Subcommand};

/// lumetric: coded light → correspondences → metric point clouds, meshes and maps.
#[derive(Debug, Parser)]
#[command(name = "lumetric", version, about, long_about = None)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Write Gray-code projector patterns and the capture.toml that describes them.
    Patterns(patterns::PatternsArgs),
    /// Decode a capture folder into projector-coordinate maps (float TIFF + previews).
    Decode(decode::DecodeArgs),
}

fn run() -> anyhow::Result<()> {
    let cli = Cli::parse();
    match &cli.command {
        Command::Patterns(a) => patterns::run(a),
        Command::Decode(a) => decode::run(a),
    }
}

fn main() -> ExitCode {
    match run() {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            // One line: the chain of causes joined, most specific last.
            let msg: Vec<String> = e.chain().map(ToString::to_string).collect();
            eprintln!("error: {}", msg.join(": "));
            ExitCode::FAILURE
        }
    }
}
