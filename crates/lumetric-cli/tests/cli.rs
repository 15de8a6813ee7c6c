//! The `lumetric` binary end to end: simulate → decode → reconstruct, and bad input.

mod support;
use support::{assert_clean_failure_in, lumetric, s};

use std::path::{Path, PathBuf};
use std::process::Output;

/// A small simulated capture (320×256 camera) in a fresh temp folder.
fn small_capture() -> (tempfile::TempDir, PathBuf) {
    let tmp = tempfile::tempdir().expect("temp dir");
    let cap = tmp.path().join("cap");
    let out = lumetric(&["simulate", "--scene", "small", "--out", s(&cap)]);
    assert!(out.status.success(), "simulate failed: {}", String::from_utf8_lossy(&out.stderr));
    (tmp, cap)
}

fn copy_dir(from: &Path, to: &Path) {
    std::fs::create_dir_all(to).expect("mkdir");
    for e in std::fs::read_dir(from).expect("read dir").filter_map(Result::ok) {
        std::fs::copy(e.path(), to.join(e.file_name())).expect("copy");
    }
}

#[test]
fn simulate_decode_reconstruct_round_trip() {
    let (tmp, cap) = small_capture();
    let dec = tmp.path().join("dec");
    let out = lumetric(&["decode", s(&cap), "--out", s(&dec), "--json"]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let summary: serde_json::Value = serde_json::from_slice(&out.stdout).expect("JSON summary");
    let valid = summary["valid_fraction"].as_f64().expect("valid_fraction");
    assert!(valid > 0.5, "only {valid} valid");
    for f in ["proj_x.tiff", "proj_y.tiff", "status.png", "proj_x.png", "status_preview.png", "capture.toml"] {
        assert!(dec.join(f).is_file(), "{f} missing");
    }
    // Decoded columns against the simulator's truth.
    let px = lumetric::io::read_tiff_f32(&dec.join("proj_x.tiff")).expect("proj_x");
    let tx = lumetric::io::read_tiff_f32(&cap.join("truth_proj_x.tiff")).expect("truth");
    let (mut n, mut exact) = (0usize, 0usize);
    for (a, t) in px.as_slice().iter().zip(tx.as_slice()) {
        if a.is_finite() && t.is_finite() {
            n += 1;
            exact += usize::from(*a == (t + 0.5).floor());
        }
    }
    assert!(n > 10_000);
    assert!(exact as f64 / n as f64 > 0.99, "exact columns {exact}/{n}");

    let rec = tmp.path().join("rec");
    let out = lumetric(&["reconstruct", s(&dec), "--rig", s(&cap.join("rig.toml")), "--out", s(&rec), "--obj"]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let cloud = lumetric::io::ply::read_ply(&rec.join("cloud.ply")).expect("cloud reads back");
    assert!(cloud.points.len() > 10_000);
    let depth = lumetric::io::read_tiff_f32(&rec.join("depth.tiff")).expect("depth");
    let truth = lumetric::io::read_tiff_f32(&cap.join("truth_depth.tiff")).expect("truth depth");
    let mut errs: Vec<f32> = depth
        .as_slice()
        .iter()
        .zip(truth.as_slice())
        .filter(|(d, t)| d.is_finite() && t.is_finite())
        .map(|(d, t)| (d - t).abs())
        .collect();
    errs.sort_by(f32::total_cmp);
    let median = errs[errs.len() / 2];
    assert!(median < 5.0, "median depth error {median} mm");
    assert!(rec.join("mesh.ply").is_file() && rec.join("mesh.obj").is_file() && rec.join("depth.png").is_file());
}

#[test]
fn bad_input_gives_one_line_errors_and_no_output() {
    let (tmp, cap) = small_capture();
    let out_dir = tmp.path().join("never");

    // A missing frame.
    let c1 = tmp.path().join("missing");
    copy_dir(&cap, &c1);
    std::fs::remove_file(c1.join("frame_07.png")).expect("rm");
    let out = lumetric(&["decode", s(&c1), "--out", s(&out_dir)]);
    assert_clean_failure_in(&out, &["frame_07.png", "missing"], &out_dir);

    // A frame of the wrong size.
    let c2 = tmp.path().join("size");
    copy_dir(&cap, &c2);
    lumetric::io::write_png_u8(&c2.join("frame_05.png"), &lumetric::Image::new(100, 80, 7u8)).expect("write");
    let out = lumetric(&["decode", s(&c2), "--out", s(&out_dir)]);
    assert_clean_failure_in(&out, &["frame_05.png", "100x80", "320x256"], &out_dir);

    // An unreadable file.
    let c3 = tmp.path().join("garbage");
    copy_dir(&cap, &c3);
    std::fs::write(c3.join("frame_03.png"), b"this is not a png").expect("write");
    let out = lumetric(&["decode", s(&c3), "--out", s(&out_dir)]);
    assert_clean_failure_in(&out, &["frame_03.png", "not a PNG/BMP/TIFF image"], &out_dir);

    // A manifest with an unknown key.
    let c4 = tmp.path().join("key");
    copy_dir(&cap, &c4);
    let text = std::fs::read_to_string(c4.join("capture.toml")).expect("read");
    std::fs::write(c4.join("capture.toml"), text.replace("version = 1", "version = 1\nexposure = 3")).expect("write");
    let out = lumetric(&["decode", s(&c4), "--out", s(&out_dir)]);
    assert_clean_failure_in(&out, &["capture.toml", "unknown field `exposure`"], &out_dir);

    // An empty folder.
    let c5 = tmp.path().join("empty");
    std::fs::create_dir_all(&c5).expect("mkdir");
    let out = lumetric(&["decode", s(&c5), "--out", s(&out_dir)]);
    assert_clean_failure_in(&out, &["empty", "no image files"], &out_dir);

    // A layout without the projector size.
    let out = lumetric(&["decode", s(&cap), "--layout", "opencv-graycode", "--out", s(&out_dir)]);
    assert_clean_failure_in(&out, &["--projector"], &out_dir);
}

#[test]
fn output_folder_may_not_be_the_input_folder() {
    let (_tmp, cap) = small_capture();
    let before = std::fs::read(cap.join("frame_00.png")).expect("read");
    let n_before = std::fs::read_dir(&cap).expect("dir").count();
    let out = lumetric(&["decode", s(&cap), "--out", s(&cap)]);
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("input folder") && err.lines().count() == 1, "{err}");
    assert_eq!(std::fs::read(cap.join("frame_00.png")).expect("read"), before);
    assert_eq!(std::fs::read_dir(&cap).expect("dir").count(), n_before);
}

#[test]
fn patterns_write_a_manifest_that_decodes_the_patterns_themselves() {
    let tmp = tempfile::tempdir().expect("temp");
    let pat = tmp.path().join("pat");
    let out = lumetric(&["patterns", "--projector", "200x120", "--out", s(&pat)]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    // A user "captures" by saving each pattern under the frame name: an ideal camera.
    let m = lumetric::capture::manifest::Manifest::parse(
        &std::fs::read_to_string(pat.join("capture.toml")).expect("read"),
        "capture.toml",
    )
    .expect("valid manifest");
    for f in &m.frames {
        std::fs::copy(pat.join(f.pattern.as_ref().expect("pattern name")), pat.join(&f.file)).expect("copy");
    }
    let dec = tmp.path().join("dec");
    let out = lumetric(&["decode", s(&pat), "--out", s(&dec), "--json"]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let px = lumetric::io::read_tiff_f32(&dec.join("proj_x.tiff")).expect("proj_x");
    let py = lumetric::io::read_tiff_f32(&dec.join("proj_y.tiff")).expect("proj_y");
    for y in 0..120 {
        for x in 0..200 {
            assert_eq!(px[(x, y)], x as f32);
            assert_eq!(py[(x, y)], y as f32);
        }
    }
}

#[test]
fn every_subcommand_has_help() {
    for sub in ["demo", "patterns", "simulate", "decode", "reconstruct"] {
        let out = lumetric(&[sub, "--help"]);
        assert!(out.status.success(), "{sub} --help failed");
        assert!(String::from_utf8_lossy(&out.stdout).contains("Usage"), "{sub} --help prints no usage");
    }
}

#[test]
fn real_slmaster_decodes_and_reconstructs_from_the_command_line() {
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
    let out = lumetric(&["decode", s(&data.join("L")), "--layout", "slmaster-sinus-cgc", "--out", s(&dec), "--json"]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let rec = tmp.path().join("rec");
    let out = lumetric(&["reconstruct", s(&dec), "--rig", s(&data.join("caliInfo.yml")), "--out", s(&rec)]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(rec.join("reconstruct.json")).expect("summary")).expect("json");
    assert!(summary["points"].as_u64().expect("points") > 200_000);
    let depth = lumetric::io::read_tiff_f32(&rec.join("depth.tiff")).expect("depth");
    let mut z: Vec<f32> = depth.as_slice().iter().copied().filter(|v| v.is_finite()).collect();
    z.sort_by(f32::total_cmp);
    let median = z[z.len() / 2];
    assert!((650.0..850.0).contains(&median), "median depth {median} mm");
}

#[test]
fn calibrate_response_from_recorded_levels_linearises_a_gamma_projector() {
    let tmp = tempfile::tempdir().expect("temp");
    let frames = tmp.path().join("levels");
    std::fs::create_dir_all(&frames).expect("mkdir");
    // A camera seeing a gamma-2.2 projector with a 2 % black level, 8 DN offset, 200 DN span.
    let seen = |v: u32| 8.0 + 200.0 * (0.02 + 0.98 * (v as f64 / 255.0).powf(2.2));
    for v in (0..=255u32).step_by(15) {
        let img = lumetric::Image::new(64, 48, seen(v).round() as u8);
        lumetric::io::write_png_u8(&frames.join(format!("level_{v:03}.png")), &img).expect("write");
    }
    let out = tmp.path().join("cal");
    let res = lumetric(&["calibrate", "response", s(&frames), "--out", s(&out)]);
    assert!(res.status.success(), "{}", String::from_utf8_lossy(&res.stderr));
    let lut = lumetric::photometry::Lut::load(&out.join("lut.toml")).expect("lut");
    // Through the LUT the perceived level is linear in the requested level.
    let (lo, hi) = (seen(u32::from(lut.map(0))), seen(u32::from(lut.map(255))));
    for v in [32u8, 64, 128, 192] {
        let want = lo + (hi - lo) * f64::from(v) / 255.0;
        let got = seen(u32::from(lut.map(v)));
        assert!((got - want).abs() < 0.03 * (hi - lo), "level {v}: {got} vs {want}");
    }
    // Patterns written through the LUT.
    let pat = tmp.path().join("pat");
    let res = lumetric(&[
        "patterns",
        "--codec",
        "phase",
        "--axes",
        "x",
        "--projector",
        "256x64",
        "--ladder",
        "1,2,4",
        "--lut",
        s(&out.join("lut.toml")),
        "--out",
        s(&pat),
    ]);
    assert!(res.status.success(), "{}", String::from_utf8_lossy(&res.stderr));
    assert!(pat.join("pattern_08.png").is_file());
    // Too few levels is a clear error.
    let few = tmp.path().join("few");
    std::fs::create_dir_all(&few).expect("mkdir");
    std::fs::copy(frames.join("level_000.png"), few.join("level_000.png")).expect("copy");
    let res = lumetric(&["calibrate", "response", s(&few), "--out", s(&tmp.path().join("never"))]);
    assert!(!res.status.success());
    assert!(String::from_utf8_lossy(&res.stderr).contains("expected at least 8 uniform levels"));
}

#[test]
fn height_pipeline_measures_the_315_um_step_from_the_command_line() {
    let tmp = tempfile::tempdir().expect("temp");
    let p = |n: &str| tmp.path().join(n);
    let ok = |out: Output| {
        assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
        out
    };
    ok(lumetric(&["calibrate", "response", "--simulate", "--out", s(&p("cal"))]));
    let lut = p("cal").join("lut.toml");
    for (i, z) in ["0", "1", "2"].iter().enumerate() {
        let seed = (i + 3).to_string();
        ok(lumetric(&[
            "simulate",
            "--codec",
            "phase",
            "--scene",
            "qc-reference",
            "--stage-mm",
            z,
            "--seed",
            &seed,
            "--lut",
            s(&lut),
            "--out",
            s(&p(&format!("ref{z}"))),
        ]));
    }
    ok(lumetric(&[
        "calibrate",
        "sensitivity",
        s(&p("ref0")),
        s(&p("ref1")),
        s(&p("ref2")),
        "--heights-mm",
        "0,1,2",
        "--out",
        s(&p("sens")),
    ]));
    let fit: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(p("sens").join("sensitivity.json")).expect("read"))
            .expect("json");
    let slope_um = 1000.0 * fit["global_slope_mm_per_rad"].as_f64().expect("slope");
    assert!((slope_um.abs() - 385.5).abs() < 2.0, "dz/dphi {slope_um} µm/rad");
    ok(lumetric(&[
        "simulate",
        "--codec",
        "phase",
        "--scene",
        "qc-part",
        "--seed",
        "11",
        "--lut",
        s(&lut),
        "--out",
        s(&p("part")),
    ]));
    ok(lumetric(&[
        "height",
        s(&p("part")),
        "--reference",
        s(&p("ref0")),
        "--sensitivity-fit",
        s(&p("sens").join("sensitivity.json")),
        "--sigma-i",
        "1.75",
        "--out",
        s(&p("h")),
    ]));
    for f in ["height.tiff", "height.png", "sigma.tiff", "sigma.png"] {
        assert!(p("h").join(f).is_file(), "{f}");
    }
    let out = ok(lumetric(&[
        "measure",
        s(&p("h")),
        "--a",
        "210,246,21,21",
        "--b",
        "410,246,21,21",
        "--nominal-um",
        "315",
        "--tolerance-um",
        "20",
        "--json",
    ]));
    let m: serde_json::Value = serde_json::from_slice(&out.stdout).expect("json");
    let delta_um = 1000.0 * m["measurements"][0]["delta_mm"].as_f64().expect("delta");
    let sigma_um = 1000.0 * m["measurements"][0]["sigma_mm"].as_f64().expect("sigma");
    assert!((delta_um - 315.0).abs() < 3.0 * sigma_um + 3.0, "step {delta_um} ± {sigma_um} µm");
    assert_eq!(m["verdicts"][0]["outcome"], "Pass");
    // A reference of another kind is a clear error.
    let bad = lumetric(&[
        "height",
        s(&p("part")),
        "--reference",
        s(&p("cal")),
        "--sensitivity-um-per-rad",
        "385.5",
        "--out",
        s(&p("x")),
    ]);
    assert!(!bad.status.success());
}
