//! Previews: colour-mapped float maps with a scale bar, label images with a legend,
//! and captioned pictures.
//!
//! Every preview is laid out the same way on a white canvas: a caption line above
//! the picture (the map's [`PreviewOptions::title`] with its unit in parentheses,
//! e.g. "depth z (mm)"), the picture framed in grey, a panel to its right (the
//! colour bar, or the legend of a label image), and an optional note below
//! ([`PreviewOptions::caption`]), wrapped to the canvas width. Text uses the
//! hand-written bitmap font of `io::font` (µ, σ, φ, Δ, ±, °, ², ³ included), scaled with
//! the map so labels stay legible on large maps.
//!
//! # Colour maps, no data, and the range
//! - **No data** (NaN, ±∞) is drawn in [`Colormap::invalid_colour`], a colour the
//!   map never produces: mid grey for Turbo and Viridis, magenta for Grey. When a
//!   map has such pixels the panel shows its swatch, labelled "no data" (or
//!   [`PreviewOptions::invalid_label`], e.g. "not measured"). On a log scale values
//!   ≤ 0 are data below the range (low end colour, end marked), not "no data".
//! - **The range rule.** With [`PreviewOptions::range`] `None`, each end of the
//!   colour range is decided on its own: it is the data's extreme (min or max) when
//!   that lies within a quarter of the 1–99 % percentile span beyond the
//!   percentile, so data that is not outlier-dominated is shown in full; otherwise
//!   the end is the percentile (1 % or 99 %). On a log scale the rule applies to
//!   the logarithms.
//! - **Clipped ends are marked.** Whenever values lie beyond an end of the drawn
//!   range (the percentile end above, or a caller's fixed range), a triangle in the
//!   end colour is drawn beyond that end of the bar and the true extreme is printed
//!   beside it ("max 1471 mm" / "min 611 mm"). No triangle means no value lies
//!   beyond that end.
//! - [`PreviewOptions::tail_percent`] moves the percentiles (e.g. 5–95 % for σ
//!   maps, whose edge outliers are more than 1 % of the pixels).
//! - [`Scale::Log`] maps log(value) (for σ maps and other positive quantities
//!   spread over decades); the bar's middle tick is then the geometric mean.
//!
//! # Which PNGs are previews
//! Previews are for people: every one has a caption and its legend or colour bar.
//! PNGs that programs read back (status.png, rule.png, the masks, patterns,
//! textures) stay bare: one pixel per camera pixel, no canvas.
//!
//! # Label images
//! [`write_label_png_with_legend`] draws a label image (status, rule, segments)
//! with a legend: each colour's swatch, name and share of the pixels.
//! [`write_label_png`] writes the bare label colours (no canvas), for programs.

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
    /// The colour of `t` in 0..=1 (clamped; NaN is 0).
    #[must_use]
    pub fn colour(self, t: f32) -> [u8; 3] {
        let t = if t.is_nan() { 0.0 } else { t.clamp(0.0, 1.0) };
        let c = match self {
            Colormap::Turbo => colorous::TURBO.eval_continuous(f64::from(t)),
            Colormap::Viridis => colorous::VIRIDIS.eval_continuous(f64::from(t)),
            Colormap::Grey => {
                let g = u8::try_from((t * 255.0).round() as u32).unwrap_or(u8::MAX);
                return [g, g, g];
            }
        };
        [c.r, c.g, c.b]
    }

    /// The colour of pixels with no data (NaN, infinite): a colour the map never
    /// produces — mid grey on Turbo and Viridis (both are saturated everywhere),
    /// magenta on [`Colormap::Grey`], where every grey is a value.
    #[must_use]
    pub fn invalid_colour(self) -> [u8; 3] {
        match self {
            Colormap::Grey => [200, 0, 200],
            _ => [128, 128, 128],
        }
    }
}

/// How values map to the colour map.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub enum Scale {
    /// Linear in the value. The default.
    #[default]
    Linear,
    /// Linear in log(value), for positive quantities spread over decades (σ maps).
    /// Values ≤ 0 are below any range (drawn in the low end colour, marked as clipped).
    /// With a caller's range whose low end is ≤ 0, the scale is linear.
    Log,
}

/// How to draw a preview.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct PreviewOptions {
    /// Values mapped to the two ends of the colour map; `None`: the range rule of the
    /// module docs (full range unless outliers dominate an end). Values outside are
    /// drawn in the end colours and the end is marked as clipped.
    pub range: Option<(f32, f32)>,
    /// The colour map.
    pub colormap: Colormap,
    /// Unit printed after each scale label and in parentheses after the title, e.g.
    /// "mm", "px", "rad", "µm"; empty for none.
    pub unit: String,
    /// The caption above the map: what the map is, e.g. "depth z"; the unit is appended.
    pub title: Option<String>,
    /// A note below the map (wrapped to the canvas width), e.g. how it was made.
    pub caption: Option<String>,
    /// Linear or logarithmic colour scale.
    pub scale: Scale,
    /// The legend text of the no-data swatch; `None`: "no data".
    pub invalid_label: Option<String>,
    /// The percentiles of the range rule, as the percent of the values in each tail:
    /// `None` is 1 (the 1st and 99th percentiles). Raise it for maps whose outliers are
    /// more than 1 % of the pixels (σ maps, where every edge pixel is one). Values
    /// outside 0..50 are taken as 1.
    pub tail_percent: Option<f32>,
}

/// Colours for [`crate::codec::Status`] codes in order: valid, shadow, low contrast,
/// saturated, out of range, global, unwrap — for [`write_label_png`] of a status image.
pub const STATUS_PALETTE: [[u8; 3]; 7] =
    [[60, 170, 80], [20, 20, 20], [120, 120, 120], [240, 40, 200], [240, 160, 0], [40, 120, 240], [220, 30, 30]];

/// The legend names of [`STATUS_PALETTE`], in the same order.
pub const STATUS_NAMES: [&str; 7] =
    ["valid", "shadow", "low contrast", "saturated", "out of range", "global light", "unwrap failed"];

/// [`STATUS_PALETTE`] with [`STATUS_NAMES`], for [`write_label_png_with_legend`].
#[must_use]
pub fn status_legend() -> Vec<([u8; 3], &'static str)> {
    STATUS_PALETTE.iter().copied().zip(STATUS_NAMES).collect()
}

/// The 1st and 99th percentiles of the finite values of `map`, `None` if it has none.
#[must_use]
pub fn percentile_range(map: &Image<f32>) -> Option<(f32, f32)> {
    let mut v: Vec<f32> = map.as_slice().iter().copied().filter(|x| x.is_finite()).collect();
    percentiles(&mut v, 0.01)
}

/// The `tail` and `1 - tail` quantiles of `v` (reordered; `tail` in 0..0.5), `None` if empty.
fn percentiles(v: &mut [f32], tail: f64) -> Option<(f32, f32)> {
    let n = v.len().checked_sub(1)?;
    let k = ((n as f64 * tail.clamp(0.0, 0.5)).floor() as usize).min(n / 2);
    let (lo_i, hi_i) = (k, n - k);
    let lo = *v.select_nth_unstable_by(lo_i, f32::total_cmp).1;
    let hi = *v.select_nth_unstable_by(hi_i, f32::total_cmp).1;
    Some((lo, hi))
}

/// The range a preview draws and what lies outside it.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Resolved {
    /// The values at the two ends of the colour map (`lo < hi`; both > 0 when `log`).
    lo: f32,
    hi: f32,
    /// Whether the colour scale is logarithmic.
    log: bool,
    /// The data's minimum when values lie below `lo`.
    below: Option<f32>,
    /// The data's maximum when values lie above `hi`.
    above: Option<f32>,
    /// Pixels with no data (non-finite).
    invalid: usize,
}

impl Resolved {
    /// Where `v` (finite) falls on the colour map, 0..=1.
    fn t(&self, v: f32) -> f64 {
        let (v, lo, hi) = (f64::from(v), f64::from(self.lo), f64::from(self.hi));
        let t = if self.log {
            if v <= 0.0 {
                0.0
            } else {
                (v.ln() - lo.ln()) / (hi.ln() - lo.ln())
            }
        } else {
            (v - lo) / (hi - lo)
        };
        if t.is_nan() {
            0.0
        } else {
            t.clamp(0.0, 1.0)
        }
    }
}

/// Applies the range rule of the module docs.
fn resolve_range(map: &Image<f32>, opts: &PreviewOptions) -> Resolved {
    let finite: Vec<f32> = map.as_slice().iter().copied().filter(|x| x.is_finite()).collect();
    let invalid = map.len() - finite.len();
    let (min, max) = finite.iter().fold((f32::INFINITY, f32::NEG_INFINITY), |(a, b), &v| (a.min(v), b.max(v)));
    let fixed = opts.range.filter(|(a, b)| a.is_finite() && b.is_finite()).map(|(a, b)| (a.min(b), a.max(b)));
    let log = opts.scale == Scale::Log
        && match fixed {
            Some((a, _)) => a > 0.0,
            None => finite.iter().any(|&v| v > 0.0),
        };
    let tail = match opts.tail_percent {
        Some(p) if (0.0..50.0).contains(&p) => f64::from(p) / 100.0,
        _ => 0.01,
    };
    let (lo, hi) = match fixed {
        Some(r) => r,
        None if log => {
            // The rule in log space, over the positive values.
            let mut l: Vec<f32> = finite.iter().filter(|&&v| v > 0.0).map(|v| v.ln()).collect();
            let (pl, ph) = percentiles(&mut l, tail).unwrap_or((0.0, 0.0));
            let (lmin, lmax) = l.iter().fold((f32::INFINITY, f32::NEG_INFINITY), |(a, b), &v| (a.min(v), b.max(v)));
            let (a, b) = end_rule(pl, ph, lmin, lmax);
            let exp = |x: f32| f64::from(x).exp().clamp(f64::from(f32::MIN_POSITIVE), f64::from(f32::MAX)) as f32;
            (exp(a), exp(b))
        }
        None => {
            let mut v = finite.clone();
            match percentiles(&mut v, tail) {
                Some((pl, ph)) => end_rule(pl, ph, min, max),
                None => (0.0, 1.0),
            }
        }
    };
    let (lo, hi) = widen(lo, hi, log);
    let below = (min < lo || (log && min <= 0.0)).then_some(min);
    let above = (max > hi).then_some(max);
    Resolved { lo, hi, log, below, above, invalid }
}

/// Each end is the extreme when it lies within a quarter of the percentile span beyond
/// the percentile, else the percentile.
fn end_rule(pl: f32, ph: f32, min: f32, max: f32) -> (f32, f32) {
    let slack = 0.25 * (f64::from(ph) - f64::from(pl));
    let lo = if f64::from(pl) - f64::from(min) <= slack { min } else { pl };
    let hi = if f64::from(max) - f64::from(ph) <= slack { max } else { ph };
    (lo, hi)
}

/// A range of non-zero width (a constant map gets one around its value).
fn widen(lo: f32, hi: f32, log: bool) -> (f32, f32) {
    if hi > lo && f64::from(hi) - f64::from(lo) > f64::from(f32::EPSILON) * f64::from(lo.abs().max(hi.abs())) {
        return (lo, hi);
    }
    let (lo, hi) = if log {
        (lo / 1.1, hi * 1.1)
    } else {
        let pad = if lo == 0.0 { 0.5 } else { lo.abs() * 0.01 };
        (lo - pad, hi + pad)
    };
    // Near the ends of f32 the padding must not make an end infinite.
    (lo.max(if log { f32::MIN_POSITIVE } else { f32::MIN }), hi.min(f32::MAX))
}

/// `v` with `decimals` decimals, never "-0".
fn fixed(v: f32, decimals: usize) -> String {
    let s = format!("{v:.decimals$}");
    if s.starts_with('-') && s.trim_start_matches(['-', '0', '.']).is_empty() {
        s[1..].to_string()
    } else {
        s
    }
}

/// Whether `v` is printed in exponent form.
fn exponent_form(v: f32) -> bool {
    v != 0.0 && !(1e-3..1e5).contains(&v.abs())
}

/// Labels for the minimum, middle and maximum, with as many decimals as the span needs
/// for them to differ, in exponent form when very large or very small. Also returns
/// the decimals used (`None`: exponent form).
fn format_ticks(lo: f32, mid: f32, hi: f32) -> ([String; 3], Option<usize>) {
    let vals = [lo, mid, hi];
    if exponent_form(lo.abs().max(hi.abs())) {
        return (vals.map(|v| format!("{v:.2e}")), None);
    }
    let span = (f64::from(hi) - f64::from(lo)).max(f64::MIN_POSITIVE);
    let mut decimals = usize::try_from(((-span.log10()).ceil() + 1.0).clamp(0.0, 6.0) as i64).unwrap_or(0);
    loop {
        let s = vals.map(|v| fixed(v, decimals));
        if decimals >= 6 || (s[0] != s[1] && s[1] != s[2]) {
            return (s, Some(decimals));
        }
        decimals += 1;
    }
}

/// The three tick labels of a linear range.
#[cfg(test)]
fn format_labels(lo: f32, hi: f32) -> [String; 3] {
    format_ticks(lo, 0.5 * (lo + hi), hi).0
}

/// A value with three significant digits (log-scale ticks, extremes beyond a log range).
fn significant(v: f32) -> String {
    if v == 0.0 || !v.is_finite() {
        return format!("{v}");
    }
    if exponent_form(v) {
        return format!("{v:.2e}");
    }
    let mag = f64::from(v.abs()).log10().floor();
    fixed(v, usize::try_from((2.0 - mag).clamp(0.0, 6.0) as i64).unwrap_or(0))
}

/// An extreme printed beside a clipped end, in the ticks' number format.
fn format_extreme(v: f32, decimals: Option<usize>, log: bool) -> String {
    match decimals {
        _ if log || exponent_form(v) => significant(v),
        Some(d) => fixed(v, d),
        None => format!("{v:.2e}"),
    }
}

fn fill(img: &mut Image<[u8; 3]>, x: usize, y: usize, w: usize, h: usize, c: [u8; 3]) {
    for yy in y..y.saturating_add(h) {
        for xx in x..x.saturating_add(w) {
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

/// A triangle filling the box `(x, y, w, h)`, apex up (`up`) or down, filled with `c`
/// and outlined in ink.
fn triangle(img: &mut Image<[u8; 3]>, (x, y, w, h): (usize, usize, usize, usize), up: bool, c: [u8; 3]) {
    for r in 0..h {
        // Half width grows from the apex row to the base row.
        let from_apex = if up { r } else { h - 1 - r };
        let half = (w * (from_apex + 1)).div_ceil(2 * h);
        let cx = x + w / 2;
        let (x0, x1) = (cx.saturating_sub(half), (cx + half).min(x + w));
        fill(img, x0, y + r, x1 - x0, 1, c);
        fill(img, x0, y + r, 1, 1, INK);
        fill(img, x1.saturating_sub(1), y + r, 1, 1, INK);
        if from_apex + 1 == h {
            fill(img, x0, y + r, x1 - x0, 1, INK);
        }
    }
}

const WHITE: [u8; 3] = [255; 3];
const INK: [u8; 3] = [0; 3];
const FRAME: [u8; 3] = [160; 3];

/// The font scale for a picture `w` × `h`: grows with it so labels stay readable
/// when the PNG is shown shrunk.
fn font_scale(w: usize, h: usize) -> usize {
    (w.max(h).saturating_add(150) / 330).clamp(1, 4)
}

/// Splits `text` into lines at most `width` pixels wide at `scale` (breaking at spaces;
/// a word longer than a line is cut).
fn wrap(text: &str, width: usize, scale: usize) -> Vec<String> {
    use super::font::ADVANCE;
    let max_chars = (width / (ADVANCE * scale)).max(8);
    let mut lines = Vec::new();
    let mut line = String::new();
    for word in text.split_whitespace() {
        let word: String = word.chars().take(max_chars).collect();
        let need = line.chars().count() + usize::from(!line.is_empty()) + word.chars().count();
        if !line.is_empty() && need > max_chars {
            lines.push(std::mem::take(&mut line));
        }
        if !line.is_empty() {
            line.push(' ');
        }
        line.push_str(&word);
    }
    if !line.is_empty() {
        lines.push(line);
    }
    lines
}

/// What a panel to the right of the picture needs: its size and how to draw it.
trait Panel {
    /// Width in pixels.
    fn width(&self) -> usize;
    /// The least height in pixels.
    fn min_height(&self) -> usize;
    /// Draws itself at `(x, y)` into a body `body_h` tall.
    fn draw(&self, img: &mut Image<[u8; 3]>, x: usize, y: usize, body_h: usize);
}

/// Where [`compose`] puts things, in canvas pixels.
#[derive(Debug, Clone, PartialEq, Eq)]
struct Placed {
    /// Top-left corner of the picture.
    map_x: usize,
    map_y: usize,
    /// Left column of the panel (its top is `map_y`).
    panel_x: usize,
    /// Height of the body (picture and panel).
    body_h: usize,
    /// Top row of the note below the body, and its lines.
    caption_y: usize,
    lines: Vec<String>,
    canvas_w: usize,
    canvas_h: usize,
}

/// Lays out title, picture (`w` × `h`), panel and note (see the module docs).
fn layout(w: usize, h: usize, title: Option<&str>, note: Option<&str>, panel: &dyn Panel, s: usize) -> Placed {
    use super::font::{text_width, GLYPH_H};
    let text_h = GLYPH_H * s;
    let pad = 4 * s;
    let title_h = if title.is_some() { text_h + 2 * pad } else { 0 };
    let (map_x, map_y) = (pad, title_h + pad);
    let body_h = h.max(panel.min_height());
    let panel_x = map_x + w + 3 * pad;
    let title_w = title.map_or(0, |t| text_width(t, s));
    let canvas_w = (panel_x + panel.width() + pad).max(title_w + 2 * pad);
    let lines = note.map(|n| wrap(n, canvas_w.saturating_sub(2 * pad), s)).unwrap_or_default();
    let lines_w = lines.iter().map(|l| text_width(l, s)).max().unwrap_or(0);
    let canvas_w = canvas_w.max(lines_w + 2 * pad);
    let caption_y = map_y + body_h + 2 * pad;
    let canvas_h = caption_y + if lines.is_empty() { 0 } else { lines.len() * (text_h + 2 * s) + pad };
    Placed { map_x, map_y, panel_x, body_h, caption_y, lines, canvas_w, canvas_h }
}

/// Draws title, picture, panel and note on a white canvas laid out by [`layout`].
fn compose(
    picture: &Image<[u8; 3]>,
    title: Option<&str>,
    note: Option<&str>,
    panel: &dyn Panel,
    s: usize,
) -> Image<[u8; 3]> {
    use super::font::{draw_text, GLYPH_H};
    let (w, h) = picture.size();
    let p = layout(w, h, title, note, panel, s);
    let mut img = Image::new(p.canvas_w, p.canvas_h, WHITE);
    if let Some(t) = title {
        draw_text(&mut img, 4 * s, 4 * s, t, s, INK);
    }
    for y in 0..h {
        for (x, &c) in picture.row(y).iter().enumerate() {
            if let Some(px) = img.get_mut(p.map_x + x, p.map_y + y) {
                *px = c;
            }
        }
    }
    if w > 0 && h > 0 {
        frame_rect(&mut img, p.map_x, p.map_y, w, h, FRAME);
    }
    panel.draw(&mut img, p.panel_x, p.map_y, p.body_h);
    for (k, l) in p.lines.iter().enumerate() {
        draw_text(&mut img, p.map_x, p.caption_y + k * (GLYPH_H * s + 2 * s), l, s, INK);
    }
    img
}

/// The colour bar of a float map: ticks at both ends and the middle, clipped-end
/// triangles with the true extremes, and the no-data swatch.
struct ColourBar {
    s: usize,
    lut: Vec<[u8; 3]>,
    ticks: [String; 3],
    /// Label beside the top triangle ("max …") when values lie above the range.
    above: Option<String>,
    /// Label beside the bottom triangle ("min …") when values lie below.
    below: Option<String>,
    /// The no-data colour and label, when the map has such pixels.
    invalid: Option<([u8; 3], String)>,
}

/// Where [`ColourBar::draw`] puts things, in canvas pixels.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
struct BarGeometry {
    bar_x: usize,
    bar_w: usize,
    /// First and last row of the bar (top = maximum colour).
    bar_top: usize,
    bar_bot: usize,
    /// Top rows of the triangles beyond the ends.
    tri_top: Option<usize>,
    tri_bot: Option<usize>,
    tri_h: usize,
    /// Top row of the no-data swatch.
    swatch_y: Option<usize>,
    label_x: usize,
}

impl ColourBar {
    fn text_h(&self) -> usize {
        super::font::GLYPH_H * self.s
    }
    fn bar_w(&self) -> usize {
        6 * self.s
    }
    fn tri_h(&self) -> usize {
        8 * self.s
    }
    /// Rows a triangle end takes: the triangle and a gap that keeps its label clear of the tick's.
    fn end_h(&self) -> usize {
        self.tri_h() + 7 * self.s
    }
    fn swatch_h(&self) -> usize {
        self.text_h() + 6 * self.s
    }
    fn fixed_h(&self) -> usize {
        let ends = usize::from(self.above.is_some()) + usize::from(self.below.is_some());
        self.text_h() + ends * self.end_h() + if self.invalid.is_some() { self.swatch_h() } else { 0 }
    }
    fn geometry(&self, x: usize, y: usize, body_h: usize) -> BarGeometry {
        let s = self.s;
        let half = self.text_h() / 2;
        let mut top = y + half;
        let tri_top = self.above.as_ref().map(|_| {
            let t = top;
            top += self.end_h();
            t
        });
        let mut bot = (y + body_h).saturating_sub(half);
        let swatch_y = self.invalid.as_ref().map(|_| {
            bot = bot.saturating_sub(self.swatch_h());
            bot + 4 * s + half
        });
        let tri_bot = self.below.as_ref().map(|_| {
            bot = bot.saturating_sub(self.end_h());
            bot + 7 * s
        });
        let bar_w = self.bar_w();
        BarGeometry {
            bar_x: x,
            bar_w,
            bar_top: top,
            bar_bot: bot.max(top + 1),
            tri_top,
            tri_bot,
            tri_h: self.tri_h(),
            swatch_y,
            label_x: x + bar_w + 6 * s,
        }
    }
}

impl Panel for ColourBar {
    fn width(&self) -> usize {
        use super::font::text_width;
        let labels = self.ticks.iter().chain(&self.above).chain(&self.below).chain(self.invalid.iter().map(|(_, l)| l));
        let label_w = labels.map(|l| text_width(l, self.s)).max().unwrap_or(0);
        self.bar_w() + 6 * self.s + label_w
    }
    fn min_height(&self) -> usize {
        self.fixed_h() + 4 * self.text_h()
    }
    fn draw(&self, img: &mut Image<[u8; 3]>, x: usize, y: usize, body_h: usize) {
        use super::font::draw_text;
        let s = self.s;
        let g = self.geometry(x, y, body_h);
        let text_h = self.text_h();
        let len = (g.bar_bot - g.bar_top).max(1);
        let last = self.lut.len().saturating_sub(1);
        for (k, row) in (g.bar_top..=g.bar_bot).enumerate() {
            let i = (last * (len - k.min(len))) / len;
            fill(img, g.bar_x, row, g.bar_w, 1, self.lut.get(i).copied().unwrap_or(INK));
        }
        frame_rect(img, g.bar_x, g.bar_top, g.bar_w, len + 1, INK);
        for (label, row) in self.ticks.iter().zip([g.bar_bot, g.bar_top + len / 2, g.bar_top]) {
            fill(img, g.bar_x + g.bar_w, row.saturating_sub(s / 2), 3 * s, s, INK);
            draw_text(img, g.label_x, row.saturating_sub(text_h / 2), label, s, INK);
        }
        let ends = [(g.tri_top, &self.above, true, self.lut.last()), (g.tri_bot, &self.below, false, self.lut.first())];
        for (top, label, up, colour) in ends {
            if let (Some(t), Some(l)) = (top, label) {
                triangle(img, (g.bar_x, t, g.bar_w, g.tri_h), up, colour.copied().unwrap_or(INK));
                draw_text(img, g.label_x, (t + g.tri_h / 2).saturating_sub(text_h / 2), l, s, INK);
            }
        }
        if let (Some(sy), Some((c, l))) = (g.swatch_y, &self.invalid) {
            fill(img, g.bar_x, sy, g.bar_w, text_h, *c);
            frame_rect(img, g.bar_x, sy, g.bar_w, text_h, INK);
            draw_text(img, g.label_x, sy, l, s, INK);
        }
    }
}

/// A legend: one swatch and name per row.
struct Legend {
    s: usize,
    rows: Vec<([u8; 3], String)>,
}

impl Legend {
    fn row_h(&self) -> usize {
        super::font::GLYPH_H * self.s + 4 * self.s
    }
    /// Top row of entry `k`'s swatch, for a legend drawn at `y`.
    fn row_y(&self, y: usize, k: usize) -> usize {
        y + k * self.row_h()
    }
}

impl Panel for Legend {
    fn width(&self) -> usize {
        let text_h = super::font::GLYPH_H * self.s;
        let label_w = self.rows.iter().map(|(_, l)| super::font::text_width(l, self.s)).max().unwrap_or(0);
        text_h + 4 * self.s + label_w
    }
    fn min_height(&self) -> usize {
        self.rows.len() * self.row_h()
    }
    fn draw(&self, img: &mut Image<[u8; 3]>, x: usize, y: usize, _body_h: usize) {
        let text_h = super::font::GLYPH_H * self.s;
        for (k, (c, l)) in self.rows.iter().enumerate() {
            let ry = self.row_y(y, k);
            fill(img, x, ry, text_h, text_h, *c);
            frame_rect(img, x, ry, text_h, text_h, INK);
            super::font::draw_text(img, x + text_h + 4 * self.s, ry, l, self.s, INK);
        }
    }
}

/// The title line: the title with the unit in parentheses (unless it already names it).
fn title_line(opts: &PreviewOptions) -> Option<String> {
    let t = opts.title.as_deref()?;
    if opts.unit.is_empty() || t.contains(&format!("({})", opts.unit)) {
        Some(t.to_string())
    } else {
        Some(format!("{t} ({})", opts.unit))
    }
}

/// The colour bar of `map` drawn with `opts`, and the resolved range.
fn colour_bar(opts: &PreviewOptions, r: &Resolved, s: usize) -> ColourBar {
    let cm = opts.colormap;
    let lut: Vec<[u8; 3]> = (0..256).map(|i| cm.colour(i as f32 / 255.0)).collect();
    let (ticks, decimals) = if r.log {
        let mid = (f64::from(r.lo) * f64::from(r.hi)).sqrt() as f32;
        ([r.lo, mid, r.hi].map(significant), None)
    } else {
        format_ticks(r.lo, ((f64::from(r.lo) + f64::from(r.hi)) / 2.0) as f32, r.hi)
    };
    let unit = |l: String| if opts.unit.is_empty() { l } else { format!("{l} {}", opts.unit) };
    ColourBar {
        s,
        lut,
        ticks: ticks.map(unit),
        above: r.above.map(|v| unit(format!("max {}", format_extreme(v, decimals, r.log)))),
        below: r.below.map(|v| unit(format!("min {}", format_extreme(v, decimals, r.log)))),
        invalid: (r.invalid > 0)
            .then(|| (cm.invalid_colour(), opts.invalid_label.clone().unwrap_or_else(|| "no data".into()))),
    }
}

/// Renders `map` colour-mapped with a labelled scale bar; see the module docs for the
/// layout and the range rule.
#[must_use]
pub fn render_preview(map: &Image<f32>, opts: &PreviewOptions) -> Image<[u8; 3]> {
    let r = resolve_range(map, opts);
    let cm = opts.colormap;
    let lut: Vec<[u8; 3]> = (0..256).map(|i| cm.colour(i as f32 / 255.0)).collect();
    let picture = map.map(|&v| {
        if v.is_finite() {
            lut.get((r.t(v) * 255.0).round() as usize).copied().unwrap_or(INK)
        } else {
            cm.invalid_colour()
        }
    });
    let (w, h) = map.size();
    let s = font_scale(w, h);
    let bar = colour_bar(opts, &r, s);
    compose(&picture, title_line(opts).as_deref(), opts.caption.as_deref(), &bar, s)
}

/// Renders with [`render_preview`] and writes the PNG (atomically).
pub fn write_preview(path: &Path, map: &Image<f32>, opts: &PreviewOptions) -> Result<(), IoError> {
    write_rgb(path, &render_preview(map, opts))
}

fn write_rgb(path: &Path, img: &Image<[u8; 3]>) -> Result<(), IoError> {
    let rgb: Vec<u8> = img.as_slice().iter().flatten().copied().collect();
    write_rgb_png(path, img.width(), img.height(), &rgb)
}

/// The RGB pixels of `labels` through `palette`; a label without a palette entry is an
/// error naming the first such pixel.
fn label_colours(path: &Path, labels: &Image<u8>, palette: &[[u8; 3]]) -> Result<Image<[u8; 3]>, IoError> {
    if let Some(i) = labels.as_slice().iter().position(|&l| usize::from(l) >= palette.len()) {
        let l = labels.as_slice().get(i).copied().unwrap_or(0);
        let (x, y) = (i % labels.width().max(1), i / labels.width().max(1));
        return Err(IoError::bad_data(
            path,
            format!("label {l} at ({x}, {y}) has no colour, the palette holds {}", palette.len()),
        ));
    }
    Ok(labels.map(|&l| palette.get(usize::from(l)).copied().unwrap_or(INK)))
}

/// Writes a label image (e.g. a status or mask image) as a bare RGB PNG, `palette[label]`
/// per pixel, no canvas (for programs; people get [`write_label_png_with_legend`]).
/// A label without a palette entry is an error naming the first such pixel.
pub fn write_label_png(path: &Path, labels: &Image<u8>, palette: &[[u8; 3]]) -> Result<(), IoError> {
    write_rgb(path, &label_colours(path, labels, palette)?)
}

/// Renders a label image for [`write_label_png_with_legend`] (`path` names it in errors).
fn render_labels(
    path: &Path,
    labels: &Image<u8>,
    palette: &[[u8; 3]],
    legend: &[([u8; 3], &str)],
    title: &str,
) -> Result<Image<[u8; 3]>, IoError> {
    let picture = label_colours(path, labels, palette)?;
    let (w, h) = labels.size();
    let s = font_scale(w, h);
    Ok(compose(&picture, Some(title), None, &label_legend(labels, palette, legend, s), s))
}

/// The legend of a label image: each named colour with its share of the pixels.
fn label_legend(labels: &Image<u8>, palette: &[[u8; 3]], legend: &[([u8; 3], &str)], s: usize) -> Legend {
    let mut counts = [0usize; 256];
    for &l in labels.as_slice() {
        if let Some(c) = counts.get_mut(usize::from(l)) {
            *c += 1;
        }
    }
    let total = labels.len().max(1) as f64;
    let rows = legend
        .iter()
        .map(|&(c, name)| {
            let n: usize = palette.iter().zip(counts).filter(|(p, _)| **p == c).map(|(_, n)| n).sum();
            (c, format!("{name} {}", share(n as f64 / total)))
        })
        .collect();
    Legend { s, rows }
}

/// A share as a percentage with the decimals that keep small shares visible.
fn share(f: f64) -> String {
    let p = 100.0 * f;
    if p == 0.0 || p >= 10.0 {
        format!("{p:.0} %")
    } else if p >= 0.1 {
        format!("{p:.1} %")
    } else {
        "<0.1 %".to_string()
    }
}

/// Writes a label image through `palette` as a PNG (atomically) with `title` above and a
/// legend to the right: for each `(colour, name)` of `legend`, its swatch, its name and
/// the share of the pixels drawn in that colour ("valid 61 %"). Colours of the palette
/// the legend does not name are left out of it (e.g. one colour per segment; say so in
/// the title). A label without a palette entry is an error naming the first such pixel.
pub fn write_label_png_with_legend(
    path: &Path,
    labels: &Image<u8>,
    palette: &[[u8; 3]],
    legend: &[([u8; 3], &str)],
    title: &str,
) -> Result<(), IoError> {
    write_rgb(path, &render_labels(path, labels, palette, legend, title)?)
}

/// Renders a picture (a photo, an overlay) with `title` above and, when `legend` is
/// not empty, a legend of its marks to the right.
#[must_use]
pub fn render_captioned(picture: &Image<[u8; 3]>, title: &str, legend: &[([u8; 3], &str)]) -> Image<[u8; 3]> {
    let (w, h) = picture.size();
    let s = font_scale(w, h);
    let rows = legend.iter().map(|&(c, l)| (c, l.to_string())).collect();
    compose(picture, Some(title), None, &Legend { s, rows }, s)
}

/// [`render_captioned`] of an interleaved RGB buffer (`width * height * 3` bytes),
/// written as a PNG (atomically).
pub fn write_captioned_png(
    path: &Path,
    width: usize,
    height: usize,
    rgb: &[u8],
    title: &str,
    legend: &[([u8; 3], &str)],
) -> Result<(), IoError> {
    let px: Vec<[u8; 3]> = rgb.chunks_exact(3).map(|p| [p[0], p[1], p[2]]).collect();
    let picture = Image::from_vec(width, height, px).map_err(|_| {
        IoError::bad_data(
            path,
            format!("RGB buffer holds {} bytes, {width}x{height} needs {}", rgb.len(), width * height * 3),
        )
    })?;
    write_rgb(path, &render_captioned(&picture, title, legend))
}

/// Renders a grey picture (an intensity image) stretched from its 0.5 % to its 99.5 %
/// percentile, no data in [`Colormap::Grey`]'s no-data colour (with its swatch when
/// present), `title` above.
#[must_use]
pub fn render_grey(img: &Image<f32>, title: &str) -> Image<[u8; 3]> {
    let mut v: Vec<f32> = img.as_slice().iter().copied().filter(|x| x.is_finite()).collect();
    let invalid = img.len() - v.len();
    let (lo, hi) = percentiles(&mut v, 0.005).unwrap_or((0.0, 1.0));
    let span = if hi > lo { f64::from(hi) - f64::from(lo) } else { 1.0 };
    let nan = Colormap::Grey.invalid_colour();
    let picture = img.map(|&x| {
        if x.is_finite() {
            let g = ((f64::from(x) - f64::from(lo)) / span * 255.0).clamp(0.0, 255.0).round() as u8;
            [g, g, g]
        } else {
            nan
        }
    });
    let legend: &[([u8; 3], &str)] = if invalid > 0 { &[(nan, "no data")] } else { &[] };
    render_captioned(&picture, title, legend)
}

/// [`render_grey`] written as a PNG (atomically).
pub fn write_grey_preview(path: &Path, img: &Image<f32>, title: &str) -> Result<(), IoError> {
    write_rgb(path, &render_grey(img, title))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ramp(w: usize, h: usize) -> Image<f32> {
        Image::from_fn(w, h, |x, y| if x < 8 && y < 8 { f32::NAN } else { x as f32 / (w - 1) as f32 * 50.0 - 10.0 })
    }

    /// The bar geometry `render_preview` used for `map` and `opts`.
    fn bar_of(map: &Image<f32>, opts: &PreviewOptions) -> (Placed, BarGeometry) {
        let r = resolve_range(map, opts);
        let (w, h) = map.size();
        let s = font_scale(w, h);
        let bar = colour_bar(opts, &r, s);
        let p = layout(w, h, title_line(opts).as_deref(), opts.caption.as_deref(), &bar, s);
        let g = bar.geometry(p.panel_x, p.map_y, p.body_h);
        (p, g)
    }

    fn count(img: &Image<[u8; 3]>, xs: std::ops::Range<usize>, ys: std::ops::Range<usize>, c: [u8; 3]) -> usize {
        ys.flat_map(|y| xs.clone().map(move |x| (x, y))).filter(|&(x, y)| img.get(x, y) == Some(&c)).count()
    }

    fn dist(a: [u8; 3], b: [u8; 3]) -> u32 {
        a.iter().zip(b).map(|(&x, y)| u32::from(x.abs_diff(y))).sum()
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
        assert_eq!(significant(0.512), "0.512");
        assert_eq!(significant(12.34), "12.3");
        assert_eq!(significant(1471.2), "1471");
        assert_eq!(format_extreme(1471.2, Some(0), false), "1471");
        assert_eq!(format_extreme(2e9, Some(0), false), "2.00e9");
    }

    #[test]
    fn nan_colour_is_outside_every_colour_map() {
        for cm in [Colormap::Turbo, Colormap::Viridis, Colormap::Grey] {
            let nan = cm.invalid_colour();
            let closest = (0..=1000).map(|i| dist(nan, cm.colour(i as f32 / 1000.0))).min().unwrap();
            assert!(closest >= 60, "{cm:?}: no-data colour {nan:?} is within {closest} of the map");
        }
        // Not black (turbo's minimum is nearly black, the old no-data colour).
        assert!(dist(Colormap::Turbo.invalid_colour(), [0; 3]) > 300);
    }

    #[test]
    fn preview_maps_values_marks_nan_and_draws_bar() {
        let map = ramp(120, 60);
        let opts = PreviewOptions { range: Some((-10.0, 40.0)), unit: "mm".into(), ..Default::default() };
        let img = render_preview(&map, &opts);
        let (p, g) = bar_of(&map, &opts);
        let (mx, my) = (p.map_x, p.map_y);
        assert_eq!(img[(mx + 2, my + 2)], Colormap::Turbo.invalid_colour());
        assert_eq!(img[(mx + 119, my + 30)], Colormap::Turbo.colour(1.0));
        let t = ((map[(20, 30)] + 10.0) / 50.0 * 255.0).round() / 255.0;
        assert_eq!(img[(mx + 20, my + 30)], Colormap::Turbo.colour(t));
        // The bar's top is the max colour and its bottom the min colour.
        let cx = g.bar_x + g.bar_w / 2;
        assert_eq!(img[(cx, g.bar_top)], Colormap::Turbo.colour(1.0));
        assert_eq!(img[(cx, g.bar_bot)], Colormap::Turbo.colour(0.0));
        // The map has NaN: the no-data swatch is in the panel, in the no-data colour.
        let sy = g.swatch_y.expect("a no-data swatch");
        assert_eq!(img[(cx, sy + 3)], Colormap::Turbo.invalid_colour());
        let nan_in_panel = count(&img, p.panel_x..img.width(), 0..img.height(), Colormap::Turbo.invalid_colour());
        assert!(nan_in_panel >= 20, "{nan_in_panel}");
        // Labels are inked to the right of the bar.
        assert!(count(&img, g.label_x..img.width(), 0..img.height(), INK) > 100);
        // No value lies outside -10..40: no clipped-end triangles.
        assert_eq!((g.tri_top, g.tri_bot), (None, None));
    }

    #[test]
    fn no_swatch_without_nan() {
        let map = Image::from_fn(50, 40, |x, _| x as f32);
        let (p, g) = bar_of(&map, &PreviewOptions::default());
        assert_eq!(g.swatch_y, None);
        let img = render_preview(&map, &PreviewOptions::default());
        assert_eq!(count(&img, 0..img.width(), 0..img.height(), Colormap::Turbo.invalid_colour()), 0);
        assert!(p.canvas_w == img.width() && p.canvas_h == img.height());
    }

    #[test]
    fn full_range_unless_outliers_dominate_an_end() {
        // Uniform data: the full range, nothing clipped.
        let uniform = Image::from_fn(100, 10, |x, y| (x + 100 * y) as f32 / 10.0);
        let r = resolve_range(&uniform, &PreviewOptions::default());
        assert_eq!((r.lo, r.hi, r.below, r.above), (0.0, 99.9, None, None));
        // The SLMaster case: a wall at 694..777 mm and a few points out to 611 and 1471 mm.
        let mut v: Vec<f32> = (0..10_000).map(|i| 694.0 + 83.0 * (i as f32 / 9999.0)).collect();
        for (k, x) in v.iter_mut().take(50).enumerate() {
            *x = 611.0 + k as f32;
        }
        for (k, x) in v.iter_mut().rev().take(50).enumerate() {
            *x = 1471.0 - 10.0 * k as f32;
        }
        let map = Image::from_vec(100, 100, v).unwrap();
        let r = resolve_range(&map, &PreviewOptions::default());
        assert!(r.lo > 690.0 && r.hi < 780.0, "{r:?}");
        assert_eq!((r.below, r.above), (Some(611.0), Some(1471.0)));
        // One long tail: the other end is the data's minimum, unmarked.
        let mut v: Vec<f32> = (0..1000).map(|i| i as f32 / 10.0).collect();
        v[999] = 1e6;
        let r = resolve_range(&Image::from_vec(1000, 1, v).unwrap(), &PreviewOptions::default());
        assert_eq!((r.lo, r.below, r.above), (0.0, None, Some(1e6)));
    }

    #[test]
    fn clipped_ends_get_triangles_and_the_true_extremes() {
        let mut map = Image::from_fn(200, 150, |x, y| (x + y) as f32 / 3.5 + 611.0);
        map[(5, 5)] = 1471.0;
        map[(6, 5)] = -5.0;
        let opts = PreviewOptions { range: Some((620.0, 700.0)), unit: "mm".into(), ..Default::default() };
        let (_, g) = bar_of(&map, &opts);
        let img = render_preview(&map, &opts);
        let (top, bot) = (g.tri_top.expect("top triangle"), g.tri_bot.expect("bottom triangle"));
        let cx = g.bar_x + g.bar_w / 2;
        // The triangles lie beyond the bar's ends, filled with the end colours.
        assert!(top + g.tri_h <= g.bar_top && bot > g.bar_bot);
        let (max_c, min_c) = (Colormap::Turbo.colour(1.0), Colormap::Turbo.colour(0.0));
        assert!(count(&img, g.bar_x..g.bar_x + g.bar_w, top..top + g.tri_h, max_c) > 3);
        assert!(count(&img, g.bar_x..g.bar_x + g.bar_w, bot..bot + g.tri_h, min_c) > 3);
        // The apex is narrower than the base.
        let row_width = |y: usize| (g.bar_x..g.bar_x + g.bar_w).filter(|&x| img[(x, y)] != WHITE).count();
        assert!(row_width(top) < row_width(top + g.tri_h - 1) && row_width(bot + g.tri_h - 1) < row_width(bot));
        assert_ne!(img[(cx, top + g.tri_h / 2)], WHITE);
        // The extremes are printed beside them.
        let bar = colour_bar(&opts, &resolve_range(&map, &opts), 1);
        assert_eq!(bar.above.as_deref(), Some("max 1471 mm"));
        assert_eq!(bar.below.as_deref(), Some("min -5 mm"));
        assert!(count(&img, g.label_x..img.width(), top..top + g.tri_h, INK) > 20);
        assert!(count(&img, g.label_x..img.width(), bot..bot + g.tri_h, INK) > 20);
        // Inside the fixed range only: no triangles.
        let inside = PreviewOptions { range: Some((-10.0, 2000.0)), ..opts };
        assert_eq!(bar_of(&map, &inside).1.tri_top, None);
    }

    #[test]
    fn wider_tails_keep_a_large_outlier_share_out_of_the_range() {
        // σ-like: 97 % of the pixels near 8 µm, 3 % of edge pixels at 200..800 µm.
        let v: Vec<f32> = (0..10_000)
            .map(|i| if i % 100 < 3 { 200.0 + (i % 7) as f32 * 100.0 } else { 7.5 + (i % 17) as f32 / 10.0 })
            .collect();
        let map = Image::from_vec(100, 100, v).unwrap();
        let default = resolve_range(&map, &PreviewOptions { scale: Scale::Log, ..Default::default() });
        assert!(default.hi > 100.0, "the 99th percentile is an edge pixel: {default:?}");
        let sigma = PreviewOptions { scale: Scale::Log, tail_percent: Some(5.0), ..Default::default() };
        let r = resolve_range(&map, &sigma);
        assert!(r.hi < 10.0 && r.lo >= 7.5, "{r:?}");
        assert_eq!(r.above, Some(800.0));
        // Nonsense tails fall back to 1 %.
        assert_eq!(
            resolve_range(&map, &PreviewOptions { tail_percent: Some(f32::NAN), ..Default::default() }).hi,
            resolve_range(&map, &PreviewOptions::default()).hi
        );
        assert_eq!(percentiles(&mut [1.0, 2.0, 3.0], 0.5), Some((2.0, 2.0)));
    }

    #[test]
    fn log_scale_spreads_sigma_over_decades() {
        // σ: most pixels 1..10 µm, edges at 5000 µm, one zero.
        let mut map = Image::from_fn(100, 100, |x, _| 1.0 + 9.0 * x as f32 / 99.0);
        for y in 0..50 {
            map[(0, y)] = 5000.0;
        }
        map[(50, 50)] = 0.0;
        let opts = PreviewOptions { scale: Scale::Log, ..Default::default() };
        let r = resolve_range(&map, &opts);
        assert!(r.log && r.lo == 1.0 && (9.9..10.1).contains(&r.hi), "{r:?}");
        assert_eq!((r.below, r.above), (Some(0.0), Some(5000.0)));
        assert!((r.t((r.lo * r.hi).sqrt()) - 0.5).abs() < 1e-3);
        // Half the pixels fall in the upper half of the colours on a linear scale of 1..10,
        // while on the log scale 3.16 is the middle.
        assert!((r.t(3.162) - 0.5).abs() < 0.01);
        let bar = colour_bar(&opts, &r, 1);
        assert_eq!(bar.ticks[1], "3.16");
        // A log scale with a non-positive fixed range is linear.
        let lin = resolve_range(&map, &PreviewOptions { range: Some((0.0, 10.0)), ..opts.clone() });
        assert!(!lin.log);
        // Nothing positive: linear, no panic.
        assert!(!resolve_range(&Image::new(4, 4, -1.0), &opts).log);
    }

    #[test]
    fn title_carries_the_unit_and_a_note_goes_below() {
        let map = Image::new(60, 40, 1.0f32);
        let opts = PreviewOptions {
            title: Some("depth z".into()),
            unit: "mm".into(),
            caption: Some("distance along the camera axis; grey: not measured by any pixel of the camera".into()),
            ..Default::default()
        };
        assert_eq!(title_line(&opts).as_deref(), Some("depth z (mm)"));
        let named = PreviewOptions { title: Some("depth (mm)".into()), ..opts.clone() };
        assert_eq!(title_line(&named).as_deref(), Some("depth (mm)"));
        let img = render_preview(&map, &opts);
        let (p, _) = bar_of(&map, &opts);
        // The title row above the map and the note rows below it are inked.
        assert!(count(&img, 0..img.width(), 0..p.map_y.saturating_sub(2), INK) > 50);
        assert!(p.lines.len() >= 2, "{:?}", p.lines);
        assert!(count(&img, 0..img.width(), p.caption_y..img.height(), INK) > 100);
        let plain = render_preview(&map, &PreviewOptions::default());
        assert!(img.height() > plain.height() + 20);
        assert_eq!(count(&plain, 0..plain.width(), 0..4, INK), 0);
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
        // Empty and all-NaN maps render without panicking.
        let _ = render_preview(&Image::new(0, 0, 0.0f32), &PreviewOptions::default());
        let nan = render_preview(&Image::new(5, 5, f32::NAN), &PreviewOptions::default());
        assert_eq!(nan[(5, 5)], Colormap::Turbo.invalid_colour());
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
        let e = write_label_png_with_legend(&lp, &Image::new(2, 2, 9u8), &STATUS_PALETTE, &status_legend(), "s")
            .unwrap_err()
            .to_string();
        assert!(e.contains("label 9 at (0, 0) has no colour"), "{e}");
    }

    #[test]
    fn label_maps_get_a_legend_with_every_name() {
        // Three of the seven status codes present.
        let labels = Image::from_fn(88, 60, |x, _| [0u8, 0, 1, 3][x % 4]);
        let path = Path::new("status_preview.png");
        let legend = status_legend();
        let img = render_labels(path, &labels, &STATUS_PALETTE, &legend, "decode status").unwrap();
        let s = font_scale(88, 60);
        let panel = label_legend(&labels, &STATUS_PALETTE, &legend, s);
        assert_eq!(panel.rows[0].1, "valid 50 %");
        assert_eq!(panel.rows[3].1, "saturated 25 %");
        assert_eq!(panel.rows[6].1, "unwrap failed 0 %");
        let p = layout(88, 60, Some("decode status"), None, &panel, s);
        assert_eq!(img.size(), (p.canvas_w, p.canvas_h));
        // Every colour has a swatch in the legend area (right of the map), 0 % entries too.
        for (k, &(c, _)) in legend.iter().enumerate() {
            let y = panel.row_y(p.map_y, k);
            let n = count(&img, p.panel_x..p.panel_x + 8 * s, y..y + 8 * s, c);
            assert!(n >= 36 * s * s, "swatch of {c:?}: {n} pixels");
        }
        // Names and shares are inked beside the swatches.
        assert!(count(&img, p.panel_x + 8 * s..img.width(), p.map_y..p.map_y + panel.min_height(), INK) > 300);
        assert_eq!(share(0.5), "50 %");
        assert_eq!(share(0.0123), "1.2 %");
        assert_eq!(share(0.000_01), "<0.1 %");
        assert_eq!(share(0.0), "0 %");
        // The map itself keeps the label colours.
        assert_eq!(img[(p.map_x + 3, p.map_y + 3)], STATUS_PALETTE[3]);
        assert_eq!(STATUS_NAMES.len(), STATUS_PALETTE.len());
        for (name, st) in STATUS_NAMES.iter().zip(crate::codec::Status::ALL) {
            assert!(name.replace(' ', "_").starts_with(st.name()), "{name} is not {}", st.name());
        }
    }

    #[test]
    fn captioned_and_grey_pictures() {
        let pic = Image::new(40, 30, [10u8, 200, 10]);
        let img =
            render_captioned(&pic, "detected corners", &[([0, 255, 0], "detected"), ([255, 0, 0], "reprojected")]);
        assert!(img.width() > 40 + 60 && img.height() > 30 + 8);
        assert!(count(&img, 0..img.width(), 0..8, INK) > 20);
        assert!(count(&img, 48..img.width(), 0..img.height(), [255, 0, 0]) >= 36);
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("view.png");
        let rgb: Vec<u8> = pic.as_slice().iter().flatten().copied().collect();
        write_captioned_png(&p, 40, 30, &rgb, "t", &[]).unwrap();
        let e = write_captioned_png(&p, 41, 30, &rgb, "t", &[]).unwrap_err().to_string();
        assert!(e.contains("RGB buffer holds 3600 bytes, 41x30 needs 3690"), "{e}");

        let mut grey = Image::from_fn(50, 40, |x, _| x as f32);
        grey[(0, 0)] = f32::NAN;
        let g = render_grey(&grey, "integral image at 228 m");
        let nan = Colormap::Grey.invalid_colour();
        // The NaN pixel and the legend swatch.
        assert!(count(&g, 0..g.width(), 0..g.height(), nan) > 1 + 36);
        assert!(count(&g, 0..g.width(), 0..8, INK) > 20);
        let no_nan = render_grey(&Image::from_fn(50, 40, |x, _| x as f32), "x");
        assert_eq!(count(&no_nan, 0..no_nan.width(), 0..no_nan.height(), nan), 0);
    }

    #[test]
    fn grey_map_is_monotone_and_viridis_differs() {
        let g: Vec<u8> = (0..=10).map(|i| Colormap::Grey.colour(i as f32 / 10.0)[0]).collect();
        assert!(g.windows(2).all(|w| w[0] < w[1]) && g[0] == 0 && g[10] == 255);
        assert_ne!(Colormap::Viridis.colour(0.3), Colormap::Turbo.colour(0.3));
        assert_ne!(Colormap::Grey.invalid_colour(), Colormap::Grey.colour(0.0));
    }

    #[test]
    fn extreme_values_render_with_finite_labels() {
        for (v, scale) in [
            (vec![f32::MAX; 4], Scale::Linear),
            (vec![f32::MIN; 4], Scale::Linear),
            (vec![f32::MIN, f32::MAX, 0.0, 1.0], Scale::Linear),
            (vec![f32::MAX; 4], Scale::Log),
            (vec![f32::MIN_POSITIVE, f32::MAX, 1e-45, 1.0], Scale::Log),
        ] {
            let map = Image::from_vec(2, 2, v).unwrap();
            let opts = PreviewOptions { scale, ..Default::default() };
            let r = resolve_range(&map, &opts);
            assert!(r.lo.is_finite() && r.hi.is_finite() && r.lo < r.hi, "{r:?}");
            let bar = colour_bar(&opts, &r, 1);
            assert!(bar.ticks.iter().all(|t| !t.contains("inf") && !t.contains("NaN")), "{:?}", bar.ticks);
            let _ = render_preview(&map, &opts);
        }
    }

    #[test]
    fn wrap_breaks_at_spaces() {
        assert_eq!(wrap("aa bb cc", 6 * 5, 1), ["aa bb cc"]);
        let lines = wrap("one two three four five six seven", 6 * 10, 1);
        assert!(lines.len() >= 3 && lines.iter().all(|l| l.chars().count() <= 10), "{lines:?}");
        assert!(wrap("", 100, 1).is_empty());
    }
}
