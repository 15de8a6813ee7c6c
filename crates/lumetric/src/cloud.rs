//! Point clouds and triangle meshes, the 3D results of a scan.
//!
//! Coordinates are in the camera frame (x right, y down, z forward) in
//! millimetres unless a writer is told otherwise.

/// A point cloud with one intensity per point and the camera pixel it came from.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct PointCloud {
    /// Points, mm, camera frame.
    pub points: Vec<[f32; 3]>,
    /// Intensity per point in 0..=1 (white frame, black removed), same length as `points`.
    pub intensity: Vec<f32>,
    /// Camera pixel `(x, y)` of each point, same length as `points`.
    pub pixel: Vec<[u32; 2]>,
    /// Colour per point (8-bit RGB, as the camera stored it) for colour captures, same
    /// length as `points`; empty for grey captures, whose writers colour by `intensity`.
    pub colour: Vec<[u8; 3]>,
    /// Unit normal per point, oriented towards the camera; empty when not computed.
    pub normals: Vec<[f32; 3]>,
    /// Standard uncertainty of each point along the camera ray, mm (NaN where the codec
    /// gives none); empty when no σ is known.
    pub sigma_mm: Vec<f32>,
    /// Decoding quality per point in 0..=1 (the codec's margin, normalised); empty when
    /// not known.
    pub quality: Vec<f32>,
    /// True for points made by hole filling rather than measured; empty when no point was
    /// filled. Filled points never count as measured in any figure.
    pub filled: Vec<bool>,
}

impl PointCloud {
    /// Number of points.
    #[must_use]
    pub fn len(&self) -> usize {
        self.points.len()
    }

    /// True when the cloud has no point.
    #[must_use]
    pub fn is_empty(&self) -> bool {
        self.points.is_empty()
    }

    /// Colours every point from `rgb` at its camera pixel (a colour capture's texture,
    /// the camera's size). An image of another size leaves the cloud grey and returns false.
    pub fn set_colour(&mut self, rgb: &crate::image::Image<[u8; 3]>) -> bool {
        let (w, h) = rgb.size();
        if self.pixel.len() != self.points.len() || self.pixel.iter().any(|p| p[0] as usize >= w || p[1] as usize >= h)
        {
            self.colour.clear();
            return false;
        }
        self.colour = self.pixel.iter().map(|p| rgb.as_slice()[p[1] as usize * w + p[0] as usize]).collect();
        true
    }
}

/// A triangle mesh with per-vertex intensity.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Mesh {
    /// Vertices, mm, camera frame.
    pub vertices: Vec<[f32; 3]>,
    /// Intensity per vertex in 0..=1, same length as `vertices`.
    pub intensity: Vec<f32>,
    /// Colour per vertex (8-bit RGB) for colour captures, same length as `vertices`;
    /// empty for grey captures.
    pub colour: Vec<[u8; 3]>,
    /// Triangles as indices into `vertices`, counter-clockwise seen from the camera.
    pub faces: Vec<[u32; 3]>,
    /// Camera pixel `(x, y)` of each vertex (same length as `vertices`); empty when the
    /// mesh did not come from a camera grid.
    pub pixel: Vec<[u32; 2]>,
    /// Unit normal per vertex, oriented towards the camera; empty when not computed.
    pub normals: Vec<[f32; 3]>,
    /// Standard uncertainty per vertex along the camera ray, mm; empty when unknown.
    pub sigma_mm: Vec<f32>,
    /// Decoding quality per vertex in 0..=1; empty when not known.
    pub quality: Vec<f32>,
    /// True for vertices made by hole filling; empty when none was filled.
    pub filled: Vec<bool>,
}
