//! Height from phase against a flat reference, and the calibration of the
//! sensitivity dz/dφ from captures of that reference at known heights.
//!
//! z = (Φ_object − Φ_reference) · dz/dφ and σ_z = σ_φ · |dz/dφ|. As in the
//! seed, the reference phase is taken as noiseless: it is captured once, can be
//! averaged over as many captures as wanted, or fitted. When it is not, pass
//! [`combine_sigma`] of the object's and the reference's σ_φ maps as the σ_φ.

use serde::Serialize;

use super::{fmt_length, fmt_num, MetrologyError};
use crate::image::Image;

/// The sensitivity dz/dφ, mm/rad.
#[derive(Debug, Clone, PartialEq)]
pub enum Sensitivity {
    /// One value for the whole field (telecentric optics).
    Global(f64),
    /// One value per pixel; NaN where unknown.
    PerPixel(Image<f32>),
}

/// A height map with its per-pixel standard uncertainty.
#[derive(Debug, Clone, PartialEq)]
pub struct HeightMap {
    /// Height above the reference plane, mm; NaN where either phase is invalid.
    pub height_mm: Image<f32>,
    /// Standard uncertainty σ_z of each height, mm; NaN where unknown (no σ_φ given).
    pub sigma_mm: Image<f32>,
}

impl HeightMap {
    /// One readable sentence with units: valid pixels, height range, median σ_z.
    #[must_use]
    pub fn describe(&self) -> String {
        let mut z: Vec<f32> = self.height_mm.as_slice().iter().copied().filter(|v| v.is_finite()).collect();
        let mut s: Vec<f32> = self.sigma_mm.as_slice().iter().copied().filter(|v| v.is_finite()).collect();
        z.sort_by(f32::total_cmp);
        s.sort_by(f32::total_cmp);
        let (w, h) = self.height_mm.size();
        if z.is_empty() {
            return format!("Height map {w}x{h}: no valid pixel.");
        }
        let sigma = match s.get(s.len() / 2) {
            Some(m) => format!("median σ_z {}", fmt_length(f64::from(*m))),
            None => "σ_z unknown".to_owned(),
        };
        format!(
            "Height map {w}x{h}: {} valid pixels ({:.1} %), heights from {} to {}, {sigma}.",
            z.len(),
            100.0 * z.len() as f64 / (w * h).max(1) as f64,
            fmt_length(f64::from(z[0])),
            fmt_length(f64::from(z[z.len() - 1]))
        )
    }
}

/// The largest |dz/dφ| accepted, mm/rad (1 km per radian): beyond any optical
/// rig, and small enough that no height of a finite phase overflows.
pub const MAX_SENSITIVITY_MM_PER_RAD: f64 = 1e6;

/// What [`Sensitivity`] values are accepted, for messages.
const SENSITIVITY_EXPECTED: &str = "a non-zero finite dz/dφ of at most 1e6 mm/rad in magnitude";

/// Checks one global dz/dφ (mm/rad): finite, non-zero, at most
/// [`MAX_SENSITIVITY_MM_PER_RAD`] in magnitude.
pub fn check_global_sensitivity(mm_per_rad: f64) -> Result<f64, MetrologyError> {
    if mm_per_rad.is_finite() && mm_per_rad != 0.0 && mm_per_rad.abs() <= MAX_SENSITIVITY_MM_PER_RAD {
        Ok(mm_per_rad)
    } else {
        Err(MetrologyError::param("sensitivity dz/dφ", format!("{} mm/rad", fmt_num(mm_per_rad)), SENSITIVITY_EXPECTED))
    }
}

/// Checks a per-pixel dz/dφ map (mm/rad) as read from a file, e.g. the
/// `sensitivity.tiff` of `lumetric calibrate sensitivity`: NaN, infinite or 0
/// where unknown, else at most [`MAX_SENSITIVITY_MM_PER_RAD`] in magnitude.
/// Returns the number of pixels with a known dz/dφ (an error when there is none).
pub fn check_sensitivity_map(map: &Image<f32>) -> Result<usize, MetrologyError> {
    let w = map.width().max(1);
    let mut known = 0usize;
    for (i, &v) in map.as_slice().iter().enumerate() {
        if !v.is_finite() || v == 0.0 {
            continue;
        }
        if f64::from(v).abs() > MAX_SENSITIVITY_MM_PER_RAD {
            return Err(MetrologyError::param(
                &format!("dz/dφ at pixel ({}, {})", i % w, i / w),
                format!("{} mm/rad", fmt_num(f64::from(v))),
                SENSITIVITY_EXPECTED,
            ));
        }
        known += 1;
    }
    if known == 0 {
        let (mw, mh) = map.size();
        return Err(MetrologyError::NoValidPixel {
            what: "dz/dφ".into(),
            why: format!("all {} pixels of the {mw}x{mh} sensitivity map are NaN, infinite or 0", mw * mh),
        });
    }
    Ok(known)
}

/// The global dz/dφ (mm/rad) of the text of a `sensitivity.json` written by
/// `lumetric calibrate sensitivity` (its `global_slope_mm_per_rad`), checked as
/// [`check_global_sensitivity`] does.
pub fn sensitivity_from_json(text: &str) -> Result<f64, MetrologyError> {
    let v: serde_json::Value =
        serde_json::from_str(text).map_err(|e| MetrologyError::NotSensitivity { why: format!("not JSON ({e})") })?;
    let slope = v
        .get("global_slope_mm_per_rad")
        .ok_or_else(|| MetrologyError::NotSensitivity { why: "no global_slope_mm_per_rad field".into() })?;
    let Some(g) = slope.as_f64() else {
        return Err(MetrologyError::param("global_slope_mm_per_rad", slope, SENSITIVITY_EXPECTED));
    };
    if !(g.is_finite() && g != 0.0 && g.abs() <= MAX_SENSITIVITY_MM_PER_RAD) {
        return Err(MetrologyError::param("global_slope_mm_per_rad", fmt_num(g), SENSITIVITY_EXPECTED));
    }
    Ok(g)
}

/// Heights from the unwrapped object and reference phases (rad).
///
/// `sigma_phase` is σ_φ per pixel (rad), e.g. from
/// [`super::uncertainty::sigma_phase_map`]; without it `sigma_mm` is all NaN.
/// The reference is taken as noiseless (see the module notes). All images must
/// have the object phase's size; NaN in any input gives NaN at that pixel, as
/// does a per-pixel dz/dφ of 0 or ±∞ (unknown). A global dz/dφ must pass
/// [`check_global_sensitivity`], a map [`check_sensitivity_map`]. A result with
/// no valid height is [`MetrologyError::NoValidPixel`], saying why.
pub fn height_from_phase(
    object: &Image<f32>,
    reference: &Image<f32>,
    sensitivity: &Sensitivity,
    sigma_phase: Option<&Image<f32>>,
) -> Result<HeightMap, MetrologyError> {
    let size = object.size();
    if reference.size() != size {
        return Err(MetrologyError::size("the reference phase", reference.size(), "the object phase", size));
    }
    if let Some(s) = sigma_phase {
        if s.size() != size {
            return Err(MetrologyError::size("the σ_φ map", s.size(), "the object phase", size));
        }
    }
    let global = match sensitivity {
        Sensitivity::Global(g) => Some(check_global_sensitivity(*g)?),
        Sensitivity::PerPixel(m) => {
            if m.size() != size {
                return Err(MetrologyError::size("the sensitivity map", m.size(), "the object phase", size));
            }
            check_sensitivity_map(m)?;
            None
        }
    };
    let dz = |p: usize| match (global, sensitivity) {
        (Some(g), _) => g,
        (None, Sensitivity::PerPixel(m)) => {
            let v = f64::from(m.as_slice()[p]);
            if v.is_finite() && v != 0.0 {
                v
            } else {
                f64::NAN
            }
        }
        (None, Sensitivity::Global(g)) => *g,
    };
    let (o, r) = (object.as_slice(), reference.as_slice());
    let mut height = Vec::with_capacity(o.len());
    let mut valid = 0usize;
    for p in 0..o.len() {
        let z = (f64::from(o[p]) - f64::from(r[p])) * dz(p);
        let mut z32 = z as f32;
        if z32.is_finite() {
            valid += 1;
        } else if z.is_finite() || (o[p].is_finite() && r[p].is_finite() && dz(p).is_finite()) {
            let w = size.0.max(1);
            return Err(MetrologyError::param(
                &format!("height at pixel ({}, {})", p % w, p / w),
                format!("{} mm", fmt_num(z)),
                "a height that fits a 32-bit float (the phases or dz/dφ are out of range)",
            ));
        } else {
            // An infinite phase is no more a height than a NaN one.
            z32 = f32::NAN;
        }
        height.push(z32);
    }
    if valid == 0 {
        return Err(no_valid_height(o, r, &dz));
    }
    let sigma: Vec<f32> = match sigma_phase {
        Some(s) => s.as_slice().iter().enumerate().map(|(p, &sp)| (f64::from(sp) * dz(p).abs()) as f32).collect(),
        None => vec![f32::NAN; o.len()],
    };
    let wrap = |v: Vec<f32>| {
        Image::from_vec(size.0, size.1, v).map_err(|e| MetrologyError::param("height buffer", e, "width·height"))
    };
    Ok(HeightMap { height_mm: wrap(height)?, sigma_mm: wrap(sigma)? })
}

/// Why no pixel got a height: which input is invalid everywhere.
fn no_valid_height(o: &[f32], r: &[f32], dz: &dyn Fn(usize) -> f64) -> MetrologyError {
    let n = o.len();
    let obj = o.iter().filter(|v| v.is_finite()).count();
    let refc = r.iter().filter(|v| v.is_finite()).count();
    let both = o.iter().zip(r).filter(|(a, b)| a.is_finite() && b.is_finite()).count();
    let why = if n == 0 {
        "the phase maps are empty (0 pixels)".to_string()
    } else if obj == 0 {
        format!(
            "the object phase is valid at none of the {n} pixels (every pixel dark, saturated or unwrapped wrongly)"
        )
    } else if refc == 0 {
        format!(
            "the reference phase is valid at none of the {n} pixels (every pixel dark, saturated or unwrapped wrongly)"
        )
    } else if both == 0 {
        format!("the object phase (valid at {obj} pixels) and the reference phase (valid at {refc}) are valid together at none")
    } else {
        let known = (0..n).filter(|&p| o[p].is_finite() && r[p].is_finite() && dz(p).is_finite()).count();
        if known == 0 {
            format!(
                "dz/dφ is unknown (NaN, infinite or 0) at every one of the {both} pixels where both phases are valid"
            )
        } else {
            format!("{known} pixels have valid phases and dz/dφ, yet no finite height")
        }
    };
    MetrologyError::NoValidPixel { what: "height".into(), why }
}

/// The per-pixel root-sum-square √(a² + b²) of two σ maps of the same size,
/// e.g. the object's and the reference's σ_φ when the reference is not averaged.
pub fn combine_sigma(a: &Image<f32>, b: &Image<f32>) -> Result<Image<f32>, MetrologyError> {
    if a.size() != b.size() {
        return Err(MetrologyError::size("the second σ map", b.size(), "the first", a.size()));
    }
    let v = a.as_slice().iter().zip(b.as_slice()).map(|(x, y)| x.hypot(*y)).collect();
    Image::from_vec(a.width(), a.height(), v).map_err(|e| MetrologyError::param("σ buffer", e, "width·height"))
}

/// The calibrated sensitivity dz/dφ with its residuals.
///
/// The model is Φ = c + z/(dz/dφ) per pixel: the stage heights are known far
/// better than the phase is measured, so the phase is the noisy variable and
/// the fit regresses Φ on z (regressing z on Φ would bias the slope low by the
/// phase noise). Reported as z = a + (dz/dφ)·Φ, with a = −c·dz/dφ.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SensitivityFit {
    /// Per-pixel dz/dφ, mm/rad; NaN where fewer than 2 distinct heights have a finite phase.
    #[serde(skip)]
    pub slope_mm_per_rad: Image<f32>,
    /// Per-pixel intercept a of z = a + (dz/dφ)·Φ, mm.
    #[serde(skip)]
    pub intercept_mm: Image<f32>,
    /// Per-pixel RMS of the height residuals of the per-pixel fit, mm.
    #[serde(skip)]
    pub residual_rms_mm: Image<f32>,
    /// Points (finite phases) used per pixel.
    #[serde(skip)]
    pub points: Image<u32>,
    /// Global dz/dφ, mm/rad: one slope pooled over every valid pixel, each with its own intercept.
    pub global_slope_mm_per_rad: f64,
    /// Median of the per-pixel slopes, mm/rad (robust to a few bad pixels).
    pub median_slope_mm_per_rad: f64,
    /// RMS of the height residuals of the global fit over all points used, mm.
    pub global_residual_rms_mm: f64,
    /// RMS of the per-pixel fits' residuals over all points used, mm.
    pub residual_rms_overall_mm: f64,
    /// Pixels with a fitted slope.
    pub valid_pixels: usize,
    /// Points (pixel × height) used in the fits.
    pub points_used: usize,
    /// Stage heights of the captures, mm.
    pub heights_mm: Vec<f64>,
}

impl SensitivityFit {
    /// The global slope as a [`Sensitivity`] (telecentric optics).
    #[must_use]
    pub fn global(&self) -> Sensitivity {
        Sensitivity::Global(self.global_slope_mm_per_rad)
    }

    /// The per-pixel slopes as a [`Sensitivity`].
    #[must_use]
    pub fn per_pixel(&self) -> Sensitivity {
        Sensitivity::PerPixel(self.slope_mm_per_rad.clone())
    }

    /// One readable paragraph with units.
    #[must_use]
    pub fn describe(&self) -> String {
        format!(
            "Sensitivity dz/dφ = {:.2} µm/rad (pooled over {} pixels, {} points from {} heights; median of \
             per-pixel slopes {:.2} µm/rad). Height residual RMS: {} with one global slope, {} per pixel.",
            self.global_slope_mm_per_rad * 1000.0,
            self.valid_pixels,
            self.points_used,
            self.heights_mm.len(),
            self.median_slope_mm_per_rad * 1000.0,
            fmt_length(self.global_residual_rms_mm),
            fmt_length(self.residual_rms_overall_mm)
        )
    }
}

/// Fits dz/dφ from unwrapped phases (rad) of the flat reference captured at the
/// stage heights `heights_mm` (one phase image per height, all the same size).
///
/// NaN phases are left out pixel by pixel; a pixel needs finite phases at two or
/// more distinct heights and a phase that changes with height to get a slope.
pub fn calibrate_sensitivity(phases: &[Image<f32>], heights_mm: &[f64]) -> Result<SensitivityFit, MetrologyError> {
    if heights_mm.len() < 2 {
        return Err(MetrologyError::Count {
            what: "calibration heights".into(),
            got: heights_mm.len(),
            want: "at least 2".into(),
        });
    }
    if phases.len() != heights_mm.len() {
        return Err(MetrologyError::Count {
            what: "calibration phase images".into(),
            got: phases.len(),
            want: format!("{}, one per height", heights_mm.len()),
        });
    }
    if let Some((i, z)) = heights_mm.iter().enumerate().find(|(_, z)| !z.is_finite()) {
        return Err(MetrologyError::param(&format!("heights_mm[{i}]"), z, "a finite height in mm"));
    }
    if heights_mm.iter().all(|&z| z == heights_mm[0]) {
        return Err(MetrologyError::param(
            "heights_mm",
            crate::codec::phase::list(heights_mm),
            "at least two different heights",
        ));
    }
    let size = phases[0].size();
    for (i, p) in phases.iter().enumerate().skip(1) {
        if p.size() != size {
            return Err(MetrologyError::size(format!("phase image {i}"), p.size(), "phase image 0", size));
        }
    }
    let n_px = size.0 * size.1;
    let mut slope = vec![f32::NAN; n_px];
    let mut intercept = vec![f32::NAN; n_px];
    let mut rms = vec![f32::NAN; n_px];
    let mut points = vec![0u32; n_px];
    // Pooled (within-pixel) sums for the global slope k = Σ(Φ−Φ̄)(z−z̄) / Σ(z−z̄)².
    let (mut pool_pz, mut pool_zz) = (0f64, 0f64);
    let (mut res2_pixel, mut used) = (0f64, 0usize);
    let mut valid = Vec::new();
    let mut zs = Vec::with_capacity(heights_mm.len());
    let mut ps = Vec::with_capacity(heights_mm.len());
    for p in 0..n_px {
        zs.clear();
        ps.clear();
        for (img, &z) in phases.iter().zip(heights_mm) {
            let v = f64::from(img.as_slice()[p]);
            if v.is_finite() {
                zs.push(z);
                ps.push(v);
            }
        }
        points[p] = u32::try_from(zs.len()).unwrap_or(u32::MAX);
        if zs.len() < 2 {
            continue;
        }
        let n = zs.len() as f64;
        let zm = zs.iter().sum::<f64>() / n;
        let pm = ps.iter().sum::<f64>() / n;
        let szz: f64 = zs.iter().map(|z| (z - zm).powi(2)).sum();
        let spz: f64 = zs.iter().zip(&ps).map(|(z, f)| (z - zm) * (f - pm)).sum();
        if szz <= 0.0 || spz == 0.0 {
            continue;
        }
        let k = spz / szz; // rad/mm
        let s = 1.0 / k;
        // A phase that hardly changes with height has no usable slope (and would overflow the maps).
        if !(s.is_finite() && s.abs() <= MAX_SENSITIVITY_MM_PER_RAD) {
            continue;
        }
        // Height residual of a point: the phase residual converted by dz/dφ.
        let r2: f64 = zs.iter().zip(&ps).map(|(z, f)| ((f - pm - k * (z - zm)) * s).powi(2)).sum();
        slope[p] = s as f32;
        intercept[p] = (zm - s * pm) as f32;
        rms[p] = (r2 / n).sqrt() as f32;
        res2_pixel += r2;
        used += zs.len();
        pool_pz += spz;
        pool_zz += szz;
        valid.push(p);
    }
    if valid.is_empty() {
        return Err(MetrologyError::NoValidPixel {
            what: "dz/dφ".into(),
            why: format!(
                "none of the {n_px} pixels has a finite phase at two distinct heights that changes with height \
                 (by more than 1 rad per {MAX_SENSITIVITY_MM_PER_RAD:e} mm)"
            ),
        });
    }
    let k_global = pool_pz / pool_zz;
    let s_global = 1.0 / k_global;
    if !(s_global.is_finite() && s_global.abs() <= MAX_SENSITIVITY_MM_PER_RAD) {
        return Err(MetrologyError::NoValidPixel {
            what: "pooled dz/dφ".into(),
            why: format!(
                "the pooled slope is {} mm/rad over {} pixels, expected {SENSITIVITY_EXPECTED}: the phases \
                 change too little with height",
                fmt_num(s_global),
                valid.len()
            ),
        });
    }
    // Global residuals: each pixel keeps its own intercept, the slope is shared.
    let mut res2_global = 0f64;
    for &p in &valid {
        let (mut zsum, mut psum, mut n) = (0f64, 0f64, 0f64);
        for (img, &z) in phases.iter().zip(heights_mm) {
            let v = f64::from(img.as_slice()[p]);
            if v.is_finite() {
                zsum += z;
                psum += v;
                n += 1.0;
            }
        }
        let (zm, pm) = (zsum / n, psum / n);
        for (img, &z) in phases.iter().zip(heights_mm) {
            let v = f64::from(img.as_slice()[p]);
            if v.is_finite() {
                res2_global += ((v - pm - k_global * (z - zm)) * s_global).powi(2);
            }
        }
    }
    let mut sorted: Vec<f64> = valid.iter().map(|&p| f64::from(slope[p])).collect();
    sorted.sort_by(f64::total_cmp);
    let m = sorted.len();
    let median = if m % 2 == 1 { sorted[m / 2] } else { 0.5 * (sorted[m / 2 - 1] + sorted[m / 2]) };
    let img = |v: Vec<f32>| {
        Image::from_vec(size.0, size.1, v).map_err(|e| MetrologyError::param("fit buffer", e, "width·height"))
    };
    Ok(SensitivityFit {
        slope_mm_per_rad: img(slope)?,
        intercept_mm: img(intercept)?,
        residual_rms_mm: img(rms)?,
        points: Image::from_vec(size.0, size.1, points)
            .map_err(|e| MetrologyError::param("fit buffer", e, "width·height"))?,
        global_slope_mm_per_rad: s_global,
        median_slope_mm_per_rad: median,
        global_residual_rms_mm: (res2_global / used as f64).sqrt(),
        residual_rms_overall_mm: (res2_pixel / used as f64).sqrt(),
        valid_pixels: valid.len(),
        points_used: used,
        heights_mm: heights_mm.to_vec(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::metrology::rng::SplitMix;

    const DZ: f64 = 0.3855; // the seed's 385.5 µm/rad

    #[test]
    fn height_is_phase_difference_times_sensitivity() {
        let reference = Image::from_fn(4, 3, |x, _| x as f32 * 0.5);
        let object = Image::from_fn(4, 3, |x, y| x as f32 * 0.5 + if x >= 2 { 0.817 } else { 0.0 } + y as f32 * 0.0);
        let sigma = Image::new(4, 3, 0.03f32);
        let m = height_from_phase(&object, &reference, &Sensitivity::Global(DZ), Some(&sigma)).unwrap();
        assert!((f64::from(m.height_mm[(3, 1)]) - 0.817 * DZ).abs() < 1e-6);
        assert!(m.height_mm[(0, 1)].abs() < 1e-7);
        assert!((f64::from(m.sigma_mm[(1, 2)]) - 0.03 * DZ).abs() < 1e-7);
        // A negative sensitivity flips the height but not σ.
        let n = height_from_phase(&object, &reference, &Sensitivity::Global(-DZ), Some(&sigma)).unwrap();
        assert!((n.height_mm[(3, 1)] + m.height_mm[(3, 1)]).abs() < 1e-7);
        assert_eq!(n.sigma_mm, m.sigma_mm);
        let d = m.describe();
        assert!(d.contains("12 valid pixels") && d.contains("median σ_z 11.6 µm"), "{d}");
        let none = height_from_phase(&object, &reference, &Sensitivity::Global(DZ), None).unwrap();
        assert!(none.describe().contains("σ_z unknown"), "{}", none.describe());
        assert!(none.sigma_mm.as_slice().iter().all(|v| v.is_nan()));
    }

    #[test]
    fn per_pixel_sensitivity_and_nan_propagate() {
        let mut object = Image::new(3, 1, 1.0f32);
        object[(1, 0)] = f32::NAN;
        let reference = Image::new(3, 1, 0.0f32);
        let mut s = Image::from_vec(3, 1, vec![0.1, 0.2, 0.3]).unwrap();
        s[(2, 0)] = f32::NAN;
        let m = height_from_phase(&object, &reference, &Sensitivity::PerPixel(s), None).unwrap();
        assert!((m.height_mm[(0, 0)] - 0.1).abs() < 1e-7);
        assert!(m.height_mm[(1, 0)].is_nan() && m.height_mm[(2, 0)].is_nan());
    }

    #[test]
    fn height_rejects_mismatched_sizes_and_bad_sensitivity() {
        let a = Image::new(4, 3, 0.0f32);
        let b = Image::new(5, 3, 0.0f32);
        let e = height_from_phase(&a, &b, &Sensitivity::Global(DZ), None).unwrap_err();
        assert_eq!(e.to_string(), "the reference phase is 5x3, the object phase is 4x3");
        let e = height_from_phase(&a, &a, &Sensitivity::Global(DZ), Some(&b)).unwrap_err();
        assert!(e.to_string().starts_with("the σ_φ map is 5x3"), "{e}");
        let e = height_from_phase(&a, &a, &Sensitivity::PerPixel(b), None).unwrap_err();
        assert!(e.to_string().starts_with("the sensitivity map is 5x3"), "{e}");
        assert!(height_from_phase(&a, &a, &Sensitivity::Global(0.0), None).is_err());
        assert!(height_from_phase(&a, &a, &Sensitivity::Global(f64::NAN), None).is_err());
    }

    #[test]
    fn absurd_sensitivities_are_refused_in_the_files_unit() {
        let a = Image::new(4, 3, 1.0f32);
        let z = Image::new(4, 3, 0.0f32);
        // A slope of 1e308 µm/rad (1e305 mm/rad) would give infinite heights, exit 0.
        for g in [1e305, -1e305, f64::INFINITY, 0.0, f64::NAN] {
            let e = height_from_phase(&a, &z, &Sensitivity::Global(g), None).unwrap_err().to_string();
            assert!(e.contains("sensitivity dz/dφ") && e.contains("mm/rad"), "{e}");
        }
        assert!(height_from_phase(&a, &z, &Sensitivity::Global(-DZ), None).is_ok());
        // A per-pixel map: one absurd pixel is named; NaN, ±∞ and 0 are unknown pixels.
        let mut m = Image::new(4, 3, DZ as f32);
        m[(2, 1)] = 1e30;
        let e = height_from_phase(&a, &z, &Sensitivity::PerPixel(m.clone()), None).unwrap_err().to_string();
        assert!(e.contains("pixel (2, 1)") && e.contains("e30 mm/rad"), "{e}");
        m[(2, 1)] = f32::INFINITY;
        m[(0, 0)] = 0.0;
        let h = height_from_phase(&a, &z, &Sensitivity::PerPixel(m), None).unwrap();
        assert!(h.height_mm[(2, 1)].is_nan() && h.height_mm[(0, 0)].is_nan());
        assert!((f64::from(h.height_mm[(1, 1)]) - DZ).abs() < 1e-6);
        // An all-NaN map has no known pixel: an error, not an empty map.
        let e = check_sensitivity_map(&Image::new(7, 5, f32::NAN)).unwrap_err().to_string();
        assert_eq!(e, "no pixel has a valid dz/dφ: all 35 pixels of the 7x5 sensitivity map are NaN, infinite or 0");
        assert_eq!(check_sensitivity_map(&Image::new(2, 2, 0.1)).unwrap(), 4);
    }

    #[test]
    fn a_height_map_with_no_valid_pixel_is_an_error_saying_why() {
        let nan = Image::new(4, 3, f32::NAN);
        let one = Image::new(4, 3, 1.0f32);
        let g = Sensitivity::Global(DZ);
        let e = height_from_phase(&nan, &one, &g, None).unwrap_err().to_string();
        assert!(e.starts_with("no pixel has a valid height: the object phase is valid at none of the 12"), "{e}");
        let e = height_from_phase(&one, &nan, &g, None).unwrap_err().to_string();
        assert!(e.contains("the reference phase is valid at none"), "{e}");
        let mut left = Image::new(4, 3, f32::NAN);
        let mut right = Image::new(4, 3, f32::NAN);
        left[(0, 0)] = 1.0;
        right[(3, 2)] = 1.0;
        let e = height_from_phase(&left, &right, &g, None).unwrap_err().to_string();
        assert!(e.contains("valid together at none"), "{e}");
        let mut s = Image::new(4, 3, f32::NAN);
        s[(0, 0)] = 0.3;
        let e = height_from_phase(&one, &one.map(|v| v * 0.5), &Sensitivity::PerPixel(s), None);
        assert!(e.is_ok(), "one known pixel is a result");
        // An infinite phase is no height.
        let mut inf = Image::new(4, 3, 1.0f32);
        inf[(1, 1)] = f32::INFINITY;
        let h = height_from_phase(&inf, &one, &g, None).unwrap();
        assert!(h.height_mm[(1, 1)].is_nan());
        // Phases so large the height overflows f32 are named, not written as inf.
        let huge = Image::new(4, 3, 3e38f32);
        let e = height_from_phase(&huge, &huge.map(|v| -v), &Sensitivity::Global(1000.0), None).unwrap_err();
        assert!(e.to_string().contains("height at pixel (0, 0)"), "{e}");
    }

    #[test]
    fn sensitivity_json_is_parsed_and_checked() {
        assert_eq!(sensitivity_from_json(r#"{"global_slope_mm_per_rad": 0.3855}"#).unwrap(), 0.3855);
        for (text, needle) in [
            (r#"{"global_slope_mm_per_rad": 1e308}"#, "global_slope_mm_per_rad is 1e308"),
            (r#"{"global_slope_mm_per_rad": 0}"#, "global_slope_mm_per_rad is 0"),
            (r#"{"global_slope_mm_per_rad": "x"}"#, "global_slope_mm_per_rad is \"x\""),
            (r#"{"slope": 1}"#, "no global_slope_mm_per_rad"),
            ("not json", "not JSON"),
            ("", "not JSON"),
        ] {
            let e = sensitivity_from_json(text).unwrap_err().to_string();
            assert!(e.contains(needle), "{text}: {e}");
        }
    }

    #[test]
    fn combine_sigma_is_root_sum_square() {
        let a = Image::new(2, 2, 3.0f32);
        let b = Image::new(2, 2, 4.0f32);
        assert!(combine_sigma(&a, &b).unwrap().as_slice().iter().all(|&v| (v - 5.0).abs() < 1e-6));
        assert!(combine_sigma(&a, &Image::new(1, 2, 0.0)).is_err());
    }

    /// Reference phases at stage heights: Φ = c(x, y) + z/dz, with phase noise.
    fn stack(heights: &[f64], dz: impl Fn(usize, usize) -> f64, noise: f64) -> Vec<Image<f32>> {
        let mut rng = SplitMix::new(11);
        heights
            .iter()
            .map(|&z| Image::from_fn(16, 8, |x, y| (0.3 * x as f64 - 2.0 + z / dz(x, y) + noise * rng.normal()) as f32))
            .collect()
    }

    #[test]
    fn calibration_recovers_a_global_and_a_per_pixel_sensitivity() {
        let heights: Vec<f64> = (0..6).map(|i| -0.5 + 0.2 * f64::from(i)).collect();
        let fit = calibrate_sensitivity(&stack(&heights, |_, _| DZ, 0.0), &heights).unwrap();
        assert!((fit.global_slope_mm_per_rad - DZ).abs() < 1e-5, "{}", fit.describe());
        assert!((fit.median_slope_mm_per_rad - DZ).abs() < 1e-5);
        assert!(fit.global_residual_rms_mm < 1e-5);
        assert_eq!((fit.valid_pixels, fit.points_used), (128, 768));
        // z = a + s·Φ reproduces the heights.
        let phi = stack(&heights, |_, _| DZ, 0.0);
        let (a, s) = (f64::from(fit.intercept_mm[(5, 3)]), f64::from(fit.slope_mm_per_rad[(5, 3)]));
        assert!((a + s * f64::from(phi[4][(5, 3)]) - heights[4]).abs() < 1e-5);

        // A sensitivity varying across the field, with phase noise of 0.01 rad.
        let var = |x: usize, _y: usize| DZ * (1.0 + 0.01 * x as f64);
        let noisy = stack(&heights, var, 0.01);
        let fit = calibrate_sensitivity(&noisy, &heights).unwrap();
        for x in [0, 7, 15] {
            let got = f64::from(fit.slope_mm_per_rad[(x, 4)]);
            assert!((got - var(x, 4)).abs() < 0.02 * var(x, 4), "x {x}: {got}");
        }
        // The per-pixel residuals are the phase noise in mm; the global fit adds the slope spread.
        let per_pixel = fit.residual_rms_overall_mm;
        assert!(per_pixel > 0.002 && per_pixel < 0.005, "{per_pixel}");
        assert!(fit.global_residual_rms_mm > per_pixel);
        assert!(matches!(fit.per_pixel(), Sensitivity::PerPixel(_)));
        assert_eq!(fit.global(), Sensitivity::Global(fit.global_slope_mm_per_rad));
        assert!(fit.describe().contains("µm/rad"));
        assert!(serde_json::to_string(&fit).unwrap().contains("global_slope_mm_per_rad"));
    }

    #[test]
    fn calibration_skips_nan_pixels() {
        let heights = [0.0, 0.1, 0.2];
        let mut phases = stack(&heights, |_, _| DZ, 0.0);
        phases[0][(0, 0)] = f32::NAN;
        phases[1][(1, 0)] = f32::NAN;
        phases[2][(1, 0)] = f32::NAN;
        let fit = calibrate_sensitivity(&phases, &heights).unwrap();
        assert_eq!(fit.points[(0, 0)], 2);
        assert!((f64::from(fit.slope_mm_per_rad[(0, 0)]) - DZ).abs() < 1e-4);
        assert!(fit.slope_mm_per_rad[(1, 0)].is_nan());
        assert_eq!(fit.valid_pixels, 127);
    }

    #[test]
    fn calibration_rejects_bad_input() {
        let one = stack(&[0.0], |_, _| DZ, 0.0);
        let e = calibrate_sensitivity(&one, &[0.0]).unwrap_err();
        assert_eq!(e.to_string(), "calibration heights: got 1, expected at least 2");
        let two = stack(&[0.0, 0.1], |_, _| DZ, 0.0);
        let e = calibrate_sensitivity(&two, &[0.0, 0.1, 0.2]).unwrap_err();
        assert_eq!(e.to_string(), "calibration phase images: got 2, expected 3, one per height");
        let e = calibrate_sensitivity(&two, &[0.1, 0.1]).unwrap_err();
        assert!(e.to_string().contains("at least two different heights"), "{e}");
        assert!(calibrate_sensitivity(&two, &[0.0, f64::NAN]).is_err());
        let mixed = vec![two[0].clone(), Image::new(3, 3, 0.0)];
        let e = calibrate_sensitivity(&mixed, &[0.0, 0.1]).unwrap_err();
        assert_eq!(e.to_string(), "phase image 1 is 3x3, phase image 0 is 16x8");
        let flat = vec![Image::new(2, 2, 1.0f32); 2];
        let e = calibrate_sensitivity(&flat, &[0.0, 0.1]).unwrap_err().to_string();
        assert!(e.starts_with("no pixel has a valid dz/dφ: none of the 4 pixels"), "{e}");
        // A phase that changes by 1e-9 rad per mm would be a slope of 1e9 mm/rad: no slope.
        let creep = vec![Image::new(2, 2, 1.0f32), Image::new(2, 2, 1.0f32 + 1e-7)];
        assert!(calibrate_sensitivity(&creep, &[0.0, 1000.0]).is_err());
    }
}
