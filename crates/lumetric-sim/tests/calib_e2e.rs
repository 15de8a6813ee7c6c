//! Issue 4's virtual-rig acceptance: ten chessboard poses rendered on the
//! calibration rig (default noise), decoded with the Gray code, calibrated
//! with `calib::procam::calibrate_procam_with` (boards seen in part
//! accepted), compared with the truth.
//!
//! Rendering costs a few seconds per view: run with `cargo test --release`.
//! `LUMETRIC_POSE_SEED=N` draws the first test's poses from seed `N` instead
//! of 2024 (BENCHMARKS.md's sweep over seeds 100–119 uses it).

use lumetric::calib::camera::CameraCalibOptions;
use lumetric::calib::procam::{board_plane_fit, calibrate_procam_with, Board, ProCamView};
use lumetric::calib::projector::ProjectorCornerOptions;
use lumetric::calib::stereo::{to_rig, StereoOptions};
use lumetric::codec::gray::GrayCode;
use lumetric::codec::Codec;
use lumetric::geom::camera::{CameraModel, Pose};
use lumetric_sim::board::{
    board_poses, calib_rig_models, camera_only_poses, camera_truth_corners, coverage_poses, render_board_view,
    render_camera_view, BoardSpec,
};
use lumetric_sim::rig::SimOptions;
use nalgebra::Vector3;
use rayon::prelude::*;

/// Largest pixel distance between where `truth` and `est` map the same ray,
/// over a grid of the image: for each grid pixel `p`, the ray of `p` under
/// the true model (undistorted), projected by the estimated model, lands at
/// `p'`; the figure is `max ‖p' − p‖`. It compares the whole normalised →
/// pixel mapping (focal lengths, principal point and distortion together),
/// which is what "the distortion is reproduced" means for a user: the same
/// ray lands on the same pixel.
///
/// With `near = Some((corners, d))` only grid pixels within `d` px of one of
/// `corners` count: the part of the image the board views covered, where the
/// data determine the distortion (elsewhere it is extrapolated).
fn max_mapping_error(truth: &CameraModel, est: &CameraModel, near: Option<(&[[f64; 2]], f64)>) -> f64 {
    let (w, h) = (f64::from(truth.width), f64::from(truth.height));
    let mut worst = 0.0f64;
    for i in 0..=64 {
        for j in 0..=64 {
            let u = (w - 1.0) * f64::from(i) / 64.0;
            let v = (h - 1.0) * f64::from(j) / 64.0;
            if let Some((pts, d)) = near {
                if !pts.iter().any(|p| (p[0] - u).hypot(p[1] - v) <= d) {
                    continue;
                }
            }
            let ray = truth.ray(u, v).expect("truth ray");
            let q = est.project(&ray.dir).expect("estimate projects");
            worst = worst.max((q.x - u).hypot(q.y - v));
        }
    }
    worst
}

/// A detected board's pose in the **true** board frame. A board seen in part
/// is labelled from its own origin (and perhaps turned by a multiple of 90°),
/// so its estimated pose is `camera_from_label`; matching its corners to the
/// true ones (`truth`, in `BoardSpec::object_points` order, 9 columns) gives
/// `label_from_truth`, and the result is their composition. Also returns, per
/// detected corner, its true index.
fn in_truth_frame(
    est: &Pose,
    corners: &[[f64; 2]],
    labels: &[[usize; 2]],
    truth: &[[f64; 2]],
    cols: usize,
    square: f64,
) -> (Pose, Vec<usize>) {
    let index: Vec<usize> = corners
        .iter()
        .map(|d| {
            let (i, dist) = truth
                .iter()
                .enumerate()
                .map(|(i, t)| (i, (t[0] - d[0]).hypot(t[1] - d[1])))
                .fold((0, f64::INFINITY), |a, b| if b.1 < a.1 { b } else { a });
            assert!(dist < 2.0, "detected corner {d:?} is {dist} px from every true corner");
            i
        })
        .collect();
    // truth (c, r) = R · label + t for one of the four turns R.
    let turns = [[[1i64, 0], [0, 1]], [[-1, 0], [0, -1]], [[0, -1], [1, 0]], [[0, 1], [-1, 0]]];
    let at = |k: usize| ((index[k] % cols) as i64, (index[k] / cols) as i64);
    let lab = |k: usize| (labels[k][0] as i64, labels[k][1] as i64);
    let (r, t) = turns
        .iter()
        .find_map(|m| {
            let apply = |(c, r): (i64, i64)| (m[0][0] * c + m[0][1] * r, m[1][0] * c + m[1][1] * r);
            let (a0, l0) = (at(0), apply(lab(0)));
            let t = (a0.0 - l0.0, a0.1 - l0.1);
            (0..index.len())
                .all(|k| {
                    let l = apply(lab(k));
                    at(k) == (l.0 + t.0, l.1 + t.1)
                })
                .then_some((m, t))
        })
        .expect("the labels are one grid turn and shift of the truth");
    let rot =
        nalgebra::Matrix3::new(r[0][0] as f64, r[0][1] as f64, 0.0, r[1][0] as f64, r[1][1] as f64, 0.0, 0.0, 0.0, 1.0);
    let truth_from_label = Pose::new(rot, Vector3::new(t.0 as f64 * square, t.1 as f64 * square, 0.0));
    (est.compose(&truth_from_label.inverse()), index)
}

/// "The distortion is reproduced": test planes filling the whole image (one
/// facing the camera at `z_mm`, four tilted by 25° about x and about y), a
/// 33×33 grid of pixels cast onto each by the true camera; the estimated
/// camera, at the pose that fits those points best (least squares, as
/// `solvePnP` would), reprojects them. The largest residual over all grids,
/// px: what a user sees when the estimated model reprojects a board
/// anywhere in the image. A principal-point offset is absorbed by the pose
/// (a small rotation), as it is in use.
fn best_pose_reprojection(truth: &CameraModel, est: &CameraModel, z_mm: f64) -> f64 {
    let (w, h) = (f64::from(truth.width) - 1.0, f64::from(truth.height) - 1.0);
    let tilts = [(0.0, 0.0), (25.0, 0.0), (-25.0, 0.0), (0.0, 25.0), (0.0, -25.0)];
    let mut worst = 0.0f64;
    for (ax, ay) in tilts {
        let rot = nalgebra::Rotation3::from_euler_angles(f64::to_radians(ax), f64::to_radians(ay), 0.0);
        let normal = rot * Vector3::z();
        let origin = Vector3::new(0.0, 0.0, z_mm);
        let mut pixels = Vec::new();
        let mut points = Vec::new();
        for a in 0..=32 {
            for b in 0..=32 {
                let (u, v) = (w * f64::from(a) / 32.0, h * f64::from(b) / 32.0);
                let ray = truth.ray(u, v).expect("truth ray");
                let t = (origin - ray.origin).dot(&normal) / ray.dir.dot(&normal);
                pixels.push(nalgebra::Vector2::new(u, v));
                points.push(ray.origin + ray.dir * t);
            }
        }
        // Gauss–Newton on a small pose correction (rotation vector, translation) from the identity.
        let mut x = nalgebra::Vector6::<f64>::zeros();
        let residuals = |x: &nalgebra::Vector6<f64>| -> nalgebra::DVector<f64> {
            let pose = Pose::from_rotation_vector(Vector3::new(x[0], x[1], x[2]), Vector3::new(x[3], x[4], x[5]));
            let mut r = nalgebra::DVector::zeros(2 * points.len());
            for (k, (q, p)) in points.iter().zip(&pixels).enumerate() {
                let e = est.project(&pose.transform_point(q)).expect("estimate projects") - p;
                r[2 * k] = e.x;
                r[2 * k + 1] = e.y;
            }
            r
        };
        for _ in 0..10 {
            let r0 = residuals(&x);
            let mut jac = nalgebra::DMatrix::zeros(r0.len(), 6);
            for j in 0..6 {
                let step = if j < 3 { 1e-7 } else { 1e-5 };
                let mut xj = x;
                xj[j] += step;
                jac.set_column(j, &((residuals(&xj) - &r0) / step));
            }
            let dx = (jac.transpose() * &jac).lu().solve(&(-(jac.transpose() * &r0))).expect("pose normal equations");
            x += &dx;
            if dx.norm() < 1e-12 {
                break;
            }
        }
        let r = residuals(&x);
        for k in 0..points.len() {
            worst = worst.max(r[2 * k].hypot(r[2 * k + 1]));
        }
    }
    worst
}

/// Prints an estimated device against its truth: focal lengths (% error),
/// principal point (px error), distortion.
fn print_intrinsics(device: &str, est: &CameraModel, truth: &CameraModel) {
    println!(
        "{device}: fx {:.3} ({:+.4} %), fy {:.3} ({:+.4} %), cx {:.3} ({:+.3} px), cy {:.3} ({:+.3} px), dist {:?}",
        est.fx,
        100.0 * (est.fx / truth.fx - 1.0),
        est.fy,
        100.0 * (est.fy / truth.fy - 1.0),
        est.cx,
        est.cx - truth.cx,
        est.cy,
        est.cy - truth.cy,
        est.distortion.to_array()
    );
}

fn rel(a: f64, b: f64) -> f64 {
    (a - b).abs() / b.abs()
}

#[test]
fn ten_virtual_poses_calibrate_to_the_truth() {
    let (camera, projector, pfc) = calib_rig_models();
    let spec = BoardSpec::default();
    let codec = GrayCode::new(projector.width, projector.height).unwrap();
    let seed = std::env::var("LUMETRIC_POSE_SEED").ok().and_then(|v| v.parse().ok()).unwrap_or(2024);
    let poses = coverage_poses(&spec, &camera, &projector, &pfc, 10, seed);
    assert_eq!(poses.len(), 10);
    let t0 = std::time::Instant::now();
    let rendered: Vec<_> = poses
        .par_iter()
        .enumerate()
        .map(|(i, pose)| {
            let opts = SimOptions { seed: 0x5EED + 17 * i as u64, ..SimOptions::default() };
            let cap = render_board_view(&spec, &camera, &projector, &pfc, pose, &codec, &opts).unwrap();
            let corr = codec.decode(&cap.frames, &cap.kinds).unwrap();
            (ProCamView { name: format!("pose_{i}"), white: cap.white.clone(), corr }, cap)
        })
        .collect();
    println!("rendered and decoded 10 views in {:.1} s", t0.elapsed().as_secs_f64());
    let views: Vec<ProCamView> = rendered.iter().map(|(v, _)| v.clone()).collect();
    let opts = StereoOptions {
        camera: CameraCalibOptions { fix_k3: true, ..CameraCalibOptions::default() },
        projector: CameraCalibOptions { fix_k3: true, ..CameraCalibOptions::default() },
        ..StereoOptions::default()
    };
    let t1 = std::time::Instant::now();
    let board = Board { inner: spec.inner, square_mm: spec.square_mm, partial: Some(12), charuco: None };
    let pc = calibrate_procam_with(
        &views,
        &[],
        &board,
        (projector.width, projector.height),
        &ProjectorCornerOptions::default(),
        &opts,
    )
    .unwrap();
    println!("calibrated in {:.2} s", t1.elapsed().as_secs_f64());
    let cal = &pc.calibration;

    // Detected corners against the truth: the corner noise the RMS must
    // reflect. Boards seen in part are matched to the truth by their labels.
    let (mut ss, mut n, mut pss, mut pn) = (0.0, 0usize, 0.0, 0usize);
    let mut est_poses = Vec::new();
    let mut reach = [f64::INFINITY; 4];
    let (w, h) = (f64::from(camera.width) - 1.0, f64::from(camera.height) - 1.0);
    let mut partial_views = 0;
    for (i, (_, cap)) in rendered.iter().enumerate() {
        let got = pc.corners[i].len();
        // `coverage_poses` keeps ≥ 24 inner corners 15 px inside the image; the
        // detector may lose a few at the border, the calibration takes ≥ 12.
        assert!(got >= 12, "view {i}: {got} corners");
        if i < 2 {
            assert_eq!(got, 63, "centre view {i}: all corners");
        }
        partial_views += usize::from(got < 63);
        let (pose, index) = in_truth_frame(
            &cal.camera_from_board[i],
            &pc.corners[i],
            &pc.labels[i],
            &cap.truth_corners_camera,
            spec.inner.0,
            spec.square_mm,
        );
        est_poses.push(pose);
        for (k, d) in pc.corners[i].iter().enumerate() {
            let t = cap.truth_corners_camera[index[k]];
            ss += (d[0] - t[0]).powi(2) + (d[1] - t[1]).powi(2);
            n += 1;
            for (r, (tu, tv)) in reach.iter_mut().zip([(0.0, 0.0), (w, 0.0), (0.0, h), (w, h)]) {
                *r = r.min((t[0] - tu).hypot(t[1] - tv));
            }
            if let Some(d) = pc.projector_corners[i][k] {
                let t = cap.truth_corners_projector[index[k]];
                pss += (d[0] - t[0]).powi(2) + (d[1] - t[1]).powi(2);
                pn += 1;
            }
        }
    }
    let corner_err = (ss / n as f64).sqrt();
    let proj_corner_err = (pss / pn as f64).sqrt();
    println!(
        "{n} camera corners ({partial_views} views show the board in part); nearest to each image corner: \
         {:.0}, {:.0}, {:.0}, {:.0} px",
        reach[0], reach[1], reach[2], reach[3]
    );
    assert!(partial_views >= 3, "only {partial_views} views run off the image");
    assert!(pn as f64 >= 0.95 * n as f64, "projector corners mapped: {pn} of {n}");

    let c = &cal.camera;
    let p = &cal.projector;
    print_intrinsics("camera", c, &camera);
    print_intrinsics("projector", p, &projector);
    let all_cam: Vec<[f64; 2]> = rendered.iter().flat_map(|(_, cap)| cap.truth_corners_camera.clone()).collect();
    let all_proj: Vec<[f64; 2]> = rendered.iter().flat_map(|(_, cap)| cap.truth_corners_projector.clone()).collect();
    let se = &cal.camera_std_errors;
    println!(
        "camera std errors: fx {:.3}, fy {:.3}, cx {:.3}, cy {:.3} px, k1 {:.2e}, k2 {:.2e}",
        se.fx, se.fy, se.cx, se.cy, se.k1, se.k2
    );
    let best_pose = best_pose_reprojection(&camera, c, 600.0);
    println!("truth vs estimate reprojection over the whole image, best pose per test plane: max {best_pose:.4} px");
    let map_full = max_mapping_error(&camera, c, None);
    let map_covered = max_mapping_error(&camera, c, Some((&all_cam, 30.0)));
    let proj_full = max_mapping_error(&projector, p, None);
    let proj_covered = max_mapping_error(&projector, p, Some((&all_proj, 30.0)));
    println!(
        "same-ray mapping error, max: camera {map_covered:.4} px where the boards were (within 30 px of a corner), \
         {map_full:.4} px over the whole image (extrapolated); projector {proj_covered:.4} px / {proj_full:.4} px"
    );
    // Reprojection of the truth vs the estimate: points on a dense grid over
    // each board's printed area (margin included), projected by the true
    // camera at the true pose and by the estimated camera at the estimated
    // pose. Unlike the same-ray figure, the poses absorb what they can (a
    // principal-point offset is a small rotation of the view), as in use.
    let reproj_max = |[x0, y0, x1, y1]: [f64; 4]| {
        let mut worst = 0.0f64;
        for (i, (_, cap)) in rendered.iter().enumerate() {
            for a in 0..=40 {
                for b in 0..=40 {
                    let x = x0 + (x1 - x0) * f64::from(a) / 40.0;
                    let y = y0 + (y1 - y0) * f64::from(b) / 40.0;
                    let q = Vector3::new(x, y, 0.0);
                    let t = camera.project(&cap.camera_from_board.transform_point(&q)).expect("truth projects");
                    let e = c.project(&est_poses[i].transform_point(&q)).expect("estimate projects");
                    worst = worst.max((t - e).norm());
                }
            }
        }
        worst
    };
    // The same over the whole image: each view's board plane extended to fill
    // the image, a 64×64 grid of pixels cast onto it by the true camera and
    // reprojected by the estimated camera at the estimated pose.
    let truth_poses: Vec<Pose> = rendered.iter().map(|(_, cap)| cap.camera_from_board).collect();
    let reproj_image = reprojection_over_image(&camera, c, &truth_poses, &est_poses);
    println!(
        "reprojection truth vs estimate, each board plane extended over the whole image: max {reproj_image:.4} px"
    );
    let s_mm = spec.square_mm;
    let inner_area = [0.0, 0.0, (spec.inner.0 - 1) as f64 * s_mm, (spec.inner.1 - 1) as f64 * s_mm];
    let reproj_inner = reproj_max(inner_area);
    let reproj_printed = reproj_max(spec.extent());
    println!(
        "reprojection truth vs estimate, max over the ten boards: {reproj_inner:.4} px inside the inner corners, \
         {reproj_printed:.4} px over the printed area with its margin"
    );
    assert!(reproj_inner < 0.1, "reprojection truth vs estimate {reproj_inner} px inside the corners");
    assert!(reproj_printed < 0.2, "reprojection truth vs estimate {reproj_printed} px over the printed boards");
    let rig = to_rig(cal);
    let truth_baseline = pfc.inverse().translation.norm();
    let baseline = rig.baseline_mm();
    let rot_err = cal.projector_from_camera.compose(&pfc.inverse()).rotation_angle().to_degrees();
    println!(
        "baseline {baseline:.3} mm (truth {truth_baseline:.3}, {:+.4} %), rotation error {rot_err:.4}°",
        100.0 * (baseline / truth_baseline - 1.0)
    );
    println!(
        "RMS: camera {:.4} px, projector {:.4} px, stereo {:.4} px; detected camera corners vs truth {corner_err:.4} px \
         RMS, projector corners vs truth {proj_corner_err:.4} px RMS",
        cal.camera_rms_px, cal.projector_rms_px, cal.stereo_rms_px
    );

    assert!(rel(c.fx, camera.fx) < 0.002 && rel(c.fy, camera.fy) < 0.002, "camera focal lengths");
    assert!((c.cx - camera.cx).abs() < 1.0 && (c.cy - camera.cy).abs() < 1.0, "camera principal point");
    // The issue's "distortion reproduced: reprojection of truth vs estimate
    // within 0.1 px over the image", measured with a best-fitting pose per
    // test plane over the whole image (see `best_pose_reprojection`): the
    // boards run off the image, so the distortion is measured out to the
    // image's corners, not extrapolated.
    assert!(best_pose < 0.1, "truth vs estimate over the whole image {best_pose} px");
    // The same ray through both models counts the principal-point offset in
    // full (it is not absorbed by a pose); beyond that offset the mappings
    // must agree as closely as the reprojections do.
    let offset = (c.cx - camera.cx).hypot(c.cy - camera.cy);
    assert!(map_full < offset + 0.3, "same-ray error {map_full} px, principal-point offset {offset} px");
    let p_offset = (p.cx - projector.cx).hypot(p.cy - projector.cy);
    assert!(proj_covered < p_offset + 0.3, "projector same-ray {proj_covered} px, offset {p_offset} px");
    assert!(rel(p.fx, projector.fx) < 0.005 && rel(p.fy, projector.fy) < 0.005, "projector focal lengths");
    assert!(rel(baseline, truth_baseline) < 0.005, "baseline");
    assert!(rot_err < 0.1, "rotation error {rot_err}°");
    let ratio = cal.camera_rms_px / corner_err;
    assert!((1.0 / 1.5..=1.5).contains(&ratio), "camera RMS / corner noise = {ratio}");
    let pratio = cal.projector_rms_px / proj_corner_err;
    println!("RMS / corner error: camera {ratio:.3}, projector {pratio:.3}");

    // One board triangulated with the estimated rig, against its true plane.
    let (view, cap) = &rendered[0];
    let fit = board_plane_fit(&view.corr, &rig, &pc.corners[0], spec.inner).unwrap();
    let rms = fit.rms_mm.expect("a plane");
    let normal = cap.camera_from_board.transform_vector(&Vector3::z());
    let origin = cap.camera_from_board.translation;
    let to_truth = (fit.points.iter().map(|q| (Vector3::from(*q) - origin).dot(&normal).powi(2)).sum::<f64>()
        / fit.points.len() as f64)
        .sqrt();
    println!(
        "board 0: {} points, plane RMS {rms:.4} mm, RMS distance to the true plane {to_truth:.4} mm",
        fit.points.len()
    );
    // Gray code only: whole projector pixels bound the plane RMS. One
    // projector pixel at distance z is a depth step of z²/(fx_p·B) over the
    // baseline B (1.5 mm at 600 mm here), √12 smaller in RMS if uniform; the
    // estimated rig must add little on top of it.
    let z = cap.camera_from_board.transform_point(&Vector3::new(spec.center()[0], spec.center()[1], 0.0)).z;
    let quant = z * z / (projector.fx * truth_baseline) / 12f64.sqrt();
    println!("board 0 at {z:.0} mm: Gray-code quantisation alone {quant:.3} mm RMS");
    assert!(fit.points.len() > 5_000, "points {}", fit.points.len());
    assert!(rms < 1.5 * quant, "plane RMS {rms} mm, quantisation {quant} mm");
    assert!(
        to_truth < 1.5 * quant && to_truth < 1.2 * rms,
        "distance to the true plane {to_truth} mm, plane RMS {rms}"
    );
}

/// Reprojection of truth vs estimate over the whole image: each board plane
/// (true pose `truth[i]`) extended to fill the image, a 64×64 grid of pixels
/// cast onto it by the true camera and reprojected by the estimated camera
/// at the estimated pose `est[i]`; the largest distance, px.
fn reprojection_over_image(camera: &CameraModel, est_camera: &CameraModel, truth: &[Pose], est: &[Pose]) -> f64 {
    let mut worst = 0.0f64;
    for (t, e) in truth.iter().zip(est) {
        let board_from_camera = t.inverse();
        for a in 0..=64 {
            for b in 0..=64 {
                let u = f64::from(camera.width - 1) * f64::from(a) / 64.0;
                let v = f64::from(camera.height - 1) * f64::from(b) / 64.0;
                let ray = camera.ray(u, v).expect("truth ray");
                let o = board_from_camera.transform_point(&ray.origin);
                let d = board_from_camera.transform_vector(&ray.dir);
                if d.z.abs() < 1e-9 {
                    continue;
                }
                let q = o + d * (-o.z / d.z);
                let p = est_camera.project(&e.transform_point(&q)).expect("estimate projects");
                worst = worst.max((p - nalgebra::Vector2::new(u, v)).norm());
            }
        }
    }
    worst
}

/// The other way to reach the image's corners, for a detector or a board that
/// must be seen whole: ten projector-lit poses with the **complete** board in
/// view (`board_poses`) plus eight camera-only views (complete boards toward
/// the image's four corners and four edges, lit by ambient light). The
/// camera's distortion over the whole image must get better with them.
#[test]
fn camera_only_views_fix_the_distortion_over_the_image() {
    let (camera, projector, pfc) = calib_rig_models();
    let spec = BoardSpec::default();
    let codec = GrayCode::new(projector.width, projector.height).unwrap();
    let poses = board_poses(10, 2024);
    let n_extra = 8;
    let extra = camera_only_poses(&spec, &camera, n_extra, 77);
    assert_eq!((poses.len(), extra.len()), (10, n_extra));
    let t0 = std::time::Instant::now();
    let rendered: Vec<_> = poses
        .par_iter()
        .enumerate()
        .map(|(i, pose)| {
            let opts = SimOptions { seed: 0x5EED + 17 * i as u64, ..SimOptions::default() };
            let cap = render_board_view(&spec, &camera, &projector, &pfc, pose, &codec, &opts).unwrap();
            let corr = codec.decode(&cap.frames, &cap.kinds).unwrap();
            (ProCamView { name: format!("pose_{i}"), white: cap.white.clone(), corr }, cap)
        })
        .collect();
    let camera_only: Vec<(String, lumetric::frames::Frame)> = extra
        .par_iter()
        .enumerate()
        .map(|(k, pose)| {
            let opts = SimOptions { seed: 0xCA4 + 31 * k as u64, ambient: 1.0, ..SimOptions::default() };
            (format!("camera_{k}"), render_camera_view(&spec, &camera, pose, &opts).unwrap())
        })
        .collect();
    println!("rendered 10 projector views and {n_extra} camera-only views in {:.1} s", t0.elapsed().as_secs_f64());
    let views: Vec<ProCamView> = rendered.iter().map(|(v, _)| v.clone()).collect();
    let opts = StereoOptions {
        camera: CameraCalibOptions { fix_k3: true, ..CameraCalibOptions::default() },
        projector: CameraCalibOptions { fix_k3: true, ..CameraCalibOptions::default() },
        ..StereoOptions::default()
    };
    let t1 = std::time::Instant::now();
    let pc = calibrate_procam_with(
        &views,
        &camera_only,
        &Board::complete(spec.inner, spec.square_mm),
        (projector.width, projector.height),
        &ProjectorCornerOptions::default(),
        &opts,
    )
    .unwrap();
    println!("calibrated in {:.2} s", t1.elapsed().as_secs_f64());
    let cal = &pc.calibration;
    assert_eq!(pc.corners.len(), 10 + n_extra);

    // Detected camera corners against the truth, over all 18 views.
    let truth_poses: Vec<Pose> = poses.iter().chain(&extra).copied().collect();
    let (mut ss, mut n) = (0.0, 0usize);
    let mut reach = [f64::INFINITY; 4];
    let (w, h) = (f64::from(camera.width) - 1.0, f64::from(camera.height) - 1.0);
    for (i, t) in truth_poses.iter().enumerate() {
        let truth = camera_truth_corners(&spec, &camera, t);
        assert_eq!(pc.corners[i].len(), 63, "view {i}: all corners");
        for (d, t) in pc.corners[i].iter().zip(&truth) {
            ss += (d[0] - t[0]).powi(2) + (d[1] - t[1]).powi(2);
            n += 1;
            for (r, (tu, tv)) in reach.iter_mut().zip([(0.0, 0.0), (w, 0.0), (0.0, h), (w, h)]) {
                *r = r.min((t[0] - tu).hypot(t[1] - tv));
            }
        }
    }
    let corner_err = (ss / n as f64).sqrt();
    println!(
        "nearest detected corner to each image corner: {:.0}, {:.0}, {:.0}, {:.0} px",
        reach[0], reach[1], reach[2], reach[3]
    );
    let c = &cal.camera;
    let p = &cal.projector;
    print_intrinsics("camera", c, &camera);
    print_intrinsics("projector", p, &projector);
    let map_full = max_mapping_error(&camera, c, None);
    println!("same-ray mapping error, camera, max over the whole image: {map_full:.4} px");
    let without = calibrate_procam_with(
        &views,
        &[],
        &Board::complete(spec.inner, spec.square_mm),
        (projector.width, projector.height),
        &ProjectorCornerOptions::default(),
        &opts,
    )
    .unwrap();
    let best_with = best_pose_reprojection(&camera, c, 600.0);
    let best_without = best_pose_reprojection(&camera, &without.calibration.camera, 600.0);
    println!(
        "truth vs estimate reprojection over the whole image, best pose per test plane: {best_without:.4} px from the \
         10 projector views, {best_with:.4} px with the {n_extra} camera-only views"
    );
    let reproj_projector_boards = reprojection_over_image(&camera, c, &poses, &cal.camera_from_board[..10]);
    let reproj_camera_boards = reprojection_over_image(&camera, c, &extra, &cal.camera_from_board[10..]);
    println!(
        "reprojection truth vs estimate, each board plane extended over the whole image: max {reproj_projector_boards:.4} \
         px over the 10 projector boards, {reproj_camera_boards:.4} px over the 8 camera-only boards"
    );
    // Where the boards were: a 40×40 grid inside each board's inner corners,
    // true camera at the true pose vs estimated camera at the estimated pose.
    let s_mm = spec.square_mm;
    let (bx, by) = ((spec.inner.0 - 1) as f64 * s_mm, (spec.inner.1 - 1) as f64 * s_mm);
    let mut reproj_boards = 0.0f64;
    for (t, e) in truth_poses.iter().zip(&cal.camera_from_board) {
        for a in 0..=40 {
            for b in 0..=40 {
                let q = Vector3::new(bx * f64::from(a) / 40.0, by * f64::from(b) / 40.0, 0.0);
                let pt = camera.project(&t.transform_point(&q)).expect("truth projects");
                let pe = c.project(&e.transform_point(&q)).expect("estimate projects");
                reproj_boards = reproj_boards.max((pt - pe).norm());
            }
        }
    }
    println!(
        "reprojection truth vs estimate inside the inner corners of all {} boards: max {reproj_boards:.4} px",
        truth_poses.len()
    );
    let rig = to_rig(cal);
    let truth_baseline = pfc.inverse().translation.norm();
    let baseline = rig.baseline_mm();
    let rot_err = cal.projector_from_camera.compose(&pfc.inverse()).rotation_angle().to_degrees();
    println!(
        "baseline {baseline:.3} mm (truth {truth_baseline:.3}, {:+.4} %), rotation error {rot_err:.4}°",
        100.0 * (baseline / truth_baseline - 1.0)
    );
    println!(
        "RMS: camera {:.4} px, projector {:.4} px, stereo {:.4} px; detected camera corners vs truth {corner_err:.4} px \
         RMS; camera-only views' camera RMS {:?}",
        cal.camera_rms_px,
        cal.projector_rms_px,
        cal.stereo_rms_px,
        cal.per_view_camera_rms_px[10..].iter().map(|e| (e * 1e4).round() / 1e4).collect::<Vec<_>>()
    );
    assert!(cal.per_view_projector_rms_px[10..].iter().all(|e| e.is_nan()));
    assert!(cal.outlier_views.is_empty(), "outliers {:?}", cal.outlier_views);
    // The board's inner corners sit two squares (~100 px at these distances)
    // inside its printed edge, which stays 10 px inside the image.
    assert!(reach.iter().all(|&r| r < 250.0), "the camera-only boards reach the image corners: {reach:?}");
    assert!(rel(c.fx, camera.fx) < 0.002 && rel(c.fy, camera.fy) < 0.002, "camera focal lengths");
    // Complete boards only, in a long lens's narrow field: the principal
    // point is the weakest parameter. It must meet the 1 px and
    // agree with the truth within its own reported uncertainty.
    let se = &cal.camera_std_errors;
    println!("camera std errors: cx {:.3}, cy {:.3} px", se.cx, se.cy);
    let (dcx, dcy) = ((c.cx - camera.cx).abs(), (c.cy - camera.cy).abs());
    assert!(dcx < 1.0 && dcy < 1.0, "camera principal point {dcx}, {dcy} px");
    assert!(dcx < 4.0 * se.cx && dcy < 4.0 * se.cy, "camera principal point against its std errors");
    assert!(rel(p.fx, projector.fx) < 0.005 && rel(p.fy, projector.fy) < 0.005, "projector focal lengths");
    assert!(rel(baseline, truth_baseline) < 0.005, "baseline");
    assert!(rot_err < 0.1, "rotation error {rot_err}°");
    let ratio = cal.camera_rms_px / corner_err;
    assert!((1.0 / 1.5..=1.5).contains(&ratio), "camera RMS / corner noise = {ratio}");
    // Camera-only views measure the distortion where complete projector-lit
    // boards did not reach: over the whole image the estimate must get
    // better with them.
    assert!(best_with < best_without, "camera-only views: {best_with} px, without {best_without} px");
    assert!(best_with < 0.1, "whole image, best pose: {best_with} px");
    assert!(reproj_boards < 0.1, "truth vs estimate inside the boards {reproj_boards} px");
    let offset = (c.cx - camera.cx).hypot(c.cy - camera.cy);
    assert!(map_full < offset + 0.3, "same-ray error {map_full} px, principal-point offset {offset} px");
}
