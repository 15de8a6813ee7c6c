//! Marker-controlled watershed segmentation of a grey image.
//!
//! 1. The image is smoothed by a Gaussian of `smooth_sigma_px` and its
//!    gradient magnitude `g` taken with a Sobel operator scaled to grey
//!    levels per pixel (`/8`).
//! 2. Markers (the marker rule): the h-minima transform fills every basin of
//!    `g` shallower than `h = h_fraction·(max g − min g)` (reconstruction by
//!    erosion of `g + h` over `g`); the regional minima of the filled
//!    gradient (8-connected plateaus with no lower neighbour) of at least
//!    `min_area_px` pixels are the markers. If none is that large the
//!    largest one is kept; beyond `max_segments` only the largest are kept.
//! 3. A priority flood (Meyer) grows the markers: a min-heap of pixels keyed
//!    by gradient, ties first-in first-out, each popped pixel labels its
//!    unlabelled 4-neighbours with its own label.
//!
//! Every pixel gets a label in `1..=count` (no watershed lines); the label
//! `0` never appears in the output.

use std::cmp::Reverse;
use std::collections::{BinaryHeap, VecDeque};

use super::{IntegralError, Rect};
use crate::image::Image;

/// Options of [`segment`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WatershedOptions {
    /// Gaussian smoothing before the gradient, px (0: none; default 1).
    pub smooth_sigma_px: f64,
    /// Depth of the basins kept, as a fraction of the gradient's range (default 0.1).
    pub h_fraction: f64,
    /// Smallest marker, px (default 16).
    pub min_area_px: usize,
    /// Most segments (default 256).
    pub max_segments: usize,
}

impl Default for WatershedOptions {
    fn default() -> Self {
        Self { smooth_sigma_px: 1.0, h_fraction: 0.1, min_area_px: 16, max_segments: 256 }
    }
}

/// A labelling of an image into segments.
#[derive(Debug, Clone, PartialEq)]
pub struct Segmentation {
    /// Label of each pixel, `1..=count` (every pixel labelled).
    pub labels: Image<u32>,
    /// Number of segments.
    pub count: usize,
    /// Pixels per segment; `areas[l − 1]` for label `l`.
    pub areas: Vec<usize>,
    /// Bounding box per segment; `bboxes[l − 1]` for label `l`.
    pub bboxes: Vec<Rect>,
}

/// Segments `image` by a marker-controlled watershed of its gradient.
///
/// # Errors
/// An empty image, a non-finite pixel, or options out of their domain
/// (negative or non-finite sigma, a kernel of more taps than
/// [`Limit::KernelTaps`](crate::limits::Limit::KernelTaps), `h_fraction`
/// outside `[0, 1]`, zero `max_segments`).
pub fn segment(image: &Image<f32>, opts: &WatershedOptions) -> Result<Segmentation, IntegralError> {
    let (w, h) = image.size();
    let param = |field, value: String, expected| IntegralError::Parameter { field, value, expected };
    if w == 0 || h == 0 {
        return Err(param("image", format!("{w}x{h}"), "a non-empty image"));
    }
    if let Some(i) = image.as_slice().iter().position(|v| !v.is_finite()) {
        return Err(param("image", format!("non-finite pixel at ({}, {})", i % w, i / w), "finite grey values"));
    }
    if !(opts.smooth_sigma_px.is_finite() && opts.smooth_sigma_px >= 0.0) {
        return Err(param("smooth_sigma_px", opts.smooth_sigma_px.to_string(), "a finite sigma ≥ 0"));
    }
    // The Gaussian's 2·⌈3σ⌉ + 1 taps, checked before the kernel is built.
    crate::limits::check_span("smooth_sigma_px", kernel_taps(opts.smooth_sigma_px), crate::limits::Limit::KernelTaps)?;
    if !(0.0..=1.0).contains(&opts.h_fraction) {
        return Err(param("h_fraction", opts.h_fraction.to_string(), "a fraction in [0, 1]"));
    }
    if opts.max_segments == 0 {
        return Err(param("max_segments", "0".into(), "at least 1"));
    }
    let smooth = gaussian(image, opts.smooth_sigma_px);
    let g = sobel_magnitude(&smooth, w, h);
    let (gmin, gmax) = g.iter().fold((f32::INFINITY, f32::NEG_INFINITY), |(a, b), &v| (a.min(v), b.max(v)));
    let hval = (opts.h_fraction as f32) * (gmax - gmin);
    let filled = fill_h_minima(&g, w, h, hval);
    let mut markers = regional_minima(&filled, w, h);
    markers.sort_by_key(|m| Reverse(m.len()));
    let keep = markers.iter().filter(|m| m.len() >= opts.min_area_px).count().max(1).min(opts.max_segments);
    markers.truncate(keep);

    let mut labels = vec![0u32; w * h];
    let mut heap = BinaryHeap::new();
    let mut seq = 0u64;
    for (i, m) in markers.iter().enumerate() {
        for &p in m {
            labels[p] = i as u32 + 1;
        }
    }
    for m in &markers {
        for &p in m {
            heap.push(Reverse((g[p].to_bits(), seq, p)));
            seq += 1;
        }
    }
    while let Some(Reverse((_, _, p))) = heap.pop() {
        let l = labels[p];
        let (x, y) = (p % w, p / w);
        let mut visit = |q: usize| {
            if labels[q] == 0 {
                labels[q] = l;
                heap.push(Reverse((g[q].to_bits(), seq, q)));
                seq += 1;
            }
        };
        if x > 0 {
            visit(p - 1);
        }
        if x + 1 < w {
            visit(p + 1);
        }
        if y > 0 {
            visit(p - w);
        }
        if y + 1 < h {
            visit(p + w);
        }
    }
    let count = markers.len();
    let mut areas = vec![0usize; count];
    let mut ext = vec![(usize::MAX, usize::MAX, 0usize, 0usize); count];
    for (p, &l) in labels.iter().enumerate() {
        let i = l as usize - 1;
        areas[i] += 1;
        let (x, y) = (p % w, p / w);
        let e = &mut ext[i];
        *e = (e.0.min(x), e.1.min(y), e.2.max(x), e.3.max(y));
    }
    let bboxes = ext.iter().map(|&(x0, y0, x1, y1)| Rect::new(x0, y0, x1 - x0 + 1, y1 - y0 + 1)).collect();
    let labels =
        Image::from_vec(w, h, labels).map_err(|_| param("image", format!("{w}x{h}"), "a consistent label buffer"))?;
    Ok(Segmentation { labels, count, areas, bboxes })
}

/// Taps of the Gaussian kernel of `sigma` px: `2·⌈3σ⌉ + 1` (1 for no smoothing).
#[must_use]
pub fn kernel_taps(sigma: f64) -> f64 {
    if sigma > 0.0 {
        2.0 * (3.0 * sigma).ceil() + 1.0
    } else {
        1.0
    }
}

/// Separable Gaussian blur, edges clamped; `sigma = 0` copies.
fn gaussian(image: &Image<f32>, sigma: f64) -> Vec<f32> {
    let (w, h) = image.size();
    let src = image.as_slice();
    if sigma <= 0.0 {
        return src.to_vec();
    }
    let r = (3.0 * sigma).ceil() as isize;
    let k: Vec<f32> = (-r..=r).map(|i| (-(i * i) as f64 / (2.0 * sigma * sigma)).exp() as f32).collect();
    let s: f32 = k.iter().sum();
    let k: Vec<f32> = k.iter().map(|v| v / s).collect();
    let clamp = |v: isize, n: usize| v.clamp(0, n as isize - 1) as usize;
    let mut tmp = vec![0.0f32; w * h];
    for y in 0..h {
        for x in 0..w {
            tmp[y * w + x] =
                k.iter().enumerate().map(|(j, kv)| kv * src[y * w + clamp(x as isize + j as isize - r, w)]).sum();
        }
    }
    let mut out = vec![0.0f32; w * h];
    for y in 0..h {
        for x in 0..w {
            out[y * w + x] =
                k.iter().enumerate().map(|(j, kv)| kv * tmp[clamp(y as isize + j as isize - r, h) * w + x]).sum();
        }
    }
    out
}

/// Sobel gradient magnitude (scaled by 1/8: grey levels per pixel), edges clamped.
fn sobel_magnitude(src: &[f32], w: usize, h: usize) -> Vec<f32> {
    let at = |x: isize, y: isize| src[(y.clamp(0, h as isize - 1) as usize) * w + x.clamp(0, w as isize - 1) as usize];
    let mut g = vec![0.0f32; w * h];
    for y in 0..h as isize {
        for x in 0..w as isize {
            let gx = (at(x + 1, y - 1) + 2.0 * at(x + 1, y) + at(x + 1, y + 1))
                - (at(x - 1, y - 1) + 2.0 * at(x - 1, y) + at(x - 1, y + 1));
            let gy = (at(x - 1, y + 1) + 2.0 * at(x, y + 1) + at(x + 1, y + 1))
                - (at(x - 1, y - 1) + 2.0 * at(x, y - 1) + at(x + 1, y - 1));
            g[y as usize * w + x as usize] = gx.hypot(gy) / 8.0;
        }
    }
    g
}

/// 8-neighbours of pixel `p`.
fn neighbours8(p: usize, w: usize, h: usize) -> impl Iterator<Item = usize> {
    let (x, y) = ((p % w) as isize, (p / w) as isize);
    (-1isize..=1).flat_map(move |dy| (-1isize..=1).map(move |dx| (dx, dy))).filter_map(move |(dx, dy)| {
        let (nx, ny) = (x + dx, y + dy);
        ((dx, dy) != (0, 0) && nx >= 0 && ny >= 0 && nx < w as isize && ny < h as isize)
            .then(|| ny as usize * w + nx as usize)
    })
}

/// h-minima filling: reconstruction by erosion of `g + h` over `g`,
/// `r(p) = min over paths q→p of max(g(q) + h, max g along the path)`, by a
/// priority flood.
fn fill_h_minima(g: &[f32], w: usize, h: usize, hval: f32) -> Vec<f32> {
    let mut r: Vec<f32> = g.iter().map(|v| v + hval).collect();
    let mut done = vec![false; w * h];
    let mut heap: BinaryHeap<Reverse<(u32, usize)>> = (0..w * h).map(|p| Reverse((r[p].to_bits(), p))).collect();
    while let Some(Reverse((bits, p))) = heap.pop() {
        if done[p] || bits != r[p].to_bits() {
            continue;
        }
        done[p] = true;
        for q in neighbours8(p, w, h) {
            let cand = r[p].max(g[q]);
            if !done[q] && cand < r[q] {
                r[q] = cand;
                heap.push(Reverse((cand.to_bits(), q)));
            }
        }
    }
    r
}

/// Regional minima: 8-connected plateaus of equal value with no lower neighbour.
fn regional_minima(f: &[f32], w: usize, h: usize) -> Vec<Vec<usize>> {
    let mut seen = vec![false; w * h];
    let mut out = Vec::new();
    let mut queue = VecDeque::new();
    for start in 0..w * h {
        if seen[start] {
            continue;
        }
        let v = f[start];
        let mut plateau = vec![start];
        let mut minimum = true;
        seen[start] = true;
        queue.push_back(start);
        while let Some(p) = queue.pop_front() {
            for q in neighbours8(p, w, h) {
                if f[q] < v {
                    minimum = false;
                } else if f[q] == v && !seen[q] {
                    seen[q] = true;
                    plateau.push(q);
                    queue.push_back(q);
                }
            }
        }
        if minimum {
            out.push(plateau);
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};

    fn three_rects(noise: f32) -> Image<f32> {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        Image::from_fn(60, 40, |x, y| {
            let v = if x < 20 {
                0.2
            } else if y < 20 {
                0.5
            } else {
                0.8
            };
            v + noise * (rng.gen::<f32>() - 0.5) * 3.46
        })
    }

    fn truth(x: usize, y: usize) -> usize {
        if x < 20 {
            0
        } else if y < 20 {
            1
        } else {
            2
        }
    }

    fn check(seg: &Segmentation) {
        assert_eq!(seg.count, 3, "areas {:?}", seg.areas);
        // Away from the edges (3 px), each rectangle has one label and the three differ.
        let mut label_of = [None; 3];
        for y in 0..40 {
            for x in 0..60 {
                let near = (x as isize - 20).abs() <= 3 || ((y as isize - 20).abs() <= 3 && x >= 17);
                if near {
                    continue;
                }
                let l = *seg.labels.get(x, y).unwrap();
                let t = truth(x, y);
                assert_eq!(*label_of[t].get_or_insert(l), l, "pixel ({x}, {y})");
            }
        }
        let mut ls: Vec<u32> = label_of.iter().map(|l| l.unwrap()).collect();
        ls.sort_unstable();
        ls.dedup();
        assert_eq!(ls.len(), 3);
        assert_eq!(seg.areas.iter().sum::<usize>(), 60 * 40);
        assert!(seg.labels.as_slice().iter().all(|&l| l >= 1 && l as usize <= seg.count));
        for (i, b) in seg.bboxes.iter().enumerate() {
            assert!(b.fits(60, 40));
            assert!(b.width * b.height >= seg.areas[i]);
        }
    }

    #[test]
    fn three_flat_rectangles_make_three_segments() {
        check(&segment(&three_rects(0.0), &WatershedOptions::default()).unwrap());
    }

    #[test]
    fn noise_does_not_split_the_rectangles() {
        check(&segment(&three_rects(0.03), &WatershedOptions::default()).unwrap());
    }

    #[test]
    fn segment_counts_are_capped_and_bad_input_refused() {
        let seg =
            segment(&three_rects(0.0), &WatershedOptions { max_segments: 2, ..WatershedOptions::default() }).unwrap();
        assert_eq!(seg.count, 2);
        let mut img = three_rects(0.0);
        *img.get_mut(3, 3).unwrap() = f32::NAN;
        assert!(segment(&img, &WatershedOptions::default()).unwrap_err().to_string().contains("(3, 3)"));
        let bad = WatershedOptions { h_fraction: 2.0, ..WatershedOptions::default() };
        assert!(segment(&three_rects(0.0), &bad).unwrap_err().to_string().contains("h_fraction"));
    }

    #[test]
    fn a_huge_or_nan_sigma_is_refused_before_the_kernel_is_built() {
        let t = std::time::Instant::now();
        let huge = WatershedOptions { smooth_sigma_px: 1e9, ..WatershedOptions::default() };
        let e = segment(&three_rects(0.0), &huge).unwrap_err().to_string();
        assert!(e.contains("smooth_sigma_px: 6000000001 taps is over the limit") && e.contains("kernel_taps"), "{e}");
        assert!(t.elapsed().as_secs_f64() < 1.0);
        for s in [f64::NAN, -1.0, f64::INFINITY] {
            let bad = WatershedOptions { smooth_sigma_px: s, ..WatershedOptions::default() };
            assert!(segment(&three_rects(0.0), &bad).unwrap_err().to_string().contains("smooth_sigma_px"), "{s}");
        }
        assert_eq!(kernel_taps(1.0), 7.0);
        assert_eq!(kernel_taps(0.0), 1.0);
    }
}
