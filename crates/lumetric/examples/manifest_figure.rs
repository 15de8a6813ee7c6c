//! `cargo run -p lumetric --example manifest_figure -- docs/img/capture-conventions.svg`
//!
//! Draws the conventions figure of `docs/capture-manifest.md` from lumetric's
//! own pattern renderer: 48 projector columns of a hybrid code (period 16 px,
//! 3 steps, Gray code of 8 px blocks), with pixel centres, the phase origin,
//! the shift sign and the Gray bit order marked.

use std::fmt::Write as _;

use lumetric::codec::hybrid::{HybridCode, HybridParams};
use lumetric::codec::{Codec, FrameKind};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let out = std::env::args().nth(1).unwrap_or_else(|| "docs/img/capture-conventions.svg".into());
    let (n, p, b) = (48u32, 16u32, 8u32);
    let codec = HybridCode::new(HybridParams { block_px: b, ..HybridParams::columns(n, 1, p, 3) })?;
    let kinds = codec.frames();
    let (cell, left, top, row_h) = (16.0f64, 240.0f64, 70.0f64, 30.0f64);
    let msb = codec.gray_bits(lumetric::codec::Axis::X) - 1;
    let rows = kinds.len() as f64;
    let width = left + cell * f64::from(n) + 30.0;
    let height = top + row_h * (rows + 1.0) + 150.0;
    let mut s = String::new();
    writeln!(
        s,
        r#"<svg xmlns="http://www.w3.org/2000/svg" width="{width}" height="{height}" font-family="sans-serif" font-size="12">"#
    )?;
    writeln!(s, r#"<rect width="100%" height="100%" fill="white"/>"#)?;
    writeln!(
        s,
        r#"<text x="10" y="22" font-size="15" font-weight="bold">capture.toml conventions: hybrid, period_px = {p}, block_px = {b}, steps = 3, axis x</text>"#
    )?;
    // Column indices at the pixel centres.
    for x in 0..n {
        let cx = left + cell * (f64::from(x) + 0.5);
        if x % 4 == 0 || x == n - 1 {
            writeln!(s, r#"<text x="{cx}" y="{}" text-anchor="middle">{x}</text>"#, top - 22.0)?;
        }
        writeln!(s, r##"<line x1="{cx}" y1="{}" x2="{cx}" y2="{}" stroke="#888"/>"##, top - 14.0, top - 4.0)?;
    }
    writeln!(s, r#"<text x="10" y="{}">projector x (pixel centres)</text>"#, top - 22.0)?;
    for (r, kind) in kinds.iter().enumerate() {
        let y0 = top + row_h * r as f64;
        let img = codec.pattern(kind);
        for x in 0..n as usize {
            let v = img[(x, 0)];
            writeln!(
                s,
                r#"<rect x="{}" y="{y0}" width="{cell}" height="{}" fill="rgb({v},{v},{v})" stroke="none"/>"#,
                left + cell * x as f64,
                row_h - 4.0
            )?;
        }
        writeln!(
            s,
            r##"<rect x="{left}" y="{y0}" width="{}" height="{}" fill="none" stroke="#444"/>"##,
            cell * f64::from(n),
            row_h - 4.0
        )?;
        let label = match *kind {
            FrameKind::Phase { step, steps, .. } => format!("frame {r}: phase step {step} of {steps}"),
            FrameKind::Gray { bit, .. } => {
                let role = if bit == 0 {
                    " (complementary)"
                } else if bit == msb {
                    " (MSB)"
                } else {
                    ""
                };
                format!("frame {r}: gray bit {bit}{role}")
            }
            _ => kind.describe(),
        };
        writeln!(s, r#"<text x="10" y="{}">{label}</text>"#, y0 + row_h / 2.0 + 2.0)?;
    }
    // The phase of step 0 as a sawtooth: −π at the origin (the centre of pixel 0), +2π per period.
    let y_base = top + row_h * rows + 60.0;
    let amp = 40.0;
    let origin = codec.params().phase_origin_px;
    let mut path = String::new();
    for i in 0..=(n * 4) {
        let u = f64::from(i) / 4.0 - 0.5;
        let phi = std::f64::consts::TAU * (u - origin).rem_euclid(f64::from(p)) / f64::from(p) - std::f64::consts::PI;
        let (px, py) = (left + cell * (u + 0.5), y_base - amp * phi / std::f64::consts::PI);
        let jump = i > 0 && (u - origin).rem_euclid(f64::from(p)) < 0.25;
        write!(path, "{}{px:.1},{py:.1} ", if i == 0 || jump { "M" } else { "L" })?;
    }
    writeln!(s, r##"<path d="{path}" fill="none" stroke="#c03" stroke-width="2"/>"##)?;
    writeln!(
        s,
        r##"<line x1="{left}" y1="{y_base}" x2="{}" y2="{y_base}" stroke="#888"/>"##,
        left + cell * f64::from(n)
    )?;
    writeln!(s, r#"<text x="10" y="{}">φ(x) = 2π·((x − x₀) mod p)/p − π</text>"#, y_base - amp + 4.0)?;
    writeln!(s, r#"<text x="10" y="{}">+π</text><text x="10" y="{}">−π</text>"#, y_base - amp + 20.0, y_base + amp)?;
    writeln!(
        s,
        r#"<text x="10" y="{}">step k shows 127.5 + 127.5·cos(φ + s·2πk/N), s = shift_sign = +1: φ = −π (darkest in step 0) at x₀ = phase_origin_px = 0, the centre of pixel 0</text>"#,
        y_base + amp + 24.0
    )?;
    writeln!(
        s,
        r#"<text x="10" y="{}">Gray bit b (0 = least significant) is white where bit b of gray(⌊x / block_px⌋) is 1; frames list the bits MSB first; blocks V of 8 px</text>"#,
        y_base + amp + 42.0
    )?;
    for v in 0..(n / b) {
        let cx = left + cell * (f64::from(v * b) + f64::from(b) / 2.0);
        writeln!(
            s,
            r##"<text x="{cx}" y="{}" text-anchor="middle" fill="#036">V = {v}</text>"##,
            top + row_h * rows + 12.0
        )?;
    }
    writeln!(s, "</svg>")?;
    std::fs::write(&out, s)?;
    println!("wrote {out}");
    Ok(())
}
