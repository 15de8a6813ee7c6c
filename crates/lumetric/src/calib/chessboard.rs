//! Chessboard detection: sub-pixel inner corners in a documented order.
//!
//! Detection runs the `calib-targets` chessboard detector (ChESS corners,
//! topological grid labelling, the saddle-point refiner for sub-pixel
//! positions, a three-configuration sweep). Its positions use the lumetric
//! convention already: pixel centres at integer coordinates (as OpenCV).
//! Every corner of the ordered grid is then refined by fitting a blurred
//! two-edge model in a window of half a square
//! ([`refine_grid`](super::subpix::refine_grid)): on the kamino410 captures
//! this lowers the camera RMS reprojection error from 0.308 to 0.287 px
//! (OpenCV's `findChessboardCornersSB`: 0.295 px), on the virtual rig's ten
//! calibration poses the corner error against the truth from 0.043 to
//! 0.0066 px RMS.
//!
//! # Corner order
//!
//! `inner = (cols, rows)` counts inner corners (OpenCV's `patternSize`, e.g.
//! `(9, 7)`). The result is row-major, `cols * rows` points, index
//! `r * cols + c`:
//!
//! - the **column** axis (`c = 0..cols`) runs along the board side that has
//!   `cols` inner corners, the **row** axis (`r = 0..rows`) along the other;
//! - the grid is image-handed: turning from the column direction to the row
//!   direction is a clockwise turn in the image (as from image x to image y),
//!   so the order never mirrors the board;
//! - of the orientations that remain (two for a non-square board, 180° apart;
//!   four for a square one) the origin `(r 0, c 0)` is the corner nearest the
//!   image top-left pixel `(0, 0)`.
//!
//! A plain chessboard has no mark telling its 180° orientations apart, so the
//! same physical corner keeps index 0 between views only while the board is
//! not turned by more than about 90° in the image; that is the usual hand-held
//! calibration sequence. OpenCV's order can differ from this one by a cyclic
//! shift or a reversal of the four extreme corners.

use calib_targets::chessboard::ChessboardParams;
use calib_targets::detect::{default_chess_config, detect_chessboard_best, DetectError, ImageRefiner};

use super::subpix::{refine_grid, refine_labelled, EdgeFitConfig};
use crate::frames::Frame;
use crate::image::Image;

/// Why no chessboard could be reported.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum ChessboardError {
    /// The requested pattern has fewer than 2 inner corners along a side.
    #[error("chessboard pattern {cols}x{rows} inner corners is too small, expected at least 2x2")]
    Pattern {
        /// Inner corners per row asked for.
        cols: usize,
        /// Inner corners per column asked for.
        rows: usize,
    },
    /// The image cannot hold a board (empty or too large for the detector).
    #[error("{width}x{height} image cannot be searched for a chessboard: {why}")]
    Image {
        /// Image width.
        width: usize,
        /// Image height.
        height: usize,
        /// What went wrong.
        why: String,
    },
    /// No board was found at all.
    #[error("no chessboard found in the {width}x{height} image, expected {cols}x{rows} inner corners")]
    NotFound {
        /// Image width.
        width: usize,
        /// Image height.
        height: usize,
        /// Inner corners per row expected.
        cols: usize,
        /// Inner corners per column expected.
        rows: usize,
    },
    /// A grid was found, but not the complete `cols` × `rows` one.
    #[error(
        "chessboard in the {width}x{height} image has {found} corners spanning {span_u}x{span_v}, \
         expected {cols}x{rows} = {} inner corners",
        cols * rows
    )]
    WrongCount {
        /// Image width.
        width: usize,
        /// Image height.
        height: usize,
        /// Corners labelled.
        found: usize,
        /// Extent of the labelled grid along its first axis.
        span_u: usize,
        /// Extent of the labelled grid along its second axis.
        span_v: usize,
        /// Inner corners per row expected.
        cols: usize,
        /// Inner corners per column expected.
        rows: usize,
    },
    /// A partial board was asked for, but too little of it was found.
    #[error(
        "chessboard in the {width}x{height} image: {found} corners usable as a part of a {cols}x{rows} board, \
         expected at least {min} spanning 3 rows and 3 columns"
    )]
    TooFewCorners {
        /// Image width.
        width: usize,
        /// Image height.
        height: usize,
        /// Corners labelled (0 when they do not fit the board).
        found: usize,
        /// Corners required.
        min: usize,
        /// Inner corners per row of the board.
        cols: usize,
        /// Inner corners per column of the board.
        rows: usize,
    },
    /// The board is a ChArUco board ([`super::charuco`]), and it was not found.
    #[error(transparent)]
    Charuco(#[from] super::charuco::CharucoError),
}

impl ChessboardError {
    /// True when the board is simply not usable in this image (not found, or
    /// too little or the wrong part of it), rather than the board description
    /// or the image being wrong: a view to skip, e.g. in a stereo pair.
    #[must_use]
    pub fn is_miss(&self) -> bool {
        use super::charuco::CharucoError as C;
        match self {
            Self::NotFound { .. } | Self::WrongCount { .. } | Self::TooFewCorners { .. } => true,
            Self::Charuco(e) => matches!(e, C::NotFound { .. } | C::TooFewCorners { .. }),
            Self::Pattern { .. } | Self::Image { .. } => false,
        }
    }
}

/// The corners of a board seen whole or in part, with their grid labels.
///
/// `labels[i] = [c, r]` is the column and row of `corners[i]` on the board:
/// its object point is `[c·s, r·s]` for square size `s`
/// ([`BoardCorners::object_points`]). A complete board has the `cols · rows`
/// corners of [`detect_chessboard`] in its order, labelled row-major. A part of
/// a board has its labels shifted so that the smallest column and row are 0:
/// a plain chessboard does not say which part of it is seen, and for
/// calibration it need not — each view has its own pose, and a shift (or a
/// turn) of the board's origin is a change of that pose.
#[derive(Debug, Clone, PartialEq)]
pub struct BoardCorners {
    /// Sub-pixel corner positions, pixel centres at integers.
    pub corners: Vec<[f64; 2]>,
    /// Grid label `[c, r]` of each corner.
    pub labels: Vec<[usize; 2]>,
}

impl BoardCorners {
    /// A complete board's corners in [`detect_chessboard`]'s order, labelled row-major.
    #[must_use]
    pub fn complete(corners: Vec<[f64; 2]>, (cols, rows): (usize, usize)) -> Self {
        Self { corners, labels: row_major_labels((cols, rows)) }
    }

    /// The corners' object points `[c·s, r·s]` on the board plane (mm for `square_mm`).
    #[must_use]
    pub fn object_points(&self, square_mm: f64) -> Vec<[f64; 2]> {
        label_object_points(&self.labels, square_mm)
    }

    /// True when every corner of the `inner = (cols, rows)` board is present.
    #[must_use]
    pub fn is_complete(&self, (cols, rows): (usize, usize)) -> bool {
        self.corners.len() == cols * rows
    }
}

/// Detects a chessboard of `inner = (cols, rows)` inner corners in a camera
/// frame; see [`detect_chessboard_u8`]. 16-bit frames are scaled to 8 bits by
/// their largest sample.
pub fn detect_chessboard(frame: &Frame, inner: (usize, usize)) -> Result<Vec<[f64; 2]>, ChessboardError> {
    match frame {
        Frame::U8(img) => detect_chessboard_u8(img, inner),
        Frame::U16(img) => detect_chessboard_u8(&to_u8(img), inner),
    }
}

/// Detects a chessboard of `inner = (cols, rows)` inner corners in an 8-bit
/// grey image.
///
/// Returns the `cols * rows` sub-pixel corners, row-major, in the order the
/// [module documentation](self) defines, pixel centres at integers. A board
/// not found, or found incomplete, is an error naming the image size and the
/// expected count.
pub fn detect_chessboard_u8(img: &Image<u8>, inner: (usize, usize)) -> Result<Vec<[f64; 2]>, ChessboardError> {
    let (width, height) = img.size();
    let (cols, rows) = inner;
    let labelled = detect_labelled(img, inner)?;
    let grid = order_grid(&labelled, inner).ok_or_else(|| {
        let span = |f: fn(&(i64, i64, [f64; 2])) -> i64| {
            let lo = labelled.iter().map(f).min().unwrap_or(0);
            let hi = labelled.iter().map(f).max().unwrap_or(-1);
            usize::try_from(hi - lo + 1).unwrap_or(0)
        };
        ChessboardError::WrongCount {
            width,
            height,
            found: labelled.len(),
            span_u: span(|t| t.0),
            span_v: span(|t| t.1),
            cols,
            rows,
        }
    })?;
    // The saddle point seeds the model fit, which the grid feeds with edge
    // directions and square sizes.
    Ok(refine_grid(img, &grid, inner, &EdgeFitConfig::default()))
}

/// Detects a chessboard of `inner = (cols, rows)` inner corners that may be
/// seen only in part (a board running off the image's edge, to measure the
/// distortion out to the image's corners; OpenCV needs a ChArUco board or
/// `CALIB_CB_LARGER` for this). 16-bit frames as in [`detect_chessboard`].
///
/// A complete board comes back exactly as [`detect_chessboard`] returns it.
/// Otherwise the labelled corners must fit inside the board (in one of the
/// orientations that keep its handedness) and number at least `min_corners`
/// (at least 4), over at least 3 rows and 3 columns. Of the orientations that
/// fit, the one whose label `[0, 0]` lies nearest the image's top-left pixel
/// is used — where that corner is not seen, its position extrapolated by an
/// affine fit of the labels to the corners — the rule of a complete board.
/// See
/// [`BoardCorners`] for the labels.
///
/// # Errors
/// As [`detect_chessboard`], and [`ChessboardError::TooFewCorners`] for a part
/// too small or not fitting the board.
pub fn detect_chessboard_partial(
    frame: &Frame,
    inner: (usize, usize),
    min_corners: usize,
) -> Result<BoardCorners, ChessboardError> {
    let img8;
    let img = match frame {
        Frame::U8(img) => img,
        Frame::U16(img) => {
            img8 = to_u8(img);
            &img8
        }
    };
    let (width, height) = img.size();
    let (cols, rows) = inner;
    let labelled = detect_labelled(img, inner)?;
    if let Some(grid) = order_grid(&labelled, inner) {
        return Ok(BoardCorners::complete(refine_grid(img, &grid, inner, &EdgeFitConfig::default()), inner));
    }
    let min = min_corners.max(4);
    let few = |found| ChessboardError::TooFewCorners { width, height, found, min, cols, rows };
    let part = order_partial(&labelled, inner).ok_or_else(|| few(0))?;
    let distinct = |k: usize| part.labels.iter().map(|l| l[k]).collect::<std::collections::BTreeSet<_>>().len();
    if part.corners.len() < min || distinct(0) < 3 || distinct(1) < 3 {
        return Err(few(part.corners.len()));
    }
    let corners = refine_labelled(img, &part.corners, &part.labels, &EdgeFitConfig::default());
    Ok(BoardCorners { corners, labels: part.labels })
}

/// The object points `[c·s, r·s]` of grid labels `[c, r]` for square size `s = square_mm`.
#[must_use]
pub fn label_object_points(labels: &[[usize; 2]], square_mm: f64) -> Vec<[f64; 2]> {
    labels.iter().map(|&[c, r]| [c as f64 * square_mm, r as f64 * square_mm]).collect()
}

/// The labels `[c, r]` of a complete `cols` × `rows` grid, row-major.
#[must_use]
pub fn row_major_labels((cols, rows): (usize, usize)) -> Vec<[usize; 2]> {
    (0..rows).flat_map(|r| (0..cols).map(move |c| [c, r])).collect()
}

/// 16-bit samples scaled to 8 bits by their largest value.
pub(crate) fn to_u8(img: &Image<u16>) -> Image<u8> {
    let max = img.as_slice().iter().copied().max().unwrap_or(0).max(1);
    let scale = 255.0 / f32::from(max);
    img.map(|&v| (f32::from(v) * scale).round().clamp(0.0, 255.0) as u8)
}

/// The smallest image side searched for a board, px.
pub const MIN_SIDE_PX: usize = 32;

/// The calib-targets detection: labelled corners `(u, v, position)`.
fn detect_labelled(
    img: &Image<u8>,
    (cols, rows): (usize, usize),
) -> Result<Vec<(i64, i64, [f64; 2])>, ChessboardError> {
    let (width, height) = img.size();
    if cols < 2 || rows < 2 {
        return Err(ChessboardError::Pattern { cols, rows });
    }
    let image_err = |why: String| ChessboardError::Image { width, height, why };
    let w = u32::try_from(width).map_err(|_| image_err("width does not fit u32".into()))?;
    let h = u32::try_from(height).map_err(|_| image_err("height does not fit u32".into()))?;
    if width == 0 || height == 0 {
        return Err(image_err("the image is empty".into()));
    }
    // The ChESS detector reads a ring of radius 5 around each pixel and panics on
    // images narrower than its window; no board of 2x2 inner corners fits below this.
    if width < MIN_SIDE_PX || height < MIN_SIDE_PX {
        return Err(image_err(format!("expected at least {MIN_SIDE_PX} pixels a side")));
    }
    let gray = calib_targets::image::GrayImage::from_raw(w, h, img.as_slice().to_vec())
        .ok_or_else(|| image_err("buffer does not match the size".into()))?;
    let chess_cfg = default_chess_config().with_refiner(ImageRefiner::saddle_point());
    let det = match detect_chessboard_best(&gray, &chess_cfg, &ChessboardParams::sweep_default()) {
        Ok(d) => d,
        Err(DetectError::NoDetection { .. }) => {
            return Err(ChessboardError::NotFound { width, height, cols, rows });
        }
        Err(e) => return Err(image_err(e.to_string())),
    };
    Ok(det
        .corners
        .iter()
        .map(|c| (i64::from(c.grid.u), i64::from(c.grid.v), [f64::from(c.position.x), f64::from(c.position.y)]))
        .collect())
}

/// A map of grid labels `(u, v)` (shifted to start at 0) to `(c, r)`, given
/// the last column and row indices `(ci, ri)` of the grid it lands on.
type GridMap = fn(i64, i64, i64, i64) -> (i64, i64);
/// The four handedness-keeping rotations of a label grid onto `(c, r)`;
/// `true` when the rotation swaps the axes.
const ROTATIONS: [(bool, GridMap); 4] = [
    (false, |u, v, _, _| (u, v)),
    (false, |u, v, ci, ri| (ci - u, ri - v)),
    (true, |u, v, _, ri| (v, ri - u)),
    (true, |u, v, ci, _| (ci - v, u)),
];

/// Labels a part of a `cols` × `rows` board (see [`detect_chessboard_partial`]),
/// or `None` when no orientation fits it or a label repeats.
fn order_partial(labelled: &[(i64, i64, [f64; 2])], (cols, rows): (usize, usize)) -> Option<BoardCorners> {
    let u0 = labelled.iter().map(|t| t.0).min()?;
    let v0 = labelled.iter().map(|t| t.1).min()?;
    let eu = labelled.iter().map(|t| t.0).max()? - u0 + 1;
    let ev = labelled.iter().map(|t| t.1).max()? - v0 + 1;
    let mut best: Option<(f64, BoardCorners)> = None;
    for (swap, map) in ROTATIONS {
        // Extents after the map, and whether they fit the board.
        let (ec, er) = if swap { (ev, eu) } else { (eu, ev) };
        if ec > cols as i64 || er > rows as i64 {
            continue;
        }
        let (ci, ri) = (ec - 1, er - 1);
        let mut seen = std::collections::HashSet::new();
        let mut corners = Vec::with_capacity(labelled.len());
        let mut labels = Vec::with_capacity(labelled.len());
        for &(u, v, p) in labelled {
            let (c, r) = map(u - u0, v - v0, ci, ri);
            if !seen.insert((c, r)) {
                return None;
            }
            corners.push(p);
            labels.push([usize::try_from(c).ok()?, usize::try_from(r).ok()?]);
        }
        let score = origin_distance(&corners, &labels)?;
        if best.as_ref().is_none_or(|(b, _)| score < *b) {
            best = Some((score, BoardCorners { corners, labels }));
        }
    }
    best.map(|(_, b)| b)
}

/// How far label `[0, 0]` of a labelled grid lies from the image's top-left
/// pixel: the translation of the least-squares affine map from labels to
/// corner positions (the corner itself when seen and the grid is
/// undistorted). `None` for a degenerate (collinear) set of labels.
fn origin_distance(corners: &[[f64; 2]], labels: &[[usize; 2]]) -> Option<f64> {
    let mut ata = nalgebra::Matrix3::<f64>::zeros();
    let mut atb = nalgebra::Matrix3x2::<f64>::zeros();
    for (p, l) in corners.iter().zip(labels) {
        let a = nalgebra::Vector3::new(l[0] as f64, l[1] as f64, 1.0);
        ata += a * a.transpose();
        atb += a * nalgebra::RowVector2::new(p[0], p[1]);
    }
    let x = ata.lu().solve(&atb)?;
    Some(x[(2, 0)].hypot(x[(2, 1)]))
}

/// Puts labelled corners `(u, v, position)` (u, v: grid labels with image-handed
/// axes) into the documented row-major order, or `None` unless they form the
/// complete `cols` × `rows` grid with every label once.
fn order_grid(labelled: &[(i64, i64, [f64; 2])], (cols, rows): (usize, usize)) -> Option<Vec<[f64; 2]>> {
    let n = cols * rows;
    if labelled.len() != n {
        return None;
    }
    let u0 = labelled.iter().map(|t| t.0).min()?;
    let v0 = labelled.iter().map(|t| t.1).min()?;
    let eu = usize::try_from(labelled.iter().map(|t| t.0).max()? - u0 + 1).ok()?;
    let ev = usize::try_from(labelled.iter().map(|t| t.1).max()? - v0 + 1).ok()?;
    let (ci, ri) = (cols as i64 - 1, rows as i64 - 1);
    // Rotations keep the handedness, reflections would mirror it.
    let mut best: Option<(f64, Vec<[f64; 2]>)> = None;
    for (swap, map) in ROTATIONS {
        let fits = if swap { (eu, ev) == (rows, cols) } else { (eu, ev) == (cols, rows) };
        if !fits {
            continue;
        }
        let mut grid: Vec<Option<[f64; 2]>> = vec![None; n];
        for &(u, v, p) in labelled {
            let (c, r) = map(u - u0, v - v0, ci, ri);
            let slot = &mut grid[usize::try_from(r * cols as i64 + c).ok()?];
            if slot.replace(p).is_some() {
                return None;
            }
        }
        let grid: Vec<[f64; 2]> = grid.into_iter().collect::<Option<_>>()?;
        let d = grid[0][0].hypot(grid[0][1]);
        if best.as_ref().is_none_or(|(bd, _)| d < *bd) {
            best = Some((d, grid));
        }
    }
    best.map(|(_, g)| g)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Renders a `(cols+1) x (rows+1)`-square board, squares of `sq` px,
    /// rotated by `angle` about the image centre, with 4x4 supersampling.
    fn render(cols: usize, rows: usize, sq: f64, angle: f64, w: usize, h: usize) -> (Image<u8>, Vec<[f64; 2]>) {
        let (cx, cy) = (w as f64 / 2.0, h as f64 / 2.0);
        let (s, c) = angle.sin_cos();
        let bw = (cols + 1) as f64 * sq;
        let bh = (rows + 1) as f64 * sq;
        // board coords (bx, by) from the board's top-left, image = centre + R (b - half)
        let to_img = |bx: f64, by: f64| {
            let (x, y) = (bx - bw / 2.0, by - bh / 2.0);
            [cx + c * x - s * y, cy + s * x + c * y]
        };
        let img = Image::from_fn(w, h, |px, py| {
            let mut acc = 0.0f64;
            for sy in 0..4 {
                for sx in 0..4 {
                    let x = px as f64 + (sx as f64 + 0.5) / 4.0 - 0.5 - cx;
                    let y = py as f64 + (sy as f64 + 0.5) / 4.0 - 0.5 - cy;
                    let bx = c * x + s * y + bw / 2.0;
                    let by = -s * x + c * y + bh / 2.0;
                    let inside = (0.0..bw).contains(&bx) && (0.0..bh).contains(&by);
                    let black = inside && ((bx / sq).floor() as i64 + (by / sq).floor() as i64) % 2 == 0;
                    acc += if black { 20.0 } else { 230.0 };
                }
            }
            (acc / 16.0).round() as u8
        });
        let mut truth = Vec::new();
        for r in 0..rows {
            for cc in 0..cols {
                truth.push(to_img((cc + 1) as f64 * sq, (r + 1) as f64 * sq));
            }
        }
        (img, truth)
    }

    fn max_dev(a: &[[f64; 2]], b: &[[f64; 2]]) -> f64 {
        a.iter().zip(b).map(|(p, q)| (p[0] - q[0]).hypot(p[1] - q[1])).fold(0.0, f64::max)
    }

    #[test]
    fn synthetic_board_subpixel_and_ordered() {
        let (img, truth) = render(9, 7, 28.0, 0.12, 420, 340);
        let got = detect_chessboard_u8(&img, (9, 7)).expect("board");
        assert_eq!(got.len(), 63);
        let d = max_dev(&got, &truth);
        eprintln!("synthetic 9x7 board: max corner deviation {d:.4} px");
        assert!(d < 0.1, "max deviation {d} px");
    }

    #[test]
    fn sixteen_bit_frame_gives_the_same_corners() {
        let (img, _) = render(9, 7, 28.0, 0.3, 420, 340);
        let a = detect_chessboard(&Frame::U8(img.clone()), (9, 7)).expect("8-bit");
        let b = detect_chessboard(&Frame::U16(img.map(|&v| u16::from(v) * 16)), (9, 7)).expect("16-bit");
        assert!(max_dev(&a, &b) < 0.05, "8- and 16-bit corners differ by {}", max_dev(&a, &b));
    }

    #[test]
    fn rotated_quarter_turn_keeps_columns_on_long_side() {
        // Turned by ~90°: the 9-corner side now runs down the image.
        let (img, truth) = render(9, 7, 28.0, 1.45, 360, 400);
        let got = detect_chessboard_u8(&img, (9, 7)).expect("board");
        // Truth order after a quarter turn starts elsewhere; compare as sets
        // and check the documented origin / handedness.
        for t in &truth {
            let near = got.iter().map(|p| (p[0] - t[0]).hypot(p[1] - t[1])).fold(f64::MAX, f64::min);
            assert!(near < 0.15, "corner {t:?} missed by {near}");
        }
        let origin_d = got[0][0].hypot(got[0][1]);
        // of the two handedness-keeping orientations (180° apart) the origin is nearer (0, 0)
        assert!(origin_d <= got[62][0].hypot(got[62][1]), "origin is not the nearer of corners 0 and 62");
        // column step along the 9-side, row step along the 7-side, clockwise turn
        let cdir = [got[1][0] - got[0][0], got[1][1] - got[0][1]];
        let rdir = [got[9][0] - got[0][0], got[9][1] - got[0][1]];
        assert!(cdir[0] * rdir[1] - cdir[1] * rdir[0] > 0.0, "order is mirrored");
    }

    #[test]
    fn wrong_pattern_and_blank_image_are_errors() {
        let (img, _) = render(9, 7, 28.0, 0.1, 420, 340);
        let e = detect_chessboard_u8(&img, (8, 7)).unwrap_err();
        assert!(matches!(e, ChessboardError::WrongCount { found: 63, .. }), "{e}");
        assert!(e.to_string().contains("420x340") && e.to_string().contains("56"), "{e}");
        let blank = Image::new(200, 100, 128u8);
        let e = detect_chessboard_u8(&blank, (9, 7)).unwrap_err();
        assert!(matches!(e, ChessboardError::NotFound { .. }), "{e}");
        assert!(e.to_string().contains("200x100") && e.to_string().contains("9x7"), "{e}");
        assert!(matches!(detect_chessboard_u8(&img, (1, 7)), Err(ChessboardError::Pattern { .. })));
    }

    #[test]
    fn order_grid_rejects_duplicates_and_picks_top_left_origin() {
        let mut pts = Vec::new();
        for v in 0..3 {
            for u in 0..2 {
                pts.push((u, v, [100.0 - 10.0 * u as f64, 50.0 + 10.0 * v as f64]));
            }
        }
        // (cols, rows) = (3, 2): labels span 2x3, so the quarter-turn maps apply.
        let g = order_grid(&pts, (3, 2)).expect("grid");
        assert_eq!(g.len(), 6);
        let d0 = g[0][0].hypot(g[0][1]);
        assert!(g.iter().all(|p| p[0].hypot(p[1]) >= d0));
        pts[1].0 = 0;
        assert!(order_grid(&pts, (3, 2)).is_none());
    }

    /// The truth corner nearest `p` and its `(c, r)` on the 9-column board.
    fn nearest(truth: &[[f64; 2]], p: [f64; 2]) -> (usize, f64) {
        truth.iter().enumerate().map(|(i, t)| (i, (t[0] - p[0]).hypot(t[1] - p[1]))).fold((0, f64::MAX), |a, b| {
            if b.1 < a.1 {
                b
            } else {
                a
            }
        })
    }

    #[test]
    fn partial_board_is_labelled_consistently() {
        let (img, truth) = render(9, 7, 28.0, 0.12, 420, 340);
        // Cut the image through the board's third column and second row.
        let (x0, y0) = (95usize, 70usize);
        let crop = Image::from_fn(420 - x0, 340 - y0, |x, y| img[(x + x0, y + y0)]);
        let shifted: Vec<[f64; 2]> = truth.iter().map(|t| [t[0] - x0 as f64, t[1] - y0 as f64]).collect();
        // The complete-board detector refuses it; the partial one labels what is there.
        assert!(matches!(detect_chessboard_u8(&crop, (9, 7)), Err(ChessboardError::WrongCount { .. })));
        let part = detect_chessboard_partial(&Frame::U8(crop), (9, 7), 12).expect("partial board");
        let inside = shifted.iter().filter(|t| t[0] > 6.0 && t[1] > 6.0).count();
        assert!(part.corners.len() >= inside - 2 && part.corners.len() < 63, "{} of {inside}", part.corners.len());
        // One shift of the labels maps every corner onto its truth.
        let (i0, _) = nearest(&shifted, part.corners[0]);
        let (dc, dr) = ((i0 % 9) as i64 - part.labels[0][0] as i64, (i0 / 9) as i64 - part.labels[0][1] as i64);
        for (p, l) in part.corners.iter().zip(&part.labels) {
            let (i, d) = nearest(&shifted, *p);
            assert!(d < 0.1, "corner {p:?} is {d} px from the truth");
            assert_eq!(((i % 9) as i64 - l[0] as i64, (i / 9) as i64 - l[1] as i64), (dc, dr), "label {l:?}");
        }
        assert_eq!(part.labels.iter().map(|l| l[0]).min(), Some(0));
        assert_eq!(part.labels.iter().map(|l| l[1]).min(), Some(0));
        // Object points follow the labels.
        let obj = part.object_points(12.0);
        assert!(obj.iter().zip(&part.labels).all(|(o, l)| o[0] == 12.0 * l[0] as f64 && o[1] == 12.0 * l[1] as f64));
    }

    #[test]
    fn turned_partial_boards_keep_their_handedness() {
        // Turned by about 90° and 180°, then cut: the labels must be one
        // handedness-keeping turn and shift of the truth's (c, r).
        for angle in [1.5f64, 3.1] {
            let (img, truth) = render(9, 7, 28.0, angle, 420, 420);
            let (x0, y0) = (0usize, 130usize);
            let crop = Image::from_fn(420 - x0, 420 - y0, |x, y| img[(x + x0, y + y0)]);
            let shifted: Vec<[f64; 2]> = truth.iter().map(|t| [t[0] - x0 as f64, t[1] - y0 as f64]).collect();
            let part = detect_chessboard_partial(&Frame::U8(crop), (9, 7), 12).expect("partial board");
            assert!(part.corners.len() < 63, "angle {angle}: the cut should hide corners");
            let idx: Vec<(i64, i64)> = part
                .corners
                .iter()
                .map(|p| {
                    let (i, d) = nearest(&shifted, *p);
                    assert!(d < 0.1, "angle {angle}: corner {p:?} is {d} px from the truth");
                    ((i % 9) as i64, (i / 9) as i64)
                })
                .collect();
            let turns = [[1i64, 0, 0, 1], [-1, 0, 0, -1], [0, -1, 1, 0], [0, 1, -1, 0]];
            let fits = turns.iter().any(|m| {
                let at =
                    |l: [usize; 2]| (m[0] * l[0] as i64 + m[1] * l[1] as i64, m[2] * l[0] as i64 + m[3] * l[1] as i64);
                let (a0, t0) = (at(part.labels[0]), idx[0]);
                let off = (t0.0 - a0.0, t0.1 - a0.1);
                part.labels.iter().zip(&idx).all(|(l, t)| {
                    let a = at(*l);
                    (a.0 + off.0, a.1 + off.1) == *t
                })
            });
            assert!(fits, "angle {angle}: labels are not a turn and shift of the truth (mirrored?)");
        }
    }

    #[test]
    fn partial_rule_picks_the_complete_rules_origin() {
        for angle in [0.2f64, 1.5, 3.1, 4.6] {
            let (img, _) = render(9, 7, 28.0, angle, 420, 420);
            let labelled = detect_labelled(&img, (9, 7)).expect("board");
            let full = order_grid(&labelled, (9, 7)).expect("complete");
            let part = order_partial(&labelled, (9, 7)).expect("as a part");
            let at0 = part.labels.iter().position(|l| *l == [0, 0]).expect("label [0, 0]");
            assert_eq!(part.corners[at0], full[0], "angle {angle}");
        }
    }

    #[test]
    fn partial_detector_returns_a_complete_board_in_the_usual_order() {
        let (img, _) = render(9, 7, 28.0, 0.2, 420, 340);
        let full = detect_chessboard_u8(&img, (9, 7)).expect("board");
        let part = detect_chessboard_partial(&Frame::U8(img), (9, 7), 12).expect("board");
        assert!(part.is_complete((9, 7)));
        assert_eq!(part.corners, full);
        assert_eq!(part.labels[10], [1, 1]);
    }

    #[test]
    fn too_small_a_part_is_an_error() {
        let (img, _) = render(9, 7, 28.0, 0.12, 420, 340);
        // Keep about a 2x7 strip of corners.
        let x0 = 300usize;
        let crop = Image::from_fn(420 - x0, 340, |x, y| img[(x + x0, y)]);
        let e = detect_chessboard_partial(&Frame::U8(crop), (9, 7), 12).unwrap_err();
        assert!(matches!(e, ChessboardError::TooFewCorners { .. } | ChessboardError::NotFound { .. }), "{e}");
        assert!(e.to_string().contains("120x340"), "{e}");
    }
}
