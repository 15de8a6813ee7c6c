//! `patterns`, `simulate` and `decode` with the codes that survive global light:
//! `--codec xor02 | xor04 | maxmin-gray | ensemble` (`--members`).

mod support;
use support::{lumetric, s};

use std::process::Output;

fn one_line_error(out: &Output) -> String {
    assert!(!out.status.success(), "expected failure");
    let err = String::from_utf8_lossy(&out.stderr).trim().to_string();
    assert_eq!(err.lines().count(), 1, "one line: {err}");
    err
}

#[test]
fn each_code_simulates_and_decodes_with_most_pixels_valid() {
    let tmp = tempfile::tempdir().unwrap();
    for codec in ["xor04", "maxmin-gray", "ensemble"] {
        let cap = tmp.path().join(format!("cap_{codec}"));
        let dec = tmp.path().join(format!("dec_{codec}"));
        let o = lumetric(&["simulate", "--scene", "small", "--codec", codec, "--out", s(&cap)]);
        assert!(o.status.success(), "{codec}: {}", String::from_utf8_lossy(&o.stderr));
        let manifest = std::fs::read_to_string(cap.join("capture.toml")).unwrap();
        assert!(manifest.contains(&format!("name = \"{codec}\"")), "{manifest}");
        let o = lumetric(&["decode", s(&cap), "--out", s(&dec), "--json"]);
        assert!(o.status.success(), "{codec}: {}", String::from_utf8_lossy(&o.stderr));
        let j: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
        assert_eq!(j["codec"], codec);
        let valid = j["valid_fraction"].as_f64().unwrap();
        assert!(valid > 0.75, "{codec}: valid {valid}");
        assert!(dec.join("proj_x.tiff").is_file() && dec.join("proj_y.tiff").is_file());
    }
    // The ensemble capture has 2 + 4 codes x (8 + 8 bits) x 2 frames.
    let frames = std::fs::read_dir(tmp.path().join("cap_ensemble"))
        .unwrap()
        .filter(|e| e.as_ref().unwrap().file_name().to_string_lossy().starts_with("frame_"))
        .count();
    assert_eq!(frames, 2 + 4 * 16 * 2);
}

#[test]
fn patterns_writes_the_members_and_refuses_bad_flags() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("p");
    let o = lumetric(&[
        "patterns",
        "--codec",
        "ensemble",
        "--members",
        "gray,xor04",
        "--projector",
        "64x8",
        "--out",
        s(&out),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let text = std::fs::read_to_string(out.join("capture.toml")).unwrap();
    assert!(text.contains("members = [\"gray\", \"xor04\"]"), "{text}");
    // 2 + 2 codes x (6 + 3 bits) x 2.
    assert_eq!(text.matches("[[frame]]").count(), 2 + 2 * 9 * 2);
    for (args, want) in [
        (vec!["--codec", "ensemble", "--members", "gray,phase"], "--members: \"phase\" is not a member code"),
        (vec!["--codec", "ensemble", "--members", "gray,gray"], "--members: \"gray\" is listed twice"),
        (vec!["--codec", "xor02", "--members", "gray"], "--members does not apply to --codec xor02"),
        (vec!["--codec", "maxmin-gray", "--block-px", "0"], "--block-px 0: must be 1..=1024"),
        (vec!["--codec", "xor04", "--period-px", "8"], "--period-px does not apply to --codec xor04"),
    ] {
        let bad = tmp.path().join("bad");
        let o = lumetric(&[&["patterns"], &args[..], &["--out", s(&bad)]].concat());
        let err = one_line_error(&o);
        assert!(err.contains(want), "{args:?}: {err}");
        assert!(!bad.exists(), "{args:?}: output written");
    }
}

#[test]
fn decode_refuses_global_ratio_and_bad_manifest_keys_for_these_codes() {
    let tmp = tempfile::tempdir().unwrap();
    let cap = tmp.path().join("cap");
    let o = lumetric(&["patterns", "--codec", "xor02", "--projector", "16x4", "--axes", "x", "--out", s(&cap)]);
    assert!(o.status.success());
    // Use the patterns as frames.
    for e in std::fs::read_dir(&cap).unwrap().filter_map(Result::ok) {
        let n = e.file_name().to_string_lossy().into_owned();
        if let Some(rest) = n.strip_prefix("pattern_") {
            std::fs::copy(e.path(), cap.join(format!("frame_{rest}"))).unwrap();
        }
    }
    let dec = tmp.path().join("dec");
    let o = lumetric(&["decode", s(&cap), "--out", s(&dec), "--shadow", "10"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let dec2 = tmp.path().join("dec2");
    let err = one_line_error(&lumetric(&["decode", s(&cap), "--out", s(&dec2), "--global-ratio", "1"]));
    assert!(err.contains("--global-ratio does not apply to a xor02 capture"), "{err}");
    assert!(!dec2.exists());
    // A manifest key of another codec, and an ensemble key on a non-ensemble, name the field.
    let text = std::fs::read_to_string(cap.join("capture.toml")).unwrap();
    for (from, to, want) in [
        (
            "name = \"xor02\"",
            "name = \"xor02\"\nmembers = [\"gray\"]",
            "codec.members: not allowed for name = \"xor02\"",
        ),
        ("name = \"xor02\"", "name = \"xor02\"\nperiod_px = 8", "codec.period_px: not allowed for name = \"xor02\""),
        ("kind = \"xor02\"", "kind = \"xor03\"", "\"xor03\" is not a frame kind"),
    ] {
        std::fs::write(cap.join("capture.toml"), text.replacen(from, to, 1)).unwrap();
        let err = one_line_error(&lumetric(&["decode", s(&cap), "--out", s(&dec2)]));
        assert!(err.contains(want), "{want}: {err}");
    }
}
