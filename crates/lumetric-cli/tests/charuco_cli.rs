//! `lumetric calibrate camera --board charuco` on rendered ChArUco views, and
//! the ChArUco flags' one-line refusals (for `calibrate camera` and
//! `calibrate rig`, which share them), with no output left behind.

mod support;
use support::{lumetric, s};

use std::path::{Path, PathBuf};
use std::process::Output;

use lumetric::calib::charuco::ArucoDictionary;
use lumetric::frames::Frame;
use lumetric::geom::camera::{CameraModel, Distortion};
use lumetric_sim::board::{coverage_poses, render_camera_view, BoardSpec};
use lumetric_sim::rig::SimOptions;

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// A 640×512 camera (fx 1300) with some barrel distortion.
fn small_camera() -> CameraModel {
    let mut c = CameraModel::pinhole(640, 512, 1300.0);
    c.fy = 1301.0;
    c.cx = 322.4;
    c.cy = 254.1;
    c.distortion = Distortion { k1: -0.15, k2: 0.1, p1: 0.0, p2: 0.0, k3: 0.0 };
    c
}

/// Six rendered views of a 10×8-square ChArUco board (24 mm squares, 18 mm
/// DICT_5X5_100 markers), most running off the image, written as PNGs.
fn charuco_views(dir: &Path) -> (Vec<PathBuf>, CameraModel) {
    let camera = small_camera();
    let spec = BoardSpec::charuco((10, 8), 24.0, 18.0, ArucoDictionary::from_name("DICT_5X5_100").unwrap());
    // The projector only steers the pose choice (lit boards); a wide one at the camera.
    let projector = CameraModel::pinhole(1600, 1280, 900.0);
    let poses = coverage_poses(&spec, &camera, &projector, &lumetric::geom::camera::Pose::identity(), 6, 11);
    assert_eq!(poses.len(), 6);
    let files = poses
        .iter()
        .enumerate()
        .map(|(i, pose)| {
            let opts = SimOptions { ambient: 1.0, seed: 40 + i as u64, ..SimOptions::default() };
            let frame = render_camera_view(&spec, &camera, pose, &opts).unwrap();
            let path = dir.join(format!("view_{i}.png"));
            match frame {
                Frame::U8(img) => lumetric::io::write_png_u8(&path, &img).unwrap(),
                Frame::U16(img) => lumetric::io::write_png_u16(&path, &img).unwrap(),
            }
            path
        })
        .collect();
    (files, camera)
}

#[test]
fn calibrate_camera_reads_charuco_views_in_part() {
    let tmp = tempfile::tempdir().unwrap();
    let (files, camera) = charuco_views(tmp.path());
    let out = tmp.path().join("cal");
    let mut args = vec![
        "calibrate",
        "camera",
        "--board",
        "charuco",
        "--squares",
        "10x8",
        "--square",
        "24",
        "--marker",
        "18",
        "--dictionary",
        "DICT_5X5_100",
        "--out",
        s(&out),
    ];
    args.extend(files.iter().map(|f| s(f)));
    let o = lumetric(&args);
    assert!(o.status.success(), "{}", stderr(&o));
    let r: serde_json::Value = serde_json::from_slice(&std::fs::read(out.join("report.json")).unwrap()).unwrap();
    assert_eq!(r["board"]["kind"], "charuco");
    assert_eq!(r["board"]["squares"], serde_json::json!([10, 8]));
    assert_eq!(r["board"]["dictionary"], "DICT_5X5_100");
    assert_eq!(r["board"]["marker_mm"], 18.0);
    let counts: Vec<u64> = r["corners_per_view"].as_array().unwrap().iter().map(|v| v.as_u64().unwrap()).collect();
    println!("corners per view: {counts:?}");
    assert!(counts.iter().any(|&n| n < 63), "some view in part: {counts:?}");
    assert!(counts.iter().all(|&n| n >= 6), "{counts:?}");
    let fx = r["camera"]["fx"].as_f64().unwrap();
    let rms = r["camera_rms_px"].as_f64().unwrap();
    let (cx, cy) = (r["camera"]["cx"].as_f64().unwrap(), r["camera"]["cy"].as_f64().unwrap());
    println!(
        "fx {fx:.2} (truth {}), cx {cx:.2} (truth {}), cy {cy:.2} (truth {}), RMS {rms:.4} px",
        camera.fx, camera.cx, camera.cy
    );
    // 0.018 px RMS and fx 0.06 % off since the detector drops a corner that strays from
    // its labelled neighbours (view 3's corner (6, 2) was 6.1 px off: 0.35 px RMS, fx
    // 0.4 % and cx 29 px off before).
    assert!((fx / camera.fx - 1.0).abs() < 0.002, "fx {fx}");
    assert!((cx - camera.cx).abs() < 2.0 && (cy - camera.cy).abs() < 2.0, "cx {cx}, cy {cy}");
    assert!(rms < 0.05, "RMS {rms}");
    let c: serde_json::Value = serde_json::from_slice(&std::fs::read(out.join("corners.json")).unwrap()).unwrap();
    let v0 = &c["views"][0];
    assert_eq!(v0["labels"].as_array().unwrap().len(), counts[0] as usize);
    assert_eq!(v0["camera_px"].as_array().unwrap().len(), counts[0] as usize);
    // Object points are the labels times the square: [c·s, r·s].
    let (l, o) = (&v0["labels"][0], &v0["object_mm"][0]);
    assert_eq!(o[0].as_f64().unwrap(), 24.0 * l[0].as_f64().unwrap());
    assert_eq!(o[1].as_f64().unwrap(), 24.0 * l[1].as_f64().unwrap());
    for name in ["camera.yml", "camera.xml", "camera.toml", "view_00_view_0.png"] {
        assert!(out.join(name).is_file(), "{name}");
    }
}

/// One error line holding every needle, exit `code`, and no `--out`.
fn refused(o: &Output, code: i32, needles: &[&str], out: &Path) {
    let err = stderr(o);
    assert_eq!(o.status.code(), Some(code), "{err}");
    assert_eq!(err.trim_end().lines().count(), 1, "{err}");
    for n in needles {
        assert!(err.contains(n), "{err:?} should mention {n:?}");
    }
    assert!(!out.exists(), "--out was created by a refused run");
}

#[test]
fn bad_charuco_flags_are_refused_in_the_users_spelling() {
    let tmp = tempfile::tempdir().unwrap();
    let imgs: Vec<PathBuf> = (0..3).map(|i| tmp.path().join(format!("v{i}.png"))).collect();
    for p in &imgs {
        lumetric::io::write_png_u8(p, &lumetric::image::Image::new(64, 64, 128u8)).unwrap();
    }
    let out = tmp.path().join("out");
    let run = |cmd: &str, flags: &[&str]| {
        let mut a: Vec<&str> = vec!["calibrate", cmd];
        a.extend_from_slice(flags);
        a.extend(["--out", s(&out)]);
        if cmd == "camera" {
            a.extend(imgs.iter().map(|p| s(p)));
        } else {
            a.extend(["--layout", "opencv-graycode", "--projector", "1024x768"]);
            a.extend(imgs.iter().map(|p| s(p)));
        }
        lumetric(&a)
    };
    let base =
        ["--board", "charuco", "--squares", "7x5", "--square", "30", "--marker", "22", "--dictionary", "DICT_5X5_100"];
    let with = |k: &str, v: &str| -> Vec<String> {
        let mut f: Vec<String> = base.iter().map(|x| x.to_string()).collect();
        let i = f.iter().position(|x| x == k).unwrap();
        f[i + 1] = v.to_string();
        f
    };
    let without = |k: &str| -> Vec<String> {
        let mut f: Vec<String> = base.iter().map(|x| x.to_string()).collect();
        let i = f.iter().position(|x| x == k).unwrap();
        f.drain(i..i + 2);
        f
    };
    let cases: Vec<(Vec<String>, Vec<&str>)> = vec![
        (with("--marker", "30"), vec!["--marker 30 must be smaller than --square 30"]),
        (with("--marker", "-22"), vec!["--marker: must be a positive number, got -22"]),
        (with("--marker", "nan"), vec!["--marker: must be a positive number, got NaN"]),
        (with("--marker", "inf"), vec!["--marker: must be a positive number, got inf"]),
        (with("--square", "0"), vec!["--square 0"]),
        (with("--square", "NaN"), vec!["--square NaN"]),
        (
            with("--dictionary", "DICT_9X9_5"),
            vec!["--dictionary: unknown ArUco dictionary \"DICT_9X9_5\"", "DICT_APRILTAG"],
        ),
        (with("--squares", "20x20"), vec!["--squares 20x20 needs 200 markers, --dictionary DICT_5X5_100 has 100"]),
        (
            with("--squares", "4000000000x4000000000"),
            vec!["--squares 4000000000x4000000000 needs 8000000000000000000 markers"],
        ),
        (without("--squares"), vec!["--board charuco needs --squares COLSxROWS"]),
        (without("--marker"), vec!["--board charuco needs --marker"]),
        (without("--dictionary"), vec!["--board charuco needs --dictionary"]),
        (
            with("--board", "9x7"),
            vec!["--squares, --marker, --dictionary describe a ChArUco board, and --board 9x7 is a chessboard"],
        ),
    ];
    for cmd in ["camera", "rig"] {
        for (flags, needles) in &cases {
            let f: Vec<&str> = flags.iter().map(String::as_str).collect();
            refused(&run(cmd, &f), 1, needles, &out);
        }
        // Parse errors are clap's: exit 2, one line.
        refused(
            &run(cmd, &with("--squares", "1x5").iter().map(String::as_str).collect::<Vec<_>>()),
            2,
            &["at least 2x2 squares"],
            &out,
        );
        refused(
            &run(cmd, &with("--board", "charuko").iter().map(String::as_str).collect::<Vec<_>>()),
            2,
            &["or charuco"],
            &out,
        );
    }
    // A board that is not in the images: the image named, nothing written.
    let o = run("camera", &base);
    refused(
        &o,
        1,
        &["v0.png", "no ChArUco board 7x5 squares of 30 mm, 22 mm DICT_5X5_100 markers found in the 64x64 image"],
        &out,
    );
}
