//! Structured-light stereo: camera-1 pixels matched to camera 2 by projector
//! code, then triangulated between the two cameras.
//!
//! Both cameras decode the same projected code, so a camera-1 pixel whose
//! code is `(x, y)` sees the point that camera 2 sees where its own code map
//! takes the value `(x, y)`. That place is found with sub-pixel precision by
//! inverting camera 2's code map locally:
//!
//! - **Both axes coded** ([`invert_2d`]): a seed is the camera-2 pixel whose
//!   rounded code is the target's (an index over the projector grid); around
//!   it, each code map is fitted by least squares with an affine function of
//!   the pixel offset over a `(2h+1)²` window ([`fit_plane`]); the two affine
//!   maps are solved for the offset where they equal the target
//!   ([`solve_affine_pair`]); the window moves to the solution until it stays
//!   within one pixel of the window's centre. A Gray code's staircase of whole
//!   columns is averaged by the fit into the underlying smooth map, which is
//!   what makes the match sub-pixel although the codes are whole numbers.
//! - **One axis coded** ([`invert_along_epipolar`]): camera-1's ray is marched
//!   in camera 2 along its epipolar curve (half-pixel steps, distortion
//!   included, within the depth range); where the sampled code crosses the
//!   target, a straight line is fitted to the code against the arc length
//!   ([`fit_line`]) and solved. A line crossed at two places far apart (two
//!   surfaces carrying the same code) is ambiguous and left unmatched. To keep
//!   this fast, a pixel first searches only a few windows around the depth of
//!   its left neighbour's match, and the whole curve when that finds nothing
//!   (so a second crossing far from the neighbour's depth goes unseen there).
//!
//! Samples whose code differs from the target by more than the window can hold
//! (another surface beyond an edge) are left out of the fits, then samples off
//! the first fit by more than 1.5 codes, and a fit whose residual RMS exceeds
//! [`StereoMatchOptions::max_fit_rms_code`] gives no match.
//!
//! [`triangulate_matches`] then intersects camera 1's and camera 2's rays
//! (the midpoint of their closest approach, [`super::triangulate::triangulate_midpoint`]
//! on [`StereoRig::camera_pair`]); points whose rays pass further apart than
//! [`StereoMatchOptions::max_ray_gap`] or whose camera-1 depth is outside
//! [`StereoMatchOptions::z_range`] are dropped. Rows run in parallel.
//!
//! The projector's calibration is not used: only the two cameras'.

use nalgebra::{Matrix3, Vector3};
use rayon::prelude::*;

use super::camera::Projection;
use super::stereo_rig::StereoRig;
use super::triangulate::{triangulate_midpoint, PointMap};
use crate::codec::{Correspondence, Status};
use crate::image::Image;
use crate::limits::{self, LimitError};

/// Options of [`match_codes`] and [`triangulate_matches`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StereoMatchOptions {
    /// Half side of the camera-2 window of the local fit, px (default 3: 7×7 pixels).
    pub half_window_px: usize,
    /// Largest RMS residual of a local fit, projector px (default 1).
    pub max_fit_rms_code: f64,
    /// Largest gap between the two cameras' rays, in the rig's unit (default 1).
    pub max_ray_gap: f64,
    /// Accepted camera-1 depth `[min, max]`, in the rig's unit (default `(0, ∞)`).
    pub z_range: (f64, f64),
}

impl Default for StereoMatchOptions {
    fn default() -> Self {
        Self { half_window_px: 3, max_fit_rms_code: 1.0, max_ray_gap: 1.0, z_range: (0.0, f64::INFINITY) }
    }
}

/// Why two decoded captures cannot be matched (bad input, never a bad pixel).
#[derive(Debug, thiserror::Error)]
pub enum StereoMatchError {
    /// A capture's camera size is not its camera's in the rig.
    #[error("{which}'s decoded capture is {got_w}x{got_h} pixels, the rig's {which} is {want_w}x{want_h}")]
    CameraSize {
        /// `camera1` or `camera2`.
        which: &'static str,
        /// Capture width.
        got_w: usize,
        /// Capture height.
        got_h: usize,
        /// Rig width.
        want_w: u32,
        /// Rig height.
        want_h: u32,
    },
    /// The two captures were decoded for different projectors.
    #[error("camera1's capture is coded for a {w1}x{h1} projector, camera2's for {w2}x{h2}: expected one projector")]
    ProjectorSize {
        /// Camera-1 capture's projector width.
        w1: u32,
        /// Its height.
        h1: u32,
        /// Camera-2 capture's projector width.
        w2: u32,
        /// Its height.
        h2: u32,
    },
    /// The captures do not code the same axes.
    #[error("camera1's capture codes {a1}, camera2's codes {a2}: expected the same axes in both")]
    Axes {
        /// Axes of camera 1's capture.
        a1: &'static str,
        /// Axes of camera 2's capture.
        a2: &'static str,
    },
    /// One coded axis needs the epipolar search, which needs pinhole cameras.
    #[error("with one coded axis the match runs along epipolar lines, which needs two pinhole cameras; the rig's {which} is telecentric")]
    Telecentric {
        /// The telecentric camera.
        which: &'static str,
    },
    /// An option is out of range.
    #[error("{field} must be {expected}, got {value}")]
    Option {
        /// The option.
        field: &'static str,
        /// Its value.
        value: String,
        /// What is accepted.
        expected: &'static str,
    },
    /// A size is over its limit.
    #[error(transparent)]
    Limit(#[from] LimitError),
    /// The rig does not validate.
    #[error(transparent)]
    Rig(#[from] super::rig::RigError),
}

/// A camera's decoded code maps: projector x (and y) per pixel, NaN where invalid.
#[derive(Debug, Clone)]
pub struct CodeMaps {
    width: usize,
    height: usize,
    x: Option<Vec<f32>>,
    y: Option<Vec<f32>>,
}

impl CodeMaps {
    /// The valid pixels of a decoded correspondence (other pixels become NaN).
    #[must_use]
    pub fn from_correspondence(corr: &Correspondence) -> Self {
        let status = corr.status.as_slice();
        let keep = |m: &Option<Image<f32>>| {
            m.as_ref().map(|m| {
                m.as_slice()
                    .iter()
                    .zip(status)
                    .map(|(&v, &s)| if s == Status::Valid as u8 && v.is_finite() { v } else { f32::NAN })
                    .collect()
            })
        };
        let (width, height) = corr.size();
        let mut maps = Self { width, height, x: keep(&corr.proj_x), y: keep(&corr.proj_y) };
        maps.drop_half_pixels();
        maps
    }

    /// Maps given as images of one size (NaN where unknown), e.g. a virtual rig's true
    /// projector coordinates. `None` when the sizes differ or neither map is given.
    #[must_use]
    pub fn from_maps(x: Option<&Image<f32>>, y: Option<&Image<f32>>) -> Option<Self> {
        let size = x.or(y)?.size();
        if x.is_some_and(|m| m.size() != size) || y.is_some_and(|m| m.size() != size) {
            return None;
        }
        let mut maps = Self {
            width: size.0,
            height: size.1,
            x: x.map(|m| m.as_slice().to_vec()),
            y: y.map(|m| m.as_slice().to_vec()),
        };
        maps.drop_half_pixels();
        Some(maps)
    }

    /// A pixel known in one axis but not the other is unknown in both.
    fn drop_half_pixels(&mut self) {
        if let (Some(x), Some(y)) = (self.x.as_mut(), self.y.as_mut()) {
            for (a, b) in x.iter_mut().zip(y.iter_mut()) {
                if !(a.is_finite() && b.is_finite()) {
                    *a = f32::NAN;
                    *b = f32::NAN;
                }
            }
        }
    }

    /// `(width, height)`.
    #[must_use]
    pub fn size(&self) -> (usize, usize) {
        (self.width, self.height)
    }

    fn axes(&self) -> &'static str {
        match (self.x.is_some(), self.y.is_some()) {
            (true, true) => "columns and rows",
            (true, false) => "columns only",
            (false, true) => "rows only",
            (false, false) => "nothing",
        }
    }

    /// The code at pixel `(u, v)`: `[x, y]` of the coded axes (NaN for an uncoded one),
    /// `None` outside the image or where unknown.
    #[must_use]
    pub fn at(&self, u: usize, v: usize) -> Option<[f64; 2]> {
        if u >= self.width || v >= self.height {
            return None;
        }
        let i = v * self.width + u;
        let get = |m: &Option<Vec<f32>>| m.as_ref().map_or(Some(f64::NAN), |m| m.get(i).map(|&c| f64::from(c)));
        let (x, y) = (get(&self.x)?, get(&self.y)?);
        let known = (self.x.is_none() || x.is_finite()) && (self.y.is_none() || y.is_finite());
        known.then_some([x, y])
    }

    /// The single coded axis (0 = x, 1 = y) when only one is coded.
    fn single_axis(&self) -> Option<usize> {
        match (self.x.is_some(), self.y.is_some()) {
            (true, false) => Some(0),
            (false, true) => Some(1),
            _ => None,
        }
    }
}

/// Least-squares fit of `code ≈ a + b·du + c·dv` to samples `(du, dv, code)`:
/// `[a, b, c]` and the RMS residual. `None` with fewer than 4 samples or
/// samples on one line.
#[must_use]
pub fn fit_plane(samples: &[(f64, f64, f64)]) -> Option<([f64; 3], f64)> {
    if samples.len() < 4 {
        return None;
    }
    let mut m = Matrix3::zeros();
    let mut r = Vector3::zeros();
    for &(du, dv, c) in samples {
        let row = Vector3::new(1.0, du, dv);
        m += row * row.transpose();
        r += row * c;
    }
    // The normal matrix of samples on one line is singular; refuse near-singular ones too.
    let scale = m[(1, 1)].max(m[(2, 2)]).max(1.0);
    if m.determinant().abs() <= 1e-9 * scale * scale * m[(0, 0)] {
        return None;
    }
    let p = m.try_inverse()? * r;
    let ss: f64 = samples.iter().map(|&(du, dv, c)| (p[0] + p[1] * du + p[2] * dv - c).powi(2)).sum();
    let n = samples.len() as f64;
    Some(([p[0], p[1], p[2]], (ss / n).sqrt()))
}

/// Least-squares fit of `code ≈ a + b·s` to samples `(s, code)`: `[a, b]` and the
/// RMS residual. `None` with fewer than 3 samples or all at one `s`.
#[must_use]
pub fn fit_line(samples: &[(f64, f64)]) -> Option<([f64; 2], f64)> {
    if samples.len() < 3 {
        return None;
    }
    let n = samples.len() as f64;
    let (ms, mc) = samples.iter().fold((0.0, 0.0), |(a, b), &(s, c)| (a + s / n, b + c / n));
    let (sxx, sxy) = samples.iter().fold((0.0, 0.0), |(a, b), &(s, c)| (a + (s - ms).powi(2), b + (s - ms) * (c - mc)));
    if sxx <= 1e-12 {
        return None;
    }
    let b = sxy / sxx;
    let a = mc - b * ms;
    let ss: f64 = samples.iter().map(|&(s, c)| (a + b * s - c).powi(2)).sum();
    Some(([a, b], (ss / n).sqrt()))
}

/// The offset `(du, dv)` where two affine maps `a + b·du + c·dv` take the values
/// `(tx, ty)`; `None` when their gradients are (nearly) parallel.
#[must_use]
pub fn solve_affine_pair(px: [f64; 3], py: [f64; 3], tx: f64, ty: f64) -> Option<(f64, f64)> {
    let det = px[1] * py[2] - px[2] * py[1];
    let norm = (px[1].hypot(px[2])) * (py[1].hypot(py[2]));
    if det.is_nan() || norm.is_nan() || det.abs() <= 1e-6 * norm {
        return None;
    }
    let (rx, ry) = (tx - px[0], ty - py[0]);
    let du = (rx * py[2] - px[2] * ry) / det;
    let dv = (px[1] * ry - rx * py[1]) / det;
    (du.is_finite() && dv.is_finite()).then_some((du, dv))
}

/// The sub-pixel camera-2 position `[u, v]` where the two code maps of `maps`
/// take `target` (projector x, y), starting at pixel `seed`; see the
/// [module documentation](self). `None` when the fits fail, wander off the
/// image or do not settle within 5 moves of the window.
#[must_use]
pub fn invert_2d(
    maps: &CodeMaps,
    seed: (usize, usize),
    target: [f64; 2],
    opts: &StereoMatchOptions,
) -> Option<[f64; 2]> {
    let h = opts.half_window_px.max(1);
    let hi = isize::try_from(h).ok()?;
    // Codes further from the target than the window can span belong to another surface.
    let gate = 2.0 * h as f64 + 2.0;
    let (mut cu, mut cv) = seed;
    for _ in 0..5 {
        let mut sx = Vec::with_capacity((2 * h + 1) * (2 * h + 1));
        let mut sy = Vec::with_capacity(sx.capacity());
        for dv in -hi..=hi {
            for du in -hi..=hi {
                let (Some(u), Some(v)) = (cu.checked_add_signed(du), cv.checked_add_signed(dv)) else { continue };
                let Some([x, y]) = maps.at(u, v) else { continue };
                if (x - target[0]).abs() <= gate && (y - target[1]).abs() <= gate {
                    sx.push((du as f64, dv as f64, x));
                    sy.push((du as f64, dv as f64, y));
                }
            }
        }
        let (px, rx) = robust_plane(&mut sx)?;
        let (py, ry) = robust_plane(&mut sy)?;
        if rx.max(ry) > opts.max_fit_rms_code {
            return None;
        }
        let (du, dv) = solve_affine_pair(px, py, target[0], target[1])?;
        let (u, v) = (cu as f64 + du, cv as f64 + dv);
        if !(u >= -0.5 && v >= -0.5 && u < maps.width as f64 - 0.5 && v < maps.height as f64 - 0.5) {
            return None;
        }
        if du.abs() <= 1.0 && dv.abs() <= 1.0 {
            return Some([u, v]);
        }
        // Round to the nearest pixel (u, v ≥ −0.5 here, so the cast cannot wrap).
        (cu, cv) = ((u + 0.5).floor() as usize, (v + 0.5).floor() as usize);
    }
    None
}

/// [`fit_plane`], then again without the samples off the first fit by more than 1.5 codes.
fn robust_plane(samples: &mut Vec<(f64, f64, f64)>) -> Option<([f64; 3], f64)> {
    let (p, _) = fit_plane(samples)?;
    samples.retain(|&(du, dv, c)| (p[0] + p[1] * du + p[2] * dv - c).abs() <= 1.5);
    fit_plane(samples)
}

/// The sub-pixel camera-2 position where the single coded axis of `maps` takes
/// `target`, along the epipolar curve of camera-1 pixel `(u1, v1)`; see the
/// [module documentation](self). `None` when the curve does not cross the
/// target, crosses it at two places, or the fit fails.
#[must_use]
pub fn invert_along_epipolar(
    maps: &CodeMaps,
    rig: &StereoRig,
    (u1, v1): (f64, f64),
    target: f64,
    opts: &StereoMatchOptions,
) -> Option<[f64; 2]> {
    invert_epipolar_hinted(maps, rig, (u1, v1), target, opts, None).map(|(p, _)| p)
}

/// [`invert_along_epipolar`] that first searches only near inverse depth `hint`
/// (a neighbour's match: a few windows of arc length around it), then the
/// whole curve; returns the position and its inverse depth.
fn invert_epipolar_hinted(
    maps: &CodeMaps,
    rig: &StereoRig,
    (u1, v1): (f64, f64),
    target: f64,
    opts: &StereoMatchOptions,
    hint: Option<f64>,
) -> Option<([f64; 2], f64)> {
    if let Some(w) = hint {
        let span = 4.0 * opts.half_window_px.max(1) as f64 + 8.0;
        if let Some(found) = epipolar_crossing(maps, rig, (u1, v1), target, opts, Some((w, span))) {
            return Some(found);
        }
    }
    epipolar_crossing(maps, rig, (u1, v1), target, opts, None)
}

fn epipolar_crossing(
    maps: &CodeMaps,
    rig: &StereoRig,
    (u1, v1): (f64, f64),
    target: f64,
    opts: &StereoMatchOptions,
    around: Option<(f64, f64)>,
) -> Option<([f64; 2], f64)> {
    let axis = maps.single_axis()?;
    if rig.camera1.projection != Projection::Pinhole || rig.camera2.projection != Projection::Pinhole {
        return None;
    }
    let samples = epipolar_samples(maps, rig, (u1, v1), axis, opts.z_range, around)?;
    // Crossings: sign changes of code − target over valid neighbours (a run of
    // samples exactly on the target sits between).
    let h = opts.half_window_px.max(1) as f64;
    let mut crossings: Vec<f64> = Vec::new();
    let mut last: Option<(f64, f64)> = None; // (s, sign) of the last valid sample off the target
    let mut prev: Option<(f64, f64)> = None;
    for &(s, _, _, c, _) in &samples {
        if !c.is_finite() {
            last = None;
            prev = None;
            continue;
        }
        // A jump of more than a window's worth of codes is an edge, not a crossing.
        if prev.is_some_and(|(_, pc)| (c - pc).abs() > 2.0 * h + 2.0) {
            last = None;
        }
        prev = Some((s, c));
        let d = c - target;
        if d == 0.0 {
            continue;
        }
        if let Some((ls, sign)) = last {
            if sign * d < 0.0 {
                crossings.push(0.5 * (ls + s));
            }
        }
        last = Some((s, d.signum()));
    }
    let first = *crossings.first()?;
    if crossings.iter().any(|&s| (s - first).abs() > 2.0 * h) {
        return None;
    }
    let gate = 2.0 * h + 2.0;
    let mut fit: Vec<(f64, f64)> = samples
        .iter()
        .filter(|&&(s, _, _, c, _)| c.is_finite() && (s - first).abs() <= h && (c - target).abs() <= gate)
        .map(|&(s, _, _, c, _)| (s - first, c))
        .collect();
    let (p, _) = fit_line(&fit)?;
    fit.retain(|&(s, c)| (p[0] + p[1] * s - c).abs() <= 1.5);
    let (p, rms) = fit_line(&fit)?;
    if rms > opts.max_fit_rms_code || p[1] == 0.0 {
        return None;
    }
    let s = first + (target - p[0]) / p[1];
    if (s - first).abs() > h + 1.0 {
        return None;
    }
    // Interpolate the pixel position at arc length s.
    let k = samples.partition_point(|&(sk, _, _, _, _)| sk < s);
    let (a, b) = (samples.get(k.checked_sub(1)?)?, samples.get(k)?);
    let t = if b.0 > a.0 { (s - a.0) / (b.0 - a.0) } else { 0.0 };
    Some(([a.1 + t * (b.1 - a.1), a.2 + t * (b.2 - a.2)], a.4 + t * (b.4 - a.4)))
}

/// One sample along an epipolar curve: arc length (px), u, v, code, inverse depth.
type EpipolarSample = (f64, f64, f64, f64, f64);

/// Samples `(arc length px, u, v, code, inverse depth)` of camera 2's code along
/// the epipolar curve of camera-1 pixel `(u1, v1)`, about half a pixel apart,
/// inside camera 2's image and the depth range, farthest to nearest; with
/// `around = (w, span)`, only within `span` px of the curve's point at inverse depth `w`.
fn epipolar_samples(
    maps: &CodeMaps,
    rig: &StereoRig,
    (u1, v1): (f64, f64),
    axis: usize,
    z_range: (f64, f64),
    around: Option<(f64, f64)>,
) -> Option<Vec<EpipolarSample>> {
    let ray = rig.camera1.ray(u1, v1)?;
    let p = &rig.camera2_from_camera1;
    let (o, d) = (p.transform_point(&ray.origin), p.transform_vector(&ray.dir));
    // Depth t along the ray: camera-1 z = ray.origin.z + t·dir.z within z_range.
    let dz = ray.dir.z;
    if dz <= 0.0 {
        return None;
    }
    let t_lo = ((z_range.0 - ray.origin.z) / dz).max(1e-6);
    let t_hi = (z_range.1 - ray.origin.z) / dz;
    // March in inverse depth w = 1/t (the far end, w → 0, stays finite).
    let mut w_hi = 1.0 / t_lo;
    let mut w_lo = if t_hi.is_finite() { 1.0 / t_hi.max(t_lo) } else { 0.0 };
    let cam = &rig.camera2;
    let project = |w: f64| cam.project(&(d + o * w)); // = the point at t = 1/w, scaled by w
                                                      // Inverse-depth change for a move of half a pixel at w (sign: direction of travel).
    let step = |w: f64, dir: f64| -> Option<f64> {
        let px = project(w)?;
        let dw = (w.abs() * 1e-6).max(1e-12) * dir;
        let q = project(w + dw)?;
        let speed = (q.x - px.x).hypot(q.y - px.y) / dw.abs();
        (speed.is_finite() && speed > 0.0).then(|| 0.5 / speed)
    };
    let (width, height) = maps.size();
    let max_steps = 8 * (width + height) + 16;
    let mut max_len = f64::INFINITY;
    if let Some((w0, span)) = around {
        if !(w0 >= w_lo && w0 <= w_hi) {
            return Some(Vec::new());
        }
        // Walk back `span` px from w0, then march at most 2·span forward.
        let mut w = w0;
        let mut walked = 0.0;
        while walked < span && w > w_lo {
            let Some(dw) = step(w, -1.0) else { break };
            w = (w - dw).max(w_lo);
            walked += 0.5;
        }
        w_lo = w;
        let mut w = w0;
        let mut walked = 0.0;
        while walked < span && w < w_hi {
            let Some(dw) = step(w, 1.0) else { break };
            w += dw;
            walked += 0.5;
        }
        w_hi = w_hi.min(w);
        max_len = 2.0 * span + 1.0;
    }
    let mut out = Vec::new();
    let mut w = w_lo;
    let mut prev: Option<(f64, f64)> = None;
    let mut s = 0.0;
    for _ in 0..max_steps {
        if w > w_hi || s > max_len {
            break;
        }
        let Some(px) = project(w) else { break };
        if let Some((pu, pv)) = prev {
            s += (px.x - pu).hypot(px.y - pv);
        }
        prev = Some((px.x, px.y));
        if cam.contains(px.x, px.y) {
            let c = sample_code(maps, px.x, px.y, axis);
            out.push((s, px.x, px.y, c, w));
        } else if !out.is_empty() {
            break;
        }
        let Some(dw) = step(w, 1.0) else { break };
        w += dw;
    }
    Some(out)
}

/// The code of `axis` at `(u, v)`: bilinear between the four pixels around it
/// when all are known and within 2 codes of each other (a smooth map), else the
/// nearest pixel's (a staircase, or an edge); NaN where unknown.
fn sample_code(maps: &CodeMaps, u: f64, v: f64, axis: usize) -> f64 {
    if !(u >= -0.5 && v >= -0.5) {
        return f64::NAN;
    }
    let nearest = || maps.at((u + 0.5).floor() as usize, (v + 0.5).floor() as usize).map_or(f64::NAN, |c| c[axis]);
    let (u0, v0) = (u.max(0.0).floor(), v.max(0.0).floor());
    let (fu, fv) = (u - u0, v - v0);
    let (iu, iv) = (u0 as usize, v0 as usize);
    let get = |du: usize, dv: usize| maps.at(iu + du, iv + dv).map(|c| c[axis]);
    let (Some(a), Some(b), Some(c), Some(d)) = (get(0, 0), get(1, 0), get(0, 1), get(1, 1)) else { return nearest() };
    let (lo, hi) = [a, b, c, d].iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(l, h), &x| (l.min(x), h.max(x)));
    if hi - lo > 2.0 || fu < 0.0 || fv < 0.0 {
        return nearest();
    }
    let top = a + fu * (b - a);
    let bottom = c + fu * (d - c);
    top + fv * (bottom - top)
}

/// The camera-2 position `[u, v]` matched to every camera-1 pixel (NaN where
/// none), rows in parallel; see the [module documentation](self).
///
/// # Errors
/// Capture sizes that are not the rig's cameras', different projectors or
/// coded axes in the two captures, one coded axis with a telecentric camera,
/// options out of range, a projector grid over [`crate::limits::Limit::FramePixels`], a rig
/// that does not validate.
pub fn match_codes(
    c1: &CodeMaps,
    c2: &CodeMaps,
    projector_size: (u32, u32),
    rig: &StereoRig,
    opts: &StereoMatchOptions,
) -> Result<Image<[f32; 2]>, StereoMatchError> {
    rig.validate()?;
    check_options(opts)?;
    for (which, maps, cam) in [("camera1", c1, &rig.camera1), ("camera2", c2, &rig.camera2)] {
        let (w, h) = maps.size();
        if (w, h) != (cam.width as usize, cam.height as usize) {
            return Err(StereoMatchError::CameraSize {
                which,
                got_w: w,
                got_h: h,
                want_w: cam.width,
                want_h: cam.height,
            });
        }
    }
    if c1.axes() != c2.axes() || c1.axes() == "nothing" {
        return Err(StereoMatchError::Axes { a1: c1.axes(), a2: c2.axes() });
    }
    let (w1, h1) = c1.size();
    let mut out = Image::new(w1, h1, [f32::NAN; 2]);
    let f32_pair = |p: [f64; 2]| [p[0] as f32, p[1] as f32];
    if c1.single_axis().is_some() {
        for (which, cam) in [("camera1", &rig.camera1), ("camera2", &rig.camera2)] {
            if cam.projection != Projection::Pinhole {
                return Err(StereoMatchError::Telecentric { which });
            }
        }
        out.as_mut_slice().par_chunks_mut(w1).enumerate().for_each(|(v, row)| {
            // The left neighbour's inverse depth: where to look first.
            let mut hint = None;
            for (u, slot) in row.iter_mut().enumerate() {
                let Some(code) = c1.at(u, v).and_then(|c| c1.single_axis().map(|a| c[a])) else {
                    hint = None;
                    continue;
                };
                let found = invert_epipolar_hinted(c2, rig, (u as f64, v as f64), code, opts, hint);
                hint = found.map(|(_, w)| w);
                if let Some((p, _)) = found {
                    *slot = f32_pair(p);
                }
            }
        });
        return Ok(out);
    }
    let index = CodeIndex::new(c2, projector_size)?;
    out.as_mut_slice().par_chunks_mut(w1).enumerate().for_each(|(v, row)| {
        for (u, slot) in row.iter_mut().enumerate() {
            let Some(code) = c1.at(u, v) else { continue };
            let Some(seed) = index.seed(c2, code) else { continue };
            if let Some(p) = invert_2d(c2, seed, code, opts) {
                *slot = f32_pair(p);
            }
        }
    });
    Ok(out)
}

fn check_options(opts: &StereoMatchOptions) -> Result<(), StereoMatchError> {
    let bad = |field, value: String, expected| Err(StereoMatchError::Option { field, value, expected });
    if !(1..=32).contains(&opts.half_window_px) {
        return bad("match half window", opts.half_window_px.to_string(), "1..=32 px");
    }
    if !(opts.max_fit_rms_code.is_finite() && opts.max_fit_rms_code > 0.0) {
        return bad("largest fit RMS", opts.max_fit_rms_code.to_string(), "a positive number of projector px");
    }
    if !(opts.max_ray_gap.is_finite() && opts.max_ray_gap > 0.0) {
        return bad("largest ray gap", opts.max_ray_gap.to_string(), "a positive number");
    }
    let (a, b) = opts.z_range;
    if !(a.is_finite() && a >= 0.0 && b > a) {
        return bad("depth range", format!("{a},{b}"), "MIN,MAX with 0 <= MIN < MAX");
    }
    Ok(())
}

/// For each whole projector pixel, one camera-2 pixel whose code rounds to it.
struct CodeIndex {
    width: usize,
    height: usize,
    cells: Vec<u32>,
}

impl CodeIndex {
    fn new(maps: &CodeMaps, (pw, ph): (u32, u32)) -> Result<Self, StereoMatchError> {
        limits::check_pixels("the decoded captures' projector", u64::from(pw), u64::from(ph))?;
        let (cw, ch) = maps.size();
        limits::check_pixels(
            "camera2's decoded capture",
            u64::try_from(cw).unwrap_or(u64::MAX),
            u64::try_from(ch).unwrap_or(u64::MAX),
        )?;
        let (width, height) = (pw as usize, ph as usize);
        let mut cells = vec![u32::MAX; width * height];
        for v in 0..ch {
            for u in 0..cw {
                let Some(code) = maps.at(u, v) else { continue };
                if let Some(i) = cell(code, width, height) {
                    // Camera sizes are within FramePixels (< 2³²), so the index fits.
                    cells[i] = u32::try_from(v * cw + u).unwrap_or(u32::MAX);
                }
            }
        }
        Ok(Self { width, height, cells })
    }

    /// A camera-2 pixel whose code rounds to `code`'s projector pixel, else the
    /// nearest in code among the 8 neighbouring projector pixels.
    fn seed(&self, maps: &CodeMaps, code: [f64; 2]) -> Option<(usize, usize)> {
        let (cw, _) = maps.size();
        let at = |i: u32| (i != u32::MAX).then(|| (i as usize % cw, i as usize / cw));
        let centre = cell(code, self.width, self.height)?;
        if let Some(p) = self.cells.get(centre).copied().and_then(at) {
            return Some(p);
        }
        let (cx, cy) = (centre % self.width, centre / self.width);
        let mut best: Option<(f64, (usize, usize))> = None;
        for dy in -1isize..=1 {
            for dx in -1isize..=1 {
                let (Some(x), Some(y)) = (cx.checked_add_signed(dx), cy.checked_add_signed(dy)) else { continue };
                if x >= self.width || y >= self.height {
                    continue;
                }
                let Some(p) = self.cells.get(y * self.width + x).copied().and_then(at) else { continue };
                let Some(c) = maps.at(p.0, p.1) else { continue };
                let d = (c[0] - code[0]).hypot(c[1] - code[1]);
                if best.is_none_or(|(b, _)| d < b) {
                    best = Some((d, p));
                }
            }
        }
        best.map(|(_, p)| p)
    }
}

/// The projector-grid cell of a code, `None` off the grid.
fn cell(code: [f64; 2], width: usize, height: usize) -> Option<usize> {
    let (x, y) = ((code[0] + 0.5).floor(), (code[1] + 0.5).floor());
    if !(x >= 0.0 && y >= 0.0 && x < width as f64 && y < height as f64) {
        return None;
    }
    // In range and whole: the casts are exact.
    Some(y as usize * width + x as usize)
}

/// Triangulates every matched camera-1 pixel with its camera-2 position between
/// the two cameras (ray midpoint), rows in parallel: points in camera 1's frame
/// and the rig's unit, the ray gap per pixel.
///
/// # Errors
/// A rig that does not validate, options out of range, matches of another size than camera 1.
pub fn triangulate_matches(
    matches: &Image<[f32; 2]>,
    rig: &StereoRig,
    opts: &StereoMatchOptions,
) -> Result<PointMap, StereoMatchError> {
    rig.validate()?;
    check_options(opts)?;
    let (w, h) = matches.size();
    if (w, h) != (rig.camera1.width as usize, rig.camera1.height as usize) {
        return Err(StereoMatchError::CameraSize {
            which: "camera1",
            got_w: w,
            got_h: h,
            want_w: rig.camera1.width,
            want_h: rig.camera1.height,
        });
    }
    let pair = rig.camera_pair();
    let mut points = Image::new(w, h, [f32::NAN; 3]);
    let mut gaps = Image::new(w, h, f32::NAN);
    points.as_mut_slice().par_chunks_mut(w).zip(gaps.as_mut_slice().par_chunks_mut(w)).enumerate().for_each(
        |(v, (prow, grow))| {
            for (u, (p, g)) in prow.iter_mut().zip(grow.iter_mut()).enumerate() {
                let Some(m) = matches.as_slice().get(v * w + u) else { continue };
                if !(m[0].is_finite() && m[1].is_finite()) {
                    continue;
                }
                let Some((x, gap)) = triangulate_midpoint(&pair, u as f64, v as f64, f64::from(m[0]), f64::from(m[1]))
                else {
                    continue;
                };
                if gap <= opts.max_ray_gap && x.z >= opts.z_range.0 && x.z <= opts.z_range.1 {
                    *p = [x.x as f32, x.y as f32, x.z as f32];
                    *g = gap as f32;
                }
            }
        },
    );
    Ok(PointMap { points, ray_gap_mm: Some(gaps) })
}

/// Matches and triangulates two decoded captures of one scene: [`match_codes`]
/// then [`triangulate_matches`]. Returns the camera-2 positions and the points.
///
/// # Errors
/// As [`match_codes`], and captures decoded for different projectors.
pub fn reconstruct_stereo(
    corr1: &Correspondence,
    corr2: &Correspondence,
    rig: &StereoRig,
    opts: &StereoMatchOptions,
) -> Result<(Image<[f32; 2]>, PointMap), StereoMatchError> {
    if corr1.projector_size != corr2.projector_size {
        let ((w1, h1), (w2, h2)) = (corr1.projector_size, corr2.projector_size);
        return Err(StereoMatchError::ProjectorSize { w1, h1, w2, h2 });
    }
    let (c1, c2) = (CodeMaps::from_correspondence(corr1), CodeMaps::from_correspondence(corr2));
    let matches = match_codes(&c1, &c2, corr1.projector_size, rig, opts)?;
    let points = triangulate_matches(&matches, rig, opts)?;
    Ok((matches, points))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geom::camera::{CameraModel, Distortion, Pose};
    use crate::geom::stereo_rig::StereoProjector;
    use nalgebra::DMatrix;

    /// A plain least-squares oracle: the SVD solution of the design matrix.
    fn lstsq(rows: &[Vec<f64>], rhs: &[f64]) -> Vec<f64> {
        let a = DMatrix::from_fn(rows.len(), rows[0].len(), |i, j| rows[i][j]);
        let b = nalgebra::DVector::from_column_slice(rhs);
        a.svd(true, true).solve(&b, 1e-12).unwrap().iter().copied().collect()
    }

    #[test]
    fn plane_and_line_fits_match_a_plain_least_squares() {
        let samples: Vec<(f64, f64, f64)> = (0..25)
            .map(|k| {
                let (du, dv) = (f64::from(k % 5) - 2.0, f64::from(k / 5) - 2.0);
                (du, dv, 3.0 + 0.7 * du - 0.2 * dv + 0.3 * ((k * 7919) % 11) as f64 / 11.0)
            })
            .collect();
        let (p, rms) = fit_plane(&samples).unwrap();
        let rows: Vec<Vec<f64>> = samples.iter().map(|s| vec![1.0, s.0, s.1]).collect();
        let want = lstsq(&rows, &samples.iter().map(|s| s.2).collect::<Vec<_>>());
        for k in 0..3 {
            assert!((p[k] - want[k]).abs() < 1e-9, "{p:?} vs {want:?}");
        }
        assert!(rms > 0.0 && rms < 0.2);
        // Exact data is recovered exactly; samples on one line are refused.
        let exact: Vec<_> = samples.iter().map(|s| (s.0, s.1, 1.0 + 2.0 * s.0 - 0.5 * s.1)).collect();
        let (p, rms) = fit_plane(&exact).unwrap();
        assert!((p[0] - 1.0).abs() < 1e-12 && (p[1] - 2.0).abs() < 1e-12 && (p[2] + 0.5).abs() < 1e-12 && rms < 1e-12);
        let line: Vec<_> = (0..6).map(|k| (f64::from(k), f64::from(k), 1.0)).collect();
        assert!(fit_plane(&line).is_none());
        let s1: Vec<(f64, f64)> =
            (0..9).map(|k| (f64::from(k), 2.0 - 0.3 * f64::from(k) + f64::from(k % 3) * 0.1)).collect();
        let (l, _) = fit_line(&s1).unwrap();
        let want =
            lstsq(&s1.iter().map(|s| vec![1.0, s.0]).collect::<Vec<_>>(), &s1.iter().map(|s| s.1).collect::<Vec<_>>());
        assert!((l[0] - want[0]).abs() < 1e-9 && (l[1] - want[1]).abs() < 1e-9);
        assert!(fit_line(&[(1.0, 1.0), (1.0, 2.0), (1.0, 3.0)]).is_none());
    }

    #[test]
    fn affine_pair_solution_plugs_back() {
        let (px, py) = ([10.0, 1.3, 0.2], [-4.0, -0.1, 0.9]);
        let (du, dv) = solve_affine_pair(px, py, 12.0, -3.0).unwrap();
        assert!((px[0] + px[1] * du + px[2] * dv - 12.0).abs() < 1e-12);
        assert!((py[0] + py[1] * du + py[2] * dv + 3.0).abs() < 1e-12);
        assert!(solve_affine_pair([0.0, 1.0, 2.0], [0.0, 2.0, 4.0], 1.0, 1.0).is_none());
        assert!(solve_affine_pair([0.0, f64::NAN, 2.0], [0.0, 2.0, 4.0], 1.0, 1.0).is_none());
    }

    fn maps_from(f: impl Fn(f64, f64) -> [f64; 2], w: usize, h: usize) -> CodeMaps {
        let x = Image::from_fn(w, h, |u, v| f(u as f64, v as f64)[0] as f32);
        let y = Image::from_fn(w, h, |u, v| f(u as f64, v as f64)[1] as f32);
        CodeMaps::from_maps(Some(&x), Some(&y)).unwrap()
    }

    #[test]
    fn inversion_is_exact_on_affine_maps_and_subpixel_on_staircases() {
        let f = |u: f64, v: f64| [5.0 + 0.75 * u + 0.05 * v, 2.0 - 0.04 * u + 0.74 * v];
        let maps = maps_from(f, 60, 50);
        let opts = StereoMatchOptions::default();
        for (tu, tv) in [(20.3, 17.8), (40.0, 10.25), (5.5, 44.1)] {
            let target = f(tu, tv);
            let got = invert_2d(&maps, (tu as usize + 2, tv as usize + 1), target, &opts).unwrap();
            assert!((got[0] - tu).abs() < 1e-6 && (got[1] - tv).abs() < 1e-6, "{got:?} vs {tu},{tv}");
        }
        // Whole codes (a Gray code's staircase): the fit averages the steps.
        let stairs = maps_from(|u, v| f(u, v).map(|c| (c + 0.5).floor()), 60, 50);
        let mut worst: f64 = 0.0;
        for k in 0..200 {
            let (tu, tv) = (8.0 + (k as f64 * 0.618_034) % 1.0 * 44.0, 8.0 + (k as f64 * 0.414_214) % 1.0 * 34.0);
            let target = f(tu, tv);
            let Some(got) = invert_2d(&stairs, (tu as usize, tv as usize), target, &opts) else {
                panic!("no match at {tu},{tv}")
            };
            worst = worst.max((got[0] - tu).hypot(got[1] - tv));
        }
        assert!(worst < 0.2, "staircase inversion off by {worst} px");
        // A seed a few pixels off walks to the target; a target the map never takes has no match.
        let got = invert_2d(&maps, (47, 43), f(50.0, 40.0), &opts).unwrap();
        assert!((got[0] - 50.0).abs() < 1e-6 && (got[1] - 40.0).abs() < 1e-6);
        assert!(invert_2d(&maps, (30, 25), f(100.0, 25.0), &opts).is_none());
    }

    /// Two cameras and a projector over the plane z = 600 mm; code maps from the geometry.
    fn plane_rig() -> (StereoRig, CodeMaps, CodeMaps) {
        let mut camera1 = CameraModel::pinhole(160, 128, 220.0);
        camera1.distortion = Distortion { k1: -0.05, ..Distortion::default() };
        let mut camera2 = CameraModel::pinhole(170, 120, 240.0);
        camera2.distortion = Distortion { k1: 0.03, p1: 1e-3, ..Distortion::default() };
        let c21 = Pose::from_rotation_vector(Vector3::new(0.0, 0.3, 0.0), Vector3::new(-200.0, 0.0, 30.0));
        let pfc = Pose::from_rotation_vector(Vector3::new(0.0, 0.15, 0.0), Vector3::new(-100.0, 0.0, 0.0));
        let projector = CameraModel::pinhole(200, 150, 200.0);
        let rig = StereoRig {
            camera1,
            camera2,
            camera2_from_camera1: c21,
            projector: Some(StereoProjector { model: projector, projector_from_camera1: pfc }),
            units: "mm".into(),
        };
        let codes = |cam: &CameraModel, camera1_from_cam: Pose| {
            let x = Image::from_fn(cam.width as usize, cam.height as usize, |u, v| {
                let r = cam.ray(u as f64, v as f64).unwrap();
                let (o, d) = (camera1_from_cam.transform_point(&r.origin), camera1_from_cam.transform_vector(&r.dir));
                let p = o + d * ((600.0 - o.z) / d.z);
                projector.project(&pfc.transform_point(&p)).map_or([f32::NAN; 2], |q| [q.x as f32, q.y as f32])
            });
            (x.map(|c| c[0]), x.map(|c| c[1]))
        };
        let (x1, y1) = codes(&camera1, Pose::identity());
        let (x2, y2) = codes(&camera2, c21.inverse());
        (rig, CodeMaps::from_maps(Some(&x1), Some(&y1)).unwrap(), CodeMaps::from_maps(Some(&x2), Some(&y2)).unwrap())
    }

    #[test]
    fn both_axes_and_one_axis_triangulate_the_plane() {
        let (rig, c1, c2) = plane_rig();
        let opts = StereoMatchOptions::default();
        let m = match_codes(&c1, &c2, (200, 150), &rig, &opts).unwrap();
        let pts = triangulate_matches(&m, &rig, &opts).unwrap();
        let z: Vec<f64> = pts.points.as_slice().iter().filter(|p| p[2].is_finite()).map(|p| f64::from(p[2])).collect();
        assert!(z.len() > 5000, "only {} points", z.len());
        assert!(
            z.iter().all(|z| (z - 600.0).abs() < 0.05),
            "off the plane: {:?}",
            z.iter().fold(0.0f64, |a, z| a.max((z - 600.0).abs()))
        );
        // Columns only: along the epipolar lines.
        let x_only = |c: &CodeMaps| CodeMaps { y: None, ..c.clone() };
        let m1 = match_codes(&x_only(&c1), &x_only(&c2), (200, 150), &rig, &opts).unwrap();
        let pts1 = triangulate_matches(&m1, &rig, &opts).unwrap();
        let z1: Vec<f64> =
            pts1.points.as_slice().iter().filter(|p| p[2].is_finite()).map(|p| f64::from(p[2])).collect();
        assert!(z1.len() > 5000, "only {} points", z1.len());
        let mut e1: Vec<f64> = z1.iter().map(|z| (z - 600.0).abs()).collect();
        e1.sort_by(f64::total_cmp);
        let (p99, max) = (e1[e1.len() * 99 / 100], e1[e1.len() - 1]);
        // Known: the epipolar path is not yet exact on continuous codes (p99 about
        // 0.5 mm, max about 2 mm here, against 0.05 mm for both axes): an open defect
        // recorded in issue 10's note; this bound keeps it from growing.
        assert!(p99 < 1.0 && max < 3.0, "columns only: p99 {p99} mm, max {max} mm off the plane");
        // The depth range bounds the epipolar search: nothing lies in 700..800 mm.
        let far = StereoMatchOptions { z_range: (700.0, 800.0), ..opts };
        let m2 = match_codes(&x_only(&c1), &x_only(&c2), (200, 150), &rig, &far).unwrap();
        assert_eq!(m2.as_slice().iter().filter(|m| m[0].is_finite()).count(), 0);
    }

    #[test]
    fn inputs_that_do_not_fit_are_refused_with_a_message() {
        let (rig, c1, c2) = plane_rig();
        let opts = StereoMatchOptions::default();
        let e = match_codes(&c2, &c1, (200, 150), &rig, &opts).unwrap_err().to_string();
        assert_eq!(e, "camera1's decoded capture is 170x120 pixels, the rig's camera1 is 160x128");
        let x_only = CodeMaps { y: None, ..c2.clone() };
        let e = match_codes(&c1, &x_only, (200, 150), &rig, &opts).unwrap_err().to_string();
        assert_eq!(
            e,
            "camera1's capture codes columns and rows, camera2's codes columns only: expected the same axes in both"
        );
        for bad in [
            StereoMatchOptions { max_ray_gap: f64::NAN, ..opts },
            StereoMatchOptions { max_ray_gap: -1.0, ..opts },
            StereoMatchOptions { max_fit_rms_code: 0.0, ..opts },
            StereoMatchOptions { half_window_px: 0, ..opts },
            StereoMatchOptions { z_range: (5.0, 5.0), ..opts },
        ] {
            let e = match_codes(&c1, &c2, (200, 150), &rig, &bad).unwrap_err().to_string();
            assert!(e.contains("must be"), "{e}");
        }
        let e = match_codes(&c1, &c2, (1 << 20, 1 << 20), &rig, &opts).unwrap_err().to_string();
        assert!(e.contains("the decoded captures' projector") && e.contains("--limit"), "{e}");
    }
}
