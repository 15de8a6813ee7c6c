//! Ground truth of a virtual rig, per camera pixel.

use lumetric::Image;

/// What the camera ray of a pixel finds.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
#[repr(u8)]
pub enum Visibility {
    /// The ray hits no surface.
    #[default]
    NoHit = 0,
    /// The point is lit by the projector: hit, facing it, unoccluded, inside its image.
    Lit = 1,
    /// The point projects outside the projector image (or behind it).
    OutsideProjector = 2,
    /// Another surface lies between the point and the projector (a cast shadow).
    Shadowed = 3,
    /// The surface turns away from the projector (an attached shadow).
    FacingAway = 4,
}

/// Exact per-pixel answers for a rendered scene.
#[derive(Debug, Clone, PartialEq)]
pub struct GroundTruth {
    /// Projector x of the point each camera pixel sees (pixel centres at integers), NaN where not lit.
    pub proj_x: Image<f32>,
    /// Projector y, NaN where not lit.
    pub proj_y: Image<f32>,
    /// Camera-frame z of the hit, mm; NaN where the ray hits nothing.
    pub depth: Image<f32>,
    /// Camera-frame hit point, mm; NaN where the ray hits nothing.
    pub points: Image<[f32; 3]>,
    /// Unit surface normal (facing the camera), NaN where the ray hits nothing.
    pub normals: Image<[f32; 3]>,
    /// True where [`Visibility::Lit`].
    pub lit: Image<bool>,
    /// Why a pixel is or is not lit.
    pub visibility: Image<Visibility>,
    /// Surface id of the hit ([`crate::scene::NO_SURFACE`] where none).
    pub surface: Image<u8>,
    /// Direct shading factor: the fraction of the projector's radiance
    /// reaching the camera (albedo · cos, plus specular), 0 where not lit.
    pub shading: Image<f32>,
    /// Diffuse albedo at the hit, 0 where none.
    pub albedo: Image<f32>,
}

impl GroundTruth {
    /// Number of lit pixels.
    #[must_use]
    pub fn lit_count(&self) -> usize {
        self.lit.as_slice().iter().filter(|&&l| l).count()
    }

    /// Number of pixels with the given visibility.
    #[must_use]
    pub fn count(&self, v: Visibility) -> usize {
        self.visibility.as_slice().iter().filter(|&&x| x == v).count()
    }
}
