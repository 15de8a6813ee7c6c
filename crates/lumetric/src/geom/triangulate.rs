//! Triangulation of correspondences into 3D points, and the surfaces built from them.
//!
//! Two methods, both in the camera frame (mm):
//!
//! - **column**: the undistorted camera ray through a pixel meets the plane of its
//!   decoded projector column ([`column_plane`], [`triangulate_column`]);
//! - **midpoint**: when rows and columns are both decoded, the midpoint of the closest
//!   approach of the camera ray and the projector ray ([`triangulate_midpoint`]),
//!   which also yields the gap between the rays, a check on calibration and decoding.
//!
//! [`triangulate`] runs either over a whole [`Correspondence`] in parallel, row by
//! row; [`point_cloud`], [`grid_mesh`] and [`depth_image`] turn its [`PointMap`] into
//! results.

use nalgebra::Vector3;
use rayon::prelude::*;

use super::camera::{CameraModel, Projection, Ray};
use super::rig::{Rig, RigError};
use crate::cloud::{Mesh, PointCloud};
use crate::codec::{Correspondence, Status};
use crate::image::Image;

/// Projector x residual (px) below which the column refinement stops.
const COLUMN_TOLERANCE_PX: f64 = 1e-9;
/// Largest accepted projector x residual (px) after refinement.
const COLUMN_ACCEPT_PX: f64 = 1e-6;
/// Newton steps for the column refinement with a distorted projector; it converges
/// quadratically from the plane estimate, 2–3 steps are typical.
const COLUMN_MAX_STEPS: usize = 10;

/// A plane `normal · x + offset = 0` (mm).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Plane {
    /// Normal vector (unit length from [`column_plane`]).
    pub normal: Vector3<f64>,
    /// Offset, mm times |normal|.
    pub offset: f64,
}

impl Plane {
    /// `normal · p + offset`: the signed distance when the normal has unit length.
    #[must_use]
    #[inline]
    pub fn eval(&self, p: &Vector3<f64>) -> f64 {
        self.normal.dot(p) + self.offset
    }

    fn lerp(&self, other: &Plane, t: f64) -> Plane {
        Plane { normal: self.normal.lerp(&other.normal, t), offset: self.offset + (other.offset - self.offset) * t }
    }
}

/// The projector ray through `(u, v)` with an unnormalised direction (pinhole:
/// `(x, y, 1)`), in the projector frame. Unnormalised rays make the column planes
/// linear in the column for undistorted projectors, so planes interpolate exactly.
fn projector_ray_raw(projector: &CameraModel, u: f64, v: f64) -> Option<(Vector3<f64>, Vector3<f64>)> {
    let n = projector.undistort_pixel(u, v)?;
    Some(match projector.projection {
        Projection::Pinhole => (Vector3::zeros(), Vector3::new(n.x, n.y, 1.0)),
        Projection::Telecentric => (Vector3::new(n.x, n.y, 0.0), Vector3::z()),
    })
}

/// The plane through the projector rays at `(proj_x, v0)` and `(proj_x, v1)`, in the
/// camera frame, not normalised.
fn column_plane_raw(rig: &Rig, proj_x: f64, v0: f64, v1: f64) -> Option<Plane> {
    let (o1, d1) = projector_ray_raw(&rig.projector, proj_x, v0)?;
    let (o2, d2) = projector_ray_raw(&rig.projector, proj_x, v1)?;
    // Pinhole: common origin, the plane spans both directions. Telecentric: parallel
    // directions, the plane spans the direction and the step between the origins.
    let normal_p = d1.cross(&d2) + (o2 - o1).cross(&d1);
    if normal_p.norm_squared().is_nan() || normal_p.norm_squared() <= 1e-30 {
        return None;
    }
    let offset_p = -normal_p.dot(&o1);
    let pose = &rig.projector_from_camera;
    // n_p·(R x + t) + o_p = (Rᵀ n_p)·x + (n_p·t + o_p)
    Some(Plane { normal: pose.rotation.transpose() * normal_p, offset: normal_p.dot(&pose.translation) + offset_p })
}

/// The plane, in the camera frame, containing the projector rays through
/// `(proj_x, v)` for all `v`, built from the rays at `v = 0` and `v = height − 1`.
///
/// Exact for an undistorted projector, pinhole or telecentric. With projector
/// distortion a column is a curved surface and this plane only approximates it;
/// [`triangulate_column`] corrects for that. `None` if the rays are degenerate.
#[must_use]
pub fn column_plane(rig: &Rig, proj_x: f64) -> Option<Plane> {
    let v1 = f64::from(rig.projector.height.saturating_sub(1)).max(1.0);
    let p = column_plane_raw(rig, proj_x, 0.0, v1)?;
    let n = p.normal.norm();
    Some(Plane { normal: p.normal / n, offset: p.offset / n })
}

/// Where `ray` meets `plane`; `None` if they are parallel or the meeting point lies
/// behind the ray's origin (`t <= 0`).
#[must_use]
#[inline]
pub fn intersect_ray_plane(ray: &Ray, plane: &Plane) -> Option<Vector3<f64>> {
    let denom = plane.normal.dot(&ray.dir);
    if denom.is_nan() || denom.abs() <= 1e-12 * plane.normal.norm() {
        return None;
    }
    let t = -plane.eval(&ray.origin) / denom;
    (t > 0.0 && t.is_finite()).then(|| ray.at(t))
}

/// Projector x of a camera-frame point, through the projector's distortion.
#[inline]
fn projector_x(rig: &Rig, p_cam: &Vector3<f64>) -> Option<f64> {
    let p_proj = rig.projector_from_camera.transform_point(p_cam);
    rig.projector.project(&p_proj).map(|px| px.x)
}

/// Moves `x0` along `ray` until it projects exactly onto projector column `proj_x`
/// (Newton on the ray parameter with a numerical derivative). Needed only when the
/// projector has distortion, where the column plane is an approximation.
fn refine_on_column(rig: &Rig, ray: &Ray, x0: Vector3<f64>, proj_x: f64) -> Option<Vector3<f64>> {
    let mut t = (x0 - ray.origin).dot(&ray.dir);
    let mut residual = f64::INFINITY;
    for _ in 0..COLUMN_MAX_STEPS {
        residual = projector_x(rig, &ray.at(t))? - proj_x;
        if residual.abs() < COLUMN_TOLERANCE_PX {
            break;
        }
        let h = 1e-6 * t.abs().max(1.0);
        let slope = (projector_x(rig, &ray.at(t + h))? - proj_x - residual) / h;
        if slope.is_nan() || slope.abs() <= 1e-15 {
            return None;
        }
        t -= residual / slope;
    }
    (residual.abs() < COLUMN_ACCEPT_PX && t > 0.0).then(|| ray.at(t))
}

/// Triangulates camera pixel `(cam_u, cam_v)` with projector column `proj_x`: the
/// undistorted camera ray meets the column's plane. With projector distortion the
/// plane point is then refined along the camera ray until it projects onto `proj_x`
/// exactly (to 1e-9 px), so the result is exact for distorted projectors too.
/// `None` if a ray cannot be formed, is parallel to the plane, or the point lies
/// behind the camera.
///
/// ```
/// use lumetric::geom::{rig::Rig, triangulate::triangulate_column, CameraModel, Pose};
/// use nalgebra::{Matrix3, Vector3};
///
/// let rig = Rig {
///     camera: CameraModel::pinhole(640, 480, 800.0),
///     projector: CameraModel::pinhole(800, 600, 1000.0),
///     projector_from_camera: Pose::new(Matrix3::identity(), Vector3::new(-100.0, 0.0, 0.0)),
/// };
/// let p = Vector3::new(20.0, -10.0, 500.0);
/// let cam = rig.camera.project(&p).unwrap();
/// let proj = rig.projector.project(&rig.projector_from_camera.transform_point(&p)).unwrap();
/// let back = triangulate_column(&rig, cam.x, cam.y, proj.x).unwrap();
/// assert!((back - p).norm() < 1e-9);
/// ```
#[must_use]
pub fn triangulate_column(rig: &Rig, cam_u: f64, cam_v: f64, proj_x: f64) -> Option<Vector3<f64>> {
    let ray = rig.camera.ray(cam_u, cam_v)?;
    let plane = column_plane_raw(rig, proj_x, 0.0, f64::from(rig.projector.height.saturating_sub(1)).max(1.0))?;
    column_point(rig, &ray, &plane, proj_x)
}

#[inline]
fn column_point(rig: &Rig, ray: &Ray, plane: &Plane, proj_x: f64) -> Option<Vector3<f64>> {
    let p = intersect_ray_plane(ray, plane)?;
    if rig.projector.distortion.is_zero() {
        Some(p)
    } else {
        refine_on_column(rig, ray, p, proj_x)
    }
}

/// The closest approach of two rays: the midpoint and the gap between them (mm).
/// `None` if they are parallel or the point lies behind the first ray's origin.
#[inline]
fn closest_approach(a: &Ray, b: &Ray) -> Option<(Vector3<f64>, f64)> {
    let w0 = a.origin - b.origin;
    let (aa, bb, cc) = (a.dir.dot(&a.dir), a.dir.dot(&b.dir), b.dir.dot(&b.dir));
    let (d, e) = (a.dir.dot(&w0), b.dir.dot(&w0));
    let denom = aa * cc - bb * bb;
    if denom.is_nan() || denom <= 1e-14 * aa * cc {
        return None;
    }
    let s = (bb * e - cc * d) / denom;
    let t = (aa * e - bb * d) / denom;
    if s.is_nan() || s <= 0.0 {
        return None;
    }
    let pa = a.at(s);
    let pb = b.at(t);
    Some(((pa + pb) * 0.5, (pa - pb).norm()))
}

/// Triangulates camera pixel `(cam_u, cam_v)` with projector pixel `(proj_x, proj_y)`:
/// the midpoint of the closest approach of the two undistorted rays, and the gap
/// between the rays in mm. `None` if a ray cannot be formed, the rays are parallel,
/// or the point lies behind the camera.
#[must_use]
pub fn triangulate_midpoint(
    rig: &Rig,
    cam_u: f64,
    cam_v: f64,
    proj_x: f64,
    proj_y: f64,
) -> Option<(Vector3<f64>, f64)> {
    let cam = rig.camera.ray(cam_u, cam_v)?;
    let proj = projector_ray_in_camera(rig, proj_x, proj_y)?;
    closest_approach(&cam, &proj)
}

fn projector_ray_in_camera(rig: &Rig, proj_x: f64, proj_y: f64) -> Option<Ray> {
    let r = rig.projector.ray(proj_x, proj_y)?;
    let camera_from_projector = rig.projector_from_camera.inverse();
    Some(Ray {
        origin: camera_from_projector.transform_point(&r.origin),
        dir: camera_from_projector.transform_vector(&r.dir),
    })
}

/// Which triangulation [`triangulate`] uses.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub enum Method {
    /// Midpoint when the correspondence has both `proj_x` and `proj_y`, else column.
    #[default]
    Auto,
    /// Camera ray ∩ projector column plane (needs `proj_x`).
    Column,
    /// Midpoint of camera and projector rays (needs `proj_x` and `proj_y`).
    Midpoint,
}

/// Options of [`triangulate`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TriangulateOptions {
    /// The method.
    pub method: Method,
    /// Midpoint only: points whose rays pass further apart than this (mm) are invalid.
    /// Default 1 mm, suited to desk-sized rigs; scale it with the working volume.
    pub max_ray_gap_mm: f64,
    /// Points with camera-frame z outside `[min, max]` (mm) are invalid. Default `(0, ∞)`.
    pub z_range_mm: (f64, f64),
}

impl Default for TriangulateOptions {
    fn default() -> Self {
        Self { method: Method::Auto, max_ray_gap_mm: 1.0, z_range_mm: (0.0, f64::INFINITY) }
    }
}

/// A 3D point per camera pixel.
#[derive(Debug, Clone, PartialEq)]
pub struct PointMap {
    /// Camera-frame point per pixel, mm; `[NaN; 3]` where invalid.
    pub points: Image<[f32; 3]>,
    /// Gap between camera and projector rays per pixel, mm (midpoint method only; NaN
    /// where invalid).
    pub ray_gap_mm: Option<Image<f32>>,
}

impl PointMap {
    /// Number of valid points.
    #[must_use]
    pub fn valid_count(&self) -> usize {
        self.points.as_slice().iter().filter(|p| is_valid(p)).count()
    }
}

/// An error of [`triangulate`]: inputs that do not fit together.
#[derive(Debug, thiserror::Error)]
pub enum TriangulateError {
    /// The correspondence's camera size differs from the rig's camera.
    #[error("correspondence is {corr_w}x{corr_h} camera pixels, the rig's camera is {rig_w}x{rig_h}")]
    CameraSize {
        /// Correspondence width.
        corr_w: usize,
        /// Correspondence height.
        corr_h: usize,
        /// Rig camera width.
        rig_w: u32,
        /// Rig camera height.
        rig_h: u32,
    },
    /// The correspondence's projector size differs from the rig's projector.
    #[error("correspondence has a {corr_w}x{corr_h} projector, the rig's projector is {rig_w}x{rig_h}")]
    ProjectorSize {
        /// Correspondence projector width.
        corr_w: u32,
        /// Correspondence projector height.
        corr_h: u32,
        /// Rig projector width.
        rig_w: u32,
        /// Rig projector height.
        rig_h: u32,
    },
    /// A coordinate image the method needs is absent.
    #[error("{method} triangulation needs projector {axis} in the correspondence")]
    MissingAxis {
        /// `column` or `midpoint`.
        method: &'static str,
        /// `x` or `y`.
        axis: &'static str,
    },
    /// A coordinate image has another size than the status image.
    #[error("correspondence proj_{axis} is {got_w}x{got_h}, its status image is {want_w}x{want_h}")]
    ImageSize {
        /// `x` or `y`.
        axis: &'static str,
        /// Width found.
        got_w: usize,
        /// Height found.
        got_h: usize,
        /// Width expected.
        want_w: usize,
        /// Height expected.
        want_h: usize,
    },
    /// An option is out of range.
    #[error("triangulate option {field} {message}")]
    Options {
        /// The option.
        field: &'static str,
        /// What is wrong.
        message: String,
    },
    /// The rig does not validate.
    #[error(transparent)]
    Rig(#[from] RigError),
}

#[inline]
pub(crate) fn is_valid(p: &[f32; 3]) -> bool {
    p.iter().all(|v| v.is_finite())
}

pub(super) const INVALID: [f32; 3] = [f32::NAN; 3];

/// Precomputed, unnormalised column planes at integer projector columns; linear
/// interpolation between them is exact for an undistorted projector.
pub(super) struct ColumnPlanes {
    planes: Vec<Plane>,
}

impl ColumnPlanes {
    pub(super) fn new(rig: &Rig) -> Self {
        let v1 = f64::from(rig.projector.height.saturating_sub(1)).max(1.0);
        let planes = (0..rig.projector.width)
            .map(|x| {
                column_plane_raw(rig, f64::from(x), 0.0, v1)
                    .unwrap_or(Plane { normal: Vector3::repeat(f64::NAN), offset: f64::NAN })
            })
            .collect();
        Self { planes }
    }

    #[inline]
    fn at(&self, rig: &Rig, x: f64) -> Option<Plane> {
        if self.planes.len() < 2 {
            return column_plane_raw(rig, x, 0.0, 1.0);
        }
        let i = (x.floor() as isize).clamp(0, self.planes.len() as isize - 2) as usize;
        let p = self.planes[i].lerp(&self.planes[i + 1], x - i as f64);
        p.offset.is_finite().then_some(p)
    }
}

/// Triangulates every valid pixel of `corr` with `rig`, rows in parallel.
///
/// A pixel gets a point when its status is [`Status::Valid`], its projector
/// coordinates are finite, the rays meet in front of the camera, z lies in
/// `opts.z_range_mm` and (midpoint) the ray gap is at most `opts.max_ray_gap_mm`;
/// every other pixel holds NaN. A scanner triangulating scan after scan with one
/// rig should use [`super::triangulator::Triangulator`], which keeps the camera rays.
pub fn triangulate(corr: &Correspondence, rig: &Rig, opts: &TriangulateOptions) -> Result<PointMap, TriangulateError> {
    let midpoint = check_inputs(corr, rig, opts)?;
    let planes = if midpoint { None } else { Some(ColumnPlanes::new(rig)) };
    let mut out = PointMap { points: Image::new(0, 0, INVALID), ray_gap_mm: None };
    triangulate_with(
        corr,
        rig,
        opts,
        midpoint,
        planes.as_ref(),
        |x, y, _| rig.camera.ray(x as f64, y as f64),
        &mut out,
    );
    Ok(out)
}

/// Checks that `corr`, `rig` and `opts` fit together; returns whether the midpoint
/// method applies.
pub(super) fn check_inputs(
    corr: &Correspondence,
    rig: &Rig,
    opts: &TriangulateOptions,
) -> Result<bool, TriangulateError> {
    rig.validate()?;
    let (w, h) = corr.size();
    if (w, h) != (rig.camera.width as usize, rig.camera.height as usize) {
        return Err(TriangulateError::CameraSize {
            corr_w: w,
            corr_h: h,
            rig_w: rig.camera.width,
            rig_h: rig.camera.height,
        });
    }
    if corr.projector_size != (rig.projector.width, rig.projector.height) {
        return Err(TriangulateError::ProjectorSize {
            corr_w: corr.projector_size.0,
            corr_h: corr.projector_size.1,
            rig_w: rig.projector.width,
            rig_h: rig.projector.height,
        });
    }
    for (axis, img) in [("x", &corr.proj_x), ("y", &corr.proj_y)] {
        if let Some(img) = img {
            if img.size() != (w, h) {
                return Err(TriangulateError::ImageSize {
                    axis,
                    got_w: img.width(),
                    got_h: img.height(),
                    want_w: w,
                    want_h: h,
                });
            }
        }
    }
    let (lo, hi) = opts.z_range_mm;
    if lo.is_nan() || hi.is_nan() || lo > hi {
        return Err(TriangulateError::Options {
            field: "z_range_mm",
            message: format!("is ({lo}, {hi}), expected min <= max"),
        });
    }
    if opts.max_ray_gap_mm.is_nan() || opts.max_ray_gap_mm < 0.0 {
        return Err(TriangulateError::Options {
            field: "max_ray_gap_mm",
            message: format!("is {}, expected >= 0", opts.max_ray_gap_mm),
        });
    }
    match (opts.method, &corr.proj_x, &corr.proj_y) {
        (_, None, _) => {
            let method = if opts.method == Method::Midpoint { "midpoint" } else { "column" };
            Err(TriangulateError::MissingAxis { method, axis: "x" })
        }
        (Method::Midpoint, Some(_), None) => Err(TriangulateError::MissingAxis { method: "midpoint", axis: "y" }),
        (Method::Midpoint, Some(_), Some(_)) | (Method::Auto, Some(_), Some(_)) => Ok(true),
        _ => Ok(false),
    }
}

/// The triangulation loop over checked inputs, into `out` (its buffers reused when
/// they fit; every pixel is written). `cam_ray(x, y, i)` is the camera ray of pixel
/// `(x, y)`, index `i`; `planes` the column planes (column method only).
pub(super) fn triangulate_with(
    corr: &Correspondence,
    rig: &Rig,
    opts: &TriangulateOptions,
    midpoint: bool,
    planes: Option<&ColumnPlanes>,
    cam_ray: impl Fn(usize, usize, usize) -> Option<Ray> + Sync,
    out: &mut PointMap,
) {
    let (w, h) = corr.size();
    let (lo, hi) = opts.z_range_mm;
    let proj_x = corr.proj_x.as_ref().map(Image::as_slice).unwrap_or_default();
    let proj_y = corr.proj_y.as_ref().map(Image::as_slice).unwrap_or_default();
    let status = corr.status.as_slice();
    if out.points.size() != (w, h) {
        out.points = Image::new(w, h, INVALID);
    }
    let camera_from_projector = rig.projector_from_camera.inverse();
    let in_range = |p: &Vector3<f64>| p.z >= lo && p.z <= hi;

    let pixel = |i: usize, x: usize, y: usize| -> Option<(Vector3<f64>, f64)> {
        if status[i] != Status::Valid as u8 {
            return None;
        }
        let px = f64::from(proj_x[i]);
        if !px.is_finite() {
            return None;
        }
        let cam_ray = cam_ray(x, y, i)?;
        if let Some(planes) = planes {
            let p = column_point(rig, &cam_ray, &planes.at(rig, px)?, px)?;
            return in_range(&p).then_some((p, f64::NAN));
        }
        let py = f64::from(proj_y[i]);
        if !py.is_finite() {
            return None;
        }
        let r = rig.projector.ray(px, py)?;
        let proj_ray = Ray {
            origin: camera_from_projector.transform_point(&r.origin),
            dir: camera_from_projector.transform_vector(&r.dir),
        };
        let (p, gap) = closest_approach(&cam_ray, &proj_ray)?;
        (in_range(&p) && gap <= opts.max_ray_gap_mm).then_some((p, gap))
    };

    let to_f32 = |p: Vector3<f64>| [p.x as f32, p.y as f32, p.z as f32];
    if w == 0 {
        out.ray_gap_mm = midpoint.then(|| Image::new(w, h, f32::NAN));
    } else if midpoint {
        let gaps = out.ray_gap_mm.get_or_insert_with(|| Image::new(w, h, f32::NAN));
        if gaps.size() != (w, h) {
            *gaps = Image::new(w, h, f32::NAN);
        }
        out.points.as_mut_slice().par_chunks_mut(w).zip(gaps.as_mut_slice().par_chunks_mut(w)).enumerate().for_each(
            |(y, (row, gap_row))| {
                for (x, (out, gap)) in row.iter_mut().zip(gap_row.iter_mut()).enumerate() {
                    (*out, *gap) = match pixel(y * w + x, x, y) {
                        Some((p, g)) => (to_f32(p), g as f32),
                        None => (INVALID, f32::NAN),
                    };
                }
            },
        );
    } else {
        out.ray_gap_mm = None;
        out.points.as_mut_slice().par_chunks_mut(w).enumerate().for_each(|(y, row)| {
            for (x, out) in row.iter_mut().enumerate() {
                *out = pixel(y * w + x, x, y).map_or(INVALID, |(p, _)| to_f32(p));
            }
        });
    }
}

/// How far a point moves along its camera ray when its projector column changes by one
/// pixel (mm per projector column), per camera pixel: the depth resolution of the
/// column code at that pixel, from the rig. NaN where `points` is invalid or `corr` has
/// no projector x (rows only); an image of `points`' size.
///
/// Multiplied by a column uncertainty it gives σ along the ray; [`crate::geom::mesh`]
/// uses it so that the staircase of an integer column code is not taken for depth jumps.
///
/// Computed at the triangulated point (written by hand: no crate does this): the rate
/// at which the projector column changes along the pixel's camera ray there,
/// `1 / |d column / d t|`, by a central difference through the projector's distortion.
/// That is the first definition (two column triangulations half a column either side,
/// kept as the test's oracle) to second order, without its two Newton solves: within
/// 1e-4 of it on distorted pinhole and telecentric rigs. The pixel's own ray is used,
/// at the decoded column (a midpoint-method point lies beside both).
#[must_use]
pub fn column_step_mm(points: &PointMap, corr: &Correspondence, rig: &Rig) -> Image<f32> {
    let (w, h) = points.points.size();
    let mut out = Image::new(w, h, f32::NAN);
    let Some(proj_x) = corr.proj_x.as_ref().filter(|m| m.size() == (w, h)) else {
        return out;
    };
    if w == 0 {
        return out;
    }
    let pts = points.points.as_slice();
    let px = proj_x.as_slice();
    out.as_mut_slice().par_chunks_mut(w).enumerate().for_each(|(y, row)| {
        for (x, o) in row.iter_mut().enumerate() {
            let i = y * w + x;
            let (Some(p), Some(&c)) = (pts.get(i), px.get(i)) else { continue };
            if !is_valid(p) || !c.is_finite() {
                continue;
            }
            let p = Vector3::new(f64::from(p[0]), f64::from(p[1]), f64::from(p[2]));
            let ray = rig.camera.ray(x as f64, y as f64);
            if let Some(step) = ray.and_then(|ray| column_step_at(rig, &ray, &p, f64::from(c))) {
                *o = step as f32;
            }
        }
    });
    out
}

/// mm along camera ray `ray` per projector column at decoded column `c`, starting from
/// the ray's point nearest `p` (see [`column_step_mm`]).
#[inline]
fn column_step_at(rig: &Rig, ray: &Ray, p: &Vector3<f64>, c: f64) -> Option<f64> {
    // The column and its rate along the ray at `t`, by a central difference: a step of
    // 1e-4 of the range moves the column by a small fraction of a column on any real
    // rig, so the difference's error is far below f32's precision.
    let column_and_rate = |t: f64| -> Option<(f64, f64)> {
        let dt = 1e-4 * t.abs().max(1.0);
        let (lo, hi) = (projector_x(rig, &ray.at(t - dt))?, projector_x(rig, &ray.at(t + dt))?);
        Some((0.5 * (lo + hi), (hi - lo) / (2.0 * dt)))
    };
    let t = (p - ray.origin).dot(&ray.dir);
    // A midpoint-method point lies off the decoded column by up to a column or so: one
    // Newton step takes it onto the column, where the first definition measured the
    // step (it changes by ~2 % per column on kamino410's rig).
    let (at_p, rate) = column_and_rate(t)?;
    let t = t + (c - at_p) / rate;
    if !(t > 0.0 && t.is_finite()) {
        return None;
    }
    let step = 1.0 / column_and_rate(t)?.1.abs();
    step.is_finite().then_some(step)
}

/// The z of every point (mm), NaN where invalid.
#[must_use]
pub fn depth_image(points: &PointMap) -> Image<f32> {
    points.points.map(|p| if is_valid(p) { p[2] } else { f32::NAN })
}

/// Intensity scale: 1 / the 99.5th percentile of the texture at valid points.
fn texture_scale(points: &PointMap, corr: &Correspondence) -> f32 {
    let tex = corr.texture.as_slice();
    let mut values: Vec<f32> = points
        .points
        .as_slice()
        .iter()
        .zip(tex)
        .filter(|(p, t)| is_valid(p) && t.is_finite())
        .map(|(_, &t)| t)
        .collect();
    if values.is_empty() {
        return 0.0;
    }
    let k = ((values.len() - 1) as f64 * 0.995).round() as usize;
    let (_, &mut p, _) = values.select_nth_unstable_by(k, f32::total_cmp);
    if p > 0.0 {
        1.0 / p
    } else {
        0.0
    }
}

#[inline]
fn intensity(t: f32, scale: f32) -> f32 {
    if t.is_finite() {
        (t * scale).clamp(0.0, 1.0)
    } else {
        0.0
    }
}

/// The valid points as a cloud, in row-major pixel order. Intensity is the
/// correspondence's texture divided by its 99.5th percentile over the valid points,
/// clamped to 0..=1. A texture image of another size than the points gives intensity 0.
#[must_use]
pub fn point_cloud(points: &PointMap, corr: &Correspondence) -> PointCloud {
    let (w, _) = points.points.size();
    let texture_ok = corr.texture.size() == points.points.size();
    let scale = if texture_ok { texture_scale(points, corr) } else { 0.0 };
    let mut cloud = PointCloud::default();
    for (i, p) in points.points.as_slice().iter().enumerate() {
        if !is_valid(p) {
            continue;
        }
        cloud.points.push(*p);
        let t = if texture_ok { corr.texture.as_slice()[i] } else { 0.0 };
        cloud.intensity.push(intensity(t, scale));
        cloud.pixel.push([(i % w) as u32, (i / w) as u32]);
    }
    cloud
}

/// Options of [`grid_mesh`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MeshOptions {
    /// A triangle is dropped when an edge is longer than this many expected pixel
    /// footprints (see [`grid_mesh`]). Default 4: keeps surfaces tilted up to ~75°
    /// from the view direction and cuts depth jumps.
    pub max_edge_ratio: f64,
}

impl Default for MeshOptions {
    fn default() -> Self {
        Self { max_edge_ratio: 4.0 }
    }
}

/// A mesh over the camera-pixel grid: for each 2×2 cell, the triangles
/// `(x,y) (x,y+1) (x+1,y)` and `(x+1,y) (x,y+1) (x+1,y+1)` whose three points are
/// valid, counter-clockwise as seen from the camera (image y down), so face normals
/// point toward the camera.
///
/// Depth-jump rule: a triangle is dropped when any edge is longer than
/// `max_edge_ratio × footprint × d`, where `d` is the edge's length in pixels (1, or
/// √2 for the diagonal) and `footprint` the size of one pixel on a fronto-parallel
/// surface at the edge's mean depth: `z / min(fx, fy)` for a pinhole camera,
/// `1 / min(fx, fy)` for a telecentric one.
///
/// Every valid point becomes a vertex (in row-major pixel order, the order of
/// [`point_cloud`]), with the same intensity.
#[must_use]
pub fn grid_mesh(points: &PointMap, corr: &Correspondence, camera: &CameraModel, opts: &MeshOptions) -> Mesh {
    let cloud = point_cloud(points, corr);
    let (w, h) = points.points.size();
    let mut index = vec![u32::MAX; w * h];
    for (k, px) in cloud.pixel.iter().enumerate() {
        index[px[1] as usize * w + px[0] as usize] = k as u32;
    }
    let f = camera.fx.min(camera.fy);
    let telecentric = camera.projection == Projection::Telecentric;
    let v = &cloud.points;
    let edge_ok = |a: u32, b: u32, pixels: f64| -> bool {
        let (pa, pb) = (v[a as usize], v[b as usize]);
        let len = ((pa[0] - pb[0]) as f64).hypot((pa[1] - pb[1]) as f64).hypot((pa[2] - pb[2]) as f64);
        let footprint = if telecentric { 1.0 / f } else { 0.5 * (pa[2] + pb[2]) as f64 / f };
        len <= opts.max_edge_ratio * footprint * pixels
    };
    let tri_ok = |a: u32, b: u32, c: u32| -> bool {
        // a–b and a–c are grid edges, b–c the diagonal.
        a != u32::MAX
            && b != u32::MAX
            && c != u32::MAX
            && edge_ok(a, b, 1.0)
            && edge_ok(a, c, 1.0)
            && edge_ok(b, c, std::f64::consts::SQRT_2)
    };
    let mut faces = Vec::new();
    for y in 0..h.saturating_sub(1) {
        for x in 0..w.saturating_sub(1) {
            let a = index[y * w + x];
            let b = index[y * w + x + 1];
            let c = index[(y + 1) * w + x];
            let d = index[(y + 1) * w + x + 1];
            if tri_ok(a, c, b) {
                faces.push([a, c, b]);
            }
            if tri_ok(d, b, c) {
                faces.push([b, c, d]);
            }
        }
    }
    Mesh {
        vertices: cloud.points,
        intensity: cloud.intensity,
        colour: cloud.colour,
        faces,
        pixel: cloud.pixel,
        ..Mesh::default()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geom::camera::{Distortion, Pose};
    use proptest::prelude::*;

    fn camera() -> CameraModel {
        let mut c = CameraModel::pinhole(1280, 1024, 1750.0);
        c.cx = 645.4;
        c.cy = 529.5;
        c.distortion = Distortion { k1: -0.07, k2: -0.18, p1: 2.3e-4, p2: 5.5e-4, k3: 0.0 };
        c
    }

    /// Projector 110 mm to the camera's left, turned ~5° toward it.
    fn rig(projection: Projection, projector_distortion: bool) -> Rig {
        let mut projector = match projection {
            Projection::Pinhole => CameraModel::pinhole(1920, 1080, 2500.0),
            Projection::Telecentric => CameraModel::pinhole(1920, 1080, 4.0),
        };
        projector.projection = projection;
        projector.cy = if projection == Projection::Pinhole { 550.0 } else { 560.0 };
        if projector_distortion {
            projector.distortion = Distortion { k1: -0.05, k2: 0.02, p1: 1e-3, p2: -8e-4, k3: 0.0 };
            if projection == Projection::Telecentric {
                // Telecentric distortion acts on mm; keep it moderate over ±250 mm.
                projector.distortion = Distortion { k1: -2e-7, k2: 0.0, p1: 1e-6, p2: -1e-6, k3: 0.0 };
            }
        }
        let projector_from_camera =
            Pose::from_rotation_vector(Vector3::new(0.01, 0.09, 0.005), Vector3::new(-110.0, -5.0, -15.0));
        Rig { camera: camera(), projector, projector_from_camera }
    }

    fn project_both(rig: &Rig, p: &Vector3<f64>) -> (nalgebra::Vector2<f64>, nalgebra::Vector2<f64>) {
        let c = rig.camera.project(p).unwrap();
        let q = rig.projector.project(&rig.projector_from_camera.transform_point(p)).unwrap();
        (c, q)
    }

    fn check_all_methods(rig: &Rig, p: Vector3<f64>) -> Result<(), TestCaseError> {
        let (c, q) = project_both(rig, &p);
        // Points whose camera ray runs (nearly) inside the projector column's
        // plane have no triangulation angle: the problem is ill-posed there
        // (with the telecentric projector turned 0.09 rad toward the camera,
        // every point with x/z ≈ −0.09), and `None` is the right answer.
        let ray = rig.camera.ray(c.x, c.y).unwrap();
        let h = f64::from(rig.projector.height - 1);
        let plane = column_plane_raw(rig, q.x, 0.0, h).unwrap();
        let sin_angle = plane.normal.normalize().dot(&ray.dir.normalize()).abs();
        prop_assume!(sin_angle > 1f64.to_radians().sin(), "triangulation angle under 1°");
        let col = triangulate_column(rig, c.x, c.y, q.x).unwrap();
        prop_assert!((col - p).norm() < 1e-6 * p.norm(), "column {col:?} vs {p:?}");
        let (mid, gap) = triangulate_midpoint(rig, c.x, c.y, q.x, q.y).unwrap();
        prop_assert!((mid - p).norm() < 1e-6 * p.norm(), "midpoint {mid:?} vs {p:?}");
        prop_assert!(gap < 1e-6 * p.norm());
        Ok(())
    }

    proptest! {
        #[test]
        fn triangulate_inverts_projection_pinhole(x in -150f64..150.0, y in -120f64..120.0, z in 400f64..900.0) {
            check_all_methods(&rig(Projection::Pinhole, false), Vector3::new(x, y, z))?;
        }

        #[test]
        fn triangulate_inverts_projection_telecentric(x in -150f64..150.0, y in -120f64..120.0, z in 400f64..900.0) {
            check_all_methods(&rig(Projection::Telecentric, false), Vector3::new(x, y, z))?;
        }

        #[test]
        fn triangulate_inverts_projection_distorted_projector(
            x in -150f64..150.0, y in -120f64..120.0, z in 400f64..900.0, tele in any::<bool>()
        ) {
            let projection = if tele { Projection::Telecentric } else { Projection::Pinhole };
            check_all_methods(&rig(projection, true), Vector3::new(x, y, z))?;
        }

        #[test]
        fn column_plane_contains_every_projector_ray(x in 0f64..1919.0, v in 0f64..1079.0, t in 100f64..1000.0, tele in any::<bool>()) {
            let projection = if tele { Projection::Telecentric } else { Projection::Pinhole };
            let rig = rig(projection, false);
            let plane = column_plane(&rig, x).unwrap();
            let ray = projector_ray_in_camera(&rig, x, v).unwrap();
            prop_assert!(plane.eval(&ray.at(t)).abs() < 1e-9 * t);
        }
    }

    #[test]
    fn intersect_rejects_parallel_and_behind() {
        let plane = Plane { normal: Vector3::z(), offset: -100.0 };
        let ray = Ray { origin: Vector3::zeros(), dir: Vector3::z() };
        assert_eq!(intersect_ray_plane(&ray, &plane), Some(Vector3::new(0.0, 0.0, 100.0)));
        let back = Ray { origin: Vector3::zeros(), dir: -Vector3::z() };
        assert_eq!(intersect_ray_plane(&back, &plane), None);
        let side = Ray { origin: Vector3::zeros(), dir: Vector3::x() };
        assert_eq!(intersect_ray_plane(&side, &plane), None);
    }

    /// A rig scaled down to a small camera, for whole-image tests.
    fn small_rig(projector_distortion: bool) -> Rig {
        let mut r = rig(Projection::Pinhole, projector_distortion);
        r.camera = CameraModel::pinhole(40, 30, 80.0);
        r.camera.distortion = Distortion { k1: -0.05, ..Distortion::default() };
        r
    }

    /// Renders the correspondence of a scene given as the depth along each camera ray.
    fn render(rig: &Rig, surface: impl Fn(&Ray) -> Option<Vector3<f64>>) -> (Correspondence, Image<[f32; 3]>) {
        let (w, h) = (rig.camera.width as usize, rig.camera.height as usize);
        let mut px = Image::new(w, h, f32::NAN);
        let mut py = Image::new(w, h, f32::NAN);
        let mut status = Image::new(w, h, Status::Shadow as u8);
        let mut truth = Image::new(w, h, INVALID);
        for y in 0..h {
            for x in 0..w {
                let ray = rig.camera.ray(x as f64, y as f64).unwrap();
                let Some(p) = surface(&ray) else { continue };
                let q = rig.projector.project(&rig.projector_from_camera.transform_point(&p)).unwrap();
                if rig.projector.contains(q.x, q.y) {
                    px[(x, y)] = q.x as f32;
                    py[(x, y)] = q.y as f32;
                    status[(x, y)] = Status::Valid as u8;
                    truth[(x, y)] = [p.x as f32, p.y as f32, p.z as f32];
                }
            }
        }
        let texture = Image::from_fn(w, h, |x, _| x as f32);
        let corr = Correspondence {
            proj_x: Some(px),
            proj_y: Some(py),
            status,
            quality: Image::new(w, h, 50.0),
            texture,
            projector_size: (rig.projector.width, rig.projector.height),
        };
        (corr, truth)
    }

    fn tilted_plane(ray: &Ray) -> Option<Vector3<f64>> {
        intersect_ray_plane(ray, &Plane { normal: Vector3::new(0.1, 0.05, 1.0), offset: -600.0 })
    }

    #[test]
    fn whole_image_matches_scalar_oracle_and_truth() {
        for distorted in [false, true] {
            let rig = small_rig(distorted);
            let (corr, truth) = render(&rig, tilted_plane);
            assert!(corr.valid_count() > 1000);
            for method in [Method::Column, Method::Midpoint, Method::Auto] {
                let opts = TriangulateOptions { method, ..TriangulateOptions::default() };
                let map = triangulate(&corr, &rig, &opts).unwrap();
                assert_eq!(map.valid_count(), corr.valid_count(), "{method:?}");
                assert_eq!(map.ray_gap_mm.is_some(), method != Method::Column);
                for y in 0..30 {
                    for x in 0..40 {
                        let (got, want) = (map.points[(x, y)], truth[(x, y)]);
                        if !is_valid(&want) {
                            assert!(!is_valid(&got));
                            continue;
                        }
                        let (u, v) = (x as f64, y as f64);
                        let (qx, qy) = (
                            f64::from(corr.proj_x.as_ref().unwrap()[(x, y)]),
                            f64::from(corr.proj_y.as_ref().unwrap()[(x, y)]),
                        );
                        let oracle = if method == Method::Column {
                            triangulate_column(&rig, u, v, qx).unwrap()
                        } else {
                            triangulate_midpoint(&rig, u, v, qx, qy).unwrap().0
                        };
                        for k in 0..3 {
                            assert!((got[k] as f64 - oracle[k]).abs() < 1e-3, "{method:?} oracle at {x},{y}");
                            // f32 projector coordinates limit the accuracy to ~0.05 mm here.
                            assert!((got[k] - want[k]).abs() < 0.1, "{method:?} truth at {x},{y}: {got:?} {want:?}");
                        }
                    }
                }
            }
        }
    }

    /// The column step's first definition: two column triangulations on the pixel's
    /// undistorted ray, half a column either side of the decoded one.
    fn column_step_by_two_triangulations(points: &PointMap, corr: &Correspondence, rig: &Rig) -> Image<f32> {
        let planes = ColumnPlanes::new(rig);
        let px = corr.proj_x.as_ref().unwrap();
        Image::from_fn(points.points.width(), points.points.height(), |x, y| {
            let c = f64::from(px[(x, y)]);
            if !is_valid(&points.points[(x, y)]) || !c.is_finite() {
                return f32::NAN;
            }
            let ray = rig.camera.ray(x as f64, y as f64).unwrap();
            let at = |col: f64| planes.at(rig, col).and_then(|pl| column_point(rig, &ray, &pl, col));
            match (at(c - 0.5), at(c + 0.5)) {
                (Some(a), Some(b)) => (a - b).norm() as f32,
                _ => f32::NAN,
            }
        })
    }

    #[test]
    fn the_column_step_from_the_point_equals_two_triangulations_half_a_column_apart() {
        for (projection, distorted) in
            [(Projection::Pinhole, false), (Projection::Pinhole, true), (Projection::Telecentric, true)]
        {
            let projector = rig(projection, distorted).projector;
            let rig = Rig { projector, ..small_rig(distorted) };
            let (corr, _) = render(&rig, tilted_plane);
            assert!(corr.valid_count() > 1000, "{projection:?}");
            // Projector rows 4 px off: the rays miss each other, and the midpoints lie off
            // the decoded columns (the column step must still be measured on the column).
            let mut off_rows = corr.clone();
            off_rows.proj_y.as_mut().unwrap().as_mut_slice().iter_mut().for_each(|v| *v += 4.0);
            for (method, corr) in [(Method::Column, &corr), (Method::Midpoint, &corr), (Method::Midpoint, &off_rows)] {
                let opts =
                    TriangulateOptions { method, max_ray_gap_mm: f64::INFINITY, ..TriangulateOptions::default() };
                let map = triangulate(corr, &rig, &opts).unwrap();
                let (got, want) =
                    (column_step_mm(&map, corr, &rig), column_step_by_two_triangulations(&map, corr, &rig));
                let mut n = 0;
                for (g, w) in got.as_slice().iter().zip(want.as_slice()) {
                    assert_eq!(g.is_nan(), w.is_nan(), "{projection:?} {distorted} {method:?}");
                    if w.is_finite() {
                        assert!(*w > 0.0);
                        // Where a column moves the point by over 20 mm (the telecentric
                        // projector's 0.25 mm columns seen at under 1°), the depth is no
                        // longer linear over one column and the two definitions part by
                        // up to 0.2 %; everywhere else they agree to f32 precision.
                        let tol = if *w < 20.0 { 1e-4 } else { 1e-2 };
                        assert!(((g - w) / w).abs() < tol, "{projection:?} {distorted} {method:?}: {g} vs {w}");
                        n += 1;
                    }
                }
                assert!(n > 1000, "{projection:?}: {n} steps");
            }
        }
    }

    #[test]
    fn limits_invalidate_points() {
        let rig = small_rig(false);
        let (mut corr, _) = render(&rig, tilted_plane);
        let all = triangulate(&corr, &rig, &TriangulateOptions::default()).unwrap().valid_count();
        let near = TriangulateOptions { z_range_mm: (0.0, 600.0), ..TriangulateOptions::default() };
        let n = triangulate(&corr, &rig, &near).unwrap().valid_count();
        assert!(n > 0 && n < all, "{n} of {all}");
        // Shift proj_y by 20 px: the rays miss each other by millimetres.
        for v in corr.proj_y.as_mut().unwrap().as_mut_slice() {
            *v += 20.0;
        }
        let map = triangulate(&corr, &rig, &TriangulateOptions::default()).unwrap();
        assert_eq!(map.valid_count(), 0);
        let loose = TriangulateOptions { max_ray_gap_mm: 100.0, ..TriangulateOptions::default() };
        assert_eq!(triangulate(&corr, &rig, &loose).unwrap().valid_count(), all);
    }

    #[test]
    fn size_mismatches_are_errors() {
        let rig = small_rig(false);
        let (corr, _) = render(&rig, tilted_plane);
        let mut other = rig;
        other.camera.width = 41;
        let e = triangulate(&corr, &other, &TriangulateOptions::default()).unwrap_err().to_string();
        assert_eq!(e, "correspondence is 40x30 camera pixels, the rig's camera is 41x30");
        let mut other = rig;
        other.projector.height = 1200;
        let e = triangulate(&corr, &other, &TriangulateOptions::default()).unwrap_err().to_string();
        assert_eq!(e, "correspondence has a 1920x1080 projector, the rig's projector is 1920x1200");
        let mut cols = corr.clone();
        cols.proj_y = None;
        let mid = TriangulateOptions { method: Method::Midpoint, ..TriangulateOptions::default() };
        assert!(triangulate(&cols, &rig, &mid).unwrap_err().to_string().contains("projector y"));
        // Auto falls back to columns.
        let map = triangulate(&cols, &rig, &TriangulateOptions::default()).unwrap();
        assert_eq!(map.valid_count(), corr.valid_count());
        assert!(map.ray_gap_mm.is_none());
    }

    #[test]
    fn depth_and_cloud() {
        let rig = small_rig(false);
        let (corr, truth) = render(&rig, tilted_plane);
        let map = triangulate(&corr, &rig, &TriangulateOptions::default()).unwrap();
        let depth = depth_image(&map);
        for (d, t) in depth.as_slice().iter().zip(truth.as_slice()) {
            assert_eq!(d.is_nan(), !is_valid(t));
            if d.is_finite() {
                assert!((d - t[2]).abs() < 0.1);
            }
        }
        let cloud = point_cloud(&map, &corr);
        assert_eq!(cloud.len(), map.valid_count());
        assert_eq!(cloud.intensity.len(), cloud.len());
        // Texture = column index: 99.5th percentile is 39 among valid points → x / 39.
        let max = cloud.intensity.iter().copied().fold(0.0f32, f32::max);
        assert!((max - 1.0).abs() < 1e-6);
        for (i, px) in cloud.intensity.iter().zip(&cloud.pixel) {
            assert!((i - px[0] as f32 / 39.0).abs() < 1e-6);
            assert_eq!(
                map.points[(px[0] as usize, px[1] as usize)],
                cloud.points[cloud.pixel.iter().position(|q| q == px).unwrap()]
            );
        }
    }

    #[test]
    fn mesh_of_a_plane_is_complete_and_faces_the_camera() {
        let rig = small_rig(false);
        let (corr, _) = render(&rig, tilted_plane);
        assert_eq!(corr.valid_count(), 40 * 30, "the test plane must fill the view");
        let map = triangulate(&corr, &rig, &TriangulateOptions::default()).unwrap();
        let mesh = grid_mesh(&map, &corr, &rig.camera, &MeshOptions::default());
        assert_eq!(mesh.faces.len(), 2 * 39 * 29);
        assert_eq!(mesh.vertices.len(), 40 * 30);
        for f in &mesh.faces {
            let [a, b, c] = f.map(|i| Vector3::from(mesh.vertices[i as usize]).cast::<f64>());
            let n = (b - a).cross(&(c - a));
            assert!(n.dot(&a) < 0.0, "face {f:?} faces away from the camera");
        }
    }

    #[test]
    fn mesh_does_not_bridge_a_step() {
        let rig = small_rig(false);
        // Two fronto-parallel planes, 200 mm apart (the pixel footprint is ~9 mm),
        // split between camera columns 19 and 20.
        let step = |ray: &Ray| {
            let z = if ray.dir.x < 0.0 { 600.0 } else { 800.0 };
            intersect_ray_plane(ray, &Plane { normal: Vector3::z(), offset: -z })
        };
        let (corr, _) = render(&rig, step);
        let map = triangulate(&corr, &rig, &TriangulateOptions::default()).unwrap();
        let mesh = grid_mesh(&map, &corr, &rig.camera, &MeshOptions::default());
        assert!(!mesh.faces.is_empty());
        for f in &mesh.faces {
            let z: Vec<f32> = f.iter().map(|&i| mesh.vertices[i as usize][2]).collect();
            let span = z.iter().copied().fold(f32::MIN, f32::max) - z.iter().copied().fold(f32::MAX, f32::min);
            assert!(span < 1.0, "face {f:?} bridges the step: z {z:?}");
        }
        // All cells not touching the step column pair are kept: 2 per cell.
        let valid_cells = corr.valid_count();
        assert_eq!(valid_cells, 40 * 30);
        assert_eq!(mesh.faces.len(), 2 * 38 * 29);
    }
}
