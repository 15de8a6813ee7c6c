//! Real captures: `procam-graycode-kamino410` (five chessboard poses, OpenCV
//! GrayCodePattern layout, 1280×1024 camera, 1024×768 projector).
//!
//! The data lives in `../shared/data` beside the repository (see
//! `SOURCES-structured-light.md`); without it these tests print why and pass.
//! The board polygons were marked once per pose by `scripts/mark_board_polygons.py`
//! and are kept in `tests/data/kamino410_board_polygons.json`.

use std::path::PathBuf;

use lumetric::capture::load::load_capture;
use lumetric::capture::manifest::Layout;
use lumetric::codec::{Codec, Correspondence, Status};
use lumetric::io::ColorPolicy;

fn data_dir() -> Option<PathBuf> {
    let d = PathBuf::from(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../../shared/data/procam-graycode-kamino410/sample_data"
    ));
    if d.is_dir() {
        Some(d)
    } else {
        eprintln!("skipping: {} is absent", d.display());
        None
    }
}

fn polygons() -> serde_json::Value {
    let text = include_str!("data/kamino410_board_polygons.json");
    serde_json::from_str(text).expect("polygon file is valid JSON")
}

/// Even–odd rule point-in-polygon test.
fn inside(poly: &[(f64, f64)], x: f64, y: f64) -> bool {
    let mut c = false;
    let n = poly.len();
    for i in 0..n {
        let (xi, yi) = poly[i];
        let (xj, yj) = poly[(i + n - 1) % n];
        if (yi > y) != (yj > y) && x < (xj - xi) * (y - yi) / (yj - yi) + xi {
            c = !c;
        }
    }
    c
}

fn decode_pose(dir: &std::path::Path) -> Correspondence {
    let capture = load_capture(dir, Some(Layout::OpenCvGrayCode { width: 1024, height: 768 }), ColorPolicy::Strict)
        .expect("capture loads");
    let codec = capture.manifest.gray_codec().expect("gray codec");
    codec.decode(&capture.frames, &capture.kinds).expect("decodes")
}

struct PoseStats {
    in_board: usize,
    valid_in_board: usize,
    valid_bright: usize,
    bright: usize,
    monotone_pairs: usize,
    pairs: usize,
    row_monotone_pairs: usize,
    row_pairs: usize,
}

fn pose_stats(corr: &Correspondence, poly: &[(f64, f64)]) -> PoseStats {
    let (w, h) = corr.size();
    let px = corr.proj_x.as_ref().expect("columns coded");
    let py = corr.proj_y.as_ref().expect("rows coded");
    let mut s = PoseStats {
        in_board: 0,
        valid_in_board: 0,
        valid_bright: 0,
        bright: 0,
        monotone_pairs: 0,
        pairs: 0,
        row_monotone_pairs: 0,
        row_pairs: 0,
    };
    for y in 0..h {
        let mut last: Option<f32> = None;
        for x in 0..w {
            if !inside(poly, x as f64, y as f64) {
                last = None;
                continue;
            }
            s.in_board += 1;
            let valid = corr.status[(x, y)] == Status::Valid as u8;
            // "Bright" = the white squares of the board: white − black well above the shadow threshold.
            if corr.texture[(x, y)] > 60.0 {
                s.bright += 1;
                s.valid_bright += usize::from(valid);
            }
            if !valid {
                continue;
            }
            s.valid_in_board += 1;
            let v = px[(x, y)];
            if let Some(l) = last {
                s.pairs += 1;
                s.monotone_pairs += usize::from(v >= l);
            }
            last = Some(v);
            if y + 1 < h && corr.status[(x, y + 1)] == Status::Valid as u8 && inside(poly, x as f64, (y + 1) as f64) {
                s.row_pairs += 1;
                s.row_monotone_pairs += usize::from(py[(x, y + 1)] >= py[(x, y)]);
            }
        }
    }
    s
}

#[test]
fn real_kamino410_board_decodes_with_monotone_columns() {
    let Some(dir) = data_dir() else { return };
    let polys = polygons();
    for pose in 0..5 {
        let name = format!("capture_{pose}");
        let poly: Vec<(f64, f64)> = polys["poses"][&name]
            .as_array()
            .expect("pose polygon")
            .iter()
            .map(|p| (p[0].as_f64().expect("x"), p[1].as_f64().expect("y")))
            .collect();
        let corr = decode_pose(&dir.join(&name));
        let s = pose_stats(&corr, &poly);
        let valid_frac = s.valid_in_board as f64 / s.in_board as f64;
        let bright_frac = s.valid_bright as f64 / s.bright.max(1) as f64;
        let mono = s.monotone_pairs as f64 / s.pairs.max(1) as f64;
        let mono_rows = s.row_monotone_pairs as f64 / s.row_pairs.max(1) as f64;
        eprintln!(
            "{name}: {:.1} % of board pixels valid ({:.1} % of its white squares); columns non-decreasing along rows on {:.3} % of neighbour pairs, rows down columns on {:.3} %",
            100.0 * valid_frac,
            100.0 * bright_frac,
            100.0 * mono,
            100.0 * mono_rows
        );
        // Decoded columns rise along image rows and rows down image columns on this set.
        assert!(mono >= 0.995, "{name}: columns monotone on only {mono}");
        assert!(mono_rows >= 0.995, "{name}: rows monotone on only {mono_rows}");
        // The black squares reflect 5–13 grey levels of the projector's white: below
        // OpenCV's shadow threshold of 40, and their bits are within a grey level of
        // noise, so they are invalid by design. The white squares must decode.
        assert!(bright_frac >= 0.6, "{name}: only {bright_frac} of the white squares valid");
        assert!(valid_frac >= 0.3, "{name}: only {valid_frac} of the board valid");
    }
}

#[test]
fn real_kamino410_capture_sizes_and_frame_count() {
    let Some(dir) = data_dir() else { return };
    let capture = load_capture(
        &dir.join("capture_0"),
        Some(Layout::OpenCvGrayCode { width: 1024, height: 768 }),
        ColorPolicy::Strict,
    )
    .expect("loads");
    assert_eq!(capture.frames.len(), 42);
    assert_eq!(capture.frames.size(), (1280, 1024));
    let codec = capture.manifest.gray_codec().expect("codec");
    assert_eq!(codec.projector_size(), (1024, 768));
}
