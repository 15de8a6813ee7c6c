//! Issue 10's ChArUco acceptance on the virtual rig: camera-only views of a
//! rendered ChArUco board (default noise), many of them running off the image
//! and some partly covered, found by `calib::procam::Board::charuco` and
//! calibrated; the camera must meet the chessboard's bars (fx, fy within
//! 0.2 %, cx, cy within 1 px). Prints the detection rate and the corner error
//! against the truth.
//!
//! Run with `cargo test --release` (a second or two per view).

use lumetric::calib::camera::{calibrate_camera, BoardView, CameraCalibOptions};
use lumetric::calib::charuco::{detect_board, detect_charuco, ArucoDictionary, CharucoError};
use lumetric::calib::chessboard::{detect_chessboard, ChessboardError};
use lumetric::calib::procam::Board;
use lumetric::frames::Frame;
use lumetric::geom::camera::Pose;
use lumetric::image::Image;
use lumetric_sim::board::{calib_rig_models, camera_truth_corners, coverage_poses, render_camera_view, BoardSpec};
use lumetric_sim::rig::SimOptions;
use rayon::prelude::*;

/// 10 × 8 squares (9 × 7 inner corners, as the chessboard tests) of 12 mm,
/// 9 mm DICT_5X5_100 markers.
fn charuco_board() -> BoardSpec {
    BoardSpec::charuco((10, 8), 12.0, 9.0, ArucoDictionary::from_name("DICT_5X5_100").unwrap())
}

/// The frame with the image rectangle `[x0, x1) × [y0, y1)` covered by a
/// uniform mid-grey occluder.
fn occlude(frame: &Frame, [x0, y0, x1, y1]: [usize; 4]) -> Frame {
    match frame {
        Frame::U8(img) => {
            let (w, h) = img.size();
            Frame::U8(Image::from_fn(w, h, |x, y| {
                if (x0..x1).contains(&x) && (y0..y1).contains(&y) {
                    120
                } else {
                    img[(x, y)]
                }
            }))
        }
        Frame::U16(img) => {
            let (w, h) = img.size();
            Frame::U16(Image::from_fn(w, h, |x, y| {
                if (x0..x1).contains(&x) && (y0..y1).contains(&y) {
                    1900
                } else {
                    img[(x, y)]
                }
            }))
        }
    }
}

/// A rendered view: the frame, its true corners, its occluder.
type Rendered = (Frame, Vec<[f64; 2]>, Option<[usize; 4]>);

fn rel(a: f64, b: f64) -> f64 {
    (a - b).abs() / b.abs()
}

#[test]
fn charuco_views_in_part_and_covered_calibrate_the_camera() {
    let (camera, projector, pfc) = calib_rig_models();
    let spec = charuco_board();
    let charuco = spec.charuco_spec().unwrap();
    let board = Board::charuco(charuco, None);
    let (w, h) = (camera.width as usize, camera.height as usize);
    // Ten views that reach the image's corners and edges (most run off the
    // image), two more centre views of those poses with a covered band.
    let poses = coverage_poses(&spec, &camera, &projector, &pfc, 10, 2024);
    assert_eq!(poses.len(), 10);
    let mut jobs: Vec<(Pose, Option<[usize; 4]>)> = poses.iter().map(|p| (*p, None)).collect();
    jobs.push((poses[0], Some([0, h / 2 - 60, w, h / 2 + 40])));
    jobs.push((poses[1], Some([w / 2 - 90, 0, w / 2 + 60, h])));
    let t0 = std::time::Instant::now();
    let rendered: Vec<Rendered> = jobs
        .par_iter()
        .enumerate()
        .map(|(i, (pose, cover))| {
            let opts = SimOptions { ambient: 1.0, seed: 0xC4A + 31 * i as u64, ..SimOptions::default() };
            let frame = render_camera_view(&spec, &camera, pose, &opts).unwrap();
            let frame = cover.map_or(frame.clone(), |r| occlude(&frame, r));
            (frame, camera_truth_corners(&spec, &camera, pose), *cover)
        })
        .collect();
    println!("rendered {} ChArUco views in {:.1} s", rendered.len(), t0.elapsed().as_secs_f64());

    let t1 = std::time::Instant::now();
    let found: Vec<_> = rendered.par_iter().map(|(f, _, _)| board.detect(f)).collect();
    println!("detected in {:.2} s", t1.elapsed().as_secs_f64());
    let (mut ss, mut n, mut visible, mut partial_views) = (0.0, 0usize, 0usize, 0usize);
    let mut views = Vec::new();
    for (i, ((_, truth, cover), det)) in rendered.iter().zip(&found).enumerate() {
        let det = det.as_ref().unwrap_or_else(|e| panic!("view {i}: {e}"));
        // The truth corners in view: inside the image, not under the occluder.
        let seen = |t: &[f64; 2]| {
            let inside = t[0] >= 0.0 && t[1] >= 0.0 && t[0] <= w as f64 - 1.0 && t[1] <= h as f64 - 1.0;
            let covered = cover.is_some_and(|[x0, y0, x1, y1]| {
                t[0] > x0 as f64 - 0.5 && t[0] < x1 as f64 - 0.5 && t[1] > y0 as f64 - 0.5 && t[1] < y1 as f64 - 0.5
            });
            inside && !covered
        };
        let can = truth.iter().filter(|t| seen(t)).count();
        visible += can;
        partial_views += usize::from(det.corners.len() < 63);
        for (p, l) in det.corners.iter().zip(&det.labels) {
            // Absolute labels: corner [c, r] is truth index r·9 + c, in every view.
            let t = truth[l[1] * 9 + l[0]];
            let d = (p[0] - t[0]).hypot(p[1] - t[1]);
            assert!(d < 0.5, "view {i}: corner {l:?} at {p:?} is {d} px from its truth {t:?}");
            ss += d * d;
            n += 1;
        }
        if cover.is_some() {
            assert!(
                det.corners.len() < 63 && det.corners.len() >= 24,
                "covered view {i}: {} corners",
                det.corners.len()
            );
        }
        views.push(BoardView { object: det.object_points(spec.square_mm), image: det.corners.clone() });
    }
    let rms = (ss / n as f64).sqrt();
    println!(
        "ChArUco: {n} corners found of {visible} in view ({:.1} %), {partial_views} of {} views in part; \
         corner error vs truth {rms:.4} px RMS",
        100.0 * n as f64 / visible as f64,
        rendered.len()
    );
    assert!(partial_views >= 5, "only {partial_views} views show the board in part");
    assert!(n as f64 >= 0.9 * visible as f64, "found {n} of {visible} corners in view");
    assert!(rms < 0.05, "corner error {rms} px RMS");

    let opts = CameraCalibOptions { fix_k3: true, ..CameraCalibOptions::default() };
    let cal = calibrate_camera(&views, camera.width, camera.height, &opts).unwrap();
    let c = &cal.camera;
    println!(
        "camera fx {:.2} ({:+.4} %), fy {:.2} ({:+.4} %), cx {:.3} ({:+.3} px), cy {:.3} ({:+.3} px); RMS {:.4} px",
        c.fx,
        100.0 * (c.fx / camera.fx - 1.0),
        c.fy,
        100.0 * (c.fy / camera.fy - 1.0),
        c.cx,
        c.cx - camera.cx,
        c.cy,
        c.cy - camera.cy,
        cal.rms_px
    );
    assert!(rel(c.fx, camera.fx) < 0.002 && rel(c.fy, camera.fy) < 0.002, "camera focal lengths");
    assert!((c.cx - camera.cx).abs() < 1.0 && (c.cy - camera.cy).abs() < 1.0, "camera principal point");
    assert!(cal.rms_px < 1.5 * rms.max(0.01), "RMS {} px for corners {rms} px off", cal.rms_px);

    // The chessboard detector cannot use the views that run off the image at
    // all, where the ChArUco board gives its corners with their true labels.
    let cut = rendered.iter().position(|(_, t, _)| t.iter().filter(|p| p[0] < 0.0 || p[0] >= w as f64).count() > 9);
    if let Some(k) = cut {
        assert!(detect_chessboard(&rendered[k].0, (9, 7)).is_err(), "view {k}: a complete chessboard in a cut view?");
    }
}

#[test]
fn a_charuco_board_is_found_by_its_own_spec_only() {
    let (camera, projector, pfc) = calib_rig_models();
    let spec = charuco_board();
    let pose = coverage_poses(&spec, &camera, &projector, &pfc, 1, 7)[0];
    let opts = SimOptions { ambient: 1.0, ..SimOptions::default() };
    let frame = render_camera_view(&spec, &camera, &pose, &opts).unwrap();
    let charuco = spec.charuco_spec().unwrap();
    let full = detect_charuco(&frame, &charuco, 6).unwrap();
    assert_eq!(full.corners.len(), 63, "a centre view shows every corner");
    assert_eq!(full.labels[0], [0, 0]);
    assert_eq!(full.labels[62], [8, 6]);
    // Another dictionary's markers: no board (not a wrong one).
    let other = lumetric::calib::charuco::CharucoSpec {
        dictionary: ArucoDictionary::from_name("DICT_4X4_50").unwrap(),
        ..charuco
    };
    let e = detect_charuco(&frame, &other, 6).unwrap_err();
    assert!(matches!(e, CharucoError::NotFound { .. } | CharucoError::TooFewCorners { .. }), "{e}");
    // detect_board: a miss is Ok(None), the board Some.
    assert!(detect_board(&frame, &Board::charuco(other, None)).unwrap().is_none());
    assert_eq!(detect_board(&frame, &Board::charuco(charuco, None)).unwrap().unwrap().corners.len(), 63);
    // Asking for more corners than a covered view shows is an error that says how many were found.
    let covered = occlude(&frame, [0, 0, camera.width as usize, 560]);
    let e = Board::charuco(charuco, Some(60)).detect(&covered).unwrap_err();
    let ChessboardError::Charuco(CharucoError::TooFewCorners { found, min: 60, .. }) = e else { panic!("{e}") };
    assert!(found > 6 && found < 60, "{found}");
    assert!(e.to_string().contains("expected at least 60"), "{e}");
    // The same board rendered as a plain chessboard has no markers: not found as ChArUco.
    let plain = BoardSpec { markers: None, ..spec };
    let frame = render_camera_view(&plain, &camera, &pose, &opts).unwrap();
    assert!(detect_board(&frame, &Board::charuco(charuco, None)).unwrap().is_none());
}

/// `calibrate rig`'s library path with a ChArUco board: four Gray-code views
/// (two of them in part) through `calibrate_procam_with`; each corner's
/// projector position comes from the decoded code as for a chessboard.
#[test]
fn a_charuco_board_calibrates_camera_and_projector() {
    use lumetric::calib::procam::{calibrate_procam_with, ProCamView};
    use lumetric::calib::projector::ProjectorCornerOptions;
    use lumetric::calib::stereo::StereoOptions;
    use lumetric::codec::gray::GrayCode;
    use lumetric::codec::Codec;
    use lumetric_sim::board::render_board_view;

    let (camera, projector, pfc) = calib_rig_models();
    let spec = charuco_board();
    let codec = GrayCode::new(projector.width, projector.height).unwrap();
    let poses = coverage_poses(&spec, &camera, &projector, &pfc, 6, 99);
    let picked = [poses[0], poses[1], poses[2], poses[5]];
    let t0 = std::time::Instant::now();
    let rendered: Vec<_> = picked
        .par_iter()
        .enumerate()
        .map(|(i, pose)| {
            let opts = SimOptions { seed: 0xAB + i as u64, ..SimOptions::default() };
            let cap = render_board_view(&spec, &camera, &projector, &pfc, pose, &codec, &opts).unwrap();
            let corr = codec.decode(&cap.frames, &cap.kinds).unwrap();
            (ProCamView { name: format!("pose_{i}"), white: cap.white.clone(), corr }, cap)
        })
        .collect();
    println!("rendered and decoded {} Gray-code ChArUco views in {:.1} s", rendered.len(), t0.elapsed().as_secs_f64());
    let views: Vec<ProCamView> = rendered.iter().map(|(v, _)| v.clone()).collect();
    let opts = StereoOptions {
        camera: CameraCalibOptions { fix_k3: true, ..CameraCalibOptions::default() },
        projector: CameraCalibOptions { fix_k3: true, ..CameraCalibOptions::default() },
        ..StereoOptions::default()
    };
    let board = Board::charuco(spec.charuco_spec().unwrap(), None);
    let pc = calibrate_procam_with(
        &views,
        &[],
        &board,
        (projector.width, projector.height),
        &ProjectorCornerOptions::default(),
        &opts,
    )
    .unwrap();
    let (mut pss, mut pn) = (0.0, 0usize);
    for (i, (_, cap)) in rendered.iter().enumerate() {
        for (k, l) in pc.labels[i].iter().enumerate() {
            let t = cap.truth_corners_camera[l[1] * 9 + l[0]];
            let d = pc.corners[i][k];
            assert!((d[0] - t[0]).hypot(d[1] - t[1]) < 0.5, "view {i} corner {l:?}");
            if let Some(p) = pc.projector_corners[i][k] {
                let t = cap.truth_corners_projector[l[1] * 9 + l[0]];
                pss += (p[0] - t[0]).powi(2) + (p[1] - t[1]).powi(2);
                pn += 1;
            }
        }
    }
    let counts: Vec<usize> = pc.corners.iter().map(Vec::len).collect();
    let cal = &pc.calibration;
    println!(
        "corners per view {counts:?}; projector corners vs truth {:.4} px RMS; camera fx {:.2} (truth {}), \
         projector fx {:.2} (truth {}); RMS camera {:.4}, projector {:.4}, stereo {:.4} px",
        (pss / pn as f64).sqrt(),
        cal.camera.fx,
        camera.fx,
        cal.projector.fx,
        projector.fx,
        cal.camera_rms_px,
        cal.projector_rms_px,
        cal.stereo_rms_px
    );
    assert!(counts.iter().any(|&n| n < 63), "a view in part: {counts:?}");
    assert!(rel(cal.camera.fx, camera.fx) < 0.005 && rel(cal.projector.fx, projector.fx) < 0.01);
    assert!(cal.stereo_rms_px < 0.2, "stereo RMS {}", cal.stereo_rms_px);
}

/// The views of `lumetric calibrate camera --board charuco`'s test (charuco_cli.rs): a
/// 640×512 camera (fx 1300) with barrel distortion, 10×8 squares of 24 mm, 18 mm markers.
/// Every labelled corner the detector keeps lies within a pixel of the truth: a corner
/// that disagrees with its labelled neighbours is dropped (view 3's corner (6, 2), near
/// the top edge, came out 6.1 px off before the guard).
#[test]
fn no_labelled_corner_strays_from_its_neighbours() {
    use lumetric::geom::camera::{CameraModel, Distortion};
    let mut camera = CameraModel::pinhole(640, 512, 1300.0);
    camera.fy = 1301.0;
    camera.cx = 322.4;
    camera.cy = 254.1;
    camera.distortion = Distortion { k1: -0.15, k2: 0.1, p1: 0.0, p2: 0.0, k3: 0.0 };
    let spec = BoardSpec::charuco((10, 8), 24.0, 18.0, ArucoDictionary::from_name("DICT_5X5_100").unwrap());
    let board = Board::charuco(spec.charuco_spec().unwrap(), None);
    let projector = lumetric::geom::camera::CameraModel::pinhole(1600, 1280, 900.0);
    let poses = coverage_poses(&spec, &camera, &projector, &Pose::identity(), 6, 11);
    assert_eq!(poses.len(), 6);
    let (cols, _) = spec.inner;
    let mut worst = Vec::new();
    for (i, pose) in poses.iter().enumerate() {
        let opts = SimOptions { ambient: 1.0, seed: 40 + i as u64, ..SimOptions::default() };
        let frame = render_camera_view(&spec, &camera, pose, &opts).unwrap();
        let truth = camera_truth_corners(&spec, &camera, pose);
        let found = board.detect(&frame).unwrap();
        let errs: Vec<([usize; 2], f64)> = found
            .labels
            .iter()
            .zip(&found.corners)
            .map(|(l, c)| {
                let t = truth[l[1] * cols + l[0]];
                (*l, (c[0] - t[0]).hypot(c[1] - t[1]))
            })
            .collect();
        let (label, e) = errs.iter().copied().max_by(|a, b| a.1.total_cmp(&b.1)).unwrap();
        println!("view {i}: {} corners, worst {e:.3} px at {label:?}", errs.len());
        worst.push(e);
    }
    assert!(worst.iter().all(|&e| e < 1.0), "worst corner per view, px: {worst:?}");
}
