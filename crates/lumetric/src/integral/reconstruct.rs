//! Shift-and-sum reconstruction `R(x, y; z)` with overlap normalisation.
//!
//! Each view is sampled at the reference pixel plus its offset
//! ([`ElementalSet::sample_offset_px`]), bilinearly by default; samples that
//! fall outside a view's image are left out and `O(x, y)` counts the rest.

use super::{ElementalSet, IntegralError, Rect};
use crate::image::Image;

/// How view shifts are applied.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum ShiftRounding {
    /// Sub-pixel shifts, bilinear interpolation (the default: SSE(z) is smooth).
    #[default]
    Bilinear,
    /// Shifts rounded to whole pixels, as the seed's and VCR's peers do. The
    /// reconstruction is then the same for every `z` in a band, and SSE(z) is
    /// a staircase that a bounded minimiser stalls on; offered for comparison.
    Integer,
}

/// Options of [`reconstruct`] and [`reconstruct_region`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct ReconstructOptions {
    /// Sub-pixel or whole-pixel shifts.
    pub rounding: ShiftRounding,
}

/// A reconstruction at one range.
#[derive(Debug, Clone)]
pub struct Reconstruction {
    /// `R(x, y; z)`; NaN where no view overlaps.
    pub image: Image<f32>,
    /// `O(x, y)`: how many views contributed to each pixel.
    pub overlap: Image<u16>,
}

/// Reconstructs the whole reference grid at range `z_m` (metres).
///
/// # Errors
/// A range that is not positive and finite.
pub fn reconstruct(set: &ElementalSet, z_m: f64, opts: &ReconstructOptions) -> Result<Reconstruction, IntegralError> {
    let (w, h) = set.size();
    let mut image = Image::new(w, h, 0.0f32);
    let mut overlap = Image::new(w, h, 0u16);
    region_into(set, z_m, Rect::new(0, 0, w, h), opts, &mut image, Some(&mut overlap))?;
    Ok(Reconstruction { image, overlap })
}

/// Reconstructs only `rect` of the reference grid at range `z_m` into `out`
/// (resized to the rectangle); NaN where no view overlaps.
///
/// # Errors
/// A range that is not positive and finite, or a rectangle outside the image.
pub fn reconstruct_region(
    set: &ElementalSet,
    z_m: f64,
    rect: Rect,
    opts: &ReconstructOptions,
    out: &mut Image<f32>,
) -> Result<(), IntegralError> {
    let (w, h) = set.size();
    // Checked before the buffer is sized from the caller's rectangle.
    if !rect.fits(w, h) {
        return Err(IntegralError::Outside { what: "region", rect, width: w, height: h });
    }
    if out.size() != (rect.width, rect.height) {
        *out = Image::new(rect.width, rect.height, 0.0);
    }
    region_into(set, z_m, rect, opts, out, None)
}

fn check_range(set: &ElementalSet, field: &'static str, index: Option<usize>, z_m: f64) -> Result<(), IntegralError> {
    // A range so short that the disparity overflows is as meaningless as 0.
    if z_m.is_finite() && z_m > 0.0 && set.disparity_per_m(z_m).is_finite() {
        return Ok(());
    }
    Err(IntegralError::Parameter {
        field,
        value: match index {
            Some(i) => format!("{z_m} (entry {i})"),
            None => z_m.to_string(),
        },
        expected: "a positive finite range in metres",
    })
}

/// Reconstructs the whole reference grid at each range of `ranges_m`
/// (metres), in order: one [`reconstruct`] per range.
///
/// # Errors
/// Any range that is not positive and finite (every range is checked before
/// any work; the message names the entry), or more ranges than
/// [`Limit::Planes`](crate::limits::Limit::Planes) allows (every plane is held
/// in memory; stream [`reconstruct`] calls instead for long stacks).
pub fn focal_stack(
    set: &ElementalSet,
    ranges_m: &[f64],
    opts: &ReconstructOptions,
) -> Result<Vec<Reconstruction>, IntegralError> {
    crate::limits::check_count("focal stack ranges", ranges_m.len(), crate::limits::Limit::Planes)?;
    for (i, &z) in ranges_m.iter().enumerate() {
        check_range(set, "ranges_m", Some(i), z)?;
    }
    ranges_m.iter().map(|&z| reconstruct(set, z, opts)).collect()
}

/// The sampling offsets of every view at range `z_m`, rounded as asked.
fn offsets(set: &ElementalSet, z_m: f64, rounding: ShiftRounding) -> Vec<[f64; 2]> {
    (0..set.len())
        .map(|k| {
            let o = set.sample_offset_px(k, z_m);
            match rounding {
                ShiftRounding::Bilinear => o,
                ShiftRounding::Integer => [o[0].round(), o[1].round()],
            }
        })
        .collect()
}

fn region_into(
    set: &ElementalSet,
    z_m: f64,
    rect: Rect,
    opts: &ReconstructOptions,
    out: &mut Image<f32>,
    overlap: Option<&mut Image<u16>>,
) -> Result<(), IntegralError> {
    check_range(set, "range", None, z_m)?;
    let (w, h) = set.size();
    if !rect.fits(w, h) {
        return Err(IntegralError::Outside { what: "region", rect, width: w, height: h });
    }
    let offsets = offsets(set, z_m, opts.rounding);
    shift_and_sum(set.images(), &offsets, rect, out.as_mut_slice(), overlap.map(Image::as_mut_slice));
    Ok(())
}

/// One view's sampling plan: its offset split into whole and fractional
/// pixels, and the reference columns and rows whose sample falls inside the
/// view (the same test as [`bilinear`]).
#[derive(Debug, Clone, Copy)]
pub(crate) struct ViewPlan {
    /// Whole-pixel part of the x offset.
    ix: isize,
    /// Whole-pixel part of the y offset.
    iy: isize,
    /// Fractional x weight.
    fx: f32,
    /// Fractional y weight.
    fy: f32,
    /// Valid reference columns `[x_lo, x_hi)`.
    x_lo: usize,
    x_hi: usize,
    /// Valid reference rows `[y_lo, y_hi)`.
    y_lo: usize,
    y_hi: usize,
}

/// The integers `i` in `[0, n)` with `0 ≤ i + o ≤ n − 1` evaluated in f64 as
/// [`bilinear`] does, as `[lo, hi)`.
fn valid_interval(o: f64, n: usize) -> (usize, usize) {
    let top = (n - 1) as f64;
    let ok_lo = |i: usize| i as f64 + o >= 0.0;
    let ok_hi = |i: usize| i as f64 + o <= top;
    // Start near the exact bound, then settle it with the same comparisons.
    let mut lo = (-o).ceil().clamp(0.0, n as f64) as usize;
    while lo > 0 && ok_lo(lo - 1) {
        lo -= 1;
    }
    while lo < n && !ok_lo(lo) {
        lo += 1;
    }
    let mut hi = ((top - o).floor() + 1.0).clamp(0.0, n as f64) as usize;
    while hi < n && ok_hi(hi) {
        hi += 1;
    }
    while hi > 0 && !ok_hi(hi - 1) {
        hi -= 1;
    }
    (lo, hi.max(lo))
}

impl ViewPlan {
    fn new(o: [f64; 2], w: usize, h: usize) -> Self {
        let (fl_x, fl_y) = (o[0].floor(), o[1].floor());
        // Offsets far outside the image leave an empty interval; clamp the
        // whole part so that the casts stay in range.
        let lim = (w.max(h) + 2) as f64;
        let (ix, iy) = (fl_x.clamp(-lim, lim) as isize, fl_y.clamp(-lim, lim) as isize);
        let (mut x_lo, mut x_hi) = valid_interval(o[0], w);
        let (mut y_lo, mut y_hi) = valid_interval(o[1], h);
        // Also keep the source index inside the image (rounding at the edge).
        let clamp = |lo: &mut usize, hi: &mut usize, i: isize, n: usize| {
            let a = (-i).max(0) as usize;
            let b = (n as isize - i).clamp(0, n as isize) as usize;
            *lo = (*lo).max(a);
            *hi = (*hi).min(b).max(*lo);
        };
        clamp(&mut x_lo, &mut x_hi, ix, w);
        clamp(&mut y_lo, &mut y_hi, iy, h);
        Self { ix, iy, fx: (o[0] - fl_x) as f32, fy: (o[1] - fl_y) as f32, x_lo, x_hi, y_lo, y_hi }
    }
}

/// What every output row needs: the images, plans and region.
struct RowJob<'a> {
    images: &'a [Image<f32>],
    plans: &'a [ViewPlan],
    rect: Rect,
}

/// Per-thread scratch: the row's sums and the overlap's difference array.
struct RowScratch {
    acc: Vec<f32>,
    diff: Vec<i32>,
}

/// The fast shift-and-sum: each view's offset is the same everywhere, so its
/// bilinear weights are constant and its valid columns and rows are
/// intervals. Each output row adds, per view, a weighted sum of two (or four)
/// source rows over the view's valid columns (straight loops that vectorise),
/// and counts the overlap from the intervals. Rows run in parallel.
pub(crate) fn shift_and_sum(
    images: &[Image<f32>],
    offsets: &[[f64; 2]],
    rect: Rect,
    out: &mut [f32],
    overlap: Option<&mut [u16]>,
) {
    use rayon::prelude::*;
    let (w, h) = images[0].size();
    let plans: Vec<ViewPlan> = offsets.iter().map(|&o| ViewPlan::new(o, w, h)).collect();
    let job = RowJob { images, plans: &plans, rect };
    let rw = rect.width;
    let init = || RowScratch { acc: vec![0.0; rw], diff: vec![0; rw + 1] };
    match overlap {
        Some(ov) => {
            out.par_chunks_mut(rw).zip(ov.par_chunks_mut(rw)).enumerate().for_each_init(init, |s, (ry, (o, c))| {
                row_dispatch(&job, rect.y0 + ry, o, Some(c), s);
            })
        }
        None => out.par_chunks_mut(rw).enumerate().for_each_init(init, |s, (ry, o)| {
            row_dispatch(&job, rect.y0 + ry, o, None, s);
        }),
    }
}

crate::simd::avx2_dispatch! {
    /// [`row_kernel`], on AVX2 where the CPU has it.
    fn row_dispatch / row_avx2 <> (
        job: &RowJob<'_>, y: usize, out: &mut [f32], overlap: Option<&mut [u16]>, s: &mut RowScratch,
    ) => row_kernel
}

/// One output row `y` (absolute) of the region.
#[inline(always)]
fn row_kernel(job: &RowJob<'_>, y: usize, out: &mut [f32], overlap: Option<&mut [u16]>, s: &mut RowScratch) {
    let rect = job.rect;
    let (x0, x1) = (rect.x0, rect.x0 + rect.width);
    let (acc, diff) = (&mut s.acc[..], &mut s.diff[..]);
    acc.fill(0.0);
    diff.fill(0);
    for (img, p) in job.images.iter().zip(job.plans) {
        if y < p.y_lo || y >= p.y_hi {
            continue;
        }
        let (lo, hi) = (p.x_lo.max(x0), p.x_hi.min(x1));
        if lo >= hi {
            continue;
        }
        diff[lo - x0] += 1;
        diff[hi - x0] -= 1;
        let (w, h) = img.size();
        let sy0 = (y as isize + p.iy) as usize;
        let sy1 = (sy0 + 1).min(h - 1);
        let d = img.as_slice();
        let r0 = &d[sy0 * w..sy0 * w + w];
        let r1 = &d[sy1 * w..sy1 * w + w];
        // Source column of the first output column.
        let s0 = (lo as isize + p.ix) as usize;
        let n = hi - lo;
        // The last source column has no right neighbour: `bilinear` clamps it
        // to itself; that pixel (at most one) is the tail.
        let main = n.min((w - 1).saturating_sub(s0));
        let a = &mut acc[lo - x0..hi - x0];
        let (fx, fy) = (p.fx, if sy1 == sy0 { 0.0 } else { p.fy });
        let (gx, gy) = (1.0 - fx, 1.0 - fy);
        let (a_main, a_tail) = a.split_at_mut(main);
        if fy == 0.0 {
            if fx == 0.0 {
                for (o, &v) in a_main.iter_mut().zip(&r0[s0..s0 + main]) {
                    *o += v;
                }
            } else {
                let (t0, t1) = (&r0[s0..s0 + main], &r0[s0 + 1..s0 + 1 + main]);
                for ((o, &u), &v) in a_main.iter_mut().zip(t0).zip(t1) {
                    *o += u * gx + v * fx;
                }
            }
        } else if fx == 0.0 {
            let (t0, b0) = (&r0[s0..s0 + main], &r1[s0..s0 + main]);
            for ((o, &u), &v) in a_main.iter_mut().zip(t0).zip(b0) {
                *o += u * gy + v * fy;
            }
        } else {
            let (t0, t1) = (&r0[s0..s0 + main], &r0[s0 + 1..s0 + 1 + main]);
            let (b0, b1) = (&r1[s0..s0 + main], &r1[s0 + 1..s0 + 1 + main]);
            for ((((o, &u0), &u1), &v0), &v1) in a_main.iter_mut().zip(t0).zip(t1).zip(b0).zip(b1) {
                *o += (u0 * gx + u1 * fx) * gy + (v0 * gx + v1 * fx) * fy;
            }
        }
        for (i, o) in a_tail.iter_mut().enumerate() {
            let sx = s0 + main + i;
            let top = r0[sx] * gx + r0[sx] * fx;
            let bottom = r1[sx] * gx + r1[sx] * fx;
            *o += top * gy + bottom * fy;
        }
    }
    let mut count = 0i32;
    match overlap {
        Some(ov) => {
            for (((o, c), &a), &dd) in out.iter_mut().zip(ov.iter_mut()).zip(acc.iter()).zip(diff.iter()) {
                count += dd;
                *c = count as u16;
                *o = if count > 0 { a / count as f32 } else { f32::NAN };
            }
        }
        None => {
            for ((o, &a), &dd) in out.iter_mut().zip(acc.iter()).zip(diff.iter()) {
                count += dd;
                *o = if count > 0 { a / count as f32 } else { f32::NAN };
            }
        }
    }
}

/// The plain loops the fast kernel replaced: the test oracle.
#[cfg(test)]
pub(crate) fn region_oracle(set: &ElementalSet, offsets: &[[f64; 2]], rect: Rect) -> (Image<f32>, Image<u16>) {
    let mut out = Image::new(rect.width, rect.height, 0.0f32);
    let mut ov = Image::new(rect.width, rect.height, 0u16);
    for ry in 0..rect.height {
        for rx in 0..rect.width {
            let (x, y) = ((rect.x0 + rx) as f64, (rect.y0 + ry) as f64);
            let mut sum = 0.0f64;
            let mut count = 0u16;
            for (img, o) in set.images().iter().zip(offsets) {
                if let Some(v) = bilinear(img, x + o[0], y + o[1]) {
                    sum += f64::from(v);
                    count += 1;
                }
            }
            out.as_mut_slice()[ry * rect.width + rx] =
                if count > 0 { (sum / f64::from(count)) as f32 } else { f32::NAN };
            ov.as_mut_slice()[ry * rect.width + rx] = count;
        }
    }
    (out, ov)
}

/// Bilinear sample at `(x, y)`, or `None` outside `[0, w−1] × [0, h−1]`.
#[must_use]
pub fn bilinear(img: &Image<f32>, x: f64, y: f64) -> Option<f32> {
    let (w, h) = img.size();
    if w == 0 || h == 0 {
        return None;
    }
    if !(x >= 0.0 && y >= 0.0 && x <= (w - 1) as f64 && y <= (h - 1) as f64) {
        return None;
    }
    let (x0, y0) = (x.floor() as usize, y.floor() as usize);
    let (x1, y1) = ((x0 + 1).min(w - 1), (y0 + 1).min(h - 1));
    let (fx, fy) = ((x - x0 as f64) as f32, (y - y0 as f64) as f32);
    let d = img.as_slice();
    let top = d[y0 * w + x0] * (1.0 - fx) + d[y0 * w + x1] * fx;
    let bottom = d[y1 * w + x0] * (1.0 - fx) + d[y1 * w + x1] * fx;
    Some(top * (1.0 - fy) + bottom * fy)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::integral::View;

    /// A textured plane at range `z` seen from a rail: view k is the reference
    /// texture sampled where the convention says it must be.
    fn plane_rail(z: f64, n: usize) -> (ElementalSet, Image<f32>) {
        let tex = |x: f64, y: f64| (0.5 + 0.3 * (0.37 * x).sin() * (0.23 * y).cos()) as f32;
        let (f, c) = (0.1, 1e-5);
        let views: Vec<View> = (0..n)
            .map(|k| View { name: format!("v{k}"), position_m: [k as f64 * 0.01, 0.0], correction_px: [0.0; 2] })
            .collect();
        let d = f / c / z;
        let images = views
            .iter()
            .map(|v| Image::from_fn(64, 32, |x, y| tex(x as f64 + v.position_m[0] * d, y as f64)))
            .collect();
        let truth = Image::from_fn(64, 32, |x, y| tex(x as f64, y as f64));
        (ElementalSet::new(images, views, f, c, 0).unwrap(), truth)
    }

    #[test]
    fn a_plane_at_its_range_is_reconstructed_sharp() {
        let (set, truth) = plane_rail(50.0, 5);
        let r = reconstruct(&set, 50.0, &ReconstructOptions::default()).unwrap();
        // View k samples 2k px to the left of the reference pixel: columns
        // x ≥ 8 see all five views, column 3 only views 0 and 1.
        assert_eq!(*r.overlap.get(10, 5).unwrap(), 5);
        assert_eq!(*r.overlap.get(3, 5).unwrap(), 2);
        let err = (0..32)
            .flat_map(|y| (0..64).map(move |x| (x, y)))
            .map(|(x, y)| (r.image.get(x, y).unwrap() - truth.get(x, y).unwrap()).abs())
            .fold(0.0f32, f32::max);
        assert!(err < 1e-5, "max error {err}");
        let off = reconstruct(&set, 25.0, &ReconstructOptions::default()).unwrap();
        let err_off = (0..32).map(|y| (off.image.get(10, y).unwrap() - truth.get(10, y).unwrap()).abs()).sum::<f32>();
        assert!(err_off > 0.1, "defocused reconstruction should differ: {err_off}");
    }

    /// A random set: random size, views on a rail or a grid, random
    /// corrections, random texture.
    fn random_set(rng: &mut rand_chacha::ChaCha8Rng, grid: bool) -> ElementalSet {
        use rand::Rng;
        let (w, h) = (rng.gen_range(5..40usize), rng.gen_range(4..30usize));
        let n = rng.gen_range(1..10usize);
        let views: Vec<View> = (0..n)
            .map(|k| View {
                name: format!("v{k}"),
                position_m: [rng.gen_range(-0.05..0.05), if grid { rng.gen_range(-0.05..0.05) } else { 0.0 }],
                correction_px: [rng.gen_range(-1.5..1.5), if grid { rng.gen_range(-1.5..1.5) } else { 0.0 }],
            })
            .collect();
        let images = (0..n).map(|_| Image::from_fn(w, h, |_, _| rng.gen_range(0.0..1.0f32))).collect();
        let reference = rng.gen_range(0..n);
        ElementalSet::new(images, views, 0.1, 1e-5, reference).unwrap()
    }

    fn assert_same(fast: &Image<f32>, oracle: &Image<f32>, what: &str) {
        assert_eq!(fast.size(), oracle.size());
        for (i, (a, b)) in fast.as_slice().iter().zip(oracle.as_slice()).enumerate() {
            assert!(
                a.is_nan() == b.is_nan() && (a.is_nan() || (a - b).abs() < 1e-5),
                "{what}: pixel {i}: fast {a}, oracle {b}"
            );
        }
    }

    #[test]
    fn fast_kernel_matches_the_plain_loops() {
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        let mut checked_partial = 0;
        for case in 0..120 {
            // Every other case on the portable (non-AVX2) path.
            crate::simd::FORCE_PORTABLE.store(case % 4 >= 2, std::sync::atomic::Ordering::Relaxed);
            let set = random_set(&mut rng, case % 2 == 1);
            // Ranges whose shifts go from a fraction of a pixel to beyond the image.
            let z = rng.gen_range(2.0..400.0);
            let (w, h) = set.size();
            for rounding in [ShiftRounding::Bilinear, ShiftRounding::Integer] {
                let opts = ReconstructOptions { rounding };
                let fast = reconstruct(&set, z, &opts).unwrap();
                let (img, ov) = region_oracle(&set, &offsets(&set, z, rounding), Rect::new(0, 0, w, h));
                assert_eq!(fast.overlap.as_slice(), ov.as_slice(), "case {case} {rounding:?}: overlap");
                checked_partial += usize::from(ov.as_slice().iter().any(|&c| c > 0 && usize::from(c) < set.len()));
                assert_same(&fast.image, &img, &format!("case {case} {rounding:?}"));
                let (rx, ry) = (rng.gen_range(0..w), rng.gen_range(0..h));
                let rect = Rect::new(rx, ry, rng.gen_range(1..=w - rx), rng.gen_range(1..=h - ry));
                let mut part = Image::new(1, 1, 0.0);
                reconstruct_region(&set, z, rect, &opts, &mut part).unwrap();
                let (img, _) = region_oracle(&set, &offsets(&set, z, rounding), rect);
                assert_same(&part, &img, &format!("case {case} {rounding:?} region {rect:?}"));
            }
        }
        crate::simd::FORCE_PORTABLE.store(false, std::sync::atomic::Ordering::Relaxed);
        assert!(checked_partial > 50, "too few cases with partial overlap: {checked_partial}");
    }

    #[test]
    fn whole_pixel_shifts_reach_the_last_column_and_row() {
        // Offsets of exactly −1, 0, +1 px: the samples land on the image's
        // last column/row, where `bilinear` clamps the neighbour.
        let views: Vec<View> = [-1.0, 0.0, 1.0]
            .iter()
            .map(|&c| View { name: format!("c{c}"), position_m: [0.0; 2], correction_px: [c, c] })
            .collect();
        let images = (0..3).map(|k| Image::from_fn(7, 5, |x, y| (x * 10 + y + k * 100) as f32)).collect();
        let set = ElementalSet::new(images, views, 0.1, 1e-5, 1).unwrap();
        let fast = reconstruct(&set, 10.0, &ReconstructOptions::default()).unwrap();
        let (img, ov) = region_oracle(&set, &offsets(&set, 10.0, ShiftRounding::Bilinear), Rect::new(0, 0, 7, 5));
        assert_eq!(fast.overlap.as_slice(), ov.as_slice());
        assert_same(&fast.image, &img, "whole-pixel shifts");
        assert_eq!(*fast.overlap.get(0, 0).unwrap(), 2);
        assert_eq!(*fast.overlap.get(6, 4).unwrap(), 2);
        assert_eq!(*fast.overlap.get(3, 2).unwrap(), 3);
    }

    #[test]
    fn focal_stack_is_one_reconstruction_per_range_and_names_a_bad_one() {
        let (set, _) = plane_rail(40.0, 4);
        let opts = ReconstructOptions::default();
        let stack = focal_stack(&set, &[30.0, 40.0, 55.0], &opts).unwrap();
        assert_eq!(stack.len(), 3);
        for (r, z) in stack.iter().zip([30.0, 40.0, 55.0]) {
            let one = reconstruct(&set, z, &opts).unwrap();
            assert_eq!(r.overlap.as_slice(), one.overlap.as_slice());
            assert_same(&r.image, &one.image, "stack entry");
        }
        let e = focal_stack(&set, &[30.0, f64::NAN, 55.0], &opts).unwrap_err().to_string();
        assert!(e.contains("ranges_m") && e.contains("entry 1"), "{e}");
        assert!(focal_stack(&set, &[], &opts).unwrap().is_empty());
        // More planes than the limit are refused before any is computed.
        let many = vec![40.0; 5000];
        let e = focal_stack(&set, &many, &opts).unwrap_err().to_string();
        assert!(e.contains("5000 planes is over the limit") && e.contains("--limit planes="), "{e}");
        // A positive range whose disparity overflows.
        assert!(reconstruct(&set, 1e-320, &opts).is_err());
    }

    #[test]
    fn a_huge_region_is_refused_before_its_buffer_is_allocated() {
        let (set, _) = plane_rail(40.0, 4);
        let mut out = Image::new(1, 1, 0.0);
        let opts = ReconstructOptions::default();
        for r in [Rect::new(0, 0, usize::MAX / 2, 4), Rect::new(usize::MAX, 0, 2, 2)] {
            let e = reconstruct_region(&set, 37.0, r, &opts, &mut out).unwrap_err().to_string();
            assert!(e.contains("region") && e.contains("does not fit"), "{e}");
        }
        assert_eq!(out.size(), (1, 1));
        assert_eq!(bilinear(&Image::new(0, 0, 0.0), 0.0, 0.0), None);
    }

    #[test]
    fn region_equals_the_full_reconstruction() {
        let (set, _) = plane_rail(40.0, 4);
        let full = reconstruct(&set, 37.0, &ReconstructOptions::default()).unwrap();
        let rect = Rect::new(5, 3, 20, 10);
        let mut part = Image::new(1, 1, 0.0);
        reconstruct_region(&set, 37.0, rect, &ReconstructOptions::default(), &mut part).unwrap();
        for y in 0..10 {
            for x in 0..20 {
                assert_eq!(part.get(x, y), full.image.get(x + 5, y + 3));
            }
        }
        assert!(
            reconstruct_region(&set, 37.0, Rect::new(60, 0, 10, 4), &ReconstructOptions::default(), &mut part).is_err()
        );
        assert!(reconstruct(&set, -1.0, &ReconstructOptions::default()).is_err());
    }
}
