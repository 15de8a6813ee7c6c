//! Every corpus and regression input runs once through its target, without a
//! panic, an abort or a hang, and in bounded time; and hostile inputs too big
//! to keep in the repository (deep nesting, 1 MB files, many siblings) are
//! generated here and run the same way.
//!
//! Every finding's input is kept in `fuzz/regressions/<target>/` once fixed.

use std::path::{Path, PathBuf};
use std::process::Command;

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

/// The time bound per input, ms: 1 s in release, more in the unoptimised test profile.
fn bound_ms() -> u64 {
    if cfg!(debug_assertions) {
        10_000
    } else {
        1_000
    }
}

/// Replays `args` through the harness binary; returns (success, stdout).
fn replay(args: &[&str]) -> (bool, String) {
    let crashes = std::env::temp_dir().join(format!("lumetric-fuzz-test-{}", std::process::id()));
    let out = Command::new(env!("CARGO_BIN_EXE_lumetric-fuzz"))
        .current_dir(root())
        .args(args)
        .args(["--slow-ms", &bound_ms().to_string(), "--hang-ms", "60000", "--quiet"])
        .arg("--crashes")
        .arg(&crashes)
        .output()
        .expect("the harness runs");
    let _ = std::fs::remove_dir_all(&crashes);
    (out.status.success(), String::from_utf8_lossy(&out.stdout).into_owned())
}

#[test]
fn corpus_and_regressions_replay_clean() {
    let (ok, out) = replay(&["--target", "all", "--replay-corpus"]);
    assert!(ok, "{out}");
    assert!(out.contains("0 target(s) with findings"), "{out}");
    // Every target has seeds: a target without any is not fuzzed at all.
    for t in lumetric_fuzz::targets::TARGETS {
        assert!(
            !lumetric_fuzz::targets::files_in(&root().join("fuzz/corpus").join(t.name)).is_empty(),
            "no seed inputs for {}",
            t.name
        );
        assert!(out.lines().any(|l| l.starts_with(t.name)), "{} was not replayed:\n{out}", t.name);
    }
}

#[test]
fn the_harness_reports_a_failing_input_and_exits_non_zero() {
    // Against a 0 ms bound every input is slow: the replay must report it and fail,
    // or the tests above could not fail either.
    let dir = tempdir("harness-self-test");
    let big = dir.join("many.lim");
    std::fs::write(&big, "views=1\n".repeat(1000)).unwrap();
    let out = Command::new(env!("CARGO_BIN_EXE_lumetric-fuzz"))
        .current_dir(root())
        .args(["--target", "limits", "--replay"])
        .arg(&big)
        .args(["--slow-ms", "0", "--quiet", "--crashes"])
        .arg(dir.join("crashes"))
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(!out.status.success(), "{text}");
    assert!(text.contains("slow x1"), "{text}");
    let _ = std::fs::remove_dir_all(&dir);
}

fn tempdir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("lumetric-fuzz-{name}-{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// A generated hostile input for `target`, replayed once.
fn generated(target: &str, name: &str, bytes: &[u8]) -> (bool, String) {
    let dir = tempdir(&format!("gen-{target}"));
    let p = dir.join(name);
    std::fs::write(&p, bytes).unwrap();
    let r = replay(&["--target", target, "--replay", p.to_str().unwrap()]);
    let _ = std::fs::remove_dir_all(&dir);
    r
}

fn xml(body: &str) -> Vec<u8> {
    format!("<?xml version=\"1.0\"?>\n<opencv_storage>\n{body}</opencv_storage>\n").into_bytes()
}

/// 20,000 nested elements (finding F1: a stack overflow before the parsers fix).
fn deep_xml() -> Vec<u8> {
    xml(&format!("{}{}", "<a>".repeat(20_000), "</a>".repeat(20_000)))
}

/// About 1 MB of sibling elements (finding F2: over 30 s before the parsers fix).
fn wide_xml() -> Vec<u8> {
    xml(&(0..50_000).map(|i| format!("<k{i}>1</k{i}>\n")).collect::<String>())
}

/// 100,000 keys in a YAML map (about 1.3 MB).
fn wide_yaml() -> Vec<u8> {
    let mut s = String::from("%YAML:1.0\n---\n");
    for i in 0..100_000 {
        s.push_str(&format!("k{i}: {i}\n"));
    }
    s.into_bytes()
}

/// A YAML document nested 20,000 levels deep, by indentation and by flow brackets.
fn deep_yaml() -> Vec<u8> {
    let mut s = String::from("%YAML:1.0\n---\n");
    for i in 0..3000 {
        s.push_str(&" ".repeat(i));
        s.push_str("a:\n");
    }
    s.push_str("b: ");
    s.push_str(&"[".repeat(20_000));
    s.push_str(&"]".repeat(20_000));
    s.push('\n');
    s.into_bytes()
}

/// A 1 MB TOML file: one long array, as a LUT table or a capture's ladder would be.
fn big_toml(head: &str, key: &str) -> Vec<u8> {
    let mut s = format!("{head}\n{key} = [");
    while s.len() < 1 << 20 {
        s.push_str("1, 2, 3, 4, 5, 6, 7, 8, 9, 10, ");
    }
    s.push_str("]\n");
    s.into_bytes()
}

/// TOML nested 10,000 arrays deep.
fn deep_toml(key: &str) -> Vec<u8> {
    format!("{key} = {}{}\n", "[".repeat(10_000), "]".repeat(10_000)).into_bytes()
}

#[test]
fn deep_and_wide_toml_is_parsed_or_refused_in_bounded_time() {
    for (target, name, bytes) in [
        ("capture_toml", "capture.toml", big_toml("version = 1", "ladder")),
        ("capture_toml", "capture.toml", deep_toml("version")),
        ("rig_toml", "rig.toml", big_toml("units = \"mm\"", "x")),
        ("rig_toml", "rig.toml", deep_toml("units")),
        ("integral_set", "set.toml", deep_toml("focal_mm")),
        ("integral_set", "set.toml", big_toml("focal_mm = 1", "view")),
        ("limits", "limits.lim", "views=1e999999\n".repeat(70_000).into_bytes()),
    ] {
        let (ok, out) = generated(target, name, &bytes);
        assert!(ok, "{target} {name} ({} bytes):\n{out}", bytes.len());
    }
}

#[test]
fn a_1mb_lut_is_parsed_or_refused_in_bounded_time() {
    let (ok, out) = generated("lut", "lut.toml", &big_toml("kind = \"lumetric-lut\"\nversion = 1", "table"));
    assert!(ok, "{out}");
}

#[test]
fn deep_xml_does_not_overflow_the_stack() {
    let (ok, out) = generated("fs_xml", "deep.xml", &deep_xml());
    assert!(ok, "{out}");
}

#[test]
fn a_1mb_xml_of_siblings_is_parsed_in_bounded_time() {
    let bytes = wide_xml();
    assert!(bytes.len() > 900_000);
    let (ok, out) = generated("fs_xml", "wide.xml", &bytes);
    assert!(ok, "{out}");
}

#[test]
fn a_1mb_yaml_map_is_parsed_in_bounded_time() {
    let (ok, out) = generated("fs_yaml", "wide.yml", &wide_yaml());
    assert!(ok, "{out}");
}

#[test]
fn deep_yaml_does_not_overflow_the_stack() {
    let (ok, out) = generated("fs_yaml", "deep.yml", &deep_yaml());
    assert!(ok, "{out}");
}
