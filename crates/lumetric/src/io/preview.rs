//! Previews: colour-mapped float maps with a scale bar, and label images.
//!
//! [`render_preview`] lays out, on a white canvas: an optional title, the map
//! (NaN and ±∞ drawn in [`Colormap::invalid_colour`]), and to its right a colour
//! bar with ticks and labels at the minimum, middle and maximum of the range,
//! each followed by the unit. Text uses the hand-written 5×7 font of
//! `io::font`, scaled with the map so labels stay legible on large maps.

use std::path::Path;

use super::{write_rgb_png, IoError};
use crate::image::Image;

/// A colour map from 0..=1 to RGB.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub enum Colormap {
    /// Google's Turbo: high contrast rainbow, perceptually smoothed. The default.
    #[default]
    Turbo,
    /// Matplotlib's Viridis: perceptually uniform, colour-blind safe.
    Viridis,
    /// Black to white.
    Grey,
}

impl Colormap {
    /// The colour of `t` in 0..=1 (clamped).
    #[must_use]
    pub fn colour(self, t: f32) -> [u8; 3] {
        let t = if t.is_nan() { 0.0 } else { t.clamp(0.0, 1.0) };
        let c = match self {
            Colormap::Turbo => colorous::TURBO.eval_continuous(f64::from(t)),
            Colormap::Viridis => colorous::VIRIDIS.eval_continuous(f64::from(t)),
            Colormap::Grey => {
                let g = (t * 255.0).round() as u8;
                return [g, g, g];
            }
        };
        [c.r, c.g, c.b]
    }

    /// The colour of invalid (NaN, infinite) pixels: black, or dark red on [`Colormap::Grey`]
    /// where black is a value.
    #[must_use]
    pub fn invalid_colour(self) -> [u8; 3] {
        match self {
            Colormap::Grey => [110, 0, 0],
            _ => [0, 0, 0],
        }
    }
}

/// How to draw a preview.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct PreviewOptions {
    /// Values mapped to the two ends of the colour map; `None`: the 1st and 99th
    /// percentiles of the finite values. Values outside are clamped.
    pub range: Option<(f32, f32)>,
    /// The colour map.
    pub colormap: Colormap,
    /// Unit printed after each scale label, e.g. "mm", "px", "rad"; empty for none.
    pub unit: String,
    /// A title printed above the map.
    pub title: Option<String>,
}

/// Colours for [`crate::codec::Status`] codes in order: valid, shadow, low contrast,
/// saturated, out of range, global, unwrap — for [`write_label_png`] of a status image.
pub const STATUS_PALETTE: [[u8; 3]; 7] =
    [[60, 170, 80], [20, 20, 20], [120, 120, 120], [240, 40, 200], [240, 160, 0], [40, 120, 240], [220, 30, 30]];

/// The 1st and 99th percentiles of the finite values of `map`, `None` if it has none.
#[must_use]
pub fn percentile_range(map: &Image<f32>) -> Option<(f32, f32)> {
    let mut v: Vec<f32> = map.as_slice().iter().copied().filter(|x| x.is_finite()).collect();
    if v.is_empty() {
        return None;
    }
    let n = v.len() - 1;
    let (lo_i, hi_i) = (n / 100, n - n / 100);
    let lo = *v.select_nth_unstable_by(lo_i, f32::total_cmp).1;
    let hi = *v.select_nth_unstable_by(hi_i, f32::total_cmp).1;
    Some((lo, hi))
}

/// The range actually drawn: ordered, finite and of non-zero width.
fn resolve_range(map: &Image<f32>, opts: &PreviewOptions) -> (f32, f32) {
    let (mut lo, mut hi) = match opts.range {
        Some((a, b)) if a.is_finite() && b.is_finite() => (a.min(b), a.max(b)),
        _ => percentile_range(map).unwrap_or((0.0, 1.0)),
    };
    if hi - lo <= f32::EPSILON * lo.abs().max(hi.abs()) || hi <= lo {
        let pad = if lo == 0.0 { 0.5 } else { lo.abs() * 0.01 };
        lo -= pad;
        hi += pad;
    }
    (lo, hi)
}

/// Labels for the minimum, middle and maximum, with as many decimals as the span needs
/// for them to differ, in exponent form when very large or very small.
fn format_labels(lo: f32, hi: f32) -> [String; 3] {
    let vals = [lo, 0.5 * (lo + hi), hi];
    let mag = lo.abs().max(hi.abs());
    if !(1e-3..1e5).contains(&mag) {
        return vals.map(|v| format!("{v:.2e}"));
    }
    let span = f64::from(hi - lo);
    let mut decimals = ((-span.log10()).ceil() as i32 + 1).clamp(0, 6) as usize;
    loop {
        let s = vals.map(|v| format!("{v:.decimals$}"));
        if decimals >= 6 || (s[0] != s[1] && s[1] != s[2]) {
            return s.map(|x| {
                if x.starts_with('-') && x.trim_start_matches(['-', '0', '.']).is_empty() {
                    x[1..].to_string()
                } else {
                    x
                }
            });
        }
        decimals += 1;
    }
}

fn fill(img: &mut Image<[u8; 3]>, x: usize, y: usize, w: usize, h: usize, c: [u8; 3]) {
    for yy in y..y + h {
        for xx in x..x + w {
            if let Some(p) = img.get_mut(xx, yy) {
                *p = c;
            }
        }
    }
}

fn frame_rect(img: &mut Image<[u8; 3]>, x: usize, y: usize, w: usize, h: usize, c: [u8; 3]) {
    let (x0, y0) = (x.saturating_sub(1), y.saturating_sub(1));
    fill(img, x0, y0, w + 2, 1, c);
    fill(img, x0, y + h, w + 2, 1, c);
    fill(img, x0, y0, 1, h + 2, c);
    fill(img, x + w, y0, 1, h + 2, c);
}

/// Renders `map` colour-mapped with a labelled scale bar; see the module docs for the layout.
#[must_use]
pub fn render_preview(map: &Image<f32>, opts: &PreviewOptions) -> Image<[u8; 3]> {
    use super::font::{draw_text, text_width, GLYPH_H};
    const WHITE: [u8; 3] = [255; 3];
    const INK: [u8; 3] = [0; 3];
    let (w, h) = map.size();
    let (lo, hi) = resolve_range(map, opts);
    let cm = opts.colormap;
    let lut: Vec<[u8; 3]> = (0..256).map(|i| cm.colour(i as f32 / 255.0)).collect();
    let colour = |v: f32| -> [u8; 3] {
        if v.is_finite() {
            lut[(((v - lo) / (hi - lo)).clamp(0.0, 1.0) * 255.0).round() as usize]
        } else {
            cm.invalid_colour()
        }
    };

    // Font scale grows with the map so labels stay readable when the PNG is shown shrunk.
    let s = ((w.max(h) + 150) / 330).clamp(1, 4);
    let text_h = GLYPH_H * s;
    let pad = 4 * s;
    let labels = format_labels(lo, hi).map(|l| if opts.unit.is_empty() { l } else { format!("{l} {}", opts.unit) });
    let label_w = labels.iter().map(|l| text_width(l, s)).max().unwrap_or(0);
    let title_h = if opts.title.is_some() { text_h + 2 * pad } else { 0 };
    let body_h = h.max(5 * text_h + 2 * pad);
    let bar_w = 6 * s;
    let tick = 3 * s;
    let (map_x, map_y) = (pad, title_h + pad);
    let bar_x = map_x + w + 3 * pad;
    let label_x = bar_x + bar_w + tick + 3 * s;
    let title_w = opts.title.as_deref().map_or(0, |t| text_width(t, s));
    let canvas_w = (label_x + label_w + pad).max(title_w + 2 * pad);
    let canvas_h = title_h + body_h + 2 * pad;
    let mut img = Image::new(canvas_w, canvas_h, WHITE);

    if let Some(t) = &opts.title {
        draw_text(&mut img, pad, pad, t, s, INK);
    }
    for y in 0..h {
        let dst = map_y + y;
        for (x, &v) in map.row(y).iter().enumerate() {
            img[(map_x + x, dst)] = colour(v);
        }
    }
    if w > 0 && h > 0 {
        frame_rect(&mut img, map_x, map_y, w, h, [160; 3]);
    }

    // The bar runs from the max (top) to the min (bottom), inset so centred labels fit.
    let (bar_top, bar_bot) = (map_y + text_h, map_y + body_h - text_h);
    let bar_len = bar_bot - bar_top;
    for y in bar_top..=bar_bot {
        let t = (bar_bot - y) as f32 / bar_len.max(1) as f32;
        fill(&mut img, bar_x, y, bar_w, 1, lut[(t * 255.0).round() as usize]);
    }
    frame_rect(&mut img, bar_x, bar_top, bar_w, bar_len + 1, INK);
    for (label, y) in labels.iter().zip([bar_bot, bar_top + bar_len / 2, bar_top]) {
        fill(&mut img, bar_x + bar_w, y.saturating_sub(s / 2), tick, s, INK);
        draw_text(&mut img, label_x, y.saturating_sub(text_h / 2), label, s, INK);
    }
    img
}

/// Renders with [`render_preview`] and writes the PNG (atomically).
pub fn write_preview(path: &Path, map: &Image<f32>, opts: &PreviewOptions) -> Result<(), IoError> {
    let img = render_preview(map, opts);
    let rgb: Vec<u8> = img.as_slice().iter().flatten().copied().collect();
    write_rgb_png(path, img.width(), img.height(), &rgb)
}

/// Writes a label image (e.g. a status or mask image) as an RGB PNG, `palette[label]` per pixel.
/// A label without a palette entry is an error naming the first such pixel.
pub fn write_label_png(path: &Path, labels: &Image<u8>, palette: &[[u8; 3]]) -> Result<(), IoError> {
    let mut rgb = Vec::with_capacity(labels.len() * 3);
    for (i, &l) in labels.as_slice().iter().enumerate() {
        let c = palette.get(usize::from(l)).ok_or_else(|| {
            let (x, y) = (i % labels.width(), i / labels.width());
            IoError::bad_data(
                path,
                format!("label {l} at ({x}, {y}) has no colour, the palette holds {}", palette.len()),
            )
        })?;
        rgb.extend_from_slice(c);
    }
    write_rgb_png(path, labels.width(), labels.height(), &rgb)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ramp(w: usize, h: usize) -> Image<f32> {
        Image::from_fn(w, h, |x, y| if x < 8 && y < 8 { f32::NAN } else { x as f32 / (w - 1) as f32 * 50.0 - 10.0 })
    }

    #[test]
    fn percentiles_ignore_non_finite_and_outliers() {
        let mut v: Vec<f32> = (0..1000).map(|i| i as f32).collect();
        v[0] = f32::NAN;
        v[1] = f32::INFINITY;
        v[500] = 1e9;
        let img = Image::from_vec(1000, 1, v).unwrap();
        let (lo, hi) = percentile_range(&img).unwrap();
        assert!((10.0..=13.0).contains(&lo) && (988.0..=992.0).contains(&hi), "{lo}..{hi}");
        assert_eq!(percentile_range(&Image::new(3, 3, f32::NAN)), None);
    }

    #[test]
    fn labels_differ_and_scale_with_span() {
        assert_eq!(format_labels(0.0, 100.0), ["0", "50", "100"]);
        assert_eq!(format_labels(-1.0, 1.0), ["-1.0", "0.0", "1.0"]);
        assert_eq!(format_labels(100.0, 100.02), ["100.000", "100.010", "100.020"]);
        assert_eq!(format_labels(0.0, 2e6)[2], "2.00e6");
        assert_eq!(format_labels(-1.0, 1.000_01)[1], "0.0"); // never "-0.0"
    }

    #[test]
    fn preview_maps_values_marks_nan_and_draws_bar() {
        let map = ramp(120, 60);
        let opts = PreviewOptions { range: Some((-10.0, 40.0)), unit: "mm".into(), ..Default::default() };
        let img = render_preview(&map, &opts);
        let s = 1;
        let (mx, my) = (4 * s, 4 * s);
        assert_eq!(img[(mx + 2, my + 2)], Colormap::Turbo.invalid_colour());
        assert_eq!(img[(mx + 119, my + 30)], Colormap::Turbo.colour(1.0));
        let t = ((map[(20, 30)] + 10.0) / 50.0 * 255.0).round() / 255.0;
        assert_eq!(img[(mx + 20, my + 30)], Colormap::Turbo.colour(t));
        // Right of the map: the bar's top is the max colour and its bottom the min colour.
        let bar_x = mx + 120 + 12 + 2;
        let col: Vec<[u8; 3]> = (0..img.height()).map(|y| img[(bar_x, y)]).collect();
        assert!(col.contains(&Colormap::Turbo.colour(1.0)) && col.contains(&Colormap::Turbo.colour(0.0)));
        let top = col.iter().position(|c| *c == Colormap::Turbo.colour(1.0)).unwrap();
        let bot = col.iter().rposition(|c| *c == Colormap::Turbo.colour(0.0)).unwrap();
        assert!(top < bot);
        // Labels are inked to the right of the bar.
        let inked =
            (bar_x + 9..img.width()).flat_map(|x| (0..img.height()).map(move |y| (x, y))).filter(|&p| img[p] == [0; 3]);
        assert!(inked.count() > 100);
    }

    #[test]
    fn title_and_wide_labels_widen_the_canvas() {
        let map = Image::new(10, 10, 1.0f32);
        let plain = render_preview(&map, &PreviewOptions::default());
        let titled = render_preview(
            &map,
            &PreviewOptions {
                title: Some("a long title for a tiny map".into()),
                unit: "rad".into(),
                ..Default::default()
            },
        );
        assert!(titled.width() > plain.width() && titled.height() > plain.height());
        // A constant map still gets a usable range.
        let mid = Colormap::Turbo.colour(0.5);
        let px = plain[(4 + 5, 4 + 5)];
        assert!(px.iter().zip(mid).all(|(&a, b)| a.abs_diff(b) <= 4), "{px:?} is not mid-range {mid:?}");
    }

    #[test]
    fn write_preview_and_labels_to_png() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("prev.png");
        let opts = PreviewOptions { colormap: Colormap::Viridis, unit: "px".into(), ..Default::default() };
        write_preview(&p, &ramp(64, 32), &opts).unwrap();
        let back = image::open(&p).unwrap().to_rgb8();
        let want = render_preview(&ramp(64, 32), &opts);
        assert_eq!((back.width() as usize, back.height() as usize), want.size());
        assert_eq!(back.get_pixel(10, 10).0, want[(10, 10)]);

        let labels = Image::from_fn(4, 2, |x, _| x as u8);
        let lp = dir.path().join("status.png");
        write_label_png(&lp, &labels, &STATUS_PALETTE).unwrap();
        assert_eq!(image::open(&lp).unwrap().to_rgb8().get_pixel(3, 1).0, STATUS_PALETTE[3]);
        let e = write_label_png(&lp, &Image::new(2, 2, 9u8), &STATUS_PALETTE).unwrap_err().to_string();
        assert!(e.contains("status.png: cannot write: label 9 at (0, 0) has no colour, the palette holds 7"), "{e}");
    }

    #[test]
    fn grey_map_is_monotone_and_viridis_differs() {
        let g: Vec<u8> = (0..=10).map(|i| Colormap::Grey.colour(i as f32 / 10.0)[0]).collect();
        assert!(g.windows(2).all(|w| w[0] < w[1]) && g[0] == 0 && g[10] == 255);
        assert_ne!(Colormap::Viridis.colour(0.3), Colormap::Turbo.colour(0.3));
        assert_ne!(Colormap::Grey.invalid_colour(), Colormap::Grey.colour(0.0));
    }
}
