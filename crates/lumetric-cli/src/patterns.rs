//! `lumetric patterns`: projector patterns plus their capture.toml.

use std::path::PathBuf;

use anyhow::Result;
use clap::Args;
use lumetric::codec::gray::GrayCode;
use lumetric::codec::phase::{exponential_ladder, PhaseCode};
use lumetric::codec::{Axis, Codec, FrameKind};
use lumetric::io::manifest::Manifest;

use crate::util::{parse_size, prepare_out_dir};

/// Which projector axes to code.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum AxesArg {
    /// Columns and rows.
    Xy,
    /// Columns only (vertical stripes).
    X,
    /// Rows only (horizontal stripes).
    Y,
}

/// Which code to write.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum CodecArg {
    /// Gray code with inverses, white and black.
    Gray,
    /// N-step sinusoidal phase over a ladder of fringe counts.
    Phase,
}

/// Options of `lumetric patterns`.
#[derive(Debug, Args)]
pub struct PatternsArgs {
    /// The code.
    #[arg(long, value_enum, default_value = "gray")]
    pub codec: CodecArg,
    /// Phase: steps per fringe count (at least 3).
    #[arg(long, default_value_t = 3)]
    pub steps: u32,
    /// Phase: fringe counts across the axis, starting at 1 (default 1, 2, 4, …, 64).
    #[arg(long, value_delimiter = ',')]
    pub ladder: Option<Vec<u32>>,
    /// Projector size WxH.
    #[arg(long, value_parser = parse_size, default_value = "1024x768")]
    pub projector: (u32, u32),
    /// Coded axes (phase: x or y).
    #[arg(long, value_enum, default_value = "xy")]
    pub axes: AxesArg,
    /// Output folder: pattern_NN.png and capture.toml.
    #[arg(long)]
    pub out: PathBuf,
    /// Write every pattern through this projector linearisation LUT (from
    /// `lumetric calibrate response`).
    #[arg(long)]
    pub lut: Option<PathBuf>,
}

/// Runs `lumetric patterns`.
pub fn run(args: &PatternsArgs) -> Result<()> {
    if args.codec == CodecArg::Phase {
        return run_phase(args);
    }
    let (w, h) = args.projector;
    let codec = GrayCode::with_axes(w, h, args.axes != AxesArg::Y, args.axes != AxesArg::X)?;
    let out = prepare_out_dir(&args.out, &[])?;
    let kinds = codec.frames();
    let manifest = Manifest::for_gray(&codec, &kinds, true);
    write_patterns(&out, &manifest, &kinds, &codec, args.lut.as_deref())?;
    println!("wrote {} Gray-code patterns for a {w}x{h} projector and capture.toml to {}", kinds.len(), out.display());
    Ok(())
}

fn run_phase(args: &PatternsArgs) -> Result<()> {
    let (w, h) = args.projector;
    let axis = match args.axes {
        AxesArg::X => Axis::X,
        AxesArg::Y => Axis::Y,
        AxesArg::Xy => anyhow::bail!("--codec phase codes one axis: pass --axes x or --axes y"),
    };
    let ladder = match &args.ladder {
        Some(l) => l.clone(),
        None => exponential_ladder(64)?,
    };
    let codec = PhaseCode::new(w, h, axis, args.steps, ladder)?;
    let out = prepare_out_dir(&args.out, &[])?;
    let manifest = Manifest::for_phase(&codec, true);
    let kinds = codec.frames();
    write_patterns(&out, &manifest, &kinds, &codec, args.lut.as_deref())?;
    println!(
        "wrote {} phase patterns ({} steps × fringe counts {:?}) for a {w}x{h} projector and capture.toml to {}",
        kinds.len(),
        codec.steps(),
        codec.ladder(),
        out.display()
    );
    Ok(())
}

/// Writes each listed pattern and the manifest.
fn write_patterns(
    out: &std::path::Path,
    manifest: &Manifest,
    kinds: &[FrameKind],
    codec: &dyn Codec,
    lut: Option<&std::path::Path>,
) -> Result<()> {
    let lut = lut.map(lumetric::calib::Lut::load).transpose()?;
    for (entry, kind) in manifest.frames.iter().zip(kinds) {
        if let Some(p) = &entry.pattern {
            let pattern = codec.pattern(kind);
            let pattern = match &lut {
                Some(l) => l.apply(&pattern),
                None => pattern,
            };
            lumetric::io::write_png_u8(&out.join(p), &pattern)?;
        }
    }
    let text = format!(
        "# Project pattern_NN.png in order and save each camera frame as the `file` it lists.\n{}",
        manifest.to_toml_string()
    );
    lumetric::io::write_atomic(&out.join("capture.toml"), |w| std::io::Write::write_all(w, text.as_bytes()))?;
    Ok(())
}
