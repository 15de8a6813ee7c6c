//! `lumetric reconstruct --rig` with impossible or malformed rigs: one-line errors in
//! the file's own spelling (TOML `FILE:LINE:COL`, keys, mm), and no output.

mod support;
use support::{lumetric, s};

use std::path::{Path, PathBuf};

/// A small simulated capture, decoded: (temp dir, capture folder, decoded folder).
fn decoded() -> (tempfile::TempDir, PathBuf, PathBuf) {
    let tmp = tempfile::tempdir().expect("temp dir");
    let cap = tmp.path().join("cap");
    let out = lumetric(&["simulate", "--scene", "small", "--out", s(&cap)]);
    assert!(out.status.success(), "simulate failed: {}", String::from_utf8_lossy(&out.stderr));
    let dec = tmp.path().join("dec");
    let out = lumetric(&["decode", s(&cap), "--out", s(&dec)]);
    assert!(out.status.success(), "decode failed: {}", String::from_utf8_lossy(&out.stderr));
    (tmp, cap, dec)
}

/// Runs reconstruct with `rig`; asserts one error line holding every needle and no `--out`.
fn refused(dec: &Path, rig: &Path, needles: &[&str]) -> String {
    let rec = dec.with_file_name("rec");
    let out = lumetric(&["reconstruct", s(dec), "--rig", s(rig), "--out", s(&rec)]);
    assert!(!out.status.success(), "expected failure for {}", rig.display());
    let err = String::from_utf8_lossy(&out.stderr).into_owned();
    assert_eq!(err.lines().count(), 1, "{err}");
    for n in needles {
        assert!(err.contains(n), "{err:?} should mention {n:?}");
    }
    assert!(!rec.exists(), "--out was created for a refused rig");
    err
}

#[test]
fn impossible_and_malformed_rigs_are_refused_in_the_users_spelling() {
    let (tmp, cap, dec) = decoded();
    let good = std::fs::read_to_string(cap.join("rig.toml")).expect("rig.toml");
    // The simulator's own rig loads and reconstructs.
    let rec = tmp.path().join("ok");
    let out = lumetric(&["reconstruct", s(&dec), "--rig", s(&cap.join("rig.toml")), "--out", s(&rec)]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));

    let write = |name: &str, text: &str| {
        let p = tmp.path().join(name);
        std::fs::write(&p, text).expect("write rig");
        p
    };
    // A TOML syntax error: FILE:LINE:COL, reason, one line.
    let line = good.lines().position(|l| l == "[camera]").expect("[camera]") + 1;
    let rig = write("syntax.toml", &good.replacen("[camera]", "[camera", 1));
    let at = format!("{}:{line}:", rig.display());
    refused(&dec, &rig, &[&at]);
    // A zero baseline, in the TOML key and mm.
    let t = good.lines().find(|l| l.starts_with("translation = ")).expect("translation");
    let rig = write("zero.toml", &good.replacen(t, "translation = [0.0, 0.0, 0.0]", 1));
    refused(&dec, &rig, &["zero.toml", "projector_from_camera.translation is [0, 0, 0] mm", "zero baseline"]);
    // The projector turned to face away from the scene.
    let flipped = good.replacen(
        "rotation = [\n",
        "rotation = [\n    [-1.0, 0.0, 0.0],\n    [0.0, 1.0, 0.0],\n    [0.0, 0.0, -1.0],\n]\nold_rotation = [\n",
        1,
    );
    let cut = flipped.find("old_rotation").expect("old");
    let end = cut + flipped[cut..].find("\n]\n").expect("end of rotation") + 3;
    let rig = write("away.toml", &format!("{}{}", &flipped[..cut], &flipped[end..]));
    refused(&dec, &rig, &["away.toml", "projector_from_camera.rotation", "180.0° away"]);
    // NaN focal length and a negative width.
    let fx = good.lines().find(|l| l.starts_with("fx = ")).expect("fx");
    let rig = write("nan.toml", &good.replacen(fx, "fx = nan", 1));
    refused(&dec, &rig, &["nan.toml", "camera.fx must be a positive number (px), got NaN"]);
    let rig = write("neg.toml", &good.replacen("width = ", "width = -", 1));
    refused(&dec, &rig, &["neg.toml:", "invalid value"]);
    // A FileStorage file nested 20,000 levels deep: refused with its line, no abort.
    let deep = format!(
        "<?xml version=\"1.0\"?>\n<opencv_storage>\n{}{}</opencv_storage>\n",
        "<a>".repeat(20_000),
        "</a>".repeat(20_000)
    );
    let rig = write("deep.xml", &deep);
    refused(&dec, &rig, &["deep.xml:3: element <a>: 65 levels is over the limit of 64 levels", "--limit nesting=N"]);
    // Raising the limit lets the reader through (to the missing keys), still without overflowing the stack.
    let rec = tmp.path().join("rec2");
    let out = lumetric(&["--limit", "nesting=100000", "reconstruct", s(&dec), "--rig", s(&rig), "--out", s(&rec)]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{err}");
    assert!(err.contains("deep.xml: no known calibration keys (found a)"), "{err}");
}
