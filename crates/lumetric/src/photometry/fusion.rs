//! Multi-exposure fusion: the frames of any codec, captured at several
//! exposures, fused per pixel into one linear radiance estimate per frame.
//!
//! # The rule
//!
//! For one pixel of one pattern the bracket gives samples `z_k` (grey levels)
//! at relative exposures `e_k` (1 = the camera's base exposure). Through the
//! camera response `f` (identity for a linear camera; else a table grey level →
//! relative radiance, see [`FusionOptions::response`]):
//!
//! - a sample is **saturated** when `z_k ≥ saturation` and is dropped;
//! - a sample is at the **noise floor** when `z_k < noise_floor`; it is dropped
//!   unless it is the pixel's longest unsaturated exposure (which always counts:
//!   a dark pixel is measured best by its longest exposure, and a noisy short
//!   sample must not outvote it);
//! - the radiance is `X = Σ f(z_k) / Σ e_k` over the samples kept: the
//!   maximum-likelihood estimate for shot-noise-limited samples (Robertson et
//!   al.'s estimator with weights proportional to the exposure, restricted to
//!   the unsaturated samples, the baseline of seed 1 §5);
//! - a pixel saturated at every exposure gets the largest value (65535), which
//!   the decoders read as saturated, as they do a 255 in an 8-bit frame.
//!
//! # The fused frames
//!
//! [`FrameStack::U16`] frames, which every decoder takes unchanged. The value is
//! `round(X · scale)` with `scale = min(e_max, 65535 · e_min / f(saturation))`:
//! one unit is one grey level of the **longest** exposure whenever the bracket's
//! range fits 16 bits (`e_max / e_min ≤ 257` for an 8-bit camera), otherwise
//! the brightest sample the shortest exposure can record maps to 65535.
//! [`Fused::units_per_dn`] gives units per grey level of the longest exposure
//! (1, or less when compressed): decoding thresholds given in grey levels of the
//! longest exposure are multiplied by it ([`Fused::gray_thresholds`]).

use crate::codec::gray::GrayThresholds;
use crate::codec::{Correspondence, Status};
use crate::frames::{FrameStack, FrameStackError};
use crate::hw::{HwError, ProCam};
use crate::image::Image;
use crate::limits::{self, Limit, LimitError};

/// Why a bracket cannot be captured or fused.
#[derive(Debug, thiserror::Error)]
pub enum FusionError {
    /// A parameter is out of range.
    #[error("{what}: {why}")]
    Parameter {
        /// The parameter, in the caller's spelling (e.g. `--exposures`).
        what: String,
        /// Its value and what was expected.
        why: String,
    },
    /// The frames of the exposures do not form one bracket.
    #[error("exposure {exposure}: {why}")]
    Bracket {
        /// The exposure whose frames differ.
        exposure: f64,
        /// How they differ from the first exposure's.
        why: String,
    },
    /// The rig failed (or cannot change its exposure).
    #[error(transparent)]
    Hw(#[from] HwError),
    /// The fused frames do not form one capture.
    #[error(transparent)]
    Frames(#[from] FrameStackError),
    /// A size over the limits policy.
    #[error(transparent)]
    Limit(#[from] LimitError),
}

/// How samples are weighted and read.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct FusionOptions {
    /// Grey level at and above which a sample is saturated; `None`: the frame
    /// type's largest value (255 or 65535).
    pub saturation: Option<f64>,
    /// Grey level below which a sample is at the noise floor (left out unless it is
    /// the pixel's longest unsaturated exposure); `None`: 1/16 of
    /// the saturation level (16 for an 8-bit camera).
    pub noise_floor: Option<f64>,
    /// Camera response: entry `z` is the relative radiance of grey level `z`
    /// (monotone increasing, one entry per grey level up to the saturation
    /// level at least). `None`: a linear camera, `f(z) = z`.
    pub response: Option<Vec<f64>>,
}

/// Fused frames and what went into them.
#[derive(Debug, Clone)]
pub struct Fused {
    /// One U16 frame per pattern (see the module docs for the scale).
    pub frames: FrameStack,
    /// Fused units per unit of `X` (grey levels at relative exposure 1 for a linear camera).
    pub scale: f64,
    /// The relative exposures, in capture order.
    pub exposures: Vec<f64>,
    /// Frames captured (or read): patterns × exposures.
    pub frames_in: usize,
    /// Frames per exposure (the codec's frame count).
    pub frames_per_exposure: usize,
    /// Saturation level used, grey levels.
    pub saturation: f64,
    /// Noise floor used, grey levels.
    pub noise_floor: f64,
    /// Per pixel, fused units per grey level of one sample's noise: `scale · √K / Σe`
    /// over the `K` samples kept, the largest over the frames (the brightest frame's,
    /// the noisiest). A threshold in grey levels of the camera is this many fused
    /// units at that pixel ([`tighten_to_pixel_noise`]).
    pub dn_scale: Image<f32>,
}

impl Fused {
    /// Fused units per grey level of the longest exposure (≤ 1).
    #[must_use]
    pub fn units_per_dn(&self) -> f64 {
        let e_max = self.exposures.iter().copied().fold(f64::MIN_POSITIVE, f64::max);
        self.scale / e_max
    }

    /// Gray thresholds given in grey levels of the longest exposure, in fused units.
    #[must_use]
    pub fn gray_thresholds(&self, t: GrayThresholds) -> GrayThresholds {
        let k = self.units_per_dn() as f32;
        GrayThresholds { shadow: t.shadow * k, contrast: t.contrast * k, global_ratio: t.global_ratio }
    }
}

/// Re-applies Gray thresholds given in grey levels of the camera at each pixel's
/// own noise scale (`dn_scale`, from [`Fused::dn_scale`]): a pixel decoded from the
/// fused frames with thresholds scaled to the longest exposure
/// ([`Fused::gray_thresholds`], the loosest) becomes [`Status::Shadow`] when its
/// white − black is at most `t.shadow · dn_scale`, and [`Status::LowContrast`]
/// (or [`Status::Saturated`] where the white is) when its weakest bit's margin is
/// below `t.contrast · dn_scale`. So a bright pixel measured in a short exposure
/// needs the margin, in grey levels of that exposure, that one exposure would need:
/// the same rule as a single-exposure scan, like for like. Only tightens.
pub fn tighten_to_pixel_noise(corr: &mut Correspondence, dn_scale: &Image<f32>, t: GrayThresholds) {
    if corr.status.size() != dn_scale.size() {
        return;
    }
    let status = corr.status.as_mut_slice();
    for (i, s) in status.iter_mut().enumerate() {
        if *s != Status::Valid as u8 {
            continue;
        }
        let u = dn_scale.as_slice()[i];
        let (texture, margin) = (corr.texture.as_slice()[i], corr.quality.as_slice()[i]);
        if texture <= t.shadow * u {
            *s = Status::Shadow as u8;
        } else if margin < t.contrast * u {
            *s = Status::LowContrast as u8;
        }
    }
}

/// Checks a list of relative exposures: 1 to 16 positive finite numbers, all different.
pub fn check_exposures(what: &str, exposures: &[f64]) -> Result<(), FusionError> {
    let bad = |why: String| Err(FusionError::Parameter { what: what.to_string(), why });
    if exposures.is_empty() {
        return bad("no exposure given, expected at least one (e.g. 1,4,16)".into());
    }
    if exposures.len() > 16 {
        return bad(format!("{} exposures, expected at most 16", exposures.len()));
    }
    if let Some(&e) = exposures.iter().find(|e| !(**e > 0.0 && e.is_finite())) {
        return bad(format!("an exposure must be a positive number, got {e}"));
    }
    for (i, a) in exposures.iter().enumerate() {
        if exposures[..i].contains(a) {
            return bad(format!("exposure {a} is given twice"));
        }
    }
    Ok(())
}

/// Fuses one pixel: samples `(z, e)` (grey level, relative exposure) through
/// `response` (None: linear). Returns `None` when every sample is saturated,
/// else the radiance `X` of the module docs' rule.
#[must_use]
pub fn fuse_pixel(samples: &[(f64, f64)], saturation: f64, noise_floor: f64, response: Option<&[f64]>) -> Option<f64> {
    fuse_pixel_kept(samples, saturation, noise_floor, response).map(|(x, _, _)| x)
}

/// [`fuse_pixel`] with the samples it kept: `(X, count, Σ e)`.
fn fuse_pixel_kept(
    samples: &[(f64, f64)],
    saturation: f64,
    noise_floor: f64,
    response: Option<&[f64]>,
) -> Option<(f64, u32, f64)> {
    let f = |z: f64| match response {
        None => z,
        Some(r) => lookup(r, z),
    };
    // The longest unsaturated exposure always counts: at the noise floor it is
    // still the best-exposed sample, and shorter ones there would only add noise.
    let longest = samples.iter().filter(|(z, _)| *z < saturation).map(|&(_, e)| e).fold(f64::NAN, f64::max);
    if longest.is_nan() {
        return None;
    }
    let (mut num, mut den, mut kept) = (0.0, 0.0, 0u32);
    for &(z, e) in samples {
        if z < saturation && (e == longest || z >= noise_floor) {
            num += f(z);
            den += e;
            kept += 1;
        }
    }
    Some((num / den, kept, den))
}

/// `r[z]` with linear interpolation for fractional `z`, clamped to the table.
fn lookup(r: &[f64], z: f64) -> f64 {
    let Some(&last) = r.last() else { return z };
    if z.is_nan() || z <= 0.0 {
        return r.first().copied().unwrap_or(0.0);
    }
    let i = z.floor();
    let t = z - i;
    // A grey level past the table takes its last entry.
    let i = i as usize;
    match (r.get(i), r.get(i + 1)) {
        (Some(&a), Some(&b)) => a + t * (b - a),
        (Some(&a), None) => a,
        _ => last,
    }
}

/// Borrowed samples of one frame.
enum Samples<'a> {
    U8(&'a [u8]),
    U16(&'a [u16]),
}

impl Samples<'_> {
    fn get(&self, i: usize) -> f64 {
        match self {
            Samples::U8(s) => s.get(i).map_or(0.0, |&v| f64::from(v)),
            Samples::U16(s) => s.get(i).map_or(0.0, |&v| f64::from(v)),
        }
    }
}

fn samples(stack: &FrameStack, i: usize) -> Option<Samples<'_>> {
    match stack {
        FrameStack::U8(v) => v.get(i).map(|f| Samples::U8(f.as_slice())),
        FrameStack::U16(v) => v.get(i).map(|f| Samples::U16(f.as_slice())),
    }
}

/// Fuses `brackets[k]` (all frames of the codec at `exposures[k]`, the same
/// frames in the same order at every exposure) into one U16 frame per pattern.
pub fn fuse(brackets: &[FrameStack], exposures: &[f64], opts: &FusionOptions) -> Result<Fused, FusionError> {
    check_exposures("exposures", exposures)?;
    if brackets.len() != exposures.len() {
        return Err(FusionError::Parameter {
            what: "exposures".into(),
            why: format!(
                "{} exposures for {} sets of frames, expected one set per exposure",
                exposures.len(),
                brackets.len()
            ),
        });
    }
    let Some(first) = brackets.first() else {
        return Err(FusionError::Parameter { what: "exposures".into(), why: "no frames".into() });
    };
    let (n, size, max_value) = (first.len(), first.size(), first.max_value());
    for (b, &e) in brackets.iter().zip(exposures).skip(1) {
        if b.len() != n {
            return Err(FusionError::Bracket {
                exposure: e,
                why: format!("{} frames, the first exposure has {n}", b.len()),
            });
        }
        if b.size() != size {
            let ((w, h), (w0, h0)) = (b.size(), size);
            return Err(FusionError::Bracket {
                exposure: e,
                why: format!("frames are {w}x{h}, the first exposure's {w0}x{h0}"),
            });
        }
    }
    let (w, h) = size;
    limits::check_product(
        &format!("{n} fused frames of {w}x{h}"),
        &[
            u64::try_from(n).unwrap_or(u64::MAX),
            u64::try_from(w).unwrap_or(u64::MAX),
            u64::try_from(h).unwrap_or(u64::MAX),
            2,
        ],
        Limit::CaptureBytes,
    )?;
    let saturation = opts.saturation.unwrap_or(f64::from(max_value));
    if !(saturation > 0.0 && saturation.is_finite()) {
        return Err(FusionError::Parameter {
            what: "saturation".into(),
            why: format!("must be a positive number, got {saturation}"),
        });
    }
    let noise_floor = opts.noise_floor.unwrap_or(saturation / 16.0);
    if !(noise_floor >= 0.0 && noise_floor < saturation) {
        return Err(FusionError::Parameter {
            what: "noise floor".into(),
            why: format!("{noise_floor}, expected a grey level from 0 to below the saturation level {saturation}"),
        });
    }
    let response = opts.response.as_deref();
    if let Some(r) = response {
        check_response(r, saturation)?;
    }
    let f_sat = response.map_or(saturation, |r| lookup(r, saturation));
    let e_min = exposures.iter().copied().fold(f64::INFINITY, f64::min);
    let e_max = exposures.iter().copied().fold(0.0, f64::max);
    let scale = e_max.min(65535.0 * e_min / f_sat);
    let mut frames = Vec::with_capacity(n);
    let mut buf: Vec<(f64, f64)> = Vec::with_capacity(exposures.len());
    // Per pixel, the largest fused units per grey level of read noise over the frames.
    let mut dn_scale = vec![(scale / e_max) as f32; w * h];
    for i in 0..n {
        let srcs: Vec<Samples<'_>> = brackets.iter().filter_map(|b| samples(b, i)).collect();
        let mut out = vec![0u16; w * h];
        for (p, (o, u)) in out.iter_mut().zip(dn_scale.iter_mut()).enumerate() {
            buf.clear();
            buf.extend(srcs.iter().zip(exposures).map(|(s, &e)| (s.get(p), e)));
            *o = match fuse_pixel_kept(&buf, saturation, noise_floor, response) {
                Some((x, kept, sum_e)) => {
                    // X = Σz / Σe over `kept` samples: its noise is √kept/Σe grey levels of one sample.
                    *u = u.max((scale * f64::from(kept).sqrt() / sum_e) as f32);
                    // Clamped to the range first: the cast cannot wrap.
                    (x * scale).round().clamp(0.0, 65534.0) as u16
                }
                None => u16::MAX,
            };
        }
        frames.push(crate::frames::Frame::U16(Image::from_vec(w, h, out).map_err(|_| FusionError::Parameter {
            what: "frames".into(),
            why: "frame buffer does not match its size".into(),
        })?));
    }
    let dn_scale = Image::from_vec(w, h, dn_scale).map_err(|_| FusionError::Parameter {
        what: "frames".into(),
        why: "frame buffer does not match its size".into(),
    })?;
    Ok(Fused {
        frames: FrameStack::from_frames(frames, &[])?,
        dn_scale,
        scale,
        exposures: exposures.to_vec(),
        frames_in: n.saturating_mul(exposures.len()),
        frames_per_exposure: n,
        saturation,
        noise_floor,
    })
}

fn check_response(r: &[f64], saturation: f64) -> Result<(), FusionError> {
    let bad = |why: String| Err(FusionError::Parameter { what: "camera response".into(), why });
    let need = saturation.ceil();
    if (r.len() as f64) < need {
        return bad(format!("{} entries, expected one per grey level up to the saturation level {need}", r.len()));
    }
    if let Some(v) = r.iter().find(|v| !(v.is_finite() && **v >= 0.0)) {
        return bad(format!("an entry is {v}, expected a radiance >= 0"));
    }
    if let Some(i) = r.windows(2).position(|p| p[1] <= p[0]) {
        return bad(format!("entry {} is not above entry {i}, expected a strictly increasing curve", i + 1));
    }
    Ok(())
}

/// Captures `patterns` at each of `exposures`: all patterns at the first
/// exposure, then all at the second, … (one exposure change per exposure, the
/// order hardware prefers), and puts the rig's exposure back as it was. Returns
/// one set of frames per exposure.
pub fn capture_exposures(
    rig: &mut dyn ProCam,
    patterns: &[Image<u8>],
    exposures: &[f64],
) -> Result<Vec<FrameStack>, FusionError> {
    check_exposures("exposures", exposures)?;
    let (cw, ch) = rig.camera_size();
    limits::check_product(
        &format!("a bracket of {} exposures of {} frames of {cw}x{ch}", exposures.len(), patterns.len()),
        &[
            u64::try_from(exposures.len()).unwrap_or(u64::MAX),
            u64::try_from(patterns.len()).unwrap_or(u64::MAX),
            u64::from(cw),
            u64::from(ch),
            2,
        ],
        Limit::CaptureBytes,
    )?;
    let before = rig.exposure();
    let mut brackets = Vec::with_capacity(exposures.len());
    let mut result = Ok(());
    for &e in exposures {
        if let Err(err) = rig.set_exposure(e) {
            result = Err(err);
            break;
        }
        match crate::hw::scan(rig, patterns) {
            Ok(s) => brackets.push(s),
            Err(err) => {
                result = Err(err);
                break;
            }
        }
    }
    if let Some(b) = before {
        // Put the rig back as it was even when a capture failed; the first error wins.
        let restored = rig.set_exposure(b);
        result = result.and(restored);
    }
    result?;
    Ok(brackets)
}

/// [`capture_exposures`], then [`fuse`] (the saturation level from the rig when
/// it reports one and `opts` does not set it). Returns the fused frames and the
/// number of frames captured.
pub fn capture_bracketed(
    rig: &mut dyn ProCam,
    patterns: &[Image<u8>],
    exposures: &[f64],
    opts: &FusionOptions,
) -> Result<(Fused, usize), FusionError> {
    let brackets = capture_exposures(rig, patterns, exposures)?;
    let mut o = opts.clone();
    if o.saturation.is_none() {
        o.saturation = rig.saturation_level().map(f64::from);
    }
    let fused = fuse(&brackets, exposures, &o)?;
    let count = fused.frames_in;
    Ok((fused, count))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::frames::Frame;

    /// The oracle: a camera of known radiance per pixel, clipping and a noise floor.
    fn camera(radiance: &[f64], e: f64, max: f64) -> FrameStack {
        let img = Image::from_vec(radiance.len(), 1, radiance.iter().map(|x| (x * e).round().min(max) as u8).collect())
            .unwrap();
        FrameStack::from_frames(vec![Frame::U8(img)], &[]).unwrap()
    }

    #[test]
    fn pixel_rule_drops_saturated_and_floor_samples() {
        // X = 10 at exposures 1, 4, 16, 64: samples 10, 40, 160, 640 -> 255 (saturated).
        let s = [(10.0, 1.0), (40.0, 4.0), (160.0, 16.0), (255.0, 64.0)];
        assert_eq!(fuse_pixel(&s, 255.0, 16.0, None), Some(200.0 / 20.0));
        // The floor sample (10 < 16) is dropped: a noisy low sample would pull the estimate.
        let s = [(13.0, 1.0), (40.0, 4.0), (160.0, 16.0)];
        assert_eq!(fuse_pixel(&s, 255.0, 16.0, None), Some(10.0));
        // Everything below the floor: the longest exposure alone.
        let s = [(1.0, 1.0), (5.0, 4.0)];
        assert_eq!(fuse_pixel(&s, 255.0, 16.0, None), Some(5.0 / 4.0));
        // A short sample pushed over the floor by noise is outweighed by the long one:
        // truth 0.2 at exposures 10 and 100 read as 18 (noise) and 8.
        let x = fuse_pixel(&[(18.0, 10.0), (8.0, 100.0)], 255.0, 16.0, None).unwrap();
        assert!((x - 26.0 / 110.0).abs() < 1e-12 && x < 0.25, "{x}");
        // The long sample at the floor is kept, not replaced by the noisy short one.
        assert_ne!(fuse_pixel(&[(18.0, 10.0), (8.0, 100.0)], 255.0, 16.0, None), Some(1.8));
        // Everything saturated.
        assert_eq!(fuse_pixel(&[(255.0, 1.0), (255.0, 4.0)], 255.0, 16.0, None), None);
        // Through a response: f(z) = z² / 255.
        let r: Vec<f64> = (0..256).map(|z| f64::from(z * z) / 255.0).collect();
        let x = fuse_pixel(&[(100.0, 2.0), (255.0, 8.0)], 255.0, 16.0, Some(&r)).unwrap();
        assert!((x - 10000.0 / 255.0 / 2.0).abs() < 1e-9, "{x}");
    }

    #[test]
    fn fused_frames_recover_radiance_beyond_any_single_exposure() {
        // Radiances spanning 2000:1 (0.1 .. 200 grey levels at exposure 1).
        let radiance = [0.1, 0.5, 2.0, 7.0, 30.0, 120.0, 200.0, 400.0];
        let exposures = [1.0, 8.0, 64.0];
        let brackets: Vec<FrameStack> = exposures.iter().map(|&e| camera(&radiance, e, 255.0)).collect();
        let fused = fuse(&brackets, &exposures, &FusionOptions::default()).unwrap();
        assert_eq!((fused.frames_in, fused.frames_per_exposure), (3, 1));
        assert_eq!(fused.scale, 64.0, "64/1 fits 16 bits: one unit per grey level of the longest exposure");
        assert_eq!(fused.units_per_dn(), 1.0);
        let f = fused.frames.frame_f32(0).unwrap();
        for (p, &x) in radiance.iter().enumerate() {
            let got = f64::from(f.as_slice()[p]) / fused.scale;
            let want = if x * 1.0 >= 255.0 { f64::NAN } else { x };
            if want.is_nan() {
                assert_eq!(f.as_slice()[p], 65535.0, "saturated everywhere -> 65535");
            } else {
                // Rounding of each sample to a grey level: at most ½ / e of the kept exposure.
                assert!((got - want).abs() <= 0.5 / 1.0 + 1e-9 && (got - want).abs() / want < 0.1, "{x}: {got}");
            }
        }
        // 0.1 is recovered to 1/64 grey level from the longest exposure alone.
        assert!((f64::from(f.as_slice()[0]) / 64.0 - 0.1).abs() < 0.01);
        // A wide bracket is compressed: 65535 is saturation at the shortest exposure.
        let exposures = [1.0, 16.0, 256.0, 4096.0];
        let brackets: Vec<FrameStack> = exposures.iter().map(|&e| camera(&radiance, e, 255.0)).collect();
        let fused = fuse(&brackets, &exposures, &FusionOptions::default()).unwrap();
        assert_eq!(fused.scale, 257.0);
        assert!((fused.units_per_dn() - 257.0 / 4096.0).abs() < 1e-12);
        let t = fused.gray_thresholds(GrayThresholds::default());
        assert!((t.shadow - 40.0 * 257.0 / 4096.0).abs() < 1e-4);
        let f = fused.frames.frame_f32(0).unwrap();
        assert_eq!(f.as_slice()[6], 51400.0, "200 at exposure 1 = 200 · 257");
    }

    #[test]
    fn bad_brackets_and_exposures_are_named() {
        let a = camera(&[1.0, 2.0], 1.0, 255.0);
        let b = camera(&[1.0, 2.0, 3.0], 1.0, 255.0);
        let e = fuse(&[a.clone(), b], &[1.0, 4.0], &FusionOptions::default()).unwrap_err().to_string();
        assert_eq!(e, "exposure 4: frames are 3x1, the first exposure's 2x1");
        let e = fuse(std::slice::from_ref(&a), &[1.0, 4.0], &FusionOptions::default()).unwrap_err().to_string();
        assert!(e.contains("2 exposures for 1 sets of frames"), "{e}");
        for (ex, want) in [
            (vec![1.0, -4.0], "--exposures: an exposure must be a positive number, got -4"),
            (vec![1.0, f64::NAN], "--exposures: an exposure must be a positive number, got NaN"),
            (vec![0.0], "--exposures: an exposure must be a positive number, got 0"),
            (vec![2.0, 2.0], "--exposures: exposure 2 is given twice"),
            (vec![], "--exposures: no exposure given, expected at least one (e.g. 1,4,16)"),
        ] {
            assert_eq!(check_exposures("--exposures", &ex).unwrap_err().to_string(), want);
        }
        assert!(check_exposures("--exposures", &[1.0; 17]).unwrap_err().to_string().contains("at most 16"));
        let bad = FusionOptions { response: Some(vec![0.0, 1.0, 1.0]), saturation: Some(2.0), ..Default::default() };
        let e = fuse(&[a], &[1.0], &bad).unwrap_err().to_string();
        assert_eq!(e, "camera response: entry 2 is not above entry 1, expected a strictly increasing curve");
    }
}
