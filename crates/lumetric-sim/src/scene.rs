//! Scene geometry in the camera frame: planes, boxes, spheres and height fields.
//!
//! All coordinates are millimetres in the camera frame (x right, y down,
//! z forward). A [`Scene`] is a list of surfaces, each a [`Shape`] with a
//! [`Material`]; [`Scene::intersect`] returns the nearest [`Hit`] along a ray
//! and [`Scene::occluded`] tests a segment (for projector shadows).

use std::fmt;
use std::sync::Arc;

use lumetric::geom::camera::{Pose, Ray};
use lumetric::Image;
use nalgebra::Vector3;

use crate::SimError;

/// Rays start counting hits this far (mm) from their origin, so a surface does
/// not shadow itself through rounding.
pub const T_MIN_MM: f64 = 1e-6;

/// The surface id [`crate::truth::GroundTruth::surface`] holds where a ray hits nothing.
pub const NO_SURFACE: u8 = u8::MAX;

/// A procedural albedo: camera-frame point (mm) → reflectance.
pub type AlbedoFn = Arc<dyn Fn(&Vector3<f64>) -> f64 + Send + Sync>;

/// Diffuse reflectance of a surface, a fraction in `[0, 1]`.
#[derive(Clone)]
pub enum Albedo {
    /// The same reflectance everywhere.
    Constant(f64),
    /// A solid 3D checker in the camera frame: cubes of `period_mm` alternate
    /// between `dark` and `light` (on a plane facing the camera, a 2D checker).
    Checker {
        /// Reflectance of the cube containing the origin's `(-1,-1,-1)` neighbour.
        dark: f64,
        /// Reflectance of the other cubes.
        light: f64,
        /// Cube edge, mm.
        period_mm: f64,
    },
    /// Any texture: a function of the camera-frame point (clamped to `[0, 1]`).
    Function(AlbedoFn),
}

impl fmt::Debug for Albedo {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Albedo::Constant(a) => write!(f, "Constant({a})"),
            Albedo::Checker { dark, light, period_mm } => {
                write!(f, "Checker {{ dark: {dark}, light: {light}, period_mm: {period_mm} }}")
            }
            Albedo::Function(_) => write!(f, "Function(..)"),
        }
    }
}

impl Albedo {
    /// The reflectance at camera-frame point `p`, clamped to `[0, 1]`.
    #[must_use]
    #[inline]
    pub fn at(&self, p: &Vector3<f64>) -> f64 {
        let a = match self {
            Albedo::Constant(a) => *a,
            Albedo::Checker { dark, light, period_mm } => {
                let c = (p.x / period_mm).floor() + (p.y / period_mm).floor() + (p.z / period_mm).floor();
                if c.rem_euclid(2.0) < 0.5 {
                    *light
                } else {
                    *dark
                }
            }
            Albedo::Function(f) => f(p),
        };
        if a.is_finite() {
            a.clamp(0.0, 1.0)
        } else {
            0.0
        }
    }
}

/// How a surface reflects light: diffuse albedo plus an optional Phong lobe.
#[derive(Debug, Clone)]
pub struct Material {
    /// Diffuse reflectance.
    pub albedo: Albedo,
    /// Fraction of the reflected light in the specular lobe, `[0, 1]`; the
    /// diffuse part is scaled by `1 - specular`.
    pub specular: f64,
    /// Phong exponent of the specular lobe (larger = sharper).
    pub shininess: f64,
}

impl Material {
    /// A matte (Lambertian) material of constant albedo.
    #[must_use]
    pub fn diffuse(albedo: f64) -> Self {
        Self { albedo: Albedo::Constant(albedo), specular: 0.0, shininess: 50.0 }
    }

    /// A matte material with any albedo.
    #[must_use]
    pub fn with_albedo(albedo: Albedo) -> Self {
        Self { albedo, specular: 0.0, shininess: 50.0 }
    }
}

/// An infinite plane through `point` with normal `normal` (need not be unit).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Plane {
    /// A point on the plane, mm.
    pub point: Vector3<f64>,
    /// The plane normal.
    pub normal: Vector3<f64>,
}

/// A sphere.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sphere {
    /// Centre, mm.
    pub center: Vector3<f64>,
    /// Radius, mm.
    pub radius: f64,
}

/// A box: a cuboid of `half_extents` centred on the origin of its own frame,
/// placed by `camera_from_box`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Cuboid {
    /// Maps box-frame points into the camera frame.
    pub camera_from_box: Pose,
    /// Half edge lengths along the box axes, mm.
    pub half_extents: Vector3<f64>,
}

impl Cuboid {
    /// An axis-aligned box between two opposite corners (camera frame, mm).
    #[must_use]
    pub fn aligned(min: Vector3<f64>, max: Vector3<f64>) -> Self {
        let lo = min.inf(&max);
        let hi = min.sup(&max);
        Self {
            camera_from_box: Pose::new(nalgebra::Matrix3::identity(), (lo + hi) / 2.0),
            half_extents: (hi - lo) / 2.0,
        }
    }
}

/// A height field: heights `h(x, y)` along the local z axis over the
/// rectangle `[0, size_x_mm] × [0, size_y_mm]` of the local x-y plane,
/// bilinear between grid nodes, placed by `camera_from_local`.
///
/// Intersections are exact: the ray walks the grid cells it crosses and solves
/// the quadratic of each bilinear patch.
#[derive(Debug, Clone, PartialEq)]
pub struct HeightField {
    camera_from_local: Pose,
    local_from_camera: Pose,
    size_x_mm: f64,
    size_y_mm: f64,
    heights_mm: Image<f64>,
    h_min: f64,
    h_max: f64,
}

impl HeightField {
    /// A height field over `size_x_mm × size_y_mm` with node heights
    /// `heights_mm` (at least 2×2 nodes; node `(i, j)` sits at
    /// `(i·size_x/(nx−1), j·size_y/(ny−1))`).
    pub fn new(
        camera_from_local: Pose,
        size_x_mm: f64,
        size_y_mm: f64,
        heights_mm: Image<f64>,
    ) -> Result<Self, SimError> {
        let bad = |reason: String| Err(SimError::Surface { kind: "height field", reason });
        if heights_mm.width() < 2 || heights_mm.height() < 2 {
            return bad(format!("grid is {}x{} nodes, expected at least 2x2", heights_mm.width(), heights_mm.height()));
        }
        if !(size_x_mm > 0.0 && size_y_mm > 0.0 && size_x_mm.is_finite() && size_y_mm.is_finite()) {
            return bad(format!("size is {size_x_mm}x{size_y_mm} mm, expected positive and finite"));
        }
        if heights_mm.as_slice().iter().any(|h| !h.is_finite()) {
            return bad("a height is not finite".to_string());
        }
        let h_min = heights_mm.as_slice().iter().copied().fold(f64::INFINITY, f64::min);
        let h_max = heights_mm.as_slice().iter().copied().fold(f64::NEG_INFINITY, f64::max);
        Ok(Self {
            camera_from_local,
            local_from_camera: camera_from_local.inverse(),
            size_x_mm,
            size_y_mm,
            heights_mm,
            h_min,
            h_max,
        })
    }

    /// A height field sampling `f(x_mm, y_mm)` (local coordinates) on `nx × ny` nodes.
    pub fn from_fn(
        camera_from_local: Pose,
        size_x_mm: f64,
        size_y_mm: f64,
        nx: usize,
        ny: usize,
        f: impl Fn(f64, f64) -> f64,
    ) -> Result<Self, SimError> {
        let sx = size_x_mm / (nx.max(2) - 1) as f64;
        let sy = size_y_mm / (ny.max(2) - 1) as f64;
        let heights = Image::from_fn(nx, ny, |i, j| f(i as f64 * sx, j as f64 * sy));
        Self::new(camera_from_local, size_x_mm, size_y_mm, heights)
    }

    /// The pose of the local frame.
    #[must_use]
    pub fn camera_from_local(&self) -> Pose {
        self.camera_from_local
    }

    /// The bilinear height at local `(x, y)` mm, `None` outside the rectangle.
    #[must_use]
    pub fn height_at(&self, x: f64, y: f64) -> Option<f64> {
        if !(0.0..=self.size_x_mm).contains(&x) || !(0.0..=self.size_y_mm).contains(&y) {
            return None;
        }
        let (cw, ch) = self.cell_size();
        let i = ((x / cw).floor() as usize).min(self.heights_mm.width() - 2);
        let j = ((y / ch).floor() as usize).min(self.heights_mm.height() - 2);
        let [a, b, c, e] = self.patch(i, j);
        let u = x / cw - i as f64;
        let v = y / ch - j as f64;
        Some(a + b * u + c * v + e * u * v)
    }

    fn cell_size(&self) -> (f64, f64) {
        (self.size_x_mm / (self.heights_mm.width() - 1) as f64, self.size_y_mm / (self.heights_mm.height() - 1) as f64)
    }

    /// Bilinear coefficients of cell `(i, j)`: `h = a + b·u + c·v + e·u·v`, `u, v ∈ [0, 1]`.
    #[inline]
    fn patch(&self, i: usize, j: usize) -> [f64; 4] {
        let h = &self.heights_mm;
        let h00 = h[(i, j)];
        let h10 = h[(i + 1, j)];
        let h01 = h[(i, j + 1)];
        let h11 = h[(i + 1, j + 1)];
        [h00, h10 - h00, h01 - h00, h00 - h10 - h01 + h11]
    }

    /// Nearest `(t, local normal)` with `t > t_min`.
    fn intersect(&self, ray: &Ray, t_min: f64) -> Option<(f64, Vector3<f64>)> {
        let o = self.local_from_camera.transform_point(&ray.origin);
        let d = self.local_from_camera.transform_vector(&ray.dir);
        // Clip to the bounding slab [0,sx]×[0,sy]×[hmin,hmax].
        let (mut t0, mut t1) = (t_min, f64::INFINITY);
        for (oa, da, lo, hi) in
            [(o.x, d.x, 0.0, self.size_x_mm), (o.y, d.y, 0.0, self.size_y_mm), (o.z, d.z, self.h_min, self.h_max)]
        {
            if !slab(oa, da, lo, hi, &mut t0, &mut t1) {
                return None;
            }
        }
        let (cw, ch) = self.cell_size();
        let (nx, ny) = (self.heights_mm.width() - 1, self.heights_mm.height() - 1);
        let p = o + d * t0;
        let mut i = ((p.x / cw).floor().max(0.0) as usize).min(nx - 1);
        let mut j = ((p.y / ch).floor().max(0.0) as usize).min(ny - 1);
        let next = |k: usize, oa: f64, da: f64, cell: f64| -> (f64, f64) {
            if da > 0.0 {
                (((k + 1) as f64 * cell - oa) / da, cell / da)
            } else if da < 0.0 {
                ((k as f64 * cell - oa) / da, -cell / da)
            } else {
                (f64::INFINITY, f64::INFINITY)
            }
        };
        let (mut tx, dtx) = next(i, o.x, d.x, cw);
        let (mut ty, dty) = next(j, o.y, d.y, ch);
        let mut t_enter = t0;
        // Every step leaves a cell; the walk is at most nx + ny + 1 cells long.
        for _ in 0..=(nx + ny + 1) {
            let t_exit = tx.min(ty).min(t1);
            if let Some(hit) = self.intersect_cell(i, j, &o, &d, t_enter, t_exit, t_min) {
                return Some(hit);
            }
            if t_exit >= t1 {
                return None;
            }
            if tx <= ty {
                if d.x > 0.0 {
                    i += 1;
                    if i >= nx {
                        return None;
                    }
                } else {
                    if i == 0 {
                        return None;
                    }
                    i -= 1;
                }
                t_enter = tx;
                tx += dtx;
            } else {
                if d.y > 0.0 {
                    j += 1;
                    if j >= ny {
                        return None;
                    }
                } else {
                    if j == 0 {
                        return None;
                    }
                    j -= 1;
                }
                t_enter = ty;
                ty += dty;
            }
        }
        None
    }

    /// Solves the bilinear patch of cell `(i, j)` for `t ∈ [t_enter, t_exit]`.
    #[allow(clippy::too_many_arguments)]
    fn intersect_cell(
        &self,
        i: usize,
        j: usize,
        o: &Vector3<f64>,
        d: &Vector3<f64>,
        t_enter: f64,
        t_exit: f64,
        t_min: f64,
    ) -> Option<(f64, Vector3<f64>)> {
        let (cw, ch) = self.cell_size();
        let [a, b, c, e] = self.patch(i, j);
        // Parametrise from the cell entry: s = t − t_enter keeps the numbers small.
        let q = o + d * t_enter;
        let u0 = q.x / cw - i as f64;
        let v0 = q.y / ch - j as f64;
        let du = d.x / cw;
        let dv = d.y / ch;
        // f(s) = z(s) − h(u(s), v(s)) = A s² + B s + C.
        let qa = -e * du * dv;
        let qb = d.z - b * du - c * dv - e * (u0 * dv + v0 * du);
        let qc = q.z - a - b * u0 - c * v0 - e * u0 * v0;
        let len = t_exit - t_enter;
        let tol = 1e-9 * (1.0 + len);
        let mut best: Option<f64> = None;
        let mut consider = |s: f64| {
            if s.is_finite() && s >= -tol && s <= len + tol && t_enter + s > t_min && best.is_none_or(|b| s < b) {
                best = Some(s);
            }
        };
        if qa.abs() <= 1e-14 * (qb.abs() + qc.abs() + 1e-300) {
            if qb != 0.0 {
                consider(-qc / qb);
            }
        } else {
            let disc = qb * qb - 4.0 * qa * qc;
            if disc >= 0.0 {
                let sq = disc.sqrt();
                let qq = -0.5 * (qb + if qb >= 0.0 { sq } else { -sq });
                if qq != 0.0 {
                    consider(qc / qq);
                }
                consider(qq / qa);
            }
        }
        let s = best?;
        let t = t_enter + s;
        let u = (u0 + du * s).clamp(0.0, 1.0);
        let v = (v0 + dv * s).clamp(0.0, 1.0);
        let n = Vector3::new(-(b + e * v) / cw, -(c + e * u) / ch, 1.0).normalize();
        Some((t, n))
    }
}

/// Clips `[t0, t1]` to where `lo ≤ o + t·d ≤ hi`; false when empty.
#[inline]
fn slab(o: f64, d: f64, lo: f64, hi: f64, t0: &mut f64, t1: &mut f64) -> bool {
    if d == 0.0 {
        return o >= lo && o <= hi && *t0 <= *t1;
    }
    let (mut a, mut b) = ((lo - o) / d, (hi - o) / d);
    if a > b {
        std::mem::swap(&mut a, &mut b);
    }
    *t0 = t0.max(a);
    *t1 = t1.min(b);
    *t0 <= *t1
}

/// The geometry of one surface.
#[derive(Debug, Clone, PartialEq)]
pub enum Shape {
    /// An infinite plane.
    Plane(Plane),
    /// A sphere.
    Sphere(Sphere),
    /// A posed box.
    Cuboid(Cuboid),
    /// A height field.
    HeightField(HeightField),
}

impl Shape {
    fn validate(&self) -> Result<(), SimError> {
        let bad = |kind, reason: String| Err(SimError::Surface { kind, reason });
        match self {
            Shape::Plane(p) => {
                let n = p.normal.norm();
                if !n.is_finite() || n <= 1e-12 || !p.point.iter().all(|v| v.is_finite()) {
                    return bad("plane", format!("normal {:?} must be non-zero, point finite", p.normal));
                }
            }
            Shape::Sphere(s) => {
                if !(s.radius > 0.0 && s.radius.is_finite()) {
                    return bad("sphere", format!("radius is {} mm, expected positive", s.radius));
                }
            }
            Shape::Cuboid(c) => {
                if !c.half_extents.iter().all(|&h| h > 0.0 && h.is_finite()) {
                    return bad("box", format!("half extents {:?} mm, expected positive", c.half_extents));
                }
                let r = &c.camera_from_box.rotation;
                if (r.transpose() * r - nalgebra::Matrix3::identity()).norm() > 1e-6 {
                    return bad("box", "rotation is not orthonormal".to_string());
                }
            }
            Shape::HeightField(_) => {}
        }
        Ok(())
    }

    /// Nearest `(t, normal)` with `t > t_min`; the normal is unit, in the camera
    /// frame, not yet oriented against the ray.
    #[inline]
    fn intersect(&self, ray: &Ray, t_min: f64) -> Option<(f64, Vector3<f64>)> {
        match self {
            Shape::Plane(p) => {
                let n = p.normal.normalize();
                let denom = n.dot(&ray.dir);
                if denom.abs() < 1e-15 {
                    return None;
                }
                let t = (p.point - ray.origin).dot(&n) / denom;
                (t > t_min && t.is_finite()).then_some((t, n))
            }
            Shape::Sphere(s) => {
                let oc = ray.origin - s.center;
                let b = oc.dot(&ray.dir);
                let c = oc.norm_squared() - s.radius * s.radius;
                let disc = b * b - c;
                if disc < 0.0 {
                    return None;
                }
                let sq = disc.sqrt();
                let t = if -b - sq > t_min { -b - sq } else { -b + sq };
                (t > t_min).then(|| (t, (ray.at(t) - s.center) / s.radius))
            }
            Shape::Cuboid(c) => {
                let inv = c.camera_from_box.inverse();
                let o = inv.transform_point(&ray.origin);
                let d = inv.transform_vector(&ray.dir);
                let (mut t_near, mut t_far) = (f64::NEG_INFINITY, f64::INFINITY);
                let (mut ax_near, mut ax_far) = (0usize, 0usize);
                for k in 0..3 {
                    let h = c.half_extents[k];
                    if d[k] == 0.0 {
                        if o[k].abs() > h {
                            return None;
                        }
                        continue;
                    }
                    let (mut a, mut b) = ((-h - o[k]) / d[k], (h - o[k]) / d[k]);
                    if a > b {
                        std::mem::swap(&mut a, &mut b);
                    }
                    if a > t_near {
                        t_near = a;
                        ax_near = k;
                    }
                    if b < t_far {
                        t_far = b;
                        ax_far = k;
                    }
                }
                if t_near > t_far {
                    return None;
                }
                let (t, k) = if t_near > t_min {
                    (t_near, ax_near)
                } else if t_far > t_min {
                    (t_far, ax_far)
                } else {
                    return None;
                };
                let mut n_box = Vector3::zeros();
                n_box[k] = if o[k] + d[k] * t > 0.0 { 1.0 } else { -1.0 };
                Some((t, c.camera_from_box.transform_vector(&n_box)))
            }
            Shape::HeightField(h) => {
                h.intersect(ray, t_min).map(|(t, n)| (t, h.camera_from_local.transform_vector(&n)))
            }
        }
    }
}

/// One surface of a scene.
#[derive(Debug, Clone)]
pub struct Surface {
    /// Its geometry.
    pub shape: Shape,
    /// Its reflectance.
    pub material: Material,
}

/// The nearest intersection of a ray with a scene.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Hit {
    /// Distance along the (unit) ray, mm.
    pub t: f64,
    /// The hit point, camera frame, mm.
    pub point: Vector3<f64>,
    /// Unit surface normal, turned to face the ray's origin side.
    pub normal: Vector3<f64>,
    /// Diffuse albedo at the point.
    pub albedo: f64,
    /// Specular fraction of the material.
    pub specular: f64,
    /// Phong exponent of the material.
    pub shininess: f64,
    /// Index of the surface in the scene.
    pub surface_id: u8,
}

/// Surfaces in the camera frame.
#[derive(Debug, Clone, Default)]
pub struct Scene {
    surfaces: Vec<Surface>,
}

impl Scene {
    /// An empty scene.
    #[must_use]
    pub fn new() -> Self {
        Self::default()
    }

    /// Adds a surface and returns its id (its index; at most 255 surfaces).
    pub fn add(&mut self, shape: Shape, material: Material) -> Result<u8, SimError> {
        shape.validate()?;
        if !(0.0..=1.0).contains(&material.specular) || material.shininess.is_nan() || material.shininess < 0.0 {
            return Err(SimError::Surface {
                kind: "material",
                reason: format!(
                    "specular {} must lie in [0, 1] and shininess {} be >= 0",
                    material.specular, material.shininess
                ),
            });
        }
        let id = self.surfaces.len();
        if id >= usize::from(NO_SURFACE) {
            return Err(SimError::TooManySurfaces { max: usize::from(NO_SURFACE) });
        }
        self.surfaces.push(Surface { shape, material });
        Ok(id as u8)
    }

    /// Builder form of [`Scene::add`].
    pub fn with(mut self, shape: Shape, material: Material) -> Result<Self, SimError> {
        self.add(shape, material)?;
        Ok(self)
    }

    /// The surfaces, by id.
    #[must_use]
    pub fn surfaces(&self) -> &[Surface] {
        &self.surfaces
    }

    /// The nearest hit along `ray` (`dir` must be unit) beyond [`T_MIN_MM`].
    #[must_use]
    pub fn intersect(&self, ray: &Ray) -> Option<Hit> {
        let mut best: Option<(f64, Vector3<f64>, usize)> = None;
        for (id, s) in self.surfaces.iter().enumerate() {
            if let Some((t, n)) = s.shape.intersect(ray, T_MIN_MM) {
                if best.is_none_or(|(bt, _, _)| t < bt) {
                    best = Some((t, n, id));
                }
            }
        }
        let (t, n, id) = best?;
        let point = ray.at(t);
        let normal = if n.dot(&ray.dir) > 0.0 { -n } else { n };
        let m = &self.surfaces[id].material;
        Some(Hit {
            t,
            point,
            normal,
            albedo: m.albedo.at(&point),
            specular: m.specular,
            shininess: m.shininess,
            surface_id: id as u8,
        })
    }

    /// True when some surface lies strictly between `from` and `to` (ends excluded
    /// by a small margin, so a surface does not occlude the point it holds).
    #[must_use]
    pub fn occluded(&self, from: &Vector3<f64>, to: &Vector3<f64>) -> bool {
        let v = to - from;
        let len = v.norm();
        if len.is_nan() || len <= 2e-6 {
            return false;
        }
        let ray = Ray { origin: *from, dir: v / len };
        let margin = 1e-6 * (1.0 + len) + T_MIN_MM;
        let t_max = len - margin;
        self.surfaces.iter().any(|s| s.shape.intersect(&ray, margin).is_some_and(|(t, _)| t < t_max))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn ray(o: [f64; 3], d: [f64; 3]) -> Ray {
        Ray { origin: Vector3::from(o), dir: Vector3::from(d).normalize() }
    }

    fn one(shape: Shape) -> Scene {
        Scene::new().with(shape, Material::diffuse(0.5)).unwrap()
    }

    #[test]
    fn plane_hit_matches_analytic() {
        let s = one(Shape::Plane(Plane { point: Vector3::new(0.0, 0.0, 800.0), normal: Vector3::new(0.0, 0.0, -2.0) }));
        let r = ray([0.0; 3], [0.3, -0.2, 1.0]);
        let h = s.intersect(&r).unwrap();
        let want_t = 800.0 / r.dir.z;
        assert!((h.t - want_t).abs() < 1e-9, "{} vs {want_t}", h.t);
        assert!((h.point.z - 800.0).abs() < 1e-9);
        assert!((h.normal - Vector3::new(0.0, 0.0, -1.0)).norm() < 1e-12);
        assert!(s.intersect(&ray([0.0; 3], [0.0, 0.0, -1.0])).is_none());
        assert_eq!(h.surface_id, 0);
        assert_eq!(h.albedo, 0.5);
    }

    #[test]
    fn sphere_hit_matches_analytic() {
        let c = Vector3::new(30.0, -20.0, 700.0);
        let s = one(Shape::Sphere(Sphere { center: c, radius: 60.0 }));
        let h = s.intersect(&Ray { origin: Vector3::zeros(), dir: c.normalize() }).unwrap();
        assert!((h.t - (c.norm() - 60.0)).abs() < 1e-9);
        assert!((h.normal + c.normalize()).norm() < 1e-9);
        // A ray tangent-missing the sphere.
        let off = Vector3::new(0.0, 0.0, 0.0);
        let side = c + Vector3::new(61.0, 0.0, 0.0);
        assert!(s.intersect(&Ray { origin: off, dir: (side - off).normalize() }).is_none());
        // From inside, the far wall.
        let h = s.intersect(&Ray { origin: c, dir: Vector3::x() }).unwrap();
        assert!((h.t - 60.0).abs() < 1e-9);
        assert!((h.normal + Vector3::x()).norm() < 1e-12, "normal faces the origin side");
    }

    #[test]
    fn box_faces_match_analytic() {
        let b = Cuboid::aligned(Vector3::new(-50.0, -30.0, 760.0), Vector3::new(50.0, 30.0, 800.0));
        let s = one(Shape::Cuboid(b));
        let h = s.intersect(&ray([10.0, 5.0, 0.0], [0.0, 0.0, 1.0])).unwrap();
        assert!((h.t - 760.0).abs() < 1e-9);
        assert_eq!(h.normal, Vector3::new(0.0, 0.0, -1.0));
        let h = s.intersect(&ray([-500.0, 0.0, 780.0], [1.0, 0.0, 0.0])).unwrap();
        assert!((h.t - 450.0).abs() < 1e-9);
        assert_eq!(h.normal, Vector3::new(-1.0, 0.0, 0.0));
        let h = s.intersect(&ray([0.0, 300.0, 770.0], [0.0, -1.0, 0.0])).unwrap();
        assert!((h.t - 270.0).abs() < 1e-9);
        assert_eq!(h.normal, Vector3::new(0.0, 1.0, 0.0));
        assert!(s.intersect(&ray([60.0, 0.0, 0.0], [0.0, 0.0, 1.0])).is_none());
    }

    #[test]
    fn posed_box_face_matches_plane() {
        let rot = Pose::from_rotation_vector(Vector3::new(0.0, 0.0, 0.4), Vector3::new(0.0, 0.0, 800.0));
        let b = Cuboid { camera_from_box: rot, half_extents: Vector3::new(60.0, 40.0, 20.0) };
        let s = one(Shape::Cuboid(b));
        let r = ray([5.0, 3.0, 0.0], [0.01, 0.02, 1.0]);
        let h = s.intersect(&r).unwrap();
        // The front face is the plane z = 780 (rotation about z keeps it).
        assert!((h.point.z - 780.0).abs() < 1e-9);
        assert!((h.normal - Vector3::new(0.0, 0.0, -1.0)).norm() < 1e-12);
    }

    #[test]
    fn occluded_sees_blockers_but_not_the_endpoints() {
        let s = one(Shape::Sphere(Sphere { center: Vector3::new(0.0, 0.0, 500.0), radius: 50.0 }));
        assert!(s.occluded(&Vector3::zeros(), &Vector3::new(0.0, 0.0, 1000.0)));
        assert!(!s.occluded(&Vector3::zeros(), &Vector3::new(0.0, 0.0, 400.0)));
        // A point on the surface is not occluded by that surface toward the outside.
        assert!(!s.occluded(&Vector3::new(0.0, 0.0, 450.0), &Vector3::zeros()));
        assert!(s.occluded(&Vector3::new(0.0, 0.0, 450.0), &Vector3::new(0.0, 0.0, 1000.0)));
    }

    #[test]
    fn invalid_surfaces_are_errors() {
        let mut s = Scene::new();
        assert!(s
            .add(Shape::Sphere(Sphere { center: Vector3::zeros(), radius: -1.0 }), Material::diffuse(1.0))
            .is_err());
        assert!(s
            .add(Shape::Plane(Plane { point: Vector3::zeros(), normal: Vector3::zeros() }), Material::diffuse(1.0))
            .is_err());
        let img = Image::new(1, 5, 0.0);
        assert!(HeightField::new(Pose::identity(), 10.0, 10.0, img).is_err());
        let mut m = Material::diffuse(1.0);
        m.specular = 2.0;
        assert!(s.add(Shape::Sphere(Sphere { center: Vector3::zeros(), radius: 1.0 }), m).is_err());
    }

    #[test]
    fn checker_albedo_alternates() {
        let a = Albedo::Checker { dark: 0.2, light: 0.9, period_mm: 10.0 };
        let p = |x, y| a.at(&Vector3::new(x, y, 5.0));
        assert_eq!(p(5.0, 5.0), 0.9);
        assert_eq!(p(15.0, 5.0), 0.2);
        assert_eq!(p(15.0, 15.0), 0.9);
        assert_eq!(p(-5.0, 5.0), 0.2);
    }

    fn tilted_pose() -> Pose {
        // Local frame: a plane facing the camera at z ≈ 800, tilted a little, local z toward the camera.
        let rot = nalgebra::Rotation3::from_euler_angles(std::f64::consts::PI + 0.2, 0.1, 0.05);
        Pose::new(*rot.matrix(), Vector3::new(-100.0, 80.0, 800.0))
    }

    #[test]
    fn linear_height_field_equals_its_plane() {
        let pose = tilted_pose();
        let (gx, gy, h0) = (0.05, -0.12, 3.0);
        let hf = HeightField::from_fn(pose, 200.0, 160.0, 9, 7, |x, y| h0 + gx * x + gy * y).unwrap();
        let s = one(Shape::HeightField(hf));
        // The same plane in the camera frame.
        let n_local = Vector3::new(-gx, -gy, 1.0).normalize();
        let n = pose.transform_vector(&n_local);
        let p0 = pose.transform_point(&Vector3::new(0.0, 0.0, h0));
        let mut hits = 0;
        for k in 0..200 {
            let u = -0.15 + 0.3 * f64::from(k % 20) / 19.0;
            let v = -0.12 + 0.24 * f64::from(k / 20) / 9.0;
            let r = ray([0.0; 3], [u, v, 1.0]);
            let denom = n.dot(&r.dir);
            let t = (p0 - r.origin).dot(&n) / denom;
            let local = pose.inverse().transform_point(&r.at(t));
            let inside = (0.0..=200.0).contains(&local.x) && (0.0..=160.0).contains(&local.y);
            match s.intersect(&r) {
                Some(h) => {
                    assert!(inside, "hit outside the field at {local:?}");
                    assert!((h.t - t).abs() < 1e-7, "t {} vs {t}", h.t);
                    assert!((h.normal.dot(&n)).abs() > 1.0 - 1e-9);
                    hits += 1;
                }
                None => assert!(!inside || local.x.min(local.y) < 1e-6, "missed at {local:?}"),
            }
        }
        assert!(hits > 50, "only {hits} hits");
    }

    /// First crossing found by fine ray marching (the oracle).
    fn march(hf: &HeightField, r: &Ray) -> Option<f64> {
        let inv = hf.camera_from_local.inverse();
        let f = |t: f64| {
            let p = inv.transform_point(&r.at(t));
            hf.height_at(p.x, p.y).map(|h| p.z - h)
        };
        let step = 0.01;
        let mut prev: Option<f64> = None;
        let mut t = 500.0;
        while t < 1100.0 {
            let cur = f(t);
            if let (Some(a), Some(b)) = (prev, cur) {
                if a.signum() != b.signum() {
                    return Some(t);
                }
            }
            prev = cur;
            t += step;
        }
        None
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(24))]
        #[test]
        fn bumpy_height_field_matches_marching(seed in 0u64..1000, u in -0.1f64..0.1, v in -0.08f64..0.08) {
            let pose = tilted_pose();
            let s = seed as f64;
            let hf = HeightField::from_fn(pose, 200.0, 160.0, 13, 11, |x, y| {
                15.0 * ((x * 0.05 + s).sin() * (y * 0.07 - s).cos())
            }).unwrap();
            let r = ray([0.0; 3], [u, v, 1.0]);
            let exact = hf.intersect(&r, T_MIN_MM);
            let marched = march(&hf, &r);
            match (exact, marched) {
                (Some((t, _)), Some(tm)) => {
                    // The marcher brackets the first crossing in [tm - step, tm].
                    prop_assert!(t <= tm + 1e-6 && t >= tm - 0.01 - 1e-6, "exact {t}, marched {tm}");
                    let local = pose.inverse().transform_point(&r.at(t));
                    let h = hf.height_at(local.x, local.y).unwrap();
                    prop_assert!((local.z - h).abs() < 1e-6);
                }
                (None, None) => {}
                (e, m) => {
                    // Only grazing the boundary may disagree.
                    if let Some((t, _)) = e {
                        let local = pose.inverse().transform_point(&r.at(t));
                        prop_assert!(local.x.min(local.y) < 0.05 || local.x > 199.95 || local.y > 159.95,
                            "exact {e:?} marched {m:?}");
                    } else {
                        prop_assert!(false, "exact missed, marched {m:?}");
                    }
                }
            }
        }
    }
}
