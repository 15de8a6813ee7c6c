//! Fine position corrections `Δ_k` from one target of known range (seed 002
//! §III: the corrections are "estimated from known target ranges", and one
//! set of them serves the whole experiment).
//!
//! For each view the reference image inside the target rectangle is matched
//! against the view sampled at its predicted offset for the known range plus
//! a shift `Δ`: the `Δ` with the least sum of squared differences, searched
//! on a 1 px then a 0.25 px grid and refined by Gauss–Newton (inverse
//! compositional, on the reference's gradients). On a 1D rail (every view at
//! the same y position) only `Δx` is searched and `Δy` is 0.

use rayon::prelude::*;

use super::reconstruct::bilinear;
use super::{ElementalSet, IntegralError, Rect};
use crate::image::Image;

/// Options of [`estimate_corrections`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CorrectionOptions {
    /// Largest `|Δx|`, `|Δy|` searched, px (default 3).
    pub search_px: f64,
    /// Gauss–Newton iterations after the grid search (default 20).
    pub max_iterations: usize,
}

impl Default for CorrectionOptions {
    fn default() -> Self {
        Self { search_px: 3.0, max_iterations: 20 }
    }
}

/// Estimated fine corrections, one per view in the set's order.
#[derive(Debug, Clone, PartialEq)]
pub struct Corrections {
    /// `(Δx, Δy)` per view, px: the whole correction (replacing any the set
    /// had), `[0, 0]` for the reference view.
    pub per_view_px: Vec<[f64; 2]>,
    /// RMS difference between the reference target and the corrected view's
    /// samples, in image units (0 for the reference view).
    pub residual: Vec<f64>,
}

/// Estimates every view's fine correction from the target `target` (on the
/// reference grid) at the known range `range_m`.
///
/// The views' predicted offsets are the geometric ones (any correction the
/// set already holds is ignored), and `Δ` is searched within
/// `±opts.search_px`. A shift counts when at least half of the target's
/// samples fall inside the view; the SSE is then the mean over those.
///
/// # Errors
/// A range that is not positive and finite, a search radius that is not
/// finite and non-negative (or larger than the image's larger side, or over
/// [`Limit::SearchPx`](crate::limits::Limit::SearchPx)), a target that does not fit the image, or a view
/// that sees less than half of the target at every shift.
pub fn estimate_corrections(
    set: &ElementalSet,
    target: Rect,
    range_m: f64,
    opts: &CorrectionOptions,
) -> Result<Corrections, IntegralError> {
    if !(range_m.is_finite() && range_m > 0.0) {
        return Err(IntegralError::Parameter {
            field: "range_m",
            value: range_m.to_string(),
            expected: "a positive finite range in metres",
        });
    }
    if !(opts.search_px.is_finite() && opts.search_px >= 0.0) {
        return Err(IntegralError::Parameter {
            field: "search_px",
            value: opts.search_px.to_string(),
            expected: "a finite non-negative number of pixels",
        });
    }
    crate::limits::check_span("search_px", opts.search_px, crate::limits::Limit::SearchPx)?;
    let (w, h) = set.size();
    // A shift beyond the image puts the whole target outside the view: no use searching there.
    if opts.search_px > w.max(h) as f64 {
        return Err(IntegralError::Parameter {
            field: "search_px",
            value: format!("{} (the image is {w}x{h})", opts.search_px),
            expected: "at most the image's larger side, in pixels",
        });
    }
    if !target.fits(w, h) {
        return Err(IntegralError::Outside { what: "target", rect: target, width: w, height: h });
    }
    let tpl = Template::new(&set.images()[set.reference()], target);
    let y0 = set.views()[0].position_m[1];
    let one_d = set.views().iter().all(|v| v.position_m[1] == y0);
    let results: Vec<Result<([f64; 2], f64), IntegralError>> = (0..set.len())
        .into_par_iter()
        .map(|k| {
            if k == set.reference() {
                return Ok(([0.0; 2], 0.0));
            }
            let geo = set.sample_offset_px(k, range_m);
            let c = set.views()[k].correction_px;
            let base = [geo[0] - c[0], geo[1] - c[1]];
            match_view(&tpl, &set.images()[k], base, one_d, opts).ok_or_else(|| IntegralError::Unseen {
                name: set.views()[k].name.clone(),
                what: "target",
                rect: target,
            })
        })
        .collect();
    let mut per_view_px = Vec::with_capacity(set.len());
    let mut residual = Vec::with_capacity(set.len());
    for r in results {
        let (d, e) = r?;
        per_view_px.push(d);
        residual.push(e);
    }
    Ok(Corrections { per_view_px, residual })
}

/// Sets every view's `correction_px` to the estimate (views beyond the
/// estimate's length, if any, are left as they are).
pub fn apply(set: &mut ElementalSet, c: &Corrections) {
    for (v, d) in set.views_mut().iter_mut().zip(&c.per_view_px) {
        v.correction_px = *d;
    }
}

/// Applies the estimate as camera **position** corrections instead: a shift
/// `Δ_k` px measured at `range_m` is the position error `−Δ_k·c·z/f` m, which
/// is added to the view's position (its `correction_px` is set to 0).
///
/// Pixel corrections ([`apply`]) model pointing errors, whose image shift is
/// the same at every range; position errors shift an image by `e·f/(c·z)`,
/// less the farther the target. A rail whose residual errors are positional
/// (the virtual rail's) is corrected for all ranges only this way; one with
/// pointing errors only by [`apply`]. Views beyond the estimate's length are
/// left as they are.
pub fn apply_as_positions(set: &mut ElementalSet, c: &Corrections, range_m: f64) {
    let metres_per_px = set.pixel_pitch_m() * range_m / set.focal_m();
    for (v, d) in set.views_mut().iter_mut().zip(&c.per_view_px) {
        v.position_m[0] -= d[0] * metres_per_px;
        v.position_m[1] -= d[1] * metres_per_px;
        v.correction_px = [0.0, 0.0];
    }
}

/// The reference's pixels inside the target and their gradients.
struct Template {
    rect: Rect,
    value: Vec<f32>,
    gx: Vec<f64>,
    gy: Vec<f64>,
}

impl Template {
    fn new(img: &Image<f32>, rect: Rect) -> Self {
        let (w, h) = img.size();
        let at = |x: usize, y: usize| f64::from(img.as_slice()[y * w + x]);
        let diff = |a: usize, b: usize, lo: f64, hi: f64| if b > a { (hi - lo) / (b - a) as f64 } else { 0.0 };
        let mut t = Self { rect, value: Vec::new(), gx: Vec::new(), gy: Vec::new() };
        for y in rect.y0..rect.y0 + rect.height {
            for x in rect.x0..rect.x0 + rect.width {
                t.value.push(img.as_slice()[y * w + x]);
                let (xa, xb) = (x.saturating_sub(1), (x + 1).min(w - 1));
                let (ya, yb) = (y.saturating_sub(1), (y + 1).min(h - 1));
                t.gx.push(diff(xa, xb, at(xa, y), at(xb, y)));
                t.gy.push(diff(ya, yb, at(x, ya), at(x, yb)));
            }
        }
        t
    }

    fn points(&self) -> impl Iterator<Item = (usize, f64, f64)> + '_ {
        let r = self.rect;
        (0..r.height)
            .flat_map(move |j| (0..r.width).map(move |i| (j * r.width + i, (r.x0 + i) as f64, (r.y0 + j) as f64)))
    }

    /// Mean squared difference with `img` sampled at offset `o`, if at least
    /// half of the samples fall inside it.
    fn cost(&self, img: &Image<f32>, o: [f64; 2]) -> Option<f64> {
        let (mut sse, mut n) = (0.0, 0usize);
        for (i, x, y) in self.points() {
            if let Some(v) = bilinear(img, x + o[0], y + o[1]) {
                sse += (f64::from(v) - f64::from(self.value[i])).powi(2);
                n += 1;
            }
        }
        (2 * n >= self.value.len()).then(|| sse / n as f64)
    }

    /// One inverse-compositional Gauss–Newton step: the `δ` to subtract from
    /// the shift, or `None` when the normal equations are singular.
    fn gauss_newton_step(&self, img: &Image<f32>, o: [f64; 2], one_d: bool) -> Option<[f64; 2]> {
        let (mut hxx, mut hxy, mut hyy, mut bx, mut by) = (0.0, 0.0, 0.0, 0.0, 0.0);
        for (i, x, y) in self.points() {
            if let Some(v) = bilinear(img, x + o[0], y + o[1]) {
                let r = f64::from(v) - f64::from(self.value[i]);
                let (gx, gy) = (self.gx[i], self.gy[i]);
                hxx += gx * gx;
                hxy += gx * gy;
                hyy += gy * gy;
                bx += gx * r;
                by += gy * r;
            }
        }
        if one_d {
            return (hxx > 1e-12).then(|| [bx / hxx, 0.0]);
        }
        let det = hxx * hyy - hxy * hxy;
        if det.is_nan() || det.abs() <= 1e-12 * (hxx * hyy).max(1e-300) {
            return None;
        }
        Some([(hyy * bx - hxy * by) / det, (hxx * by - hxy * bx) / det])
    }
}

/// The best `Δ` (and its RMS residual) for one view, or `None` if the view
/// never sees half of the target.
fn match_view(
    tpl: &Template,
    img: &Image<f32>,
    base: [f64; 2],
    one_d: bool,
    opts: &CorrectionOptions,
) -> Option<([f64; 2], f64)> {
    let s = opts.search_px;
    let at = |d: [f64; 2]| tpl.cost(img, [base[0] + d[0], base[1] + d[1]]);
    let mut best: Option<([f64; 2], f64)> = None;
    let consider = |d: [f64; 2], best: &mut Option<([f64; 2], f64)>| {
        if let Some(c) = at(d) {
            if best.is_none_or(|(_, b)| c < b) {
                *best = Some((d, c));
            }
        }
    };
    // Grid search: whole pixels over the window, then quarter pixels around
    // the best.
    let steps = |centre: f64, step: f64, reach: f64| {
        let n = (reach / step).floor() as i64;
        (-n..=n).map(move |i| centre + i as f64 * step).filter(move |v| v.abs() <= s + 1e-12)
    };
    let ys = |centre: f64, step: f64, reach: f64| -> Vec<f64> {
        if one_d {
            vec![0.0]
        } else {
            steps(centre, step, reach).collect()
        }
    };
    for dy in ys(0.0, 1.0, s) {
        for dx in steps(0.0, 1.0, s) {
            consider([dx, dy], &mut best);
        }
    }
    let (c, _) = best?;
    for dy in ys(c[1], 0.25, 0.75) {
        for dx in steps(c[0], 0.25, 0.75) {
            consider([dx, dy], &mut best);
        }
    }
    let (mut d, mut cost) = best?;
    // Gauss–Newton from the grid's best; a step is kept only if it lowers
    // the cost and stays within the window (plus one grid step).
    for _ in 0..opts.max_iterations {
        let Some(delta) = tpl.gauss_newton_step(img, [base[0] + d[0], base[1] + d[1]], one_d) else { break };
        let next = [d[0] - delta[0], d[1] - delta[1]];
        if next[0].abs() > s + 0.25 || next[1].abs() > s + 0.25 {
            break;
        }
        match at(next) {
            Some(c) if c <= cost => {
                d = next;
                cost = c;
            }
            _ => break,
        }
        if delta[0].hypot(delta[1]) < 1e-5 {
            break;
        }
    }
    Some((d, cost.sqrt()))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::integral::{reconstruct, ReconstructOptions, View};

    fn tex(x: f64, y: f64) -> f32 {
        (0.5 + 0.2 * (0.31 * x + 0.7).sin() * (0.27 * y).cos()
            + 0.15 * (0.13 * x - 0.21 * y).sin()
            + 0.1 * (0.05 * x * x / 40.0 + 0.17 * y).cos()) as f32
    }

    /// A textured plane at `z` seen by views at `positions` whose true
    /// sampling is off by `errors` px.
    fn plane(positions: &[[f64; 2]], errors: &[[f64; 2]], z: f64) -> ElementalSet {
        let (f, c) = (0.1, 1e-5);
        let d = f / c / z;
        let views: Vec<View> = positions
            .iter()
            .enumerate()
            .map(|(k, p)| View { name: format!("v{k}"), position_m: *p, correction_px: [0.0; 2] })
            .collect();
        let images = positions
            .iter()
            .zip(errors)
            .map(|(p, e)| {
                // V(u) = T(u − o − Δ) with o = −X·d.
                Image::from_fn(96, 64, |u, v| tex(u as f64 + p[0] * d - e[0], v as f64 + p[1] * d - e[1]))
            })
            .collect();
        ElementalSet::new(images, views, f, c, 0).unwrap()
    }

    #[test]
    fn injected_rail_errors_are_recovered() {
        let positions: Vec<[f64; 2]> = (0..7).map(|k| [k as f64 * 0.01, 0.02]).collect();
        let errors: Vec<[f64; 2]> = [0.0, 1.3, -0.62, 2.41, -1.87, 0.08, -2.6].iter().map(|&e| [e, 0.0]).collect();
        let mut set = plane(&positions, &errors, 50.0);
        let target = Rect::new(40, 16, 40, 32);
        let c = estimate_corrections(&set, target, 50.0, &CorrectionOptions::default()).unwrap();
        for (k, (got, want)) in c.per_view_px.iter().zip(&errors).enumerate() {
            assert!((got[0] - want[0]).abs() < 0.05 && got[1] == 0.0, "view {k}: got {got:?}, injected {want:?}");
            assert!(c.residual[k] < 0.01, "view {k}: residual {}", c.residual[k]);
        }
        // Applied, the plane reconstructs sharp; without, it does not.
        // The views sit at y = 2 cm: the truth is the reference view itself.
        let truth = set.images()[0].clone();
        let err = |s: &ElementalSet| {
            let r = reconstruct(s, 50.0, &ReconstructOptions::default()).unwrap();
            (16..48)
                .flat_map(|y| (40..80).map(move |x| (x, y)))
                .map(|(x, y)| (r.image[(x, y)] - truth[(x, y)]).abs())
                .fold(0.0f32, f32::max)
        };
        let before = err(&set);
        apply(&mut set, &c);
        let after = err(&set);
        assert!(after < 0.005 && before > 5.0 * after, "max error before {before}, after {after}");
    }

    #[test]
    fn position_errors_are_recovered_as_positions() {
        // True positions are off by e_k metres: at 50 m that is e·f/(c·z) px.
        let (f, c, z) = (0.1, 1e-5, 50.0);
        let nominal: Vec<[f64; 2]> = (0..5).map(|k| [k as f64 * 0.01, 0.0]).collect();
        let e_m = [0.0, 0.004, -0.0031, 0.0022, -0.0048];
        let px: Vec<[f64; 2]> = e_m.iter().map(|e| [-e * f / (c * z), 0.0]).collect();
        let mut set = plane(&nominal, &px, z);
        let est = estimate_corrections(&set, Rect::new(40, 16, 40, 32), z, &CorrectionOptions::default()).unwrap();
        apply_as_positions(&mut set, &est, z);
        for (k, v) in set.views().iter().enumerate() {
            let want = nominal[k][0] + e_m[k];
            // 0.05 px at 50 m is 0.25 mm.
            assert!((v.position_m[0] - want).abs() < 2.5e-4, "view {k}: {} vs {want}", v.position_m[0]);
            assert_eq!(v.correction_px, [0.0, 0.0]);
        }
    }

    #[test]
    fn injected_grid_errors_are_recovered_in_x_and_y() {
        let positions: Vec<[f64; 2]> = (0..9).map(|k| [(k % 3) as f64 * 0.01, (k / 3) as f64 * 0.01]).collect();
        let errors: Vec<[f64; 2]> = (0..9)
            .map(|k| {
                if k == 0 {
                    [0.0; 2]
                } else {
                    [((k * 37) % 11) as f64 * 0.45 - 2.2, ((k * 53) % 7) as f64 * 0.7 - 2.1]
                }
            })
            .collect();
        let set = plane(&positions, &errors, 40.0);
        let c = estimate_corrections(&set, Rect::new(30, 20, 40, 30), 40.0, &CorrectionOptions::default()).unwrap();
        for (k, (got, want)) in c.per_view_px.iter().zip(&errors).enumerate() {
            assert!(
                (got[0] - want[0]).abs() < 0.05 && (got[1] - want[1]).abs() < 0.05,
                "view {k}: got {got:?}, injected {want:?}"
            );
        }
    }

    #[test]
    fn bad_targets_and_options_are_refused() {
        let positions: Vec<[f64; 2]> = (0..3).map(|k| [k as f64 * 0.01, 0.0]).collect();
        let set = plane(&positions, &[[0.0; 2]; 3], 50.0);
        let o = CorrectionOptions::default();
        let e = estimate_corrections(&set, Rect::new(80, 0, 20, 10), 50.0, &o).unwrap_err();
        assert!(matches!(e, IntegralError::Outside { what: "target", .. }), "{e}");
        assert!(estimate_corrections(&set, Rect::new(0, 0, 0, 10), 50.0, &o).is_err());
        assert!(estimate_corrections(&set, Rect::new(10, 10, 20, 10), 0.0, &o).is_err());
        let bad = CorrectionOptions { search_px: f64::NAN, ..o };
        assert!(estimate_corrections(&set, Rect::new(10, 10, 20, 10), 50.0, &bad).is_err());
        // At 0.05 m the views sample 20 m·… px away: nothing of the target is seen.
        let e = estimate_corrections(&set, Rect::new(10, 10, 20, 10), 0.05, &o).unwrap_err().to_string();
        assert!(e.contains("v1"), "{e}");
        // A search that would never end is refused at once.
        let t = std::time::Instant::now();
        let huge = CorrectionOptions { search_px: 1e300, ..o };
        let e = estimate_corrections(&set, Rect::new(10, 10, 20, 10), 50.0, &huge).unwrap_err().to_string();
        assert!(e.contains("search_px") && e.contains("search_px="), "{e}");
        let wide = CorrectionOptions { search_px: 1000.0, ..o };
        let e = estimate_corrections(&set, Rect::new(10, 10, 20, 10), 50.0, &wide).unwrap_err().to_string();
        assert!(e.contains("search_px is 1000 (the image is 96x64)"), "{e}");
        assert!(t.elapsed().as_secs_f64() < 1.0);
        // A target whose corner wraps around usize is outside, not a panic; named without Debug output.
        let e = estimate_corrections(&set, Rect::new(usize::MAX - 5, 0, 10, 10), 50.0, &o).unwrap_err().to_string();
        assert!(e.contains("does not fit") && !e.contains("Rect"), "{e}");
    }
}
