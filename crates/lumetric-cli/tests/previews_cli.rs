//! The previews the binary writes: captions, legends, the no-data colour and
//! clipped-end markers, read back from the PNGs on disk.

mod support;
use support::{lumetric, s};

use std::path::{Path, PathBuf};

use lumetric::io::preview::{Colormap, STATUS_PALETTE};

fn rgb(p: &Path) -> image::RgbImage {
    image::open(p).unwrap_or_else(|e| panic!("{}: {e}", p.display())).to_rgb8()
}

/// Pixels of colour `c` in the columns `x0..` of `img`.
fn count_right_of(img: &image::RgbImage, x0: u32, c: [u8; 3]) -> usize {
    img.enumerate_pixels().filter(|(x, _, p)| *x >= x0 && p.0 == c).count()
}

/// Pixels of colour `c` in `img`.
fn count(img: &image::RgbImage, c: [u8; 3]) -> usize {
    img.pixels().filter(|p| p.0 == c).count()
}

/// Ink (black) pixels in the rows `0..rows`: the caption line.
fn ink_in_top_rows(img: &image::RgbImage, rows: u32) -> usize {
    img.enumerate_pixels().filter(|(_, y, p)| *y < rows && p.0 == [0; 3]).count()
}

/// Whether some column right of `x0` holds two separate vertical runs of `c`: the
/// end of the colour bar and the clipped-end triangle beyond it.
fn two_runs_in_a_column(img: &image::RgbImage, x0: u32, c: [u8; 3]) -> bool {
    (x0..img.width()).any(|x| {
        let mut runs = 0;
        let mut inside = false;
        for y in 0..img.height() {
            let hit = img.get_pixel(x, y).0 == c;
            if hit && !inside {
                runs += 1;
            }
            inside = hit;
        }
        runs >= 2
    })
}

fn non_finite(p: &Path) -> usize {
    lumetric::io::read_tiff_f32(p).expect("float map").as_slice().iter().filter(|v| !v.is_finite()).count()
}

#[test]
fn decode_and_reconstruct_previews_have_captions_legends_and_a_no_data_colour() {
    let tmp = tempfile::tempdir().expect("temp dir");
    let cap = tmp.path().join("cap");
    let out = lumetric(&["simulate", "--scene", "small", "--out", s(&cap)]);
    assert!(out.status.success(), "simulate failed: {}", String::from_utf8_lossy(&out.stderr));
    let dec = tmp.path().join("dec");
    let out = lumetric(&["decode", s(&cap), "--out", s(&dec)]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));

    // status_preview.png: the status colours, a caption, and a legend right of the map
    // with a swatch of every status colour (also of those no pixel has).
    let status = rgb(&dec.join("status.png"));
    let preview = rgb(&dec.join("status_preview.png"));
    assert!(preview.width() > status.width() + 60 && preview.height() > status.height());
    assert!(ink_in_top_rows(&preview, 14) > 40, "no caption above status_preview.png");
    for c in STATUS_PALETTE {
        let n = count_right_of(&preview, status.width() + 4, c);
        assert!(n >= 64, "the legend has no swatch of {c:?} ({n} pixels)");
    }
    // The legend names are inked beside the swatches.
    assert!(count_right_of(&preview, status.width() + 20, [0; 3]) > 200);

    // proj_x.png: undecoded pixels in the no-data colour (not black), plus its swatch.
    let nan = Colormap::Turbo.invalid_colour();
    let px = rgb(&dec.join("proj_x.png"));
    let undecoded = non_finite(&dec.join("proj_x.tiff"));
    assert!(undecoded > 100, "the small scene has shadows");
    assert!(count(&px, nan) >= undecoded + 40, "{} no-data pixels for {undecoded} NaN", count(&px, nan));
    assert!(ink_in_top_rows(&px, 14) > 40, "no caption above proj_x.png");

    let rec = tmp.path().join("rec");
    let out = lumetric(&["reconstruct", s(&dec), "--rig", s(&cap.join("rig.toml")), "--out", s(&rec)]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let depth = rgb(&rec.join("depth.png"));
    let missing = non_finite(&rec.join("depth.tiff"));
    assert!(count(&depth, nan) >= missing + 40, "{} no-data pixels for {missing} NaN", count(&depth, nan));
    assert!(ink_in_top_rows(&depth, 14) > 40, "no caption above depth.png");
}

#[test]
fn real_slmaster_depth_preview_marks_its_clipped_ends() {
    let data = PathBuf::from(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../../shared/data/slmaster-mono-sinus-cgc/data/monocularCamera"
    ));
    if !data.is_dir() {
        eprintln!("skipping: {} is absent", data.display());
        return;
    }
    let tmp = tempfile::tempdir().expect("temp");
    let dec = tmp.path().join("dec");
    let out = lumetric(&["decode", s(&data.join("L")), "--layout", "slmaster-sinus-cgc", "--out", s(&dec)]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let rec = tmp.path().join("rec");
    let out = lumetric(&["reconstruct", s(&dec), "--rig", s(&data.join("caliInfo.yml")), "--out", s(&rec)]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    // Depth 611..1471 mm with the bulk at 694..777 mm: both ends clipped and marked.
    let depth = rgb(&rec.join("depth.png"));
    let map_w = lumetric::io::read_tiff_f32(&rec.join("depth.tiff")).expect("depth").width() as u32;
    for t in [0.0, 1.0] {
        let c = Colormap::Turbo.colour(t);
        assert!(two_runs_in_a_column(&depth, map_w + 8, c), "no clipped-end triangle in the colour {c:?}");
    }
    // The decode preview of the same capture: no black no-data pixels any more.
    let px = rgb(&dec.join("proj_x.png"));
    assert!(count(&px, Colormap::Turbo.invalid_colour()) > 1_000_000);
}
