//! Chessboard views on the virtual rig: the detector finds the true corners, the
//! Gray code gives the true projector corners, and the object points follow
//! the detector's order.

use lumetric::calib::chessboard::detect_chessboard;
use lumetric::codec::gray::GrayCode;
use lumetric::codec::{Codec, Correspondence, Status};
use lumetric::geom::camera::CameraModel;
use lumetric_sim::board::{board_poses, calib_rig_models, render_board_view, BoardSpec};
use lumetric_sim::SimOptions;
use nalgebra::{DMatrix, Matrix3, Vector3};

/// The homography `H` (DLT on normalised points) with `dst ~ H·src`.
fn homography(src: &[[f64; 2]], dst: &[[f64; 2]]) -> Matrix3<f64> {
    let norm = |p: &[[f64; 2]]| {
        let n = p.len() as f64;
        let (mx, my) = (p.iter().map(|q| q[0]).sum::<f64>() / n, p.iter().map(|q| q[1]).sum::<f64>() / n);
        let d = p.iter().map(|q| (q[0] - mx).hypot(q[1] - my)).sum::<f64>() / n;
        let s = std::f64::consts::SQRT_2 / d;
        Matrix3::new(s, 0.0, -s * mx, 0.0, s, -s * my, 0.0, 0.0, 1.0)
    };
    let (ts, td) = (norm(src), norm(dst));
    let mut a = DMatrix::<f64>::zeros(2 * src.len(), 9);
    for (i, (s, d)) in src.iter().zip(dst).enumerate() {
        let s = ts * Vector3::new(s[0], s[1], 1.0);
        let d = td * Vector3::new(d[0], d[1], 1.0);
        let (x, y, u, v) = (s.x / s.z, s.y / s.z, d.x / d.z, d.y / d.z);
        let r0 = [-x, -y, -1.0, 0.0, 0.0, 0.0, u * x, u * y, u];
        let r1 = [0.0, 0.0, 0.0, -x, -y, -1.0, v * x, v * y, v];
        for k in 0..9 {
            a[(2 * i, k)] = r0[k];
            a[(2 * i + 1, k)] = r1[k];
        }
    }
    // The null vector of A: the eigenvector of AᵀA with the smallest eigenvalue.
    let eig = (a.transpose() * &a).symmetric_eigen();
    let k = eig.eigenvalues.iter().enumerate().min_by(|x, y| x.1.total_cmp(y.1)).map(|x| x.0).unwrap();
    let h = eig.eigenvectors.column(k);
    let hn = Matrix3::new(h[0], h[1], h[2], h[3], h[4], h[5], h[6], h[7], h[8]);
    td.try_inverse().unwrap() * hn * ts
}

/// Undistorted pixel of a distorted one (same K, no distortion).
fn undistort(camera: &CameraModel, p: [f64; 2]) -> [f64; 2] {
    let n = camera.undistort_pixel(p[0], p[1]).unwrap();
    [camera.fx * n.x + camera.cx, camera.fy * n.y + camera.cy]
}

/// Projector coordinates at camera point `at` from a least-squares affine fit of the
/// valid decoded pixels within `radius` px: `x_p ≈ a + b·du + c·dv` per axis.
fn local_affine(corr: &Correspondence, at: [f64; 2], radius: i64) -> Option<[f64; 2]> {
    let (w, h) = corr.size();
    let (px, py) = (corr.proj_x.as_ref()?, corr.proj_y.as_ref()?);
    let (u0, v0) = (at[0].round() as i64, at[1].round() as i64);
    let mut rows = Vec::new();
    for v in (v0 - radius)..=(v0 + radius) {
        for u in (u0 - radius)..=(u0 + radius) {
            if u < 0 || v < 0 || u >= w as i64 || v >= h as i64 {
                continue;
            }
            let (ui, vi) = (u as usize, v as usize);
            if corr.status[(ui, vi)] != Status::Valid as u8 {
                continue;
            }
            rows.push((u as f64 - at[0], v as f64 - at[1], f64::from(px[(ui, vi)]), f64::from(py[(ui, vi)])));
        }
    }
    if rows.len() < 12 {
        return None;
    }
    let a = DMatrix::from_fn(rows.len(), 3, |i, k| [1.0, rows[i].0, rows[i].1][k]);
    let bx = DMatrix::from_fn(rows.len(), 1, |i, _| rows[i].2);
    let by = DMatrix::from_fn(rows.len(), 1, |i, _| rows[i].3);
    let ata = (a.transpose() * &a).try_inverse()?;
    let cx = &ata * (a.transpose() * bx);
    let cy = &ata * (a.transpose() * by);
    Some([cx[0], cy[0]])
}

#[test]
fn board_views_detect_and_decode_to_the_truth() {
    let spec = BoardSpec::default();
    let (camera, projector, projector_from_camera) = calib_rig_models();
    let codec = GrayCode::new(projector.width, projector.height).unwrap();
    let poses = board_poses(2, 11);
    assert_eq!(poses.len(), 2);
    let obj = spec.object_points();
    for (view, pose) in poses.iter().enumerate() {
        let opts = SimOptions { seed: 100 + view as u64, ..SimOptions::default() };
        let cap = render_board_view(&spec, &camera, &projector, &projector_from_camera, pose, &codec, &opts).unwrap();
        assert_eq!(cap.frames.len(), codec.frames().len());
        assert_eq!(cap.kinds, codec.frames());

        // 1. The detector finds every corner at its true position, in the same order.
        let found = detect_chessboard(&cap.white, spec.inner).unwrap();
        assert_eq!(found.len(), 63);
        let err: Vec<f64> =
            found.iter().zip(&cap.truth_corners_camera).map(|(f, t)| (f[0] - t[0]).hypot(f[1] - t[1])).collect();
        let mean = err.iter().sum::<f64>() / err.len() as f64;
        let max = err.iter().copied().fold(0.0, f64::max);
        println!("view {view}: detected corners vs truth: mean {mean:.4} px, max {max:.4} px");
        assert!(max < 0.15, "view {view}: corner error max {max:.3} px (mean {mean:.3})");

        // 2. The object points follow the detected order: one homography maps
        //    them onto the (undistorted) detected corners.
        let und: Vec<[f64; 2]> = found.iter().map(|&p| undistort(&camera, p)).collect();
        let hm = homography(&obj, &und);
        let rms = (obj
            .iter()
            .zip(&und)
            .map(|(o, d)| {
                let q = hm * Vector3::new(o[0], o[1], 1.0);
                (q.x / q.z - d[0]).powi(2) + (q.y / q.z - d[1]).powi(2)
            })
            .sum::<f64>()
            / obj.len() as f64)
            .sqrt();
        println!("view {view}: homography object points -> detected corners: RMS {rms:.4} px");
        assert!(rms < 0.2, "view {view}: homography RMS {rms:.3} px");

        // 3. The Gray code (both axes) decodes to the true projector corners.
        let corr = codec.decode(&cap.frames, &cap.kinds).unwrap();
        let mut perr = Vec::new();
        for (t_cam, t_proj) in cap.truth_corners_camera.iter().zip(&cap.truth_corners_projector) {
            let p = local_affine(&corr, *t_cam, 6).expect("valid decoded pixels around every corner");
            perr.push((p[0] - t_proj[0]).hypot(p[1] - t_proj[1]));
        }
        let pmean = perr.iter().sum::<f64>() / perr.len() as f64;
        let pmax = perr.iter().copied().fold(0.0, f64::max);
        println!("view {view}: decoded projector corners vs truth: mean {pmean:.4} px, max {pmax:.4} px");
        assert!(pmax < 1.0, "view {view}: projector corner error max {pmax:.3} px");
    }
}

#[test]
fn a_codec_for_another_projector_is_an_error() {
    let spec = BoardSpec::default();
    let (camera, projector, projector_from_camera) = calib_rig_models();
    let codec = GrayCode::new(800, 600).unwrap();
    let pose = board_poses(1, 1)[0];
    let err =
        render_board_view(&spec, &camera, &projector, &projector_from_camera, &pose, &codec, &SimOptions::default())
            .unwrap_err();
    assert!(err.to_string().contains("800x600"), "{err}");
    let bad = BoardSpec { square_mm: 0.0, ..spec };
    let codec = GrayCode::new(projector.width, projector.height).unwrap();
    let err =
        render_board_view(&bad, &camera, &projector, &projector_from_camera, &pose, &codec, &SimOptions::default())
            .unwrap_err();
    assert!(err.to_string().contains("square"), "{err}");
}
