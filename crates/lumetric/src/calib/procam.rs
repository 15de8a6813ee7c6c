//! The camera–projector calibration pipeline of one set of board views, shared
//! by the CLI (`lumetric calibrate rig`) and the tests.
//!
//! Per view ([`ProCamView`]: the frame under white light and the decoded
//! correspondence of the same board pose):
//!
//! 1. the chessboard's inner corners in the white frame
//!    ([`detect_chessboard`], row-major from the corner nearest image `(0, 0)`);
//! 2. their projector coordinates from local homographies of the decoded
//!    pixels ([`projector_corners`]);
//!
//! then [`calibrate_stereo`] over all views, with the board points of
//! [`board_object_points`]. [`board_plane_fit`] checks a calibration: it
//! triangulates a view's decoded pixels inside the board and fits a plane.
//!
//! [`calibrate_procam_with`] also takes camera-only views (a frame of the
//! board without Gray code, e.g. boards in the camera image's corners where
//! the projector does not reach): their corners join the camera's calibration
//! only.
//!
//! With [`Board::partial`] set, a board may run off the camera image: the
//! part that is seen is labelled by [`detect_chessboard_partial`], so that
//! boards can reach the image's corners and edges, where the distortion is
//! largest (and a complete board cannot go).
//!
//! Views are checked before any solving: at least three, all of one camera
//! size, each correspondence of its white frame's size and of the given
//! projector size, and at least four projector corners per view. Every error
//! names the view.

use rayon::prelude::*;

use super::camera::{BoardView, CalibrationError};
use super::charuco::{self, CharucoSpec};
use super::chessboard::{
    detect_chessboard, detect_chessboard_partial, label_object_points, BoardCorners, ChessboardError,
};
use super::projector::{projector_corners, ProjectorCornerOptions};
use super::stereo::{board_plane_rms, calibrate_stereo, StereoCalibration, StereoOptions};
use crate::codec::{Correspondence, Status};
use crate::frames::Frame;
use crate::geom::rig::Rig;
use crate::geom::triangulate::{triangulate, TriangulateError, TriangulateOptions};

/// One view's camera corners and their projector coordinates.
type ViewCorners = (BoardCorners, Vec<Option<[f64; 2]>>);

/// The board of a calibration: a chessboard, or a ChArUco board
/// ([`Board::charuco`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Board {
    /// Inner corners `(cols, rows)`, as OpenCV's `patternSize`.
    pub inner: (usize, usize),
    /// Square size, mm (or any length unit: the calibration's lengths follow it).
    pub square_mm: f64,
    /// `Some(n)`: accept a board seen in part, with at least `n` corners
    /// ([`detect_chessboard_partial`]); `None`: every view must show the
    /// complete board. A ChArUco board is always accepted in part, with at
    /// least `n` corners ([`charuco::DEFAULT_MIN_CORNERS`] for `None`).
    pub partial: Option<usize>,
    /// `Some`: the board is this ChArUco board (`inner` and `square_mm` are
    /// its own, as [`Board::charuco`] sets them).
    pub charuco: Option<CharucoSpec>,
}

impl Board {
    /// A chessboard that every view shows complete.
    #[must_use]
    pub fn complete(inner: (usize, usize), square_mm: f64) -> Self {
        Self { inner, square_mm, partial: None, charuco: None }
    }

    /// A ChArUco board, seen whole or in part with at least `min_corners`
    /// corners ([`charuco::DEFAULT_MIN_CORNERS`] for `None`).
    #[must_use]
    pub fn charuco(spec: CharucoSpec, min_corners: Option<usize>) -> Self {
        Self { inner: spec.inner(), square_mm: spec.square_mm, partial: min_corners, charuco: Some(spec) }
    }

    /// Finds the board in `frame`: complete, or in part when [`Board::partial`]
    /// allows it (a ChArUco board: always).
    ///
    /// # Errors
    /// The detector's.
    pub fn detect(&self, frame: &Frame) -> Result<BoardCorners, ChessboardError> {
        if let Some(spec) = &self.charuco {
            let min = self.partial.unwrap_or(charuco::DEFAULT_MIN_CORNERS);
            return Ok(charuco::detect_charuco(frame, spec, min)?);
        }
        match self.partial {
            Some(min) => detect_chessboard_partial(frame, self.inner, min),
            None => Ok(BoardCorners::complete(detect_chessboard(frame, self.inner)?, self.inner)),
        }
    }
}

/// Fewest views (as [`super::camera::calibrate_camera`] needs).
pub const MIN_VIEWS: usize = 3;

/// Fewest projector corners a view needs (a homography's worth).
pub const MIN_PROJECTOR_CORNERS: usize = 4;

/// One board pose of a camera–projector calibration.
#[derive(Debug, Clone)]
pub struct ProCamView {
    /// Name used in errors (e.g. the capture folder).
    pub name: String,
    /// The camera frame under full white projector light: the chessboard is found in it.
    pub white: Frame,
    /// The decoded correspondence of the same pose (both axes).
    pub corr: Correspondence,
}

/// The result of [`calibrate_procam`] and [`calibrate_procam_with`].
///
/// Views are indexed as given: the [`ProCamView`]s first, then the camera-only
/// views (their index is `views.len() + k`), in these lists and in the
/// calibration's per-view lists alike.
#[derive(Debug, Clone)]
pub struct ProCamCalibration {
    /// Per view, the detected camera corners, px: for a complete board in
    /// [`board_object_points`] order, for a part of one in [`ProCamCalibration::labels`]' order.
    pub corners: Vec<Vec<[f64; 2]>>,
    /// Per view, each corner's grid label `[c, r]` ([`BoardCorners::labels`]).
    pub labels: Vec<Vec<[usize; 2]>>,
    /// Per view and corner, its projector coordinates, px (`None`: not mapped;
    /// all `None` for a camera-only view).
    pub projector_corners: Vec<Vec<Option<[f64; 2]>>>,
    /// The joint calibration.
    pub calibration: StereoCalibration,
}

impl ProCamCalibration {
    /// View `i`'s object points `[c·s, r·s]` from its corners' labels, in
    /// [`ProCamCalibration::corners`]' order (empty for an index out of range).
    #[must_use]
    pub fn object_points(&self, i: usize, square_mm: f64) -> Vec<[f64; 2]> {
        self.labels.get(i).map(|l| label_object_points(l, square_mm)).unwrap_or_default()
    }
}

/// A board triangulated with a calibration, against its best-fit plane.
#[derive(Debug, Clone, PartialEq)]
pub struct BoardPlane {
    /// The triangulated points inside the board's corner quadrilateral, camera frame, mm.
    pub points: Vec<[f64; 3]>,
    /// RMS distance of the points to their least-squares plane, mm (`None`
    /// for fewer than three points or collinear ones).
    pub rms_mm: Option<f64>,
    /// That plane, `[a, b, c, d]` with `a·x + b·y + c·z + d = 0`, `(a, b, c)` unit.
    pub plane: Option<[f64; 4]>,
}

/// Why a camera–projector calibration could not be made.
#[derive(Debug, thiserror::Error)]
pub enum ProCamError {
    /// Too few views.
    #[error("{got} views, expected at least {MIN_VIEWS} board poses at different tilts")]
    TooFewViews {
        /// Views given.
        got: usize,
    },
    /// The square size is not a positive length.
    #[error("square size {square_mm} mm, expected a positive finite length")]
    Square {
        /// The value given.
        square_mm: f64,
    },
    /// No complete chessboard in a view's white frame.
    #[error("view {view}: {detail}")]
    Chessboard {
        /// The view's name.
        view: String,
        /// The view's index.
        index: usize,
        /// What the detector reported.
        detail: ChessboardError,
    },
    /// A view's frames are not the size of the first view's.
    #[error(
        "view {view}: the frames are {width}x{height}, view {first} is {first_width}x{first_height}; \
         calibrate one camera at one resolution"
    )]
    Size {
        /// The view's name.
        view: String,
        /// The view's index.
        index: usize,
        /// Its width, px.
        width: usize,
        /// Its height, px.
        height: usize,
        /// The first view's name.
        first: String,
        /// The first view's width, px.
        first_width: usize,
        /// The first view's height, px.
        first_height: usize,
    },
    /// A view's correspondence does not match its white frame or the projector.
    #[error("view {view}: {why}")]
    Correspondence {
        /// The view's name.
        view: String,
        /// The view's index.
        index: usize,
        /// What is wrong and what was expected.
        why: String,
    },
    /// Too few corners of a view got projector coordinates.
    #[error(
        "view {view}: {got} of {corners} corners got projector coordinates, expected at least \
         {MIN_PROJECTOR_CORNERS}: is the board lit by the projector and the Gray code decoded on it?"
    )]
    TooFewProjectorCorners {
        /// The view's name.
        view: String,
        /// The view's index.
        index: usize,
        /// Corners mapped.
        got: usize,
        /// Corners detected.
        corners: usize,
    },
    /// The solver failed (e.g. all views parallel).
    #[error(transparent)]
    Calibration(#[from] CalibrationError),
    /// Triangulation failed.
    #[error(transparent)]
    Triangulate(#[from] TriangulateError),
}

/// The board's inner corners in its own plane, `[c·s, r·s]` mm for corner
/// `(r, c)` with `s = square_mm`, row-major (`c` fastest): the order of
/// [`detect_chessboard`].
#[must_use]
pub fn board_object_points(inner: (usize, usize), square_mm: f64) -> Vec<[f64; 2]> {
    (0..inner.1).flat_map(|r| (0..inner.0).map(move |c| [c as f64 * square_mm, r as f64 * square_mm])).collect()
}

/// Calibrates a camera, a projector and the pose between them from views of a
/// chessboard of `inner = (cols, rows)` inner corners and `square_mm` squares;
/// see the [module documentation](self). Corner detection and projector
/// corners run in parallel over the views.
///
/// # Errors
/// Fewer than three views, a bad square size, a view without the complete
/// board, views of different sizes, a correspondence of another size than its
/// frame or of another projector size, a view with fewer than four projector
/// corners, or any error of [`calibrate_stereo`] (e.g. all views parallel).
pub fn calibrate_procam(
    views: &[ProCamView],
    inner: (usize, usize),
    square_mm: f64,
    projector_size: (u32, u32),
    corner_opts: &ProjectorCornerOptions,
    opts: &StereoOptions,
) -> Result<ProCamCalibration, ProCamError> {
    calibrate_procam_with(views, &[], &Board::complete(inner, square_mm), projector_size, corner_opts, opts)
}

/// [`calibrate_procam`] with extra **camera-only views**: `(name, frame)`
/// pairs of the same board seen by the camera alone (no Gray code, lit by
/// anything), e.g. boards filling the camera image's corners and edges, where
/// the projector does not reach, so that the camera's distortion is measured
/// over the whole image rather than extrapolated. They join the camera's
/// calibration and the joint refinement (camera corners only; see
/// [`calibrate_stereo`]); the projector is calibrated from `views`. With
/// [`Board::partial`], projector and camera-only views alike may show the
/// board in part.
///
/// # Errors
/// Those of [`calibrate_procam`], and for a camera-only view: a frame of
/// another size than the first view's ([`ProCamError::Size`]) or without the
/// complete board ([`ProCamError::Chessboard`]), both naming the view; its
/// `index` is `views.len() + k`.
pub fn calibrate_procam_with(
    views: &[ProCamView],
    camera_only: &[(String, Frame)],
    board: &Board,
    projector_size: (u32, u32),
    corner_opts: &ProjectorCornerOptions,
    opts: &StereoOptions,
) -> Result<ProCamCalibration, ProCamError> {
    let square_mm = board.square_mm;
    if views.len() < MIN_VIEWS {
        return Err(ProCamError::TooFewViews { got: views.len() });
    }
    if !(square_mm.is_finite() && square_mm > 0.0) {
        return Err(ProCamError::Square { square_mm });
    }
    let (w, h) = views[0].white.size();
    for (index, v) in views.iter().enumerate() {
        let (vw, vh) = v.white.size();
        if (vw, vh) != (w, h) {
            return Err(ProCamError::Size {
                view: v.name.clone(),
                index,
                width: vw,
                height: vh,
                first: views[0].name.clone(),
                first_width: w,
                first_height: h,
            });
        }
        let bad = |why: String| ProCamError::Correspondence { view: v.name.clone(), index, why };
        let (cw, ch) = v.corr.size();
        if (cw, ch) != (vw, vh) {
            return Err(bad(format!("the correspondence is {cw}x{ch}, the white frame {vw}x{vh}, expected the same")));
        }
        if v.corr.projector_size != projector_size {
            let (pw, ph) = v.corr.projector_size;
            return Err(bad(format!(
                "decoded for a {pw}x{ph} projector, expected {}x{}",
                projector_size.0, projector_size.1
            )));
        }
    }
    for (k, (name, frame)) in camera_only.iter().enumerate() {
        let (vw, vh) = frame.size();
        if (vw, vh) != (w, h) {
            return Err(ProCamError::Size {
                view: name.clone(),
                index: views.len() + k,
                width: vw,
                height: vh,
                first: views[0].name.clone(),
                first_width: w,
                first_height: h,
            });
        }
    }
    let camera_only_found: Vec<BoardCorners> = camera_only
        .par_iter()
        .enumerate()
        .map(|(k, (name, frame))| {
            board.detect(frame).map_err(|detail| ProCamError::Chessboard {
                view: name.clone(),
                index: views.len() + k,
                detail,
            })
        })
        .collect::<Vec<_>>()
        // The first failing view in order, not the first to fail in time.
        .into_iter()
        .collect::<Result<_, _>>()?;
    let mut found: Vec<ViewCorners> = views
        .par_iter()
        .enumerate()
        .map(|(index, v)| {
            let corners = board.detect(&v.white).map_err(|detail| ProCamError::Chessboard {
                view: v.name.clone(),
                index,
                detail,
            })?;
            let proj: Vec<Option<[f64; 2]>> =
                projector_corners(&v.corr, &corners.corners, corner_opts).into_iter().map(|c| c.projector).collect();
            let got = proj.iter().flatten().count();
            if got < MIN_PROJECTOR_CORNERS {
                return Err(ProCamError::TooFewProjectorCorners {
                    view: v.name.clone(),
                    index,
                    got,
                    corners: corners.corners.len(),
                });
            }
            Ok((corners, proj))
        })
        .collect::<Vec<_>>()
        // The first failing view in order, not the first to fail in time.
        .into_iter()
        .collect::<Result<_, _>>()?;
    found.extend(camera_only_found.into_iter().map(|c| {
        let none = vec![None; c.corners.len()];
        (c, none)
    }));
    let camera_views: Vec<BoardView> =
        found.iter().map(|(c, _)| BoardView { object: c.object_points(square_mm), image: c.corners.clone() }).collect();
    // The projector sees the camera views' object points where a corner got projector coordinates.
    let projector_views: Vec<BoardView> = camera_views
        .iter()
        .zip(&found)
        .map(|(v, (_, p))| {
            let (o, i): (Vec<_>, Vec<_>) = v.object.iter().zip(p).filter_map(|(o, p)| p.map(|p| (*o, p))).unzip();
            BoardView { object: o, image: i }
        })
        .collect();
    let calibration = calibrate_stereo(&camera_views, &projector_views, (w as u32, h as u32), projector_size, opts)?;
    let (boards, projector_corners): (Vec<BoardCorners>, Vec<_>) = found.into_iter().unzip();
    let (corners, labels) = boards.into_iter().map(|b| (b.corners, b.labels)).unzip();
    Ok(ProCamCalibration { corners, labels, projector_corners, calibration })
}

/// Triangulates the valid decoded pixels of `corr` ([`Status::Valid`], finite
/// point) inside the quadrilateral of the board's four outer inner corners
/// (`corners` in [`board_object_points`] order for `inner = (cols, rows)`;
/// for fewer corners, a part of a board, inside their convex hull)
/// with [`triangulate`] and the default options, and fits a plane with
/// [`board_plane_rms`].
///
/// # Errors
/// `corners` holding fewer than 3 or more than `cols·rows` corners (reported as
/// [`ProCamError::Correspondence`] of view "board"), or a triangulation error
/// (an invalid rig, a correspondence of another size than the rig's camera).
pub fn board_plane_fit(
    corr: &Correspondence,
    rig: &Rig,
    corners: &[[f64; 2]],
    inner: (usize, usize),
) -> Result<BoardPlane, ProCamError> {
    let (cols, rows) = inner;
    if cols < 2 || rows < 2 || corners.len() < 3 || corners.len() > cols * rows {
        return Err(ProCamError::Correspondence {
            view: "board".to_string(),
            index: 0,
            why: format!("{} corners given, expected 3 to {cols}x{rows} = {}", corners.len(), cols * rows),
        });
    }
    let quad = if corners.len() == cols * rows {
        vec![corners[0], corners[cols - 1], corners[cols * rows - 1], corners[(rows - 1) * cols]]
    } else {
        convex_hull(corners)
    };
    if quad.len() < 3 {
        return Err(ProCamError::Correspondence {
            view: "board".to_string(),
            index: 0,
            why: format!("the {} corners given are collinear, expected a part of a board with area", corners.len()),
        });
    }
    let map = triangulate(corr, rig, &TriangulateOptions::default())?;
    let (w, h) = corr.size();
    let mut points = Vec::new();
    for y in 0..h {
        for x in 0..w {
            if corr.status.as_slice()[y * w + x] != Status::Valid as u8 || !inside(&quad, x as f64, y as f64) {
                continue;
            }
            let p = map.points.as_slice()[y * w + x];
            if p.iter().all(|c| c.is_finite()) {
                points.push([f64::from(p[0]), f64::from(p[1]), f64::from(p[2])]);
            }
        }
    }
    let fit = board_plane_rms(&points);
    Ok(BoardPlane { rms_mm: fit.map(|f| f.0), plane: fit.map(|f| f.1), points })
}

/// The convex hull of `points`, counter-clockwise in image coordinates
/// (Andrew's monotone chain; a handful of points, so written here).
fn convex_hull(points: &[[f64; 2]]) -> Vec<[f64; 2]> {
    let mut p = points.to_vec();
    p.sort_by(|a, b| a[0].total_cmp(&b[0]).then(a[1].total_cmp(&b[1])));
    let cross = |o: [f64; 2], a: [f64; 2], b: [f64; 2]| (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0]);
    let mut hull: Vec<[f64; 2]> = Vec::with_capacity(2 * p.len());
    for pass in 0..2 {
        let start = hull.len();
        for &q in &p {
            while hull.len() >= start + 2 && cross(hull[hull.len() - 2], hull[hull.len() - 1], q) <= 0.0 {
                hull.pop();
            }
            hull.push(q);
        }
        hull.pop();
        if pass == 0 {
            p.reverse();
        }
    }
    hull
}

/// Whether `(x, y)` lies inside the convex polygon `q` (either winding).
fn inside(q: &[[f64; 2]], x: f64, y: f64) -> bool {
    let mut sign = 0.0f64;
    for i in 0..q.len() {
        let (a, b) = (q[i], q[(i + 1) % q.len()]);
        let c = (b[0] - a[0]) * (y - a[1]) - (b[1] - a[1]) * (x - a[0]);
        if c != 0.0 {
            if sign != 0.0 && c.signum() != sign {
                return false;
            }
            sign = c.signum();
        }
    }
    true
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn object_points_are_row_major() {
        let p = board_object_points((3, 2), 10.0);
        assert_eq!(p, vec![[0.0, 0.0], [10.0, 0.0], [20.0, 0.0], [0.0, 10.0], [10.0, 10.0], [20.0, 10.0]]);
    }

    #[test]
    fn convex_hull_of_a_grid_is_its_outline() {
        let mut pts = Vec::new();
        for r in 0..3 {
            for c in 0..4 {
                pts.push([10.0 * c as f64, 10.0 * r as f64]);
            }
        }
        let h = convex_hull(&pts);
        assert_eq!(h.len(), 4, "{h:?}");
        for corner in [[0.0, 0.0], [30.0, 0.0], [30.0, 20.0], [0.0, 20.0]] {
            assert!(h.contains(&corner), "{corner:?} not in {h:?}");
        }
        assert!(inside(&h, 15.0, 10.0) && !inside(&h, 31.0, 1.0));
        // The hull of a triangle's corners plus an interior point is the triangle.
        let t = convex_hull(&[[0.0, 0.0], [10.0, 0.0], [0.0, 10.0], [2.0, 2.0]]);
        assert_eq!(t.len(), 3);
    }

    #[test]
    fn inside_either_winding() {
        let q = [[0.0, 0.0], [10.0, 0.0], [10.0, 10.0], [0.0, 10.0]];
        let r = [q[3], q[2], q[1], q[0]];
        for quad in [q.to_vec(), r.to_vec()] {
            assert!(inside(&quad, 5.0, 5.0));
            assert!(inside(&quad, 0.0, 5.0));
            assert!(!inside(&quad, 11.0, 5.0));
            assert!(!inside(&quad, 5.0, -0.5));
        }
    }

    fn view(name: &str, w: usize, h: usize) -> ProCamView {
        let white = Frame::U8(crate::image::Image::new(w, h, 0u8));
        let corr = Correspondence {
            proj_x: None,
            proj_y: None,
            status: crate::image::Image::new(w, h, 0u8),
            quality: crate::image::Image::new(w, h, 0.0f32),
            texture: crate::image::Image::new(w, h, 0.0f32),
            projector_size: (64, 48),
        };
        ProCamView { name: name.to_string(), white, corr }
    }

    #[test]
    fn input_errors_name_the_view() {
        let p = ProjectorCornerOptions::default();
        let o = StereoOptions::default();
        let two = [view("a", 32, 24), view("b", 32, 24)];
        let e = calibrate_procam(&two, (4, 3), 10.0, (64, 48), &p, &o).unwrap_err();
        assert!(matches!(e, ProCamError::TooFewViews { got: 2 }), "{e}");
        assert!(e.to_string().contains("at least 3"), "{e}");
        let sizes = [view("a", 32, 24), view("b", 32, 24), view("c", 40, 24)];
        let e = calibrate_procam(&sizes, (4, 3), 10.0, (64, 48), &p, &o).unwrap_err();
        let m = e.to_string();
        assert!(m.contains("view c") && m.contains("40x24") && m.contains("32x24"), "{m}");
        let same = [view("a", 32, 24), view("b", 32, 24), view("c", 32, 24)];
        let e = calibrate_procam(&same, (4, 3), 10.0, (80, 48), &p, &o).unwrap_err();
        assert!(e.to_string().contains("view a") && e.to_string().contains("64x48"), "{e}");
        let e = calibrate_procam(&same, (4, 3), 10.0, (64, 48), &p, &o).unwrap_err();
        assert!(matches!(e, ProCamError::Chessboard { index: 0, .. }), "{e}");
        assert!(e.to_string().starts_with("view a: "), "{e}");
        let white = |w: usize| Frame::U8(crate::image::Image::new(w, 24, 0u8));
        let b = Board::complete((4, 3), 10.0);
        let e = calibrate_procam_with(&same, &[("wide".to_string(), white(40))], &b, (64, 48), &p, &o).unwrap_err();
        assert!(matches!(e, ProCamError::Size { index: 3, .. }), "{e}");
        assert!(e.to_string().starts_with("view wide: the frames are 40x24"), "{e}");
        // Camera-only frames are searched first: a board not found names the view.
        let e = calibrate_procam_with(&same, &[("cam0".to_string(), white(32))], &b, (64, 48), &p, &o).unwrap_err();
        assert!(matches!(e, ProCamError::Chessboard { index: 3, .. }), "{e}");
        assert!(e.to_string().starts_with("view cam0: "), "{e}");
        let e = calibrate_procam(&same, (4, 3), 0.0, (64, 48), &p, &o).unwrap_err();
        assert!(matches!(e, ProCamError::Square { .. }), "{e}");
    }
}
