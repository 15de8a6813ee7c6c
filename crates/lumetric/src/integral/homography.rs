//! Posed views: elemental images from cameras with full poses (rotation and
//! translation), reconstructed on an arbitrary world plane.
//!
//! A pure-translation [`super::ElementalSet`] is only an approximation when
//! the cameras rotate or look obliquely at the focal plane (airborne optical
//! sectioning). Here each reference pixel's ray is intersected with the plane
//! `n·X = d` (world frame, metres), and the point is projected into every
//! view with a pinhole model. For a plane this is exactly the per-view
//! homography `H_k = K (R_k − t_k' nᵀ/d') K⁻¹` between the reference and
//! view `k` (with `R_k, t_k'` the view's pose relative to the reference and
//! `n, d'` the plane in the reference frame); computing it through the 3D
//! point per pixel avoids forming and inverting `H_k` and handles points
//! behind a camera (left out).
//!
//! Cameras follow the OpenCV convention: x right, y down, z along the
//! optical axis; pixel `(u, v)` is `(f·X/Z + cx, f·Y/Z + cy)` with pixel
//! centres at integer coordinates.

use nalgebra::Vector3;
use rayon::prelude::*;

use super::reconstruct::bilinear;
use super::{IntegralError, ReconstructOptions, Reconstruction, ShiftRounding};
use crate::geom::camera::Pose;
use crate::image::Image;

/// One posed elemental view.
#[derive(Debug, Clone, PartialEq)]
pub struct PosedView {
    /// A name for messages (usually the image file's name).
    pub name: String,
    /// World → camera transform, metres (OpenCV camera axes).
    pub camera_from_world: Pose,
}

impl PosedView {
    /// The camera centre in the world frame, `−Rᵀt`, metres.
    #[must_use]
    pub fn centre(&self) -> Vector3<f64> {
        self.camera_from_world.inverse().translation
    }
}

/// Elemental images with full poses and one shared pinhole intrinsic.
#[derive(Debug, Clone)]
pub struct PosedSet {
    /// The images, all of one size (grey, any scale).
    pub images: Vec<Image<f32>>,
    /// The views' poses, in the images' order.
    pub views: Vec<PosedView>,
    /// Focal length, px.
    pub f_px: f64,
    /// Principal point column, px.
    pub cx: f64,
    /// Principal point row, px.
    pub cy: f64,
    /// Index of the reference view (the reconstruction's pixel grid).
    pub reference: usize,
}

impl PosedSet {
    /// Checks the set: matching lists, one image size, a valid reference and
    /// finite intrinsics.
    ///
    /// # Errors
    /// The first problem found, naming the view or field.
    pub fn validate(&self) -> Result<(), IntegralError> {
        super::check_views(
            &self.images,
            &self.views,
            |v| &v.name,
            |v| {
                let p = &v.camera_from_world;
                if !p.rotation.iter().chain(p.translation.iter()).all(|c| c.is_finite()) {
                    return Err(IntegralError::Parameter {
                        field: "view pose",
                        value: v.name.clone(),
                        expected: "a finite rotation and translation",
                    });
                }
                if let Some(why) = not_a_rotation(&p.rotation) {
                    return Err(IntegralError::Parameter {
                        field: "view pose",
                        value: format!("{}: {why}", v.name),
                        expected: "a rotation (orthonormal, determinant +1)",
                    });
                }
                Ok(())
            },
        )?;
        if !(self.f_px.is_finite() && self.f_px > 0.0) {
            return Err(IntegralError::Parameter {
                field: "f_px",
                value: self.f_px.to_string(),
                expected: "a positive focal length in pixels",
            });
        }
        if !(self.cx.is_finite() && self.cy.is_finite()) {
            return Err(IntegralError::Parameter {
                field: "principal point",
                value: format!("({}, {})", self.cx, self.cy),
                expected: "finite pixel coordinates",
            });
        }
        if self.reference >= self.views.len() {
            return Err(IntegralError::Parameter {
                field: "reference",
                value: self.reference.to_string(),
                expected: "the index of one of the views",
            });
        }
        Ok(())
    }

    /// Image width and height, px (of the first image).
    #[must_use]
    pub fn size(&self) -> (usize, usize) {
        self.images.first().map_or((0, 0), Image::size)
    }
}

/// Largest deviation from orthonormality (`max |RᵀR − I|`) and from a
/// determinant of +1 accepted as a rotation: poses are stored with 6–9
/// significant digits.
pub const ROTATION_TOLERANCE: f64 = 1e-4;

/// Why `r` is not a rotation (within [`ROTATION_TOLERANCE`]), or `None` when it is one.
///
/// An all-zero matrix, a scaled, sheared or mirrored one and NaN entries are not.
#[must_use]
pub fn not_a_rotation(r: &nalgebra::Matrix3<f64>) -> Option<String> {
    if !r.iter().all(|c| c.is_finite()) {
        return Some("the rotation has a non-finite entry".into());
    }
    let off = (r.transpose() * r - nalgebra::Matrix3::identity()).amax();
    let det = r.determinant();
    if off > ROTATION_TOLERANCE || (det - 1.0).abs() > ROTATION_TOLERANCE {
        return Some(format!(
            "the rotation is not orthonormal with determinant +1 (max |RᵀR − I| = {off:.3e}, det {det:.6})"
        ));
    }
    None
}

/// Reconstructs the reference grid on the world plane `n·X = d`
/// (`plane_normal_world` need not be unit length; `plane_offset` is `d` for
/// the normal as given, metres): per reference pixel, the mean over the views
/// that see the plane point inside their image (and in front of them) of the
/// bilinear samples, with the overlap count; NaN where no view contributes.
/// [`ShiftRounding::Integer`] rounds each view's sampling position to the
/// nearest pixel.
///
/// # Errors
/// An invalid set ([`PosedSet::validate`], which refuses a pose whose
/// rotation is not a rotation), a zero or non-finite normal or a non-finite
/// offset.
pub fn reconstruct_on_plane(
    set: &PosedSet,
    plane_normal_world: Vector3<f64>,
    plane_offset: f64,
    opts: &ReconstructOptions,
) -> Result<Reconstruction, IntegralError> {
    set.validate()?;
    let norm = plane_normal_world.norm();
    if !(norm.is_finite() && norm > 0.0) {
        return Err(IntegralError::Parameter {
            field: "plane normal",
            value: format!("({}, {}, {})", plane_normal_world.x, plane_normal_world.y, plane_normal_world.z),
            expected: "a non-zero finite vector",
        });
    }
    if !plane_offset.is_finite() {
        return Err(IntegralError::Parameter {
            field: "plane offset",
            value: plane_offset.to_string(),
            expected: "a finite distance in metres",
        });
    }
    let (w, h) = set.size();
    let ref_pose = &set.views[set.reference].camera_from_world;
    let world_from_ref = ref_pose.inverse();
    let centre = world_from_ref.translation;
    let n = plane_normal_world;
    let n_c = n.dot(&centre);
    let mut image = Image::new(w, h, f32::NAN);
    let mut overlap = Image::new(w, h, 0u16);
    image.as_mut_slice().par_chunks_mut(w).zip(overlap.as_mut_slice().par_chunks_mut(w)).enumerate().for_each(
        |(y, (row, ov))| {
            for x in 0..w {
                let ray_c = Vector3::new((x as f64 - set.cx) / set.f_px, (y as f64 - set.cy) / set.f_px, 1.0);
                let dir = world_from_ref.transform_vector(&ray_c);
                let denom = n.dot(&dir);
                if denom == 0.0 {
                    continue;
                }
                let s = (plane_offset - n_c) / denom;
                if !(s > 0.0 && s.is_finite()) {
                    continue;
                }
                let point = centre + dir * s;
                let mut sum = 0.0f64;
                let mut count = 0u16;
                for (img, v) in set.images.iter().zip(&set.views) {
                    let p = v.camera_from_world.transform_point(&point);
                    if p.z <= 0.0 {
                        continue;
                    }
                    let (mut u, mut q) = (set.f_px * p.x / p.z + set.cx, set.f_px * p.y / p.z + set.cy);
                    if opts.rounding == ShiftRounding::Integer {
                        u = u.round();
                        q = q.round();
                    }
                    if let Some(val) = bilinear(img, u, q) {
                        sum += f64::from(val);
                        count += 1;
                    }
                }
                if count > 0 {
                    row[x] = (sum / f64::from(count)) as f32;
                    ov[x] = count;
                }
            }
        },
    );
    Ok(Reconstruction { image, overlap })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::integral::{reconstruct, ElementalSet, View};
    use nalgebra::Matrix3;

    fn tex(x: f64, y: f64) -> f32 {
        (0.5 + 0.3 * (0.37 * x).sin() * (0.23 * y).cos() + 0.1 * (0.11 * x * y).sin()) as f32
    }

    #[test]
    fn translated_cameras_match_the_shift_and_sum_reconstruction() {
        let (f, c) = (0.05, 1e-5);
        let f_px = f / c;
        let (w, h) = (48usize, 32usize);
        let positions = [[-0.02, 0.0], [-0.01, 0.005], [0.0, 0.0], [0.012, -0.004], [0.025, 0.01]];
        let images: Vec<Image<f32>> = (0..positions.len())
            .map(|k| Image::from_fn(w, h, |x, y| tex(x as f64 + 3.0 * k as f64, y as f64 - k as f64)))
            .collect();
        let views: Vec<View> = positions
            .iter()
            .enumerate()
            .map(|(k, p)| View { name: format!("v{k}"), position_m: *p, correction_px: [0.0; 2] })
            .collect();
        let set = ElementalSet::new(images.clone(), views, f, c, 2).unwrap();
        let posed = PosedSet {
            images,
            views: positions
                .iter()
                .enumerate()
                .map(|(k, p)| PosedView {
                    name: format!("v{k}"),
                    // Camera at (X, Y, 0), axes aligned with the world: t = −C.
                    camera_from_world: Pose::new(Matrix3::identity(), Vector3::new(-p[0], -p[1], 0.0)),
                })
                .collect(),
            f_px,
            cx: 23.5,
            cy: 15.5,
            reference: 2,
        };
        for z in [40.0, 85.0, 300.0] {
            let a = reconstruct(&set, z, &ReconstructOptions::default()).unwrap();
            let b = reconstruct_on_plane(&posed, Vector3::new(0.0, 0.0, 2.0), 2.0 * z, &ReconstructOptions::default())
                .unwrap();
            // Samples landing exactly on the image's last row or column may
            // fall either side of it by rounding: allow a few edge pixels.
            let mut differ = 0;
            for ((p, q), (oa, ob)) in a
                .image
                .as_slice()
                .iter()
                .zip(b.image.as_slice())
                .zip(a.overlap.as_slice().iter().zip(b.overlap.as_slice()))
            {
                if oa == ob {
                    assert!(p.is_nan() && q.is_nan() || (p - q).abs() < 1e-4, "z = {z}: {p} vs {q}");
                } else {
                    differ += 1;
                }
            }
            assert!(differ <= w + h, "z = {z}: overlap differs at {differ} pixels");
        }
    }

    #[test]
    fn a_rotated_camera_sees_the_plane_texture_back() {
        // A textured ground plane z = 10 seen by a tilted reference and a
        // rotated, translated second view rendered from the same texture.
        let (w, h, f_px) = (40usize, 30usize, 60.0);
        let (cx, cy) = (19.5, 14.5);
        let ground = |p: Vector3<f64>| tex(p.x * 3.0, p.y * 3.0);
        let poses = [
            Pose::from_rotation_vector(Vector3::new(0.05, -0.1, 0.02), Vector3::new(0.1, 0.0, 0.0)),
            Pose::from_rotation_vector(Vector3::new(-0.08, 0.12, -0.05), Vector3::new(-0.6, 0.3, 0.2)),
        ];
        let render = |pose: &Pose| {
            let inv = pose.inverse();
            Image::from_fn(w, h, |x, y| {
                let d = inv.transform_vector(&Vector3::new((x as f64 - cx) / f_px, (y as f64 - cy) / f_px, 1.0));
                let s = (10.0 - inv.translation.z) / d.z;
                ground(inv.translation + d * s)
            })
        };
        let images: Vec<Image<f32>> = poses.iter().map(render).collect();
        let set = PosedSet {
            images: images.clone(),
            views: poses
                .iter()
                .enumerate()
                .map(|(k, p)| PosedView { name: format!("v{k}"), camera_from_world: *p })
                .collect(),
            f_px,
            cx,
            cy,
            reference: 0,
        };
        let r = reconstruct_on_plane(&set, Vector3::z(), 10.0, &ReconstructOptions::default()).unwrap();
        let mut both = 0;
        for (i, (v, o)) in r.image.as_slice().iter().zip(r.overlap.as_slice()).enumerate() {
            if *o == 2 {
                both += 1;
                // Bilinear resampling of a smooth texture: small error.
                assert!((v - images[0].as_slice()[i]).abs() < 0.02, "pixel {i}: {v}");
            }
        }
        assert!(both > w * h / 3, "only {both} pixels seen twice");
        // A wrong plane blurs: the two views disagree.
        let off = reconstruct_on_plane(&set, Vector3::z(), 6.0, &ReconstructOptions::default()).unwrap();
        let err: f32 = off
            .image
            .as_slice()
            .iter()
            .zip(images[0].as_slice())
            .zip(off.overlap.as_slice())
            .filter(|(_, o)| **o == 2)
            .map(|((a, b), _)| (a - b).abs())
            .sum();
        assert!(err > 0.2, "{err}");
        assert!(reconstruct_on_plane(&set, Vector3::zeros(), 1.0, &ReconstructOptions::default()).is_err());
        let mut bad = set.clone();
        bad.reference = 5;
        assert!(reconstruct_on_plane(&bad, Vector3::z(), 1.0, &ReconstructOptions::default()).is_err());
        // An all-zero rotation (and a NaN one) is refused, not reconstructed into nothing.
        for r in [Matrix3::zeros(), Matrix3::from_element(f64::NAN), Matrix3::identity() * 1.5] {
            let mut bad = set.clone();
            bad.views[1].camera_from_world.rotation = r;
            let e = reconstruct_on_plane(&bad, Vector3::z(), 10.0, &ReconstructOptions::default()).unwrap_err();
            assert!(e.to_string().contains("v1"), "{e}");
        }
        let e = reconstruct_on_plane(&set, Vector3::new(f64::NAN, 0.0, 1.0), 1.0, &ReconstructOptions::default())
            .unwrap_err()
            .to_string();
        assert!(e.contains("(NaN, 0, 1)") && !e.contains('['), "{e}");
    }
}
