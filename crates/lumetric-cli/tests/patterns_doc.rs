//! `lumetric patterns` writes exactly the manifests `docs/capture-manifest.md`
//! shows: every example whose first line is a `lumetric patterns` command is
//! run, and the capture.toml it writes equals the example, parsed.

use std::path::PathBuf;
use std::process::Command;

use lumetric::capture::manifest::Manifest;

#[test]
fn patterns_writes_the_documented_manifests() {
    let doc =
        std::fs::read_to_string(PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/../../docs/capture-manifest.md")))
            .expect("docs/capture-manifest.md");
    let tmp = tempfile::tempdir().expect("temp");
    let mut n = 0;
    for (i, block) in doc.split("```toml\n").skip(1).enumerate() {
        let text = &block[..block.find("\n```").expect("closed block") + 1];
        let first = text.lines().next().unwrap_or("");
        let Some(cmd) = first.strip_prefix("# lumetric patterns ") else { continue };
        let out = tmp.path().join(format!("ex{i}"));
        let args: Vec<String> = cmd
            .split_whitespace()
            .map(|a| if a == "FOLDER" { out.to_string_lossy().into_owned() } else { a.to_string() })
            .collect();
        let res = Command::new(env!("CARGO_BIN_EXE_lumetric")).arg("patterns").args(&args).output().expect("runs");
        assert!(res.status.success(), "{cmd}: {}", String::from_utf8_lossy(&res.stderr));
        let written = std::fs::read_to_string(out.join("capture.toml")).expect("capture.toml");
        let got = Manifest::parse(&written, "written").expect("parses");
        let want = Manifest::parse(text, "doc").expect("doc example parses");
        assert_eq!(got, want, "{cmd}");
        // Every listed pattern is on disk.
        for f in &got.frames {
            assert!(out.join(f.pattern.as_ref().expect("patterns listed")).is_file(), "{cmd}: {:?}", f.pattern);
        }
        n += 1;
    }
    assert!(n >= 4, "only {n} `lumetric patterns` examples in the doc");
}

#[test]
fn patterns_refuses_flags_and_numbers_the_codec_does_not_take() {
    let tmp = tempfile::tempdir().expect("temp");
    let out = tmp.path().join("p");
    let o = out.to_str().expect("utf-8");
    for (args, want) in [
        (vec!["--codec", "gray", "--period-px", "16"], "--period-px does not apply to --codec gray"),
        (vec!["--codec", "phase", "--axes", "x", "--block-px", "4"], "--block-px does not apply to --codec phase"),
        (vec!["--codec", "gray", "--inverse"], "--inverse does not apply to --codec gray"),
        (vec!["--codec", "hybrid"], "--codec hybrid needs --period-px N"),
        (vec!["--codec", "hybrid", "--period-px", "16", "--block-px", "5"], "--block-px 5: must divide --period-px 16"),
        (vec!["--codec", "hybrid", "--period-px", "1"], "--period-px 1: must be 2..=1024"),
        (vec!["--codec", "hybrid", "--period-px", "16", "--steps", "2"], "--steps 2: phase shifting needs at least 3"),
        (vec!["--codec", "gray", "--block-px", "0"], "--block-px 0: must be 1..=1024"),
    ] {
        let res = Command::new(env!("CARGO_BIN_EXE_lumetric"))
            .arg("patterns")
            .args(&args)
            .args(["--out", o])
            .output()
            .expect("runs");
        let err = String::from_utf8_lossy(&res.stderr);
        assert!(!res.status.success() && err.contains(want), "{args:?}: {err}");
        assert!(!out.exists(), "{args:?} left {}", out.display());
    }
}
