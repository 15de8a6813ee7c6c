//! Chessboard views on the virtual rig, for calibration tests.
//!
//! [`render_board_view`] puts a printed chessboard at a known pose in front of
//! a camera–projector pair with known intrinsics and distortion, renders every
//! pattern of a Gray code on it, and returns the frames together with the true
//! corner positions in both devices.
//!
//! # The board frame
//!
//! The board frame has its origin at the first inner corner (index 0 of
//! [`BoardSpec::object_points`]), x along the columns (`c = 0..cols`), y along
//! the rows (`r = 0..rows`), and z = x × y pointing **into** the board, away
//! from the printed face. Inner corner `(r, c)` sits at `(c·s, r·s, 0)` mm for
//! square size `s`. A board facing the camera upright (board x ≈ camera x,
//! board y ≈ camera y) has its z along the camera's z, and then its corner 0 is
//! the inner corner nearest image `(0, 0)`: the same order and origin as
//! [`lumetric::calib::chessboard::detect_chessboard`] returns.
//!
//! The printed area: `cols + 1` × `rows + 1` squares (the square whose
//! top-left corner is at `(−s, −s)` is dark, then they alternate), framed by a
//! white margin of `margin_squares · s`. Beyond the margin the plane carries
//! on as a grey wall (albedo [`WALL_ALBEDO`]).
//!
//! # ChArUco boards
//!
//! With [`BoardSpec::markers`] set the light squares carry ArUco markers, as
//! OpenCV (≥ 4.6) and [`lumetric::calib::charuco`] lay them out: the board
//! has `cols + 1` × `rows + 1` squares, the light ones get markers `0, 1, …`
//! in row-major order, each centred in its square, upright (bit row 0 towards
//! board row 0), a one-bit black border round the dictionary's bits (taken
//! from the same dictionary the detector matches against). ChArUco corner
//! `id` is inner corner `id` of [`BoardSpec::object_points`].
//!
//! # Rendering
//!
//! The virtual rig casts one ray per camera pixel, so the checker is
//! anti-aliased in the albedo itself: near an edge the albedo is the mean of
//! 8 × 8 samples over the pixel's footprint on the board (its Jacobian from
//! the camera model, distortion included). Camera distortion is in the
//! renderer (rays come from [`CameraModel::ray`], which undistorts), and so is
//! the projector's (points are lit through [`CameraModel::project`], which
//! distorts).

use std::sync::Arc;

use lumetric::calib::charuco::{ArucoDictionary, CharucoSpec};
use lumetric::codec::gray::GrayCode;
use lumetric::codec::{Codec, FrameKind};
use lumetric::frames::{Frame, FrameStack};
use lumetric::geom::camera::{CameraModel, Distortion, Pose};
use lumetric::hw::ProCam;
use nalgebra::{Matrix2, Matrix3, Vector2, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::rig::{SimOptions, VirtualRig};
use crate::scene::{Albedo, Material, Plane, Scene, Shape};
use crate::SimError;

/// Albedo of the dark squares.
pub const DARK_ALBEDO: f64 = 0.09;
/// Albedo of the light squares and of the margin.
pub const LIGHT_ALBEDO: f64 = 0.85;
/// Albedo of the plane beyond the board's margin.
pub const WALL_ALBEDO: f64 = 0.35;

/// A printed chessboard, or a ChArUco board with [`BoardSpec::markers`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BoardSpec {
    /// Inner corners `(cols, rows)`, as OpenCV's `patternSize`, e.g. `(9, 7)`.
    pub inner: (usize, usize),
    /// Square edge, mm.
    pub square_mm: f64,
    /// Width of the white frame around the squares, in squares.
    pub margin_squares: f64,
    /// `Some`: ArUco markers in the light squares (a ChArUco board).
    pub markers: Option<Markers>,
}

/// The markers of a ChArUco board ([module docs](self)).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Markers {
    /// Marker side, black border included, mm.
    pub marker_mm: f64,
    /// Their dictionary.
    pub dictionary: ArucoDictionary,
}

impl Default for BoardSpec {
    /// 9 × 7 inner corners, 12 mm squares, a one-square margin (a 144 × 120 mm print).
    fn default() -> Self {
        Self { inner: (9, 7), square_mm: 12.0, margin_squares: 1.0, markers: None }
    }
}

impl BoardSpec {
    /// A ChArUco board of `squares = (cols, rows)` squares (OpenCV's
    /// `(squaresX, squaresY)`) of `square_mm`, `marker_mm` markers of
    /// `dictionary`, a one-square margin.
    #[must_use]
    pub fn charuco(squares: (usize, usize), square_mm: f64, marker_mm: f64, dictionary: ArucoDictionary) -> Self {
        Self {
            inner: (squares.0.saturating_sub(1), squares.1.saturating_sub(1)),
            square_mm,
            margin_squares: 1.0,
            markers: Some(Markers { marker_mm, dictionary }),
        }
    }

    /// The detector's description of this board, for a ChArUco board.
    #[must_use]
    pub fn charuco_spec(&self) -> Option<CharucoSpec> {
        let m = self.markers?;
        Some(CharucoSpec {
            squares: (self.inner.0 + 1, self.inner.1 + 1),
            square_mm: self.square_mm,
            marker_mm: m.marker_mm,
            dictionary: m.dictionary,
        })
    }

    /// The inner corners in the board frame (mm), row-major: index `r·cols + c`
    /// is `[c·square_mm, r·square_mm]` (see the [module docs](self)).
    #[must_use]
    pub fn object_points(&self) -> Vec<[f64; 2]> {
        let (cols, rows) = self.inner;
        (0..rows).flat_map(|r| (0..cols).map(move |c| [c as f64 * self.square_mm, r as f64 * self.square_mm])).collect()
    }

    /// The board frame's bounds of the printed area, margin included:
    /// `(x_min, y_min, x_max, y_max)` mm.
    #[must_use]
    pub fn extent(&self) -> [f64; 4] {
        let s = self.square_mm;
        let m = s * (1.0 + self.margin_squares.max(0.0));
        let (cols, rows) = self.inner;
        [-m, -m, (cols as f64 - 1.0) * s + m, (rows as f64 - 1.0) * s + m]
    }

    /// The centre of the inner corners in the board frame, mm.
    #[must_use]
    pub fn center(&self) -> [f64; 2] {
        let (cols, rows) = self.inner;
        [(cols as f64 - 1.0) * self.square_mm / 2.0, (rows as f64 - 1.0) * self.square_mm / 2.0]
    }

    fn validate(&self) -> Result<(), SimError> {
        let (cols, rows) = self.inner;
        let bad = |reason: String| Err(SimError::Surface { kind: "board", reason });
        if cols < 2 || rows < 2 {
            return bad(format!("{cols}x{rows} inner corners, expected at least 2x2"));
        }
        if !(self.square_mm > 0.0 && self.square_mm.is_finite()) {
            return bad(format!("square is {} mm, expected positive", self.square_mm));
        }
        if !(self.margin_squares >= 0.0 && self.margin_squares.is_finite()) {
            return bad(format!("margin is {} squares, expected >= 0", self.margin_squares));
        }
        if let Some(c) = self.charuco_spec() {
            c.validate().map_err(|e| SimError::Surface { kind: "board", reason: e.to_string() })?;
        }
        Ok(())
    }

    /// The region holding board point `(x, y)` for anti-aliasing: its
    /// [`BoardSpec::cell`] and, inside a marker, the marker cell
    /// (`row·(bits + 2) + col`, border included; `-1` outside markers). Every
    /// region is an axis-aligned rectangle of one albedo, or the margin.
    fn region(&self, x: f64, y: f64) -> (i64, i64, i64) {
        let (i, j) = self.cell(x, y);
        (i, j, self.marker_cell(i, j, x, y).map_or(-1, |(_, r, c, n)| (r * (n + 2) + c) as i64))
    }

    /// Inside the marker of square `(i, j)`: `(id, row, col, bits)` of the
    /// marker cell holding `(x, y)` (rows and columns `0..bits + 2`, the
    /// border included).
    fn marker_cell(&self, i: i64, j: i64, x: f64, y: f64) -> Option<(usize, usize, usize, usize)> {
        let m = self.markers?;
        let spec = self.charuco_spec()?;
        let id = spec.marker_at(usize::try_from(i).ok()?, usize::try_from(j).ok()?)?;
        let s = self.square_mm;
        let gap = 0.5 * (s - m.marker_mm);
        // Square (i, j) spans [(i − 1)·s, i·s] × [(j − 1)·s, j·s].
        let lx = x - ((i - 1) as f64 * s + gap);
        let ly = y - ((j - 1) as f64 * s + gap);
        let n = m.dictionary.marker_bits();
        let cell = m.marker_mm / (n + 2) as f64;
        if !(lx >= 0.0 && ly >= 0.0 && lx < m.marker_mm && ly < m.marker_mm) {
            return None;
        }
        let c = ((lx / cell).floor() as usize).min(n + 1);
        let r = ((ly / cell).floor() as usize).min(n + 1);
        Some((id, r, c, n))
    }

    /// Which constant region holds board point `(x, y)`: the square `(i, j)`
    /// (`i, j ≥ 0`, square `(0, 0)` spans `[−s, 0]²`), `-1` for the margin,
    /// `-2` for the wall.
    fn cell(&self, x: f64, y: f64) -> (i64, i64) {
        let [x0, y0, x1, y1] = self.extent();
        if x < x0 || y < y0 || x >= x1 || y >= y1 {
            return (-2, -2);
        }
        let s = self.square_mm;
        let (cols, rows) = self.inner;
        let i = ((x + s) / s).floor();
        let j = ((y + s) / s).floor();
        if i < 0.0 || j < 0.0 || i > cols as f64 || j > rows as f64 {
            return (-1, -1);
        }
        (i as i64, j as i64)
    }

    /// The albedo of board point `(x, y)` (no anti-aliasing).
    #[must_use]
    pub fn albedo(&self, x: f64, y: f64) -> f64 {
        match self.cell(x, y) {
            (-2, _) => WALL_ALBEDO,
            (-1, _) => LIGHT_ALBEDO,
            (i, j) if (i + j) % 2 == 0 => DARK_ALBEDO,
            (i, j) => match self.marker_cell(i, j, x, y) {
                Some((id, r, c, n)) => {
                    let border = r == 0 || c == 0 || r == n + 1 || c == n + 1;
                    let black =
                        border || self.markers.and_then(|m| m.dictionary.is_black(id, r - 1, c - 1)).unwrap_or(false);
                    if black {
                        DARK_ALBEDO
                    } else {
                        LIGHT_ALBEDO
                    }
                }
                None => LIGHT_ALBEDO,
            },
        }
    }
}

/// The calibration rig: `(camera, projector, projector_from_camera)`.
///
/// As a scanner is built: the projector lights everything the camera sees at
/// the working distances (450–800 mm; [`coverage_poses`] relies on it), so a
/// lit board can reach the camera image's corners.
///
/// - camera: 1280×1024, fx 2600, fy 2602.5 (a 12 mm lens on 4.6 µm pixels),
///   principal point (645.3, 508.7), k1 −0.2, k2 0.25, p1 8·10⁻⁴,
///   p2 −6·10⁻⁴, k3 0 (about 14 px of distortion in the image corners);
/// - projector: 1024×768, fx 1450, fy 1452 (a throw ratio of 1.4), principal
///   point (508.4, 700.0) (near the bottom edge: its image goes up, as a real
///   projector's), k1 0.02;
/// - the projector's centre at (150, 60, 0) mm in the camera frame (a 162 mm
///   baseline), turned so that its image centre falls on the camera axis at
///   600 mm (a rotation of about 15°).
#[must_use]
pub fn calib_rig_models() -> (CameraModel, CameraModel, Pose) {
    let mut camera = CameraModel::pinhole(1280, 1024, 2600.0);
    camera.fy = 2602.5;
    camera.cx = 645.3;
    camera.cy = 508.7;
    camera.distortion = Distortion { k1: -0.2, k2: 0.25, p1: 8e-4, p2: -6e-4, k3: 0.0 };
    let mut projector = CameraModel::pinhole(1024, 768, 1450.0);
    projector.fy = 1452.0;
    projector.cx = 508.4;
    projector.cy = 700.0;
    projector.distortion.k1 = 0.02;
    let from = Vector3::new(150.0, 60.0, 0.0);
    let target = Vector3::new(0.0, 0.0, 600.0);
    // The direction (projector frame) of the ray through the image centre.
    let centre = Vector3::new(
        (f64::from(projector.width) / 2.0 - 0.5 - projector.cx) / projector.fx,
        (f64::from(projector.height) / 2.0 - 0.5 - projector.cy) / projector.fy,
        1.0,
    )
    .normalize();
    let want = (target - from).normalize();
    // Rotate the projector's image-centre ray onto `want`, keeping its x axis
    // horizontal (perpendicular to the camera's y).
    let camera_from_projector = frame_taking(centre, want);
    let pose = Pose::new(camera_from_projector, from).inverse();
    (camera, projector, pose)
}

/// The rotation `R` (camera_from_projector) with `R·d = want` whose projector x
/// axis is perpendicular to the camera's y axis.
fn frame_taking(d: Vector3<f64>, want: Vector3<f64>) -> Matrix3<f64> {
    // In the projector frame, d lies in the y-z plane (d.x ≈ 0 up to the
    // principal point); build the rotation from a pitch about x then a
    // look-at of the tilted frame.
    let pitch = d.y.atan2(d.z); // angle of d above (negative y) the z axis
                                // A look-at frame whose z is `want`, x horizontal.
    let z = want;
    let x = Vector3::y().cross(&z).normalize();
    let y = z.cross(&x);
    let look = Matrix3::from_columns(&[x, y, z]);
    // Tilt by the pitch so that d (not z) points along `want`.
    let rx = nalgebra::Rotation3::from_axis_angle(&Vector3::x_axis(), pitch);
    let r = look * rx.matrix();
    // Correct the small remaining yaw from d.x.
    let got = r * d;
    let fix = nalgebra::Rotation3::rotation_between(&got, &want).map_or_else(Matrix3::identity, |q| *q.matrix());
    fix * r
}

/// `n` camera_from_board poses for [`BoardSpec::default`]; see [`board_poses_for`].
#[must_use]
pub fn board_poses(n: usize, seed: u64) -> Vec<Pose> {
    let (camera, projector, projector_from_camera) = calib_rig_models();
    board_poses_for(&BoardSpec::default(), &camera, &projector, &projector_from_camera, n, seed)
}

/// `n` camera_from_board poses with the whole printed board (margin included)
/// seen by the camera and lit by the projector, at least 10 px inside both
/// images: the board centre 450–700 mm from the camera and up to ±40 mm off
/// its axis, tilted by 0–35° about x and about y (at least 20° in all), turned
/// by up to ±10° about z. Poses that do not fit are drawn again; fewer than
/// `n` come back only if 1000·n draws did not find them (an unusable rig).
#[must_use]
pub fn board_poses_for(
    spec: &BoardSpec,
    camera: &CameraModel,
    projector: &CameraModel,
    projector_from_camera: &Pose,
    n: usize,
    seed: u64,
) -> Vec<Pose> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut out = Vec::with_capacity(n);
    let [cx, cy] = spec.center();
    for _ in 0..n.saturating_mul(1000) {
        if out.len() == n {
            break;
        }
        let sign = |r: &mut ChaCha8Rng| if r.gen_bool(0.5) { 1.0 } else { -1.0 };
        let ax = sign(&mut rng) * rng.gen_range(0.0..35.0f64);
        let ay = sign(&mut rng) * rng.gen_range(0.0..35.0f64);
        if ax.hypot(ay) < 20.0 {
            continue;
        }
        let az = rng.gen_range(-10.0..10.0f64);
        let dist = rng.gen_range(450.0..700.0);
        let off = Vector3::new(rng.gen_range(-40.0..40.0), rng.gen_range(-40.0..40.0), 0.0);
        let rot = nalgebra::Rotation3::from_axis_angle(&Vector3::z_axis(), az.to_radians())
            * nalgebra::Rotation3::from_axis_angle(&Vector3::y_axis(), ay.to_radians())
            * nalgebra::Rotation3::from_axis_angle(&Vector3::x_axis(), ax.to_radians());
        let r = *rot.matrix();
        let centre_cam = Vector3::new(0.0, 0.0, dist) + off;
        let t = centre_cam - r * Vector3::new(cx, cy, 0.0);
        let pose = Pose::new(r, t);
        if fully_visible(spec, camera, projector, projector_from_camera, &pose, 10.0) {
            out.push(pose);
        }
    }
    out
}

/// True when the printed board (margin included) at `camera_from_board` faces
/// both devices and lies at least `inset` px inside both images.
#[must_use]
pub fn fully_visible(
    spec: &BoardSpec,
    camera: &CameraModel,
    projector: &CameraModel,
    projector_from_camera: &Pose,
    camera_from_board: &Pose,
    inset: f64,
) -> bool {
    fully_lit(spec, projector, projector_from_camera, camera_from_board, inset)
        && outline_inside(spec, camera, &Pose::identity(), camera_from_board, inset)
}

/// True when the printed board (margin included) at `camera_from_board` faces
/// both devices and lies at least `inset` px inside the projector's image
/// (lit all over; the camera may see only a part of it).
#[must_use]
pub fn fully_lit(
    spec: &BoardSpec,
    projector: &CameraModel,
    projector_from_camera: &Pose,
    camera_from_board: &Pose,
    inset: f64,
) -> bool {
    // The printed face looks along −z of the board; both devices must be on that side.
    let normal = camera_from_board.transform_vector(&-Vector3::z());
    let origin = camera_from_board.translation;
    let proj_centre = projector_from_camera.inverse().translation;
    if normal.dot(&-origin) <= 0.0 || normal.dot(&(proj_centre - origin)) <= 0.0 {
        return false;
    }
    outline_inside(spec, projector, projector_from_camera, camera_from_board, inset)
}

/// True when the printed board's outline, sampled densely (distortion bends
/// straight edges), lands at least `inset` px inside the image of `device`,
/// whose pose is `device_from_camera`.
fn outline_inside(
    spec: &BoardSpec,
    device: &CameraModel,
    device_from_camera: &Pose,
    camera_from_board: &Pose,
    inset: f64,
) -> bool {
    let [x0, y0, x1, y1] = spec.extent();
    let steps = 16;
    let (w, h) = (f64::from(device.width) - 1.0 - inset, f64::from(device.height) - 1.0 - inset);
    (0..steps).all(|k| {
        let f = k as f64 / steps as f64;
        [(x0 + f * (x1 - x0), y0), (x1, y0 + f * (y1 - y0)), (x1 - f * (x1 - x0), y1), (x0, y1 - f * (y1 - y0))]
            .iter()
            .all(|&(x, y)| {
                let pc = camera_from_board.transform_point(&Vector3::new(x, y, 0.0));
                device
                    .project(&device_from_camera.transform_point(&pc))
                    .is_some_and(|p| p.x >= inset && p.y >= inset && p.x <= w && p.y <= h)
            })
    })
}

/// A board rotation: turned by `az` about the camera's z after a tilt of
/// `tilt` about the in-plane axis at angle `dir` (radians).
fn tilted(tilt: f64, dir: f64, az: f64) -> Matrix3<f64> {
    let rot = nalgebra::Rotation3::from_axis_angle(&Vector3::z_axis(), az)
        * nalgebra::Rotation3::new(Vector3::new(tilt * dir.cos(), tilt * dir.sin(), 0.0));
    *rot.matrix()
}

/// The camera_from_board pose with rotation `r` whose inner-corner centre
/// lies on the ray of camera pixel `(u, v)` at depth `dist` mm (`None`
/// when the pixel has no ray).
fn centred_on_pixel(
    spec: &BoardSpec,
    camera: &CameraModel,
    u: f64,
    v: f64,
    dist: f64,
    r: Matrix3<f64>,
) -> Option<Pose> {
    let ray = camera.ray(u, v)?;
    let centre = ray.dir * (dist / ray.dir.z);
    let [bx, by] = spec.center();
    Some(Pose::new(r, centre - r * Vector3::new(bx, by, 0.0)))
}

/// `n` camera_from_board poses for a calibration that measures the camera's
/// distortion over its whole image: the printed board (margin included) lit
/// by the projector everywhere (at least 10 px inside its image) and facing
/// both devices, but allowed to run off the camera image, so that its inner
/// corners reach the image's corners and edges. Calibrate such views with
/// [`lumetric::calib::procam::Board::partial`].
///
/// Pose `k` aims at target `k mod 10`: the image centre (twice), then the four
/// corners, then the four edge midpoints. The board centre lies 450–750 mm
/// away on the ray of a pixel from 0.6 to 1.1 of the way from the image
/// centre to the target (within 0.15 of the centre for a centre view),
/// tilted by 25–45° — about an axis across the direction to the target
/// (±30°) off the centre, in a random direction at it — and turned by up
/// to ±10° about z;
/// of 400 draws, the one whose inner corners inside the image (at least 15 px
/// from its border, at least 24 of them) come nearest the target is kept — a
/// centre view must show the whole board. Reproducible for a `seed`; fewer
/// than `n` come back only if no draw fits (a projector that does not cover
/// the camera).
#[must_use]
pub fn coverage_poses(
    spec: &BoardSpec,
    camera: &CameraModel,
    projector: &CameraModel,
    projector_from_camera: &Pose,
    n: usize,
    seed: u64,
) -> Vec<Pose> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let (w, h) = (f64::from(camera.width) - 1.0, f64::from(camera.height) - 1.0);
    let (mw, mh) = (w / 2.0, h / 2.0);
    let targets = [(mw, mh), (mw, mh), (0.0, 0.0), (w, 0.0), (0.0, h), (w, h), (mw, 0.0), (w, mh), (mw, h), (0.0, mh)];
    let inset = 15.0;
    let in_image = |p: &Vector2<f64>| p.x >= inset && p.y >= inset && p.x <= w - inset && p.y <= h - inset;
    let mut out = Vec::with_capacity(n);
    for k in 0..n {
        let (tu, tv) = targets[k % targets.len()];
        let centre_view = (tu, tv) == (mw, mh);
        let mut best: Option<(f64, Pose)> = None;
        for _ in 0..400 {
            let tilt = rng.gen_range(25.0..45.0f64).to_radians();
            // Off the centre, the board turns about an axis across the direction to
            // its target (±30°): foreshortened along the image radius, which
            // tells the principal point from a rotation.
            let across = (tv - mh).atan2(tu - mw) + std::f64::consts::FRAC_PI_2;
            let flip = if rng.gen_bool(0.5) { std::f64::consts::PI } else { 0.0 };
            let dir = if centre_view {
                rng.gen_range(0.0..std::f64::consts::TAU)
            } else {
                across + flip + rng.gen_range(-30.0..30.0f64).to_radians()
            };
            let az = rng.gen_range(-10.0..10.0f64).to_radians();
            let r = tilted(tilt, dir, az);
            let dist = rng.gen_range(450.0..750.0);
            let f = if centre_view { rng.gen_range(0.0..0.15) } else { rng.gen_range(0.6..1.1) };
            let (u, v) = (mw + f * (tu - mw), mh + f * (tv - mh));
            let Some(pose) = centred_on_pixel(spec, camera, u, v, dist, r) else { continue };
            if !fully_lit(spec, projector, projector_from_camera, &pose, 10.0) {
                continue;
            }
            if centre_view && !fully_visible(spec, camera, projector, projector_from_camera, &pose, 10.0) {
                continue;
            }
            let seen: Vec<Vector2<f64>> = spec
                .object_points()
                .iter()
                .filter_map(|&[x, y]| camera.project(&pose.transform_point(&Vector3::new(x, y, 0.0))))
                .filter(in_image)
                .collect();
            if seen.len() < 24 {
                continue;
            }
            let score = if centre_view {
                rng.gen_range(0.0..1.0)
            } else {
                seen.iter().map(|p| (p.x - tu).hypot(p.y - tv)).fold(f64::INFINITY, f64::min)
            };
            if best.as_ref().is_none_or(|(b, _)| score < *b) {
                best = Some((score, pose));
            }
        }
        if let Some((_, pose)) = best {
            out.push(pose);
        }
    }
    out
}

/// One rendered chessboard view.
#[derive(Debug, Clone)]
pub struct BoardCapture {
    /// Every frame of the codec, in [`Codec::frames`] order.
    pub frames: FrameStack,
    /// What each frame is.
    pub kinds: Vec<FrameKind>,
    /// The frame under full white projector light (the detector's input).
    pub white: Frame,
    /// The true inner corners in the camera image (px, distortion applied), in
    /// [`BoardSpec::object_points`] order.
    pub truth_corners_camera: Vec<[f64; 2]>,
    /// The true inner corners in the projector image (px, distortion applied).
    pub truth_corners_projector: Vec<[f64; 2]>,
    /// The board's pose.
    pub camera_from_board: Pose,
}

/// The true image positions of the inner corners in the camera and the projector.
#[must_use]
pub fn truth_corners(
    spec: &BoardSpec,
    camera: &CameraModel,
    projector: &CameraModel,
    projector_from_camera: &Pose,
    camera_from_board: &Pose,
) -> (Vec<[f64; 2]>, Vec<[f64; 2]>) {
    let mut cam = Vec::new();
    let mut proj = Vec::new();
    for [x, y] in spec.object_points() {
        let pc = camera_from_board.transform_point(&Vector3::new(x, y, 0.0));
        let pp = projector_from_camera.transform_point(&pc);
        let c = camera.project(&pc).map_or([f64::NAN; 2], |v| [v.x, v.y]);
        let p = projector.project(&pp).map_or([f64::NAN; 2], |v| [v.x, v.y]);
        cam.push(c);
        proj.push(p);
    }
    (cam, proj)
}

/// The anti-aliased chessboard albedo of a board at `camera_from_board`, seen by `camera`.
fn board_albedo(spec: BoardSpec, camera: CameraModel, camera_from_board: Pose) -> Albedo {
    let board_from_camera = camera_from_board.inverse();
    let f = move |p: &Vector3<f64>| -> f64 {
        let q = board_from_camera.transform_point(p);
        let (x, y) = (q.x, q.y);
        // A conservative footprint: a pixel covers at most ~1.5·z/f mm at the tilts used.
        let rho = 2.5 * p.z.abs() / camera.fx.min(camera.fy);
        let c = spec.region(x, y);
        let uniform = [(-rho, -rho), (rho, -rho), (-rho, rho), (rho, rho)]
            .iter()
            .all(|&(dx, dy)| spec.region(x + dx, y + dy) == c);
        if uniform {
            return spec.albedo(x, y);
        }
        // d(u, v)/d(x, y) by central differences through the full camera model.
        let project = |x: f64, y: f64| camera.project(&camera_from_board.transform_point(&Vector3::new(x, y, 0.0)));
        let h = 0.05;
        let (Some(px0), Some(px1), Some(py0), Some(py1)) =
            (project(x - h, y), project(x + h, y), project(x, y - h), project(x, y + h))
        else {
            return spec.albedo(x, y);
        };
        let j = Matrix2::from_columns(&[(px1 - px0) / (2.0 * h), (py1 - py0) / (2.0 * h)]);
        let Some(inv) = j.try_inverse() else { return spec.albedo(x, y) };
        // Box filter over the pixel square [−½, ½]², mapped onto the board.
        const N: usize = 8;
        let mut sum = 0.0;
        for a in 0..N {
            for b in 0..N {
                let du = (a as f64 + 0.5) / N as f64 - 0.5;
                let dv = (b as f64 + 0.5) / N as f64 - 0.5;
                let d = inv * Vector2::new(du, dv);
                sum += spec.albedo(x + d.x, y + d.y);
            }
        }
        sum / (N * N) as f64
    };
    Albedo::Function(Arc::new(f))
}

/// The virtual rig `(camera, projector, projector_from_camera)` looking at the board
/// of `spec` at `camera_from_board` (the scene [`render_board_view`] renders): show it
/// any pattern, e.g. from `lumetric scan --virtual --calibration`.
///
/// Errors: an ill-formed spec or device model.
pub fn board_rig(
    spec: &BoardSpec,
    camera: &CameraModel,
    projector: &CameraModel,
    projector_from_camera: &Pose,
    camera_from_board: &Pose,
    opts: &SimOptions,
) -> Result<VirtualRig, SimError> {
    spec.validate()?;
    let plane =
        Plane { point: camera_from_board.translation, normal: camera_from_board.transform_vector(&-Vector3::z()) };
    let material = Material::with_albedo(board_albedo(*spec, *camera, *camera_from_board));
    let scene = Scene::new().with(Shape::Plane(plane), material)?;
    VirtualRig::new(scene, *camera, *projector, *projector_from_camera, opts.clone())
}

/// Renders a chessboard view: the board of `spec` at `camera_from_board` on
/// the rig `(camera, projector, projector_from_camera)`, one frame per
/// pattern of `codec` (in [`Codec::frames`] order: white, black, then the
/// Gray bits with their inverses, columns and rows as the codec codes them).
///
/// Errors: an ill-formed spec or device model, a codec made for another
/// projector size, a codec without a white frame.
pub fn render_board_view(
    spec: &BoardSpec,
    camera: &CameraModel,
    projector: &CameraModel,
    projector_from_camera: &Pose,
    camera_from_board: &Pose,
    codec: &GrayCode,
    opts: &SimOptions,
) -> Result<BoardCapture, SimError> {
    spec.validate()?;
    if codec.projector_size() != (projector.width, projector.height) {
        let (w, h) = codec.projector_size();
        return Err(SimError::Device {
            device: "projector",
            reason: format!(
                "the codec is made for a {w}x{h} projector, the projector is {}x{}",
                projector.width, projector.height
            ),
        });
    }
    let mut rig = board_rig(spec, camera, projector, projector_from_camera, camera_from_board, opts)?;
    let kinds = codec.frames();
    let device = |e: lumetric::hw::HwError| SimError::Device { device: "camera", reason: e.to_string() };
    let mut frames = Vec::with_capacity(kinds.len());
    for kind in &kinds {
        frames.push(rig.capture(&codec.pattern(kind)).map_err(device)?);
    }
    let white_at = kinds
        .iter()
        .position(|k| *k == FrameKind::White)
        .ok_or_else(|| SimError::Device { device: "projector", reason: "the codec has no white frame".to_string() })?;
    let white = frames[white_at].clone();
    let frames = FrameStack::from_frames(frames, &[])
        .map_err(|e| SimError::Device { device: "camera", reason: e.to_string() })?;
    let (truth_corners_camera, truth_corners_projector) =
        truth_corners(spec, camera, projector, projector_from_camera, camera_from_board);
    Ok(BoardCapture {
        frames,
        kinds,
        white,
        truth_corners_camera,
        truth_corners_projector,
        camera_from_board: *camera_from_board,
    })
}

/// `n` camera_from_board poses for camera-only views (no projector needed):
/// the whole printed board (margin included) inside the camera image, at
/// least 10 px from its border, its centre at a distance where the printed
/// board spans 35–55 % of the image width (big in the image), tilted by 20–40° in a random direction and
/// turned by up to ±10° about z. Pose `k` goes toward target `k mod 8` of the
/// image's four corners then its four edge midpoints: of 300 random draws the
/// one whose inner corners come nearest that target is kept. Reproducible for a
/// `seed`; fewer than `n` come back only if no draw fits (a camera too small
/// for the board).
#[must_use]
pub fn camera_only_poses(spec: &BoardSpec, camera: &CameraModel, n: usize, seed: u64) -> Vec<Pose> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let (w, h) = (f64::from(camera.width) - 1.0, f64::from(camera.height) - 1.0);
    let targets = [(0.0, 0.0), (w, 0.0), (0.0, h), (w, h), (w / 2.0, 0.0), (w, h / 2.0), (w / 2.0, h), (0.0, h / 2.0)];
    let [x0, _, x1, _] = spec.extent();
    let inset = 10.0;
    let span = |frac: f64| camera.fx * (x1 - x0) / (frac * f64::from(camera.width));
    let (near, far) = (span(0.55), span(0.35));
    let mut out = Vec::with_capacity(n);
    for k in 0..n {
        let (tu, tv) = targets[k % targets.len()];
        let mut best: Option<(f64, Pose)> = None;
        for _ in 0..300 {
            let tilt = rng.gen_range(20.0..40.0f64).to_radians();
            let dir = rng.gen_range(0.0..std::f64::consts::TAU);
            let az = rng.gen_range(-10.0..10.0f64).to_radians();
            let r = tilted(tilt, dir, az);
            let dist = rng.gen_range(near..far);
            // The board centre on the ray of a pixel between the image centre and the target.
            let f = rng.gen_range(0.3..1.0);
            let (u, v) = (w / 2.0 + f * (tu - w / 2.0), h / 2.0 + f * (tv - h / 2.0));
            let Some(pose) = centred_on_pixel(spec, camera, u, v, dist, r) else { continue };
            let normal = pose.transform_vector(&-Vector3::z());
            if normal.dot(&-pose.translation) <= 0.0 {
                continue;
            }
            if !outline_inside(spec, camera, &Pose::identity(), &pose, inset) {
                continue;
            }
            // How near the target the inner corners (the measured points) come.
            let score = spec
                .object_points()
                .iter()
                .filter_map(|&[x, y]| camera.project(&pose.transform_point(&Vector3::new(x, y, 0.0))))
                .map(|p| (p.x - tu).hypot(p.y - tv))
                .fold(f64::INFINITY, f64::min);
            if best.as_ref().is_none_or(|(b, _)| score < *b) {
                best = Some((score, pose));
            }
        }
        if let Some((_, pose)) = best {
            out.push(pose);
        }
    }
    out
}

/// The true inner corners of the board at `camera_from_board` in the camera
/// image (px, distortion applied), in [`BoardSpec::object_points`] order
/// (NaN for a corner behind the camera).
#[must_use]
pub fn camera_truth_corners(spec: &BoardSpec, camera: &CameraModel, camera_from_board: &Pose) -> Vec<[f64; 2]> {
    spec.object_points()
        .iter()
        .map(|&[x, y]| {
            camera
                .project(&camera_from_board.transform_point(&Vector3::new(x, y, 0.0)))
                .map_or([f64::NAN; 2], |v| [v.x, v.y])
        })
        .collect()
}

/// Renders a camera-only view of the board of `spec` at `camera_from_board`:
/// one frame of the board under uniform light, no projector (a chessboard
/// photographed for camera calibration). The light is `opts.ambient`
/// (radiance units as in [`SimOptions`]: `1.0` lights an albedo-1 surface to
/// `exposure_dn`, as full white from the projector does one facing it), so
/// pass a strong one, e.g. `ambient: 1.0`; everything else of `opts` (noise,
/// exposure, bit depth, seed) applies as in [`VirtualRig`]. The true corners
/// are [`camera_truth_corners`].
///
/// Errors: an ill-formed spec, camera model or options.
pub fn render_camera_view(
    spec: &BoardSpec,
    camera: &CameraModel,
    camera_from_board: &Pose,
    opts: &SimOptions,
) -> Result<Frame, SimError> {
    spec.validate()?;
    let plane =
        Plane { point: camera_from_board.translation, normal: camera_from_board.transform_vector(&-Vector3::z()) };
    let material = Material::with_albedo(board_albedo(*spec, *camera, *camera_from_board));
    let scene = Scene::new().with(Shape::Plane(plane), material)?;
    // A small projector at the camera, facing away and dark: the board gets the ambient light only.
    let projector = CameraModel::pinhole(16, 16, 20.0);
    let away = Pose::new(
        *nalgebra::Rotation3::from_axis_angle(&Vector3::y_axis(), std::f64::consts::PI).matrix(),
        Vector3::zeros(),
    );
    let opts = SimOptions { black_level: 0.0, global_fraction: 0.0, ..opts.clone() };
    let mut rig = VirtualRig::new(scene, *camera, projector, away, opts)?;
    rig.capture(&lumetric::Image::new(16, 16, 0u8))
        .map_err(|e| SimError::Device { device: "camera", reason: e.to_string() })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn object_points_are_row_major_from_the_origin() {
        let spec = BoardSpec { inner: (4, 3), square_mm: 10.0, margin_squares: 0.5, markers: None };
        let p = spec.object_points();
        assert_eq!(p.len(), 12);
        assert_eq!(p[0], [0.0, 0.0]);
        assert_eq!(p[1], [10.0, 0.0]);
        assert_eq!(p[4], [0.0, 10.0]);
        assert_eq!(p[11], [30.0, 20.0]);
    }

    #[test]
    fn checker_alternates_and_has_a_margin() {
        let spec = BoardSpec::default();
        let s = spec.square_mm;
        assert_eq!(spec.albedo(-0.5 * s, -0.5 * s), DARK_ALBEDO);
        assert_eq!(spec.albedo(0.5 * s, -0.5 * s), LIGHT_ALBEDO);
        assert_eq!(spec.albedo(0.5 * s, 0.5 * s), DARK_ALBEDO);
        assert_eq!(spec.albedo(-1.5 * s, 0.0), LIGHT_ALBEDO, "margin");
        assert_eq!(spec.albedo(-2.5 * s, 0.0), WALL_ALBEDO, "wall");
        // The last square (cols, rows) is dark for 9x7: (9 + 7) even.
        assert_eq!(spec.albedo(8.5 * s, 6.5 * s), DARK_ALBEDO);
    }

    #[test]
    fn rig_models_look_like_a_real_rig() {
        let (camera, projector, pose) = calib_rig_models();
        let baseline = pose.inverse().translation.norm();
        assert!((150.0..=200.0).contains(&baseline), "baseline {baseline}");
        let angle = pose.rotation_angle().to_degrees();
        assert!((10.0..=17.0).contains(&angle), "rotation {angle}°");
        // The projector's image centre lands on the camera axis at 600 mm.
        let p = projector.project(&pose.transform_point(&Vector3::new(0.0, 0.0, 600.0))).unwrap();
        assert!((p.x - 511.5).abs() < 3.0 && (p.y - 383.5).abs() < 3.0, "{p:?}");
        assert!(camera.distortion.k1 < -0.1 && projector.cy > 0.85 * f64::from(projector.height));
    }

    #[test]
    fn camera_only_poses_reach_the_corners_and_render() {
        let (camera, _, _) = calib_rig_models();
        let spec = BoardSpec::default();
        let poses = camera_only_poses(&spec, &camera, 8, 5);
        assert_eq!(poses.len(), 8);
        assert_eq!(poses, camera_only_poses(&spec, &camera, 8, 5));
        let (w, h) = (f64::from(camera.width) - 1.0, f64::from(camera.height) - 1.0);
        for (k, p) in poses.iter().enumerate() {
            let centre = p.transform_point(&Vector3::new(spec.center()[0], spec.center()[1], 0.0));
            let [x0, _, x1, _] = spec.extent();
            let width_px = camera.fx * (x1 - x0) / centre.z;
            assert!((0.35 * 1280.0..=0.55 * 1280.0).contains(&width_px), "{centre:?}");
            let tilt = p.transform_vector(&Vector3::z()).z.acos().to_degrees();
            assert!((19.0..=41.0).contains(&tilt), "tilt {tilt}°");
            let c = camera_truth_corners(&spec, &camera, p);
            assert!(c.iter().all(|q| q[0] > 0.0 && q[1] > 0.0 && q[0] < w && q[1] < h));
            if k < 4 {
                // The corner views' inner corners come within 20 % of the image diagonal of their corner.
                let (tu, tv) = [(0.0, 0.0), (w, 0.0), (0.0, h), (w, h)][k];
                let near = c.iter().map(|q| (q[0] - tu).hypot(q[1] - tv)).fold(f64::INFINITY, f64::min);
                assert!(near < 0.2 * w.hypot(h), "view {k}: nearest corner {near} px from its target");
            }
        }
        // A rendered view has the checker where the truth says: light and dark squares about corner 0.
        let opts = SimOptions { ambient: 1.0, ..SimOptions::default() };
        let frame = render_camera_view(&spec, &camera, &poses[0], &opts).unwrap();
        let img = frame.to_f32();
        let s = spec.square_mm;
        let at = |x: f64, y: f64| {
            let q = camera.project(&poses[0].transform_point(&Vector3::new(x, y, 0.0))).unwrap();
            *img.get(q.x.round() as usize, q.y.round() as usize).unwrap()
        };
        // Square (1, 1) (between corners 0 and cols + 1) is dark, its neighbour above light, as the albedo says.
        let (dark, light) = (at(0.5 * s, 0.5 * s), at(0.5 * s, -0.5 * s));
        assert!(light > 100.0 && dark < 60.0, "light {light} dark {dark}");
    }

    #[test]
    fn the_projector_lights_the_whole_camera_image() {
        let (camera, projector, pfc) = calib_rig_models();
        let (w, h) = (f64::from(camera.width) - 1.0, f64::from(camera.height) - 1.0);
        for z in [450.0, 600.0, 800.0] {
            for (u, v) in [(0.0, 0.0), (w, 0.0), (0.0, h), (w, h), (w / 2.0, h / 2.0)] {
                let ray = camera.ray(u, v).unwrap();
                let p = projector.project(&pfc.transform_point(&(ray.dir * (z / ray.dir.z)))).unwrap();
                let inside = p.x > 0.0 && p.y > 0.0 && p.x < 1023.0 && p.y < 767.0;
                assert!(inside, "camera pixel ({u}, {v}) at {z} mm is projector {p:?}");
            }
        }
    }

    #[test]
    fn coverage_poses_are_lit_and_reach_the_image_corners() {
        let (camera, projector, pfc) = calib_rig_models();
        let spec = BoardSpec::default();
        let poses = coverage_poses(&spec, &camera, &projector, &pfc, 10, 9);
        assert_eq!(poses.len(), 10);
        assert_eq!(poses, coverage_poses(&spec, &camera, &projector, &pfc, 10, 9));
        let (w, h) = (f64::from(camera.width) - 1.0, f64::from(camera.height) - 1.0);
        let mut off = 0;
        for (k, p) in poses.iter().enumerate() {
            assert!(fully_lit(&spec, &projector, &pfc, p, 10.0), "pose {k} not lit all over");
            let c = camera_truth_corners(&spec, &camera, p);
            let seen = c.iter().filter(|q| q[0] >= 15.0 && q[1] >= 15.0 && q[0] <= w - 15.0 && q[1] <= h - 15.0);
            if k < 2 {
                assert!(fully_visible(&spec, &camera, &projector, &pfc, p, 10.0), "centre pose {k}");
            } else if k < 6 {
                // Some inner corner within 60 px of its image corner, and the board runs off the image.
                let (tu, tv) = [(0.0, 0.0), (w, 0.0), (0.0, h), (w, h)][k - 2];
                let near = seen.clone().map(|q| (q[0] - tu).hypot(q[1] - tv)).fold(f64::INFINITY, f64::min);
                assert!(near < 60.0, "pose {k}: nearest corner {near} px from its target");
            }
            if k >= 2 && seen.count() < 63 {
                off += 1;
            }
        }
        assert!(off >= 3, "only {off} of the edge and corner poses run off the image");
    }

    #[test]
    fn poses_are_visible_varied_and_reproducible() {
        let (camera, projector, pose) = calib_rig_models();
        let spec = BoardSpec::default();
        let poses = board_poses(8, 3);
        assert_eq!(poses.len(), 8);
        assert_eq!(poses, board_poses(8, 3));
        assert_ne!(poses, board_poses(8, 4));
        for p in &poses {
            assert!(fully_visible(&spec, &camera, &projector, &pose, p, 10.0));
            let centre = p.transform_point(&Vector3::new(spec.center()[0], spec.center()[1], 0.0));
            assert!((450.0..=700.0).contains(&centre.z), "{centre:?}");
            let tilt = p.transform_vector(&Vector3::z()).z.acos().to_degrees();
            assert!((19.0..=50.0).contains(&tilt), "tilt {tilt}°");
            let (c, _) = truth_corners(&spec, &camera, &projector, &pose, p);
            // Corner 0 is the inner corner nearest image (0, 0).
            let d0 = c[0][0].hypot(c[0][1]);
            assert!(c.iter().all(|q| q[0].hypot(q[1]) >= d0));
        }
    }
}
