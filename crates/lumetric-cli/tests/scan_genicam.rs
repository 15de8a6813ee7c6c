//! `lumetric scan` with a projector window on Xvfb and Aravis's simulated GigE Vision
//! camera (`arv-fake-gv-camera-0.8` on loopback): a 42-frame Gray set through the CLI,
//! checked for frame count, sizes, pixel format, timestamps and the manifest; and the
//! hardware trigger's and a bad trigger's one-line errors.
//!
//! Built with `--features aravis`; needs Xvfb, xwd and aravis-tools
//! (scripts/setup_live.sh) and skips with a one-line reason without them.
#![cfg(feature = "aravis")]

#[path = "../../lumetric-live/tests/common/mod.rs"]
mod live;
mod support;

use std::path::Path;
use std::process::{Command, Output};

use support::{assert_clean_failure_in, json, ok, s};

fn lumetric_on(display: &str, args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_lumetric")).env("DISPLAY", display).args(args).output().expect("the binary runs")
}

fn have_tools() -> bool {
    let missing: Vec<&str> = ["Xvfb", "xwd", "arv-fake-gv-camera-0.8"].into_iter().filter(|t| !live::have(t)).collect();
    if !missing.is_empty() {
        println!("skipped: {} not installed (run scripts/setup_live.sh)", missing.join(", "));
    }
    missing.is_empty()
}

/// Runs `scan` until the fake camera has come up (it answers discovery within a second
/// or two; later when it just took the port over from another test process's), returning
/// the last run.
fn scan_when_up(display: &str, args: &[&str]) -> Output {
    let mut out = lumetric_on(display, args);
    for _ in 0..30 {
        let err = String::from_utf8_lossy(&out.stderr);
        if out.status.success() || !(err.contains("cannot open camera") || err.contains("no GenICam camera found")) {
            break;
        }
        std::thread::sleep(std::time::Duration::from_millis(200));
        out = lumetric_on(display, args);
    }
    out
}

#[test]
fn gray_scan_with_the_fake_gige_camera_and_a_projector_window() {
    if !have_tools() {
        return;
    }
    let x = live::start_xvfb(1024, 768);
    let Some(_fake) = live::start_fake() else { return };
    let tmp = tempfile::tempdir().unwrap();
    let top = tmp.path().join("scan");
    let out = scan_when_up(
        &x.display,
        &[
            "--json",
            "scan",
            "--display",
            "0",
            "--projector-px",
            "1024x768",
            "--camera",
            "aravis:",
            "--pixel-format",
            "Mono16",
            "--trigger",
            "software",
            "--settle-ms",
            "0",
            "--codec",
            "gray",
            "--out",
            s(&top),
        ],
    );
    ok(&out);
    let summary: serde_json::Value = serde_json::from_slice(&out.stdout).expect("--json summary");
    let cap = top.join("capture");
    // 42 frames: 1024 columns and 768 rows, 10 bits each plus their inverses and the white/black pair.
    let codec = lumetric::codec::gray::GrayCode::new(1024, 768).unwrap();
    let want = lumetric::codec::Codec::frames(&codec).len();
    assert_eq!(want, 42);
    assert_eq!(summary["frames"], want);
    let scan = json(&cap.join("scan.json"));
    let per = scan["per_frame"].as_array().unwrap();
    assert_eq!(per.len(), want);
    // Sizes: every frame is the camera's region, as capture.toml and scan.json say.
    let [w, h] = [0, 1].map(|i| summary["camera_px"][i].as_u64().unwrap() as usize);
    assert!(w >= 64 && h >= 64, "{w}x{h}");
    let manifest =
        lumetric::capture::Manifest::parse(&std::fs::read_to_string(cap.join("capture.toml")).unwrap(), "capture.toml")
            .unwrap();
    assert_eq!(manifest.frames.len(), want);
    assert_eq!(manifest.camera.as_ref().map(|c| c.size), Some([w as u32, h as u32]));
    let capture = lumetric::capture::load_capture(&cap, None, lumetric::io::ColorPolicy::Strict).unwrap();
    assert_eq!(capture.frames.len(), want);
    let lumetric::frames::FrameStack::U16(frames) = &capture.frames else { panic!("Mono16 frames are 16-bit PNGs") };
    for (i, f) in frames.iter().enumerate() {
        assert_eq!(f.size(), (w, h), "frame {i}");
        let (lo, hi) = f.as_slice().iter().fold((u16::MAX, 0u16), |(a, b), &v| (a.min(v), b.max(v)));
        assert!(hi > lo, "frame {i} is the fake camera's test pattern, not constant");
    }
    // The camera's settings and its own timestamps, increasing frame to frame.
    let cam = &scan["camera_settings"];
    assert_eq!(cam["pixel_format"], "Mono16");
    assert_eq!(cam["trigger"], "Software");
    assert!(cam["camera"].as_str().unwrap().contains("GenICam"), "{cam}");
    let ts: Vec<u64> = per.iter().map(|f| f["timestamp_ns"].as_u64().unwrap()).collect();
    assert!(ts.windows(2).all(|p| p[1] > p[0]), "timestamps increase: {ts:?}");
    assert_eq!(summary["projector_px"], serde_json::json!([1024, 768]));
    assert!(summary["projector"].as_str().unwrap().contains("full screen"), "{}", summary["projector"]);
}

fn assert_scan_fails(display: &str, extra: &[&str], needles: &[&str], top: &Path) {
    let mut args = vec!["scan", "--display", "0", "--projector-px", "320x240", "--camera", "aravis:"];
    args.extend_from_slice(extra);
    args.extend_from_slice(&["--codec", "gray", "--settle-ms", "0", "--out", s(top)]);
    let out = scan_when_up(display, &args);
    assert_clean_failure_in(&out, needles, top);
}

#[test]
fn a_hardware_line_without_pulses_and_a_missing_line_fail_in_one_line() {
    if !have_tools() {
        return;
    }
    let x = live::start_xvfb(320, 240);
    let Some(_fake) = live::start_fake() else { return };
    let tmp = tempfile::tempdir().unwrap();
    // Line0 exists on the fake camera, but nothing pulses it: each frame waits its timeout.
    let top = tmp.path().join("line0");
    assert_scan_fails(
        &x.display,
        &["--trigger", "Line0", "--camera-timeout-ms", "200", "--retries", "0"],
        &["trigger Line0", "no frame within 200 ms"],
        &top,
    );
    let top = tmp.path().join("line7");
    assert_scan_fails(&x.display, &["--trigger", "line7"], &["--camera aravis:", "TriggerSource Line7", "Line0"], &top);
    let top = tmp.path().join("bad");
    assert_scan_fails(&x.display, &["--trigger", "sometimes"], &["--trigger", "\"sometimes\"", "Line0"], &top);
}
