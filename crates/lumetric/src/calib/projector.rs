//! Projector coordinates of board corners from decoded correspondences
//! (Moreno & Taubin 2012, "Simple, accurate, and robust projector-camera
//! calibration").
//!
//! A Gray code gives every camera pixel a whole projector pixel: reading the
//! correspondence at a corner's nearest camera pixel is off by up to half a
//! projector pixel (≈ 0.3 px RMS per axis). Around a board corner the board is
//! a plane, so camera → projector is locally a homography. For each corner,
//! [`projector_corners`] takes the decoded pixels ([`Status::Valid`], finite
//! `proj_x` and `proj_y`) in a `(2h+1)²` window centred on the corner's nearest
//! camera pixel, fits that homography by the normalised DLT (Hartley), and maps
//! the sub-pixel corner through it: the quantisation averages out over the
//! window's hundreds of pixels.
//!
//! With [`ProjectorCornerOptions::reject_outliers`], the points whose residual
//! exceeds `median + 3·1.4826·MAD` of all points' residuals (never less than
//! one projector pixel, the quantisation step) are dropped and the homography
//! fitted again; this is repeated (at most five passes) while the kept set
//! changes, since wrong codes (a flipped high bit) bend the first fit.
//!
//! A corner with fewer than [`ProjectorCornerOptions::min_points`] usable
//! pixels, or whose window does not fix a homography, gets `projector: None`.

use nalgebra::{Matrix3, SMatrix, SymmetricEigen, Vector3};

use crate::codec::{Correspondence, Status};

/// Most outlier-rejection passes of one corner.
const MAX_REJECTION_PASSES: usize = 5;

/// Options of [`projector_corners`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ProjectorCornerOptions {
    /// Half the window side `h`, camera px: the window is `(2h+1)²` pixels.
    pub half_window_px: usize,
    /// Fewest usable pixels (after outlier rejection) for a corner to get
    /// projector coordinates.
    pub min_points: usize,
    /// Drop points with a residual above `median + 3·1.4826·MAD` (at least 1
    /// projector px) and fit again, up to five passes.
    pub reject_outliers: bool,
}

impl Default for ProjectorCornerOptions {
    fn default() -> Self {
        Self { half_window_px: 20, min_points: 50, reject_outliers: true }
    }
}

/// The projector coordinates of one board corner.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ProjectorCorner {
    /// Projector px (pixel centres at integers), or `None` when the window has
    /// too few decoded pixels or does not fix a homography.
    pub projector: Option<[f64; 2]>,
    /// Pixels the final homography was fitted to.
    pub points_used: usize,
    /// RMS of the final fit's residuals (2D distance), projector px; NaN when
    /// there was no fit.
    pub residual_px: f64,
}

impl ProjectorCorner {
    fn none(points_used: usize) -> Self {
        Self { projector: None, points_used, residual_px: f64::NAN }
    }
}

/// Projector coordinates of every camera corner `[x, y]` (camera px), in the
/// same order; see the [module documentation](self). Never fails: a corner
/// that cannot be mapped (outside the image, too few decoded neighbours, a
/// correspondence without `proj_x` or `proj_y`) gets `projector: None`.
#[must_use]
pub fn projector_corners(
    corr: &Correspondence,
    corners_camera: &[[f64; 2]],
    opts: &ProjectorCornerOptions,
) -> Vec<ProjectorCorner> {
    let (Some(px), Some(py)) = (&corr.proj_x, &corr.proj_y) else {
        return vec![ProjectorCorner::none(0); corners_camera.len()];
    };
    let (w, h) = corr.size();
    if px.size() != (w, h) || py.size() != (w, h) {
        return vec![ProjectorCorner::none(0); corners_camera.len()];
    }
    let hw = opts.half_window_px as i64;
    let min_points = opts.min_points.max(4);
    corners_camera
        .iter()
        .map(|c| {
            if !(c[0].is_finite() && c[1].is_finite()) {
                return ProjectorCorner::none(0);
            }
            let (cx, cy) = (c[0].round(), c[1].round());
            if cx < 0.0 || cy < 0.0 || cx > (w as f64 - 1.0) || cy > (h as f64 - 1.0) {
                return ProjectorCorner::none(0);
            }
            let (cx, cy) = (cx as i64, cy as i64);
            let mut cam = Vec::new();
            let mut proj = Vec::new();
            for y in (cy - hw).max(0)..=(cy + hw).min(h as i64 - 1) {
                for x in (cx - hw).max(0)..=(cx + hw).min(w as i64 - 1) {
                    let (x, y) = (x as usize, y as usize);
                    if corr.status[(x, y)] != Status::Valid as u8 {
                        continue;
                    }
                    let (u, v) = (f64::from(px[(x, y)]), f64::from(py[(x, y)]));
                    if u.is_finite() && v.is_finite() {
                        cam.push([x as f64, y as f64]);
                        proj.push([u, v]);
                    }
                }
            }
            fit_corner(&cam, &proj, *c, min_points, opts.reject_outliers)
        })
        .collect()
}

fn fit_corner(
    cam: &[[f64; 2]],
    proj: &[[f64; 2]],
    corner: [f64; 2],
    min_points: usize,
    reject: bool,
) -> ProjectorCorner {
    if cam.len() < min_points {
        return ProjectorCorner::none(cam.len());
    }
    let Some(mut hm) = homography_dlt(cam, proj) else {
        return ProjectorCorner::none(cam.len());
    };
    let mut res = residuals(&hm, cam, proj);
    let mut used = cam.len();
    // Rejection passes: thresholds from the residuals of the fit to all points,
    // then refits to the kept points, until the kept set stops shrinking.
    for _ in 0..if reject { MAX_REJECTION_PASSES } else { 0 } {
        let all = residuals(&hm, cam, proj);
        let med = median(&all);
        let mad = median(&all.iter().map(|r| (r - med).abs()).collect::<Vec<_>>());
        let thr = (med + 3.0 * 1.4826 * mad).max(1.0);
        let keep: Vec<usize> = (0..cam.len()).filter(|&i| all[i] <= thr).collect();
        if keep.len() == used {
            break;
        }
        let c2: Vec<[f64; 2]> = keep.iter().map(|&i| cam[i]).collect();
        let p2: Vec<[f64; 2]> = keep.iter().map(|&i| proj[i]).collect();
        if c2.len() < min_points {
            return ProjectorCorner::none(c2.len());
        }
        let Some(h2) = homography_dlt(&c2, &p2) else {
            return ProjectorCorner::none(c2.len());
        };
        hm = h2;
        res = residuals(&hm, &c2, &p2);
        used = c2.len();
    }
    let rms = (res.iter().map(|r| r * r).sum::<f64>() / res.len() as f64).sqrt();
    let p = apply(&hm, corner);
    ProjectorCorner {
        projector: (p[0].is_finite() && p[1].is_finite()).then_some(p),
        points_used: used,
        residual_px: rms,
    }
}

fn residuals(hm: &Matrix3<f64>, cam: &[[f64; 2]], proj: &[[f64; 2]]) -> Vec<f64> {
    cam.iter()
        .zip(proj)
        .map(|(c, p)| {
            let q = apply(hm, *c);
            (q[0] - p[0]).hypot(q[1] - p[1])
        })
        .collect()
}

fn median(v: &[f64]) -> f64 {
    let mut s = v.to_vec();
    s.sort_by(f64::total_cmp);
    let n = s.len();
    if n == 0 {
        f64::NAN
    } else if n % 2 == 1 {
        s[n / 2]
    } else {
        (s[n / 2 - 1] + s[n / 2]) / 2.0
    }
}

fn apply(h: &Matrix3<f64>, p: [f64; 2]) -> [f64; 2] {
    let q = h * Vector3::new(p[0], p[1], 1.0);
    [q.x / q.z, q.y / q.z]
}

/// Mean and the Hartley scale (mean distance √2) of `pts`.
fn normalisation(pts: &[[f64; 2]]) -> Option<Matrix3<f64>> {
    let n = pts.len() as f64;
    let (mx, my) = pts.iter().fold((0.0, 0.0), |(a, b), p| (a + p[0], b + p[1]));
    let (mx, my) = (mx / n, my / n);
    let d = pts.iter().map(|p| (p[0] - mx).hypot(p[1] - my)).sum::<f64>() / n;
    if d.is_nan() || d <= 1e-12 {
        return None;
    }
    let s = std::f64::consts::SQRT_2 / d;
    Some(Matrix3::new(s, 0.0, -s * mx, 0.0, s, -s * my, 0.0, 0.0, 1.0))
}

/// `src → dst` homography by the normalised DLT (AᵀA accumulated, its smallest
/// eigenvector); `None` when the points do not fix one.
pub(crate) fn homography_dlt(src: &[[f64; 2]], dst: &[[f64; 2]]) -> Option<Matrix3<f64>> {
    if src.len() < 4 || src.len() != dst.len() {
        return None;
    }
    let ts = normalisation(src)?;
    let td = normalisation(dst)?;
    let mut ata = SMatrix::<f64, 9, 9>::zeros();
    for (s, d) in src.iter().zip(dst) {
        let [x, y] = apply(&ts, *s);
        let [u, v] = apply(&td, *d);
        let r0 = SMatrix::<f64, 9, 1>::from_column_slice(&[x, y, 1.0, 0.0, 0.0, 0.0, -u * x, -u * y, -u]);
        let r1 = SMatrix::<f64, 9, 1>::from_column_slice(&[0.0, 0.0, 0.0, x, y, 1.0, -v * x, -v * y, -v]);
        ata += r0 * r0.transpose() + r1 * r1.transpose();
    }
    let eig = SymmetricEigen::new(ata);
    let mut order: Vec<usize> = (0..9).collect();
    order.sort_by(|&a, &b| eig.eigenvalues[a].total_cmp(&eig.eigenvalues[b]));
    if eig.eigenvalues[order[1]] < 1e-10 * eig.eigenvalues[order[8]] {
        return None;
    }
    let e = eig.eigenvectors.column(order[0]);
    let hn = Matrix3::new(e[0], e[1], e[2], e[3], e[4], e[5], e[6], e[7], e[8]);
    let hm = td.try_inverse()? * hn * ts;
    let hm = hm / hm.norm();
    hm.iter().all(|c| c.is_finite()).then_some(hm)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::image::Image;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    const W: usize = 640;
    const H: usize = 480;

    /// A plane seen by camera and projector: camera px → projector px.
    fn truth() -> Matrix3<f64> {
        // Scale ≈ 1.6 projector px per camera px, a rotation, and perspective.
        Matrix3::new(1.55, 0.12, 40.0, -0.08, 1.62, 25.0, 6e-5, -4e-5, 1.0)
    }

    /// Gray-decoded correspondence of the plane: each camera pixel gets the
    /// projector pixel containing its true position (`floor(x + 0.5)`, centres
    /// at integers), with `holes` of the pixels undecodable and the rectangle
    /// `dead` (x0, y0, x1, y1) in shadow.
    fn correspondence(holes: f64, dead: (usize, usize, usize, usize), rng: &mut ChaCha8Rng) -> Correspondence {
        let hm = truth();
        let mut px = Image::new(W, H, f32::NAN);
        let mut py = Image::new(W, H, f32::NAN);
        let mut status = Image::new(W, H, Status::Valid as u8);
        for y in 0..H {
            for x in 0..W {
                let in_dead = x >= dead.0 && x < dead.2 && y >= dead.1 && y < dead.3;
                if in_dead {
                    status[(x, y)] = Status::Shadow as u8;
                } else if rng.gen::<f64>() < holes {
                    status[(x, y)] = Status::LowContrast as u8;
                } else {
                    let p = apply(&hm, [x as f64, y as f64]);
                    px[(x, y)] = (p[0] + 0.5).floor() as f32;
                    py[(x, y)] = (p[1] + 0.5).floor() as f32;
                }
            }
        }
        Correspondence {
            proj_x: Some(px),
            proj_y: Some(py),
            status,
            quality: Image::new(W, H, 50.0),
            texture: Image::new(W, H, 100.0),
            projector_size: (1280, 800),
        }
    }

    #[test]
    fn sub_pixel_corners_from_quantised_codes() {
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let corr = correspondence(0.2, (500, 350, 640, 480), &mut rng);
        let corners: Vec<[f64; 2]> =
            (0..60).map(|_| [rng.gen_range(40.0..460.0), rng.gen_range(40.0..330.0)]).collect();
        let out = projector_corners(&corr, &corners, &ProjectorCornerOptions::default());
        assert_eq!(out.len(), corners.len());
        let (mut fit2, mut near2) = (0.0, 0.0);
        for (c, r) in corners.iter().zip(&out) {
            let t = apply(&truth(), *c);
            let p = r.projector.expect("corner with a full window");
            let e = (p[0] - t[0]).hypot(p[1] - t[1]);
            assert!(e < 0.1, "corner {c:?}: error {e} px");
            fit2 += e * e;
            // Nearest-pixel lookup, for comparison.
            let (x, y) = (c[0].round() as usize, c[1].round() as usize);
            let n = apply(&truth(), [x as f64, y as f64]);
            let n = [(n[0] + 0.5).floor(), (n[1] + 0.5).floor()];
            near2 += (n[0] - t[0]).powi(2) + (n[1] - t[1]).powi(2);
            // ~80 % of 41² pixels, quantisation residual ≈ 0.41 px RMS (2D).
            assert!(r.points_used > 1000, "{}", r.points_used);
            assert!((0.3..0.6).contains(&r.residual_px), "{}", r.residual_px);
        }
        let n = corners.len() as f64;
        let (fit, near) = ((fit2 / n).sqrt(), (near2 / n).sqrt());
        eprintln!("local homography {fit:.4} px RMS, nearest pixel {near:.4} px RMS");
        assert!(fit < 0.05, "{fit}");
        assert!(near > 0.3, "{near}");
    }

    #[test]
    fn undecodable_corners_get_none() {
        let mut rng = ChaCha8Rng::seed_from_u64(2);
        let corr = correspondence(0.1, (300, 200, 400, 300), &mut rng);
        let corners = [[350.0, 250.0], [310.3, 210.2], [-5.0, 10.0], [f64::NAN, 3.0], [150.0, 150.0]];
        let out = projector_corners(&corr, &corners, &ProjectorCornerOptions::default());
        // Centre of a 100 px dead square: no decoded pixel within 20 px.
        assert_eq!(out[0].projector, None);
        assert_eq!(out[0].points_used, 0);
        // Near its corner: its window holds ~1/3 decoded pixels.
        assert!(out[1].projector.is_some());
        // Deeper inside: ~144 decoded pixels, fewer than asked for.
        let strict = ProjectorCornerOptions { min_points: 200, ..ProjectorCornerOptions::default() };
        let deep = projector_corners(&corr, &[[318.0, 218.0]], &strict)[0];
        assert_eq!(deep.projector, None);
        assert!((100..200).contains(&deep.points_used), "{}", deep.points_used);
        assert_eq!(out[2].projector, None);
        assert_eq!(out[3].projector, None);
        assert!(out[4].projector.is_some());
        // At the image corner the window is clipped (24 × 25 pixels) and still fits.
        let edge = projector_corners(&corr, &[[3.2, 4.4]], &ProjectorCornerOptions::default())[0];
        let t = apply(&truth(), [3.2, 4.4]);
        let p = edge.projector.unwrap();
        assert!((p[0] - t[0]).hypot(p[1] - t[1]) < 0.1 && (400..600).contains(&edge.points_used), "{edge:?}");
        // A correspondence without proj_y: every corner None.
        let mut c = corr.clone();
        c.proj_y = None;
        assert!(projector_corners(&c, &corners, &ProjectorCornerOptions::default())
            .iter()
            .all(|r| r.projector.is_none()));
    }

    proptest::proptest! {
        /// Exact correspondences of any well-conditioned homography give it back.
        #[test]
        fn dlt_recovers_homographies(
            a in 0.5f64..2.0, b in -0.3f64..0.3, c in -0.3f64..0.3, d in 0.5f64..2.0,
            tx in -100.0f64..100.0, ty in -100.0f64..100.0, g in -1e-3f64..1e-3, h in -1e-3f64..1e-3,
        ) {
            let hm = Matrix3::new(a, b, tx, c, d, ty, g, h, 1.0);
            let src: Vec<[f64; 2]> = (0..25).map(|i| [f64::from(i % 5) * 40.0 + 3.0, f64::from(i / 5) * 35.0 - 7.0]).collect();
            let dst: Vec<[f64; 2]> = src.iter().map(|p| apply(&hm, *p)).collect();
            let est = homography_dlt(&src, &dst).unwrap();
            for p in [[0.0, 0.0], [150.0, 130.0], [77.7, 12.3]] {
                let (e, t) = (apply(&est, p), apply(&hm, p));
                proptest::prop_assert!((e[0] - t[0]).hypot(e[1] - t[1]) < 1e-6);
            }
        }
    }

    #[test]
    fn outliers_are_rejected() {
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let mut corr = correspondence(0.0, (0, 0, 0, 0), &mut rng);
        // 5 % of the pixels decoded to wrong codes (a flipped high bit).
        for y in 0..H {
            for x in 0..W {
                if rng.gen::<f64>() < 0.05 {
                    corr.proj_x.as_mut().unwrap()[(x, y)] += 256.0;
                }
            }
        }
        let corner = [[200.4, 180.7]];
        let t = apply(&truth(), corner[0]);
        let robust = projector_corners(&corr, &corner, &ProjectorCornerOptions::default())[0];
        let p = robust.projector.unwrap();
        assert!((p[0] - t[0]).hypot(p[1] - t[1]) < 0.1, "{p:?} vs {t:?}");
        assert!(robust.residual_px < 0.6);
        let plain = ProjectorCornerOptions { reject_outliers: false, ..ProjectorCornerOptions::default() };
        let naive = projector_corners(&corr, &corner, &plain)[0];
        assert!(naive.residual_px > 10.0, "{}", naive.residual_px);
        assert!(naive.points_used > robust.points_used);
    }
}
