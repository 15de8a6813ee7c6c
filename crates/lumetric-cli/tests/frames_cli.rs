//! Frames as users bring them: colour JPEG captures decode like their grey PNGs,
//! and keep their colour for the texture and the cloud.

mod support;
use support::{lumetric, s};

use std::path::{Path, PathBuf};
use std::process::Output;

fn ok(out: Output) -> Output {
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    out
}

/// The tint every grey level `v` gets in the colour copy: (v, 0.8 v, 0.6 v).
fn tint(v: u8) -> [u8; 3] {
    let f = f32::from(v);
    [v, (0.8 * f).round() as u8, (0.6 * f).round() as u8]
}

/// Copies a simulated capture with every frame as a tinted colour JPEG (quality 95),
/// and its capture.toml pointing at the JPEGs.
fn jpeg_copy(cap: &Path, to: &Path) {
    std::fs::create_dir_all(to).unwrap();
    let manifest = std::fs::read_to_string(cap.join("capture.toml")).unwrap();
    let mut rewritten = String::new();
    for line in manifest.lines() {
        if let Some(name) = line.strip_prefix("file = \"").and_then(|l| l.strip_suffix(".png\"")) {
            let grey = image::open(cap.join(format!("{name}.png"))).unwrap().to_luma8();
            let (w, h) = grey.dimensions();
            let rgb = image::RgbImage::from_fn(w, h, |x, y| image::Rgb(tint(grey.get_pixel(x, y)[0])));
            let file = std::fs::File::create(to.join(format!("{name}.jpg"))).unwrap();
            let mut enc = image::codecs::jpeg::JpegEncoder::new_with_quality(std::io::BufWriter::new(file), 95);
            enc.encode_image(&rgb).unwrap();
            rewritten.push_str(&format!("file = \"{name}.jpg\"\n"));
        } else {
            rewritten.push_str(line);
            rewritten.push('\n');
        }
    }
    std::fs::write(to.join("capture.toml"), rewritten).unwrap();
}

fn exact_fraction(decoded: &Path, cap: &Path) -> (usize, f64) {
    let px = lumetric::io::read_tiff_f32(&decoded.join("proj_x.tiff")).unwrap();
    let tx = lumetric::io::read_tiff_f32(&cap.join("truth_proj_x.tiff")).unwrap();
    let (mut n, mut exact) = (0usize, 0usize);
    for (a, t) in px.as_slice().iter().zip(tx.as_slice()) {
        if a.is_finite() && t.is_finite() {
            n += 1;
            exact += usize::from(*a == (t + 0.5).floor());
        }
    }
    (n, exact as f64 / n.max(1) as f64)
}

#[test]
fn colour_jpeg_capture_decodes_like_its_png_and_keeps_its_colour() {
    let tmp = tempfile::tempdir().unwrap();
    let p = |n: &str| -> PathBuf { tmp.path().join(n) };
    ok(lumetric(&["simulate", "--scene", "small", "--out", s(&p("cap"))]));
    jpeg_copy(&p("cap"), &p("jpg"));

    ok(lumetric(&["decode", s(&p("cap")), "--out", s(&p("dec_png"))]));
    let out = ok(lumetric(&["decode", s(&p("jpg")), "--out", s(&p("dec_jpg")), "--json"]));
    let summary: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(summary["colour_frames"], serde_json::json!(true), "{summary}");
    assert_eq!(summary["files"]["texture_rgb"], serde_json::json!("texture_rgb.png"), "{summary}");

    let (n_png, png) = exact_fraction(&p("dec_png"), &p("cap"));
    let (n_jpg, jpg) = exact_fraction(&p("dec_jpg"), &p("cap"));
    assert!(n_jpg as f64 > 0.95 * n_png as f64, "JPEG decoded {n_jpg} pixels, PNG {n_png}");
    assert!(jpg > 0.98 && png > 0.99, "exact columns: JPEG {jpg:.4}, PNG {png:.4}");

    // The texture keeps the tint: red > green > blue where the scene is lit.
    let rgb = lumetric::io::read_colour(&p("dec_jpg").join("texture_rgb.png")).unwrap().expect("colour texture");
    let lit: Vec<[u8; 3]> = rgb.as_slice().iter().copied().filter(|c| c[0] > 100).collect();
    assert!(lit.len() > 1000, "{} lit pixels", lit.len());
    let tinted = lit.iter().filter(|c| c[0] > c[1] && c[1] > c[2]).count();
    assert!(tinted as f64 > 0.95 * lit.len() as f64, "{tinted} of {} lit pixels keep the tint", lit.len());

    // The cloud and mesh carry the colour.
    let rig = p("cap").join("rig.toml");
    ok(lumetric(&["reconstruct", s(&p("dec_jpg")), "--rig", s(&rig), "--out", s(&p("rec"))]));
    for f in ["cloud.ply", "mesh.ply"] {
        let ply = lumetric::io::ply::read_ply(&p("rec").join(f)).unwrap();
        assert_eq!(ply.colours.len(), ply.points.len(), "{f}");
        let bright: Vec<_> = ply.colours.iter().filter(|c| c[0] > 100).collect();
        assert!(!bright.is_empty(), "{f}: no bright point");
        let tinted = bright.iter().filter(|c| c[0] > c[1] && c[1] > c[2]).count();
        assert!(tinted as f64 > 0.95 * bright.len() as f64, "{f}: {tinted} of {} points tinted", bright.len());
    }
    // A grey capture gives no colour texture and grey points.
    assert!(!p("dec_png").join("texture_rgb.png").exists());
}

#[test]
fn jpeg_frame_headers_are_checked_and_corrupt_jpeg_is_named() {
    let tmp = tempfile::tempdir().unwrap();
    let f = tmp.path().join("frame.jpg");
    let img = image::GrayImage::from_fn(64, 48, |x, _| image::Luma([(x * 4) as u8]));
    img.save(&f).unwrap();
    let h = lumetric::io::image_io::frame_header(&f).unwrap();
    assert_eq!((h.width, h.height, h.bytes_per_sample), (64, 48, 1));
    let frame = lumetric::io::read_frame(&f).unwrap();
    assert_eq!(frame.size(), (64, 48));
    // Cut in half: the decoder's complaint names the file and the format.
    let bytes = std::fs::read(&f).unwrap();
    let cut = tmp.path().join("cut.jpg");
    std::fs::write(&cut, &bytes[..bytes.len() / 2]).unwrap();
    let err = lumetric::io::read_frame(&cut).unwrap_err().to_string();
    assert!(err.contains("cut.jpg") && err.contains("JPEG"), "{err}");
}
