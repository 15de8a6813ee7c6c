//! Two cameras and one projector on the virtual rig: structured-light stereo with ground truth.
//!
//! [`StereoVirtualRig`] is two [`VirtualRig`]s over one scene and one
//! projector: camera 1's frame is the scene's, camera 2 sees it from
//! `camera2_from_camera1` ([`VirtualRig::viewed_from`]). Each camera has its
//! own ground truth in its own frame (projector coordinates, depth, points)
//! and its own noise stream.
//!
//! [`demo_stereo_rig`] is the demo scene ([`crate::scenes::demo_scene`]) seen by
//! the demo camera and a second camera 250 mm to the right of it, beyond the
//! projector (which sits at 180 mm), turned to look at the scene.
//!
//! [`run_stereo_gray_scan`] scans with a Gray code, decodes both cameras,
//! matches and triangulates with the true calibration, and scores the cloud
//! with [`evaluate_stereo`] against camera 1's truth and against the error
//! that code quantisation alone causes (see [`StereoReport::quantization_rms_mm`]).

use lumetric::codec::gray::GrayCode;
use lumetric::codec::{Codec, Correspondence};
use lumetric::frames::FrameStack;
use lumetric::geom::camera::{CameraModel, Distortion, Pose};
use lumetric::geom::stereo_match::{self, CodeMaps, StereoMatchOptions};
use lumetric::geom::stereo_rig::{StereoProjector, StereoRig};
use lumetric::geom::triangulate::PointMap;
use lumetric::hw::HwError;
use lumetric::image::Image;
use nalgebra::Vector3;
use serde::Serialize;

use crate::rig::{SimOptions, VirtualRig};
use crate::scene::Scene;
use crate::scenes::{demo_projector_from_camera, demo_scene, look_at};
use crate::{GroundTruth, SimError};

/// Two simulated cameras and one projector looking at one scene.
#[derive(Debug, Clone)]
pub struct StereoVirtualRig {
    /// Camera 1 (its frame is the scene's) with the projector.
    pub camera1: VirtualRig,
    /// Camera 2 with the same projector and scene.
    pub camera2: VirtualRig,
    camera2_from_camera1: Pose,
}

impl StereoVirtualRig {
    /// Builds both rigs (one ray cast per pixel of each camera). Camera 2's noise
    /// stream is seeded apart from camera 1's (`options.seed` with its bits turned).
    pub fn new(
        scene: Scene,
        camera1: CameraModel,
        camera2: CameraModel,
        projector: CameraModel,
        projector_from_camera1: Pose,
        camera2_from_camera1: Pose,
        options: SimOptions,
    ) -> Result<Self, SimError> {
        let options2 = SimOptions { seed: !options.seed, ..options.clone() };
        let first = VirtualRig::new(scene.clone(), camera1, projector, projector_from_camera1, options)?;
        let second = VirtualRig::viewed_from(
            scene,
            camera2,
            projector,
            projector_from_camera1,
            camera2_from_camera1.inverse(),
            options2,
        )?;
        Ok(Self { camera1: first, camera2: second, camera2_from_camera1 })
    }

    /// Maps camera-1 points into camera 2's frame.
    #[must_use]
    pub fn camera2_from_camera1(&self) -> Pose {
        self.camera2_from_camera1
    }

    /// The true calibration: both cameras, their pose, the projector; in mm.
    #[must_use]
    pub fn true_rig(&self) -> StereoRig {
        StereoRig {
            camera1: *self.camera1.camera(),
            camera2: *self.camera2.camera(),
            camera2_from_camera1: self.camera2_from_camera1,
            projector: Some(StereoProjector {
                model: *self.camera1.projector(),
                projector_from_camera1: self.camera1.projector_from_camera(),
            }),
            units: "mm".into(),
        }
    }

    /// Projects every pattern and captures it with both cameras.
    pub fn scan(&mut self, patterns: &[Image<u8>]) -> Result<(FrameStack, FrameStack), HwError> {
        Ok((lumetric::hw::scan(&mut self.camera1, patterns)?, lumetric::hw::scan(&mut self.camera2, patterns)?))
    }
}

/// The second camera of the demo stereo rig: 1280×1024, f 1850 px, principal point
/// off centre, its own distortion; scaled by `scale`.
fn demo_camera2(scale: f64) -> CameraModel {
    let (w, h) = ((1280.0 * scale).round() as u32, (1024.0 * scale).round() as u32);
    let mut cam = CameraModel::pinhole(w, h, 1850.0 * scale);
    cam.fy = 1851.5 * scale;
    cam.cx += 6.0 * scale;
    cam.cy -= 4.0 * scale;
    cam.distortion = Distortion { k1: -0.08, k2: 0.05, p1: -1e-4, p2: 2e-4, k3: 0.0 };
    cam
}

/// `camera2_from_camera1` of the demo stereo rig: camera 2's centre at
/// (250, 0, 0) mm, aimed at (0, 0, 880).
#[must_use]
pub fn demo_camera2_from_camera1() -> Pose {
    look_at(Vector3::new(250.0, 0.0, 0.0), Vector3::new(0.0, 0.0, 880.0)).inverse()
}

/// The demo scene seen by two cameras, at `scale` of the full resolution (see
/// the module docs; `1.0`: 1280×1024 cameras and a 1024×768 projector).
pub fn demo_stereo_rig(scale: f64, options: SimOptions) -> Result<StereoVirtualRig, SimError> {
    if !(scale.is_finite() && scale > 0.0 && scale <= 1.0) {
        return Err(SimError::Option { field: "scale", value: scale, expected: "in (0, 1]" });
    }
    let mut camera1 =
        CameraModel::pinhole((1280.0 * scale).round() as u32, (1024.0 * scale).round() as u32, 1800.0 * scale);
    camera1.distortion = Distortion { k1: -0.05, k2: 0.0, p1: 2e-4, p2: -1e-4, k3: 0.0 };
    let projector =
        CameraModel::pinhole((1024.0 * scale).round() as u32, (768.0 * scale).round() as u32, 1350.0 * scale);
    StereoVirtualRig::new(
        demo_scene()?,
        camera1,
        demo_camera2(scale),
        projector,
        demo_projector_from_camera(),
        demo_camera2_from_camera1(),
        options,
    )
}

/// Scores of a two-camera scan against camera 1's ground truth, mm.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct StereoReport {
    /// Camera-1 pixels lit by the projector (ground truth).
    pub lit_pixels: usize,
    /// Camera-1 pixels decoded valid.
    pub valid_pixels: usize,
    /// Camera-1 pixels matched to camera 2.
    pub matched_pixels: usize,
    /// Scored points: triangulated, lit, and with a quantisation-only reference point.
    pub points: usize,
    /// RMS distance of the triangulated points to the true surface points, mm.
    pub rms_error_mm: f64,
    /// 99th percentile of that distance, mm.
    pub p99_error_mm: f64,
    /// The two-camera analogue of the Gray demo's quantisation reference: camera
    /// 1's true projector coordinates rounded to whole pixels (`⌊x + ½⌋`, the
    /// code a perfect Gray decode gives), matched in camera 2 by inverting camera
    /// 2's **true** (continuous) projector coordinates with the same local
    /// inversion, triangulated between the cameras the same way, over the same
    /// pixels: the error that code quantisation alone causes, mm.
    pub quantization_rms_mm: f64,
    /// `rms_error_mm / quantization_rms_mm`.
    pub error_to_quantization_ratio: f64,
    /// Camera-2 match error: RMS distance between the matched camera-2 position
    /// and the reference's, px.
    pub match_rms_px: f64,
}

/// Everything a two-camera Gray scan produces.
#[derive(Debug, Clone)]
pub struct StereoScan {
    /// Camera 1's decoded capture.
    pub correspondence1: Correspondence,
    /// Camera 2's decoded capture.
    pub correspondence2: Correspondence,
    /// Camera-2 positions matched to camera-1 pixels.
    pub matches: Image<[f32; 2]>,
    /// Points per camera-1 pixel.
    pub points: PointMap,
    /// Scores against ground truth.
    pub report: StereoReport,
}

/// Errors of [`run_stereo_gray_scan`].
#[derive(Debug, thiserror::Error)]
pub enum StereoScanError {
    /// The codec rejected the capture.
    #[error(transparent)]
    Decode(#[from] lumetric::codec::DecodeError),
    /// The virtual rig failed.
    #[error(transparent)]
    Hw(#[from] HwError),
    /// Matching or triangulation failed.
    #[error(transparent)]
    Match(#[from] stereo_match::StereoMatchError),
}

/// Scans with `codec` (both cameras), decodes each, matches and triangulates
/// with the rig's true calibration, and scores the cloud ([`evaluate_stereo`]).
pub fn run_stereo_gray_scan(
    rig: &mut StereoVirtualRig,
    codec: &GrayCode,
    opts: &StereoMatchOptions,
) -> Result<StereoScan, StereoScanError> {
    let kinds = codec.frames();
    let (f1, f2) = rig.scan(&codec.patterns())?;
    let correspondence1 = codec.decode(&f1, &kinds)?;
    let correspondence2 = codec.decode(&f2, &kinds)?;
    let calib = rig.true_rig();
    let (matches, points) = stereo_match::reconstruct_stereo(&correspondence1, &correspondence2, &calib, opts)?;
    let report = evaluate_stereo(
        &correspondence1,
        &matches,
        &points,
        rig.camera1.ground_truth(),
        rig.camera2.ground_truth(),
        &calib,
        opts,
    )?;
    Ok(StereoScan { correspondence1, correspondence2, matches, points, report })
}

fn rms(v: &[f64]) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    (v.iter().map(|e| e * e).sum::<f64>() / v.len() as f64).sqrt()
}

/// Scores a two-camera cloud against ground truth; see [`StereoReport`].
pub fn evaluate_stereo(
    corr1: &Correspondence,
    matches: &Image<[f32; 2]>,
    points: &PointMap,
    truth1: &GroundTruth,
    truth2: &GroundTruth,
    rig: &StereoRig,
    opts: &StereoMatchOptions,
) -> Result<StereoReport, stereo_match::StereoMatchError> {
    let lit = truth1.lit.as_slice();
    let valid: Vec<bool> = corr1.status.as_slice().iter().map(|&s| s == lumetric::codec::Status::Valid as u8).collect();
    // The reference: camera 1's true codes rounded, camera 2's true codes as they are.
    let round = |m: &Image<f32>| {
        let mut q = m.map(|&x| (x + 0.5).floor());
        for (i, v) in q.as_mut_slice().iter_mut().enumerate() {
            if !(valid[i] && lit[i]) {
                *v = f32::NAN;
            }
        }
        q
    };
    let (qx, qy) =
        (corr1.proj_x.as_ref().map(|_| round(&truth1.proj_x)), corr1.proj_y.as_ref().map(|_| round(&truth1.proj_y)));
    let empty = || stereo_match::StereoMatchError::Axes { a1: "nothing", a2: "nothing" };
    let q1 = CodeMaps::from_maps(qx.as_ref(), qy.as_ref()).ok_or_else(empty)?;
    let t2x = corr1.proj_x.as_ref().map(|_| &truth2.proj_x);
    let t2y = corr1.proj_y.as_ref().map(|_| &truth2.proj_y);
    let true2 = CodeMaps::from_maps(t2x, t2y).ok_or_else(empty)?;
    let qmatches = stereo_match::match_codes(&q1, &true2, corr1.projector_size, rig, opts)?;
    let qpoints = stereo_match::triangulate_matches(&qmatches, rig, opts)?;

    let tp = truth1.points.as_slice();
    let dist = |a: &[f32; 3], b: &[f32; 3]| (0..3).map(|k| f64::from(a[k] - b[k]).powi(2)).sum::<f64>().sqrt();
    let (mut err, mut qerr, mut merr) = (Vec::new(), Vec::new(), Vec::new());
    for i in 0..lit.len() {
        let (p, q) = (&points.points.as_slice()[i], &qpoints.points.as_slice()[i]);
        if lit[i] && p[0].is_finite() && q[0].is_finite() {
            err.push(dist(p, &tp[i]));
            qerr.push(dist(q, &tp[i]));
            let (m, r) = (matches.as_slice()[i], qmatches.as_slice()[i]);
            merr.push(f64::from(m[0] - r[0]).hypot(f64::from(m[1] - r[1])));
        }
    }
    let rms_error_mm = rms(&err);
    let quantization_rms_mm = rms(&qerr);
    let mut sorted = err.clone();
    sorted.sort_by(f64::total_cmp);
    let p99_error_mm =
        sorted.get(((sorted.len().max(1) - 1) as f64 * 0.99).round() as usize).copied().unwrap_or(f64::NAN);
    Ok(StereoReport {
        lit_pixels: lit.iter().filter(|&&l| l).count(),
        valid_pixels: valid.iter().filter(|&&v| v).count(),
        matched_pixels: matches.as_slice().iter().filter(|m| m[0].is_finite()).count(),
        points: err.len(),
        rms_error_mm,
        p99_error_mm,
        quantization_rms_mm,
        error_to_quantization_ratio: rms_error_mm / quantization_rms_mm,
        match_rms_px: rms(&merr),
    })
}

/// `n` camera1_from_board poses of `spec` that both cameras see whole (the
/// printed board, margin included, at least 15 px inside both images, its
/// printed face towards both): the board centre 480–650 mm from camera 1,
/// between the two cameras' axes, tilted 15–35° about x and y and turned up to
/// ±10° about z. Reproducible for a `seed`; fewer than `n` only if 2000·n draws
/// did not find them.
#[must_use]
pub fn stereo_board_poses(
    spec: &crate::board::BoardSpec,
    camera1: &CameraModel,
    camera2: &CameraModel,
    camera2_from_camera1: &Pose,
    n: usize,
    seed: u64,
) -> Vec<Pose> {
    use rand::{Rng, SeedableRng};
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let [x0, y0, x1, y1] = spec.extent();
    let [cx, cy] = spec.center();
    let centre2 = camera2_from_camera1.inverse().translation;
    let mut out = Vec::with_capacity(n);
    for _ in 0..n.saturating_mul(2000) {
        if out.len() == n {
            break;
        }
        let sign = |r: &mut rand_chacha::ChaCha8Rng| if r.gen_bool(0.5) { 1.0 } else { -1.0 };
        let ax = sign(&mut rng) * rng.gen_range(0.0..35.0f64);
        let ay = sign(&mut rng) * rng.gen_range(0.0..35.0f64);
        if ax.hypot(ay) < 15.0 {
            continue;
        }
        let az = rng.gen_range(-10.0..10.0f64);
        let z = rng.gen_range(480.0..650.0);
        // Between camera 1's axis (x = 0) and camera 2's line of sight at this depth.
        let mid = 0.5 * centre2.x * (1.0 - z / 880.0);
        let c = Vector3::new(mid + rng.gen_range(-40.0..40.0), rng.gen_range(-50.0..50.0), z);
        let rot = nalgebra::Rotation3::from_axis_angle(&Vector3::z_axis(), az.to_radians())
            * nalgebra::Rotation3::from_axis_angle(&Vector3::y_axis(), ay.to_radians())
            * nalgebra::Rotation3::from_axis_angle(&Vector3::x_axis(), ax.to_radians());
        let r = *rot.matrix();
        let pose = Pose::new(r, c - r * Vector3::new(cx, cy, 0.0));
        let normal = pose.transform_vector(&-Vector3::z());
        if normal.dot(&-pose.translation) <= 0.0 || normal.dot(&(centre2 - pose.translation)) <= 0.0 {
            continue;
        }
        let inside = |cam: &CameraModel, device_from_camera1: &Pose| {
            let steps = 16;
            (0..=steps).all(|i| {
                let f = f64::from(i) / f64::from(steps);
                [[x0 + f * (x1 - x0), y0], [x0 + f * (x1 - x0), y1], [x0, y0 + f * (y1 - y0)], [x1, y0 + f * (y1 - y0)]]
                    .iter()
                    .all(|&[x, y]| {
                        let p = device_from_camera1.transform_point(&pose.transform_point(&Vector3::new(x, y, 0.0)));
                        cam.project(&p).is_some_and(|q| {
                            q.x >= 15.0
                                && q.y >= 15.0
                                && q.x <= f64::from(cam.width) - 16.0
                                && q.y <= f64::from(cam.height) - 16.0
                        })
                    })
            })
        };
        if inside(camera1, &Pose::identity()) && inside(camera2, camera2_from_camera1) {
            out.push(pose);
        }
    }
    out
}
