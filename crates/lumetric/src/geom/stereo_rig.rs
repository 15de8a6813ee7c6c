//! A calibrated rig of two cameras (and optionally a projector), and its TOML file.
//!
//! Camera 1's frame is the world frame. Structured-light stereo needs only the
//! two cameras: the projector's code tells which pixels of the two cameras see
//! the same point, and the points are triangulated between the cameras. The
//! projector's model and pose are kept when the calibration has them.
//!
//! The TOML format (the device tables as in [`super::rig`], rotation row-major):
//!
//! ```toml
//! units = "mm"          # optional (default "mm"): the length unit of every translation
//! rms_px = 0.21         # optional: reprojection RMS of the calibration
//! comment = "bench"     # optional
//!
//! [camera1]
//! width = 1280
//! height = 1024
//! fx = 1800.0
//! fy = 1800.0
//! cx = 639.5
//! cy = 511.5
//!
//! [camera1.distortion]  # optional, as in rig.toml
//! k1 = -0.05
//!
//! [camera2]             # same keys as [camera1]
//! width = 1280
//! # ...
//!
//! [camera2_from_camera1]  # X_camera2 = rotation · X_camera1 + translation
//! rotation = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]
//! translation = [-250.0, 0.0, 0.0]
//!
//! [projector]             # optional, same keys as [camera1]
//! # ...
//! [projector_from_camera1]  # required with [projector]
//! # ...
//! ```
//!
//! Unknown keys are errors that name the key; syntax errors are
//! `FILE:LINE:COL: reason`; impossible values name `TABLE.FIELD`.

use std::path::Path;

use nalgebra::{Matrix3, Vector3};
use serde::{Deserialize, Serialize};

use super::camera::{CameraModel, Pose, Projection};
use super::opencv::num;
use super::rig::{
    check_device_toml, short, toml_float, Rig, RigError, RigMetadata, MIN_BASELINE_MM, ROTATION_TOLERANCE,
};
use crate::limits;

/// The projector of a two-camera rig.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StereoProjector {
    /// The projector, modelled as an inverse camera.
    pub model: CameraModel,
    /// Maps camera-1 points into the projector frame.
    pub projector_from_camera1: Pose,
}

/// Two calibrated cameras, optionally with the projector. Camera 1's frame is the world frame.
#[derive(Debug, Clone, PartialEq)]
pub struct StereoRig {
    /// Camera 1 (the reference: clouds and depth maps are in its frame and pixels).
    pub camera1: CameraModel,
    /// Camera 2.
    pub camera2: CameraModel,
    /// Maps camera-1 points into camera 2's frame.
    pub camera2_from_camera1: Pose,
    /// The projector, when calibrated.
    pub projector: Option<StereoProjector>,
    /// The length unit of the translations (and so of every triangulated point), e.g. `"mm"`.
    pub units: String,
}

#[derive(Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct StereoRigToml {
    #[serde(default, skip_serializing_if = "Option::is_none")]
    units: Option<String>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    rms_px: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    comment: Option<String>,
    camera1: CameraModel,
    camera2: CameraModel,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    projector: Option<CameraModel>,
    // Poses are written by hand (one rotation row per line).
    #[serde(skip_serializing)]
    camera2_from_camera1: Option<PoseToml>,
    #[serde(default, skip_serializing)]
    projector_from_camera1: Option<PoseToml>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct PoseToml {
    rotation: [[f64; 3]; 3],
    translation: [f64; 3],
}

impl PoseToml {
    fn pose(&self) -> Pose {
        Pose::new(Matrix3::from_fn(|i, j| self.rotation[i][j]), Vector3::from(self.translation))
    }
}

/// Checks the pose table `table` (`b_from_camera1`) of device `device`: a
/// finite rotation that is a rotation, a finite translation, a nonzero
/// baseline between two pinhole devices, and the device's optical axis less
/// than 90° from camera 1's.
fn check_pose(source: &str, table: &str, device: &str, p: &Pose, pinholes: bool, units: &str) -> Result<(), RigError> {
    let invalid =
        |field: String, message: String| RigError::Invalid { source_name: source.to_string(), field, message };
    let rot = format!("{table}.rotation");
    if let Some((i, v)) = p.rotation.transpose().iter().enumerate().find(|(_, v)| !v.is_finite()) {
        return Err(invalid(
            rot,
            format!("must hold finite numbers, got {v} in row {}, column {}", i / 3 + 1, i % 3 + 1),
        ));
    }
    let ortho = (p.rotation.transpose() * p.rotation - Matrix3::identity()).abs().max();
    let det = p.rotation.determinant();
    if !(ortho <= ROTATION_TOLERANCE && (det - 1.0).abs() <= ROTATION_TOLERANCE) {
        return Err(invalid(
            rot,
            format!(
                "is not a rotation: max |RᵀR − I| = {ortho:.3e}, det = {det:.9}, expected orthonormal with det +1 within {ROTATION_TOLERANCE:e}"
            ),
        ));
    }
    let t = p.translation;
    let t_text = format!("[{}, {}, {}] {units}", num(t.x), num(t.y), num(t.z));
    if !t.iter().all(|v| v.is_finite()) {
        return Err(invalid(format!("{table}.translation"), format!("must hold finite numbers, got {t_text}")));
    }
    if pinholes && t.norm() < MIN_BASELINE_MM {
        return Err(invalid(
            format!("{table}.translation"),
            format!(
                "is {t_text}: the {device} centre is at camera 1's (zero baseline), so no depth can be triangulated"
            ),
        ));
    }
    // The device's optical axis in camera 1's frame is the third row of R.
    let axis_z = p.rotation[(2, 2)];
    if axis_z <= 0.0 {
        let angle = axis_z.clamp(-1.0, 1.0).acos().to_degrees();
        return Err(invalid(
            rot,
            format!(
                "turns the {device}'s optical axis {angle:.1}° away from camera 1's, so it cannot see what camera 1 sees; expected less than 90° (is it the inverse, camera1_from_{device}?)"
            ),
        ));
    }
    Ok(())
}

impl StereoRig {
    /// Parses the TOML format read from `source` (a file name, used in every
    /// error) and validates it ([`StereoRig::validate`]).
    pub fn parse_toml(text: &str, source: &str) -> Result<(Self, RigMetadata), RigError> {
        limits::check(source, u64::try_from(text.len()).unwrap_or(u64::MAX), limits::Limit::TextBytes)?;
        let file: StereoRigToml = crate::io::text::parse_toml(Path::new(source), text)
            .map_err(|message| RigError::Toml { source_name: source.to_string(), message })?;
        let invalid = |field: &str, message: String| RigError::Invalid {
            source_name: source.to_string(),
            field: field.to_string(),
            message,
        };
        let missing = |table: &str| RigError::Toml {
            source_name: source.to_string(),
            message: format!("{source}: missing table [{table}]"),
        };
        let units = file.units.unwrap_or_else(|| "mm".into());
        if units.trim().is_empty() || units.chars().count() > 16 {
            return Err(invalid("units", format!("is \"{}\", expected a length unit such as \"mm\"", short(&units))));
        }
        // The unit the one-camera rig files take (geom::units), so both rig kinds agree.
        let length_unit = crate::geom::units::LengthUnit::parse(&units).map_err(|why| invalid("units", why))?;
        if let Some(rms) = file.rms_px {
            if !(rms.is_finite() && rms >= 0.0) {
                return Err(invalid("rms_px", format!("must be a number of pixels, 0 or more, got {rms}")));
            }
        }
        let c21 = file.camera2_from_camera1.ok_or_else(|| missing("camera2_from_camera1"))?.pose();
        let projector = match (file.projector, file.projector_from_camera1) {
            (Some(model), Some(p)) => Some(StereoProjector { model, projector_from_camera1: p.pose() }),
            (None, None) => None,
            (Some(_), None) => return Err(missing("projector_from_camera1")),
            (None, Some(_)) => {
                return Err(invalid(
                    "projector_from_camera1",
                    "is given without a [projector] table, expected both or neither".into(),
                ))
            }
        };
        let rig =
            StereoRig { camera1: file.camera1, camera2: file.camera2, camera2_from_camera1: c21, projector, units };
        rig.validate_in(source)?;
        Ok((rig, RigMetadata { rms_px: file.rms_px, comment: file.comment, units: length_unit }))
    }

    /// Reads a two-camera rig TOML file (size-checked through [`limits::read_text`]).
    pub fn load(path: &Path) -> Result<(Self, RigMetadata), RigError> {
        let text = limits::read_text(path)?;
        Self::parse_toml(&text, &path.display().to_string())
    }

    /// Checks that the rig is possible: each device as [`Rig::validate`] checks
    /// it, each pose a rigid transform with a nonzero baseline whose device
    /// looks the way camera 1 looks.
    pub fn validate(&self) -> Result<(), RigError> {
        self.validate_in("stereo rig")
    }

    fn validate_in(&self, source: &str) -> Result<(), RigError> {
        check_device_toml(source, "camera1", &self.camera1)?;
        check_device_toml(source, "camera2", &self.camera2)?;
        let pin = |c: &CameraModel| c.projection == Projection::Pinhole;
        let both = pin(&self.camera1) && pin(&self.camera2);
        check_pose(source, "camera2_from_camera1", "camera2", &self.camera2_from_camera1, both, &self.units)?;
        if let Some(p) = &self.projector {
            check_device_toml(source, "projector", &p.model)?;
            let both = pin(&self.camera1) && pin(&p.model);
            check_pose(source, "projector_from_camera1", "projector", &p.projector_from_camera1, both, &self.units)?;
        }
        Ok(())
    }

    /// Distance between the two camera centres, in [`StereoRig::units`].
    #[must_use]
    pub fn baseline(&self) -> f64 {
        self.camera2_from_camera1.translation.norm()
    }

    /// The two cameras as a [`Rig`] whose "projector" is camera 2: what the
    /// ray–ray functions of [`super::triangulate`] take.
    #[must_use]
    pub fn camera_pair(&self) -> Rig {
        Rig { camera: self.camera1, projector: self.camera2, projector_from_camera: self.camera2_from_camera1 }
    }

    /// Camera 1 and the projector as a camera–projector [`Rig`], when the projector is calibrated.
    #[must_use]
    pub fn projector_rig(&self) -> Option<Rig> {
        self.projector.map(|p| Rig {
            camera: self.camera1,
            projector: p.model,
            projector_from_camera: p.projector_from_camera1,
        })
    }

    /// Writes the TOML format with metadata.
    #[must_use]
    pub fn to_toml_string_with(&self, meta: &RigMetadata) -> String {
        let file = StereoRigToml {
            units: Some(self.units.clone()),
            rms_px: meta.rms_px,
            comment: meta.comment.clone(),
            camera1: self.camera1,
            camera2: self.camera2,
            projector: self.projector.map(|p| p.model),
            camera2_from_camera1: None,
            projector_from_camera1: None,
        };
        // Serialising plain numbers, strings and tables cannot fail.
        let body = toml::to_string(&file).unwrap_or_default();
        let mut out = format!(
            "# lumetric two-camera rig; camera 1's frame is the world frame, lengths in {}.\n{body}\n",
            self.units
        );
        let mut pose = |name: &str, p: &Pose| {
            let row = |i: usize| (0..3).map(|j| toml_float(p.rotation[(i, j)])).collect::<Vec<_>>().join(", ");
            let t = p.translation.iter().map(|&v| toml_float(v)).collect::<Vec<_>>().join(", ");
            out.push_str(&format!(
                "# X_{dev} = rotation * X_camera1 + translation (rotation row-major)\n[{name}]\nrotation = [\n    [{}],\n    [{}],\n    [{}],\n]\ntranslation = [{t}]\n",
                row(0),
                row(1),
                row(2),
                dev = name.trim_end_matches("_from_camera1"),
            ));
        };
        pose("camera2_from_camera1", &self.camera2_from_camera1);
        if let Some(p) = &self.projector {
            pose("projector_from_camera1", &p.projector_from_camera1);
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geom::camera::Distortion;

    fn sample() -> StereoRig {
        let mut camera1 = CameraModel::pinhole(640, 512, 900.25);
        camera1.distortion = Distortion { k1: -0.05, k2: 0.01, p1: 2e-4, p2: -1e-4, k3: 0.0 };
        let mut camera2 = CameraModel::pinhole(800, 600, 1000.5);
        camera2.cx = 401.3;
        let c21 = Pose::from_rotation_vector(Vector3::new(0.01, -0.25, 0.02), Vector3::new(-240.0, 3.0, 30.0));
        let p = Pose::from_rotation_vector(Vector3::new(0.0, -0.2, 0.0), Vector3::new(-180.0, 0.0, 0.0));
        StereoRig {
            camera1,
            camera2,
            camera2_from_camera1: c21,
            projector: Some(StereoProjector {
                model: CameraModel::pinhole(1024, 768, 1350.0),
                projector_from_camera1: p,
            }),
            units: "mm".into(),
        }
    }

    #[test]
    fn toml_round_trip_is_exact_with_and_without_projector() {
        let rig = sample();
        let meta = RigMetadata { rms_px: Some(0.25), comment: Some("bench".into()), ..RigMetadata::default() };
        let text = rig.to_toml_string_with(&meta);
        let (back, m) = StereoRig::parse_toml(&text, "rig2.toml").unwrap();
        assert_eq!(back, rig);
        assert_eq!(m, meta);
        let bare = StereoRig { projector: None, units: "squares".into(), ..rig };
        let (back, _) = StereoRig::parse_toml(&bare.to_toml_string_with(&RigMetadata::default()), "r.toml").unwrap();
        assert_eq!(back, bare);
        assert!(back.projector_rig().is_none());
        assert!((back.baseline() - bare.camera2_from_camera1.translation.norm()).abs() < 1e-12);
    }

    fn err(text: &str) -> String {
        StereoRig::parse_toml(text, "rig2.toml").unwrap_err().to_string()
    }

    #[test]
    fn errors_name_file_line_col_and_field() {
        let good = sample().to_toml_string_with(&RigMetadata::default());
        // A syntax error: FILE:LINE:COL.
        let e = err(&good.replacen("fx = 900.25", "fx = \"wide\"", 1));
        assert!(e.starts_with("rig2.toml:") && e.contains("invalid type"), "{e}");
        assert!(e.split(':').nth(1).and_then(|l| l.parse::<usize>().ok()).is_some(), "{e}");
        // An unknown key.
        let e = err(&good.replacen("[camera2]\n", "[camera2]\nfocal = 3\n", 1));
        assert!(e.contains("unknown field `focal`"), "{e}");
        // Impossible values name TABLE.FIELD.
        let e = err(&good.replacen("fx = 1000.5", "fx = -1000.5", 1));
        assert_eq!(e, "rig2.toml: camera2.fx must be a positive number (px), got -1000.5");
        let e = err(&good.replacen("fy = 900.25", "fy = nan", 1));
        assert_eq!(e, "rig2.toml: camera1.fy must be a positive number (px), got NaN");
        let e = err(&good.replacen("width = 1024", "width = 0", 1));
        assert!(e.starts_with("rig2.toml: projector.width x projector.height is 0x768"), "{e}");
        // Missing and contradictory tables.
        let cut = good.find("# X_camera2").unwrap();
        let e = err(&good[..cut]);
        assert_eq!(e, "rig2.toml: missing table [camera2_from_camera1]");
        let cut = good.find("# X_projector").unwrap();
        assert_eq!(err(&good[..cut]), "rig2.toml: missing table [projector_from_camera1]");
        let e = err(&good.replacen("units = \"mm\"", "units = \"\"", 1));
        assert_eq!(e, "rig2.toml: units is \"\", expected a length unit such as \"mm\"");
    }

    #[test]
    fn impossible_poses_are_refused_with_their_table() {
        let mut rig = sample();
        rig.camera2_from_camera1.translation = Vector3::zeros();
        let e = rig.validate().unwrap_err().to_string();
        assert!(
            e.starts_with("stereo rig: camera2_from_camera1.translation is [0, 0, 0] mm: the camera2 centre"),
            "{e}"
        );
        let mut rig = sample();
        rig.camera2_from_camera1.rotation[(0, 0)] = 2.0;
        let e = rig.validate().unwrap_err().to_string();
        assert!(e.contains("camera2_from_camera1.rotation is not a rotation"), "{e}");
        let mut rig = sample();
        rig.camera2_from_camera1.translation.y = f64::INFINITY;
        let e = rig.validate().unwrap_err().to_string();
        assert!(e.contains("camera2_from_camera1.translation must hold finite numbers"), "{e}");
        let mut rig = sample();
        if let Some(p) = rig.projector.as_mut() {
            p.projector_from_camera1.rotation = Matrix3::from_diagonal(&Vector3::new(-1.0, 1.0, -1.0));
        }
        let e = rig.validate().unwrap_err().to_string();
        assert!(e.contains("projector_from_camera1.rotation turns the projector's optical axis 180.0°"), "{e}");
        let mut rig = sample();
        if let Some(p) = rig.projector.as_mut() {
            p.projector_from_camera1.rotation[(1, 1)] = f64::NAN;
        }
        let e = rig.validate().unwrap_err().to_string();
        assert!(
            e.contains("projector_from_camera1.rotation must hold finite numbers, got NaN in row 2, column 2"),
            "{e}"
        );
    }

    #[test]
    fn camera_pair_maps_camera2_as_the_second_device() {
        let rig = sample();
        let pair = rig.camera_pair();
        assert_eq!(pair.projector, rig.camera2);
        assert_eq!(pair.projector_from_camera, rig.camera2_from_camera1);
        assert_eq!(rig.projector_rig().map(|r| r.projector.width), Some(1024));
    }
}
