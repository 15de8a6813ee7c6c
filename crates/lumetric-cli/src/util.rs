//! Helpers shared by the subcommands: output folders, sizes, progress.

use std::io::IsTerminal;
use std::path::Path;

use anyhow::{bail, Result};
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};

/// Parses `WxH` (e.g. `1024x768`).
pub fn parse_size(s: &str) -> Result<(u32, u32), String> {
    let (w, h) = s.split_once(['x', 'X']).ok_or_else(|| format!("\"{s}\": expected WIDTHxHEIGHT, e.g. 1024x768"))?;
    let w: u32 = w.trim().parse().map_err(|_| format!("\"{s}\": width is not a whole number"))?;
    let h: u32 = h.trim().parse().map_err(|_| format!("\"{s}\": height is not a whole number"))?;
    if w == 0 || h == 0 {
        return Err(format!("\"{s}\": width and height must be positive"));
    }
    Ok((w, h))
}

/// A flag value that must be a finite number above 0; the error names the flag.
pub fn positive(flag: &str, v: f64) -> Result<f64> {
    if !(v.is_finite() && v > 0.0) {
        bail!("{flag}: must be a positive number, got {v}");
    }
    Ok(v)
}

/// A spinner for a long step: drawn on a terminal, silent in a pipe.
pub fn step(msg: &str) -> ProgressBar {
    let pb = ProgressBar::new_spinner();
    if std::io::stderr().is_terminal() {
        pb.set_style(
            ProgressStyle::with_template("{spinner} {msg} {elapsed}")
                .unwrap_or_else(|_| ProgressStyle::default_spinner()),
        );
        pb.enable_steady_tick(std::time::Duration::from_millis(100));
    } else {
        pb.set_draw_target(ProgressDrawTarget::hidden());
    }
    pb.set_message(msg.to_string());
    pb
}

/// Writes JSON to `path` through a temporary file.
pub fn write_json(path: &Path, value: &serde_json::Value) -> Result<()> {
    let text = serde_json::to_string_pretty(value)?;
    lumetric::io::write_atomic(path, |w| std::io::Write::write_all(w, format!("{text}\n").as_bytes()))?;
    Ok(())
}

/// Writes a grey image scaled from its 0.5 % to 99.5 % percentiles with `title` above
/// (no data in the preview's no-data colour, with its swatch).
pub fn write_grey_png(path: &Path, img: &lumetric::image::Image<f32>, title: &str) -> Result<()> {
    lumetric::io::preview::write_grey_preview(path, img, title)?;
    Ok(())
}
