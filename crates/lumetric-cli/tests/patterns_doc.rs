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

#[test]
fn simulate_renders_a_hybrid_capture_that_decodes_against_its_truth() {
    let tmp = tempfile::tempdir().expect("temp");
    let cap = tmp.path().join("cap");
    let dec = tmp.path().join("dec");
    let run = |args: &[&str]| {
        let o = Command::new(env!("CARGO_BIN_EXE_lumetric")).args(args).output().expect("runs");
        assert!(o.status.success(), "{args:?}: {}", String::from_utf8_lossy(&o.stderr));
    };
    let (c, d) = (cap.to_str().expect("utf-8"), dec.to_str().expect("utf-8"));
    run(&["simulate", "--scene", "small", "--codec", "hybrid", "--out", c]);
    let m = Manifest::parse(&std::fs::read_to_string(cap.join("capture.toml")).expect("manifest"), "capture.toml")
        .expect("parses");
    assert_eq!((m.codec.name.as_str(), m.codec.period_px, m.codec.block_px), ("hybrid", Some(16), Some(8)));
    run(&["decode", c, "--out", d]);
    let px = lumetric::io::read_tiff_f32(&dec.join("proj_x.tiff")).expect("proj_x");
    let truth = lumetric::io::read_tiff_f32(&cap.join("truth_proj_x.tiff")).expect("truth");
    let (mut n, mut exact) = (0, 0);
    for (p, t) in px.as_slice().iter().zip(truth.as_slice()) {
        if p.is_finite() {
            n += 1;
            // The default rig has a gamma-2.2 projector, which biases 4-step phase by a
            // fraction of a pixel: the check is the fringe order (within a quarter period).
            exact += usize::from((p - t).abs() < 4.0);
        }
    }
    assert!(n > 40_000 && exact as f64 > 0.995 * n as f64, "{exact} of {n} valid pixels in the right fringe");
}
