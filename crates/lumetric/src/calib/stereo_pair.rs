//! Two-camera calibration: the same maths as the camera–projector stereo.
//!
//! A camera pair is calibrated exactly as a camera and a projector are
//! ([`super::stereo::calibrate_stereo`]): camera 2 takes the projector's
//! place, its board corners found in its own image instead of decoded from
//! the Gray code. Each device is calibrated on its own (Zhang +
//! Levenberg–Marquardt), `camera2_from_camera1` starts from the robust mean of
//! the per-view relative poses, and a joint refinement over both intrinsics,
//! the pose and every board pose follows. The RMS is reported as
//! `cv2.stereoCalibrate` reports it (see [`super::stereo`]).
//!
//! A view seen by camera 1 only (an empty camera-2 view) calibrates camera 1
//! and joins the joint refinement with camera-1 residuals only.
//!
//! Errors name the camera whose calibration failed (`camera1: …`, `camera2: …`).

use super::camera::{BoardView, CalibrationError};
use super::stereo::{calibrate_stereo, StereoCalibration, StereoOptions};
use crate::geom::camera::Pose;
use std::path::{Path, PathBuf};

/// Why a camera pair could not be calibrated.
#[derive(Debug, thiserror::Error)]
pub enum StereoPairError {
    /// The view lists differ in length.
    #[error("{camera1} camera1 views and {camera2} camera2 views, expected one camera2 view per camera1 view")]
    ViewCounts {
        /// Camera-1 views.
        camera1: usize,
        /// Camera-2 views.
        camera2: usize,
    },
    /// Camera 1's calibration (alone or joint) failed.
    #[error("camera1: {0}")]
    Camera1(CalibrationError),
    /// Camera 2's own calibration failed (indices are those of the full view list).
    #[error("camera2: {0}")]
    Camera2(CalibrationError),
}

/// Calibrates two cameras and `camera2_from_camera1` from views of one board:
/// `views1[i]` and `views2[i]` are the same board pose (object points in mm,
/// image points in each camera's px); an empty `views2[i]` is a camera-1-only view.
///
/// The result is a [`StereoCalibration`] whose `camera` is camera 1 and whose
/// `projector` fields are camera 2 (`projector_from_camera` is `camera2_from_camera1`).
///
/// # Errors
/// View lists of different lengths, fewer than three views with camera-2
/// corners, or any error of either camera's calibration or of the joint refinement.
pub fn calibrate_camera_pair(
    views1: &[BoardView],
    views2: &[BoardView],
    size1: (u32, u32),
    size2: (u32, u32),
    opts: &StereoOptions,
) -> Result<StereoCalibration, StereoPairError> {
    if views1.len() != views2.len() {
        return Err(StereoPairError::ViewCounts { camera1: views1.len(), camera2: views2.len() });
    }
    calibrate_stereo(views1, views2, size1, size2, opts).map_err(|e| match e {
        CalibrationError::Projector(inner) => StereoPairError::Camera2(*inner),
        other => StereoPairError::Camera1(other),
    })
}

/// How far an estimated pose is from the true one: the angle of
/// `estimated · trueᵀ` (degrees) and the distance between the translations
/// (in the poses' length unit).
#[must_use]
pub fn pose_error(estimated: &Pose, truth: &Pose) -> (f64, f64) {
    let d = Pose::new(estimated.rotation * truth.rotation.transpose(), nalgebra::Vector3::zeros());
    (d.rotation_angle().to_degrees(), (estimated.translation - truth.translation).norm())
}

/// Board images of two cameras paired by file stem (the same name is the same board pose).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ImagePairs {
    /// Camera 1's images as (file stem, path), in name order: one view each.
    pub camera1: Vec<(String, PathBuf)>,
    /// Camera 2's image of each camera-1 view, `None` where camera 2 has none (camera 1 only).
    pub camera2: Vec<Option<PathBuf>>,
}

impl ImagePairs {
    /// Number of views both cameras saw.
    #[must_use]
    pub fn pairs(&self) -> usize {
        self.camera2.iter().filter(|p| p.is_some()).count()
    }
}

/// Why two folders of board images do not pair up.
#[derive(Debug, thiserror::Error)]
pub enum PairingError {
    /// A folder could not be listed.
    #[error(transparent)]
    List(#[from] crate::capture::load::CaptureError),
    /// Too many images.
    #[error(transparent)]
    Limit(#[from] crate::limits::LimitError),
    /// A path is not a folder (`what` names it, e.g. `--camera1`).
    #[error("{what} {}: not a folder, expected a folder of board images", dir.display())]
    NotAFolder {
        /// What names the folder (a flag or keyword).
        what: String,
        /// The folder.
        dir: PathBuf,
    },
    /// Two images of one folder share a file stem.
    #[error("{what} {}: {name} and {} have one name, expected one image per board pose", dir.display(), other.display())]
    SameStem {
        /// What names the folder.
        what: String,
        /// The folder.
        dir: PathBuf,
        /// The second image's file name.
        name: String,
        /// The first image of that stem.
        other: PathBuf,
    },
    /// Camera-2 images without a camera-1 image of the same stem.
    #[error("{what2} {}: {} has no image of the same name in {what1} {}, expected pairs named alike", dir2.display(), cut_list(orphans), dir1.display())]
    Orphans {
        /// What names camera 1's folder.
        what1: String,
        /// Camera 1's folder.
        dir1: PathBuf,
        /// What names camera 2's folder.
        what2: String,
        /// Camera 2's folder.
        dir2: PathBuf,
        /// The stems without a partner.
        orphans: Vec<String>,
    },
    /// Fewer pairs than a calibration needs.
    #[error("{what1} {} and {what2} {}: {pairs} image pairs named alike, expected at least {} board poses seen by both cameras", dir1.display(), dir2.display(), super::procam::MIN_VIEWS)]
    TooFewPairs {
        /// What names camera 1's folder.
        what1: String,
        /// Camera 1's folder.
        dir1: PathBuf,
        /// What names camera 2's folder.
        what2: String,
        /// Camera 2's folder.
        dir2: PathBuf,
        /// Pairs found.
        pairs: usize,
    },
}

/// Up to 5 names, then "and N more".
fn cut_list(names: &[String]) -> String {
    let mut s = names.iter().take(5).map(String::as_str).collect::<Vec<_>>().join(", ");
    if names.len() > 5 {
        s.push_str(&format!(" and {} more", names.len() - 5));
    }
    s
}

/// The images of a folder keyed by file stem, in name order; `what` names it in errors.
fn images_by_stem(dir: &Path, what: &str) -> Result<Vec<(String, PathBuf)>, PairingError> {
    if !dir.is_dir() {
        return Err(PairingError::NotAFolder { what: what.to_string(), dir: dir.to_path_buf() });
    }
    let names = crate::capture::load::list_images(dir)?;
    crate::limits::check_count(&format!("{what} {}", dir.display()), names.len(), crate::limits::Limit::Views)?;
    let mut out: Vec<(String, PathBuf)> = Vec::with_capacity(names.len());
    for n in names {
        let stem = Path::new(&n).file_stem().map_or_else(|| n.clone(), |s| s.to_string_lossy().into_owned());
        if let Some((_, other)) = out.iter().find(|(s, _)| *s == stem) {
            return Err(PairingError::SameStem {
                what: what.to_string(),
                dir: dir.to_path_buf(),
                name: n,
                other: other.clone(),
            });
        }
        out.push((stem, dir.join(n)));
    }
    Ok(out)
}

/// Pairs the board images of camera 1's folder `dir1` and camera 2's `dir2` by file
/// stem, as `lumetric calibrate stereo` does: every camera-1 image is a view, its
/// camera-2 partner optional; a camera-2 image without a partner is refused, and at
/// least [`super::procam::MIN_VIEWS`] pairs are needed. `what1` / `what2` name the
/// folders in errors (e.g. `--camera1`).
///
/// # Errors
/// A path that is not a folder, too many images, two images of one stem in a folder,
/// camera-2 images without a partner, or too few pairs.
pub fn pair_images(dir1: &Path, what1: &str, dir2: &Path, what2: &str) -> Result<ImagePairs, PairingError> {
    let firsts = images_by_stem(dir1, what1)?;
    let seconds = images_by_stem(dir2, what2)?;
    let orphans: Vec<String> =
        seconds.iter().filter(|(s, _)| !firsts.iter().any(|(f, _)| f == s)).map(|(s, _)| s.clone()).collect();
    if !orphans.is_empty() {
        return Err(PairingError::Orphans {
            what1: what1.to_string(),
            dir1: dir1.to_path_buf(),
            what2: what2.to_string(),
            dir2: dir2.to_path_buf(),
            orphans,
        });
    }
    let camera2: Vec<Option<PathBuf>> =
        firsts.iter().map(|(s, _)| seconds.iter().find(|(t, _)| t == s).map(|(_, p)| p.clone())).collect();
    let pairs = ImagePairs { camera1: firsts, camera2 };
    if pairs.pairs() < super::procam::MIN_VIEWS {
        return Err(PairingError::TooFewPairs {
            what1: what1.to_string(),
            dir1: dir1.to_path_buf(),
            what2: what2.to_string(),
            dir2: dir2.to_path_buf(),
            pairs: pairs.pairs(),
        });
    }
    Ok(pairs)
}

/// A camera's intrinsics as the calibration reports hold them (px; distortion k1, k2, p1, p2, k3).
#[must_use]
pub fn intrinsics_json(c: &crate::geom::camera::CameraModel) -> serde_json::Value {
    serde_json::json!({
        "width": c.width, "height": c.height, "fx": c.fx, "fy": c.fy, "cx": c.cx, "cy": c.cy,
        "distortion_k1_k2_p1_p2_k3": c.distortion.to_array(),
    })
}

/// A pose as the calibration reports hold it: rotation row-major, translation and
/// baseline in `units`, rotation angle in degrees.
#[must_use]
pub fn pose_json(p: &Pose, units: &str) -> serde_json::Value {
    serde_json::json!({
        "rotation_row_major": p.rotation.transpose().as_slice(),
        "translation": p.translation.as_slice(),
        "units": units,
        "rotation_deg": p.rotation_angle().to_degrees(),
        "baseline": p.translation.norm(),
    })
}

/// The figures of a camera-pair calibration, as `lumetric calibrate stereo`'s report.json
/// holds them (RMS in px, lengths in `units`): `names` the views, `corners1` the corners
/// camera 1 found per view, `corners2` camera 2's (`None`: camera 1 only). The CLI adds
/// the board, `fix_k3`, the projector and `elapsed_s`.
#[must_use]
pub fn pair_report(
    cal: &StereoCalibration,
    names: &[&str],
    corners1: &[usize],
    corners2: &[Option<usize>],
    units: &str,
) -> serde_json::Value {
    serde_json::json!({
        "views": names,
        "paired": corners2.iter().map(Option::is_some).collect::<Vec<_>>(),
        "corners_per_view_camera1": corners1,
        "corners_per_view_camera2": corners2.iter().map(|c| c.unwrap_or(0)).collect::<Vec<_>>(),
        "camera1_rms_px": cal.camera_rms_px,
        "camera2_rms_px": cal.projector_rms_px,
        "stereo_rms_px": cal.stereo_rms_px,
        "per_view_camera1_rms_px": cal.per_view_camera_rms_px,
        "per_view_camera2_rms_px": cal.per_view_projector_rms_px,
        "separate_camera1_rms_px": cal.initial_camera.rms_px,
        "separate_camera2_rms_px": cal.initial_projector.rms_px,
        "outlier_views": cal.outlier_views.iter().filter_map(|&i| names.get(i)).collect::<Vec<_>>(),
        "camera1": intrinsics_json(&cal.camera),
        "camera2": intrinsics_json(&cal.projector),
        "camera2_from_camera1": pose_json(&cal.projector_from_camera, units),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geom::camera::CameraModel;
    use nalgebra::Vector3;

    fn views(cam: &CameraModel, poses: &[Pose]) -> Vec<BoardView> {
        let object: Vec<[f64; 2]> =
            (0..6).flat_map(|r| (0..8).map(move |c| [f64::from(c) * 25.0, f64::from(r) * 25.0])).collect();
        poses
            .iter()
            .map(|p| BoardView {
                object: object.clone(),
                image: object
                    .iter()
                    .map(|o| {
                        let q = cam.project(&p.transform_point(&Vector3::new(o[0], o[1], 0.0))).unwrap();
                        [q.x, q.y]
                    })
                    .collect(),
            })
            .collect()
    }

    /// Camera 2 (640×480) turned 0.3 rad away from camera 1 (800×600), 220 mm
    /// beside it, and the exact corners of six board poses in both:
    /// `(camera 2, camera2_from_camera1, camera-1 views, camera-2 views)`.
    fn turned_pair() -> (CameraModel, Pose, Vec<BoardView>, Vec<BoardView>) {
        let cam1 = CameraModel::pinhole(800, 600, 900.0);
        let mut cam2 = CameraModel::pinhole(640, 480, 760.0);
        cam2.cx = 322.0;
        let c21 = Pose::from_rotation_vector(Vector3::new(0.02, -0.3, 0.01), Vector3::new(-220.0, 4.0, 35.0));
        let poses: Vec<Pose> = (0..6)
            .map(|k| {
                let a = f64::from(k);
                Pose::from_rotation_vector(
                    Vector3::new(0.35 * (a * 1.3).sin(), 0.35 * (a * 0.7).cos(), 0.1 * a - 0.2),
                    Vector3::new(-80.0 + 8.0 * a, -60.0, 650.0 + 15.0 * a),
                )
            })
            .collect();
        let v1 = views(&cam1, &poses);
        let v2 = views(&cam2, &poses.iter().map(|p| c21.compose(p)).collect::<Vec<_>>());
        (cam2, c21, v1, v2)
    }

    #[test]
    fn pose_error_and_errors_name_the_camera() {
        let (_, c21, v1, v2) = turned_pair();
        // The full calibration on rendered views is tested end to end in
        // crates/lumetric-cli/tests/stereo_cli.rs (calibrate_stereo_recovers_the_virtual_pair).
        let (deg, dist) = pose_error(&c21, &c21);
        assert!(deg.abs() < 1e-4 && dist.abs() < 1e-12);
        let (deg, dist) = pose_error(
            &Pose::from_rotation_vector(Vector3::new(0.0, 0.01, 0.0), c21.translation),
            &Pose::from_rotation_vector(Vector3::zeros(), c21.translation + Vector3::new(3.0, 4.0, 0.0)),
        );
        assert!((deg - 0.01f64.to_degrees()).abs() < 1e-4 && (dist - 5.0).abs() < 1e-12);
        let e = calibrate_camera_pair(&v1, &v2[..2], (800, 600), (640, 480), &StereoOptions::default()).unwrap_err();
        assert_eq!(e.to_string(), "6 camera1 views and 2 camera2 views, expected one camera2 view per camera1 view");
        let mut few = v2.clone();
        for v in few.iter_mut().skip(2) {
            *v = BoardView { object: vec![], image: vec![] };
        }
        let e = calibrate_camera_pair(&v1, &few, (800, 600), (640, 480), &StereoOptions::default()).unwrap_err();
        assert_eq!(e.to_string(), "camera2: 2 views, expected at least 3");
    }

    #[test]
    fn a_pair_whose_second_camera_sees_the_board_beyond_its_image_calibrates_exactly() {
        let (cam2, c21, v1, v2) = turned_pair();
        // Camera 2 turned away: only 3 of its 288 exact corners fall inside its image.
        let inside = v2.iter().flat_map(|v| v.image.iter()).filter(|q| cam2.contains(q[0], q[1])).count();
        assert_eq!(inside, 3);
        // This used to hang: nalgebra's `Rotation3::from_matrix` iterated forever
        // on one of the composed poses (it has no iteration bound).
        let cal = calibrate_camera_pair(&v1, &v2, (800, 600), (640, 480), &StereoOptions::default()).unwrap();
        assert!(cal.stereo_rms_px < 1e-6, "rms {}", cal.stereo_rms_px);
        let (deg, dist) = pose_error(&cal.projector_from_camera, &c21);
        assert!(deg < 1e-4 && dist < 1e-6, "{deg}° {dist} mm");
    }
}
