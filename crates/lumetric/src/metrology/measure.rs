//! Measurements on a height map: region means with their uncertainty, step
//! heights with a confidence interval, a verdict against a tolerance, and the
//! statistics of repeated scans.
//!
//! Pixels with a NaN height are left out of a region (and counted). The σ of a
//! region mean assumes independent pixel noise, √(Σσ²)/n, unless a variance
//! inflation factor `f` is given (the `*_with` functions): var(mean) = f·Σσ²/n²,
//! with f capped at n (fully correlated pixels average nothing out). For noise
//! with a Gaussian correlation of length ℓ pixels and a region much larger than
//! ℓ, f ≈ max(1, 2πℓ²).

use std::fmt;

use serde::{Deserialize, Serialize};

use super::{fmt_length, HeightMap, MetrologyError};

/// A set of pixels of a height map. Pixel centres are at integer coordinates.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum Region {
    /// One pixel.
    Pixel {
        /// Column.
        x: usize,
        /// Row.
        y: usize,
    },
    /// The `w` × `h` pixels from column `x`, row `y`.
    Rect {
        /// Left column.
        x: usize,
        /// Top row.
        y: usize,
        /// Width, pixels.
        w: usize,
        /// Height, pixels.
        h: usize,
    },
    /// The pixels whose centres lie inside a polygon (even–odd rule) of at least 3
    /// vertices `(x, y)` in pixel coordinates, within `[−0.5, width − 0.5] × [−0.5, height − 0.5]`.
    Polygon(Vec<(f64, f64)>),
}

impl fmt::Display for Region {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Pixel { x, y } => write!(f, "pixel ({x}, {y})"),
            Self::Rect { x, y, w, h } => write!(f, "rect {w}x{h} at ({x}, {y})"),
            Self::Polygon(v) => {
                write!(f, "polygon [")?;
                for (i, (x, y)) in v.iter().enumerate() {
                    write!(f, "{}({x:.1}, {y:.1})", if i == 0 { "" } else { ", " })?;
                }
                write!(f, "]")
            }
        }
    }
}

impl Region {
    /// The pixels `(x, y)` of the region in a `width` × `height` image, row by row.
    pub fn pixels(&self, width: usize, height: usize) -> Result<Vec<(usize, usize)>, MetrologyError> {
        let outside = || MetrologyError::RegionOutside { region: self.to_string(), width, height };
        match self {
            Self::Pixel { x, y } => {
                if *x < width && *y < height {
                    Ok(vec![(*x, *y)])
                } else {
                    Err(outside())
                }
            }
            Self::Rect { x, y, w, h } => {
                if *w == 0 || *h == 0 {
                    return Err(MetrologyError::EmptyRegion { region: self.to_string(), pixels: 0 });
                }
                let fits =
                    x.checked_add(*w).is_some_and(|r| r <= width) && y.checked_add(*h).is_some_and(|b| b <= height);
                if !fits {
                    return Err(outside());
                }
                Ok((*y..y + h).flat_map(|yy| (*x..x + w).map(move |xx| (xx, yy))).collect())
            }
            Self::Polygon(v) => {
                if v.len() < 3 {
                    return Err(MetrologyError::param(
                        &format!("region {self}"),
                        format!("{} vertices", v.len()),
                        "at least 3",
                    ));
                }
                if v.iter().any(|(x, y)| !(x.is_finite() && y.is_finite())) {
                    return Err(MetrologyError::param(
                        &format!("region {self}"),
                        "a non-finite vertex",
                        "finite vertices",
                    ));
                }
                let (mut x0, mut x1, mut y0, mut y1) =
                    (f64::INFINITY, f64::NEG_INFINITY, f64::INFINITY, f64::NEG_INFINITY);
                for &(x, y) in v {
                    x0 = x0.min(x);
                    x1 = x1.max(x);
                    y0 = y0.min(y);
                    y1 = y1.max(y);
                }
                if x0 < -0.5 || y0 < -0.5 || x1 > width as f64 - 0.5 || y1 > height as f64 - 0.5 {
                    return Err(outside());
                }
                let mut out = Vec::new();
                for yy in y0.ceil().max(0.0) as usize..=(y1.floor().max(0.0) as usize).min(height.saturating_sub(1)) {
                    for xx in x0.ceil().max(0.0) as usize..=(x1.floor().max(0.0) as usize).min(width.saturating_sub(1))
                    {
                        if inside(v, xx as f64, yy as f64) {
                            out.push((xx, yy));
                        }
                    }
                }
                if out.is_empty() {
                    return Err(MetrologyError::EmptyRegion { region: self.to_string(), pixels: 0 });
                }
                Ok(out)
            }
        }
    }
}

/// Even–odd point-in-polygon test.
fn inside(v: &[(f64, f64)], px: f64, py: f64) -> bool {
    let mut c = false;
    let mut j = v.len() - 1;
    for i in 0..v.len() {
        let (xi, yi) = v[i];
        let (xj, yj) = v[j];
        if (yi > py) != (yj > py) && px < (xj - xi) * (py - yi) / (yj - yi) + xi {
            c = !c;
        }
        j = i;
    }
    c
}

/// The height statistics of one region.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RegionStats {
    /// The region, as written by its `Display`.
    pub region: String,
    /// Mean height, mm.
    pub mean_mm: f64,
    /// Standard uncertainty of the mean, mm: √(f·Σσ²)/n (NaN if a σ is unknown).
    pub sigma_mean_mm: f64,
    /// Standard deviation (n − 1) of the pixel heights, mm (NaN for one pixel).
    pub std_mm: f64,
    /// Pixels with a finite height.
    pub n: usize,
    /// Pixels of the region left out for a NaN height.
    pub skipped: usize,
    /// Variance inflation factor f used for correlated noise (1: independent pixels).
    pub variance_factor: f64,
}

impl RegionStats {
    /// One readable sentence with units.
    #[must_use]
    pub fn describe(&self) -> String {
        format!(
            "{}: mean height {} ± {} (standard uncertainty of the mean over {} pixels, {} skipped, variance \
             factor {}); pixel spread {}.",
            self.region,
            fmt_length(self.mean_mm),
            fmt_length(self.sigma_mean_mm),
            self.n,
            self.skipped,
            self.variance_factor,
            fmt_length(self.std_mm)
        )
    }
}

/// The statistics of `region` on `map`, pixels independent.
pub fn region_stats(map: &HeightMap, region: &Region) -> Result<RegionStats, MetrologyError> {
    region_stats_with(map, region, 1.0)
}

/// The statistics of `region` on `map` with variance inflation factor
/// `variance_factor` ≥ 1 for spatially correlated noise (module notes).
pub fn region_stats_with(
    map: &HeightMap,
    region: &Region,
    variance_factor: f64,
) -> Result<RegionStats, MetrologyError> {
    if !(variance_factor.is_finite() && variance_factor >= 1.0) {
        return Err(MetrologyError::param("variance_factor", variance_factor, "finite and ≥ 1"));
    }
    let (w, h) = map.height_mm.size();
    if map.sigma_mm.size() != (w, h) {
        return Err(MetrologyError::size("the σ map", map.sigma_mm.size(), "the height map", (w, h)));
    }
    let pixels = region.pixels(w, h)?;
    let (mut sum, mut var_sum, mut n) = (0f64, 0f64, 0usize);
    for &(x, y) in &pixels {
        let z = f64::from(map.height_mm[(x, y)]);
        if z.is_finite() {
            let s = f64::from(map.sigma_mm[(x, y)]);
            // NaN is an unknown σ (the interval becomes unknown); a negative one is a broken map.
            if s < 0.0 {
                return Err(MetrologyError::param(&format!("σ at pixel ({x}, {y})"), format!("{s} mm"), "≥ 0 mm"));
            }
            sum += z;
            var_sum += s * s;
            n += 1;
        }
    }
    if n == 0 {
        return Err(MetrologyError::EmptyRegion { region: region.to_string(), pixels: pixels.len() });
    }
    let nf = n as f64;
    let mean = sum / nf;
    let spread: f64 = pixels
        .iter()
        .map(|&(x, y)| f64::from(map.height_mm[(x, y)]))
        .filter(|z| z.is_finite())
        .map(|z| (z - mean).powi(2))
        .sum();
    let f = variance_factor.min(nf);
    Ok(RegionStats {
        region: region.to_string(),
        mean_mm: mean,
        sigma_mean_mm: (f * var_sum).sqrt() / nf,
        std_mm: if n > 1 { (spread / (nf - 1.0)).sqrt() } else { f64::NAN },
        n,
        skipped: pixels.len() - n,
        variance_factor,
    })
}

/// A height difference between two regions with its confidence interval.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct StepMeasurement {
    /// Region a (the base).
    pub a: RegionStats,
    /// Region b.
    pub b: RegionStats,
    /// Mean of b minus mean of a, mm.
    pub delta_mm: f64,
    /// Standard uncertainty of the difference √(σ_a² + σ_b²), mm.
    pub sigma_mm: f64,
    /// Lower end of the interval delta − k·σ, mm.
    pub ci_low_mm: f64,
    /// Upper end of the interval delta + k·σ, mm.
    pub ci_high_mm: f64,
    /// Coverage factor k.
    pub k: f64,
}

impl StepMeasurement {
    /// One readable paragraph with units.
    #[must_use]
    pub fn describe(&self) -> String {
        format!(
            "Step height ΔZ = {} ± {} (k = {}, σ = {}), interval [{}, {}]. Base {} Top {}",
            fmt_length(self.delta_mm),
            fmt_length(self.k * self.sigma_mm),
            self.k,
            fmt_length(self.sigma_mm),
            fmt_length(self.ci_low_mm),
            fmt_length(self.ci_high_mm),
            self.a.describe(),
            self.b.describe()
        )
    }
}

/// The height of region `b` above region `a` with the interval ±`k`·σ (k = 3 is usual).
pub fn step_height(map: &HeightMap, a: &Region, b: &Region, k: f64) -> Result<StepMeasurement, MetrologyError> {
    step_height_with(map, a, b, k, 1.0)
}

/// [`step_height`] with a variance inflation factor for correlated noise (module notes).
pub fn step_height_with(
    map: &HeightMap,
    a: &Region,
    b: &Region,
    k: f64,
    variance_factor: f64,
) -> Result<StepMeasurement, MetrologyError> {
    if !(k.is_finite() && k > 0.0) {
        return Err(MetrologyError::param("coverage factor k", k, "finite and > 0"));
    }
    let sa = region_stats_with(map, a, variance_factor)?;
    let sb = region_stats_with(map, b, variance_factor)?;
    let delta = sb.mean_mm - sa.mean_mm;
    let sigma = sa.sigma_mean_mm.hypot(sb.sigma_mean_mm);
    Ok(StepMeasurement {
        a: sa,
        b: sb,
        delta_mm: delta,
        sigma_mm: sigma,
        ci_low_mm: delta - k * sigma,
        ci_high_mm: delta + k * sigma,
        k,
    })
}

/// The outcome of an inspection against a tolerance.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub enum Outcome {
    /// The whole confidence interval lies within nominal ± tolerance.
    Pass,
    /// The whole confidence interval lies outside nominal ± tolerance.
    Fail,
    /// The interval straddles a tolerance limit (or its uncertainty is unknown):
    /// the gauge cannot decide at this confidence; re-measure or average more.
    Indeterminate,
}

/// A verdict on a measurement against nominal ± tolerance.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Verdict {
    /// The three-valued outcome.
    pub outcome: Outcome,
    /// True only for [`Outcome::Pass`].
    pub pass: bool,
    /// Why, in words with units.
    pub reason: String,
    /// Nominal value, mm.
    pub nominal_mm: f64,
    /// Tolerance (half-width), mm.
    pub tolerance_mm: f64,
}

impl Verdict {
    /// One readable sentence.
    #[must_use]
    pub fn describe(&self) -> String {
        let word = match self.outcome {
            Outcome::Pass => "PASS",
            Outcome::Fail => "FAIL",
            Outcome::Indeterminate => "INDETERMINATE",
        };
        format!("{word}: {}", self.reason)
    }
}

/// Judges `meas` against `nominal_mm` ± `tolerance_mm`: [`Outcome::Pass`] when the
/// whole interval lies within the limits (limits included), [`Outcome::Fail`] when
/// it lies wholly outside them, [`Outcome::Indeterminate`] otherwise.
pub fn verdict(meas: &StepMeasurement, nominal_mm: f64, tolerance_mm: f64) -> Result<Verdict, MetrologyError> {
    if !nominal_mm.is_finite() {
        return Err(MetrologyError::param("nominal_mm", nominal_mm, "a finite length in mm"));
    }
    if !(tolerance_mm.is_finite() && tolerance_mm >= 0.0) {
        return Err(MetrologyError::param("tolerance_mm", tolerance_mm, "finite and ≥ 0 mm"));
    }
    let (lo, hi) = (nominal_mm - tolerance_mm, nominal_mm + tolerance_mm);
    let (a, b) = (meas.ci_low_mm, meas.ci_high_mm);
    let interval = format!("[{}, {}] (k = {})", fmt_length(a), fmt_length(b), meas.k);
    let limits = format!("{} ± {}", fmt_length(nominal_mm), fmt_length(tolerance_mm));
    let (outcome, reason) = if !(a.is_finite() && b.is_finite()) {
        (
            Outcome::Indeterminate,
            format!("the measurement has no known uncertainty, so it cannot be judged against {limits}"),
        )
    } else if lo <= a && b <= hi {
        (Outcome::Pass, format!("the interval {interval} lies within {limits}"))
    } else if b < lo || a > hi {
        (Outcome::Fail, format!("the interval {interval} lies outside {limits}"))
    } else {
        (Outcome::Indeterminate, format!("the interval {interval} straddles a limit of {limits}"))
    };
    Ok(Verdict { outcome, pass: outcome == Outcome::Pass, reason, nominal_mm, tolerance_mm })
}

/// Statistics of repeated measurements of one quantity.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SeriesStats {
    /// Measurements.
    pub n: usize,
    /// Mean, mm.
    pub mean_mm: f64,
    /// Three experimental standard deviations (n − 1), mm.
    pub experimental_3sigma_mm: f64,
    /// Three predicted standard uncertainties of one measurement, mm.
    pub predicted_3sigma_mm: f64,
    /// Experimental over predicted 3σ.
    pub sigma_ratio: f64,
    /// Mean minus the reference value, mm (the systematic offset), if a reference is given.
    pub offset_mm: Option<f64>,
    /// The value the fraction below is counted around: the reference, else the mean, mm.
    pub centre_mm: f64,
    /// Fraction of measurements within ±3σ (predicted) of the centre.
    pub within_3sigma_fraction: f64,
}

impl SeriesStats {
    /// One readable paragraph with units.
    #[must_use]
    pub fn describe(&self) -> String {
        let offset = match self.offset_mm {
            Some(o) => {
                format!(" Systematic offset from the reference {}: {}.", fmt_length(self.centre_mm), fmt_length(o))
            }
            None => String::new(),
        };
        format!(
            "{} repeated measurements: mean {}, experimental 3σ {} against predicted 3σ {} (ratio {:.3}); \
             {:.1} % lie within ±3σ of the {}.{offset}",
            self.n,
            fmt_length(self.mean_mm),
            fmt_length(self.experimental_3sigma_mm),
            fmt_length(self.predicted_3sigma_mm),
            self.sigma_ratio,
            100.0 * self.within_3sigma_fraction,
            if self.offset_mm.is_some() { "reference" } else { "mean" }
        )
    }
}

/// The statistics of repeated measurements `values_mm` (at least 2) whose
/// predicted standard uncertainty is `predicted_sigma_mm`, against an optional reference.
pub fn series_stats(
    values_mm: &[f64],
    predicted_sigma_mm: f64,
    reference_mm: Option<f64>,
) -> Result<SeriesStats, MetrologyError> {
    if values_mm.len() < 2 {
        return Err(MetrologyError::Count {
            what: "repeated measurements".into(),
            got: values_mm.len(),
            want: "at least 2".into(),
        });
    }
    if let Some((i, v)) = values_mm.iter().enumerate().find(|(_, v)| !v.is_finite()) {
        return Err(MetrologyError::param(&format!("values_mm[{i}]"), v, "a finite length in mm"));
    }
    if !(predicted_sigma_mm.is_finite() && predicted_sigma_mm >= 0.0) {
        return Err(MetrologyError::param("predicted_sigma_mm", predicted_sigma_mm, "finite and ≥ 0 mm"));
    }
    if let Some(r) = reference_mm.filter(|r| !r.is_finite()) {
        return Err(MetrologyError::param("reference_mm", r, "a finite length in mm"));
    }
    let n = values_mm.len() as f64;
    let mean = values_mm.iter().sum::<f64>() / n;
    let std = (values_mm.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (n - 1.0)).sqrt();
    let centre = reference_mm.unwrap_or(mean);
    let within = values_mm.iter().filter(|v| (*v - centre).abs() <= 3.0 * predicted_sigma_mm).count();
    Ok(SeriesStats {
        n: values_mm.len(),
        mean_mm: mean,
        experimental_3sigma_mm: 3.0 * std,
        predicted_3sigma_mm: 3.0 * predicted_sigma_mm,
        sigma_ratio: std / predicted_sigma_mm,
        offset_mm: reference_mm.map(|r| mean - r),
        centre_mm: centre,
        within_3sigma_fraction: within as f64 / n,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::image::Image;
    use crate::metrology::rng::SplitMix;

    /// A 40×20 map: 0 mm left of column 20, `step` mm from there, Gaussian noise σ per pixel.
    fn step_map(step: f64, sigma: f64, seed: u64) -> HeightMap {
        let mut rng = SplitMix::new(seed);
        HeightMap {
            height_mm: Image::from_fn(40, 20, |x, _| {
                ((if x >= 20 { step } else { 0.0 }) + sigma * rng.normal()) as f32
            }),
            sigma_mm: Image::new(40, 20, sigma as f32),
        }
    }

    #[test]
    fn regions_select_the_right_pixels() {
        assert_eq!(Region::Pixel { x: 3, y: 1 }.pixels(4, 2).unwrap(), vec![(3, 1)]);
        assert_eq!(Region::Rect { x: 1, y: 0, w: 2, h: 2 }.pixels(4, 2).unwrap(), vec![(1, 0), (2, 0), (1, 1), (2, 1)]);
        // A square of side 2 around (2, 2) holds centres 1..=3 strictly inside or on the lower-left edges.
        let sq = Region::Polygon(vec![(0.5, 0.5), (3.5, 0.5), (3.5, 3.5), (0.5, 3.5)]);
        assert_eq!(sq.pixels(5, 5).unwrap().len(), 9);
        let tri = Region::Polygon(vec![(-0.5, -0.5), (9.5, -0.5), (-0.5, 9.5)]);
        let px = tri.pixels(10, 10).unwrap();
        assert!(px.contains(&(0, 0)) && px.contains(&(8, 0)) && !px.contains(&(9, 9)));
    }

    #[test]
    fn regions_outside_or_empty_are_errors_naming_them() {
        let e = Region::Pixel { x: 4, y: 0 }.pixels(4, 2).unwrap_err();
        assert_eq!(e.to_string(), "region pixel (4, 0) reaches outside the 4x2 height map");
        let e = Region::Rect { x: 3, y: 0, w: 2, h: 1 }.pixels(4, 2).unwrap_err();
        assert_eq!(e.to_string(), "region rect 2x1 at (3, 0) reaches outside the 4x2 height map");
        assert!(matches!(
            Region::Rect { x: 0, y: 0, w: 0, h: 1 }.pixels(4, 2),
            Err(MetrologyError::EmptyRegion { .. })
        ));
        assert!(Region::Rect { x: usize::MAX, y: 0, w: 2, h: 1 }.pixels(4, 2).is_err());
        assert!(Region::Polygon(vec![(0.0, 0.0), (1.0, 1.0)])
            .pixels(4, 2)
            .unwrap_err()
            .to_string()
            .contains("at least 3"));
        assert!(Region::Polygon(vec![(0.0, 0.0), (5.0, 0.0), (0.0, 1.0)]).pixels(4, 2).is_err());
        assert!(Region::Polygon(vec![(0.1, 0.1), (0.3, 0.1), (0.1, 0.3)]).pixels(4, 2).is_err(), "holds no centre");
        assert!(Region::Polygon(vec![(0.0, 0.0), (f64::NAN, 0.0), (0.0, 1.0)]).pixels(4, 2).is_err());
        // All-NaN heights.
        let map = HeightMap { height_mm: Image::new(4, 2, f32::NAN), sigma_mm: Image::new(4, 2, 0.01) };
        let e = region_stats(&map, &Region::Rect { x: 0, y: 0, w: 2, h: 2 }).unwrap_err();
        assert_eq!(
            e.to_string(),
            "region rect 2x2 at (0, 0) holds no pixel with a valid height (4 pixels, all NaN or none)"
        );
        assert!(region_stats_with(&map, &Region::Pixel { x: 0, y: 0 }, 0.5).is_err());
    }

    #[test]
    fn region_stats_average_and_skip_nan() {
        let mut map = HeightMap {
            height_mm: Image::from_vec(3, 1, vec![0.1, 0.3, f32::NAN]).unwrap(),
            sigma_mm: Image::new(3, 1, 0.02f32),
        };
        let s = region_stats(&map, &Region::Rect { x: 0, y: 0, w: 3, h: 1 }).unwrap();
        assert_eq!((s.n, s.skipped), (2, 1));
        assert!((s.mean_mm - 0.2).abs() < 1e-7);
        assert!((s.sigma_mean_mm - 0.02 / 2f64.sqrt()).abs() < 1e-8);
        assert!((s.std_mm - 0.2 / 2f64.sqrt()).abs() < 1e-7);
        // Correlated noise: factor f inflates the variance, capped at n.
        let c = region_stats_with(&map, &Region::Rect { x: 0, y: 0, w: 3, h: 1 }, 10.0).unwrap();
        assert!((c.sigma_mean_mm - 0.02).abs() < 1e-8, "capped at fully correlated");
        assert!(s.describe().contains("µm"), "{}", s.describe());
        map.sigma_mm = Image::new(3, 1, -0.01);
        let e = region_stats(&map, &Region::Pixel { x: 1, y: 0 }).unwrap_err().to_string();
        assert!(e.contains("σ at pixel (1, 0)"), "a negative σ is a broken map: {e}");
        map.sigma_mm = Image::new(2, 1, 0.0);
        assert!(region_stats(&map, &Region::Pixel { x: 0, y: 0 }).is_err(), "σ map of another size");
    }

    #[test]
    fn step_height_recovers_the_step_and_its_uncertainty_over_repeats() {
        let (a, b) = (Region::Rect { x: 2, y: 2, w: 10, h: 10 }, Region::Rect { x: 26, y: 2, w: 10, h: 10 });
        let sigma_px = 0.0115; // the seed's 11.5 µm per pixel
        let deltas: Vec<f64> =
            (0..400).map(|s| step_height(&step_map(0.315, sigma_px, s), &a, &b, 3.0).unwrap().delta_mm).collect();
        let one = step_height(&step_map(0.315, sigma_px, 0), &a, &b, 3.0).unwrap();
        let predicted = sigma_px * (2.0f64 / 100.0).sqrt();
        assert!((one.sigma_mm - predicted).abs() < 1e-6);
        assert!((one.ci_high_mm - one.ci_low_mm - 6.0 * one.sigma_mm).abs() < 1e-9);
        let s = series_stats(&deltas, one.sigma_mm, Some(0.315)).unwrap();
        assert!((s.sigma_ratio - 1.0).abs() < 0.1, "{}", s.describe());
        assert!(s.within_3sigma_fraction >= 0.99, "{}", s.describe());
        assert!(s.offset_mm.unwrap().abs() < 3.0 * predicted / 20.0 * 3.0, "{}", s.describe());
        assert!(one.describe().contains("µm"), "{}", one.describe());
        assert!(step_height(&step_map(0.315, sigma_px, 0), &a, &b, 0.0).is_err());
        let json = serde_json::to_string(&one).unwrap();
        assert!(json.contains("\"delta_mm\""));
    }

    /// The seed's worked example: σ(I) ≈ 1.5, I_pp ≈ 90, dz/dφ = 385.5 µm/rad → σ̂(Z) ≈ 11.5 µm
    /// per pixel, σ̂(ΔZ) = √2·σ̂(Z) ≈ 16 µm between two pixels, ±3σ ≈ ±48 µm.
    #[test]
    fn the_seeds_worked_example_chains_through_height_and_step() {
        use crate::metrology::uncertainty::{sigma_phase_map, Estimator};
        use crate::metrology::{height_from_phase, Sensitivity};
        let modulation = Image::new(8, 2, 45.0f32); // I_pp = 90
        let reference = Image::new(8, 2, 0.0f32);
        let object = Image::from_fn(8, 2, |x, _| if x >= 4 { (0.28178 / 0.3855) as f32 } else { 0.0 });
        let (p1, p2) = (Region::Pixel { x: 1, y: 0 }, Region::Pixel { x: 6, y: 1 });
        let run = |est| {
            let sp = sigma_phase_map(&modulation, 3, 1.5, 0.0, est);
            let map = height_from_phase(&object, &reference, &Sensitivity::Global(0.3855), Some(&sp)).unwrap();
            (map.sigma_mm[(0, 0)], step_height(&map, &p1, &p2, 3.0).unwrap())
        };
        let (sz, m) = run(Estimator::Seed);
        // √3·1.5/90 = 0.0289 rad → 11.13 µm; the seed rounds σ̂ to 0.03 rad first and writes 11.5 µm.
        assert!((f64::from(sz) - 0.0115).abs() < 0.0005, "σ(Z) {sz}");
        assert!((m.sigma_mm - 0.016).abs() < 0.0005, "σ(ΔZ) {}", m.sigma_mm);
        assert!((3.0 * m.sigma_mm - 0.048).abs() < 0.0015);
        assert!((m.delta_mm - 0.28178).abs() < 1e-5, "ΔZ {}", m.delta_mm);
        // The exact estimator is 6 % tighter (quantisation ignored here, as in the seed).
        let (_, e) = run(Estimator::Exact);
        assert!((e.sigma_mm / m.sigma_mm - 2.0 * (2f64 / 3.0).sqrt() / 3f64.sqrt()).abs() < 1e-4);
        assert!(m.describe().contains("281.8 µm"), "{}", m.describe());
    }

    proptest::proptest! {
        #[test]
        fn a_polygon_around_a_rect_selects_the_rect(x in 0usize..20, y in 0usize..10, w in 1usize..20, h in 1usize..10) {
            let rect = Region::Rect { x, y, w, h };
            let (x0, y0, x1, y1) = (x as f64 - 0.4, y as f64 - 0.4, (x + w) as f64 - 0.6, (y + h) as f64 - 0.6);
            let poly = Region::Polygon(vec![(x0, y0), (x1, y0), (x1, y1), (x0, y1)]);
            let mut a = rect.pixels(40, 20).unwrap();
            let mut b = poly.pixels(40, 20).unwrap();
            a.sort_unstable();
            b.sort_unstable();
            proptest::prop_assert_eq!(a.len(), w * h);
            proptest::prop_assert_eq!(a, b);
        }

        #[test]
        fn a_noiseless_step_measures_exactly(step in -2.0f64..2.0, base in -1.0f64..1.0) {
            let map = HeightMap {
                height_mm: Image::from_fn(40, 20, |x, _| (base + if x >= 20 { step } else { 0.0 }) as f32),
                sigma_mm: Image::new(40, 20, 0.001f32),
            };
            let m = step_height(&map, &Region::Rect { x: 0, y: 0, w: 20, h: 20 }, &Region::Rect { x: 20, y: 0, w: 20, h: 20 }, 3.0).unwrap();
            proptest::prop_assert!((m.delta_mm - step).abs() < 1e-5);
            proptest::prop_assert!((m.sigma_mm - 0.001 * (2.0f64 / 400.0).sqrt()).abs() < 1e-9);
        }
    }

    fn meas(delta: f64, sigma: f64) -> StepMeasurement {
        let r = RegionStats {
            region: "pixel (0, 0)".into(),
            mean_mm: 0.0,
            sigma_mean_mm: sigma,
            std_mm: f64::NAN,
            n: 1,
            skipped: 0,
            variance_factor: 1.0,
        };
        StepMeasurement {
            a: r.clone(),
            b: r,
            delta_mm: delta,
            sigma_mm: sigma,
            ci_low_mm: delta - 3.0 * sigma,
            ci_high_mm: delta + 3.0 * sigma,
            k: 3.0,
        }
    }

    #[test]
    fn verdict_has_three_values() {
        let v = verdict(&meas(0.316, 0.001), 0.315, 0.01).unwrap();
        assert_eq!((v.outcome, v.pass), (Outcome::Pass, true));
        assert!(v.describe().starts_with("PASS"), "{}", v.describe());
        let v = verdict(&meas(0.282, 0.002), 0.315, 0.01).unwrap();
        assert_eq!((v.outcome, v.pass), (Outcome::Fail, false));
        let v = verdict(&meas(0.305, 0.002), 0.315, 0.01).unwrap();
        assert_eq!(v.outcome, Outcome::Indeterminate);
        assert!(v.reason.contains("straddles"), "{}", v.reason);
        assert_eq!(verdict(&meas(0.315, f64::NAN), 0.315, 0.01).unwrap().outcome, Outcome::Indeterminate);
        assert!(verdict(&meas(0.3, 0.001), 0.315, -0.01).unwrap_err().to_string().contains("tolerance_mm"));
        assert!(verdict(&meas(0.3, 0.001), f64::INFINITY, 0.01).is_err());
        assert!(serde_json::to_string(&v).unwrap().contains("Indeterminate"));
    }

    #[test]
    fn series_stats_count_and_reject_bad_input() {
        let s = series_stats(&[1.0, 2.0, 3.0, 10.0], 1.0, None).unwrap();
        assert_eq!(s.n, 4);
        assert!((s.mean_mm - 4.0).abs() < 1e-12);
        assert_eq!(s.offset_mm, None);
        assert!((s.within_3sigma_fraction - 0.75).abs() < 1e-12);
        assert!((s.predicted_3sigma_mm - 3.0).abs() < 1e-12);
        let r = series_stats(&[0.27, 0.28], 0.016, Some(0.315)).unwrap();
        assert!((r.offset_mm.unwrap() + 0.04).abs() < 1e-9);
        assert!(r.describe().contains("Systematic offset"), "{}", r.describe());
        assert!(series_stats(&[1.0], 1.0, None).unwrap_err().to_string().contains("at least 2"));
        assert!(series_stats(&[1.0, f64::NAN], 1.0, None).unwrap_err().to_string().contains("values_mm[1]"));
        assert!(series_stats(&[1.0, 2.0], -1.0, None).is_err());
        assert!(series_stats(&[1.0, 2.0], 1.0, Some(f64::NAN)).is_err());
    }
}
