//! Helpers shared by the CLI tests: run the binary, read what it wrote, find the
//! output readers' venv. Each test file includes this with `mod support;` and
//! uses what it needs (hence `allow(dead_code)`).
#![allow(dead_code)]

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

/// Runs the `lumetric` binary with `args`.
pub fn lumetric(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_lumetric")).args(args).output().expect("the binary runs")
}

/// A temp path as `&str`.
pub fn s(p: &Path) -> &str {
    p.to_str().expect("utf-8 temp path")
}

/// Asserts the run succeeded, showing its stderr otherwise.
pub fn ok(out: &Output) {
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
}

/// Reads a JSON file.
pub fn json(p: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(p).expect("json file")).expect("json")
}

/// One error line mentioning every needle, and nothing at `out_dir` (not even the folder).
pub fn assert_clean_failure(out: &Output, needles: &[&str], out_dir: &Path) {
    assert_clean_failure_in(out, needles, out_dir);
    assert!(!out_dir.exists(), "{} was written", out_dir.display());
}

/// One error line mentioning every needle, and nothing in `out_dir`, which may
/// exist beforehand (then it must still be empty).
pub fn assert_clean_failure_in(out: &Output, needles: &[&str], out_dir: &Path) {
    assert!(!out.status.success(), "expected failure, got success");
    let err = String::from_utf8_lossy(&out.stderr);
    let lines: Vec<&str> = err.lines().collect();
    assert_eq!(lines.len(), 1, "expected one error line, got: {err}");
    for n in needles {
        assert!(lines[0].contains(n), "error {:?} should mention {n:?}", lines[0]);
    }
    let written: Vec<_> = std::fs::read_dir(out_dir).map(|d| d.filter_map(Result::ok).collect()).unwrap_or_default();
    assert!(written.is_empty(), "outputs were written: {written:?}");
}

/// Lit pixels decoded to the exact true column, from the files on disk.
pub fn exact_coverage(cap: &Path, dec: &Path) -> f64 {
    let px = lumetric::io::read_tiff_f32(&dec.join("proj_x.tiff")).expect("proj_x");
    let tx = lumetric::io::read_tiff_f32(&cap.join("truth_proj_x.tiff")).expect("truth");
    let lit = tx.as_slice().iter().filter(|t| t.is_finite()).count();
    let exact =
        px.as_slice().iter().zip(tx.as_slice()).filter(|(a, t)| t.is_finite() && **a == (**t + 0.5).floor()).count();
    exact as f64 / lit.max(1) as f64
}

/// The output readers' venv python (`scripts/setup_checks.sh`): `LUMETRIC_CHECKS_VENV`,
/// else `$HOME/.cache/lumetric/checks-venv`; `None` when it is not there.
pub fn checks_python() -> Option<PathBuf> {
    let venv = std::env::var_os("LUMETRIC_CHECKS_VENV")
        .map(PathBuf::from)
        .or_else(|| std::env::var_os("HOME").map(|h| PathBuf::from(h).join(".cache/lumetric/checks-venv")))?;
    let py = venv.join("bin/python");
    py.is_file().then_some(py)
}

/// The repository's root folder.
pub fn repo_root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}
