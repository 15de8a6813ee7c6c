//! `lumetric`: structured light and multi-view imaging to trusted 3D measurements.

mod calib_rig;
mod calibrate;
mod decode;
mod demo;
mod demo_integral;
mod inspect;
mod integral;
mod patterns;
mod reconstruct;
mod simulate;
mod util;

use std::process::ExitCode;

use clap::{Parser, Subcommand};

/// lumetric: coded light → correspondences → metric point clouds, meshes, and height maps with uncertainty.
#[derive(Debug, Parser)]
#[command(name = "lumetric", version, about = "lumetric: coded light → metric point clouds, meshes, and height maps with uncertainty", long_about = None)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Run the built-in Gray-code scan (or, with --phase, the step-height inspection) on the virtual rig.
    Demo(demo::DemoArgs),
    /// Calibrate: camera and projector (chessboard + Gray code), projector response and LUT, height sensitivity dz/dφ.
    #[command(subcommand)]
    Calibrate(calibrate::CalibrateCommand),
    /// Write Gray-code or phase projector patterns and the capture.toml that describes them.
    Patterns(patterns::PatternsArgs),
    /// Decode a capture folder into projector-coordinate maps (float TIFF + previews).
    Decode(decode::DecodeArgs),
    /// Height above a flat reference from two phase captures, with a σ map.
    Height(inspect::HeightArgs),
    /// Step height between two regions of height maps, with its confidence interval and verdict.
    Measure(inspect::MeasureArgs),
    /// Triangulate decoded maps with a calibrated rig into a point cloud, mesh and depth map.
    Reconstruct(reconstruct::ReconstructArgs),
    /// Integral imaging: reconstruct elemental images at any range, range targets, make range maps.
    #[command(subcommand)]
    Integral(integral::IntegralCommand),
    /// Simulate a Gray-code or phase capture of a built-in scene (frames, capture.toml, rig.toml, truth).
    Simulate(simulate::SimulateArgs),
}

fn run() -> anyhow::Result<()> {
    let cli = Cli::parse();
    match &cli.command {
        Command::Patterns(a) => patterns::run(a),
        Command::Calibrate(c) => calibrate::run(c),
        Command::Decode(a) => decode::run(a),
        Command::Demo(a) => demo::run(a),
        Command::Reconstruct(a) => reconstruct::run(a),
        Command::Height(a) => inspect::height(a),
        Command::Measure(a) => inspect::measure(a),
        Command::Simulate(a) => simulate::run(a),
        Command::Integral(c) => integral::run(c),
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
