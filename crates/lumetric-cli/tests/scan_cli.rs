//! `lumetric scan --virtual`: the live scan loop against the simulator, end to end.

#[path = "../../lumetric-live/tests/common/mod.rs"]
mod live;
mod support;

use std::path::Path;

use support::{exact_coverage, json, lumetric, ok, s};

fn frame_mean(p: &Path) -> f64 {
    match lumetric::io::read_frame(p).expect("frame") {
        lumetric::frames::Frame::U8(i) => i.as_slice().iter().map(|&v| f64::from(v)).sum::<f64>() / i.len() as f64,
        lumetric::frames::Frame::U16(i) => i.as_slice().iter().map(|&v| f64::from(v)).sum::<f64>() / i.len() as f64,
    }
}

#[test]
fn virtual_gray_scan_decodes_to_truth_and_decode_flag_gives_the_same_maps() {
    let tmp = tempfile::tempdir().unwrap();
    let top = tmp.path().join("scan");
    let out = lumetric(&[
        "--json",
        "scan",
        "--virtual",
        "--scene",
        "small",
        "--codec",
        "gray",
        "--out",
        s(&top),
        "--decode",
        "--reconstruct",
    ]);
    ok(&out);
    let summary: serde_json::Value = serde_json::from_slice(&out.stdout).expect("--json summary");
    let cap = top.join("capture");
    // The folder is what `decode` reads: decoded columns against the simulator's truth.
    let dec = tmp.path().join("dec");
    ok(&lumetric(&["decode", s(&cap), "--out", s(&dec)]));
    let exact = exact_coverage(&cap, &dec);
    assert!(exact > 0.80, "exact true columns over lit pixels: {exact}");
    let px = lumetric::io::read_tiff_f32(&dec.join("proj_x.tiff")).unwrap();
    let tx = lumetric::io::read_tiff_f32(&cap.join("truth_proj_x.tiff")).unwrap();
    let (mut n, mut hit) = (0usize, 0usize);
    for (a, t) in px.as_slice().iter().zip(tx.as_slice()) {
        if a.is_finite() && t.is_finite() {
            n += 1;
            hit += usize::from(*a == (t + 0.5).floor());
        }
    }
    assert!(n > 10_000, "{n} decoded lit pixels");
    assert!(hit as f64 / n as f64 > 0.99, "exact columns {hit}/{n}");
    // --decode ran the same decoder on the same folder: identical maps.
    for m in ["proj_x.tiff", "proj_y.tiff"] {
        let a = lumetric::io::read_tiff_f32(&dec.join(m)).unwrap();
        let b = lumetric::io::read_tiff_f32(&top.join("decoded").join(m)).unwrap();
        assert_eq!(a.size(), b.size());
        assert!(a.as_slice().iter().zip(b.as_slice()).all(|(x, y)| x.to_bits() == y.to_bits()), "{m} differs");
    }
    // The same loop as `simulate`: the same seed gives the same frames.
    let sim = tmp.path().join("sim");
    ok(&lumetric(&["simulate", "--scene", "small", "--out", s(&sim)]));
    for f in ["frame_00.png", "frame_17.png", "frame_33.png"] {
        let a = lumetric::io::read_frame(&cap.join(f)).unwrap();
        let b = lumetric::io::read_frame(&sim.join(f)).unwrap();
        assert!(a == b, "{f}: scan --virtual and simulate differ");
    }
    // scan.json: one record per frame, timestamps increasing, latencies ordered.
    let scan = json(&cap.join("scan.json"));
    let frames = scan["per_frame"].as_array().unwrap();
    assert_eq!(frames.len(), 34);
    assert_eq!(summary["frames"], 34);
    let ts: Vec<u64> = frames.iter().map(|f| f["timestamp_ns"].as_u64().unwrap()).collect();
    assert!(ts.windows(2).all(|w| w[1] > w[0]), "timestamps increase");
    let l = &summary["latency_ms"];
    let (lo, med, hi) = (l["min"].as_f64().unwrap(), l["median"].as_f64().unwrap(), l["max"].as_f64().unwrap());
    assert!(0.0 < lo && lo <= med && med <= hi, "{l}");
    assert_eq!(scan["camera_settings"]["pixel_format"], "Mono8");
    assert_eq!(summary["retried_frames"], 0);
    // --reconstruct: the cloud against the true depth.
    let depth = lumetric::io::read_tiff_f32(&top.join("cloud").join("depth.tiff")).expect("depth");
    let truth = lumetric::io::read_tiff_f32(&cap.join("truth_depth.tiff")).expect("truth depth");
    let mut errs: Vec<f32> = depth
        .as_slice()
        .iter()
        .zip(truth.as_slice())
        .filter(|(d, t)| d.is_finite() && t.is_finite())
        .map(|(d, t)| (d - t).abs())
        .collect();
    assert!(errs.len() > 10_000, "{} points", errs.len());
    errs.sort_by(f32::total_cmp);
    let median = errs[errs.len() / 2];
    assert!(median < 5.0, "median depth error {median} mm");
    assert!(summary["reconstruct"].is_object() && summary["decode"].is_object(), "{summary}");
    assert!(top.join("cloud").join("cloud.ply").is_file());
}

#[test]
fn virtual_phase_bracket_captures_every_exposure_and_decodes() {
    let tmp = tempfile::tempdir().unwrap();
    let top = tmp.path().join("scan");
    ok(&lumetric(&[
        "scan",
        "--virtual",
        "--scene",
        "small",
        "--codec",
        "phase",
        "--ladder",
        "1,4,16",
        "--exposures",
        "1,4",
        "--out",
        s(&top),
    ]));
    let cap = top.join("capture");
    let text = std::fs::read_to_string(cap.join("capture.toml")).unwrap();
    let m = lumetric::capture::Manifest::parse(&text, "capture.toml").unwrap();
    assert_eq!(m.frames.len(), 2 * 9);
    assert_eq!(m.hdr.as_ref().map(|h| h.exposures.clone()), Some(vec![1.0, 4.0]));
    for e in &m.frames {
        assert!(cap.join(&e.file).is_file(), "{} missing", e.file);
    }
    // The longer exposure collected more light (the 8-bit camera clips some of it).
    let (m1, m4) = (frame_mean(&cap.join("frame_00_e0.png")), frame_mean(&cap.join("frame_00_e1.png")));
    assert!(m4 > 1.8 * m1, "mean {m1} at 1x, {m4} at 4x");
    let exposures: Vec<f64> = json(&cap.join("scan.json"))["per_frame"]
        .as_array()
        .unwrap()
        .iter()
        .map(|f| f["exposure"].as_f64().unwrap())
        .collect();
    assert_eq!(exposures, [vec![1.0; 9], vec![4.0; 9]].concat());
    let dec = tmp.path().join("dec");
    ok(&lumetric(&["decode", s(&cap), "--out", s(&dec)]));
    let px = lumetric::io::read_tiff_f32(&dec.join("proj_x.tiff")).unwrap();
    let tx = lumetric::io::read_tiff_f32(&cap.join("truth_proj_x.tiff")).unwrap();
    let errs: Vec<f32> = px
        .as_slice()
        .iter()
        .zip(tx.as_slice())
        .filter(|(a, t)| a.is_finite() && t.is_finite())
        .map(|(a, t)| (a - t).abs())
        .collect();
    assert!(errs.len() > 10_000, "{} decoded", errs.len());
    let mut errs = errs;
    errs.sort_by(f32::total_cmp);
    let median = errs[errs.len() / 2];
    assert!(median < 0.5, "median phase column error {median} px");
    // The same loop as `simulate --exposures`: the same frames at every exposure.
    let sim = tmp.path().join("sim");
    ok(&lumetric(&[
        "simulate",
        "--scene",
        "small",
        "--codec",
        "phase",
        "--counts",
        "1,4,16",
        "--exposures",
        "1,4",
        "--out",
        s(&sim),
    ]));
    for e in &m.frames {
        let a = lumetric::io::read_frame(&cap.join(&e.file)).unwrap();
        let b = lumetric::io::read_frame(&sim.join(&e.file)).unwrap();
        assert!(a == b, "{}: scan --virtual and simulate differ", e.file);
    }
}

#[test]
fn scan_without_devices_says_what_is_missing() {
    let tmp = tempfile::tempdir().unwrap();
    let top = tmp.path().join("scan");
    let out = lumetric(&["scan", "--out", s(&top)]);
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(err.lines().count(), 1, "{err}");
    assert!(err.contains("--display") && err.contains("--virtual"), "{err}");
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_lumetric"))
        .args(["scan", "--display", "0", "--camera-command", "true {path}", "--out", s(&top)])
        .env_remove("DISPLAY")
        .env_remove("WAYLAND_DISPLAY")
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success() && err.lines().count() == 1, "{err}");
    assert!(err.contains("DISPLAY is not set"), "{err}");
    assert!(!top.join("capture").exists());
    // devices: says when nothing is there and which backends are not compiled in.
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_lumetric"))
        .args(["--json", "devices"])
        .env_remove("DISPLAY")
        .env_remove("WAYLAND_DISPLAY")
        .output()
        .unwrap();
    ok(&out);
    let d: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let notes: Vec<&str> = d["notes"].as_array().unwrap().iter().filter_map(|n| n.as_str()).collect();
    assert!(notes.iter().any(|n| n.starts_with("v4l2:")), "{notes:?}");
    assert!(notes.iter().any(|n| n.starts_with("aravis:")), "{notes:?}");
    assert!(notes.iter().any(|n| n.contains("DISPLAY is not set")), "{notes:?}");

    // No V4L2 device: the one-line error names the device (or the missing feature), and
    // `devices` lists exactly the capture nodes sysfs has (none on a machine without one).
    let absent = tmp.path().join("video9");
    let cam = format!("v4l2:{}", absent.display());
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_lumetric"))
        .args(["scan", "--display", "0", "--camera", &cam, "--out", s(&top)])
        .env_remove("DISPLAY")
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success() && err.lines().count() == 1, "{err}");
    assert!(err.contains(&format!("--camera {cam}")), "{err}");
    if cfg!(feature = "v4l2") {
        assert!(err.contains("no such device") && err.contains("lumetric devices"), "{err}");
    } else {
        assert!(err.contains("--features v4l2"), "{err}");
    }
    assert!(!top.join("capture").exists());
    let nodes = lumetric_live::devices::v4l2_devices(Path::new("/sys/class/video4linux"));
    let listed: Vec<&str> = d["cameras"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|c| c["backend"] == "v4l2")
        .filter_map(|c| c["id"].as_str())
        .collect();
    assert_eq!(listed, nodes.iter().map(|c| c.id.as_str()).collect::<Vec<_>>());
    if nodes.is_empty() {
        assert!(notes.iter().any(|n| n.starts_with("v4l2: no V4L2 devices")), "{notes:?}");
    }
}

/// `lumetric ARGS` with `input` on its standard input.
fn lumetric_with_stdin(args: &[&str], input: &str) -> std::process::Output {
    use std::io::Write;
    use std::process::{Command, Stdio};
    let mut child = Command::new(env!("CARGO_BIN_EXE_lumetric"))
        .args(args)
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("the binary runs");
    child.stdin.take().expect("stdin").write_all(input.as_bytes()).expect("stdin written");
    child.wait_with_output().expect("the binary ends")
}

/// The virtual calibration walk's board poses, as `scan --calibration --poses K` offers them
/// (`2K + 5` draws from `--seed`, the default 1), with the true rig.
fn calibration_walk(
    poses: usize,
) -> (
    lumetric_sim::board::BoardSpec,
    lumetric::geom::camera::CameraModel,
    lumetric::geom::camera::CameraModel,
    lumetric::geom::camera::Pose,
    Vec<lumetric::geom::camera::Pose>,
) {
    let spec = lumetric_sim::board::BoardSpec::default();
    let (camera, projector, pfc) = lumetric_sim::board::calib_rig_models();
    let walk = lumetric_sim::board::board_poses_for(&spec, &camera, &projector, &pfc, 2 * poses + 5, 1);
    (spec, camera, projector, pfc, walk)
}

/// `scan --virtual --calibration` of the 9x7 board of 12 mm squares into `top`, then `extra`.
fn walk_args<'a>(top: &'a Path, extra: &[&'a str]) -> Vec<&'a str> {
    let mut a = vec!["scan", "--virtual", "--calibration", "--board", "9x7", "--square", "12", "--out", s(top)];
    a.extend_from_slice(extra);
    a
}

fn rel(a: f64, b: f64) -> f64 {
    (a - b).abs() / b.abs()
}

#[test]
fn virtual_calibration_walk_recovers_the_true_rig() {
    let tmp = tempfile::tempdir().unwrap();
    let top = tmp.path().join("cal");
    let k = 6;
    let kk = k.to_string();
    let mut args = vec!["--json"];
    args.extend(walk_args(&top, &["--accept-all", "--poses", &kk]));
    let out = lumetric(&args);
    ok(&out);
    let summary: serde_json::Value = serde_json::from_slice(&out.stdout).expect("--json summary");
    assert_eq!(summary, json(&top.join("calibration_scan.json")), "--json prints the summary the command writes");
    assert_eq!(summary["poses_accepted"], k);
    // Every pose folder is a capture `decode` and `calibrate rig` read: the Gray code with its manifest.
    for i in 0..k {
        let pose = top.join(format!("poses/pose_{i:02}"));
        let m = std::fs::read_to_string(pose.join("capture.toml")).unwrap();
        assert!(m.contains("name = \"gray\"") && m.contains("kind = \"white\""), "{m}");
        assert!(pose.join("frame_41.png").is_file() && pose.join("scan.json").is_file());
    }
    let (spec, camera, projector, pfc, walk) = calibration_walk(k);
    let truth = lumetric::geom::rig::Rig::load(&top.join("truth_rig.toml")).unwrap();
    assert_eq!((truth.camera.fx, truth.projector.fx), (camera.fx, projector.fx));
    let cal = top.join("calibration");
    let rig = lumetric::geom::rig::Rig::load(&cal.join("rig.toml")).unwrap();
    let report = json(&cal.join("report.json"));
    assert_eq!(summary["report"], report);
    // The detected corners against the simulator's truth: the noise the RMS must match.
    let corners = json(&cal.join("corners.json"));
    let (mut ss, mut n) = (0.0, 0usize);
    for (i, v) in corners["views"].as_array().unwrap().iter().enumerate() {
        let (tc, _) = lumetric_sim::board::truth_corners(&spec, &camera, &projector, &pfc, &walk[i]);
        let got = v["camera_px"].as_array().unwrap();
        assert_eq!(got.len(), 63, "view {i}");
        for (g, t) in got.iter().zip(&tc) {
            let (x, y) = (g[0].as_f64().unwrap(), g[1].as_f64().unwrap());
            ss += (x - t[0]).powi(2) + (y - t[1]).powi(2);
            n += 1;
        }
    }
    let corner_err = (ss / n as f64).sqrt();
    let (c, p) = (&rig.camera, &rig.projector);
    let truth_baseline = pfc.inverse().translation.norm();
    let baseline = rig.baseline_mm();
    let rot_err = rig.projector_from_camera.compose(&pfc.inverse()).rotation_angle().to_degrees();
    let cam_rms = report["camera_rms_px"].as_f64().unwrap();
    let stereo_rms = report["stereo_rms_px"].as_f64().unwrap();
    println!(
        "scan --virtual --calibration, {k} poses: camera fx {:.2} fy {:.2} cx {:.2} cy {:.2} (true {:.2} {:.2} {:.2} {:.2}); \
         projector fx {:.2} fy {:.2} cx {:.2} cy {:.2} (true {:.2} {:.2} {:.2} {:.2}); baseline {baseline:.3} mm (true \
         {truth_baseline:.3}), rotation error {rot_err:.4}°; RMS camera {cam_rms:.4} px, projector {:.4} px, stereo \
         {stereo_rms:.4} px; detected corners vs truth {corner_err:.4} px RMS",
        c.fx,
        c.fy,
        c.cx,
        c.cy,
        camera.fx,
        camera.fy,
        camera.cx,
        camera.cy,
        p.fx,
        p.fy,
        p.cx,
        p.cy,
        projector.fx,
        projector.fy,
        projector.cx,
        projector.cy,
        report["projector_rms_px"].as_f64().unwrap()
    );
    // calibrate rig's tolerances on the virtual rig (lumetric-sim's calib_e2e).
    assert!(rel(c.fx, camera.fx) < 0.002 && rel(c.fy, camera.fy) < 0.002, "camera focal lengths");
    assert!((c.cx - camera.cx).abs() < 1.0 && (c.cy - camera.cy).abs() < 1.0, "camera principal point");
    assert!(rel(p.fx, projector.fx) < 0.005 && rel(p.fy, projector.fy) < 0.005, "projector focal lengths");
    assert!(rel(baseline, truth_baseline) < 0.005, "baseline {baseline} mm, true {truth_baseline} mm");
    assert!(rot_err < 0.1, "rotation error {rot_err}°");
    let ratio = cam_rms / corner_err;
    assert!((1.0 / 1.5..=1.5).contains(&ratio), "camera RMS / corner noise = {ratio}");
    assert!(stereo_rms < 0.2, "stereo RMS {stereo_rms} px");
    assert!(cal.join("view_00_pose_00.png").is_file() && top.join("preview.png").is_file());
}

/// The pose folders a calibration walk saved.
fn saved_poses(top: &Path) -> Vec<String> {
    let mut v: Vec<String> = std::fs::read_dir(top.join("poses"))
        .map(|d| d.filter_map(Result::ok).map(|e| e.file_name().to_string_lossy().into_owned()).collect())
        .unwrap_or_default();
    v.sort();
    v
}

#[test]
fn rejected_poses_are_not_saved_and_too_few_poses_say_so() {
    let tmp = tempfile::tempdir().unwrap();
    let top = tmp.path().join("cal");
    let args = walk_args(&top, &["--poses", "3"]);
    // Accept the first pose, reject the second, accept the third, then finish.
    let out = lumetric_with_stdin(&args, "y\nn\nmaybe\ny\nq\n");
    assert!(!out.status.success(), "two poses cannot calibrate");
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("pose 2: rejected; not saved"), "{err}");
    assert!(err.contains("\"maybe\": answer y, n or q"), "{err}");
    let last = err.lines().last().unwrap_or_default();
    assert!(
        last.contains("2 poses accepted (0 refused, 1 rejected, finished by the user), calibrate rig needs at least 3"),
        "{err}"
    );
    assert_eq!(saved_poses(&top), ["pose_00", "pose_01"]);
    assert!(!top.join("calibration").exists());
    // The second saved pose is the board's third pose: its white frame shows that board.
    let (spec, camera, projector, pfc, walk) = calibration_walk(3);
    let white = lumetric::io::read_frame(&top.join("poses/pose_01/frame_00.png")).unwrap();
    let found = lumetric::calib::chessboard::detect_chessboard(&white, spec.inner).unwrap();
    let off = |pose: &lumetric::geom::camera::Pose| {
        let (tc, _) = lumetric_sim::board::truth_corners(&spec, &camera, &projector, &pfc, pose);
        found.iter().zip(&tc).map(|(g, t)| (g[0] - t[0]).hypot(g[1] - t[1])).fold(0.0f64, f64::max)
    };
    assert!(off(&walk[2]) < 0.5, "pose_01 is the third pose: {} px", off(&walk[2]));
    assert!(off(&walk[1]) > 5.0, "the rejected pose was not saved");
}

#[test]
fn poses_without_a_board_or_too_small_are_refused_in_one_line() {
    let tmp = tempfile::tempdir().unwrap();
    // The small demo scene has no board: every pose is refused, none saved.
    let top = tmp.path().join("none");
    let out = lumetric(&walk_args(&top, &["--scene", "small", "--accept-all", "--poses", "3"]));
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    let refusals: Vec<&str> = err.lines().filter(|l| l.contains(": refused, ")).collect();
    assert_eq!(refusals.len(), 11, "2·3 + 5 poses offered: {err}");
    for (i, l) in refusals.iter().enumerate() {
        assert!(l.starts_with(&format!("pose {}: refused, no board found in the camera image", i + 1)), "{l}");
        assert!(l.ends_with(&format!("not saved (preview in {})", top.join("preview.png").display())), "{l}");
    }
    assert!(err.lines().last().unwrap_or_default().contains("0 poses accepted (11 refused, 0 rejected)"), "{err}");
    assert!(saved_poses(&top).is_empty());
    assert!(top.join("preview.png").is_file(), "the preview shows what the camera sees");
    // The board in view, but asked to cover half the image.
    let top = tmp.path().join("small");
    let out = lumetric(&walk_args(&top, &["--accept-all", "--poses", "3", "--min-cover-fraction", "0.5"]));
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    let first = err.lines().next().unwrap_or_default();
    assert!(first.starts_with("pose 1: refused, the board covers "), "{err}");
    assert!(first.contains("% of the image, less than --min-cover-fraction 0.5"), "{err}");
    assert!(saved_poses(&top).is_empty());
    // Flags checked before anything runs.
    for (bad, needle) in [
        (vec!["--board", "9x7", "--square", "12", "--poses", "2"], "--poses 2: calibrate rig needs at least 3"),
        (
            vec!["--board", "9x7", "--square", "12", "--codec", "phase"],
            "--codec: --calibration scans each pose with the Gray code",
        ),
        (vec!["--board", "9x7", "--square", "-1"], "--square -1"),
    ] {
        let out_dir = tmp.path().join("bad");
        let mut a = vec!["scan", "--virtual", "--calibration", "--out", s(&out_dir)];
        a.extend(bad);
        let o = lumetric(&a);
        assert!(!o.status.success());
        let e = String::from_utf8_lossy(&o.stderr);
        assert_eq!(e.trim_end().lines().count(), 1, "{e}");
        assert!(e.contains(needle), "{e:?} should mention {needle:?}");
    }
}

#[test]
fn keys_in_the_preview_window_accept_reject_and_finish() {
    let missing: Vec<&str> = ["Xvfb", "xwd", "xdotool"].into_iter().filter(|t| !live::have(t)).collect();
    if !missing.is_empty() {
        println!("skipped: {} not installed (run scripts/setup_live.sh)", missing.join(", "));
        return;
    }
    // A debug projector window of 320x240 at the screen's corner, the preview window beside it.
    let x = live::start_xvfb(1024, 768);
    let tmp = tempfile::tempdir().unwrap();
    // The camera: a command that copies a photograph of the board (the calibration rig's camera).
    let spec = lumetric_sim::board::BoardSpec::default();
    let (camera, _, _) = lumetric_sim::board::calib_rig_models();
    let pose = lumetric_sim::board::board_poses(1, 3)[0];
    let lit = lumetric_sim::SimOptions { ambient: 1.0, ..lumetric_sim::SimOptions::default() };
    let photo = lumetric_sim::board::render_camera_view(&spec, &camera, &pose, &lit).unwrap();
    let board_png = tmp.path().join("board.png");
    lumetric::io::write_frame_png(&board_png, &photo).unwrap();
    let cmd = format!("cp {} {{path}}", s(&board_png));
    let top = tmp.path().join("cal");
    let child = std::process::Command::new(env!("CARGO_BIN_EXE_lumetric"))
        .env("DISPLAY", &x.display)
        .args(["scan", "--display", "0", "--windowed", "--projector-px", "320x240", "--settle-ms", "0"])
        .args(["--camera-command", &cmd])
        .args(["--calibration", "--poses", "3", "--board", "9x7", "--square", "12", "--out", s(&top)])
        .stdin(std::process::Stdio::null())
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .expect("the binary runs");
    // Once the preview window is up: Space (accept pose 1), R (reject pose 2), Escape (finish at pose 3).
    let xdotool = |args: &[&str]| {
        std::process::Command::new("xdotool").env("DISPLAY", &x.display).args(args).output().expect("xdotool runs")
    };
    let t0 = std::time::Instant::now();
    let mut found = String::new();
    while t0.elapsed() < std::time::Duration::from_secs(20) && found.is_empty() {
        std::thread::sleep(std::time::Duration::from_millis(100));
        let o = xdotool(&["search", "--name", "lumetric calibration preview"]);
        found = String::from_utf8_lossy(&o.stdout).trim().to_string();
    }
    assert!(!found.is_empty(), "no preview window appeared");
    let id = found.lines().next().unwrap_or_default().to_string();
    let o = xdotool(&["windowfocus", "--sync", &id]);
    assert!(o.status.success(), "xdotool windowfocus: {}", String::from_utf8_lossy(&o.stderr));
    for key in ["space", "r", "Escape"] {
        let o = xdotool(&["key", key]);
        assert!(o.status.success(), "xdotool key {key}: {}", String::from_utf8_lossy(&o.stderr));
        std::thread::sleep(std::time::Duration::from_millis(300));
    }
    let out = child.wait_with_output().expect("the scan ends");
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success(), "one pose cannot calibrate: {err}");
    assert!(err.contains("pose 2: rejected; not saved"), "{err}");
    assert!(
        err.lines()
            .last()
            .unwrap_or_default()
            .contains("1 poses accepted (0 refused, 1 rejected, finished by the user)"),
        "{err}"
    );
    assert_eq!(saved_poses(&top), ["pose_00"]);
    let pose0 = top.join("poses/pose_00");
    // The Gray code of a 320x240 projector: white, black, 9 column and 8 row bits with inverses.
    let m = std::fs::read_to_string(pose0.join("capture.toml")).unwrap();
    assert_eq!(m.matches("[[frame]]").count(), 36, "{m}");
    assert!(pose0.join("frame_35.png").is_file() && !pose0.join("frame_36.png").exists());
    assert_eq!(lumetric::io::read_frame(&pose0.join("frame_00.png")).unwrap().size(), (1280, 1024));
}
