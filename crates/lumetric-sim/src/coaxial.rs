//! The coaxial camera of HDR SMISS (seed 001 §5.3) and crossed polarisers (§5.6).
//!
//! # Coaxial camera
//!
//! A beamsplitter folds the projector's optical axis so that a second camera
//! sits, optically, at the projector's centre: its camera → projector
//! correspondence is then the same for every scene, and is calibrated once
//! (horizontal and vertical Gray codes) to build the projector weight map
//! ([`lumetric::photometry::weightmap`]). [`CoaxialRig`] is that camera on the
//! virtual rig: a [`VirtualRig`] over the geometry camera's scene whose camera
//! pose is the projector's, optionally misaligned by a small rotation and
//! translation ([`Misalignment`]); it has its own resolution, noise and bit
//! depth ([`SimOptions`]) and implements [`ProCam`], so the weight-map loop
//! runs against it as against hardware.
//!
//! The beamsplitter passes a fraction of the projector light to the scene and
//! reflects a fraction of the returned light to the camera; both are constant
//! factors, folded here into the coaxial camera's `exposure_dn`.
//!
//! # Polarisers
//!
//! With [`SimOptions::polarisers`] `= Some(t)` a linear polariser sits in
//! front of the projector and a crossed one in front of every camera. The
//! specular reflection keeps the projector's polarisation and is blocked; the
//! diffuse (depolarised) light passes with the fraction `t` (ideally ½,
//! 0.3–0.4 in practice); global and ambient light are taken as depolarised and
//! pass with `t` too. The default `None` leaves every frame as without them.

use lumetric::codec::gray::GrayCode;
use lumetric::codec::{Codec, Correspondence, DecodeError};
use lumetric::frames::Frame;
use lumetric::geom::camera::{CameraModel, Pose};
use lumetric::hw::{HwError, ProCam};
use lumetric::photometry::weightmap::{self, CoaxialMap, ProjectorGamma, WeightMap, WeightMapError, WeightMapOptions};
use lumetric::Image;
use nalgebra::Vector3;

use crate::rig::{SimOptions, VirtualRig};
use crate::scene::{Material, Plane, Scene, Shape};
use crate::SimError;

/// The direct shading of a surface point seen through the polarisers of `o`:
/// `diffuse + specular` without them, `t · diffuse` with them.
#[must_use]
#[inline]
pub fn polarised(diffuse: f64, specular: f64, o: &SimOptions) -> f64 {
    match o.polarisers {
        None => diffuse + specular,
        Some(t) => t * diffuse,
    }
}

/// The fraction of depolarised (diffuse, global, ambient) light the polarisers
/// of `o` pass: 1 without them.
#[must_use]
#[inline]
pub fn diffuse_transmission(o: &SimOptions) -> f64 {
    o.polarisers.unwrap_or(1.0)
}

/// How far the coaxial camera's centre and axes are off the projector's.
#[derive(Debug, Clone, Copy, PartialEq, Default, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Misalignment {
    /// Rotation vector (axis × angle) of the camera relative to the projector, degrees.
    pub rotation_deg: [f64; 3],
    /// Offset of the camera's centre from the projector's, in projector axes, mm.
    pub translation_mm: [f64; 3],
}

impl Misalignment {
    /// `projector_from_coaxial`: maps coaxial-camera points into the projector frame.
    pub fn projector_from_camera(&self) -> Result<Pose, SimError> {
        let all = self.rotation_deg.iter().chain(&self.translation_mm);
        if let Some(v) = all.copied().find(|v| !v.is_finite()) {
            return Err(SimError::Option { field: "coaxial misalignment", value: v, expected: "finite" });
        }
        if let Some(&v) = self.rotation_deg.iter().find(|v| v.abs() > 10.0) {
            return Err(SimError::Option {
                field: "coaxial misalignment rotation_deg",
                value: v,
                expected: "within ±10 degrees (a small misalignment)",
            });
        }
        if let Some(&v) = self.translation_mm.iter().find(|v| v.abs() > 100.0) {
            return Err(SimError::Option {
                field: "coaxial misalignment translation_mm",
                value: v,
                expected: "within ±100 mm (a small misalignment)",
            });
        }
        let r = Vector3::from(self.rotation_deg).map(f64::to_radians);
        Ok(Pose::from_rotation_vector(r, Vector3::from(self.translation_mm)))
    }
}

/// A camera sharing the projector's optical centre through a beamsplitter.
#[derive(Debug, Clone)]
pub struct CoaxialRig {
    rig: VirtualRig,
    misalignment: Misalignment,
}

impl CoaxialRig {
    /// The coaxial camera `camera` (its own size, noise and bit depth in
    /// `options`) beside the projector of `geometry`, seeing the same scene.
    pub fn beside(
        geometry: &VirtualRig,
        camera: CameraModel,
        misalignment: Misalignment,
        options: SimOptions,
    ) -> Result<Self, SimError> {
        let projector_from_coaxial = misalignment.projector_from_camera()?;
        // Scene frame → projector frame, as the geometry rig has it.
        let projector_from_scene = geometry.projector_from_camera().compose(&geometry.scene_from_camera().inverse());
        let scene_from_coaxial = projector_from_scene.inverse().compose(&projector_from_coaxial);
        let rig = VirtualRig::viewed_from(
            geometry.scene().clone(),
            camera,
            *geometry.projector(),
            projector_from_scene,
            scene_from_coaxial,
            options,
        )?;
        Ok(Self { rig, misalignment })
    }

    /// The same coaxial camera and projector in front of a matte plane
    /// (albedo 0.8) square to the projector axis at `distance_mm`, exposed so
    /// the plane under full white is at about 70 % of full scale at relative exposure 1: the seed's
    /// "white diffuse flat table" for calibrating the correspondence and the
    /// projector response once.
    pub fn calibration_twin(&self, distance_mm: f64) -> Result<Self, SimError> {
        if !(distance_mm.is_finite() && distance_mm > 0.0) {
            return Err(SimError::Option { field: "calibration distance_mm", value: distance_mm, expected: "> 0 mm" });
        }
        let rig = &self.rig;
        let projector_from_scene = rig.projector_from_camera().compose(&rig.scene_from_camera().inverse());
        let scene_from_projector = projector_from_scene.inverse();
        let axis = scene_from_projector.transform_vector(&Vector3::z());
        let plane = Plane { point: scene_from_projector.translation + axis * distance_mm, normal: -axis };
        let scene = Scene::new().with(Shape::Plane(plane), Material::diffuse(0.8))?;
        let o = rig.options();
        let options = SimOptions {
            exposure_dn: 0.9 * o.max_dn() / crate::coaxial::diffuse_transmission(o),
            seed: o.seed ^ 0xCA11,
            ..o.clone()
        };
        let twin = VirtualRig::viewed_from(
            scene,
            *rig.camera(),
            *rig.projector(),
            projector_from_scene,
            rig.scene_from_camera(),
            options,
        )?;
        Ok(Self { rig: twin, misalignment: self.misalignment })
    }

    /// The median depth of the scene the coaxial camera sees, mm (NaN if it sees nothing).
    #[must_use]
    pub fn median_depth_mm(&self) -> f64 {
        let mut d: Vec<f32> =
            self.rig.ground_truth().depth.as_slice().iter().copied().filter(|v| v.is_finite()).collect();
        if d.is_empty() {
            return f64::NAN;
        }
        let mid = d.len() / 2;
        let (_, m, _) = d.select_nth_unstable_by(mid, f32::total_cmp);
        f64::from(*m)
    }

    /// The coaxial camera as a plain virtual rig (ground truth, options).
    #[must_use]
    pub fn rig(&self) -> &VirtualRig {
        &self.rig
    }

    /// Mutable access (e.g. to change the exposure).
    pub fn rig_mut(&mut self) -> &mut VirtualRig {
        &mut self.rig
    }

    /// The misalignment it was built with.
    #[must_use]
    pub fn misalignment(&self) -> Misalignment {
        self.misalignment
    }
}

/// A coaxial camera model that sees the whole field of `projector`: the same
/// principal point proportions, `width` pixels across, focal length chosen so
/// the projector's field fills the frame with a 5 % margin.
pub fn coaxial_camera_for(projector: &CameraModel, width: u32) -> Result<CameraModel, SimError> {
    if width == 0 || width > 16384 {
        return Err(SimError::Option { field: "coaxial camera width", value: f64::from(width), expected: "1..=16384" });
    }
    let ratio = f64::from(width) / f64::from(projector.width.max(1));
    // At most 16384 × the projector's aspect ratio: a small positive integer.
    let height = (f64::from(projector.height) * ratio).round().clamp(1.0, 16384.0) as u32;
    let mut cam = CameraModel::pinhole(width, height, projector.fx * ratio / 1.05);
    cam.fy = projector.fy * ratio / 1.05;
    Ok(cam)
}

impl ProCam for CoaxialRig {
    fn projector_size(&self) -> (u32, u32) {
        self.rig.projector_size()
    }

    fn camera_size(&self) -> (u32, u32) {
        self.rig.camera_size()
    }

    fn capture(&mut self, pattern: &Image<u8>) -> Result<Frame, HwError> {
        self.rig.capture(pattern)
    }

    fn exposure(&self) -> Option<f64> {
        self.rig.exposure()
    }

    fn set_exposure(&mut self, relative: f64) -> Result<(), HwError> {
        self.rig.set_exposure(relative)
    }

    fn saturation_level(&self) -> Option<u32> {
        self.rig.saturation_level()
    }
}

/// Errors of [`weightmap_gray_scan`].
#[derive(Debug, thiserror::Error)]
pub enum CoaxialError {
    /// Building a rig failed.
    #[error(transparent)]
    Sim(#[from] SimError),
    /// The weight map failed.
    #[error(transparent)]
    WeightMap(#[from] WeightMapError),
    /// A device failed.
    #[error(transparent)]
    Hw(#[from] HwError),
    /// Decoding failed.
    #[error(transparent)]
    Decode(#[from] DecodeError),
}

/// What one HDR SMISS scan produced.
#[derive(Debug, Clone)]
pub struct WeightMapScan {
    /// The geometry camera's decoded correspondence.
    pub correspondence: Correspondence,
    /// The weight map and its iterations.
    pub weight_map: WeightMap,
    /// The coaxial camera → projector map.
    pub coaxial_map: CoaxialMap,
    /// The projector response `g` measured on the calibration plane.
    pub gamma: ProjectorGamma,
    /// Frames of the one-off calibration (correspondence and response), not counted per scan.
    pub calibration_frames: usize,
    /// Frames of the weight map (coaxial camera) for this scene.
    pub map_frames: usize,
    /// Frames of the scan itself (geometry camera).
    pub scan_frames: usize,
}

/// HDR SMISS on the virtual rig: calibrate the coaxial camera once on a plane
/// at the scene's median depth ([`CoaxialRig::calibration_twin`]: Gray codes
/// for the correspondence, uniform levels for the projector response), build
/// the weight map on the scene, and scan the geometry camera with every
/// pattern of `codec` passed through it.
pub fn weightmap_gray_scan(
    geometry: &mut VirtualRig,
    coax: &mut CoaxialRig,
    codec: &GrayCode,
    options: &WeightMapOptions,
) -> Result<WeightMapScan, CoaxialError> {
    options.validate()?;
    let depth = coax.median_depth_mm();
    let mut twin = coax.calibration_twin(if depth.is_finite() { depth } else { 1000.0 })?;
    let (coaxial_map, _, gray_frames) = weightmap::calibrate_coaxial(&mut twin)?;
    let (gamma, response_frames) = weightmap::measure_gamma(&mut twin, &[1.0, 16.0, 256.0])?;
    let weight_map = weightmap::build_weight_map(coax, &coaxial_map, &gamma, options)?;
    let patterns = codec
        .patterns()
        .iter()
        .map(|p| weightmap::apply_weights(p, &weight_map.weights, &gamma))
        .collect::<Result<Vec<_>, _>>()?;
    let frames = lumetric::hw::scan(geometry, &patterns)?;
    let correspondence = codec.decode(&frames, &codec.frames())?;
    Ok(WeightMapScan {
        correspondence,
        map_frames: weight_map.frames,
        weight_map,
        coaxial_map,
        gamma,
        calibration_frames: gray_frames + response_frames,
        scan_frames: patterns.len(),
    })
}

/// Single exposure, multi-exposure and weight map on the HDR scene
/// ([`crate::hdr::hdr_rig`]) at one dynamic range: the figures of `lumetric demo --hdr`.
#[derive(Debug, Clone, serde::Serialize)]
pub struct HdrComparison {
    /// The scene's dynamic range as built (brightest over darkest lit radiance, no polarisers).
    pub scene_dynamic_range: f64,
    /// Polariser transmission of the diffuse light, when polarisers are on.
    pub polarisers: Option<f64>,
    /// Lit pixels decoded to the exact column with one exposure (relative exposure 1).
    pub coverage_single: f64,
    /// The same with multi-exposure fusion.
    pub coverage_multi: f64,
    /// The same with the weight map.
    pub coverage_weightmap: f64,
    /// Frames of the single-exposure scan.
    pub frames_single: usize,
    /// Frames of the multi-exposure scan.
    pub frames_multi: usize,
    /// Frames of the weight-map scan: the map's frames plus the scan's.
    pub frames_weightmap: usize,
    /// The multi-exposure scan's exposures.
    pub exposures_multi: Vec<f64>,
    /// The weight-map scan's default exposure (relative to the HDR rig's base).
    pub exposure_weightmap: f64,
    /// Frames of the weight map alone.
    pub frames_map: usize,
    /// Frames of the one-off coaxial calibration (not counted per scan).
    pub calibration_frames: usize,
    /// The weight-map loop, capture by capture.
    pub iterations: Vec<weightmap::IterationReport>,
    /// The weight-map scan (geometry camera, not serialised).
    #[serde(skip)]
    pub scan: Option<WeightMapScan>,
}

/// The options the HDR comparison runs with: the HDR scene's camera
/// (8 bits, σ = 5 DN), a dark room (no ambient light, no global term) and a
/// projector of 50 000:1 contrast (`black_level` 2·10⁻⁵): light the projector
/// cannot dim would saturate the metal whatever the map.
#[must_use]
pub fn hdr_comparison_options(seed: u64) -> SimOptions {
    SimOptions { ambient: 0.0, global_fraction: 0.0, black_level: 2e-5, seed, ..crate::hdr::hdr_camera_options() }
}

/// The HDR scene's geometry camera and its coaxial camera, set up as
/// `lumetric demo --hdr` and `lumetric hdr … --virtual` use them.
pub struct VirtualHdr {
    /// The geometry camera (left at relative exposure 1).
    pub geometry: VirtualRig,
    /// The coaxial camera beside it (same seed negated), at relative exposure 1.
    pub coaxial: CoaxialRig,
    /// The dynamic range the geometry camera sees (after the polarisers).
    pub seen: crate::hdr::DynamicRange,
    /// The scene's dynamic range as built (no polarisers).
    pub scene_dynamic_range: f64,
    /// The weight map's default exposure: the darkest lit radiance at 60 % of full scale.
    pub exposure_weightmap: f64,
    /// The weight map's HDR capture: 1, 1/16, 1/256, … while the brightest would saturate.
    pub weightmap_exposures: Vec<f64>,
}

/// Builds [`VirtualHdr`] for the HDR scene at `ratio`, with crossed polarisers
/// passing `polarisers` of the diffuse light when given.
pub fn virtual_hdr(ratio: f64, polarisers: Option<f64>, seed: u64) -> Result<VirtualHdr, CoaxialError> {
    let mut geometry = crate::hdr::hdr_rig_with(ratio, hdr_comparison_options(seed))?;
    let scene_dynamic_range = crate::hdr::dynamic_range(&geometry).ratio;
    if polarisers.is_some() {
        let o = SimOptions { polarisers, ..geometry.options().clone() };
        geometry.set_options(o)?;
    }
    let seen = crate::hdr::dynamic_range(&geometry);
    let o = geometry.options().clone();
    let e0 = 0.6 * o.max_dn() / (seen.min * o.exposure_dn);
    let (mut exposures, mut e) = (vec![1.0], 1.0 / 16.0);
    while e0 * seen.max * o.exposure_dn * e * 16.0 > o.max_dn() && exposures.len() < 6 {
        exposures.push(e);
        e /= 16.0;
    }
    let camera = coaxial_camera_for(geometry.projector(), 320)?;
    let coaxial = CoaxialRig::beside(&geometry, camera, Misalignment::default(), SimOptions { seed: !seed, ..o })?;
    Ok(VirtualHdr {
        geometry,
        coaxial,
        seen,
        scene_dynamic_range,
        exposure_weightmap: e0,
        weightmap_exposures: exposures,
    })
}

/// Runs the three scans of the HDR scene at `ratio` (see [`HdrComparison`]).
/// Multi-exposure uses exposures 1, 4, 16, … up to the ratio (factor 4
/// steps, 2 grey levels of the 8-bit camera's ≈ 50:1 each); the weight map sets
/// the default exposure so that the darkest lit radiance sits at 60 % of full
/// scale, with its HDR capture at 1, 1/16, 1/256, ….
pub fn hdr_comparison(
    ratio: f64,
    polarisers: Option<f64>,
    options: &WeightMapOptions,
    seed: u64,
) -> Result<HdrComparison, CoaxialError> {
    let VirtualHdr {
        mut geometry,
        mut coaxial,
        seen,
        scene_dynamic_range,
        exposure_weightmap: e0,
        weightmap_exposures,
    } = virtual_hdr(ratio, polarisers, seed)?;
    let (pw, ph) = geometry.projector_size();
    let codec = GrayCode::with_axes(pw, ph, true, false)?;
    let single = crate::hdr::hdr_scan(&mut geometry, &codec, &[1.0]).map_err(scan_err)?;
    let mut exposures = vec![1.0];
    while *exposures.last().unwrap_or(&1.0) * 230.0 / seen.ratio.max(1.0) < 100.0 && exposures.len() < 8 {
        exposures.push(exposures.last().unwrap_or(&1.0) * 4.0);
    }
    let multi = crate::hdr::hdr_scan(&mut geometry, &codec, &exposures).map_err(scan_err)?;
    let mut wm_options = options.clone();
    wm_options.exposures = weightmap_exposures;
    geometry.set_exposure(e0)?;
    coaxial.set_exposure(e0)?;
    let scan = weightmap_gray_scan(&mut geometry, &mut coaxial, &codec, &wm_options)?;
    geometry.set_exposure(1.0)?;
    let coverage_weightmap = crate::eval::coverage_exact(&scan.correspondence, geometry.ground_truth());
    Ok(HdrComparison {
        scene_dynamic_range,
        polarisers,
        coverage_single: single.coverage,
        coverage_multi: multi.coverage,
        coverage_weightmap,
        frames_single: single.frames,
        frames_multi: multi.frames,
        frames_weightmap: scan.map_frames + scan.scan_frames,
        exposures_multi: exposures,
        exposure_weightmap: e0,
        frames_map: scan.map_frames,
        calibration_frames: scan.calibration_frames,
        iterations: scan.weight_map.iterations.clone(),
        scan: Some(scan),
    })
}

fn scan_err(e: crate::hdr::HdrScanError) -> CoaxialError {
    match e {
        crate::hdr::HdrScanError::Decode(d) => CoaxialError::Decode(d),
        crate::hdr::HdrScanError::Hw(h) => CoaxialError::Hw(h),
        other => CoaxialError::Hw(HwError::Device(other.to_string())),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scenes::{small_demo_rig, small_demo_rig_with};

    #[test]
    fn coaxial_correspondence_is_the_pixel_scale_for_any_scene() {
        let geo = small_demo_rig().unwrap();
        let cam = coaxial_camera_for(geo.projector(), 300).unwrap();
        let coax = CoaxialRig::beside(&geo, cam, Misalignment::default(), SimOptions::default()).unwrap();
        let gt = coax.rig().ground_truth();
        let (w, h) = gt.lit.size();
        let p = geo.projector();
        let mut n = 0;
        for y in (0..h).step_by(7) {
            for x in (0..w).step_by(7) {
                if !gt.lit[(x, y)] {
                    continue;
                }
                n += 1;
                // Same centre, parallel axes: projector px = cx_p + (u − cx_c)·fx_p/fx_c.
                let want_x = p.cx + (x as f64 - cam.cx) * p.fx / cam.fx;
                let want_y = p.cy + (y as f64 - cam.cy) * p.fy / cam.fy;
                assert!((f64::from(gt.proj_x[(x, y)]) - want_x).abs() < 1e-3, "{x},{y}");
                assert!((f64::from(gt.proj_y[(x, y)]) - want_y).abs() < 1e-3, "{x},{y}");
            }
        }
        assert!(n > 500, "only {n} lit samples");
        // No shadows: the camera looks from the projector's centre.
        assert_eq!(gt.count(crate::Visibility::Shadowed), 0);
    }

    #[test]
    fn misalignment_moves_the_correspondence_and_is_checked() {
        let geo = small_demo_rig().unwrap();
        let cam = coaxial_camera_for(geo.projector(), 300).unwrap();
        let m = Misalignment { rotation_deg: [0.0, 0.2, 0.0], translation_mm: [1.0, 0.0, 0.0] };
        let coax = CoaxialRig::beside(&geo, cam, m, SimOptions::default()).unwrap();
        let aligned = CoaxialRig::beside(&geo, cam, Misalignment::default(), SimOptions::default()).unwrap();
        let (a, b) = (coax.rig().ground_truth(), aligned.rig().ground_truth());
        let (x, y) = (150, 100);
        let dx = a.proj_x[(x, y)] - b.proj_x[(x, y)];
        assert!(dx.abs() > 0.5, "0.2° about y should move the column, moved {dx}");
        let bad = Misalignment { rotation_deg: [f64::NAN, 0.0, 0.0], ..Misalignment::default() };
        let e = CoaxialRig::beside(&geo, cam, bad, SimOptions::default()).unwrap_err().to_string();
        assert_eq!(e, "sim option coaxial misalignment is NaN, expected finite");
        let far = Misalignment { translation_mm: [0.0, 500.0, 0.0], ..Misalignment::default() };
        let e = CoaxialRig::beside(&geo, cam, far, SimOptions::default()).unwrap_err().to_string();
        assert!(e.contains("translation_mm is 500"), "{e}");
    }

    #[test]
    fn polarisers_off_change_nothing_and_on_remove_the_specular_lobe() {
        let plain = small_demo_rig().unwrap();
        let off = small_demo_rig_with(SimOptions { polarisers: None, ..SimOptions::default() }).unwrap();
        let (pw, ph) = plain.projector_size();
        let white = Image::new(pw as usize, ph as usize, 255u8);
        assert_eq!(plain.expected(&white).unwrap(), off.expected(&white).unwrap());
        let on = small_demo_rig_with(SimOptions { polarisers: Some(0.35), ..SimOptions::default() }).unwrap();
        let (a, b) = (plain.expected(&white).unwrap(), on.expected(&white).unwrap());
        // The demo scene is matte: everything scales by 0.35.
        for (p, q) in a.as_slice().iter().zip(b.as_slice()).step_by(37) {
            assert!((p * 0.35 - q).abs() < 1e-3, "{p} → {q}");
        }
        // A glossy plane: the polarisers take the highlight away.
        let glossy = crate::Material { specular: 0.6, shininess: 20.0, ..crate::Material::diffuse(0.5) };
        let scene = crate::Scene::new()
            .with(
                crate::Shape::Plane(crate::Plane {
                    point: Vector3::new(0.0, 0.0, 900.0),
                    normal: Vector3::new(0.0, 0.0, -1.0),
                }),
                glossy,
            )
            .unwrap();
        let geo = small_demo_rig().unwrap();
        let cam = *geo.camera();
        let pose = geo.projector_from_camera();
        let mk = |pol| {
            VirtualRig::new(
                scene.clone(),
                cam,
                *geo.projector(),
                pose,
                SimOptions { polarisers: pol, ..SimOptions::noiseless() },
            )
        };
        let (shiny, matte) = (mk(None).unwrap(), mk(Some(0.5)).unwrap());
        let (s, m) = (shiny.ground_truth(), matte.ground_truth());
        let peak = s.shading.as_slice().iter().copied().fold(0.0f32, f32::max);
        let matte_peak = m.shading.as_slice().iter().copied().fold(0.0f32, f32::max);
        assert!(peak > 0.5, "the glossy plane has a highlight, peak shading {peak}");
        assert!(matte_peak <= 0.5 * 0.5 * 0.4 + 1e-6, "no highlight through polarisers, peak {matte_peak}");
        let e = SimOptions { polarisers: Some(0.0), ..SimOptions::default() }.validate().unwrap_err().to_string();
        assert_eq!(e, "sim option polarisers is 0, expected a diffuse transmission in (0, 1]");
        let e = SimOptions { polarisers: Some(f64::NAN), ..SimOptions::default() }.validate().unwrap_err();
        assert!(e.to_string().contains("polarisers is NaN"));
    }

    #[test]
    fn polarised_shading_drops_the_specular_part() {
        let o = SimOptions { polarisers: Some(0.4), ..SimOptions::default() };
        assert!((polarised(0.5, 3.0, &o) - 0.2).abs() < 1e-12);
        assert_eq!(polarised(0.5, 3.0, &SimOptions::default()), 3.5);
        assert_eq!(diffuse_transmission(&SimOptions::default()), 1.0);
    }
}
