//! Camera and projector models: intrinsics, lens distortion, rigid poses, rays.
//!
//! A projector is modelled as an inverse camera with the same types.

use nalgebra::{Matrix3, Vector2, Vector3};
use serde::{Deserialize, Serialize};

/// Brown–Conrady lens distortion as OpenCV writes it: `k1, k2, p1, p2, k3`.
///
/// Applied to normalised coordinates `(x, y) = (X/Z, Y/Z)` (pinhole) or
/// `(X, Y)` in mm (telecentric).
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Distortion {
    /// Radial r² coefficient.
    #[serde(default)]
    pub k1: f64,
    /// Radial r⁴ coefficient.
    #[serde(default)]
    pub k2: f64,
    /// Tangential coefficient p1.
    #[serde(default)]
    pub p1: f64,
    /// Tangential coefficient p2.
    #[serde(default)]
    pub p2: f64,
    /// Radial r⁶ coefficient.
    #[serde(default)]
    pub k3: f64,
}

impl Distortion {
    /// True when every coefficient is zero.
    #[must_use]
    pub fn is_zero(&self) -> bool {
        self.k1 == 0.0 && self.k2 == 0.0 && self.p1 == 0.0 && self.p2 == 0.0 && self.k3 == 0.0
    }

    /// Coefficients in OpenCV order `[k1, k2, p1, p2, k3]`.
    #[must_use]
    pub fn to_array(&self) -> [f64; 5] {
        [self.k1, self.k2, self.p1, self.p2, self.k3]
    }

    /// From OpenCV order `[k1, k2, p1, p2, k3]`.
    #[must_use]
    pub fn from_array(c: [f64; 5]) -> Self {
        Self { k1: c[0], k2: c[1], p1: c[2], p2: c[3], k3: c[4] }
    }

    /// Distorts an ideal normalised point.
    #[must_use]
    #[inline]
    pub fn distort(&self, p: Vector2<f64>) -> Vector2<f64> {
        let (x, y) = (p.x, p.y);
        let r2 = x * x + y * y;
        let radial = 1.0 + r2 * (self.k1 + r2 * (self.k2 + r2 * self.k3));
        Vector2::new(
            x * radial + 2.0 * self.p1 * x * y + self.p2 * (r2 + 2.0 * x * x),
            y * radial + self.p1 * (r2 + 2.0 * y * y) + 2.0 * self.p2 * x * y,
        )
    }

    /// Jacobian of [`Distortion::distort`] at `p`.
    fn jacobian(&self, p: Vector2<f64>) -> Matrix2x2 {
        let (x, y) = (p.x, p.y);
        let r2 = x * x + y * y;
        let radial = 1.0 + r2 * (self.k1 + r2 * (self.k2 + r2 * self.k3));
        // d(radial)/d(r2)
        let dr = self.k1 + r2 * (2.0 * self.k2 + 3.0 * r2 * self.k3);
        let dxx = radial + x * dr * 2.0 * x + 2.0 * self.p1 * y + self.p2 * 6.0 * x;
        let dxy = x * dr * 2.0 * y + 2.0 * self.p1 * x + self.p2 * 2.0 * y;
        let dyx = y * dr * 2.0 * x + self.p1 * 2.0 * x + 2.0 * self.p2 * y;
        let dyy = radial + y * dr * 2.0 * y + self.p1 * 6.0 * y + 2.0 * self.p2 * x;
        [[dxx, dxy], [dyx, dyy]]
    }

    /// Inverts [`Distortion::distort`] by Newton's method; `None` if it does not converge
    /// (far outside the field where the polynomial is no longer monotone).
    #[must_use]
    pub fn undistort(&self, pd: Vector2<f64>) -> Option<Vector2<f64>> {
        if self.is_zero() {
            return Some(pd);
        }
        let mut p = pd;
        for _ in 0..30 {
            let r = self.distort(p) - pd;
            if r.norm_squared() < 1e-26 {
                return Some(p);
            }
            let [[a, b], [c, d]] = self.jacobian(p);
            let det = a * d - b * c;
            if det.abs() < 1e-12 {
                return None;
            }
            p -= Vector2::new((d * r.x - b * r.y) / det, (-c * r.x + a * r.y) / det);
        }
        ((self.distort(p) - pd).norm() < 1e-9).then_some(p)
    }
}

type Matrix2x2 = [[f64; 2]; 2];

/// How a device maps 3D points to pixels.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Projection {
    /// Central projection: `u = fx·X/Z + cx` (fx in pixels).
    #[default]
    Pinhole,
    /// Parallel projection: `u = fx·X + cx` (fx in pixels per mm), rays along +z.
    Telecentric,
}

/// Intrinsics of a camera or projector: the pixel grid, focal lengths, principal
/// point and distortion. Pixel centres are at integer coordinates.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CameraModel {
    /// Image width in pixels.
    pub width: u32,
    /// Image height in pixels.
    pub height: u32,
    /// Horizontal focal length, px (pinhole) or px/mm (telecentric).
    pub fx: f64,
    /// Vertical focal length, px (pinhole) or px/mm (telecentric).
    pub fy: f64,
    /// Principal point x, px.
    pub cx: f64,
    /// Principal point y, px.
    pub cy: f64,
    /// Lens distortion.
    #[serde(default)]
    pub distortion: Distortion,
    /// Pinhole or telecentric.
    #[serde(default)]
    pub projection: Projection,
}

/// A ray in a device frame: `origin + t·dir`, `dir` of unit length.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Ray {
    /// Start point, mm.
    pub origin: Vector3<f64>,
    /// Unit direction.
    pub dir: Vector3<f64>,
}

impl Ray {
    /// The point at parameter `t` (mm along the ray).
    #[must_use]
    pub fn at(&self, t: f64) -> Vector3<f64> {
        self.origin + self.dir * t
    }
}

impl CameraModel {
    /// A distortion-free pinhole model with the principal point at the image centre.
    #[must_use]
    pub fn pinhole(width: u32, height: u32, f_px: f64) -> Self {
        Self {
            width,
            height,
            fx: f_px,
            fy: f_px,
            cx: (f64::from(width) - 1.0) / 2.0,
            cy: (f64::from(height) - 1.0) / 2.0,
            distortion: Distortion::default(),
            projection: Projection::Pinhole,
        }
    }

    /// The 3×3 matrix K.
    #[must_use]
    pub fn k_matrix(&self) -> Matrix3<f64> {
        Matrix3::new(self.fx, 0.0, self.cx, 0.0, self.fy, self.cy, 0.0, 0.0, 1.0)
    }

    /// Pixel → distorted normalised coordinates.
    #[must_use]
    #[inline]
    pub fn pixel_to_normalized_distorted(&self, u: f64, v: f64) -> Vector2<f64> {
        Vector2::new((u - self.cx) / self.fx, (v - self.cy) / self.fy)
    }

    /// Pixel → ideal (undistorted) normalised coordinates.
    #[must_use]
    pub fn undistort_pixel(&self, u: f64, v: f64) -> Option<Vector2<f64>> {
        self.distortion.undistort(self.pixel_to_normalized_distorted(u, v))
    }

    /// Ideal normalised coordinates → pixel, through the distortion.
    #[must_use]
    #[inline]
    pub fn normalized_to_pixel(&self, n: Vector2<f64>) -> Vector2<f64> {
        let d = if self.distortion.is_zero() { n } else { self.distortion.distort(n) };
        Vector2::new(self.fx * d.x + self.cx, self.fy * d.y + self.cy)
    }

    /// Projects a point in this device's frame to a pixel; `None` behind a pinhole.
    #[must_use]
    #[inline]
    pub fn project(&self, p: &Vector3<f64>) -> Option<Vector2<f64>> {
        match self.projection {
            Projection::Pinhole => {
                if p.z <= 1e-12 {
                    return None;
                }
                Some(self.normalized_to_pixel(Vector2::new(p.x / p.z, p.y / p.z)))
            }
            Projection::Telecentric => Some(self.normalized_to_pixel(Vector2::new(p.x, p.y))),
        }
    }

    /// The ray through pixel `(u, v)` in this device's frame.
    #[must_use]
    pub fn ray(&self, u: f64, v: f64) -> Option<Ray> {
        let n = self.undistort_pixel(u, v)?;
        Some(match self.projection {
            Projection::Pinhole => Ray { origin: Vector3::zeros(), dir: Vector3::new(n.x, n.y, 1.0).normalize() },
            Projection::Telecentric => Ray { origin: Vector3::new(n.x, n.y, 0.0), dir: Vector3::z() },
        })
    }

    /// True when `(u, v)` lies on the pixel grid (centres at integers, edges at ±0.5).
    #[must_use]
    pub fn contains(&self, u: f64, v: f64) -> bool {
        u >= -0.5 && v >= -0.5 && u < f64::from(self.width) - 0.5 && v < f64::from(self.height) - 0.5
    }
}

/// A rigid transform `p_to = rotation · p_from + translation` (mm).
///
/// Named by its frames: `projector_from_camera` maps camera-frame points into
/// the projector frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pose {
    /// Rotation matrix (orthonormal, det +1).
    pub rotation: Matrix3<f64>,
    /// Translation, mm.
    pub translation: Vector3<f64>,
}

impl Default for Pose {
    fn default() -> Self {
        Self::identity()
    }
}

impl Pose {
    /// The identity transform.
    #[must_use]
    pub fn identity() -> Self {
        Self { rotation: Matrix3::identity(), translation: Vector3::zeros() }
    }

    /// From a rotation matrix and a translation.
    #[must_use]
    pub fn new(rotation: Matrix3<f64>, translation: Vector3<f64>) -> Self {
        Self { rotation, translation }
    }

    /// From an axis-angle (Rodrigues) vector in radians and a translation.
    #[must_use]
    pub fn from_rotation_vector(rvec: Vector3<f64>, translation: Vector3<f64>) -> Self {
        let rot = nalgebra::Rotation3::new(rvec);
        Self { rotation: *rot.matrix(), translation }
    }

    /// Maps a point.
    #[must_use]
    #[inline]
    pub fn transform_point(&self, p: &Vector3<f64>) -> Vector3<f64> {
        self.rotation * p + self.translation
    }

    /// Maps a direction (rotation only).
    #[must_use]
    #[inline]
    pub fn transform_vector(&self, v: &Vector3<f64>) -> Vector3<f64> {
        self.rotation * v
    }

    /// The inverse transform.
    #[must_use]
    pub fn inverse(&self) -> Self {
        let rt = self.rotation.transpose();
        Self { rotation: rt, translation: -(rt * self.translation) }
    }

    /// `self ∘ other`: first `other`, then `self` (`c_from_a = c_from_b.then(b_from_a)`).
    #[must_use]
    pub fn compose(&self, other: &Pose) -> Pose {
        Pose {
            rotation: self.rotation * other.rotation,
            translation: self.rotation * other.translation + self.translation,
        }
    }

    /// The position of the `from` frame's origin seen in the `to` frame, i.e. the translation.
    #[must_use]
    pub fn origin(&self) -> Vector3<f64> {
        self.translation
    }

    /// Rotation angle in radians.
    #[must_use]
    pub fn rotation_angle(&self) -> f64 {
        ((self.rotation.trace() - 1.0) / 2.0).clamp(-1.0, 1.0).acos()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn lens() -> Distortion {
        Distortion { k1: -0.12, k2: 0.05, p1: 0.001, p2: -0.0008, k3: 0.0 }
    }

    proptest! {
        #[test]
        fn undistort_inverts_distort(x in -0.6f64..0.6, y in -0.5f64..0.5) {
            let d = lens();
            let p = Vector2::new(x, y);
            let back = d.undistort(d.distort(p)).unwrap();
            prop_assert!((back - p).norm() < 1e-10);
        }

        #[test]
        fn ray_passes_through_projected_point(x in -300f64..300.0, y in -200f64..200.0, z in 300f64..1500.0) {
            let mut cam = CameraModel::pinhole(1280, 1024, 1500.0);
            cam.distortion = lens();
            let p = Vector3::new(x, y, z);
            let px = cam.project(&p).unwrap();
            let ray = cam.ray(px.x, px.y).unwrap();
            let t = p.norm();
            prop_assert!((ray.at(t) - p).norm() < 1e-6 * t);
        }
    }

    #[test]
    fn pose_inverse_composes_to_identity() {
        let pose = Pose::from_rotation_vector(Vector3::new(0.1, -0.2, 0.05), Vector3::new(100.0, 5.0, -3.0));
        let id = pose.compose(&pose.inverse());
        assert!((id.rotation - Matrix3::identity()).norm() < 1e-12);
        assert!(id.translation.norm() < 1e-12);
        assert!((pose.rotation_angle() - Vector3::new(0.1f64, -0.2, 0.05).norm()).abs() < 1e-12);
    }

    #[test]
    fn telecentric_ray_is_parallel() {
        let mut cam = CameraModel::pinhole(100, 100, 10.0);
        cam.projection = Projection::Telecentric;
        let r = cam.ray(59.5, 49.5).unwrap();
        assert_eq!(r.dir, Vector3::z());
        assert!((r.origin.x - 1.0).abs() < 1e-12);
        let px = cam.project(&Vector3::new(1.0, 0.0, 42.0)).unwrap();
        assert!((px.x - 59.5).abs() < 1e-12);
    }
}
