//! Issue 9 regressions for decode, reconstruct, simulate and the shared CLI policy:
//! outputs whole or absent, inputs never written, limits, numbers that make no sense,
//! paths that leave their folder, one-line messages, and Ctrl-C.

mod support;
use support::{lumetric, s};

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// A small simulated capture (320×256 camera) in a fresh temp folder.
fn small_capture() -> (tempfile::TempDir, PathBuf) {
    let tmp = tempfile::tempdir().expect("temp dir");
    let cap = tmp.path().join("cap");
    let out = lumetric(&["simulate", "--scene", "small", "--out", s(&cap)]);
    assert!(out.status.success(), "simulate failed: {}", stderr(&out));
    (tmp, cap)
}

/// Every entry of `dir` (names), sorted.
fn names(dir: &Path) -> Vec<String> {
    let mut v: Vec<String> = std::fs::read_dir(dir)
        .map(|d| d.filter_map(Result::ok).map(|e| e.file_name().to_string_lossy().into_owned()).collect())
        .unwrap_or_default();
    v.sort();
    v
}

/// A failed run: exit 1, one `error:` line naming every needle, no `out` folder and no hidden leftovers beside it.
fn assert_refused(o: &Output, needles: &[&str], out: &Path) {
    let err = stderr(o);
    assert_eq!(o.status.code(), Some(1), "expected exit 1: {err}");
    assert_eq!(err.lines().count(), 1, "expected one line: {err}");
    assert!(err.starts_with("error: "), "{err}");
    for n in needles {
        assert!(err.contains(n), "{err:?} should mention {n:?}");
    }
    assert!(!out.exists(), "{} was created by a failed run: {:?}", out.display(), names(out));
    let parent = out.parent().expect("parent");
    let hidden: Vec<String> = names(parent).into_iter().filter(|n| n.starts_with('.')).collect();
    assert!(hidden.is_empty(), "leftovers beside --out: {hidden:?}");
}

fn set_manifest_line(cap: &Path, from: &str, to: &str) {
    let p = cap.join("capture.toml");
    let text = std::fs::read_to_string(&p).expect("read");
    assert!(text.contains(from), "capture.toml lacks {from}");
    std::fs::write(&p, text.replacen(from, to, 1)).expect("write");
}

#[test]
fn a_stale_map_of_an_earlier_decode_is_removed_and_never_read() {
    let (tmp, cap) = small_capture();
    let dec = tmp.path().join("dec");
    let o = lumetric(&["decode", s(&cap), "--out", s(&dec)]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(dec.join("proj_y.tiff").is_file());
    // The same capture with its row frames dropped: a columns-only capture, decoded into the same folder.
    let cols = tmp.path().join("cols");
    std::fs::create_dir(&cols).unwrap();
    let text = std::fs::read_to_string(cap.join("capture.toml")).unwrap();
    let mut m: lumetric::capture::manifest::Manifest = toml::from_str(&text).unwrap();
    m.frames.retain(|f| f.axis != Some(lumetric::codec::Axis::Y));
    m.codec.rows = false;
    for f in &m.frames {
        std::fs::copy(cap.join(&f.file), cols.join(&f.file)).unwrap();
    }
    std::fs::write(cols.join("capture.toml"), m.to_toml_string()).unwrap();
    let o = lumetric(&["decode", s(&cols), "--out", s(&dec)]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(!dec.join("proj_y.tiff").exists(), "the earlier run's proj_y.tiff is still there: {:?}", names(&dec));
    assert!(dec.join("proj_x.tiff").is_file());
    let record = std::fs::read_to_string(dec.join("lumetric-files.json")).unwrap();
    assert!(record.contains("proj_x.tiff") && !record.contains("proj_y.tiff"), "{record}");
    // A proj_y.tiff dropped in by hand is not the decode's, so reconstruct does not read it.
    std::fs::copy(cap.join("truth_proj_y.tiff"), dec.join("proj_y.tiff")).unwrap();
    let o1 = lumetric(&["reconstruct", s(&dec), "--rig", s(&cap.join("rig.toml")), "--out", s(&tmp.path().join("r1"))]);
    assert!(o1.status.success(), "{}", stderr(&o1));
    let j: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(tmp.path().join("r1/reconstruct.json")).unwrap()).unwrap();
    assert!(j["points"].as_u64().unwrap() > 10_000, "{j}");
}

#[test]
fn thresholds_that_are_not_numbers_are_refused_on_the_command_line_and_in_the_manifest() {
    let (tmp, cap) = small_capture();
    let out = tmp.path().join("out");
    for (flag, v, want) in [
        ("--shadow", "nan", "--shadow: NaN is not a number"),
        ("--contrast", "-3", "--contrast: -3, expected 0 or more"),
        ("--global-ratio", "0", "--global-ratio: 0, expected a number above 0"),
        ("--shadow", "inf", "--shadow: inf is not a number"),
    ] {
        let o = lumetric(&["decode", s(&cap), "--out", s(&out), flag, v]);
        assert_refused(&o, &[want], &out);
    }
    std::fs::write(cap.join("capture.toml"), {
        let t = std::fs::read_to_string(cap.join("capture.toml")).unwrap();
        t.replacen("[[frame]]", "[decode]\nshadow = nan\n\n[[frame]]", 1)
    })
    .unwrap();
    let o = lumetric(&["decode", s(&cap), "--out", s(&out)]);
    assert_refused(&o, &["capture.toml: decode.shadow: NaN is not a number"], &out);
}

#[test]
fn manifest_paths_that_leave_the_folder_are_refused_unless_allowed() {
    let (tmp, cap) = small_capture();
    let out = tmp.path().join("out");
    let outside = tmp.path().join("outside.png");
    std::fs::copy(cap.join("frame_00.png"), &outside).unwrap();
    set_manifest_line(&cap, "file = \"frame_00.png\"", "file = \"../outside.png\"");
    let o = lumetric(&["decode", s(&cap), "--out", s(&out)]);
    assert_refused(&o, &["frame[0].file", "../outside.png", "--allow-outside-paths"], &out);
    let o = lumetric(&["decode", s(&cap), "--out", s(&out), "--allow-outside-paths"]);
    assert!(o.status.success(), "{}", stderr(&o));
    // An absolute path, and a symlink that leads out of the folder.
    set_manifest_line(&cap, "file = \"../outside.png\"", "file = \"/etc/hostname\"");
    let out2 = tmp.path().join("out2");
    assert_refused(&lumetric(&["decode", s(&cap), "--out", s(&out2)]), &["absolute path"], &out2);
    #[cfg(unix)]
    {
        set_manifest_line(&cap, "file = \"/etc/hostname\"", "file = \"link.png\"");
        std::os::unix::fs::symlink(&outside, cap.join("link.png")).unwrap();
        assert_refused(&lumetric(&["decode", s(&cap), "--out", s(&out2)]), &["outside the capture folder"], &out2);
    }
}

#[test]
fn limits_refuse_before_reading_and_say_how_to_raise_them() {
    let (tmp, cap) = small_capture();
    let out = tmp.path().join("out");
    let o = lumetric(&["--limit", "capture_bytes=100000", "decode", s(&cap), "--out", s(&out)]);
    assert_refused(&o, &["over the limit of 100000 bytes", "--limit capture_bytes=N"], &out);
    // The projector (256x192) is within 60000 pixels, the camera frames (320x256) are not.
    let o = lumetric(&["decode", s(&cap), "--out", s(&out), "--limit", "frame_pixels=60000"]);
    assert_refused(&o, &["frame_00.png", "81920 pixels is over the limit of 60000 pixels"], &out);
    let o = lumetric(&["decode", s(&cap), "--out", s(&out), "--limit", "frame_pixels=1000"]);
    assert_refused(&o, &["capture.toml: codec.projector: 256x192: 49152 pixels is over the limit"], &out);
    let o = Command::new(env!("CARGO_BIN_EXE_lumetric"))
        .env("LUMETRIC_LIMIT_FRAME_PIXELS", "1000")
        .args(["decode", s(&cap), "--out", s(&out)])
        .output()
        .unwrap();
    assert_refused(&o, &["LUMETRIC_LIMIT_FRAME_PIXELS=N"], &out);
    let o = lumetric(&["--limit", "pixels=5", "decode", s(&cap), "--out", s(&out)]);
    assert_refused(&o, &["--limit: \"pixels=5\" is not a limit setting", "frame_pixels"], &out);
    // Raised, the same capture decodes.
    let o = lumetric(&["--limit", "capture_bytes=1e9", "decode", s(&cap), "--out", s(&out)]);
    assert!(o.status.success(), "{}", stderr(&o));
}

#[test]
fn a_reconstruction_without_a_point_is_an_error_with_the_reason() {
    let (tmp, cap) = small_capture();
    let dec = tmp.path().join("dec");
    assert!(lumetric(&["decode", s(&cap), "--out", s(&dec)]).status.success());
    let rig = cap.join("rig.toml");
    let out = tmp.path().join("r");
    // Valid pixels whose coordinates are infinite.
    let good = std::fs::read(dec.join("proj_x.tiff")).unwrap();
    let px = lumetric::io::read_tiff_f32(&dec.join("proj_x.tiff")).unwrap();
    lumetric::io::write_tiff_f32(&dec.join("proj_x.tiff"), &px.map(|_| f32::INFINITY)).unwrap();
    let o = lumetric(&["reconstruct", s(&dec), "--rig", s(&rig), "--out", s(&out)]);
    assert_refused(&o, &["proj_x.tiff", "marks valid hold no finite coordinate"], &out);
    std::fs::write(dec.join("proj_x.tiff"), good).unwrap();
    // A depth window that holds no point.
    let o = lumetric(&["reconstruct", s(&dec), "--rig", s(&rig), "--out", s(&out), "--z-range-mm", "1,2"]);
    assert_refused(&o, &["none of the", "valid pixels triangulated", "--z-range-mm"], &out);
    for (flag, v, want) in [
        ("--z-range-mm", "nan,5", "--z-range-mm NaN,5: expected MIN,MAX"),
        ("--z-range-mm", "-5,10", "--z-range-mm -5,10"),
        ("--max-ray-gap-mm", "-1", "--max-ray-gap-mm: must be a positive number, got -1"),
        ("--max-edge-ratio", "nan", "--max-edge-ratio: must be a positive number, got NaN"),
    ] {
        let o = lumetric(&["reconstruct", s(&dec), "--rig", s(&rig), "--out", s(&out), flag, v]);
        assert_refused(&o, &[want], &out);
    }
    // No valid pixel at all.
    let status = match lumetric::io::read_frame(&dec.join("status.png")).unwrap() {
        lumetric::frames::Frame::U8(i) => i,
        lumetric::frames::Frame::U16(_) => panic!("16-bit status"),
    };
    lumetric::io::write_png_u8(&dec.join("status.png"), &status.map(|_| 1)).unwrap();
    let o = lumetric(&["reconstruct", s(&dec), "--rig", s(&rig), "--out", s(&out)]);
    assert_refused(&o, &["no valid pixel in status.png"], &out);
}

#[test]
fn outputs_onto_inputs_are_refused_and_inputs_untouched() {
    let (tmp, cap) = small_capture();
    let before: Vec<(String, Vec<u8>)> =
        names(&cap).into_iter().map(|n| (n.clone(), std::fs::read(cap.join(&n)).unwrap())).collect();
    for out in [cap.clone(), cap.join("frame_00.png"), cap.join("../cap")] {
        let o = lumetric(&["decode", s(&cap), "--out", s(&out)]);
        assert_eq!(o.status.code(), Some(1), "{}", stderr(&o));
        assert!(
            stderr(&o).contains("so no input is overwritten") || stderr(&o).contains("not a folder"),
            "{}",
            stderr(&o)
        );
    }
    let dec = tmp.path().join("dec");
    assert!(lumetric(&["decode", s(&cap), "--out", s(&dec)]).status.success());
    // reconstruct into the decode folder or onto the rig file.
    for out in [dec.clone(), cap.join("rig.toml")] {
        let o = lumetric(&["reconstruct", s(&dec), "--rig", s(&cap.join("rig.toml")), "--out", s(&out)]);
        assert_eq!(o.status.code(), Some(1), "{}", stderr(&o));
    }
    let after: Vec<(String, Vec<u8>)> =
        names(&cap).into_iter().map(|n| (n.clone(), std::fs::read(cap.join(&n)).unwrap())).collect();
    assert!(before == after, "the capture folder changed");
    let hidden: Vec<String> = names(tmp.path()).into_iter().filter(|n| n.starts_with('.')).collect();
    assert!(hidden.is_empty(), "{hidden:?}");
}

#[test]
fn messages_are_one_line_with_each_cause_once() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("out");
    let cap = tmp.path().join("cap");
    std::fs::create_dir(&cap).unwrap();
    std::fs::write(cap.join("capture.toml"), "version = 1\n[codec]\nname = \"gray\"\nprojector = [8, 8\n").unwrap();
    let o = lumetric(&["decode", s(&cap), "--out", s(&out)]);
    assert_refused(&o, &["capture.toml:5:1: "], &out);
    std::fs::write(
        cap.join("capture.toml"),
        "version = 1\n[codec]\nname = \"gray\"\nprojector = [8, 8]\n[[frame]]\nfile = \"missing.png\"\nkind = \"white\"\n",
    )
    .unwrap();
    let o = lumetric(&["decode", s(&cap), "--out", s(&out)]);
    assert_refused(&o, &["missing.png: missing"], &out);
    let o = lumetric(&["reconstruct", s(&tmp.path().join("nope")), "--rig", "x.toml", "--out", s(&out)]);
    let err = stderr(&o);
    assert_eq!(err.lines().count(), 1, "{err}");
    assert!(err.matches("No such file").count() <= 1, "{err}");
    // A negative number after a space is a value, not a flag.
    let o = lumetric(&[
        "calibrate",
        "camera",
        "a.png",
        "b.png",
        "c.png",
        "--board",
        "9x7",
        "--square",
        "-75",
        "--out",
        s(&out),
    ]);
    assert_refused(&o, &["--square -75"], &out);
}

#[cfg(unix)]
#[test]
fn ctrl_c_leaves_no_temporary_file_and_no_half_output() {
    let (tmp, cap) = small_capture();
    // Interrupt a decode at a spread of moments; each run either completes or leaves nothing.
    let mut interrupted = 0;
    for (k, delay_ms) in [5u64, 20, 40, 60, 90, 130, 180, 250].into_iter().enumerate() {
        let out = tmp.path().join(format!("out{k}"));
        let mut child = Command::new(env!("CARGO_BIN_EXE_lumetric"))
            .args(["decode", s(&cap), "--out", s(&out)])
            .stdout(std::process::Stdio::null())
            .stderr(std::process::Stdio::null())
            .spawn()
            .unwrap();
        std::thread::sleep(std::time::Duration::from_millis(delay_ms));
        let _ = Command::new("kill").args(["-INT", &child.id().to_string()]).status();
        let status = child.wait().unwrap();
        if status.success() {
            assert!(out.join("lumetric-files.json").is_file(), "a complete run without its record");
        } else {
            interrupted += 1;
            // 130 from the handler; or, when the signal comes before `main` installs it (a
            // binary linked with the GenICam libraries takes a few ms to start), the default
            // action: killed by SIGINT. Either way nothing may be left behind (checked below).
            use std::os::unix::process::ExitStatusExt;
            assert!(
                status.code() == Some(130) || status.signal() == Some(2),
                "interrupted run exit {status:?}: expected status 130 or death by SIGINT"
            );
            // A signal after the commit (the run was printing its summary) finds the outputs
            // already whole: the folder then holds its record and every file it lists.
            if out.exists() {
                let record: serde_json::Value =
                    serde_json::from_str(&std::fs::read_to_string(out.join("lumetric-files.json")).unwrap_or_default())
                        .unwrap_or_else(|_| panic!("an interrupted run left {:?} without its record", names(&out)));
                let listed = record["files"].as_array().expect("the record lists its files");
                assert!(!listed.is_empty() && listed.iter().all(|f| out.join(f.as_str().unwrap_or("?")).is_file()));
            }
        }
        let hidden: Vec<String> = names(tmp.path()).into_iter().filter(|n| n.starts_with('.')).collect();
        assert!(hidden.is_empty(), "leftovers after SIGINT at {delay_ms} ms: {hidden:?}");
    }
    assert!(interrupted > 0, "no run was interrupted: the delays are too long for this machine");
}

#[test]
fn a_capture_where_no_pixel_decodes_is_an_error_with_the_reason() {
    let (tmp, cap) = small_capture();
    for n in names(&cap).into_iter().filter(|n| n.starts_with("frame_")) {
        let f = lumetric::io::read_frame(&cap.join(&n)).unwrap();
        let (w, h) = f.size();
        lumetric::io::write_png_u8(&cap.join(&n), &lumetric::image::Image::new(w, h, 0u8)).unwrap();
    }
    let out = tmp.path().join("out");
    let o = lumetric(&["decode", s(&cap), "--out", s(&out)]);
    assert_refused(&o, &["no valid pixel: 81920 of 81920 pixels are shadow", "projector on"], &out);
}

#[test]
fn command_line_errors_are_one_line_with_exit_2() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("out");
    for args in [
        vec!["patterns", "--codec", "phase", "--projector", "64x64", "--steps", "18446744073709551615"],
        vec!["patterns", "--codec", "phase", "--projector", "64x64", "--steps", "1e9"],
        vec!["decode", "cap", "--bogus"],
        vec!["decode", "cap", "--repeat", "100000"],
    ] {
        let mut a = args.clone();
        a.extend(["--out", s(&out)]);
        let o = lumetric(&a);
        let err = stderr(&o);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {err}");
        assert_eq!(err.lines().count(), 1, "{args:?}: {err}");
        assert!(err.starts_with("error: ") && err.contains("(see --help)"), "{err}");
        assert!(!out.exists());
    }
    // Help is still the whole help.
    let o = lumetric(&["decode", "--help"]);
    assert!(o.status.success() && String::from_utf8_lossy(&o.stdout).lines().count() > 5);
}

#[test]
fn flushing_to_the_device_is_asked_by_lumetric_sync_and_changes_no_byte() {
    let (tmp, cap) = small_capture();
    let decode = |sync: Option<&str>, out: &Path| {
        let mut c = Command::new(env!("CARGO_BIN_EXE_lumetric"));
        c.env_remove("LUMETRIC_SYNC");
        if let Some(v) = sync {
            c.env("LUMETRIC_SYNC", v);
        }
        c.args(["decode", s(&cap), "--out", s(out)]).output().unwrap()
    };
    let out = tmp.path().join("out");
    assert_refused(&decode(Some("yes"), &out), &["LUMETRIC_SYNC=yes: expected 1", "or 0"], &out);
    // Unsynced (the default) and synced runs, into a new folder and over an old one, write
    // the same maps byte for byte (the summary JSON differs only in its timings).
    let plain = tmp.path().join("plain");
    let o = decode(None, &plain);
    assert!(o.status.success(), "{}", stderr(&o));
    for sync in ["1", "0", ""] {
        for _ in 0..2 {
            let o = decode(Some(sync), &out);
            assert!(o.status.success(), "LUMETRIC_SYNC={sync}: {}", stderr(&o));
            assert_eq!(names(&out), names(&plain), "LUMETRIC_SYNC={sync}");
            for n in names(&plain).iter().filter(|n| n.ends_with(".tiff") || n.ends_with(".png")) {
                let (a, b) = (std::fs::read(plain.join(n)).unwrap(), std::fs::read(out.join(n)).unwrap());
                assert!(a == b, "LUMETRIC_SYNC={sync}: {n} differs");
            }
        }
    }
    let hidden: Vec<String> = names(tmp.path()).into_iter().filter(|n| n.starts_with('.')).collect();
    assert!(hidden.is_empty(), "leftovers: {hidden:?}");
}
