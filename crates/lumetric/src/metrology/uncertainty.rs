//! Random phase error: the estimators, per-pixel σ_φ maps, σ(I) from repeated
//! frames, and a Monte-Carlo validation of the estimators.
//!
//! For N-step phase shifting with shifts δ_k = 2πk/N and independent Gaussian
//! intensity noise σ_I on every sample, first-order propagation through
//! φ = atan2(−Σ I_k sin δ_k, Σ I_k cos δ_k) gives, at any phase,
//!
//! σ_φ = σ_I · √(2/N) / B = 2·√(2/N) · σ_I / I_pp,    I_pp = 2B,
//!
//! and rounding to integer grey levels of step q adds q²/12 to σ_I²
//! ([`sigma_phase_exact`], the default). The seed's regression estimator
//! σ̂ = √3 · σ_I / I_pp ([`sigma_phase_seed`]) is 6 % above the exact value for
//! N = 3 and ignores quantisation (so it under-states σ_φ by up to 65 % when
//! σ_I ≪ 1 grey level). Both are first-order: once σ_φ exceeds about 0.2 rad
//! (I_pp of a few grey levels) the phase error grows heavy tails and the
//! measured spread rises above the linear prediction, by 10–20 % at I_pp = 5
//! with σ_I ≥ 1 (`examples/estimator_table.rs` prints the table).

use serde::Serialize;

use super::rng::SplitMix;
use super::MetrologyError;
use crate::codec::phase::PhaseStepper;
use crate::image::Image;
use std::f64::consts::{PI, TAU};

/// Which random-phase-error estimator to use.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize)]
pub enum Estimator {
    /// The exact N-step propagation with quantisation, [`sigma_phase_exact`].
    #[default]
    Exact,
    /// The seed's regression σ̂ = √3·σ_I/I_pp, [`sigma_phase_seed`] (N = 3, no quantisation term).
    Seed,
}

impl Estimator {
    /// σ_φ (rad) for `steps` samples of noise `sigma_i` and quantisation step `q`
    /// (grey levels) at peak-to-peak `i_pp`. [`Estimator::Seed`] ignores `steps` and `q`.
    #[must_use]
    pub fn sigma_phase(self, steps: u32, sigma_i: f64, i_pp: f64, q: f64) -> f64 {
        match self {
            Self::Exact => sigma_phase_exact(steps, sigma_i, i_pp, q),
            Self::Seed => sigma_phase_seed(sigma_i, i_pp),
        }
    }
}

/// The exact first-order random phase error of N-step phase shifting, rad:
/// `2·√(2/N)·√(σ_I² + q²/12) / I_pp`.
///
/// `sigma_i` is the intensity noise and `i_pp` the perceived peak-to-peak
/// intensity, both in grey levels; `q` is the quantisation step (1 for integer
/// frames, 0 to ignore it). NaN when `steps < 3`, `i_pp ≤ 0` or an input is
/// negative or not finite (a pixel without a usable fringe has no σ_φ).
///
/// ```
/// use lumetric::metrology::uncertainty::sigma_phase_exact;
/// // N = 3: 1.633·σ_I/I_pp.
/// assert!((sigma_phase_exact(3, 1.5, 90.0, 0.0) - 0.027217).abs() < 1e-5);
/// ```
#[must_use]
pub fn sigma_phase_exact(steps: u32, sigma_i: f64, i_pp: f64, q: f64) -> f64 {
    let ok = steps >= 3 && sigma_i >= 0.0 && q >= 0.0 && i_pp > 0.0 && sigma_i.is_finite() && q.is_finite();
    if !ok || !i_pp.is_finite() {
        return f64::NAN;
    }
    2.0 * (2.0 / f64::from(steps)).sqrt() * (sigma_i * sigma_i + q * q / 12.0).sqrt() / i_pp
}

/// The seed's estimator σ̂(Δφ) = √3 · σ_I / I_pp, rad (fitted by regression for
/// N = 3). NaN when `i_pp ≤ 0` or an input is negative or not finite.
///
/// ```
/// use lumetric::metrology::uncertainty::sigma_phase_seed;
/// // The seed's worked example: σ_I ≈ 1.5, I_pp ≈ 90 → 0.029 rad ("≈ 0.03").
/// assert!((sigma_phase_seed(1.5, 90.0) - 0.028868).abs() < 1e-5);
/// ```
#[must_use]
pub fn sigma_phase_seed(sigma_i: f64, i_pp: f64) -> f64 {
    if !(sigma_i >= 0.0 && sigma_i.is_finite() && i_pp > 0.0 && i_pp.is_finite()) {
        return f64::NAN;
    }
    3f64.sqrt() * sigma_i / i_pp
}

/// A per-pixel σ_φ map (rad) from a modulation image B (grey levels, as in
/// `PhaseMaps::modulation` of the top fringe count): I_pp = 2B per pixel. NaN
/// where B is not finite or not positive.
#[must_use]
pub fn sigma_phase_map(modulation: &Image<f32>, steps: u32, sigma_i: f64, q: f64, estimator: Estimator) -> Image<f32> {
    modulation.map(|&b| {
        if b.is_finite() && b > 0.0 {
            estimator.sigma_phase(steps, sigma_i, 2.0 * f64::from(b), q) as f32
        } else {
            f32::NAN
        }
    })
}

/// Intensity noise measured from repeated frames of a static scene.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct NoiseEstimate {
    /// Pooled temporal standard deviation, grey levels: √(mean over pixels of
    /// the unbiased (n − 1) per-pixel variance), over pixels finite in every frame.
    pub sigma_dn: f64,
    /// Per-pixel temporal standard deviation (n − 1), grey levels; NaN where a
    /// frame holds a non-finite sample.
    #[serde(skip)]
    pub per_pixel: Image<f32>,
    /// Frames used.
    pub frames: usize,
    /// Pixels pooled into `sigma_dn`.
    pub pixels: usize,
}

impl NoiseEstimate {
    /// One readable sentence with units.
    #[must_use]
    pub fn describe(&self) -> String {
        format!(
            "Intensity noise σ(I) = {:.3} grey levels (pooled temporal standard deviation over {} pixels \
             and {} frames of a static scene).",
            self.sigma_dn, self.pixels, self.frames
        )
    }
}

/// σ(I) from `frames` (at least 2, all the same size) of a static scene.
///
/// Saturated or clipped pixels under-state the noise: mask them (set them to
/// NaN) first, or choose an exposure that avoids them.
pub fn intensity_noise(frames: &[Image<f32>]) -> Result<NoiseEstimate, MetrologyError> {
    if frames.len() < 2 {
        return Err(MetrologyError::Count {
            what: "frames of the static scene".into(),
            got: frames.len(),
            want: "at least 2".into(),
        });
    }
    let size = frames[0].size();
    for (i, f) in frames.iter().enumerate().skip(1) {
        if f.size() != size {
            return Err(MetrologyError::size(format!("frame {i}"), f.size(), "frame 0", size));
        }
    }
    let n = frames.len() as f64;
    let mut sum_var = 0f64;
    let mut pixels = 0usize;
    let per_pixel: Vec<f32> = (0..frames[0].len())
        .map(|p| {
            let mut mean = 0f64;
            for f in frames {
                mean += f64::from(f.as_slice()[p]);
            }
            mean /= n;
            if !mean.is_finite() {
                return f32::NAN;
            }
            let var = frames.iter().map(|f| (f64::from(f.as_slice()[p]) - mean).powi(2)).sum::<f64>() / (n - 1.0);
            sum_var += var;
            pixels += 1;
            var.sqrt() as f32
        })
        .collect();
    if pixels == 0 {
        return Err(MetrologyError::Count {
            what: "pixels finite in every frame".into(),
            got: 0,
            want: "at least 1".into(),
        });
    }
    let per_pixel = Image::from_vec(size.0, size.1, per_pixel)
        .map_err(|e| MetrologyError::param("per-pixel noise buffer", e, "width·height samples"))?;
    Ok(NoiseEstimate { sigma_dn: (sum_var / pixels as f64).sqrt(), per_pixel, frames: frames.len(), pixels })
}

/// The offset A of the validation samples, grey levels: mid-range of 8 bits.
pub const VALIDATION_OFFSET_DN: f64 = 128.0;

/// The largest I_pp the validation simulates: with A = 128 the noiseless samples
/// stay within 3..253, inside the 8-bit range 0..255.
pub const VALIDATION_MAX_IPP: f64 = 250.0;

/// One point of the estimator validation.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct ValidationRow {
    /// Intensity noise σ_I simulated, grey levels.
    pub sigma_i: f64,
    /// Peak-to-peak intensity I_pp simulated, grey levels.
    pub i_pp: f64,
    /// Measured standard deviation of the wrapped phase error, rad.
    pub measured_sigma_rad: f64,
    /// [`sigma_phase_exact`] with q = 1, rad.
    pub exact_rad: f64,
    /// [`sigma_phase_seed`], rad.
    pub seed_rad: f64,
}

impl ValidationRow {
    /// Relative error of the exact estimator against the measurement.
    #[must_use]
    pub fn rel_error_exact(&self) -> f64 {
        (self.exact_rad - self.measured_sigma_rad) / self.measured_sigma_rad
    }

    /// Relative error of the seed's estimator against the measurement.
    #[must_use]
    pub fn rel_error_seed(&self) -> f64 {
        (self.seed_rad - self.measured_sigma_rad) / self.measured_sigma_rad
    }
}

/// Monte-Carlo validation of the estimators on the grid `grid_sigma` × `grid_ipp`.
///
/// Each of `trials` draws per grid point takes a phase φ uniform in [−π, π),
/// samples `I_k = A + (I_pp/2)·cos(φ + 2πk/N) + n_k`, n_k Gaussian of σ_I, with
/// A = [`VALIDATION_OFFSET_DN`], **rounds them to integers and clips them to
/// 0..255** (an 8-bit camera, so the exact estimator is compared with q = 1),
/// decodes with [`PhaseStepper`], and records φ_est − φ wrapped to (−π, π].
/// The row's measured σ is the standard deviation (n − 1) of those errors.
/// Points with I_pp > [`VALIDATION_MAX_IPP`] are left out. Each grid point has its
/// own stream derived from `seed` and its position, so a row does not depend
/// on the rest of the grid.
pub fn validate_estimator(
    grid_sigma: &[f64],
    grid_ipp: &[f64],
    steps: u32,
    trials: usize,
    seed: u64,
) -> Result<Vec<ValidationRow>, MetrologyError> {
    if steps < 3 {
        return Err(MetrologyError::param("steps", steps, "at least 3"));
    }
    crate::limits::check("validation steps", u64::from(steps), crate::limits::Limit::Steps)?;
    if trials < 2 {
        return Err(MetrologyError::param("trials", trials, "at least 2"));
    }
    if let Some(s) = grid_sigma.iter().find(|s| !(s.is_finite() && **s >= 0.0)) {
        return Err(MetrologyError::param("grid_sigma entry", s, "finite and ≥ 0 grey levels"));
    }
    if let Some(p) = grid_ipp.iter().find(|p| !(p.is_finite() && **p > 0.0)) {
        return Err(MetrologyError::param("grid_ipp entry", p, "finite and > 0 grey levels"));
    }
    let stepper = PhaseStepper::new(steps);
    let deltas: Vec<f64> = (0..steps).map(|k| TAU * f64::from(k) / f64::from(steps)).collect();
    let mut samples = vec![0f32; steps as usize];
    let mut rows = Vec::new();
    for (i, &sigma_i) in grid_sigma.iter().enumerate() {
        for (j, &i_pp) in grid_ipp.iter().enumerate() {
            if i_pp > VALIDATION_MAX_IPP {
                continue;
            }
            let point = ((i as u64) << 32) | j as u64;
            let mut rng = SplitMix::new(seed ^ point.wrapping_mul(0xD1B5_4A32_D192_ED03));
            let (mut sum, mut sum2) = (0f64, 0f64);
            for _ in 0..trials {
                let phi = -PI + TAU * rng.uniform();
                for (s, d) in samples.iter_mut().zip(&deltas) {
                    let v = VALIDATION_OFFSET_DN + 0.5 * i_pp * (phi + d).cos() + sigma_i * rng.normal();
                    *s = v.round().clamp(0.0, 255.0) as f32;
                }
                let e = wrap_pi(f64::from(stepper.eval(&samples).0) - phi);
                sum += e;
                sum2 += e * e;
            }
            let n = trials as f64;
            let var = (sum2 - sum * sum / n) / (n - 1.0);
            rows.push(ValidationRow {
                sigma_i,
                i_pp,
                measured_sigma_rad: var.max(0.0).sqrt(),
                exact_rad: sigma_phase_exact(steps, sigma_i, i_pp, 1.0),
                seed_rad: sigma_phase_seed(sigma_i, i_pp),
            });
        }
    }
    Ok(rows)
}

/// An angle wrapped to (−π, π].
#[must_use]
#[inline]
fn wrap_pi(a: f64) -> f64 {
    let w = a - TAU * (a / TAU).round();
    if w <= -PI {
        w + TAU
    } else {
        w
    }
}

/// How well the estimators predict the measured σ over a validation grid.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct ValidationSummary {
    /// Grid points.
    pub points: usize,
    /// Pearson correlation of measured σ and the exact estimator.
    pub correlation: f64,
    /// Pearson correlation of measured σ and the seed's estimator.
    pub correlation_seed: f64,
    /// Mean of |exact − measured| / measured.
    pub mean_abs_rel_error_exact: f64,
    /// Mean of |seed − measured| / measured.
    pub mean_abs_rel_error_seed: f64,
    /// Largest |exact − measured| / measured.
    pub max_abs_rel_error_exact: f64,
}

impl ValidationSummary {
    /// One readable sentence.
    #[must_use]
    pub fn describe(&self) -> String {
        format!(
            "Over {} grid points the exact estimator correlates with the measured phase error at r = {:.4} \
             with a mean absolute relative error of {:.2} % (worst {:.1} %); the seed's √3 estimator: \
             r = {:.4}, {:.2} %.",
            self.points,
            self.correlation,
            100.0 * self.mean_abs_rel_error_exact,
            100.0 * self.max_abs_rel_error_exact,
            self.correlation_seed,
            100.0 * self.mean_abs_rel_error_seed
        )
    }
}

/// The correlation and mean relative errors of validation `rows`; NaN fields
/// for fewer than 2 rows.
#[must_use]
pub fn summary(rows: &[ValidationRow]) -> ValidationSummary {
    let n = rows.len() as f64;
    let mean_abs = |f: &dyn Fn(&ValidationRow) -> f64| rows.iter().map(|r| f(r).abs()).sum::<f64>() / n;
    let max_abs = rows.iter().map(|r| r.rel_error_exact().abs()).fold(f64::NAN, f64::max);
    let measured: Vec<f64> = rows.iter().map(|r| r.measured_sigma_rad).collect();
    let exact: Vec<f64> = rows.iter().map(|r| r.exact_rad).collect();
    let seed: Vec<f64> = rows.iter().map(|r| r.seed_rad).collect();
    let nan_if_few = |v: f64| if rows.len() < 2 { f64::NAN } else { v };
    ValidationSummary {
        points: rows.len(),
        correlation: nan_if_few(pearson(&measured, &exact)),
        correlation_seed: nan_if_few(pearson(&measured, &seed)),
        mean_abs_rel_error_exact: nan_if_few(mean_abs(&ValidationRow::rel_error_exact)),
        mean_abs_rel_error_seed: nan_if_few(mean_abs(&ValidationRow::rel_error_seed)),
        max_abs_rel_error_exact: nan_if_few(max_abs),
    }
}

/// Pearson correlation of two equally long series.
fn pearson(a: &[f64], b: &[f64]) -> f64 {
    let n = a.len() as f64;
    let ma = a.iter().sum::<f64>() / n;
    let mb = b.iter().sum::<f64>() / n;
    let (mut sab, mut saa, mut sbb) = (0f64, 0f64, 0f64);
    for (x, y) in a.iter().zip(b) {
        sab += (x - ma) * (y - mb);
        saa += (x - ma) * (x - ma);
        sbb += (y - mb) * (y - mb);
    }
    sab / (saa * sbb).sqrt()
}

/// `n` values evenly spaced from `lo` to `hi` inclusive (a validation grid axis).
#[must_use]
pub fn linspace(lo: f64, hi: f64, n: usize) -> Vec<f64> {
    match n {
        0 => Vec::new(),
        1 => vec![lo],
        _ => (0..n).map(|i| lo + (hi - lo) * i as f64 / (n - 1) as f64).collect(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn validation_steps_over_the_limit_are_refused() {
        let e = validate_estimator(&[1.0], &[90.0], u32::MAX, 10, 1).unwrap_err().to_string();
        assert!(e.contains("--limit steps="), "{e}");
    }

    #[test]
    fn estimators_match_their_formulas_and_reject_bad_input() {
        // N = 3: 2·√(2/3) = 1.63299.
        assert!((sigma_phase_exact(3, 1.0, 1.0, 0.0) - 1.632_993).abs() < 1e-6);
        // N = 4: 2·√(1/2) = √2; q = 1 adds 1/12 to σ².
        let s = sigma_phase_exact(4, 0.5, 100.0, 1.0);
        assert!((s - 2f64.sqrt() * (0.25f64 + 1.0 / 12.0).sqrt() / 100.0).abs() < 1e-12);
        assert!((sigma_phase_seed(3.0, 30.0) - 3f64.sqrt() / 10.0).abs() < 1e-12);
        assert!(sigma_phase_exact(2, 1.0, 10.0, 0.0).is_nan());
        assert!(sigma_phase_exact(3, 1.0, 0.0, 0.0).is_nan());
        assert!(sigma_phase_exact(3, -1.0, 10.0, 0.0).is_nan());
        assert!(sigma_phase_seed(1.0, f64::NAN).is_nan());
        assert_eq!(Estimator::Seed.sigma_phase(7, 1.5, 90.0, 1.0), sigma_phase_seed(1.5, 90.0));
        assert_eq!(Estimator::default(), Estimator::Exact);
    }

    #[test]
    fn sigma_map_uses_twice_the_modulation_and_masks_bad_pixels() {
        let b = Image::from_vec(4, 1, vec![45.0, 0.0, f32::NAN, -3.0]).unwrap();
        let m = sigma_phase_map(&b, 3, 1.5, 0.0, Estimator::Exact);
        assert!((f64::from(m[(0, 0)]) - sigma_phase_exact(3, 1.5, 90.0, 0.0)).abs() < 1e-7);
        assert!(m[(1, 0)].is_nan() && m[(2, 0)].is_nan() && m[(3, 0)].is_nan());
        let ms = sigma_phase_map(&b, 3, 1.5, 0.0, Estimator::Seed);
        assert!((f64::from(ms[(0, 0)]) - sigma_phase_seed(1.5, 90.0)).abs() < 1e-7);
    }

    #[test]
    fn intensity_noise_recovers_the_simulated_sigma() {
        let mut rng = SplitMix::new(3);
        let frames: Vec<Image<f32>> =
            (0..8).map(|_| Image::from_fn(64, 32, |x, _| (50.0 + x as f64 + 2.0 * rng.normal()) as f32)).collect();
        let est = intensity_noise(&frames).unwrap();
        assert!((est.sigma_dn - 2.0).abs() < 0.05, "σ {}", est.sigma_dn);
        assert_eq!((est.frames, est.pixels), (8, 64 * 32));
        assert!(est.describe().contains("grey levels"));
        // Two frames differing by ±1 at one pixel: unbiased std √2.
        let a = Image::from_vec(2, 1, vec![10.0, f32::NAN]).unwrap();
        let b = Image::from_vec(2, 1, vec![12.0, 5.0]).unwrap();
        let e = intensity_noise(&[a, b]).unwrap();
        assert!((e.sigma_dn - 2f64.sqrt()).abs() < 1e-9);
        assert!(e.per_pixel[(1, 0)].is_nan());
        assert_eq!(e.pixels, 1);
    }

    #[test]
    fn intensity_noise_rejects_bad_input() {
        let a = Image::new(4, 4, 1.0f32);
        let err = intensity_noise(std::slice::from_ref(&a)).unwrap_err();
        assert!(err.to_string().contains("at least 2"), "{err}");
        let err = intensity_noise(&[a.clone(), Image::new(4, 3, 1.0)]).unwrap_err();
        assert_eq!(err.to_string(), "frame 1 is 4x3, frame 0 is 4x4");
        let nan = Image::new(2, 2, f32::NAN);
        assert!(intensity_noise(&[nan.clone(), nan]).is_err());
    }

    #[test]
    fn validation_rejects_bad_input_and_repeats_with_its_seed() {
        assert!(validate_estimator(&[1.0], &[50.0], 2, 100, 1).unwrap_err().to_string().contains("steps"));
        assert!(validate_estimator(&[1.0], &[50.0], 3, 1, 1).is_err());
        assert!(validate_estimator(&[-1.0], &[50.0], 3, 10, 1).is_err());
        assert!(validate_estimator(&[1.0], &[0.0], 3, 10, 1).is_err());
        let a = validate_estimator(&[1.0, 2.0], &[50.0, 255.0], 3, 500, 9).unwrap();
        assert_eq!(a.len(), 2, "I_pp 255 is left out");
        assert_eq!(a, validate_estimator(&[1.0, 2.0], &[50.0], 3, 500, 9).unwrap());
        assert_ne!(a, validate_estimator(&[1.0, 2.0], &[50.0], 3, 500, 10).unwrap());
        assert!(summary(&a[..1]).correlation.is_nan());
    }

    #[test]
    fn wrap_pi_lands_in_the_half_open_interval() {
        assert!((wrap_pi(PI) - PI).abs() < 1e-12);
        assert!((wrap_pi(-PI) - PI).abs() < 1e-12);
        assert!((wrap_pi(3.0 * PI + 0.5) - (-PI + 0.5)).abs() < 1e-12);
        assert!((wrap_pi(0.25) - 0.25).abs() < 1e-12);
    }

    /// The issue's acceptance: a grid of 7 σ_I × 9 I_pp = 63 points over
    /// 0.1 ≤ σ_I ≤ 3 and 5 ≤ I_pp ≤ 250, N = 3, 4000 trials per point.
    #[test]
    fn exact_estimator_predicts_the_simulated_phase_error_on_the_63_point_grid() {
        let rows = validate_estimator(&linspace(0.1, 3.0, 7), &linspace(5.0, 250.0, 9), 3, 4000, 2026).unwrap();
        assert_eq!(rows.len(), 63);
        let s = summary(&rows);
        assert!(s.correlation >= 0.99, "{}", s.describe());
        assert!(s.mean_abs_rel_error_exact <= 0.05, "{}", s.describe());
        // The seed's estimator sits about 6 % above the exact one for N = 3.
        assert!(s.mean_abs_rel_error_seed > s.mean_abs_rel_error_exact, "{}", s.describe());
    }

    #[test]
    fn exact_estimator_holds_for_other_step_counts_in_the_linear_regime() {
        for steps in [4, 6, 12] {
            let rows = validate_estimator(&[0.5, 2.0], &[60.0, 200.0], steps, 4000, 5).unwrap();
            for r in rows {
                assert!(r.rel_error_exact().abs() < 0.05, "N {steps}: {r:?}");
            }
        }
    }
}
