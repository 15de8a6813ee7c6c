//! ChArUco boards: a chessboard whose light squares carry ArUco markers, so
//! that every corner seen is identified even when most of the board is
//! outside the image or covered.
//!
//! Detection runs the `calib-targets` ChArUco detector (ChESS corners, the
//! chessboard grid, marker decoding in the light squares, alignment of the
//! decoded markers to the board, a three-configuration sweep); every corner
//! it labels is then refined by the same blurred two-edge fit as a
//! chessboard's ([`refine_labelled`](super::subpix::refine_labelled)), in a
//! window that stays between the corner and the markers.
//!
//! # The board
//!
//! [`CharucoSpec::squares`] = `(cols, rows)` counts **squares** (OpenCV's
//! `CharucoBoard((squaresX, squaresY), …)`), not inner corners: the board has
//! `(cols − 1) × (rows − 1)` inner corners. The layout is OpenCV's since 4.6:
//! the top-left square is dark, the light squares carry the markers
//! `0, 1, 2, …` in row-major order, each marker centred in its square, upright
//! (its bit row 0 towards board row 0), with a one-bit black border.
//! **Legacy boards** (`setLegacyPattern(true)`, and boards OpenCV drew before
//! 4.6 with an even number of rows), which start with a light square, are
//! not read: `calib-targets` 0.16 implements only the modern layout.
//! [`DICTIONARIES`] lists the dictionaries known (OpenCV's `DICT_4X4_50` …
//! `DICT_7X7_1000`, `DICT_ARUCO_ORIGINAL`, the AprilTag families 16h5, 25h9,
//! 36h10, 36h11 and `DICT_ARUCO_MIP_36h12`), with their bits as OpenCV's.
//!
//! # Corner labels
//!
//! ChArUco corner `id` (OpenCV's numbering: row-major over the inner corners)
//! gets the label `[c, r] = [id mod (cols − 1), id div (cols − 1)]`
//! ([`BoardCorners::labels`]), so its object point is `[c·s, r·s]`: the origin
//! is inner corner 0, as for a chessboard. (OpenCV's `getChessboardCorners()`
//! puts the same points one square further, at `[(c + 1)·s, (r + 1)·s]`; a
//! pose differs from OpenCV's by that shift.) Unlike a chessboard's, the
//! labels of a part of a board are absolute: the same physical corner has the
//! same label in every view, whichever part of the board is seen. The corners
//! come in id order, so a complete board is row-major as
//! [`detect_chessboard`](super::chessboard::detect_chessboard) returns it.
//!
//! Circle grids: `calib-targets` 0.16 has no detector for OpenCV's symmetric
//! or asymmetric circle grids (its "marker board" is a chessboard with three
//! circles), so there is none here.

use std::collections::BTreeSet;

use calib_targets::aruco::builtins::{builtin_dictionary, BUILTIN_DICTIONARY_NAMES};
use calib_targets::aruco::Dictionary;
use calib_targets::charuco::{CharucoBoardSpec, CharucoParams, MarkerLayout};
use calib_targets::detect::{default_chess_config, detect_charuco_best, ImageRefiner};

use super::chessboard::{to_u8, BoardCorners, ChessboardError, MIN_SIDE_PX};
use super::procam::Board;
use super::subpix::{refine_labelled, EdgeFitConfig};
use crate::frames::Frame;
use crate::image::Image;

/// The ArUco dictionaries a board can use, by OpenCV's names.
pub const DICTIONARIES: &[&str] = BUILTIN_DICTIONARY_NAMES;

/// [`DICTIONARIES`] in a few words, for messages.
pub const DICTIONARY_CHOICES: &str = "DICT_4X4_50 .. DICT_7X7_1000 (4X4, 5X5, 6X6 or 7X7 with 50, 100, 250 or 1000 \
     markers), DICT_ARUCO_ORIGINAL, DICT_ARUCO_MIP_36h12 or DICT_APRILTAG_16h5, 25h9, 36h10 or 36h11";

/// The fewest corners a view of a ChArUco board must show by default (over at
/// least two rows and two columns; the detector also needs two of its markers
/// read, which takes about 3 × 3 corners).
pub const DEFAULT_MIN_CORNERS: usize = 6;

/// Why a ChArUco board could not be described or found.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum CharucoError {
    /// The dictionary name is not known.
    #[error("unknown ArUco dictionary \"{name}\", expected {DICTIONARY_CHOICES}")]
    Dictionary {
        /// The name given.
        name: String,
    },
    /// The board description is not usable (the message says why).
    #[error("ChArUco board: {why}")]
    Spec {
        /// What is wrong, in the board's own terms.
        why: String,
    },
    /// The image cannot hold a board (empty or too large for the detector).
    #[error("{width}x{height} image cannot be searched for a ChArUco board: {why}")]
    Image {
        /// Image width.
        width: usize,
        /// Image height.
        height: usize,
        /// What went wrong.
        why: String,
    },
    /// No board was found.
    #[error("no ChArUco board {board} found in the {width}x{height} image")]
    NotFound {
        /// Image width.
        width: usize,
        /// Image height.
        height: usize,
        /// The board looked for ([`CharucoSpec::describe`]).
        board: String,
    },
    /// A board was found, but too little of it.
    #[error(
        "ChArUco board {board} in the {width}x{height} image: {found} corners over {rows_seen} rows and \
         {cols_seen} columns, expected at least {min} over 2 rows and 2 columns"
    )]
    TooFewCorners {
        /// Image width.
        width: usize,
        /// Image height.
        height: usize,
        /// The board ([`CharucoSpec::describe`]).
        board: String,
        /// Corners labelled.
        found: usize,
        /// Distinct rows among them.
        rows_seen: usize,
        /// Distinct columns among them.
        cols_seen: usize,
        /// Corners required.
        min: usize,
    },
}

/// An ArUco (or AprilTag) marker dictionary, one of [`DICTIONARIES`].
#[derive(Debug, Clone, Copy)]
pub struct ArucoDictionary(Dictionary);

impl PartialEq for ArucoDictionary {
    fn eq(&self, other: &Self) -> bool {
        self.name() == other.name()
    }
}

impl ArucoDictionary {
    /// The dictionary of OpenCV's name (`DICT_5X5_100`; case and the `DICT_`
    /// prefix do not matter: `5x5_100` is the same).
    ///
    /// # Errors
    /// [`CharucoError::Dictionary`] for a name not in [`DICTIONARIES`].
    pub fn from_name(name: &str) -> Result<Self, CharucoError> {
        let want = name.trim().to_ascii_uppercase();
        let want = if want.starts_with("DICT_") { want } else { format!("DICT_{want}") };
        DICTIONARIES
            .iter()
            .find(|n| n.to_ascii_uppercase() == want)
            .and_then(|n| builtin_dictionary(n))
            .map(Self)
            .ok_or_else(|| CharucoError::Dictionary { name: name.to_string() })
    }

    /// OpenCV's name of the dictionary.
    #[must_use]
    pub fn name(&self) -> &'static str {
        self.0.name()
    }

    /// Bits along a marker's side, inside its black border (4 for `DICT_4X4_*`).
    #[must_use]
    pub fn marker_bits(&self) -> usize {
        self.0.marker_size()
    }

    /// Number of markers.
    #[must_use]
    pub fn len(&self) -> usize {
        self.0.codes().len()
    }

    /// True for a dictionary without markers (none of [`DICTIONARIES`]).
    #[must_use]
    pub fn is_empty(&self) -> bool {
        self.0.codes().is_empty()
    }

    /// Whether bit `(row, col)` of marker `id` (inside the border, row 0 at
    /// the top of the upright marker) is black; `None` outside the
    /// dictionary or the marker.
    #[must_use]
    pub fn is_black(&self, id: usize, row: usize, col: usize) -> Option<bool> {
        let n = self.marker_bits();
        if row >= n || col >= n {
            return None;
        }
        let code = *self.0.codes().get(id)?;
        Some((code >> (row * n + col)) & 1 == 1)
    }

    fn inner(&self) -> Dictionary {
        self.0
    }
}

/// A ChArUco board: see the [module documentation](self) for its layout.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CharucoSpec {
    /// Squares `(cols, rows)` (OpenCV's `(squaresX, squaresY)`), as [`CharucoSpec::new`] requires.
    pub squares: (usize, usize),
    /// Side of a square, mm (or any unit: every length follows it).
    pub square_mm: f64,
    /// Side of a marker, its black border included, in the unit of `square_mm`.
    pub marker_mm: f64,
    /// The markers' dictionary.
    pub dictionary: ArucoDictionary,
}

impl CharucoSpec {
    /// A board of `squares = (cols, rows)` squares of `square_mm`, markers of
    /// `marker_mm` from `dictionary`.
    ///
    /// # Errors
    /// [`CharucoError::Spec`] unless: at least 2 squares each way, both sizes positive and
    /// finite, the marker smaller than the square, and the dictionary holding
    /// a marker for every light square (which also bounds the board's size).
    pub fn new(
        squares: (usize, usize),
        square_mm: f64,
        marker_mm: f64,
        dictionary: ArucoDictionary,
    ) -> Result<Self, CharucoError> {
        let spec = Self { squares, square_mm, marker_mm, dictionary };
        spec.validate()?;
        Ok(spec)
    }

    /// Checks what [`CharucoSpec::new`] checks (for a spec built field by field).
    ///
    /// # Errors
    /// As [`CharucoSpec::new`].
    pub fn validate(&self) -> Result<(), CharucoError> {
        let bad = |why: String| Err(CharucoError::Spec { why });
        let (cols, rows) = self.squares;
        if cols < 2 || rows < 2 {
            return bad(format!("{cols}x{rows} squares, expected at least 2 each way (squares, not inner corners)"));
        }
        if !(self.square_mm.is_finite() && self.square_mm > 0.0) {
            return bad(format!("square must be a positive length, got {}", self.square_mm));
        }
        if !(self.marker_mm.is_finite() && self.marker_mm > 0.0) {
            return bad(format!("marker must be a positive length, got {}", self.marker_mm));
        }
        if self.marker_mm >= self.square_mm {
            return bad(format!(
                "marker {} must be smaller than the square {} (the marker sits inside a light square)",
                self.marker_mm, self.square_mm
            ));
        }
        let markers = self.marker_count();
        if markers > self.dictionary.len() {
            return bad(format!(
                "{cols}x{rows} squares need {markers} markers, {} has {}",
                self.dictionary.name(),
                self.dictionary.len()
            ));
        }
        Ok(())
    }

    /// Inner corners `(cols − 1, rows − 1)`.
    #[must_use]
    pub fn inner(&self) -> (usize, usize) {
        (self.squares.0.saturating_sub(1), self.squares.1.saturating_sub(1))
    }

    /// Markers on the board: one per light square (`⌊cols·rows / 2⌋`; `usize::MAX` if that overflows).
    #[must_use]
    pub fn marker_count(&self) -> usize {
        self.squares.0.checked_mul(self.squares.1).map_or(usize::MAX, |n| n / 2)
    }

    /// The id of the marker in square `(i, j)` (column, row), or `None` for a
    /// dark square or one outside the board.
    #[must_use]
    pub fn marker_at(&self, i: usize, j: usize) -> Option<usize> {
        let (cols, rows) = self.squares;
        if i >= cols || j >= rows || (i + j) % 2 == 0 {
            return None;
        }
        // Light squares before row j: ⌊j·cols / 2⌋ (rows alternate starting dark), then those before i in row j.
        let before_row = j.checked_mul(cols)? / 2;
        let in_row = if j % 2 == 0 { i / 2 } else { i.div_ceil(2) };
        before_row.checked_add(in_row)
    }

    /// The label `[c, r]` of ChArUco corner `id`, or `None` past the last one.
    #[must_use]
    pub fn corner_label(&self, id: usize) -> Option<[usize; 2]> {
        let (ic, ir) = self.inner();
        if ic == 0 || id >= ic.checked_mul(ir)? {
            return None;
        }
        Some([id % ic, id / ic])
    }

    /// How the board reads in messages: `7x5 squares of 30 mm, 22 mm DICT_5X5_100 markers`.
    #[must_use]
    pub fn describe(&self) -> String {
        format!(
            "{}x{} squares of {} mm, {} mm {} markers",
            self.squares.0,
            self.squares.1,
            self.square_mm,
            self.marker_mm,
            self.dictionary.name()
        )
    }

    /// The `calib-targets` board (square size 1).
    fn target(&self) -> Result<CharucoBoardSpec, CharucoError> {
        self.validate()?;
        let (cols, rows) = self.squares;
        // validate() bounds cols·rows by twice the largest dictionary (1000 markers).
        let to32 = |v: usize| u32::try_from(v).map_err(|_| CharucoError::Spec { why: format!("{v} squares") });
        let rel = (self.marker_mm / self.square_mm) as f32;
        Ok(CharucoBoardSpec::new(to32(rows)?, to32(cols)?, 1.0, rel, self.dictionary.inner())
            .with_marker_layout(MarkerLayout::OpenCvCharuco))
    }
}

/// The smallest marker bit, px, of a board that is reported.
const MIN_BIT_PX: f64 = 1.5;

/// Cells across a marker: its bits and the two border cells.
fn bits_across(spec: &CharucoSpec) -> f64 {
    (spec.dictionary.marker_bits() + 2) as f64
}

/// The median distance, px, between corners labelled one column or one row apart.
fn median_square_px(corners: &[[f64; 2]], labels: &[[usize; 2]]) -> Option<f64> {
    let at: std::collections::HashMap<[usize; 2], usize> = labels.iter().enumerate().map(|(i, l)| (*l, i)).collect();
    let mut d: Vec<f64> = Vec::new();
    for (i, &[c, r]) in labels.iter().enumerate() {
        for n in [[c + 1, r], [c, r + 1]] {
            if let Some(&j) = at.get(&n) {
                d.push((corners[i][0] - corners[j][0]).hypot(corners[i][1] - corners[j][1]));
            }
        }
    }
    d.sort_by(f64::total_cmp);
    d.get(d.len() / 2).copied()
}

/// The window of the sub-pixel fit for a board: up to 90 % of the gap between
/// a corner and the nearest marker, and never more than a chessboard's half
/// square, so that the fit sees the two edges and no marker bit.
fn edge_fit_config(spec: &CharucoSpec) -> EdgeFitConfig {
    let gap = 0.5 * (1.0 - spec.marker_mm / spec.square_mm);
    let base = EdgeFitConfig::default();
    EdgeFitConfig { window_frac: (0.9 * gap).min(base.window_frac), ..base }
}

/// Finds the ChArUco board `spec` in `frame` (16-bit frames are scaled to 8
/// bits by their largest sample), seen whole or in part: the corners found,
/// in id order, with their labels ([module documentation](self)).
///
/// # Errors
/// [`CharucoError::NotFound`] when no board is found,
/// [`CharucoError::TooFewCorners`] for fewer than `min_corners` (at least 4)
/// corners or fewer than two distinct rows or columns of them,
/// [`CharucoError::Image`] for an image too small or too large to search,
/// [`CharucoError::Spec`] for an invalid `spec`.
pub fn detect_charuco(frame: &Frame, spec: &CharucoSpec, min_corners: usize) -> Result<BoardCorners, CharucoError> {
    let img8;
    let img = match frame {
        Frame::U8(img) => img,
        Frame::U16(img) => {
            img8 = to_u8(img);
            &img8
        }
    };
    detect_charuco_u8(img, spec, min_corners)
}

/// [`detect_charuco`] on an 8-bit grey image.
///
/// # Errors
/// As [`detect_charuco`].
pub fn detect_charuco_u8(
    img: &Image<u8>,
    spec: &CharucoSpec,
    min_corners: usize,
) -> Result<BoardCorners, CharucoError> {
    let target = spec.target()?;
    let (width, height) = img.size();
    let image_err = |why: String| CharucoError::Image { width, height, why };
    if width == 0 || height == 0 {
        return Err(image_err("the image is empty".into()));
    }
    // The ChESS detector panics on images narrower than its window.
    if width < MIN_SIDE_PX || height < MIN_SIDE_PX {
        return Err(image_err(format!("expected at least {MIN_SIDE_PX} pixels a side")));
    }
    let w = u32::try_from(width).map_err(|_| image_err("width does not fit u32".into()))?;
    let h = u32::try_from(height).map_err(|_| image_err("height does not fit u32".into()))?;
    let gray = calib_targets::image::GrayImage::from_raw(w, h, img.as_slice().to_vec())
        .ok_or_else(|| image_err("buffer does not match the size".into()))?;
    let chess = default_chess_config().with_refiner(ImageRefiner::saddle_point());
    let configs: Vec<CharucoParams> = CharucoParams::sweep_for_board(&target)
        .into_iter()
        .map(|mut p| {
            p.chess = chess;
            // One decoded marker can be a chance match inside another board's
            // markers (a DICT_4X4_50 code read in the bits of a DICT_5X5_100
            // marker, on the virtual rig); two that agree on the board's
            // placement are not.
            p.min_marker_inliers = 2;
            p
        })
        .collect();
    let not_found = || CharucoError::NotFound { width, height, board: spec.describe() };
    let det = match detect_charuco_best(&gray, &configs) {
        Ok(d) => d,
        Err(e) if e.is_not_found() => return Err(not_found()),
        Err(e) => return Err(image_err(e.to_string())),
    };
    // Corners by id, each once, inside the board.
    let mut by_id = std::collections::BTreeMap::new();
    for c in &det.corners {
        let Ok(id) = usize::try_from(c.id) else { continue };
        let (x, y) = (f64::from(c.position.x), f64::from(c.position.y));
        if let (Some(label), true) = (spec.corner_label(id), x.is_finite() && y.is_finite()) {
            by_id.entry(id).or_insert((label, [x, y]));
        }
    }
    let (labels, corners): (Vec<[usize; 2]>, Vec<[f64; 2]>) = by_id.into_values().unzip();
    let distinct = |k: usize| labels.iter().map(|l| l[k]).collect::<BTreeSet<_>>().len();
    let (cols_seen, rows_seen) = (distinct(0), distinct(1));
    let min = min_corners.max(4);
    if corners.is_empty() {
        return Err(not_found());
    }
    if corners.len() < min || cols_seen < 2 || rows_seen < 2 {
        return Err(CharucoError::TooFewCorners {
            width,
            height,
            board: spec.describe(),
            found: corners.len(),
            rows_seen,
            cols_seen,
            min,
        });
    }
    // Marker bits under MIN_BIT_PX cannot be read: such a "board" is a chance
    // grid, e.g. in the bits of another dictionary's markers.
    if median_square_px(&corners, &labels)
        .is_some_and(|sq| sq * spec.marker_mm / spec.square_mm / bits_across(spec) < MIN_BIT_PX)
    {
        return Err(not_found());
    }
    let corners = refine_labelled(img, &corners, &labels, &edge_fit_config(spec));
    let (corners, labels) = drop_strays(corners, labels, STRAY_PX);
    if corners.len() < min {
        let distinct = |k: usize| labels.iter().map(|l| l[k]).collect::<BTreeSet<_>>().len();
        return Err(CharucoError::TooFewCorners {
            width,
            height,
            board: spec.describe(),
            found: corners.len(),
            rows_seen: distinct(1),
            cols_seen: distinct(0),
            min,
        });
    }
    Ok(BoardCorners { corners, labels })
}

/// How far a labelled corner may lie from where its labelled neighbours put it, px.
pub const STRAY_PX: f64 = 1.0;

/// A corner's neighbours: labels within this many squares in both directions.
const NEIGHBOUR_REACH: usize = 2;

/// The fewest neighbours a corner is checked against (fewer: kept unchecked).
const MIN_NEIGHBOURS: usize = 6;

/// Where the homography `h` (label → image) puts `label`, px.
fn predict(h: &nalgebra::Matrix3<f64>, label: [usize; 2]) -> [f64; 2] {
    super::camera::apply_h(h, [label[0] as f64, label[1] as f64])
}

/// How far corner `i` lies from the homography fitted (label → image) to its labelled
/// neighbours among `keep`, px; `None` with fewer than [`MIN_NEIGHBOURS`] of them.
fn stray_px(corners: &[[f64; 2]], labels: &[[usize; 2]], keep: &[bool], i: usize) -> Option<f64> {
    let near = |a: usize, b: usize| a.abs_diff(b) <= NEIGHBOUR_REACH;
    let (src, dst): (Vec<[f64; 2]>, Vec<[f64; 2]>) = (0..labels.len())
        .filter(|&j| j != i && keep[j] && near(labels[j][0], labels[i][0]) && near(labels[j][1], labels[i][1]))
        .map(|j| ([labels[j][0] as f64, labels[j][1] as f64], corners[j]))
        .unzip();
    if src.len() < MIN_NEIGHBOURS {
        return None;
    }
    let h = super::projector::homography_dlt(&src, &dst)?;
    let [x, y] = predict(&h, labels[i]);
    let d = (x - corners[i][0]).hypot(y - corners[i][1]);
    d.is_finite().then_some(d)
}

/// The labelled corners that agree with their neighbours: the corner farthest from
/// the homography fitted to its labelled neighbours (within [`NEIGHBOUR_REACH`]
/// squares) is dropped while that distance is over `tol_px`, one at a time, so that
/// one wrong corner does not condemn the neighbours it pulls. A board's image is
/// locally a homography of its labels (lens distortion bends it only over many
/// squares), so a corner off by more than about a pixel was found on the wrong
/// edge (e.g. a marker's border), not merely blurred. Corners with fewer than
/// [`MIN_NEIGHBOURS`] neighbours are kept unchecked.
fn drop_strays(corners: Vec<[f64; 2]>, labels: Vec<[usize; 2]>, tol_px: f64) -> (Vec<[f64; 2]>, Vec<[usize; 2]>) {
    let mut keep = vec![true; corners.len()];
    loop {
        let worst = (0..corners.len())
            .filter(|&i| keep[i])
            .filter_map(|i| stray_px(&corners, &labels, &keep, i).map(|d| (i, d)))
            .max_by(|a, b| a.1.total_cmp(&b.1));
        match worst {
            Some((i, d)) if d > tol_px => keep[i] = false,
            _ => break,
        }
    }
    corners.into_iter().zip(labels).zip(keep).filter(|(_, k)| *k).map(|(cl, _)| cl).unzip()
}

/// Finds `board` (a chessboard or a ChArUco board, complete or in part as
/// [`Board::detect`] does) in `frame`: `Ok(None)` when it is not usable in this
/// image ([`ChessboardError::is_miss`]: not found, or too little of it), so
/// that a caller can skip the view (e.g. a stereo pair where one camera does
/// not see the board). The one board detector of `calibrate camera`,
/// `calibrate rig` and a two-camera calibration.
///
/// # Errors
/// A board description or an image that cannot be searched.
pub fn detect_board(frame: &Frame, board: &Board) -> Result<Option<BoardCorners>, ChessboardError> {
    match board.detect(frame) {
        Ok(c) => Ok(Some(c)),
        Err(e) if e.is_miss() => Ok(None),
        Err(e) => Err(e),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A 9 × 7 grid of labels seen through `h` (label → px) and a radial bend of `k1`
    /// about (320, 256) px (barrel for k1 < 0).
    fn seen_grid(h: &nalgebra::Matrix3<f64>, k1: f64) -> (Vec<[f64; 2]>, Vec<[usize; 2]>) {
        let labels: Vec<[usize; 2]> = (0..7).flat_map(|r| (0..9).map(move |c| [c, r])).collect();
        let corners = labels
            .iter()
            .map(|&l| {
                let [x, y] = predict(h, l);
                let (dx, dy) = ((x - 320.0) / 1300.0, (y - 256.0) / 1300.0);
                let s = 1.0 + k1 * (dx * dx + dy * dy);
                [320.0 + dx * s * 1300.0, 256.0 + dy * s * 1300.0]
            })
            .collect();
        (corners, labels)
    }

    #[test]
    fn a_corner_off_its_neighbours_grid_is_dropped_and_only_it() {
        // A tilted board: 60 px squares in perspective, with the test camera's barrel bend.
        let h = nalgebra::Matrix3::new(58.0, 9.0, 40.0, -6.0, 61.0, 30.0, 0.0004, 0.0006, 1.0);
        let (mut corners, labels) = seen_grid(&h, -0.15);
        // Distortion alone: every corner agrees with its neighbours (nothing dropped).
        let (kept, kept_labels) = drop_strays(corners.clone(), labels.clone(), STRAY_PX);
        assert_eq!((kept.len(), kept_labels), (63, labels.clone()));
        // One corner 6 px off (on the top row, where it has few neighbours), one 1.5 px off
        // in the middle: both dropped, every other corner kept.
        let top = labels.iter().position(|&l| l == [6, 0]).unwrap();
        let mid = labels.iter().position(|&l| l == [4, 3]).unwrap();
        corners[top][1] += 6.0;
        corners[mid][0] -= 1.5;
        let (kept, kept_labels) = drop_strays(corners.clone(), labels.clone(), STRAY_PX);
        assert_eq!(kept.len(), 61);
        assert!(!kept_labels.contains(&[6, 0]) && !kept_labels.contains(&[4, 3]));
        let others: Vec<[f64; 2]> =
            corners.iter().enumerate().filter(|&(i, _)| i != top && i != mid).map(|(_, c)| *c).collect();
        assert_eq!(kept, others);
        // 0.5 px of noise-sized error is kept.
        corners[top][1] -= 5.5;
        corners[mid][0] += 1.0;
        assert_eq!(drop_strays(corners, labels, STRAY_PX).0.len(), 63);
    }

    fn spec(cols: usize, rows: usize, dict: &str) -> Result<CharucoSpec, CharucoError> {
        CharucoSpec::new((cols, rows), 30.0, 22.0, ArucoDictionary::from_name(dict)?)
    }

    #[test]
    fn dictionaries_by_any_spelling() {
        let d = ArucoDictionary::from_name("DICT_5X5_100").unwrap();
        assert_eq!(d.name(), "DICT_5X5_100");
        assert_eq!((d.marker_bits(), d.len()), (5, 100));
        assert_eq!(ArucoDictionary::from_name("5x5_100").unwrap(), d);
        assert_eq!(ArucoDictionary::from_name("dict_apriltag_36H11").unwrap().name(), "DICT_APRILTAG_36h11");
        let e = ArucoDictionary::from_name("DICT_9X9_5").unwrap_err();
        assert!(e.to_string().starts_with("unknown ArUco dictionary \"DICT_9X9_5\", expected DICT_4X4_50 .."), "{e}");
        // The short list names every dictionary there is.
        for name in DICTIONARIES {
            let d = ArucoDictionary::from_name(name).unwrap();
            assert_eq!(d.name(), *name);
            let fits = match name.split('_').collect::<Vec<_>>()[..] {
                ["DICT", size, n] if ["4X4", "5X5", "6X6", "7X7"].contains(&size) => {
                    ["50", "100", "250", "1000"].contains(&n)
                }
                ["DICT", "APRILTAG", fam] => DICTIONARY_CHOICES.contains(fam),
                _ => DICTIONARY_CHOICES.contains(name),
            };
            assert!(fits, "{name} is not in the message's list");
        }
        // OpenCV's DICT_4X4_50 marker 0 inside its border, as cv2.aruco.generateImageMarker(0, 6) draws it.
        let d = ArucoDictionary::from_name("DICT_4X4_50").unwrap();
        let rows: Vec<String> =
            (0..4).map(|r| (0..4).map(|c| if d.is_black(0, r, c).unwrap() { '#' } else { '.' }).collect()).collect();
        assert_eq!(rows, [".#..", "#.#.", "##..", "##.#"], "{rows:?}");
        assert_eq!(d.is_black(50, 0, 0), None);
        assert_eq!(d.is_black(0, 4, 0), None);
    }

    #[test]
    fn specs_are_checked() {
        assert!(spec(7, 5, "DICT_5X5_100").is_ok());
        let msg = |r: Result<CharucoSpec, CharucoError>| r.unwrap_err().to_string();
        assert!(msg(spec(1, 5, "DICT_5X5_100")).contains("1x5 squares, expected at least 2"));
        // 20x20 squares need 200 markers.
        assert_eq!(
            msg(spec(20, 20, "DICT_4X4_100")),
            "ChArUco board: 20x20 squares need 200 markers, DICT_4X4_100 has 100"
        );
        // Huge boards are refused by the same rule, without overflow.
        assert!(msg(spec(usize::MAX, usize::MAX, "DICT_4X4_50")).contains("need 18446744073709551615 markers"));
        let d = ArucoDictionary::from_name("DICT_4X4_50").unwrap();
        for (sq, mk, needle) in [
            (30.0, 30.0, "marker 30 must be smaller than the square 30"),
            (30.0, f64::NAN, "marker must be a positive length, got NaN"),
            (-1.0, 0.5, "square must be a positive length, got -1"),
            (f64::INFINITY, 2.0, "square must be a positive length, got inf"),
            (30.0, 0.0, "marker must be a positive length, got 0"),
        ] {
            let e = CharucoSpec::new((5, 5), sq, mk, d).unwrap_err().to_string();
            assert!(e.contains(needle), "{e}");
        }
    }

    #[test]
    fn markers_and_labels_follow_opencv() {
        let s = spec(7, 5, "DICT_5X5_100").unwrap();
        assert_eq!(s.inner(), (6, 4));
        assert_eq!(s.marker_count(), 17);
        // Row 0: dark, 0, dark, 1, dark, 2, dark; row 1: 3, dark, 4, …
        assert_eq!(s.marker_at(0, 0), None);
        assert_eq!(s.marker_at(1, 0), Some(0));
        assert_eq!(s.marker_at(5, 0), Some(2));
        assert_eq!(s.marker_at(0, 1), Some(3));
        assert_eq!(s.marker_at(6, 1), Some(6));
        assert_eq!(s.marker_at(5, 4), Some(16));
        assert_eq!(s.marker_at(7, 0), None);
        let ids: Vec<usize> = (0..5).flat_map(|j| (0..7).filter_map(move |i| s.marker_at(i, j))).collect();
        assert_eq!(ids, (0..17).collect::<Vec<_>>());
        assert_eq!(s.corner_label(0), Some([0, 0]));
        assert_eq!(s.corner_label(7), Some([1, 1]));
        assert_eq!(s.corner_label(23), Some([5, 3]));
        assert_eq!(s.corner_label(24), None);
    }

    #[test]
    fn blank_and_tiny_images_are_errors_not_panics() {
        let s = spec(7, 5, "DICT_5X5_100").unwrap();
        let e = detect_charuco_u8(&Image::new(200, 100, 128u8), &s, 6).unwrap_err();
        assert_eq!(
            e.to_string(),
            "no ChArUco board 7x5 squares of 30 mm, 22 mm DICT_5X5_100 markers found in the 200x100 image"
        );
        for (w, h) in [(0, 0), (5, 300), (300, 31)] {
            let e = detect_charuco_u8(&Image::new(w, h, 0u8), &s, 6).unwrap_err();
            assert!(matches!(e, CharucoError::Image { .. }), "{w}x{h}: {e}");
        }
        let e = detect_charuco(&Frame::U16(Image::new(64, 64, 40_000u16)), &s, 6).unwrap_err();
        assert!(matches!(e, CharucoError::NotFound { .. }), "{e}");
        // An invalid spec built field by field is refused before any search.
        let bad = CharucoSpec { marker_mm: 40.0, ..s };
        assert!(matches!(detect_charuco_u8(&Image::new(64, 64, 0u8), &bad, 6), Err(CharucoError::Spec { .. })));
    }
}
