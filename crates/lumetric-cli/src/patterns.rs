//! `lumetric patterns`: projector patterns plus their capture.toml.

use std::path::PathBuf;

use anyhow::Result;
use clap::Args;
use lumetric::codec::gray::GrayCode;
use lumetric::codec::Codec;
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

/// Options of `lumetric patterns`.
#[derive(Debug, Args)]
pub struct PatternsArgs {
    /// Projector size WxH.
    #[arg(long, value_parser = parse_size, default_value = "1024x768")]
    pub projector: (u32, u32),
    /// Coded axes.
    #[arg(long, value_enum, default_value = "xy")]
    pub axes: AxesArg,
    /// Output folder: pattern_NN.png and capture.toml.
    #[arg(long)]
    pub out: PathBuf,
}

/// Runs `lumetric patterns`.
pub fn run(args: &PatternsArgs) -> Result<()> {
    let (w, h) = args.projector;
    let codec = GrayCode::with_axes(w, h, args.axes != AxesArg::Y, args.axes != AxesArg::X)?;
    let out = prepare_out_dir(&args.out, &[])?;
    let kinds = codec.frames();
    let manifest = Manifest::for_gray(&codec, &kinds, true);
    for (entry, kind) in manifest.frames.iter().zip(&kinds) {
        if let Some(p) = &entry.pattern {
            lumetric::io::write_png_u8(&out.join(p), &codec.pattern(kind))?;
        }
    }
    let text = format!(
        "# Project pattern_NN.png in order and save each camera frame as the `file` it lists.\n{}",
        manifest.to_toml_string()
    );
    lumetric::io::write_atomic(&out.join("capture.toml"), |w| std::io::Write::write_all(w, text.as_bytes()))?;
    println!("wrote {} Gray-code patterns for a {w}x{h} projector and capture.toml to {}", kinds.len(), out.display());
    Ok(())
}
