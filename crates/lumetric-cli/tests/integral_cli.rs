//! `lumetric integral …` and `lumetric demo --integral` end to end, and bad input.
//!
//! The synthetic set: 9 views of 128×96 on a horizontal rail (1 cm steps,
//! reference the centre view), f = 50 mm, pixel 5 µm, a textured plane at
//! 50 m (2 px of disparity per rail step). View k at `X_k` sees the plane's
//! point of reference pixel `u` at `u − X_k·f/(c·z)`, so its image is
//! `tex(u + X_k·d, v)`, quantised to 8 bits.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use lumetric::image::Image;

const W: usize = 128;
const H: usize = 96;
const VIEWS: usize = 9;
const STEP_M: f64 = 0.01;
const FOCAL_M: f64 = 0.05;
const PIXEL_M: f64 = 5e-6;
const PLANE_M: f64 = 50.0;
/// c·z²/(f·P) at the plane, P = the 8 cm rail.
const MLR_M: f64 = PIXEL_M * PLANE_M * PLANE_M / (FOCAL_M * STEP_M * (VIEWS - 1) as f64);

fn lumetric(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_lumetric")).args(args).output().expect("the binary runs")
}

fn s(p: &Path) -> &str {
    p.to_str().expect("utf-8 temp path")
}

fn ok(out: &Output) -> String {
    assert!(out.status.success(), "failed: {}", String::from_utf8_lossy(&out.stderr));
    String::from_utf8_lossy(&out.stdout).into_owned()
}

/// A failed run with a one-line error on stderr that mentions every needle.
fn assert_fails_with(out: &Output, needles: &[&str]) {
    assert!(!out.status.success(), "expected failure, got success: {}", String::from_utf8_lossy(&out.stdout));
    let err = String::from_utf8_lossy(&out.stderr);
    let lines: Vec<&str> = err.lines().filter(|l| !l.trim().is_empty()).collect();
    assert_eq!(lines.len(), 1, "expected one error line, got: {err}");
    for n in needles {
        assert!(lines[0].contains(n), "error {:?} should mention {n:?}", lines[0]);
    }
}

fn read_json(p: &Path) -> serde_json::Value {
    serde_json::from_slice(&std::fs::read(p).unwrap_or_else(|e| panic!("{}: {e}", p.display())))
        .unwrap_or_else(|e| panic!("{}: {e}", p.display()))
}

/// The texture (the same as benches/integral.rs).
fn tex(x: f64, y: f64) -> f64 {
    0.5 + 0.25 * (0.21 * x + 0.6 * (0.033 * y).sin()).sin() * (0.17 * y + 0.4).cos()
        + 0.2 * (0.047 * x - 0.061 * y).sin()
}

fn x_m(k: usize) -> f64 {
    (k as f64 - (VIEWS / 2) as f64) * STEP_M
}

/// Writes the 9 views as PNG and a manifest; returns the manifest path.
/// `odd_size` makes view 3 narrower; `drop_x` leaves view 2 without `x_m`.
fn write_set(dir: &Path, odd_size: bool, drop_x: bool) -> PathBuf {
    std::fs::create_dir_all(dir).expect("mkdir");
    let d = FOCAL_M / PIXEL_M / PLANE_M;
    let mut toml =
        format!("focal_mm = {}\npixel_pitch_um = {}\nreference = {}\n", FOCAL_M * 1e3, PIXEL_M * 1e6, VIEWS / 2);
    for k in 0..VIEWS {
        let name = format!("view_{k:02}.png");
        let w = if odd_size && k == 3 { W - 8 } else { W };
        let img =
            Image::from_fn(w, H, |u, v| (tex(u as f64 + x_m(k) * d, v as f64) * 255.0).round().clamp(0.0, 255.0) as u8);
        lumetric::io::image_io::write_png_u8(&dir.join(&name), &img).expect("write png");
        toml.push_str(&format!("\n[[view]]\nimage = \"{name}\"\n"));
        if !(drop_x && k == 2) {
            toml.push_str(&format!("x_m = {}\n", x_m(k)));
        }
    }
    let path = dir.join("manifest.toml");
    std::fs::write(&path, toml).expect("write manifest");
    path
}

#[test]
fn demo_integral_meets_the_issue() {
    let tmp = tempfile::tempdir().expect("temp dir");
    let out = tmp.path().join("demo");
    ok(&lumetric(&["demo", "--integral", "--out", s(&out)]));
    let r = read_json(&out.join("report.json"));
    let targets = r["targets"].as_array().expect("targets");
    assert_eq!(targets.len(), 4, "{targets:?}");
    for t in targets {
        let truth = t["true_range_m"].as_f64().expect("true_range_m");
        let est = t["estimated_range_m"].as_f64().expect("estimated_range_m");
        let mlr = t["mlr_m"].as_f64().expect("mlr_m");
        assert!(mlr > 0.0 && mlr.is_finite(), "{t}");
        assert!((est - truth).abs() <= mlr, "target {t}: error {} m > MLR {mlr} m", est - truth);
    }
    let rec = r["occlusion_correlation_reconstruction"].as_f64().expect("reconstruction correlation");
    let single = r["occlusion_correlation_best_single"].as_f64().expect("best single correlation");
    assert!(rec >= 2.0 * single, "reconstruction {rec} vs best single {single}");
    let pngs: Vec<PathBuf> = std::fs::read_dir(&out)
        .expect("out dir")
        .filter_map(Result::ok)
        .map(|e| e.path())
        .filter(|p| p.extension().is_some_and(|e| e == "png"))
        .collect();
    for f in ["occlusion_reference_view.png", "occlusion_recon_220m_trees.png", "ranging_reference_view.png"] {
        assert!(out.join(f).is_file(), "{f} missing");
    }
    assert!(pngs.iter().any(|p| p.to_string_lossy().contains("_vehicle.png")), "{pngs:?}");
    assert_eq!(pngs.iter().filter(|p| p.to_string_lossy().contains("ranging_recon_")).count(), 4, "{pngs:?}");
    for p in &pngs {
        assert!(std::fs::metadata(p).expect("png").len() > 100, "{} is empty", p.display());
    }
}

#[test]
fn integral_commands_on_a_synthetic_plane() {
    let tmp = tempfile::tempdir().expect("temp dir");
    let manifest = write_set(&tmp.path().join("set"), false, false);
    let m = s(&manifest);

    // Reconstruction at the plane's range reproduces the texture.
    let rec = tmp.path().join("rec");
    ok(&lumetric(&["integral", "reconstruct", m, "--range-m", "50", "--out", s(&rec)]));
    let j = read_json(&rec.join("reconstruct.json"));
    assert_eq!(j["views"].as_u64(), Some(VIEWS as u64));
    let tiff = j["ranges"][0]["tiff"].as_str().expect("tiff name");
    let img = lumetric::io::read_tiff_f32(&rec.join(tiff)).expect("reconstruction tiff");
    assert_eq!((img.width(), img.height()), (W, H));
    let worst = (20..H - 20)
        .flat_map(|y| (20..W - 20).map(move |x| (x, y)))
        .map(|(x, y)| (f64::from(img.row(y)[x]) - tex(x as f64, y as f64)).abs())
        .fold(0.0, f64::max);
    assert!(worst < 0.01, "in-focus reconstruction differs from the texture by {worst}");
    assert!(rec.join(j["ranges"][0]["png"].as_str().expect("png")).is_file());

    // Range search of a chip: within one MLR of the truth.
    let rng = tmp.path().join("range");
    ok(&lumetric(&["integral", "range", m, "--template", "48,32,32,32", "--z-range", "30,100", "--out", s(&rng)]));
    let j = read_json(&rng.join("range.json"));
    let z = j["range_m"].as_f64().expect("range_m");
    assert!((z - PLANE_M).abs() <= MLR_M, "range {z} m, truth {PLANE_M} m, MLR {MLR_M} m");
    assert_eq!(j["reliable"].as_bool(), Some(true), "{j}");
    let mlr = j["mlr_m"].as_f64().expect("mlr_m");
    assert!((mlr - MLR_M).abs() < 0.1 * MLR_M, "mlr {mlr}, expected ≈ {MLR_M}");
    assert!(std::fs::read_to_string(rng.join("sse.csv")).expect("sse.csv").lines().count() > 64);

    // Range map.
    let map = tmp.path().join("map");
    ok(&lumetric(&["integral", "rangemap", m, "--z-range", "30,100", "--out", s(&map)]));
    for f in ["range_map.png", "range_m.tiff", "range_m.pfm", "rangemap.ply", "segments.png"] {
        assert!(map.join(f).is_file(), "{f} missing");
    }
    let rm = lumetric::io::read_pfm(&map.join("range_m.pfm")).expect("range_m.pfm");
    assert_eq!((rm.width(), rm.height()), (W, H));
    let mut ranged: Vec<f32> = rm.as_slice().iter().copied().filter(|v| v.is_finite()).collect();
    assert!(!ranged.is_empty(), "no pixel ranged");
    ranged.sort_by(f32::total_cmp);
    let median = f64::from(ranged[ranged.len() / 2]);
    assert!((median - PLANE_M).abs() <= MLR_M, "median of the range map {median} m");

    // Corrections from the plane at its known range: a loadable manifest, corrections ≈ 0.
    let corrected = tmp.path().join("corr").join("corrected.toml");
    ok(&lumetric(&[
        "integral",
        "corrections",
        m,
        "--target",
        "48,32,32,32",
        "--range-m",
        "50",
        "--out",
        s(&corrected),
    ]));
    let set = lumetric::integral::manifest::load(&corrected).expect("the corrected manifest loads");
    assert_eq!(set.len(), VIEWS);
    for v in set.views() {
        let c = v.correction_px;
        assert!(c[0].abs() < 0.2 && c[1].abs() < 0.2, "view {} corrected by {c:?} on an exact set", v.name);
    }
    // Never over the input manifest.
    let before = std::fs::read(&manifest).expect("manifest");
    let out = lumetric(&["integral", "corrections", m, "--target", "48,32,32,32", "--range-m", "50", "--out", m]);
    assert_fails_with(&out, &["--out", "input manifest"]);
    assert_eq!(std::fs::read(&manifest).expect("manifest"), before, "the input manifest was changed");
}

#[test]
fn integral_bad_input_is_named() {
    let tmp = tempfile::tempdir().expect("temp dir");
    let out = tmp.path().join("out");
    let o = s(&out);

    let odd = write_set(&tmp.path().join("odd"), true, false);
    assert_fails_with(
        &lumetric(&["integral", "reconstruct", s(&odd), "--range-m", "50", "--out", o]),
        &["view_03.png", "120x96", "128x96"],
    );

    let nox = write_set(&tmp.path().join("nox"), false, true);
    assert_fails_with(
        &lumetric(&["integral", "reconstruct", s(&nox), "--range-m", "50", "--out", o]),
        &["manifest.toml", "view_02.png", "x_m"],
    );

    let good = write_set(&tmp.path().join("good"), false, false);
    let g = s(&good);
    let range = |z: &str, t: &str| lumetric(&["integral", "range", g, "--template", t, z, "--out", o]);
    assert_fails_with(&range("--z-range=100,30", "48,32,32,32"), &["--z-range", "100", "30"]);
    assert_fails_with(&range("--z-range=50,50", "48,32,32,32"), &["--z-range", "50"]);
    assert_fails_with(&range("--z-range=-5,30", "48,32,32,32"), &["--z-range", "-5"]);
    // Without `=`, a negative bound is still read as a value, not a flag.
    assert_fails_with(
        &lumetric(&["integral", "range", g, "--template", "48,32,32,32", "--z-range", "-5,30", "--out", o]),
        &["--z-range", "-5"],
    );
    assert_fails_with(&range("--z-range=30,100", "110,32,32,32"), &["template", "128x96"]);
    assert_fails_with(&lumetric(&["integral", "rangemap", g, "--z-range=0,100", "--out", o]), &["--z-range", "0"]);
    assert_fails_with(
        &lumetric(&["integral", "reconstruct", g, "--stack", "30,60", "--out", o]),
        &["--stack", "COUNT"],
    );
    assert_fails_with(&lumetric(&["integral", "reconstruct", g, "--range-m", "-3", "--out", o]), &["-3"]);

    let missing = tmp.path().join("nowhere").join("manifest.toml");
    assert_fails_with(
        &lumetric(&["integral", "range", s(&missing), "--template", "48,32,32,32", "--z-range", "30,100", "--out", o]),
        &["nowhere", "manifest.toml"],
    );
    // Nothing was written by any failed run.
    let written: Vec<_> = std::fs::read_dir(&out).map(|d| d.filter_map(Result::ok).collect()).unwrap_or_default();
    assert!(written.is_empty(), "outputs were written: {written:?}");
}
