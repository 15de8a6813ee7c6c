//! `lumetric decode --separate` and the `--separation` frames of `patterns` / `simulate`.

mod support;
use support::{assert_clean_failure_in, lumetric, s};

#[test]
fn corner_capture_with_separation_frames_decodes_with_maps_masks_and_rules() {
    let tmp = tempfile::tempdir().unwrap();
    let cap = tmp.path().join("cap");
    let out = lumetric(&["simulate", "--scene", "corner", "--separation", "stripes", "--out", s(&cap)]);
    assert!(out.status.success(), "simulate: {}", String::from_utf8_lossy(&out.stderr));
    let toml = std::fs::read_to_string(cap.join("capture.toml")).unwrap();
    assert_eq!(toml.matches("kind = \"separation\"").count(), 8, "{toml}");
    assert!(toml.contains("shape = \"stripes\"") && toml.contains("period_px = 8"));
    let dec = tmp.path().join("dec");
    let out = lumetric(&["decode", s(&cap), "--separate", "--black-level", "0.02", "--out", s(&dec)]);
    assert!(out.status.success(), "decode: {}", String::from_utf8_lossy(&out.stderr));
    for f in [
        "direct.tiff",
        "global.tiff",
        "direct.png",
        "global.png",
        "shadow_mask.png",
        "global_mask.png",
        "rule.png",
        "rule_preview.png",
    ] {
        assert!(dec.join(f).is_file(), "{f} missing");
        let record = std::fs::read_to_string(dec.join("lumetric-files.json")).unwrap();
        assert!(record.contains(&format!("\"{f}\"")), "{f} not recorded in lumetric-files.json");
    }
    let j: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dec.join("decode.json")).unwrap()).unwrap();
    let sep = &j["separation"];
    assert_eq!(sep["source"], "separation frames");
    let counts = sep["rule_counts"].as_object().unwrap();
    let total: u64 = counts.values().map(|v| v.as_u64().unwrap()).sum();
    assert_eq!(total, 320 * 256);
    assert!(counts["global"].as_u64().unwrap() > 500, "{counts:?}");
    assert!(counts["compare"].as_u64().unwrap() > 20_000, "{counts:?}");
    assert_eq!(sep["rule_legend"]["3"]["name"], "global");
    assert_eq!(j["status_counts"]["global"], counts["global"]);
    // The same capture without --separate writes none of the separation files.
    let plain = tmp.path().join("plain");
    let out = lumetric(&["decode", s(&cap), "--out", s(&plain)]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    assert!(!plain.join("direct.tiff").exists() && !plain.join("rule.png").exists());
}

#[test]
fn separation_flags_are_checked_before_anything_is_written() {
    let tmp = tempfile::tempdir().unwrap();
    let pat = tmp.path().join("pat");
    for (args, needles) in [
        (vec!["--separation", "checker", "--separation-shifts", "15"], vec!["--separation-shifts 15", "square"]),
        (vec!["--separation", "stripes", "--separation-period", "1"], vec!["--separation-period 1", "2..=768"]),
        (vec!["--separation", "stripes", "--separation-shifts", "9"], vec!["--separation-shifts 9", "2..=8"]),
        (vec!["--codec", "phase", "--separation", "stripes"], vec!["--separation does not apply to --codec phase"]),
    ] {
        let mut a = vec!["patterns", "--out", s(&pat)];
        a.extend(args);
        assert_clean_failure_in(&lumetric(&a), &needles, &pat);
    }
    let out = lumetric(&["patterns", "--projector", "64x32", "--separation", "checker", "--out", s(&pat)]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let toml = std::fs::read_to_string(pat.join("capture.toml")).unwrap();
    assert_eq!(toml.matches("shape = \"checker\"").count(), 16);
    // A pattern file is the checkerboard it names: shift 0 lights (0, 0), not (4, 0).
    let m = lumetric::capture::manifest::Manifest::parse(&toml, "capture.toml").unwrap();
    let i = m.frames.iter().position(|f| f.kind == "separation").unwrap();
    let lumetric::frames::Frame::U8(img) =
        lumetric::io::read_frame(&pat.join(m.frames[i].pattern.as_ref().unwrap())).unwrap()
    else {
        panic!("8-bit pattern")
    };
    assert_eq!((img[(0, 0)], img[(4, 0)], img[(0, 4)], img[(4, 4)]), (255, 0, 0, 255));
}

#[test]
fn decode_separate_refuses_bad_numbers_and_other_codecs() {
    let tmp = tempfile::tempdir().unwrap();
    let cap = tmp.path().join("cap");
    let out = lumetric(&["simulate", "--scene", "small", "--codec", "phase", "--out", s(&cap)]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let dec = tmp.path().join("dec");
    for (args, needles) in [
        (vec!["--separate", "--noise-dn", "-1"], vec!["--noise-dn", "positive", "-1"]),
        (vec!["--separate", "--noise-dn", "NaN"], vec!["--noise-dn", "NaN"]),
        (vec!["--separate", "--black-level", "1.5"], vec!["--black-level", "[0, 1)", "1.5"]),
        (vec!["--separate"], vec!["--separate works with Gray-code captures", "phase"]),
    ] {
        let mut a = vec!["decode", s(&cap), "--out", s(&dec)];
        a.extend(args);
        assert_clean_failure_in(&lumetric(&a), &needles, &dec);
    }
    let out =
        lumetric(&["simulate", "--scene", "small", "--codec", "phase", "--separation", "stripes", "--out", s(&dec)]);
    assert_clean_failure_in(&out, &["--separation applies to --codec gray"], &dec);
}
