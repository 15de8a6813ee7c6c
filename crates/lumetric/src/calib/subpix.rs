//! Sub-pixel chessboard corners by fitting a blurred two-edge model.
//!
//! The chessboard detector's saddle-point refiner (chess-corners) fits a
//! quadratic surface to a 5×5 patch. A quadratic describes the intensity only
//! very near the corner, so it uses few pixels and is pulled by blur,
//! shear and noise. This module fits, in a window of about half a square
//! around each corner, the model of what a camera sees there:
//!
//! ```text
//! I(p) = m + gx·dx + gy·dy + A · P(n₁·(p − p₀), s) · P(n₂·(p − p₀), s)
//! ```
//!
//! - `p₀ = (x₀, y₀)`: the corner, where the two edge lines cross;
//! - `n₁ = (cos θ₁, sin θ₁)`, `n₂ = (cos θ₂, sin θ₂)`: the edges' normals
//!   (perspective makes them non-orthogonal);
//! - `P(u, s)` ([`edge_profile`]): a step blurred to `erf(u/s)` and averaged
//!   over the pixel's width; a Gaussian blur of standard deviation `σ` gives
//!   `s = σ·√2`;
//! - `m`, `gx`, `gy`: the mean level and a linear illumination gradient
//!   (`dx`, `dy` from the window centre);
//! - `A`: half the black–white contrast, its sign the quadrants' colouring.
//!
//! For orthogonal edges along the pixel axes this is exactly a blurred
//! checker quadrant seen by square pixels; otherwise the product is an
//! approximation near the corner, and across a tilted edge the pixel's
//! footprint is a trapezoid rather than a box (see [`edge_profile`]).
//!
//! The nine parameters are fitted by Levenberg–Marquardt with the analytic
//! Jacobian ([`model_and_jacobian`]). Written here rather than taken from a
//! crate: chess-corners offers only the quadratic saddle fit. Measured on the
//! five kamino410 captures (camera RMS reprojection error of
//! `calibrateCamera`, OpenCV's `findChessboardCornersSB` corners: 0.295 px):
//! the saddle fit 0.308 px (radius 2, the default; 0.307–0.309 px with radius
//! 3, 4 or 6), OpenCV's `cornerSubPix` from the same corners 0.307–0.312 px
//! (windows 3–15 px), this fit 0.296 px with a window of 0.35 or 0.4 squares
//! clamped to 15 px, 0.292 px with 0.4 squares clamped to 20 px, 0.287 px with
//! half a square clamped to 30 px (the default), 0.281 px with 0.7 squares
//! clamped to 40 px. Weighting the window's pixels by a Gaussian (σ = the
//! half-width) did worse than uniform weights in a prototype of the fit
//! (0.289 against 0.287 px). On the earlier virtual rig (a 1400 px lens,
//! complete boards) the error against the truth fell from 0.034 px RMS
//! (saddle) to 0.006, 0.005 and 0.004 px for the 0.4/15, 0.5/30 and 0.7/40
//! windows; on the present one (`lumetric-sim` `calib_e2e`, 10 poses) from
//! 0.043 to 0.0066 px with the default. The widest was not chosen: it reaches
//! toward the neighbouring corners, and made one virtual camera-only view an
//! outlier. (The alternatives were measured with an experiment switch,
//! `LUMETRIC_SUBPIX`, in commit d52d8c1, since removed.)
//!
//! A fit that fails, moves the corner by more than
//! [`EdgeFitConfig::max_move_px`], or ends with an implausible blur or
//! contrast keeps the detector's position.

use nalgebra::{SMatrix, SVector};
use rayon::prelude::*;

use crate::image::Image;

/// Number of model parameters: `x₀, y₀, θ₁, θ₂, s, m, gx, gy, A`.
pub const N_PARAMS: usize = 9;

/// Tuning of [`refine_grid`] and [`refine_labelled`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EdgeFitConfig {
    /// Window half-width as a fraction of the local square size in pixels.
    pub window_frac: f64,
    /// Smallest window half-width, px: a corner whose window (from its
    /// square size) would be smaller, or that has not this much image around
    /// it, keeps its position.
    pub min_half: usize,
    /// Largest window half-width, px.
    pub max_half: usize,
    /// Largest accepted move from the starting position, px.
    pub max_move_px: f64,
    /// Levenberg–Marquardt iterations at most.
    pub max_iterations: usize,
}

impl Default for EdgeFitConfig {
    fn default() -> Self {
        Self { window_frac: 0.5, min_half: 4, max_half: 30, max_move_px: 1.5, max_iterations: 50 }
    }
}

/// A corner to refine: where it starts and the directions of its two edges.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CornerSeed {
    /// Starting position, px (pixel centres at integers).
    pub position: [f64; 2],
    /// Direction of the first edge line (any length, not zero).
    pub edge1: [f64; 2],
    /// Direction of the second edge line.
    pub edge2: [f64; 2],
    /// Window half-width, px.
    pub half: usize,
}

/// A converged fit of the two-edge model.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CornerFit {
    /// The corner, px.
    pub position: [f64; 2],
    /// The blur's standard deviation, px (`s / √2`).
    pub sigma: f64,
    /// Half the black–white contrast, grey levels (signed).
    pub amplitude: f64,
    /// RMS of the fit's residuals, grey levels.
    pub rms: f64,
}

/// Model value and its gradient over the nine parameters at pixel `(x, y)`;
/// `centre` is the window centre the illumination gradient is measured from.
pub fn model_and_jacobian(q: &[f64; N_PARAMS], x: f64, y: f64, centre: [f64; 2]) -> (f64, [f64; N_PARAMS]) {
    Model::new(q, centre).value_and_jacobian(x, y)
}

/// The model at one parameter vector, its trigonometry computed once.
struct Model {
    q: [f64; N_PARAMS],
    centre: [f64; 2],
    n1: [f64; 2],
    n2: [f64; 2],
}

impl Model {
    fn new(q: &[f64; N_PARAMS], centre: [f64; 2]) -> Self {
        let (s1, c1) = q[2].sin_cos();
        let (s2, c2) = q[3].sin_cos();
        Self { q: *q, centre, n1: [c1, s1], n2: [c2, s2] }
    }

    /// The model value alone.
    fn value(&self, x: f64, y: f64) -> f64 {
        let [x0, y0, _, _, s, m, gx, gy, a] = self.q;
        let (dx, dy) = (x - x0, y - y0);
        let u1 = self.n1[0] * dx + self.n1[1] * dy;
        let u2 = self.n2[0] * dx + self.n2[1] * dy;
        m + gx * (x - self.centre[0]) + gy * (y - self.centre[1]) + a * edge_profile(u1, s).0 * edge_profile(u2, s).0
    }

    /// The model value and its gradient over the parameters.
    fn value_and_jacobian(&self, x: f64, y: f64) -> (f64, [f64; N_PARAMS]) {
        let [x0, y0, _, _, _, m, gx, gy, a] = self.q;
        let s = self.q[4];
        let [c1, s1] = self.n1;
        let [c2, s2] = self.n2;
        let (dx, dy) = (x - x0, y - y0);
        let (u1, u2) = (c1 * dx + s1 * dy, c2 * dx + s2 * dy);
        let (p1, p1u, p1s) = edge_profile(u1, s);
        let (p2, p2u, p2s) = edge_profile(u2, s);
        let (lx, ly) = (x - self.centre[0], y - self.centre[1]);
        let value = m + gx * lx + gy * ly + a * p1 * p2;
        let jac = [
            -a * (p1u * c1 * p2 + p1 * p2u * c2),
            -a * (p1u * s1 * p2 + p1 * p2u * s2),
            a * p1u * (-s1 * dx + c1 * dy) * p2,
            a * p1 * p2u * (-s2 * dx + c2 * dy),
            a * (p1s * p2 + p1 * p2s),
            1.0,
            lx,
            ly,
            p1 * p2,
        ];
        (value, jac)
    }
}

/// The profile across one edge at signed distance `u` (px) from it: the
/// mean of `erf(t/s)` over `t ∈ [u − ½, u + ½]`, i.e. a Gaussian-blurred
/// step seen by a pixel one pixel wide across the edge, with its derivatives
/// over `u` and over `s`. Returns `(P, ∂P/∂u, ∂P/∂s)`.
///
/// With `G(v) = v·erf(v/s) + (s/√π)·exp(−v²/s²)`, the antiderivative of
/// `erf(v/s)`: `P = G(u + ½) − G(u − ½)`, `∂P/∂u = erf((u+½)/s) − erf((u−½)/s)`
/// and, since `∂G/∂s = exp(−v²/s²)/√π`, `∂P/∂s = (exp(−z₊²) − exp(−z₋²))/√π`.
///
/// The pixel's width matters: a plain `erf` would describe a sharp edge (blur
/// well under a pixel) with the wrong shape, and along an edge parallel to a
/// pixel axis every pixel sees it at the same sub-pixel phase, so that error
/// would not average out but bias the corner by up to a few tenths of a pixel.
/// The box is exact for edges along a pixel axis; across a tilted edge the
/// pixel's footprint is a trapezoid of the same variance, and the phases along
/// the edge vary, so the remaining shape error averages out.
pub fn edge_profile(u: f64, s: f64) -> (f64, f64, f64) {
    /// Beyond this many edge widths `erf` is ±1 and `exp(−z²)` below 10⁻¹⁵.
    const FAR: f64 = 6.0;
    let (zp, zm) = ((u + 0.5) / s, (u - 0.5) / s);
    if zm > FAR {
        return (1.0, 0.0, 0.0);
    }
    if zp < -FAR {
        return (-1.0, 0.0, 0.0);
    }
    let (gp, gm) = ((-zp * zp).exp(), (-zm * zm).exp());
    let (ep, em) = (erf_with_gaussian(zp, gp), erf_with_gaussian(zm, gm));
    let k = s / std::f64::consts::PI.sqrt();
    let p = (u + 0.5) * ep + k * gp - (u - 0.5) * em - k * gm;
    (p, ep - em, (gp - gm) / std::f64::consts::PI.sqrt())
}

/// `erf(z)` given `g = exp(−z²)`, by Abramowitz & Stegun 7.1.26 (absolute
/// error below 1.5·10⁻⁷, i.e. 10⁻⁵ grey levels on a 100-level edge).
/// Hand-written rather than `libm::erf`: it reuses the exponential the
/// profile needs anyway, which halves the cost of the fit's inner loop.
fn erf_with_gaussian(z: f64, g: f64) -> f64 {
    const P: f64 = 0.327_591_1;
    const A: [f64; 5] = [0.254_829_592, -0.284_496_736, 1.421_413_741, -1.453_152_027, 1.061_405_429];
    let t = 1.0 / (1.0 + P * z.abs());
    let poly = t * (A[0] + t * (A[1] + t * (A[2] + t * (A[3] + t * A[4]))));
    (1.0 - poly * g).copysign(z)
}

/// Refines a complete row-major `cols × rows` grid of corners (as
/// [`super::chessboard::detect_chessboard_u8`] orders them) in parallel; see
/// [`refine_labelled`].
pub fn refine_grid(img: &Image<u8>, corners: &[[f64; 2]], inner: (usize, usize), cfg: &EdgeFitConfig) -> Vec<[f64; 2]> {
    let (cols, rows) = inner;
    if corners.len() != cols * rows || cols < 2 || rows < 2 {
        return corners.to_vec();
    }
    refine_labelled(img, corners, &super::chessboard::row_major_labels(inner), cfg)
}

/// Refines corners with grid labels `[c, r]` (a complete board or a part of
/// one, [`super::chessboard::BoardCorners`]) in parallel. Each corner's edge
/// directions and square size come from its grid neighbours (central
/// differences where it has both along an axis, one side otherwise); a
/// corner without a neighbour along both axes, or whose fit is rejected,
/// keeps its position.
pub fn refine_labelled(
    img: &Image<u8>,
    corners: &[[f64; 2]],
    labels: &[[usize; 2]],
    cfg: &EdgeFitConfig,
) -> Vec<[f64; 2]> {
    if corners.len() != labels.len() {
        return corners.to_vec();
    }
    let at: std::collections::HashMap<[usize; 2], usize> = labels.iter().enumerate().map(|(i, l)| (*l, i)).collect();
    (0..corners.len())
        .into_par_iter()
        .map(|i| {
            labelled_seed(corners, labels, &at, i, cfg)
                .and_then(|seed| fit_corner(img, &seed, cfg))
                .map_or(corners[i], |f| f.position)
        })
        .collect()
}

/// The seed of corner `i`: edge directions along its row and column from its
/// labelled neighbours, the window half-width from the shorter grid step.
fn labelled_seed(
    corners: &[[f64; 2]],
    labels: &[[usize; 2]],
    at: &std::collections::HashMap<[usize; 2], usize>,
    i: usize,
    cfg: &EdgeFitConfig,
) -> Option<CornerSeed> {
    let [c, r] = labels[i];
    // The step along one grid axis: (next − previous)/2, or one side.
    let step = |prev: Option<[usize; 2]>, next: [usize; 2]| -> Option<[f64; 2]> {
        let lo = prev.and_then(|l| at.get(&l).copied());
        let hi = at.get(&next).copied();
        let (a, b, n) = match (lo, hi) {
            (Some(a), Some(b)) => (a, b, 2.0),
            (Some(a), None) => (a, i, 1.0),
            (None, Some(b)) => (i, b, 1.0),
            (None, None) => return None,
        };
        let (p, q) = (corners[a], corners[b]);
        Some([(q[0] - p[0]) / n, (q[1] - p[1]) / n])
    };
    let along_row = step(c.checked_sub(1).map(|c| [c, r]), [c + 1, r])?;
    let along_col = step(r.checked_sub(1).map(|r| [c, r]), [c, r + 1])?;
    let square = along_row[0].hypot(along_row[1]).min(along_col[0].hypot(along_col[1]));
    let half = (cfg.window_frac * square).round();
    if half.is_nan() || half < cfg.min_half as f64 {
        // Squares this small: a window of `min_half` would hold the neighbouring corners.
        return None;
    }
    let half = half.min(cfg.max_half as f64) as usize;
    Some(CornerSeed { position: corners[i], edge1: along_row, edge2: along_col, half })
}

/// Fits the two-edge model around `seed`; `None` when the window does not
/// fit the image, the fit fails, or its result is implausible (moved by more
/// than [`EdgeFitConfig::max_move_px`], blur wider than `half/2`,
/// contrast below 2 grey levels, edges closer than ~10° to parallel).
pub fn fit_corner(img: &Image<u8>, seed: &CornerSeed, cfg: &EdgeFitConfig) -> Option<CornerFit> {
    let patch = Patch::around(img, seed.position, seed.half, cfg.min_half)?;
    let (q, cost) = patch.fit(patch.start(seed), cfg.max_iterations)?;
    let position = [q[0], q[1]];
    let moved = (position[0] - seed.position[0]).hypot(position[1] - seed.position[1]);
    let sigma = q[4] / std::f64::consts::SQRT_2;
    let plausible = moved <= cfg.max_move_px
        && sigma <= patch.half as f64 / 2.0
        && q[8].abs() >= 2.0
        && (q[2] - q[3]).sin().abs() > 0.17;
    if !plausible {
        return None;
    }
    let rms = (cost / patch.pixels.len() as f64).sqrt();
    Some(CornerFit { position, sigma, amplitude: q[8], rms })
}

/// The pixels of a square fit window.
struct Patch {
    /// Pixel coordinates and grey levels.
    pixels: Vec<(f64, f64, f64)>,
    /// The window centre (an integer pixel).
    centre: [f64; 2],
    /// Half-width, px.
    half: usize,
}

impl Patch {
    /// The `(2·half+1)²` window around the pixel nearest `p`, shrunk to fit
    /// the image; `None` if it would be smaller than `min_half`.
    fn around(img: &Image<u8>, p: [f64; 2], half: usize, min_half: usize) -> Option<Self> {
        let (w, h) = img.size();
        if !(p[0].is_finite() && p[1].is_finite()) || p[0] < 0.0 || p[1] < 0.0 {
            return None;
        }
        let (cx, cy) = (p[0].round() as usize, p[1].round() as usize);
        if cx >= w || cy >= h {
            return None;
        }
        let room = cx.min(cy).min(w - 1 - cx).min(h - 1 - cy);
        let half = half.min(room);
        if half < min_half.max(1) {
            return None;
        }
        let mut pixels = Vec::with_capacity((2 * half + 1).pow(2));
        for y in cy - half..=cy + half {
            let row = img.row(y);
            for (x, &v) in row.iter().enumerate().take(cx + half + 1).skip(cx - half) {
                pixels.push((x as f64, y as f64, f64::from(v)));
            }
        }
        Some(Self { pixels, centre: [cx as f64, cy as f64], half })
    }

    /// Starting parameters: the seed's position, normals to its edges, a
    /// blur of about 1 px, the mean level and the contrast its quadrants give.
    fn start(&self, seed: &CornerSeed) -> [f64; N_PARAMS] {
        let normal = |d: [f64; 2]| d[1].atan2(d[0]) + std::f64::consts::FRAC_PI_2;
        let (t1, t2) = (normal(seed.edge1), normal(seed.edge2));
        let [x0, y0] = seed.position;
        let n = self.pixels.len() as f64;
        let mean = self.pixels.iter().map(|p| p.2).sum::<f64>() / n;
        let contrast = self
            .pixels
            .iter()
            .map(|&(x, y, v)| {
                let u1 = t1.cos() * (x - x0) + t1.sin() * (y - y0);
                let u2 = t2.cos() * (x - x0) + t2.sin() * (y - y0);
                (v - mean) * (u1 * u2).signum()
            })
            .sum::<f64>()
            / n;
        [x0, y0, t1, t2, 1.5, mean, 0.0, 0.0, contrast]
    }
}

type Vec9 = SVector<f64, N_PARAMS>;
type Mat9 = SMatrix<f64, N_PARAMS, N_PARAMS>;

impl Patch {
    /// Levenberg–Marquardt (Marquardt's diagonal damping) from `q`: the
    /// fitted parameters and their sum of squared residuals, or `None` if
    /// the start cannot be evaluated or the loop ends without converging.
    /// Converged: a step moves the corner by less than 10⁻⁴ px (the position
    /// is what is wanted; the other parameters may still drift), or lowers
    /// the cost by less than a relative 10⁻¹⁰, or no damping lowers it.
    ///
    /// Hand-written rather than the shared [`super::lm`] loop: fixed-size
    /// 9×9 algebra, residuals and normal equations in one pass over the
    /// window, and a stopping rule on the corner position keep the cost per
    /// corner to a few passes.
    fn fit(&self, q: [f64; N_PARAMS], max_iterations: usize) -> Option<([f64; N_PARAMS], f64)> {
        let mut q = Vec9::from(q);
        let (mut cost, mut jtj, mut jtr) = self.normal_equations(&q)?;
        let mut mu = 1e-3;
        for _ in 0..max_iterations {
            let mut step = None;
            for _ in 0..12 {
                let mut a = jtj;
                for k in 0..N_PARAMS {
                    a[(k, k)] += mu * jtj[(k, k)].max(1e-12);
                }
                let Some(delta) = a.cholesky().map(|c| c.solve(&(-jtr))) else {
                    mu *= 10.0;
                    continue;
                };
                let trial = q + delta;
                match self.cost(&trial) {
                    Some(c) if c < cost => {
                        step = Some((trial, delta, c));
                        break;
                    }
                    _ => mu *= 10.0,
                }
            }
            let Some((trial, delta, new_cost)) = step else {
                return Some((q.into(), cost));
            };
            let small = delta[0].hypot(delta[1]) < 1e-4 || (cost - new_cost) < 1e-10 * cost;
            q = trial;
            mu = (mu / 10.0).max(1e-12);
            (cost, jtj, jtr) = self.normal_equations(&q)?;
            if small {
                return Some((q.into(), cost));
            }
        }
        None
    }

    /// The model at `q`, `None` where it is degenerate (no edge width) or not finite.
    fn model(&self, q: &Vec9) -> Option<Model> {
        let q: [f64; N_PARAMS] = (*q).into();
        (q[4] >= 1e-3 && q.iter().all(|v| v.is_finite())).then(|| Model::new(&q, self.centre))
    }

    /// Sum of squared residuals at `q`.
    fn cost(&self, q: &Vec9) -> Option<f64> {
        let model = self.model(q)?;
        Some(self.pixels.iter().map(|&(x, y, v)| (model.value(x, y) - v).powi(2)).sum())
    }

    /// Sum of squared residuals, `JᵀJ` and `Jᵀr` at `q`.
    fn normal_equations(&self, q: &Vec9) -> Option<(f64, Mat9, Vec9)> {
        let model = self.model(q)?;
        let mut cost = 0.0;
        let mut jtj = [[0.0; N_PARAMS]; N_PARAMS];
        let mut jtr = [0.0; N_PARAMS];
        for &(x, y, v) in &self.pixels {
            let (value, j) = model.value_and_jacobian(x, y);
            let r = value - v;
            cost += r * r;
            for a in 0..N_PARAMS {
                jtr[a] += j[a] * r;
                for b in a..N_PARAMS {
                    jtj[a][b] += j[a] * j[b];
                }
            }
        }
        let m = Mat9::from_fn(|a, b| if a <= b { jtj[a][b] } else { jtj[b][a] });
        Some((cost, m, Vec9::from(jtr)))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A corner at `p0` with edges along `angle` and `angle + open`, rendered
    /// with `ss`×`ss` supersampling, a Gaussian blur of `sigma` px (applied as
    /// erf profiles per edge, exact for a right angle), levels 40 / 210, a
    /// gentle illumination ramp and deterministic noise of `noise` grey levels.
    fn render_corner(p0: [f64; 2], angle: f64, open: f64, sigma: f64, noise: f64, ss: usize) -> Image<u8> {
        let (n1, n2) = (angle + std::f64::consts::FRAC_PI_2, angle + open + std::f64::consts::FRAC_PI_2);
        let mut state = 0x9E37_79B9_7F4A_7C15u64;
        Image::from_fn(64, 64, |px, py| {
            let mut acc = 0.0;
            for sy in 0..ss {
                for sx in 0..ss {
                    let x = px as f64 + (sx as f64 + 0.5) / ss as f64 - 0.5 - p0[0];
                    let y = py as f64 + (sy as f64 + 0.5) / ss as f64 - 0.5 - p0[1];
                    let u1 = n1.cos() * x + n1.sin() * y;
                    let u2 = n2.cos() * x + n2.sin() * y;
                    let s = sigma * std::f64::consts::SQRT_2;
                    acc += libm::erf(u1 / s) * libm::erf(u2 / s);
                }
            }
            // xorshift noise, uniform in [-noise, noise]
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            let e = (state >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0;
            let ramp = 0.4 * (px as f64 - 32.0);
            (125.0 + ramp + 85.0 * acc / (ss * ss) as f64 + noise * e).round().clamp(0.0, 255.0) as u8
        })
    }

    #[test]
    fn analytic_jacobian_matches_central_differences() {
        let q = [10.3, 9.7, 0.4, 2.1, 1.7, 120.0, 0.5, -0.3, -80.0];
        let centre = [10.0, 10.0];
        for &(x, y) in &[(8.0, 11.0), (10.0, 10.0), (13.0, 6.0), (11.0, 9.0)] {
            let (_, j) = model_and_jacobian(&q, x, y, centre);
            for k in 0..N_PARAMS {
                let h = 1e-6 * (1.0 + q[k].abs());
                let (mut a, mut b) = (q, q);
                a[k] += h;
                b[k] -= h;
                let num = (model_and_jacobian(&a, x, y, centre).0 - model_and_jacobian(&b, x, y, centre).0) / (2.0 * h);
                // The analytic slopes are those of the exact profile; the
                // erf approximation's own slope differs by up to ~10⁻⁵ (see
                // `edge_profile_is_the_pixel_mean_of_the_blurred_step`), which
                // the contrast `A` scales.
                let tol = 1e-5 * (1.0 + num.abs()) + 1e-5 * q[8].abs();
                assert!((num - j[k]).abs() < tol, "d/dq{k} at ({x}, {y}): {} vs {num}", j[k]);
            }
        }
    }

    #[test]
    fn erf_approximation_is_within_its_bound_of_libm() {
        for k in -600..=600 {
            let z = f64::from(k) * 0.01;
            let e = erf_with_gaussian(z, (-z * z).exp());
            assert!((e - libm::erf(z)).abs() < 1.5e-7, "erf({z}) = {e}, libm {}", libm::erf(z));
        }
    }

    /// The mean of `erf(t/s)` over `[u − ½, u + ½]` by the midpoint rule.
    fn box_mean_erf(u: f64, s: f64) -> f64 {
        let n = 20_000;
        (0..n).map(|i| libm::erf((u - 0.5 + (f64::from(i) + 0.5) / f64::from(n)) / s)).sum::<f64>() / f64::from(n)
    }

    #[test]
    fn edge_profile_is_the_pixel_mean_of_the_blurred_step() {
        for &s in &[0.05, 0.4, 1.0, 2.5] {
            for k in -40..=40 {
                let u = f64::from(k) * 0.137;
                let (p, pu, ps) = edge_profile(u, s);
                assert!((p - box_mean_erf(u, s)).abs() < 1e-6, "P({u}, {s}) = {p}, oracle {}", box_mean_erf(u, s));
                let h = 1e-6;
                let nu = (edge_profile(u + h, s).0 - edge_profile(u - h, s).0) / (2.0 * h);
                let ns = (edge_profile(u, s + h).0 - edge_profile(u, s - h).0) / (2.0 * h);
                assert!((pu - nu).abs() < 1e-5 && (ps - ns).abs() < 1e-5, "slopes at ({u}, {s}): {pu} {nu}, {ps} {ns}");
            }
        }
        // a sharp edge: the linear ramp of the covered fraction
        assert!((edge_profile(0.2, 1e-3).0 - 0.4).abs() < 1e-6);
    }

    #[test]
    fn model_is_the_profile_product_plus_the_ramp() {
        let q = [5.0, 5.0, 0.0, std::f64::consts::FRAC_PI_2, 1.0, 100.0, 2.0, 0.0, 50.0];
        let (v, _) = model_and_jacobian(&q, 6.0, 7.0, [5.0, 5.0]);
        let want = 100.0 + 2.0 + 50.0 * box_mean_erf(1.0, 1.0) * box_mean_erf(2.0, 1.0);
        assert!((v - want).abs() < 1e-4, "{v} vs {want}");
        let far = model_and_jacobian(&q, 50.0, -40.0, [5.0, 5.0]).0;
        assert!((far - (100.0 + 90.0 - 50.0)).abs() < 1e-9, "{far}");
    }

    #[test]
    fn synthetic_corners_are_found_to_a_few_hundredths_of_a_pixel() {
        let cfg = EdgeFitConfig::default();
        let mut worst: f64 = 0.0;
        for (k, &(angle, open)) in
            [(0.0, std::f64::consts::FRAC_PI_2), (0.35, 1.4), (0.8, 1.9), (-0.6, 1.2), (1.2, 1.6)].iter().enumerate()
        {
            let p0 = [31.3 + 0.17 * k as f64, 32.62 - 0.23 * k as f64];
            let img = render_corner(p0, angle, open, 1.2, 4.0, 8);
            // a start 0.6 px off, edge directions 3° off
            let seed = CornerSeed {
                position: [p0[0].round() + 0.4, p0[1].round() - 0.4],
                edge1: [(angle + 0.05f64).cos(), (angle + 0.05f64).sin()],
                edge2: [(angle + open - 0.05).cos(), (angle + open - 0.05).sin()],
                half: 12,
            };
            let fit = fit_corner(&img, &seed, &cfg).expect("fit");
            let err = (fit.position[0] - p0[0]).hypot(fit.position[1] - p0[1]);
            eprintln!("angle {angle} open {open}: error {err:.4} px, sigma {:.3}, rms {:.2}", fit.sigma, fit.rms);
            assert!((fit.sigma - 1.2).abs() < 0.25, "sigma {}", fit.sigma);
            worst = worst.max(err);
        }
        // Uniform noise of ±4 levels on an 85-level edge over ~600 edge pixels:
        // the position noise is of the order of a hundredth of a pixel.
        assert!(worst < 0.03, "worst corner error {worst} px");
    }

    #[test]
    fn sharp_corner_along_the_pixel_axes_is_not_pulled_to_the_pixel_grid() {
        // Blur well under a pixel, edges (nearly) along the pixel axes: every
        // pixel along an edge sees it at the same phase, the case where a
        // model without the pixel's width is biased by tenths of a pixel.
        let cfg = EdgeFitConfig::default();
        let mut worst: f64 = 0.0;
        for &(angle, frac) in &[(0.0, 0.1), (0.0, 0.3), (0.0, 0.5), (0.01, 0.2), (-0.02, 0.4), (0.0, 0.85)] {
            let p0 = [31.0 + frac, 32.0 - 0.7 * frac];
            let img = render_corner(p0, angle, std::f64::consts::FRAC_PI_2, 0.2, 1.0, 24);
            let seed = CornerSeed {
                position: [p0[0].round(), p0[1].round()],
                edge1: [angle.cos(), angle.sin()],
                edge2: [-angle.sin(), angle.cos()],
                half: 12,
            };
            let fit = fit_corner(&img, &seed, &cfg).expect("fit");
            let err = (fit.position[0] - p0[0]).hypot(fit.position[1] - p0[1]);
            eprintln!("sharp, angle {angle} phase {frac}: error {err:.4} px, sigma {:.3}", fit.sigma);
            worst = worst.max(err);
        }
        // 24×24 supersampling quantises a pixel's covered fraction to ~1/500
        // after the 0.2 px blur smooths the staircase: a few thousandths of a pixel.
        assert!(worst < 0.02, "worst corner error {worst} px");
    }

    #[test]
    fn flat_patch_and_border_corner_keep_no_fit() {
        let cfg = EdgeFitConfig::default();
        let flat = Image::new(64, 64, 128u8);
        let seed = CornerSeed { position: [32.0, 32.0], edge1: [1.0, 0.0], edge2: [0.0, 1.0], half: 10 };
        assert!(fit_corner(&flat, &seed, &cfg).is_none());
        let img = render_corner([2.0, 30.0], 0.0, std::f64::consts::FRAC_PI_2, 1.0, 0.0, 4);
        let seed = CornerSeed { position: [2.0, 30.0], ..seed };
        assert!(fit_corner(&img, &seed, &cfg).is_none(), "a window of 2 px at the border");
    }
}
