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
    if out.size() != (rect.width, rect.height) {
        *out = Image::new(rect.width, rect.height, 0.0);
    }
    region_into(set, z_m, rect, opts, out, None)
}

fn region_into(
    set: &ElementalSet,
    z_m: f64,
    rect: Rect,
    opts: &ReconstructOptions,
    out: &mut Image<f32>,
    mut overlap: Option<&mut Image<u16>>,
) -> Result<(), IntegralError> {
    if !(z_m.is_finite() && z_m > 0.0) {
        return Err(IntegralError::Parameter {
            field: "range",
            value: z_m.to_string(),
            expected: "a positive finite range in metres",
        });
    }
    let (w, h) = set.size();
    if !rect.fits(w, h) {
        return Err(IntegralError::Outside { what: "region", rect, width: w, height: h });
    }
    let offsets: Vec<[f64; 2]> = (0..set.len())
        .map(|k| {
            let o = set.sample_offset_px(k, z_m);
            match opts.rounding {
                ShiftRounding::Bilinear => o,
                ShiftRounding::Integer => [o[0].round(), o[1].round()],
            }
        })
        .collect();
    // Plain reference loops; the fast kernel replaces this body.
    for ry in 0..rect.height {
        for rx in 0..rect.width {
            let (x, y) = ((rect.x0 + rx) as f64, (rect.y0 + ry) as f64);
            let mut sum = 0.0f64;
            let mut count = 0u16;
            for (img, o) in set.images().iter().zip(&offsets) {
                if let Some(v) = bilinear(img, x + o[0], y + o[1]) {
                    sum += f64::from(v);
                    count += 1;
                }
            }
            out.as_mut_slice()[ry * rect.width + rx] =
                if count > 0 { (sum / f64::from(count)) as f32 } else { f32::NAN };
            if let Some(ov) = overlap.as_deref_mut() {
                ov.as_mut_slice()[ry * rect.width + rx] = count;
            }
        }
    }
    Ok(())
}

/// Bilinear sample at `(x, y)`, or `None` outside `[0, w−1] × [0, h−1]`.
#[must_use]
pub fn bilinear(img: &Image<f32>, x: f64, y: f64) -> Option<f32> {
    let (w, h) = img.size();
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
