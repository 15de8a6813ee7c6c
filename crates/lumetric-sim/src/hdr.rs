//! A high-dynamic-range scene: dark rubber beside polished metal (issue 11, seed 1 §5).
//!
//! [`hdr_rig`] is the small demo rig's geometry (camera 320×256, projector
//! 256×192, the projector 180 mm to the +x side, see [`crate::scenes`]) looking at:
//!
//! 0. a back plane z = 900 of **dark rubber**: matte, its albedo chosen so that
//!    the scene's dynamic range is the ratio asked for;
//! 1. a **polished metal plate** x ∈ [0, 400], y ∈ [−400, 400], z ∈ [896, 900]:
//!    albedo 0.7, a Phong lobe of 25 % (shininess 30) whose highlight lies where
//!    the projector mirrors into the camera (x ≈ 90 mm);
//! 2. a **metal block** x ∈ [−200, −80], y ∈ [−150, −40], z ∈ [860, 900] on the
//!    rubber, casting a shadow onto it.
//!
//! The camera is the "≈ 50:1" camera: 8 bits, read noise σ = 5 grey
//! levels (plus shot noise at 40 e⁻/DN). Its base exposure ([`SimOptions::exposure_dn`])
//! puts the brightest lit radiance at 230 grey levels, so nothing saturates at
//! relative exposure 1 and the rubber sits at `230 / ratio` grey levels: below
//! the noise at 400:1. Longer exposures ([`lumetric::hw::ProCam::set_exposure`])
//! lift the rubber out of the noise and saturate the metal.
//!
//! The dynamic range ([`dynamic_range`]) is the ratio of the brightest to the
//! darkest lit radiance under full white (direct light plus the global and
//! ambient terms), over every lit pixel. All three surfaces face the camera or
//! the projector well enough that the darkest lit pixel is on the rubber, so
//! [`hdr_rig`] meets the asked ratio exactly (to rounding of f32 shading).

use crate::rig::{SimOptions, VirtualRig};
use crate::scene::{Cuboid, Material, Plane, Scene, Shape};
use crate::scenes::{demo_projector_from_camera, small_demo_camera, small_demo_projector};
use crate::truth::GroundTruth;
use crate::SimError;
use nalgebra::Vector3;

/// Grey level of the brightest lit radiance at relative exposure 1.
pub const HDR_TOP_DN: f64 = 230.0;
/// Albedo of the metal plate and block.
pub const METAL_ALBEDO: f64 = 0.7;
/// The two scenes: 400:1 and 10⁴:1.
pub const HDR_RATIOS: [f64; 2] = [400.0, 1e4];

/// The camera options of the HDR scene (8 bits, σ ≈ 5 grey levels), before
/// [`hdr_rig`] sets `exposure_dn`.
#[must_use]
pub fn hdr_camera_options() -> SimOptions {
    SimOptions { read_noise_dn: 5.0, gain_e_per_dn: 40.0, bit_depth: 8, ..SimOptions::default() }
}

/// The scene with rubber of albedo `rubber_albedo` (see the module docs).
pub fn hdr_scene(rubber_albedo: f64) -> Result<Scene, SimError> {
    let metal = Material { specular: 0.25, shininess: 30.0, ..Material::diffuse(METAL_ALBEDO) };
    Scene::new()
        .with(
            Shape::Plane(Plane { point: Vector3::new(0.0, 0.0, 900.0), normal: Vector3::new(0.0, 0.0, -1.0) }),
            Material::diffuse(rubber_albedo),
        )?
        .with(
            Shape::Cuboid(Cuboid::aligned(Vector3::new(0.0, -400.0, 896.0), Vector3::new(400.0, 400.0, 900.0))),
            metal.clone(),
        )?
        .with(
            Shape::Cuboid(Cuboid::aligned(Vector3::new(-200.0, -150.0, 860.0), Vector3::new(-80.0, -40.0, 900.0))),
            metal,
        )
}

/// The brightest and darkest lit radiance of a rig, and their ratio.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct DynamicRange {
    /// Brightest lit radiance under full white (projector-white units).
    pub max: f64,
    /// Darkest lit radiance under full white.
    pub min: f64,
    /// `max / min` (infinite when nothing lit is dark above zero, NaN when nothing is lit).
    pub ratio: f64,
}

/// Radiance under full white of each lit pixel: `shading + albedo·(global_fraction + ambient)`.
fn lit_radiance<'a>(truth: &'a GroundTruth, o: &SimOptions) -> impl Iterator<Item = (usize, f64)> + 'a {
    let indirect = o.global_fraction * o.response(255.0) + o.ambient;
    let white = o.response(255.0);
    truth.lit.as_slice().iter().enumerate().filter(|(_, &l)| l).map(move |(i, _)| {
        let s = f64::from(truth.shading.as_slice().get(i).copied().unwrap_or(0.0));
        let a = f64::from(truth.albedo.as_slice().get(i).copied().unwrap_or(0.0));
        (i, s * white + a * indirect)
    })
}

/// The dynamic range of any rig: brightest over darkest lit radiance under full white.
#[must_use]
pub fn dynamic_range(rig: &VirtualRig) -> DynamicRange {
    let (mut max, mut min) = (f64::NEG_INFINITY, f64::INFINITY);
    for (_, r) in lit_radiance(rig.ground_truth(), rig.options()) {
        max = max.max(r);
        min = min.min(r);
    }
    if max < min {
        return DynamicRange { max: f64::NAN, min: f64::NAN, ratio: f64::NAN };
    }
    DynamicRange { max, min, ratio: if min > 0.0 { max / min } else { f64::INFINITY } }
}

/// The HDR rig at dynamic range `ratio` (10 to 10⁶) with [`hdr_camera_options`].
pub fn hdr_rig(ratio: f64) -> Result<VirtualRig, SimError> {
    hdr_rig_with(ratio, hdr_camera_options())
}

/// The HDR rig at dynamic range `ratio` with `options`; `options.exposure_dn` is
/// replaced so that the brightest lit radiance is [`HDR_TOP_DN`] grey levels.
pub fn hdr_rig_with(ratio: f64, options: SimOptions) -> Result<VirtualRig, SimError> {
    if !(10.0..=1e6).contains(&ratio) {
        return Err(SimError::Option { field: "hdr ratio", value: ratio, expected: "in [10, 1e6]" });
    }
    // The rubber's radiance is proportional to its albedo: one trial cast finds the factor.
    let trial = 0.01;
    let build = |albedo: f64| {
        VirtualRig::new(
            hdr_scene(albedo)?,
            small_demo_camera(),
            small_demo_projector(),
            demo_projector_from_camera(),
            options.clone(),
        )
    };
    let rig = build(trial)?;
    let o = rig.options();
    let truth = rig.ground_truth();
    let (mut max, mut rubber_min) = (0.0f64, f64::INFINITY);
    for (i, r) in lit_radiance(truth, o) {
        if truth.surface.as_slice().get(i) == Some(&0) {
            rubber_min = rubber_min.min(r);
        } else {
            max = max.max(r);
        }
    }
    if !(rubber_min.is_finite() && rubber_min > 0.0 && max > 0.0) {
        return Err(SimError::Surface {
            kind: "hdr scene",
            reason: "the projector lights no rubber or no metal".into(),
        });
    }
    let albedo = trial * max / (ratio * rubber_min);
    let mut rig = build(albedo)?;
    let dr = dynamic_range(&rig);
    let exposure_dn = HDR_TOP_DN / dr.max;
    rig.set_options(SimOptions { exposure_dn, ..rig.options().clone() })?;
    Ok(rig)
}

/// Why an HDR scan failed.
#[derive(Debug, thiserror::Error)]
pub enum HdrScanError {
    /// The codec rejected the capture.
    #[error(transparent)]
    Decode(#[from] lumetric::codec::DecodeError),
    /// The rig failed.
    #[error(transparent)]
    Hw(#[from] lumetric::hw::HwError),
    /// The exposures could not be captured or fused.
    #[error(transparent)]
    Fusion(#[from] lumetric::photometry::fusion::FusionError),
}

/// One HDR scan scored against ground truth.
#[derive(Debug, Clone, serde::Serialize)]
pub struct HdrScan {
    /// The exposures (one for a single-exposure scan).
    pub exposures: Vec<f64>,
    /// Frames captured.
    pub frames: usize,
    /// [`crate::eval::coverage_exact`]: lit pixels decoded to the exact column.
    pub coverage: f64,
    /// Lit pixels reported valid with a column off by more than one, over lit pixels.
    pub wrong_fraction: f64,
    /// The decoded correspondence.
    #[serde(skip)]
    pub correspondence: lumetric::codec::Correspondence,
}

/// Scans `rig` with `codec` at `exposures` (one exposure: a plain scan at that
/// exposure; several: [`lumetric::photometry::fusion::capture_bracketed`] and the
/// thresholds scaled to the fused frames), decodes and scores; the rig's
/// exposure is put back.
pub fn hdr_scan(
    rig: &mut VirtualRig,
    codec: &lumetric::codec::gray::GrayCode,
    exposures: &[f64],
) -> Result<HdrScan, HdrScanError> {
    use lumetric::codec::Codec;
    use lumetric::hw::ProCam;
    use lumetric::photometry::fusion::{capture_bracketed, FusionOptions};
    let patterns = codec.patterns();
    let kinds = codec.frames();
    let (corr, frames) = if let [e] = exposures {
        let before = rig.relative_exposure();
        rig.set_exposure(*e)?;
        let scanned = lumetric::hw::scan(rig, &patterns);
        rig.set_exposure(before)?;
        let frames = scanned?;
        (codec.decode(&frames, &kinds)?, frames.len())
    } else {
        let (fused, n) = capture_bracketed(rig, &patterns, exposures, &FusionOptions::default())?;
        let mut c = codec.clone();
        c.thresholds = fused.gray_thresholds(codec.thresholds);
        let mut corr = c.decode(&fused.frames, &kinds)?;
        lumetric::photometry::fusion::tighten_to_pixel_noise(&mut corr, &fused.dn_scale, codec.thresholds);
        (corr, n)
    };
    let truth = rig.ground_truth();
    let lit = truth.lit_count().max(1);
    let wrong = corr.proj_x.as_ref().map_or(0, |cols| {
        (0..truth.lit.len())
            .filter(|&i| {
                truth.lit.as_slice()[i]
                    && corr.status.as_slice()[i] == lumetric::codec::Status::Valid as u8
                    && (cols.as_slice()[i] - (truth.proj_x.as_slice()[i] + 0.5).floor()).abs() > 1.0
            })
            .count()
    });
    Ok(HdrScan {
        exposures: exposures.to_vec(),
        frames,
        coverage: crate::eval::coverage_exact(&corr, truth),
        wrong_fraction: wrong as f64 / lit as f64,
        correspondence: corr,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use lumetric::hw::ProCam;
    use lumetric::Image;

    #[test]
    fn ratio_is_met_and_the_camera_sees_both_ends() {
        for ratio in HDR_RATIOS {
            let rig = hdr_rig(ratio).unwrap();
            let dr = dynamic_range(&rig);
            assert!((dr.ratio / ratio - 1.0).abs() < 1e-3, "asked {ratio}, got {}", dr.ratio);
            assert!((dr.max * rig.options().exposure_dn - HDR_TOP_DN).abs() < 1e-9);
            let gt = rig.ground_truth();
            for id in 0..3u8 {
                let n = (0..gt.lit.len()).filter(|&i| gt.lit.as_slice()[i] && gt.surface.as_slice()[i] == id).count();
                assert!(n > 2000, "surface {id}: {n} lit pixels");
            }
        }
        let e = hdr_rig(5.0).unwrap_err().to_string();
        assert_eq!(e, "sim option hdr ratio is 5, expected in [10, 1e6]");
        assert!(hdr_rig(f64::NAN).is_err());
    }

    #[test]
    fn exposure_scales_the_frames_and_saturates_the_metal() {
        let mut rig = hdr_rig(400.0).unwrap();
        let (pw, ph) = rig.projector_size();
        let white = Image::new(pw as usize, ph as usize, 255u8);
        let expected = |rig: &VirtualRig| rig.expected(&white).unwrap();
        let base = expected(&rig);
        assert_eq!(rig.exposure(), Some(1.0));
        assert_eq!(rig.saturation_level(), Some(255));
        let top = base.as_slice().iter().copied().fold(0.0f32, f32::max);
        assert!((f64::from(top) - HDR_TOP_DN).abs() < 0.5, "brightest {top}");
        rig.set_exposure(64.0).unwrap();
        let long = expected(&rig);
        let gt = rig.ground_truth().clone();
        let (mut rubber, mut saturated_metal) = (0, 0);
        for i in 0..gt.lit.len() {
            if !gt.lit.as_slice()[i] {
                continue;
            }
            let (b, l) = (base.as_slice()[i], long.as_slice()[i]);
            if gt.surface.as_slice()[i] == 0 {
                rubber += 1;
                assert!(b < 1.0 && (l / b - 64.0).abs() < 1e-3, "rubber {b} -> {l}");
            } else if l >= 255.0 {
                saturated_metal += 1;
            }
        }
        assert!(rubber > 2000 && saturated_metal > 2000, "{rubber} {saturated_metal}");
        for bad in [0.0, -1.0, f64::NAN, f64::INFINITY] {
            let e = rig.set_exposure(bad).unwrap_err().to_string();
            assert!(e.contains("an exposure must be a positive number"), "{e}");
        }
        assert_eq!(rig.exposure(), Some(64.0));
    }
}
