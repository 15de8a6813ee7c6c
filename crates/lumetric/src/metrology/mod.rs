//! Metrology: heights from phase, their uncertainty, and region measurements.
//!
//! The seed's height gauge (Bieri & Jacot), stage by stage:
//!
//! 1. [`uncertainty`]: the random phase error of N-step phase shifting from the
//!    intensity noise σ_I and the perceived peak-to-peak intensity I_pp = 2B —
//!    the exact propagation (default) and the seed's √3·σ_I/I_pp — as a
//!    per-pixel σ_φ map; σ_I from repeated frames of a static scene; and a
//!    seeded Monte-Carlo validation of both estimators.
//! 2. [`height`]: z = (Φ_object − Φ_reference)·dz/dφ with σ_z = σ_φ·|dz/dφ|,
//!    and the calibration of dz/dφ from captures of the flat reference at known
//!    z-stage heights.
//! 3. [`measure`]: region means with their σ, step heights with a k·σ
//!    confidence interval, a three-valued verdict against a tolerance, and the
//!    statistics of repeated scans.
//!
//! Lengths are in millimetres, phases in radians, intensities in grey levels.
//! Invalid pixels are NaN and stay NaN; caller input that cannot be measured is
//! a [`MetrologyError`].

mod error;
pub mod height;
pub mod measure;
mod rng;
pub mod uncertainty;

pub use error::MetrologyError;
pub use height::{
    calibrate_sensitivity, check_global_sensitivity, check_sensitivity_map, combine_sigma, height_from_phase,
    sensitivity_from_json, HeightMap, Sensitivity, SensitivityFit, MAX_SENSITIVITY_MM_PER_RAD,
};
pub use measure::{
    region_stats, region_stats_with, series_stats, step_height, step_height_with, verdict, Outcome, Region,
    RegionStats, SeriesStats, StepMeasurement, Verdict,
};
pub use uncertainty::{
    intensity_noise, sigma_phase_exact, sigma_phase_map, sigma_phase_seed, summary, validate_estimator, Estimator,
    NoiseEstimate, ValidationRow, ValidationSummary,
};

/// Formats a length given in mm: µm below 1 mm, mm from there on.
pub(crate) fn fmt_length(mm: f64) -> String {
    if !mm.is_finite() {
        format!("{mm} mm")
    } else if mm.abs() < 0.01 {
        format!("{:.2} µm", mm * 1000.0)
    } else if mm.abs() < 1.0 {
        format!("{:.1} µm", mm * 1000.0)
    } else {
        format!("{mm:.4} mm")
    }
}

/// A number for messages as people write it: `1e308` rather than 309 digits, `0.3855` as is.
pub(crate) fn fmt_num(v: f64) -> String {
    if v.is_finite() && v != 0.0 && !(1e-4..1e15).contains(&v.abs()) {
        format!("{v:e}")
    } else {
        format!("{v}")
    }
}
