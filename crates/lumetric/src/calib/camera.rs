//! Camera calibration from views of a planar board (Zhang 2000).
//!
//! [`calibrate_camera`] takes, per view, the board-plane positions of the
//! corners (mm, `z = 0`) and where they were found in the image (px), and
//! returns the intrinsics, the lens distortion and every view's
//! `camera_from_board` pose:
//!
//! 1. **Closed form** (Zhang): a homography per view by the normalised DLT;
//!    each gives two linear constraints on `B = K⁻ᵀK⁻¹`; `V b = 0` is solved
//!    for the smallest singular vector, `K` follows from `B` in closed form,
//!    and each view's `R | t` from `K⁻¹H` (R made orthonormal by SVD).
//!    Distortion starts at zero.
//! 2. **Levenberg–Marquardt** over `fx, fy, cx, cy, k1, k2, p1, p2, k3` and
//!    every pose (rotation vector + translation), minimising the reprojection
//!    error through [`CameraModel::project`]. The Jacobian is by central
//!    differences, built view by view (each residual depends on the nine
//!    intrinsics and its own view's six pose parameters only), and the dense
//!    normal equations are solved with Marquardt's diagonal damping.
//! 3. **Report**: RMS over all corners and per view, the standard errors of
//!    the intrinsics from `(JᵀJ)⁻¹σ²` at the solution (σ² the residual
//!    variance per coordinate), and the views whose RMS exceeds three times
//!    the median and [`OUTLIER_MIN_RMS_PX`] as outliers.
//!
//! A set of views whose boards are all parallel to one another (the board
//! only translated, or turned about its own normal) does not determine `K`:
//! that is reported as [`CalibrationError::Degenerate`].

use nalgebra::{DMatrix, DVector, Matrix3, Rotation3, SymmetricEigen, Vector3};

use super::lm;
use crate::geom::camera::{CameraModel, Distortion, Pose, Projection};

/// A view is reported as an outlier only when its RMS reprojection error
/// exceeds three times the median view's **and** this many pixels: with
/// corners found to a few hundredths of a pixel, three times the median is
/// still an excellent view, not one to check or drop.
pub const OUTLIER_MIN_RMS_PX: f64 = 0.1;

/// The indices of the outlier views among `per_view_rms_px` (NaN entries,
/// views without points, never are), given their `median`.
#[must_use]
pub fn outliers(per_view_rms_px: &[f64], median: f64) -> Vec<usize> {
    per_view_rms_px
        .iter()
        .enumerate()
        .filter(|(_, &e)| e > 3.0 * median && e > OUTLIER_MIN_RMS_PX)
        .map(|(i, _)| i)
        .collect()
}

/// Number of intrinsic parameters refined: fx, fy, cx, cy, k1, k2, p1, p2, k3.
const N_INTR: usize = 9;
/// Pose parameters per view: rotation vector and translation.
const N_POSE: usize = 6;
/// Fewest views accepted.
const MIN_VIEWS: usize = 3;
/// Fewest points per view (a homography needs four).
const MIN_POINTS: usize = 4;

/// One view of a planar calibration board.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct BoardView {
    /// Corner positions on the board plane, mm (`z = 0`).
    pub object: Vec<[f64; 2]>,
    /// The same corners found in the image, px (pixel centres at integers).
    pub image: Vec<[f64; 2]>,
}

/// Options of [`calibrate_camera`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct CameraCalibOptions {
    /// Hold the r⁶ coefficient `k3` at zero (advisable when the corners do not
    /// reach the image corners).
    pub fix_k3: bool,
    /// Most Levenberg–Marquardt iterations (Jacobian evaluations).
    pub max_iterations: usize,
}

impl Default for CameraCalibOptions {
    fn default() -> Self {
        Self { fix_k3: false, max_iterations: 100 }
    }
}

/// Standard errors (one σ) of the calibrated intrinsics; zero for a fixed parameter.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct IntrinsicsStdErr {
    /// Of fx, px.
    pub fx: f64,
    /// Of fy, px.
    pub fy: f64,
    /// Of cx, px.
    pub cx: f64,
    /// Of cy, px.
    pub cy: f64,
    /// Of k1.
    pub k1: f64,
    /// Of k2.
    pub k2: f64,
    /// Of p1.
    pub p1: f64,
    /// Of p2.
    pub p2: f64,
    /// Of k3.
    pub k3: f64,
}

/// The result of [`calibrate_camera`].
#[derive(Debug, Clone, PartialEq)]
pub struct CameraCalibration {
    /// Intrinsics and distortion (pinhole).
    pub camera: CameraModel,
    /// Per view, the board's pose in the camera frame (`camera_from_board`).
    pub poses: Vec<Pose>,
    /// RMS reprojection error over all corners, px (per corner, i.e. the root
    /// of the mean squared 2D distance, as OpenCV reports it).
    pub rms_px: f64,
    /// RMS reprojection error of each view, px.
    pub per_view_rms_px: Vec<f64>,
    /// Standard errors of the intrinsics.
    pub std_errors: IntrinsicsStdErr,
    /// Views whose RMS exceeds three times the median view RMS and [`OUTLIER_MIN_RMS_PX`].
    pub outlier_views: Vec<usize>,
    /// Levenberg–Marquardt iterations done.
    pub iterations: usize,
}

/// Why a camera could not be calibrated.
#[derive(Debug, thiserror::Error)]
pub enum CalibrationError {
    /// Too few views.
    #[error("{got} views, expected at least {MIN_VIEWS}")]
    TooFewViews {
        /// Views given.
        got: usize,
    },
    /// A view has too few points.
    #[error("view {view} has {got} points, expected at least {MIN_POINTS}")]
    TooFewPoints {
        /// The view.
        view: usize,
        /// Points given.
        got: usize,
    },
    /// A view's point lists differ in length.
    #[error("view {view} has {object} board points and {image} image points, expected as many of each")]
    Mismatch {
        /// The view.
        view: usize,
        /// Board points.
        object: usize,
        /// Image points.
        image: usize,
    },
    /// A coordinate is NaN or infinite.
    #[error("view {view} point {point} is not finite, expected finite mm and px coordinates")]
    NonFinite {
        /// The view.
        view: usize,
        /// The point.
        point: usize,
    },
    /// The image size is zero.
    #[error("image size {width}x{height}, expected a non-empty image")]
    ImageSize {
        /// Width, px.
        width: u32,
        /// Height, px.
        height: u32,
    },
    /// A view's board points do not span a plane (collinear or repeated).
    #[error("view {view}: the board points are collinear, expected points spanning the board plane")]
    Collinear {
        /// The view.
        view: usize,
    },
    /// The views do not determine the intrinsics.
    #[error("the views are all parallel to each other: tilt the board between views")]
    Degenerate,
    /// The refinement left the valid domain or did not produce a usable result.
    #[error("refinement failed: {why}")]
    Refinement {
        /// What went wrong.
        why: String,
    },
    /// Stereo calibration: the camera and projector view lists differ in length.
    #[error("{camera} camera views and {projector} projector views, expected one projector view per camera view")]
    ViewCounts {
        /// Camera views given.
        camera: usize,
        /// Projector views given.
        projector: usize,
    },
    /// Stereo calibration: the projector's own calibration failed (the view
    /// and point indices are those of the projector views).
    #[error("projector: {0}")]
    Projector(Box<CalibrationError>),
}

/// Calibrates a pinhole camera with Brown–Conrady distortion from views of a
/// planar board; see the [module documentation](self).
///
/// # Errors
/// Fewer than three views, a view with fewer than four points or with point
/// lists of different lengths, non-finite coordinates, collinear board points,
/// views that are all parallel ([`CalibrationError::Degenerate`]), or a
/// refinement that fails.
pub fn calibrate_camera(
    views: &[BoardView],
    width: u32,
    height: u32,
    opts: &CameraCalibOptions,
) -> Result<CameraCalibration, CalibrationError> {
    validate(views, width, height)?;
    let homographies = views
        .iter()
        .enumerate()
        .map(|(i, v)| homography(v).ok_or(CalibrationError::Collinear { view: i }))
        .collect::<Result<Vec<_>, _>>()?;
    let k = intrinsics_from_homographies(&homographies, width, height)?;
    let k_inv = k.try_inverse().ok_or(CalibrationError::Degenerate)?;
    let mut params = DVector::zeros(N_INTR + N_POSE * views.len());
    params[0] = k[(0, 0)];
    params[1] = k[(1, 1)];
    params[2] = k[(0, 2)];
    params[3] = k[(1, 2)];
    for (i, h) in homographies.iter().enumerate() {
        let pose = pose_from_homography(&k_inv, h);
        let rvec = Rotation3::from_matrix_unchecked(pose.rotation).scaled_axis();
        let o = N_INTR + N_POSE * i;
        params.fixed_rows_mut::<3>(o).copy_from(&rvec);
        params.fixed_rows_mut::<3>(o + 3).copy_from(&pose.translation);
    }
    let mut active = vec![true; params.len()];
    if opts.fix_k3 {
        active[8] = false;
    }
    let problem = Problem { views, width, height };
    let lm = problem.levenberg_marquardt(params, &active, opts.max_iterations)?;
    Ok(problem.report(&lm, &active))
}

fn validate(views: &[BoardView], width: u32, height: u32) -> Result<(), CalibrationError> {
    if width == 0 || height == 0 {
        return Err(CalibrationError::ImageSize { width, height });
    }
    if views.len() < MIN_VIEWS {
        return Err(CalibrationError::TooFewViews { got: views.len() });
    }
    for (i, v) in views.iter().enumerate() {
        if v.object.len() != v.image.len() {
            return Err(CalibrationError::Mismatch { view: i, object: v.object.len(), image: v.image.len() });
        }
        if v.object.len() < MIN_POINTS {
            return Err(CalibrationError::TooFewPoints { view: i, got: v.object.len() });
        }
        if let Some(p) = v.object.iter().zip(&v.image).position(|(o, m)| o.iter().chain(m).any(|c| !c.is_finite())) {
            return Err(CalibrationError::NonFinite { view: i, point: p });
        }
    }
    Ok(())
}

/// The similarity that moves `pts` to zero mean and mean distance √2 (Hartley).
fn normalizing_transform(pts: &[[f64; 2]]) -> Option<Matrix3<f64>> {
    let n = pts.len() as f64;
    let (mx, my) = pts.iter().fold((0.0, 0.0), |(a, b), p| (a + p[0], b + p[1]));
    let (mx, my) = (mx / n, my / n);
    let d = pts.iter().map(|p| ((p[0] - mx).powi(2) + (p[1] - my).powi(2)).sqrt()).sum::<f64>() / n;
    if d.is_nan() || d <= 1e-12 {
        return None;
    }
    let s = std::f64::consts::SQRT_2 / d;
    Some(Matrix3::new(s, 0.0, -s * mx, 0.0, s, -s * my, 0.0, 0.0, 1.0))
}

/// Where homography `h` maps point `p` (after the division by the third coordinate).
pub(crate) fn apply_h(h: &Matrix3<f64>, p: [f64; 2]) -> [f64; 2] {
    let q = h * Vector3::new(p[0], p[1], 1.0);
    [q.x / q.z, q.y / q.z]
}

/// Eigenvalues (ascending) and the eigenvector of the smallest, of a symmetric matrix.
fn smallest_eigen(m: DMatrix<f64>) -> (Vec<f64>, DVector<f64>) {
    let eig = SymmetricEigen::new(m);
    let mut order: Vec<usize> = (0..eig.eigenvalues.len()).collect();
    order.sort_by(|&a, &b| eig.eigenvalues[a].total_cmp(&eig.eigenvalues[b]));
    let values = order.iter().map(|&i| eig.eigenvalues[i]).collect();
    (values, eig.eigenvectors.column(order[0]).into_owned())
}

/// Board plane (mm) → image (px) homography by the normalised DLT; `None`
/// for collinear board points.
fn homography(view: &BoardView) -> Option<Matrix3<f64>> {
    let t_obj = normalizing_transform(&view.object)?;
    let t_img = normalizing_transform(&view.image)?;
    let n = view.object.len();
    let mut a = DMatrix::zeros(2 * n, 9);
    for (i, (o, m)) in view.object.iter().zip(&view.image).enumerate() {
        let [x, y] = apply_h(&t_obj, *o);
        let [u, v] = apply_h(&t_img, *m);
        let r0 = [x, y, 1.0, 0.0, 0.0, 0.0, -u * x, -u * y, -u];
        let r1 = [0.0, 0.0, 0.0, x, y, 1.0, -v * x, -v * y, -v];
        for j in 0..9 {
            a[(2 * i, j)] = r0[j];
            a[(2 * i + 1, j)] = r1[j];
        }
    }
    let (values, h) = smallest_eigen(a.transpose() * &a);
    // A second (near-)zero eigenvalue: the points do not fix a homography.
    if values[1] < 1e-10 * values[8] {
        return None;
    }
    let hn = Matrix3::new(h[0], h[1], h[2], h[3], h[4], h[5], h[6], h[7], h[8]);
    let hm = t_img.try_inverse()? * hn * t_obj;
    let hm = hm / hm.norm();
    hm.iter().all(|c| c.is_finite()).then_some(hm)
}

/// Zhang's `v_ij` row from the columns `i`, `j` of `h`.
fn v_row(h: &Matrix3<f64>, i: usize, j: usize) -> [f64; 6] {
    let (hi, hj) = (h.column(i), h.column(j));
    [
        hi[0] * hj[0],
        hi[0] * hj[1] + hi[1] * hj[0],
        hi[1] * hj[1],
        hi[2] * hj[0] + hi[0] * hj[2],
        hi[2] * hj[1] + hi[1] * hj[2],
        hi[2] * hj[2],
    ]
}

/// K from the homographies (Zhang's closed form), computed in image
/// coordinates scaled to about ±1 for conditioning.
fn intrinsics_from_homographies(
    hs: &[Matrix3<f64>],
    width: u32,
    height: u32,
) -> Result<Matrix3<f64>, CalibrationError> {
    let (w, h) = (f64::from(width), f64::from(height));
    let s = 2.0 / (w + h);
    let t = Matrix3::new(s, 0.0, -s * (w - 1.0) / 2.0, 0.0, s, -s * (h - 1.0) / 2.0, 0.0, 0.0, 1.0);
    let mut v = DMatrix::zeros(2 * hs.len(), 6);
    for (i, hm) in hs.iter().enumerate() {
        let hn = t * hm;
        let hn = hn / hn.norm();
        let v12 = v_row(&hn, 0, 1);
        let v11 = v_row(&hn, 0, 0);
        let v22 = v_row(&hn, 1, 1);
        for j in 0..6 {
            v[(2 * i, j)] = v12[j];
            v[(2 * i + 1, j)] = v11[j] - v22[j];
        }
    }
    let (values, b) = smallest_eigen(v.transpose() * &v);
    // Parallel boards give the same two constraints: the null space of V is
    // then (at least) three-dimensional.
    if values[1].is_nan() || values[1] <= 1e-9 * values[5] {
        return Err(CalibrationError::Degenerate);
    }
    let b = if b[0] < 0.0 { -b } else { b };
    let (b11, b12, b22, b13, b23, b33) = (b[0], b[1], b[2], b[3], b[4], b[5]);
    let den = b11 * b22 - b12 * b12;
    if !(b11 > 0.0 && den > 0.0) {
        return Err(CalibrationError::Degenerate);
    }
    let v0 = (b12 * b13 - b11 * b23) / den;
    let lambda = b33 - (b13 * b13 + v0 * (b12 * b13 - b11 * b23)) / b11;
    if (lambda / b11).is_nan() || lambda / b11 <= 0.0 {
        return Err(CalibrationError::Degenerate);
    }
    let alpha = (lambda / b11).sqrt();
    let beta = (lambda * b11 / den).sqrt();
    let gamma = -b12 * alpha * alpha * beta / lambda;
    let u0 = gamma * v0 / beta - b13 * alpha * alpha / lambda;
    // Skew is not modelled: drop gamma.
    let kn = Matrix3::new(alpha, 0.0, u0, 0.0, beta, v0, 0.0, 0.0, 1.0);
    let k = t.try_inverse().ok_or(CalibrationError::Degenerate)? * kn;
    if !(k.iter().all(|c| c.is_finite()) && k[(0, 0)] > 0.0 && k[(1, 1)] > 0.0) {
        return Err(CalibrationError::Degenerate);
    }
    Ok(k)
}

/// `camera_from_board` from `K⁻¹H`, with the board in front of the camera.
fn pose_from_homography(k_inv: &Matrix3<f64>, h: &Matrix3<f64>) -> Pose {
    let m = k_inv * h;
    let (c1, c2, c3) = (m.column(0).into_owned(), m.column(1).into_owned(), m.column(2).into_owned());
    let mut scale = 2.0 / (c1.norm() + c2.norm());
    if c3.z * scale < 0.0 {
        scale = -scale;
    }
    let (r1, r2, t) = (c1 * scale, c2 * scale, c3 * scale);
    let r = Matrix3::from_columns(&[r1, r2, r1.cross(&r2)]);
    let svd = r.svd(true, true);
    let (u, vt) = (svd.u.unwrap_or_else(Matrix3::identity), svd.v_t.unwrap_or_else(Matrix3::identity));
    let mut d = Matrix3::identity();
    d[(2, 2)] = (u * vt).determinant().signum();
    Pose::new(u * d * vt, t)
}

struct Problem<'a> {
    views: &'a [BoardView],
    width: u32,
    height: u32,
}

impl lm::LeastSquares for Problem<'_> {
    fn residuals(&self, params: &DVector<f64>) -> Option<DVector<f64>> {
        Problem::residuals(self, params)
    }
    fn normal_equations(&self, params: &DVector<f64>, r: &DVector<f64>) -> Option<(DMatrix<f64>, DVector<f64>)> {
        Problem::normal_equations(self, params, r)
    }
}

struct LmResult {
    params: DVector<f64>,
    /// JᵀJ at the solution (active parameters; identity rows for fixed ones).
    jtj: DMatrix<f64>,
    iterations: usize,
}

impl Problem<'_> {
    fn camera(&self, intr: &[f64]) -> CameraModel {
        CameraModel {
            width: self.width,
            height: self.height,
            fx: intr[0],
            fy: intr[1],
            cx: intr[2],
            cy: intr[3],
            distortion: Distortion::from_array([intr[4], intr[5], intr[6], intr[7], intr[8]]),
            projection: Projection::Pinhole,
        }
    }

    /// Residuals (projected − observed, px) of one view into `out`; false if a
    /// corner falls behind the camera.
    fn view_residuals(&self, intr: &[f64], pose: &[f64], view: &BoardView, out: &mut [f64]) -> bool {
        let cam = self.camera(intr);
        let p = Pose::from_rotation_vector(
            Vector3::new(pose[0], pose[1], pose[2]),
            Vector3::new(pose[3], pose[4], pose[5]),
        );
        for (i, (o, m)) in view.object.iter().zip(&view.image).enumerate() {
            let Some(px) = cam.project(&p.transform_point(&Vector3::new(o[0], o[1], 0.0))) else {
                return false;
            };
            out[2 * i] = px.x - m[0];
            out[2 * i + 1] = px.y - m[1];
        }
        true
    }

    /// All residuals, or `None` if a corner falls behind the camera.
    fn residuals(&self, params: &DVector<f64>) -> Option<DVector<f64>> {
        let n: usize = self.views.iter().map(|v| 2 * v.object.len()).sum();
        let mut r = DVector::zeros(n);
        let mut o = 0;
        for (i, v) in self.views.iter().enumerate() {
            let pose = &params.as_slice()[N_INTR + N_POSE * i..N_INTR + N_POSE * (i + 1)];
            let len = 2 * v.object.len();
            if !self.view_residuals(&params.as_slice()[..N_INTR], pose, v, &mut r.as_mut_slice()[o..o + len]) {
                return None;
            }
            o += len;
        }
        r.iter().all(|c| c.is_finite()).then_some(r)
    }

    /// `JᵀJ` and `Jᵀr` by central differences, view by view; `None` if a
    /// perturbed corner falls behind the camera.
    fn normal_equations(&self, params: &DVector<f64>, r: &DVector<f64>) -> Option<(DMatrix<f64>, DVector<f64>)> {
        let np = params.len();
        let mut jtj = DMatrix::zeros(np, np);
        let mut jtr = DVector::zeros(np);
        let mut o = 0;
        for (vi, v) in self.views.iter().enumerate() {
            let len = 2 * v.object.len();
            let idx: Vec<usize> = (0..N_INTR).chain(N_INTR + N_POSE * vi..N_INTR + N_POSE * (vi + 1)).collect();
            let mut jv = DMatrix::zeros(len, idx.len());
            let (mut plus, mut minus) = (vec![0.0; len], vec![0.0; len]);
            for (c, &pi) in idx.iter().enumerate() {
                let h = 1e-6 * (1.0 + params[pi].abs());
                let mut p = params.clone();
                p[pi] += h;
                let ok_p = self.view_residuals(
                    &p.as_slice()[..N_INTR],
                    &p.as_slice()[N_INTR + N_POSE * vi..N_INTR + N_POSE * (vi + 1)],
                    v,
                    &mut plus,
                );
                p[pi] -= 2.0 * h;
                let ok_m = self.view_residuals(
                    &p.as_slice()[..N_INTR],
                    &p.as_slice()[N_INTR + N_POSE * vi..N_INTR + N_POSE * (vi + 1)],
                    v,
                    &mut minus,
                );
                if !(ok_p && ok_m) {
                    return None;
                }
                for k in 0..len {
                    jv[(k, c)] = (plus[k] - minus[k]) / (2.0 * h);
                }
            }
            let rv = r.rows(o, len);
            let a = jv.transpose() * &jv;
            let g = jv.transpose() * rv;
            for (a_i, &pi) in idx.iter().enumerate() {
                jtr[pi] += g[a_i];
                for (b_i, &pj) in idx.iter().enumerate() {
                    jtj[(pi, pj)] += a[(a_i, b_i)];
                }
            }
            o += len;
        }
        Some((jtj, jtr))
    }

    fn levenberg_marquardt(
        &self,
        params: DVector<f64>,
        active: &[bool],
        max_iterations: usize,
    ) -> Result<LmResult, CalibrationError> {
        let fail = |why: &str| CalibrationError::Refinement { why: why.to_owned() };
        let out = lm::levenberg_marquardt(self, params, active, max_iterations).map_err(|e| match e {
            lm::LmFailure::Start => fail("the initial poses put corners behind the camera"),
            lm::LmFailure::NormalEquations => fail("a corner lies on the camera plane"),
        })?;
        let params = out.params;
        if !params.iter().all(|c| c.is_finite()) || params[0] <= 0.0 || params[1] <= 0.0 {
            return Err(fail("the focal length left the positive range"));
        }
        Ok(LmResult { params, jtj: out.jtj, iterations: out.iterations })
    }

    fn report(&self, lm: &LmResult, active: &[bool]) -> CameraCalibration {
        let p = &lm.params;
        let camera = self.camera(&p.as_slice()[..N_INTR]);
        let poses: Vec<Pose> = (0..self.views.len())
            .map(|i| {
                let o = N_INTR + N_POSE * i;
                Pose::from_rotation_vector(
                    Vector3::new(p[o], p[o + 1], p[o + 2]),
                    Vector3::new(p[o + 3], p[o + 4], p[o + 5]),
                )
            })
            .collect();
        let r = self.residuals(p).unwrap_or_else(|| DVector::zeros(0));
        let mut per_view_rms_px = Vec::with_capacity(self.views.len());
        let mut o = 0;
        let mut total = 0.0;
        let mut n_pts = 0;
        for v in self.views {
            let len = 2 * v.object.len();
            let ss = if r.len() >= o + len { r.rows(o, len).norm_squared() } else { f64::NAN };
            per_view_rms_px.push((ss / v.object.len() as f64).sqrt());
            total += ss;
            n_pts += v.object.len();
            o += len;
        }
        let rms_px = (total / n_pts as f64).sqrt();
        let n_active = active.iter().filter(|&&a| a).count();
        let dof = (2 * n_pts).saturating_sub(n_active).max(1);
        let sigma2 = total / dof as f64;
        let cov = lm.jtj.clone().try_inverse();
        let se = |i: usize| match (&cov, active[i]) {
            (Some(c), true) => (c[(i, i)] * sigma2).max(0.0).sqrt(),
            (None, true) => f64::NAN,
            _ => 0.0,
        };
        let std_errors = IntrinsicsStdErr {
            fx: se(0),
            fy: se(1),
            cx: se(2),
            cy: se(3),
            k1: se(4),
            k2: se(5),
            p1: se(6),
            p2: se(7),
            k3: se(8),
        };
        let mut sorted = per_view_rms_px.clone();
        sorted.sort_by(f64::total_cmp);
        let median = if sorted.len() % 2 == 1 {
            sorted[sorted.len() / 2]
        } else {
            (sorted[sorted.len() / 2 - 1] + sorted[sorted.len() / 2]) / 2.0
        };
        let outlier_views = outliers(&per_view_rms_px, median);
        CameraCalibration {
            camera,
            poses,
            rms_px,
            per_view_rms_px,
            std_errors,
            outlier_views,
            iterations: lm.iterations,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Vector2;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    fn truth() -> CameraModel {
        CameraModel {
            width: 1280,
            height: 1024,
            fx: 1800.0,
            fy: 1790.0,
            cx: 652.3,
            cy: 498.7,
            distortion: Distortion { k1: -0.1, k2: 0.05, p1: 1e-3, p2: -5e-4, k3: 0.0 },
            projection: Projection::Pinhole,
        }
    }

    fn gauss(rng: &mut ChaCha8Rng) -> f64 {
        let u1: f64 = rng.gen_range(f64::EPSILON..1.0);
        let u2: f64 = rng.gen();
        (-2.0 * u1.ln()).sqrt() * (2.0 * std::f64::consts::PI * u2).cos()
    }

    fn board() -> Vec<[f64; 2]> {
        (0..7).flat_map(|j| (0..9).map(move |i| [f64::from(i) * 20.0, f64::from(j) * 20.0])).collect()
    }

    /// A board pose with the given tilt, at distance `d`, its centre seen at pixel `(u, v)`.
    fn pose_at(rvec: Vector3<f64>, d: f64, u: f64, v: f64, cam: &CameraModel) -> Pose {
        let r = *Rotation3::new(rvec).matrix();
        let ray = Vector3::new((u - cam.cx) / cam.fx, (v - cam.cy) / cam.fy, 1.0);
        let centre = Vector3::new(80.0, 60.0, 0.0);
        Pose::new(r, ray * d - r * centre)
    }

    fn render(cam: &CameraModel, poses: &[Pose], sigma: f64, rng: &mut ChaCha8Rng) -> Vec<BoardView> {
        poses
            .iter()
            .map(|p| {
                let mut view = BoardView::default();
                for o in board() {
                    let px = cam.project(&p.transform_point(&Vector3::new(o[0], o[1], 0.0))).unwrap();
                    if cam.contains(px.x, px.y) {
                        view.object.push(o);
                        view.image.push([px.x + sigma * gauss(rng), px.y + sigma * gauss(rng)]);
                    }
                }
                view
            })
            .collect()
    }

    /// Ten poses, 400–700 mm, tilts 20–35°, the board centres spread over the
    /// whole image (near its corners and edges, and at its centre); at least
    /// 20 corners of each view inside the image.
    fn poses(cam: &CameraModel, rng: &mut ChaCha8Rng) -> Vec<Pose> {
        let centres = [
            (200.0, 170.0),
            (1080.0, 170.0),
            (200.0, 850.0),
            (1080.0, 850.0),
            (640.0, 150.0),
            (640.0, 870.0),
            (170.0, 512.0),
            (1110.0, 512.0),
            (640.0, 512.0),
            (560.0, 450.0),
        ];
        let mut out = Vec::new();
        while out.len() < centres.len() {
            let (u, v) = centres[out.len()];
            let tilt = rng.gen_range(20f64..35.0).to_radians();
            let dir = rng.gen_range(0.0..std::f64::consts::TAU);
            let spin = rng.gen_range(-0.3..0.3);
            let rvec = Vector3::new(tilt * dir.cos(), tilt * dir.sin(), spin);
            let d = rng.gen_range(400.0..700.0);
            let p = pose_at(rvec, d, u, v, cam);
            let inside = board()
                .iter()
                .filter(|o| {
                    cam.project(&p.transform_point(&Vector3::new(o[0], o[1], 0.0)))
                        .is_some_and(|px| cam.contains(px.x, px.y))
                })
                .count();
            if inside >= 20 {
                out.push(p);
            }
        }
        out
    }

    /// Largest pixel distance, over a 17×17 grid on the whole image, between
    /// where the truth and the estimate image the same ray, after turning the
    /// estimate's rays by the best-fitting small rotation `w` (a camera
    /// rotation is absorbed by the board poses, so a principal point error
    /// and a rotation trade off; `w = 0` gives the unaligned difference).
    fn reprojection_diff(truth: &CameraModel, est: &CameraModel, align: bool) -> f64 {
        let grid: Vec<(Vector2<f64>, Vector3<f64>)> = (0..=16)
            .flat_map(|j| (0..=16).map(move |i| (f64::from(i) * 1279.0 / 16.0, f64::from(j) * 1023.0 / 16.0)))
            .map(|(u, v)| {
                let n = truth.undistort_pixel(u, v).unwrap();
                (Vector2::new(u, v), Vector3::new(n.x, n.y, 1.0))
            })
            .collect();
        let resid = |w: &Vector3<f64>| -> DVector<f64> {
            let r = Rotation3::new(*w);
            DVector::from_iterator(
                2 * grid.len(),
                grid.iter().flat_map(|(px, ray)| {
                    let q = est.project(&(r * ray)).unwrap() - px;
                    [q.x, q.y]
                }),
            )
        };
        let mut w = Vector3::zeros();
        if align {
            for _ in 0..10 {
                let r0 = resid(&w);
                let mut j = DMatrix::zeros(r0.len(), 3);
                for k in 0..3 {
                    let mut wp = w;
                    wp[k] += 1e-7;
                    j.set_column(k, &((resid(&wp) - &r0) / 1e-7));
                }
                let step = (j.transpose() * &j).cholesky().unwrap().solve(&(j.transpose() * -r0));
                w += Vector3::new(step[0], step[1], step[2]);
            }
        }
        let r = resid(&w);
        (0..grid.len()).map(|i| r[2 * i].hypot(r[2 * i + 1])).fold(0.0, f64::max)
    }

    /// Calibrates ten rendered views with corner noise `sigma`; returns the
    /// calibration, the poses and the aligned truth-vs-estimate difference (px).
    fn run(seed: u64, sigma: f64) -> (CameraCalibration, Vec<Pose>, f64) {
        let cam = truth();
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let poses = poses(&cam, &mut rng);
        let views = render(&cam, &poses, sigma, &mut rng);
        let cal = calibrate_camera(&views, 1280, 1024, &CameraCalibOptions::default()).unwrap();
        let c = &cal.camera;
        let diff = reprojection_diff(&cam, c, true);
        eprintln!(
            "sigma {sigma}: fx {:.3} ({:+.4} %) fy {:.3} ({:+.4} %) cx {:.3} ({:+.3}) cy {:.3} ({:+.3}) {:?} \
             rms {:.4} px, truth vs estimate {:.4} px (unaligned {:.4}), {} iterations, {:?}",
            c.fx,
            100.0 * (c.fx / cam.fx - 1.0),
            c.fy,
            100.0 * (c.fy / cam.fy - 1.0),
            c.cx,
            c.cx - cam.cx,
            c.cy,
            c.cy - cam.cy,
            c.distortion,
            cal.rms_px,
            diff,
            reprojection_diff(&cam, c, false),
            cal.iterations,
            cal.std_errors
        );
        (cal, poses, diff)
    }

    #[test]
    fn recovers_a_synthetic_camera() {
        let cam = truth();
        let (cal, poses, diff) = run(7, 0.05);
        let c = cal.camera;
        assert!((c.fx / cam.fx - 1.0).abs() < 2e-3, "fx {}", c.fx);
        assert!((c.fy / cam.fy - 1.0).abs() < 2e-3, "fy {}", c.fy);
        assert!((c.cx - cam.cx).abs() < 1.0, "cx {}", c.cx);
        assert!((c.cy - cam.cy).abs() < 1.0, "cy {}", c.cy);
        // At σ = 0.05 px the focal length alone is known to ±0.04 % (one σ), i.e.
        // ±0.25 px at the image corners: 0.1 px over the whole image is reached
        // at lower noise (next test), here the bound is 0.5 px.
        assert!(diff < 0.5, "truth vs estimate differ by {diff} px");
        // 2D RMS per corner of N(0, σ²) noise per coordinate is σ√2 ≈ 0.071 px.
        assert!((0.03..0.08).contains(&cal.rms_px), "rms {}", cal.rms_px);
        assert_eq!(cal.poses.len(), 10);
        assert_eq!(cal.per_view_rms_px.len(), 10);
        assert!(cal.outlier_views.is_empty(), "{:?}", cal.outlier_views);
        // Poses recovered: board origin within 2 mm, rotation within 0.1°.
        for (t, e) in poses.iter().zip(&cal.poses) {
            assert!((t.translation - e.translation).norm() < 2.0);
            assert!(t.inverse().compose(e).rotation_angle().to_degrees() < 0.1);
        }
        // The standard errors are plausible: the truth lies within 4 σ.
        let se = cal.std_errors;
        for (est, tru, s) in
            [(c.fx, cam.fx, se.fx), (c.fy, cam.fy, se.fy), (c.cx, cam.cx, se.cx), (c.cy, cam.cy, se.cy)]
        {
            assert!(s > 0.0 && (est - tru).abs() < 4.0 * s, "{est} vs {tru}, se {s}");
        }
        let d = c.distortion;
        assert!(
            (d.k1 + 0.1).abs() < 4.0 * se.k1 && (d.p1 - 1e-3).abs() < 4.0 * se.p1 && (d.p2 + 5e-4).abs() < 4.0 * se.p2
        );
    }

    #[test]
    fn reproduces_the_lens_over_the_whole_image_at_low_noise() {
        let (cal, _, diff) = run(7, 0.01);
        assert!(diff < 0.1, "truth vs estimate differ by {diff} px");
        assert!((0.006..0.016).contains(&cal.rms_px), "rms {}", cal.rms_px);
    }

    #[test]
    fn noise_free_views_converge_exactly_and_fix_k3_holds_it() {
        let cam = truth();
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let poses = poses(&cam, &mut rng);
        let views = render(&cam, &poses[..5], 0.0, &mut rng);
        let opts = CameraCalibOptions { fix_k3: true, ..CameraCalibOptions::default() };
        let cal = calibrate_camera(&views, 1280, 1024, &opts).unwrap();
        assert!(cal.rms_px < 1e-6, "rms {}", cal.rms_px);
        assert_eq!(cal.camera.distortion.k3, 0.0);
        assert_eq!(cal.std_errors.k3, 0.0);
        assert!((cal.camera.fx - cam.fx).abs() < 1e-3);
    }

    #[test]
    fn outliers_need_three_medians_and_a_tenth_of_a_pixel() {
        let per = [0.004, 0.005, 0.015, 0.004, f64::NAN, 0.5, 0.005];
        assert_eq!(outliers(&per, 0.005), vec![5]);
        assert_eq!(outliers(&[0.2, 0.25, 0.9, 0.22], 0.235), vec![2]);
        assert!(outliers(&[0.2, 0.25, 0.6, 0.22], 0.235).is_empty());
    }

    #[test]
    fn flags_an_outlier_view() {
        let cam = truth();
        let mut rng = ChaCha8Rng::seed_from_u64(11);
        let poses = poses(&cam, &mut rng);
        let mut views = render(&cam, &poses, 0.05, &mut rng);
        for p in &mut views[4].image {
            p[0] += 1.5 * gauss(&mut rng);
            p[1] += 1.5 * gauss(&mut rng);
        }
        let cal = calibrate_camera(&views, 1280, 1024, &CameraCalibOptions::default()).unwrap();
        assert_eq!(cal.outlier_views, vec![4]);
    }

    #[test]
    fn bad_inputs_are_errors() {
        let cam = truth();
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        let poses = poses(&cam, &mut rng);
        let views = render(&cam, &poses, 0.05, &mut rng);
        let opts = CameraCalibOptions::default();

        let e = calibrate_camera(&views[..2], 1280, 1024, &opts).unwrap_err();
        assert_eq!(e.to_string(), "2 views, expected at least 3");

        let mut v = views[..4].to_vec();
        v[2].image.pop();
        let e = calibrate_camera(&v, 1280, 1024, &opts).unwrap_err();
        let n = v[2].object.len();
        assert!(
            matches!(e, CalibrationError::Mismatch { view: 2, object, image } if object == n && image == n - 1),
            "{e}"
        );

        let mut v = views[..4].to_vec();
        v[1].object.truncate(3);
        v[1].image.truncate(3);
        let e = calibrate_camera(&v, 1280, 1024, &opts).unwrap_err();
        assert_eq!(e.to_string(), "view 1 has 3 points, expected at least 4");

        let mut v = views[..4].to_vec();
        v[3].image[5][1] = f64::NAN;
        let e = calibrate_camera(&v, 1280, 1024, &opts).unwrap_err();
        assert!(matches!(e, CalibrationError::NonFinite { view: 3, point: 5 }), "{e}");

        let mut v = views[..4].to_vec();
        for (i, p) in v[0].object.iter_mut().enumerate() {
            *p = [i as f64, 2.0 * i as f64];
        }
        let e = calibrate_camera(&v, 1280, 1024, &opts).unwrap_err();
        assert!(matches!(e, CalibrationError::Collinear { view: 0 }), "{e}");

        let e = calibrate_camera(&views, 0, 1024, &opts).unwrap_err();
        assert!(matches!(e, CalibrationError::ImageSize { .. }), "{e}");
    }

    #[test]
    fn parallel_views_are_degenerate() {
        let cam = truth();
        let mut rng = ChaCha8Rng::seed_from_u64(9);
        let tilt = Vector3::new(0.3, 0.2, 0.0);
        // Same board plane orientation, translated and turned about the board normal.
        let base = Rotation3::new(tilt);
        let poses: Vec<Pose> = (0..6)
            .map(|i| {
                let spin = Rotation3::new(Vector3::new(0.0, 0.0, 0.1 * f64::from(i)));
                let r = base * spin;
                let u = 450.0 + 60.0 * f64::from(i);
                let v = 400.0 + 40.0 * f64::from(i % 3);
                pose_at(r.scaled_axis(), 500.0 + 30.0 * f64::from(i), u, v, &cam)
            })
            .collect();
        for sigma in [0.0, 0.05] {
            let views = render(&cam, &poses, sigma, &mut rng);
            let e = calibrate_camera(&views, 1280, 1024, &CameraCalibOptions::default()).unwrap_err();
            assert!(matches!(e, CalibrationError::Degenerate), "sigma {sigma}: {e}");
            assert_eq!(e.to_string(), "the views are all parallel to each other: tilt the board between views");
        }
    }
}
