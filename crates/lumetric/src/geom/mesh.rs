//! Surfaces that hold together: the camera-grid mesh with a depth-jump rule that knows
//! the code's depth resolution, per-point normals, quality and σ, vertex-manifold
//! clean-up, and the statistics that say whether a mesh is one surface or crumbs.
//!
//! [`build_surface`] turns a [`PointMap`] (measured points plus, optionally, the points
//! [`crate::geom::holes`] filled) into a [`PointCloud`] and a [`Mesh`]:
//!
//! - **faces**: each 2×2 pixel cell gives the triangles `(x,y) (x,y+1) (x+1,y)` and
//!   `(x+1,y) (x,y+1) (x+1,y+1)` whose corners are valid and whose edges pass the
//!   [`EdgeRule`], counter-clockwise as seen from the camera (face normals towards it);
//! - **the edge rule**: an edge of `d` pixels (1, or √2 for the diagonal) between
//!   points `a` and `b` is a depth jump when it is longer than
//!   `max_edge_ratio × footprint × d + column_steps × step`, where `footprint` is one
//!   pixel on a fronto-parallel surface at the edge's depth (`z / f`, telecentric
//!   `1 / f`) and `step` the mean distance the points move along their rays for one
//!   projector column ([`crate::geom::triangulate::column_step_mm`]). Without the
//!   second term an integer column code (Gray) makes a staircase whose risers are
//!   longer than the footprint rule allows, and the mesh falls apart along every
//!   column boundary;
//! - **vertex-manifold**: a vertex whose faces form two or more fans meeting only at
//!   the vertex is split into one vertex per fan (same position and pixel);
//! - **no unreferenced vertex**: the mesh holds only vertices of some face (the cloud
//!   keeps every point), so OBJ and PLY readers see the same vertex list.

use rayon::prelude::*;
use serde::Serialize;

use super::camera::{CameraModel, Projection};
use super::holes::{fill_holes, HoleError, HoleOptions, HoleReport};
use super::rig::Rig;
use super::triangulate::{column_step_mm, is_valid, point_cloud, PointMap};
use crate::cloud::{Mesh, PointCloud};
use crate::codec::Correspondence;
use crate::image::Image;

/// An error of [`build_surface`]: an option out of range.
#[derive(Debug, thiserror::Error)]
pub enum MeshError {
    /// An option is not a usable number.
    #[error("{what} must be {expected}, got {got}")]
    Option {
        /// The option, in the caller's spelling.
        what: &'static str,
        /// What it must be.
        expected: &'static str,
        /// The value given.
        got: f64,
    },
    /// An input image does not fit the point map.
    #[error("{what} is {got_w}x{got_h}, the point map is {want_w}x{want_h}")]
    Size {
        /// Which input.
        what: &'static str,
        /// Its width.
        got_w: usize,
        /// Its height.
        got_h: usize,
        /// The point map's width.
        want_w: usize,
        /// The point map's height.
        want_h: usize,
    },
    /// Hole filling refused its options.
    #[error(transparent)]
    Holes(#[from] HoleError),
}

/// Options of [`build_surface`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SurfaceOptions {
    /// Pixel footprints an edge may span per pixel before it is a depth jump (default 4:
    /// keeps surfaces tilted up to ~75° from the view direction).
    pub max_edge_ratio: f64,
    /// Projector columns of depth an edge may span on top of that (default 1.5: one
    /// riser of an integer column code and half a column of noise).
    pub column_steps: f64,
}

impl Default for SurfaceOptions {
    fn default() -> Self {
        Self { max_edge_ratio: 4.0, column_steps: 1.5 }
    }
}

impl SurfaceOptions {
    /// Refuses NaN, infinite, zero or negative `max_edge_ratio` and a NaN, infinite or
    /// negative `column_steps`.
    pub fn validate(&self) -> Result<(), MeshError> {
        if !(self.max_edge_ratio.is_finite() && self.max_edge_ratio > 0.0) {
            return Err(MeshError::Option {
                what: "max_edge_ratio",
                expected: "a positive number",
                got: self.max_edge_ratio,
            });
        }
        if !(self.column_steps.is_finite() && self.column_steps >= 0.0) {
            return Err(MeshError::Option { what: "column_steps", expected: "a number >= 0", got: self.column_steps });
        }
        Ok(())
    }
}

/// The depth-jump rule between two grid points (see the module docs).
#[derive(Debug, Clone, Copy)]
pub struct EdgeRule<'a> {
    f: f64,
    telecentric: bool,
    ratio: f64,
    steps: f64,
    step_mm: Option<&'a Image<f32>>,
}

impl<'a> EdgeRule<'a> {
    /// The rule for `camera` with `opts`; `step_mm` per pixel from
    /// [`crate::geom::triangulate::column_step_mm`] (`None`: the footprint term only).
    #[must_use]
    pub fn new(camera: &CameraModel, opts: &SurfaceOptions, step_mm: Option<&'a Image<f32>>) -> Self {
        Self {
            f: camera.fx.min(camera.fy),
            telecentric: camera.projection == Projection::Telecentric,
            ratio: opts.max_edge_ratio,
            steps: opts.column_steps,
            step_mm,
        }
    }

    /// The longest edge (mm) allowed between `a` at pixel index `ia` and `b` at `ib`,
    /// `pixels` apart on the grid.
    #[must_use]
    pub fn allowed_mm(&self, a: &[f32; 3], ia: usize, b: &[f32; 3], ib: usize, pixels: f64) -> f64 {
        let footprint = if self.telecentric { 1.0 / self.f } else { 0.5 * f64::from(a[2] + b[2]) / self.f };
        let step = self.step_mm.map_or(0.0, |s| {
            let get = |i: usize| s.as_slice().get(i).copied().filter(|v| v.is_finite()).map(f64::from);
            match (get(ia), get(ib)) {
                (Some(a), Some(b)) => 0.5 * (a + b),
                (Some(a), None) | (None, Some(a)) => a,
                (None, None) => 0.0,
            }
        });
        self.ratio * footprint * pixels + self.steps * step
    }

    /// True when the edge between `a` (pixel index `ia`) and `b` (`ib`), `pixels` apart,
    /// is no depth jump.
    #[must_use]
    pub fn ok(&self, a: &[f32; 3], ia: usize, b: &[f32; 3], ib: usize, pixels: f64) -> bool {
        let len = f64::from(a[0] - b[0]).hypot(f64::from(a[1] - b[1])).hypot(f64::from(a[2] - b[2]));
        len <= self.allowed_mm(a, ia, b, ib, pixels)
    }
}

/// What a mesh is made of: the figures that tell a clean surface from crumbs.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize)]
pub struct MeshStats {
    /// Vertices.
    pub vertices: usize,
    /// Triangles.
    pub faces: usize,
    /// Edge-connected pieces (faces sharing an edge are in one piece).
    pub pieces: usize,
    /// Faces of the largest piece.
    pub largest_piece_faces: usize,
    /// Edges of exactly one face.
    pub boundary_edges: usize,
    /// Edges of three or more faces.
    pub non_manifold_edges: usize,
    /// Vertices whose faces form more than one fan.
    pub non_manifold_vertices: usize,
    /// Vertices in no face.
    pub unreferenced_vertices: usize,
    /// Vertices made by hole filling.
    pub filled_vertices: usize,
    /// Faces with at least one filled vertex.
    pub faces_touching_filled: usize,
}

fn find(parent: &mut [u32], mut i: u32) -> u32 {
    while parent[i as usize] != i {
        let p = parent[i as usize];
        parent[i as usize] = parent[p as usize];
        i = p;
    }
    i
}

fn union(parent: &mut [u32], a: u32, b: u32) {
    let (ra, rb) = (find(parent, a), find(parent, b));
    if ra != rb {
        parent[ra.max(rb) as usize] = ra.min(rb);
    }
}

/// Faces per vertex in CSR form: `(start, faces)`, vertex `v`'s faces are
/// `faces[start[v]..start[v + 1]]`. Face indices out of range are skipped.
fn vertex_faces(n: usize, faces: &[[u32; 3]]) -> (Vec<usize>, Vec<u32>) {
    let mut start = vec![0usize; n + 1];
    for f in faces {
        for &v in f {
            if let Some(s) = start.get_mut(v as usize + 1) {
                *s += 1;
            }
        }
    }
    for i in 0..n {
        start[i + 1] += start[i];
    }
    let mut fill = start.clone();
    let mut out = vec![0u32; start[n]];
    for (k, f) in faces.iter().enumerate() {
        for &v in f {
            if let Some(slot) = fill.get_mut(v as usize) {
                out[*slot] = k as u32;
                *slot += 1;
            }
        }
    }
    (start, out)
}

/// The fans of vertex `v`: for each of `local` (faces of `v`), the index of its fan
/// (faces sharing an edge through `v` share a fan), and the number of fans.
fn fans(v: u32, local: &[u32], faces: &[[u32; 3]]) -> (Vec<u32>, usize) {
    let k = local.len();
    let mut parent: Vec<u32> = (0..k as u32).collect();
    let others = |f: u32| -> [u32; 2] {
        let t = faces[f as usize];
        let mut o = [u32::MAX; 2];
        let mut j = 0;
        for &x in &t {
            if x != v && j < 2 {
                o[j] = x;
                j += 1;
            }
        }
        o
    };
    for i in 0..k {
        for j in i + 1..k {
            let (a, b) = (others(local[i]), others(local[j]));
            if a.iter().any(|x| *x != u32::MAX && b.contains(x)) {
                union(&mut parent, i as u32, j as u32);
            }
        }
    }
    let mut label = vec![u32::MAX; k];
    let mut roots: Vec<u32> = Vec::new();
    for (i, slot) in label.iter_mut().enumerate() {
        let r = find(&mut parent, i as u32);
        let id = match roots.iter().position(|&x| x == r) {
            Some(p) => p,
            None => {
                roots.push(r);
                roots.len() - 1
            }
        };
        *slot = id as u32;
    }
    (label, roots.len())
}

/// The number of fans of vertex `v` (as [`fans`] counts them), without allocating
/// for the usual handful of faces per vertex.
fn fan_count(v: u32, local: &[u32], faces: &[[u32; 3]]) -> usize {
    const K: usize = 32;
    let k = local.len();
    if k > K {
        return fans(v, local, faces).1;
    }
    let mut parent = [0u32; K];
    let mut others = [[u32::MAX; 2]; K];
    for (i, &f) in local.iter().enumerate() {
        parent[i] = i as u32;
        let mut j = 0;
        for &x in &faces[f as usize] {
            if x != v && j < 2 {
                others[i][j] = x;
                j += 1;
            }
        }
    }
    let parent = &mut parent[..k];
    for i in 0..k {
        for j in i + 1..k {
            let (a, b) = (others[i], others[j]);
            if a.iter().any(|x| *x != u32::MAX && b.contains(x)) {
                union(parent, i as u32, j as u32);
            }
        }
    }
    (0..k as u32).filter(|&i| find(parent, i) == i).count()
}

/// What one block of vertices contributes to [`mesh_stats`].
#[derive(Default)]
struct EdgeTally {
    boundary: usize,
    non_manifold_edges: usize,
    unreferenced: usize,
    non_manifold_vertices: usize,
    /// Faces (indices into the in-range faces) that share an edge.
    joins: Vec<(u32, u32)>,
}

/// The edges whose lower end is `v`, from `v`'s own faces `local` (every face of an edge
/// holds its lower end): how many faces each has, and the faces it joins.
fn tally_vertex(v: u32, local: &[u32], faces: &[[u32; 3]], t: &mut EdgeTally, scratch: &mut Vec<(u32, u32)>) {
    if local.is_empty() {
        t.unreferenced += 1;
        return;
    }
    if local.len() > 1 && fan_count(v, local, faces) > 1 {
        t.non_manifold_vertices += 1;
    }
    scratch.clear();
    let mut last = u32::MAX;
    for &f in local {
        // A face listed twice (a repeated vertex) holds its edges once.
        if f == last {
            continue;
        }
        last = f;
        let q = faces[f as usize];
        for (a, b) in [(q[0], q[1]), (q[1], q[2]), (q[2], q[0])] {
            if a.min(b) == v {
                scratch.push((a.max(b), f));
            }
        }
    }
    scratch.sort_unstable();
    let mut i = 0;
    while i < scratch.len() {
        let mut j = i + 1;
        while j < scratch.len() && scratch[j].0 == scratch[i].0 {
            t.joins.push((scratch[i].1, scratch[j].1));
            j += 1;
        }
        match j - i {
            1 => t.boundary += 1,
            2 => {}
            _ => t.non_manifold_edges += 1,
        }
        i = j;
    }
}

/// The statistics of `mesh` (see [`MeshStats`]). Faces with an index out of range are
/// counted but not followed.
///
/// One parallel pass over the vertices: each vertex counts the faces of the edges whose
/// lower end it is, from its own faces (no global sort of the edges), and its fans.
#[must_use]
pub fn mesh_stats(mesh: &Mesh) -> MeshStats {
    let n = mesh.vertices.len();
    let faces = &mesh.faces;
    let in_range = |f: &[u32; 3]| f.iter().all(|&v| (v as usize) < n);
    let mut s = MeshStats { vertices: n, faces: faces.len(), ..MeshStats::default() };
    let good: Vec<[u32; 3]> = faces.iter().copied().filter(in_range).collect();
    let (start, vf) = vertex_faces(n, &good);
    const BLOCK: usize = 8192;
    let tallies: Vec<EdgeTally> = (0..n.div_ceil(BLOCK))
        .into_par_iter()
        .map(|b| {
            let mut t = EdgeTally::default();
            let mut scratch = Vec::new();
            for v in b * BLOCK..((b + 1) * BLOCK).min(n) {
                tally_vertex(v as u32, &vf[start[v]..start[v + 1]], &good, &mut t, &mut scratch);
            }
            t
        })
        .collect();
    let mut parent: Vec<u32> = (0..good.len() as u32).collect();
    for t in &tallies {
        s.boundary_edges += t.boundary;
        s.non_manifold_edges += t.non_manifold_edges;
        s.unreferenced_vertices += t.unreferenced;
        s.non_manifold_vertices += t.non_manifold_vertices;
        for &(a, b) in &t.joins {
            union(&mut parent, a, b);
        }
    }
    let mut size = vec![0usize; good.len()];
    for k in 0..good.len() {
        size[find(&mut parent, k as u32) as usize] += 1;
    }
    s.pieces = size.iter().filter(|&&c| c > 0).count();
    s.largest_piece_faces = size.iter().copied().max().unwrap_or(0);
    let filled = |v: u32| mesh.filled.get(v as usize).copied().unwrap_or(false);
    s.filled_vertices = mesh.filled.iter().filter(|&&f| f).count();
    s.faces_touching_filled = good.iter().filter(|f| f.iter().any(|&v| filled(v))).count();
    s
}

/// Splits every vertex whose faces form several fans into one vertex per fan. Returns
/// the source vertex of each vertex after the split (the first `n` are `0..n`).
fn split_non_manifold(n: usize, faces: &mut [[u32; 3]]) -> Vec<u32> {
    let mut src: Vec<u32> = (0..n as u32).collect();
    let (start, vf) = vertex_faces(n, faces);
    let shared: &[[u32; 3]] = faces;
    let split: Vec<(usize, Vec<u32>, usize)> = (0..n)
        .into_par_iter()
        .filter_map(|v| {
            let local = &vf[start[v]..start[v + 1]];
            if local.len() < 2 || fan_count(v as u32, local, shared) < 2 {
                return None;
            }
            let (label, count) = fans(v as u32, local, shared);
            (count > 1).then_some((v, label, count))
        })
        .collect();
    for (v, label, count) in split {
        let local = &vf[start[v]..start[v + 1]];
        let base = src.len() as u32;
        for _ in 1..count {
            src.push(v as u32);
        }
        for (&f, &l) in local.iter().zip(&label) {
            if l > 0 {
                for x in faces[f as usize].iter_mut() {
                    if *x == v as u32 {
                        *x = base + l - 1;
                    }
                }
            }
        }
    }
    src
}

/// 1 / the 99.5th percentile of the finite, positive values (0 when there is none).
fn percentile_scale(values: impl Iterator<Item = f32>) -> f32 {
    let mut v: Vec<f32> = values.filter(|t| t.is_finite() && *t > 0.0).collect();
    if v.is_empty() {
        return 0.0;
    }
    let k = ((v.len() - 1) as f64 * 0.995).round() as usize;
    let (_, &mut p, _) = v.select_nth_unstable_by(k, f32::total_cmp);
    if p > 0.0 {
        1.0 / p
    } else {
        0.0
    }
}

/// The unit eigenvector of the smallest eigenvalue of the symmetric `cov` (the normal of
/// a local plane fit), in closed form: eigenvalues by the trigonometric solution of the
/// characteristic cubic, the vector as the longest cross product of two rows of
/// `cov − λ_min·I`. `None` when the two smallest eigenvalues both vanish (points on a
/// line or one point) or the matrix is not finite. Written out because an iterative
/// eigen-solve per point was most of the surface step's time; tested against
/// nalgebra's `symmetric_eigen`.
fn least_spread_direction(cov: &nalgebra::Matrix3<f64>) -> Option<nalgebra::Vector3<f64>> {
    let a = cov;
    let p1 = a[(0, 1)].powi(2) + a[(0, 2)].powi(2) + a[(1, 2)].powi(2);
    let q = a.trace() / 3.0;
    let p2 = (a[(0, 0)] - q).powi(2) + (a[(1, 1)] - q).powi(2) + (a[(2, 2)] - q).powi(2) + 2.0 * p1;
    let p = (p2 / 6.0).sqrt();
    if !(p.is_finite() && p > 0.0) {
        // All three eigenvalues equal (or not finite): no preferred plane.
        return None;
    }
    let b = (a - nalgebra::Matrix3::identity() * q) / p;
    let r = (b.determinant() / 2.0).clamp(-1.0, 1.0);
    let phi = r.acos() / 3.0;
    let largest = q + 2.0 * p * phi.cos();
    let smallest = q + 2.0 * p * (phi + 2.0 * std::f64::consts::FRAC_PI_3).cos();
    let middle = 3.0 * q - largest - smallest;
    // Points on a line: two vanishing spreads, no plane.
    if middle.is_nan() || middle <= 1e-12 * largest.max(1e-300) {
        return None;
    }
    // The eigenvector of the eigenvalue farther from the middle one is well conditioned
    // as a cross product (Eberly's robust 3×3 eigensolver); the normal then follows in
    // the plane orthogonal to it when that was the largest.
    if largest - middle > middle - smallest {
        let e_max = null_direction(&(a - nalgebra::Matrix3::identity() * largest))?;
        let u = if e_max.x.abs() > e_max.y.abs() {
            nalgebra::Vector3::new(-e_max.z, 0.0, e_max.x)
        } else {
            nalgebra::Vector3::new(0.0, e_max.z, -e_max.y)
        }
        .normalize();
        let v = e_max.cross(&u);
        let (auu, auv, avv) = ((a * u).dot(&u), (a * u).dot(&v), (a * v).dot(&v));
        // The 2×2 [[auu, auv], [auv, avv]]: its larger axis at θ, the smaller at θ + 90°.
        let theta = 0.5 * (2.0 * auv).atan2(auu - avv);
        let n = -u * theta.sin() + v * theta.cos();
        let len = n.norm();
        (len.is_finite() && len > 0.0).then(|| n / len)
    } else {
        null_direction(&(a - nalgebra::Matrix3::identity() * smallest))
    }
}

/// The unit vector `m` (nearly) maps to zero, for a symmetric `m` of rank 2: the longest
/// cross product of two of its rows.
fn null_direction(m: &nalgebra::Matrix3<f64>) -> Option<nalgebra::Vector3<f64>> {
    let (r0, r1, r2) = (m.row(0).transpose(), m.row(1).transpose(), m.row(2).transpose());
    let mut best = r0.cross(&r1);
    for c in [r0.cross(&r2), r1.cross(&r2)] {
        if c.norm_squared() > best.norm_squared() {
            best = c;
        }
    }
    let len = best.norm();
    (len.is_finite() && len > 0.0).then(|| best / len)
}

/// The normal's window at a point: `((r, gate), accept)`, radius `r` px, the depth gate
/// (mm) and the worst plane fit accepted for a window centred on the point (mean squared
/// distance, mm²). An integer column code makes a staircase whose risers are `step` deep:
/// the window must span several of them, or the plane fit tilts towards the risers (5×5
/// windows put the demo's normals a median 64° off). `r` = ⌈2·step / footprint⌉ clamped
/// to 2..=8 (2 without a column step); the gate lets slopes up to about 70° and the
/// staircase in. A staircase's points scatter about its plane with variance at most
/// step²/12, and sub-pixel noise adds about (footprint/4)²: `accept` is their sum, so a
/// centred window that fits worse holds more than one surface. (Measured on the small
/// scene against truth, p90 error: 7.8° with this, 8.2° at 1.5×, 21.5° at 4×, 10.6° at
/// 0.5× and 11.2° when the shifted windows are always tried.)
fn normal_window(camera: &CameraModel, p: &[f32; 3], step: Option<f32>) -> ((usize, f64), f64) {
    let z = f64::from(p[2]).abs();
    let footprint = if camera.projection == Projection::Telecentric { 1.0 } else { z } / camera.fx.max(1e-12);
    let step = step.map(f64::from).filter(|s| s.is_finite() && *s > 0.0).unwrap_or(0.0);
    let r = if footprint > 0.0 { (2.0 * step / footprint).ceil().clamp(2.0, 8.0) as usize } else { 2 };
    let accept = step * step / 12.0 + (0.25 * footprint).powi(2);
    ((r, 3.0 * r as f64 * footprint + 2.0 * step), accept)
}

/// A plane fitted to the valid points of one window of the point grid.
#[derive(Debug, Clone, Copy)]
struct WindowFit {
    /// Unit normal (not yet oriented).
    normal: nalgebra::Vector3<f64>,
    /// Mean squared distance of the window's points from the plane, mm².
    residual: f64,
    /// Points in the fit.
    count: usize,
}

/// The least-squares plane of the valid points in the `(2r + 1)²` window centred on pixel
/// `(cx, cy)` whose depth is within `gate` of `centre`'s (so the fit does not reach across
/// depth jumps). `None` with fewer than 3 points or points on a line. Moments are taken
/// about `centre`, so far-away coordinates lose no precision.
fn window_fit(
    pts: &Image<[f32; 3]>,
    (cx, cy): (usize, usize),
    centre: &nalgebra::Vector3<f64>,
    r: usize,
    gate: f64,
) -> Option<WindowFit> {
    let (w, h) = pts.size();
    let (x0, x1) = (cx.saturating_sub(r), (cx + r).min(w.checked_sub(1)?));
    // The six distinct moments summed in scalars, rows as slices: the same sums, in the
    // same order, as accumulating `d·dᵀ` matrices (bit for bit: `window_fit_by_matrices`
    // in the tests), at a fraction of the cost; this loop is most of the normals' time.
    let mut n = 0usize;
    let [mut sx, mut sy, mut sz] = [0f64; 3];
    let [mut xx, mut xy, mut xz, mut yy, mut yz, mut zz] = [0f64; 6];
    for row_y in cy.saturating_sub(r)..=(cy + r).min(h.checked_sub(1)?) {
        for p in &pts.row(row_y)[x0..=x1] {
            if is_valid(p) {
                let (dx, dy, dz) = (f64::from(p[0]) - centre.x, f64::from(p[1]) - centre.y, f64::from(p[2]) - centre.z);
                if dz.abs() <= gate {
                    n += 1;
                    (sx, sy, sz) = (sx + dx, sy + dy, sz + dz);
                    (xx, xy, xz) = (xx + dx * dx, xy + dx * dy, xz + dx * dz);
                    (yy, yz, zz) = (yy + dy * dy, yz + dy * dz, zz + dz * dz);
                }
            }
        }
    }
    plane_of_moments(n, nalgebra::Vector3::new(sx, sy, sz), nalgebra::Matrix3::new(xx, xy, xz, xy, yy, yz, xz, yz, zz))
}

/// The plane of `n` points from their sums about the window's centre: `sum` of the
/// offsets and `moments` of their outer products (`Σ d·dᵀ`). `None` below 3 points or
/// for points on a line.
fn plane_of_moments(n: usize, sum: nalgebra::Vector3<f64>, moments: nalgebra::Matrix3<f64>) -> Option<WindowFit> {
    if n < 3 {
        return None;
    }
    let cov = moments - sum * sum.transpose() / n as f64;
    let normal = least_spread_direction(&cov)?;
    let residual = (normal.transpose() * cov * normal)[(0, 0)].max(0.0) / n as f64;
    Some(WindowFit { normal, residual, count: n })
}

/// The unit normal at pixel `(x, y)` of the point grid, oriented towards the camera
/// (`n · (−p) > 0` for a pinhole camera, `n_z < 0` for a telecentric one): the plane of
/// the `(2r + 1)²` window centred on the pixel ([`window_fit`]). Where that plane fits
/// worse than `accept` (mean squared distance, mm²) the window straddles a crease or an
/// edge: then the best of the windows shifted by `r` towards each of the eight
/// neighbours (each still holds the pixel) is used, if it fits better and holds at least
/// half as many points: the normal of the one surface the pixel lies on, not the
/// average of two.
fn grid_normal(
    pts: &Image<[f32; 3]>,
    (x, y): (usize, usize),
    telecentric: bool,
    (r, gate): (usize, f64),
    accept: f64,
) -> Option<[f32; 3]> {
    let (w, h) = pts.size();
    let p = pts[(x, y)];
    let c = nalgebra::Vector3::new(f64::from(p[0]), f64::from(p[1]), f64::from(p[2]));
    let mut best = window_fit(pts, (x, y), &c, r, gate);
    if best.is_some_and(|f| f.residual > accept) {
        let need = best.map_or(3, |f| f.count.div_ceil(2));
        for (dx, dy) in [(-1, -1), (0, -1), (1, -1), (-1, 0), (1, 0), (-1, 1), (0, 1), (1, 1)] {
            let (sx, sy) = (x as isize + dx * r as isize, y as isize + dy * r as isize);
            if sx < 0 || sy < 0 || sx as usize >= w || sy as usize >= h {
                continue;
            }
            if let Some(f) = window_fit(pts, (sx as usize, sy as usize), &c, r, gate) {
                if f.count >= need && best.is_none_or(|b| f.residual < b.residual) {
                    best = Some(f);
                }
            }
        }
    }
    let mut nv = best?.normal;
    let towards = if telecentric { -nv.z } else { -nv.dot(&c) };
    if towards < 0.0 {
        nv = -nv;
    }
    Some([nv.x as f32, nv.y as f32, nv.z as f32])
}

/// A cloud, the mesh over it, and the mesh's statistics.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Surface {
    /// Every valid point of the map (measured and filled), row-major pixel order.
    pub cloud: PointCloud,
    /// The mesh: only referenced vertices, split to be vertex-manifold.
    pub mesh: Mesh,
    /// [`mesh_stats`] of `mesh`.
    pub stats: MeshStats,
}

/// The standard uncertainty of the decoded projector column, in columns.
#[derive(Debug, Clone, Copy)]
pub enum ColumnSigma<'a> {
    /// The same at every pixel (an integer Gray code: 1/√12).
    Uniform(f32),
    /// Per camera pixel (a phase code: [`crate::codec::phase::PhaseCode::coordinate_sigma`]);
    /// NaN where unknown.
    PerPixel(&'a Image<f32>),
}

/// Per-pixel inputs of [`build_surface`] beside the points.
#[derive(Debug, Clone, Copy, Default)]
pub struct SurfaceInputs<'a> {
    /// True at pixels whose point hole filling made ([`crate::geom::holes`]).
    pub filled: Option<&'a Image<bool>>,
    /// mm along the ray per projector column ([`crate::geom::triangulate::column_step_mm`]).
    pub column_step_mm: Option<&'a Image<f32>>,
    /// Standard uncertainty of the decoded projector column when the codec gives one.
    /// σ along the ray is `column_step_mm × this`.
    pub sigma_column: Option<ColumnSigma<'a>>,
    /// The colour texture of a colour capture (the camera's size): colours the cloud
    /// and the mesh ([`PointCloud::set_colour`]); another size leaves both grey.
    pub colour: Option<&'a Image<[u8; 3]>>,
}

/// The cloud and mesh of `points` (see the module docs). Every valid point of `points`
/// becomes a cloud point with its pixel, intensity (from `corr`'s texture), normal,
/// quality (`corr.quality` over its 99.5th percentile at measured points, clamped to
/// 0..=1; 0 for filled points), σ (NaN for filled points) and filled flag.
pub fn build_surface(
    points: &PointMap,
    corr: &Correspondence,
    camera: &CameraModel,
    inputs: &SurfaceInputs<'_>,
    opts: &SurfaceOptions,
) -> Result<Surface, MeshError> {
    opts.validate()?;
    let (w, h) = points.points.size();
    let sigma_map = match inputs.sigma_column {
        Some(ColumnSigma::PerPixel(m)) => Some(m),
        _ => None,
    };
    for (what, size) in [
        ("the filled mask", inputs.filled.map(Image::size)),
        ("the column step map", inputs.column_step_mm.map(Image::size)),
        ("the column σ map", sigma_map.map(Image::size)),
    ] {
        if let Some((gw, gh)) = size.filter(|s| *s != (w, h)) {
            return Err(MeshError::Size { what, got_w: gw, got_h: gh, want_w: w, want_h: h });
        }
    }
    if let Some(ColumnSigma::Uniform(s)) = inputs.sigma_column {
        if !(s.is_finite() && s >= 0.0) {
            return Err(MeshError::Option { what: "sigma_column", expected: "a number >= 0", got: f64::from(s) });
        }
    }
    let telecentric = camera.projection == Projection::Telecentric;
    let mut cloud = point_cloud(points, corr);
    if let Some(rgb) = inputs.colour {
        cloud.set_colour(rgb);
    }
    let idx = |p: &[u32; 2]| p[1] as usize * w + p[0] as usize;
    let is_filled = |i: usize| inputs.filled.and_then(|m| m.as_slice().get(i).copied()).unwrap_or(false);
    if inputs.filled.is_some() {
        cloud.filled = cloud.pixel.iter().map(|p| is_filled(idx(p))).collect();
        if !cloud.filled.iter().any(|&f| f) {
            cloud.filled.clear();
        }
    }
    // One small eigen-solve per point: in parallel (same values, same order).
    let task = crate::progress::Task::new("surface: normals (points)", cloud.pixel.len() as u64);
    cloud.normals = cloud
        .pixel
        .par_iter()
        .map(|p| {
            task.add(1);
            let (x, y) = (p[0] as usize, p[1] as usize);
            let step = inputs.column_step_mm.map(|m| m[(x, y)]);
            let (window, accept) = normal_window(camera, &points.points[(x, y)], step);
            // Too few points within the gate (a thin sliver between jumps): the plain 5×5
            // fit, which every meshed point has (its triangles' corners are in it).
            grid_normal(&points.points, (x, y), telecentric, window, accept)
                .or_else(|| grid_normal(&points.points, (x, y), telecentric, (2, f64::INFINITY), f64::INFINITY))
                .unwrap_or([f32::NAN; 3])
        })
        .collect();
    drop(task);
    let quality_ok = corr.quality.size() == (w, h);
    if quality_ok {
        let q = corr.quality.as_slice();
        let scale =
            percentile_scale(cloud.pixel.iter().map(idx).filter(|&i| !is_filled(i)).filter_map(|i| q.get(i).copied()));
        cloud.quality = cloud
            .pixel
            .iter()
            .map(|p| {
                let i = idx(p);
                let v = q.get(i).copied().unwrap_or(0.0);
                if is_filled(i) || !v.is_finite() {
                    0.0
                } else {
                    (v * scale).clamp(0.0, 1.0)
                }
            })
            .collect();
    }
    if let (Some(step), Some(sc)) = (inputs.column_step_mm, inputs.sigma_column) {
        cloud.sigma_mm = cloud
            .pixel
            .iter()
            .map(|p| {
                let i = idx(p);
                let sc = match sc {
                    ColumnSigma::Uniform(v) => v,
                    ColumnSigma::PerPixel(m) => m.as_slice().get(i).copied().unwrap_or(f32::NAN),
                };
                if is_filled(i) {
                    f32::NAN
                } else {
                    step.as_slice().get(i).copied().unwrap_or(f32::NAN) * sc
                }
            })
            .collect();
    }

    // Faces over the grid.
    let mut index = vec![u32::MAX; w * h];
    for (k, p) in cloud.pixel.iter().enumerate() {
        index[idx(p)] = k as u32;
    }
    let rule = EdgeRule::new(camera, opts, inputs.column_step_mm);
    let v = &cloud.points;
    let px = |k: u32| idx(&cloud.pixel[k as usize]);
    let edge = |a: u32, b: u32, d: f64| rule.ok(&v[a as usize], px(a), &v[b as usize], px(b), d);
    let tri_ok = |a: u32, b: u32, c: u32| {
        a != u32::MAX
            && b != u32::MAX
            && c != u32::MAX
            && edge(a, b, 1.0)
            && edge(a, c, 1.0)
            && edge(b, c, std::f64::consts::SQRT_2)
    };
    // Rows of quads in parallel, concatenated in row order: the faces of a sequential scan.
    let task = crate::progress::Task::new("surface: triangles (rows)", h.saturating_sub(1) as u64);
    let row_faces: Vec<Vec<[u32; 3]>> = (0..h.saturating_sub(1))
        .into_par_iter()
        .map(|y| {
            task.add(1);
            let mut faces = Vec::new();
            for x in 0..w.saturating_sub(1) {
                let (a, b, c, d) =
                    (index[y * w + x], index[y * w + x + 1], index[(y + 1) * w + x], index[(y + 1) * w + x + 1]);
                if tri_ok(a, c, b) {
                    faces.push([a, c, b]);
                }
                if tri_ok(d, b, c) {
                    faces.push([b, c, d]);
                }
            }
            faces
        })
        .collect();
    let mut faces = Vec::with_capacity(row_faces.iter().map(Vec::len).sum());
    for r in row_faces {
        faces.extend(r);
    }
    drop(task);
    let task = crate::progress::Task::new("surface: manifold split and statistics", 2);
    let mut src = split_non_manifold(cloud.len(), &mut faces);
    task.add(1);
    // Keep only referenced vertices, in order.
    let mut used = vec![false; src.len()];
    for f in &faces {
        for &x in f {
            used[x as usize] = true;
        }
    }
    let mut remap = vec![u32::MAX; src.len()];
    let mut kept = Vec::new();
    for (i, &u) in used.iter().enumerate() {
        if u {
            remap[i] = kept.len() as u32;
            kept.push(src[i]);
        }
    }
    for f in &mut faces {
        for x in f.iter_mut() {
            *x = remap[*x as usize];
        }
    }
    src = kept;
    let gather = |from: &[f32]| -> Vec<f32> { src.iter().map(|&s| from[s as usize]).collect() };
    let mesh = Mesh {
        vertices: src.iter().map(|&s| cloud.points[s as usize]).collect(),
        intensity: gather(&cloud.intensity),
        colour: if cloud.colour.is_empty() {
            Vec::new()
        } else {
            src.iter().map(|&s| cloud.colour[s as usize]).collect()
        },
        faces,
        pixel: src.iter().map(|&s| cloud.pixel[s as usize]).collect(),
        normals: src.iter().map(|&s| cloud.normals[s as usize]).collect(),
        sigma_mm: if cloud.sigma_mm.is_empty() { Vec::new() } else { gather(&cloud.sigma_mm) },
        quality: if cloud.quality.is_empty() { Vec::new() } else { gather(&cloud.quality) },
        filled: if cloud.filled.is_empty() {
            Vec::new()
        } else {
            src.iter().map(|&s| cloud.filled[s as usize]).collect()
        },
    };
    let stats = mesh_stats(&mesh);
    Ok(Surface { cloud, mesh, stats })
}

/// [`surface_from_rig`]'s result: the surface, what was filled, and the rig's column step.
#[derive(Debug, Clone, PartialEq)]
pub struct RigSurface {
    /// Cloud, mesh and statistics.
    pub surface: Surface,
    /// The point map with the filled points (the measured map when nothing was filled).
    pub points: PointMap,
    /// True at filled pixels.
    pub filled: Image<bool>,
    /// What hole filling did (all zero when it was off).
    pub holes: HoleReport,
    /// mm along the ray per projector column ([`column_step_mm`]).
    pub column_step_mm: Image<f32>,
}

/// The whole surface of a structured-light scan: [`column_step_mm`] from the rig, hole
/// filling with the mesh's depth-jump rule (`holes`: `None` = off), then
/// [`build_surface`]. `measured` is not changed: figures of what was measured use it.
pub fn surface_from_rig(
    measured: &PointMap,
    corr: &Correspondence,
    rig: &Rig,
    holes: Option<&HoleOptions>,
    sigma_column: Option<ColumnSigma<'_>>,
    colour: Option<&Image<[u8; 3]>>,
    opts: &SurfaceOptions,
) -> Result<RigSurface, MeshError> {
    opts.validate()?;
    let step = column_step_mm(measured, corr, rig);
    surface_with_step(measured, corr, &rig.camera, step, holes, sigma_column, colour, opts)
}

/// The surface of a scan without a projector model (two cameras: `camera` is the one the
/// points and `corr` are on): hole filling and the mesh with the footprint-only depth-jump
/// rule, then [`build_surface`]. No column code, so no σ; `column_step_mm` is all NaN.
pub fn surface_from_camera(
    measured: &PointMap,
    corr: &Correspondence,
    camera: &CameraModel,
    holes: Option<&HoleOptions>,
    colour: Option<&Image<[u8; 3]>>,
    opts: &SurfaceOptions,
) -> Result<RigSurface, MeshError> {
    opts.validate()?;
    let (w, h) = measured.points.size();
    surface_with_step(measured, corr, camera, Image::new(w, h, f32::NAN), holes, None, colour, opts)
}

/// [`surface_from_rig`] and [`surface_from_camera`] past the column step (NaN: unknown,
/// the depth-jump rule then uses the footprint alone).
#[allow(clippy::too_many_arguments)]
fn surface_with_step(
    measured: &PointMap,
    corr: &Correspondence,
    camera: &CameraModel,
    step: Image<f32>,
    holes: Option<&HoleOptions>,
    sigma_column: Option<ColumnSigma<'_>>,
    colour: Option<&Image<[u8; 3]>>,
    opts: &SurfaceOptions,
) -> Result<RigSurface, MeshError> {
    let known = step.as_slice().iter().any(|v| v.is_finite());
    let rule = EdgeRule::new(camera, opts, known.then_some(&step));
    let (points, filled, report) = match holes {
        Some(h) => {
            let f = fill_holes(measured, camera, &rule, h)?;
            (f.points, f.filled, f.report)
        }
        None => {
            let (w, h) = measured.points.size();
            (measured.clone(), Image::new(w, h, false), HoleReport::default())
        }
    };
    let inputs = SurfaceInputs { filled: Some(&filled), column_step_mm: known.then_some(&step), sigma_column, colour };
    let surface = build_surface(&points, corr, camera, &inputs, opts)?;
    Ok(RigSurface { surface, points, filled, holes: report, column_step_mm: step })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::codec::Status;
    use crate::geom::Pose;
    use nalgebra::{Matrix3, Vector3};

    /// [`window_fit`]'s sums as first written: `d·dᵀ` matrices accumulated point by point.
    fn window_fit_by_matrices(
        pts: &Image<[f32; 3]>,
        (cx, cy): (usize, usize),
        centre: &Vector3<f64>,
        r: usize,
        gate: f64,
    ) -> Option<WindowFit> {
        let (w, h) = pts.size();
        let mut n = 0usize;
        let mut sum = Vector3::<f64>::zeros();
        let mut cov = Matrix3::<f64>::zeros();
        for yy in cy.saturating_sub(r)..=(cy + r).min(h.checked_sub(1)?) {
            for xx in cx.saturating_sub(r)..=(cx + r).min(w.checked_sub(1)?) {
                let p = pts[(xx, yy)];
                if is_valid(&p) {
                    let d = Vector3::new(f64::from(p[0]), f64::from(p[1]), f64::from(p[2])) - centre;
                    if d.z.abs() <= gate {
                        n += 1;
                        sum += d;
                        cov += d * d.transpose();
                    }
                }
            }
        }
        plane_of_moments(n, sum, cov)
    }

    #[test]
    fn window_fits_equal_the_matrix_oracle_bit_for_bit() {
        // A staircase with noise, holes and a jump: every branch of the fit.
        let (w, h) = (37, 29);
        let mut seed = 7u64;
        let mut rnd = || {
            seed = seed.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            (seed >> 11) as f64 / (1u64 << 53) as f64
        };
        let pts = Image::from_fn(w, h, |x, y| {
            let z = 600.0 + 0.3 * (x / 3) as f64 + 0.1 * y as f64 + if x > 25 { 12.0 } else { 0.0 };
            [x as f32 * 0.4, y as f32 * 0.4, (z + 0.05 * rnd()) as f32]
        });
        let mut holed = pts.clone();
        for (i, p) in holed.as_mut_slice().iter_mut().enumerate() {
            if i % 7 == 3 {
                *p = [f32::NAN; 3];
            }
        }
        let mut compared = 0;
        for img in [&pts, &holed] {
            for (x, y) in [(0, 0), (5, 5), (24, 14), (26, 14), (36, 28), (18, 0), (0, 20)] {
                let p = img[(x, y)];
                let c = Vector3::new(f64::from(p[0]), f64::from(p[1]), f64::from(p[2]));
                for (r, gate) in [(2, 1.0), (4, 3.0), (8, 0.5), (8, 100.0)] {
                    let (a, b) =
                        (window_fit(img, (x, y), &c, r, gate), window_fit_by_matrices(img, (x, y), &c, r, gate));
                    assert_eq!(a.is_some(), b.is_some(), "{x},{y} r {r}");
                    if let (Some(a), Some(b)) = (a, b) {
                        assert_eq!(a.count, b.count);
                        assert_eq!(a.residual.to_bits(), b.residual.to_bits(), "{x},{y} r {r}");
                        for k in 0..3 {
                            assert_eq!(a.normal[k].to_bits(), b.normal[k].to_bits(), "{x},{y} r {r}");
                        }
                        compared += 1;
                    }
                }
            }
        }
        assert!(compared > 40, "{compared}");
    }

    /// The sort-based statistics [`mesh_stats`] replaced: every edge sorted globally.
    fn mesh_stats_sorted(mesh: &Mesh) -> MeshStats {
        let n = mesh.vertices.len();
        let faces = &mesh.faces;
        let in_range = |f: &[u32; 3]| f.iter().all(|&v| (v as usize) < n);
        let mut s = MeshStats { vertices: n, faces: faces.len(), ..MeshStats::default() };
        // Edges as (low, high, face), sorted: runs of one key are the faces of one edge.
        let mut edges: Vec<(u32, u32, u32)> = Vec::with_capacity(faces.len() * 3);
        for (k, f) in faces.iter().enumerate().filter(|(_, f)| in_range(f)) {
            for (a, b) in [(f[0], f[1]), (f[1], f[2]), (f[2], f[0])] {
                edges.push((a.min(b), a.max(b), k as u32));
            }
        }
        edges.par_sort_unstable();
        let mut parent: Vec<u32> = (0..faces.len() as u32).collect();
        let mut i = 0;
        while i < edges.len() {
            let mut j = i + 1;
            while j < edges.len() && edges[j].0 == edges[i].0 && edges[j].1 == edges[i].1 {
                union(&mut parent, edges[i].2, edges[j].2);
                j += 1;
            }
            match j - i {
                1 => s.boundary_edges += 1,
                2 => {}
                _ => s.non_manifold_edges += 1,
            }
            i = j;
        }
        let mut size = vec![0usize; faces.len()];
        for (k, f) in faces.iter().enumerate() {
            if in_range(f) {
                let r = find(&mut parent, k as u32) as usize;
                size[r] += 1;
            }
        }
        s.pieces = size.iter().filter(|&&c| c > 0).count();
        s.largest_piece_faces = size.iter().copied().max().unwrap_or(0);
        let good: Vec<[u32; 3]> = faces.iter().copied().filter(in_range).collect();
        let (start, vf) = vertex_faces(n, &good);
        let (unref, non_manifold) = (0..n)
            .into_par_iter()
            .map(|v| {
                let local = &vf[start[v]..start[v + 1]];
                if local.is_empty() {
                    (1usize, 0usize)
                } else {
                    (0, usize::from(local.len() > 1 && fans(v as u32, local, &good).1 > 1))
                }
            })
            .reduce(|| (0, 0), |a, b| (a.0 + b.0, a.1 + b.1));
        s.unreferenced_vertices = unref;
        s.non_manifold_vertices = non_manifold;
        let filled = |v: u32| mesh.filled.get(v as usize).copied().unwrap_or(false);
        s.filled_vertices = mesh.filled.iter().filter(|&&f| f).count();
        s.faces_touching_filled = good.iter().filter(|f| f.iter().any(|&v| filled(v))).count();
        s
    }

    #[test]
    fn the_closed_form_plane_normal_agrees_with_nalgebras_eigen_solve() {
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        let mut compared = 0;
        for _ in 0..20_000 {
            // Points near a random plane, with random in-plane spreads and noise: the shapes
            // of a 5×5 window on a surface, from flat to nearly a line.
            let n = Vector3::new(rng.gen_range(-1.0..1.0), rng.gen_range(-1.0..1.0), rng.gen_range(-1.0..1.0));
            let u = n.cross(&Vector3::new(0.3, 0.5, 0.8)).normalize();
            let v = n.normalize().cross(&u);
            let (su, sv, sn) =
                (rng.gen_range(0.1..2.0), 10f64.powf(rng.gen_range(-4.0..0.3)), 10f64.powf(rng.gen_range(-6.0..-1.0)));
            let pts: Vec<Vector3<f64>> = (0..25)
                .map(|_| {
                    Vector3::new(600.0, -20.0, 900.0)
                        + u * su * rng.gen_range(-1.0..1.0)
                        + v * sv * rng.gen_range(-1.0..1.0)
                        + n.normalize() * sn * rng.gen_range(-1.0..1.0)
                })
                .collect();
            let mean = pts.iter().sum::<Vector3<f64>>() / 25.0;
            let cov = pts.iter().fold(Matrix3::zeros(), |c, p| c + (p - mean) * (p - mean).transpose());
            let eig = cov.symmetric_eigen();
            let mut order = [0usize, 1, 2];
            order.sort_by(|&i, &j| eig.eigenvalues[i].total_cmp(&eig.eigenvalues[j]));
            let (l0, l1) = (eig.eigenvalues[order[0]], eig.eigenvalues[order[1]]);
            let oracle = eig.eigenvectors.column(order[0]).into_owned();
            let got = least_spread_direction(&cov).expect("a plane");
            // The direction is determined to about eps·λmax/(λ1 − λ0) rad.
            let tol = 1e-9 + 1e-13 * eig.eigenvalues.max() / (l1 - l0);
            let angle = got.dot(&oracle).abs().min(1.0).acos();
            assert!(angle < tol.max(1e-6), "angle {angle} rad, λ {:?}", eig.eigenvalues);
            compared += 1;
        }
        assert_eq!(compared, 20_000);
        // Degenerate shapes: one point, points on a line, an isotropic blob.
        assert!(least_spread_direction(&Matrix3::zeros()).is_none());
        let line = Vector3::new(1.0, 2.0, 3.0);
        assert!(least_spread_direction(&(line * line.transpose())).is_none());
        assert!(least_spread_direction(&Matrix3::identity()).is_none());
        assert!(least_spread_direction(&(Matrix3::identity() * f64::NAN)).is_none());
    }

    #[test]
    fn mesh_stats_equal_the_sorted_edge_oracle_on_random_meshes() {
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        for case in 0..200 {
            let n = rng.gen_range(1..60usize);
            let nf = rng.gen_range(0..120usize);
            // Vertices out of range (n + 2) and repeated vertices included.
            let faces: Vec<[u32; 3]> = (0..nf).map(|_| [0; 3].map(|_: u32| rng.gen_range(0..(n as u32 + 2)))).collect();
            let filled: Vec<bool> =
                if case % 2 == 0 { (0..n).map(|_| rng.gen_bool(0.2)).collect() } else { Vec::new() };
            let mesh = Mesh { vertices: vec![[0.0; 3]; n], faces, filled, ..Mesh::default() };
            assert_eq!(mesh_stats(&mesh), mesh_stats_sorted(&mesh), "case {case}");
        }
        // A grid mesh too (the usual shape): big enough to span several vertex blocks.
        let (w, h) = (300usize, 100usize);
        let mut faces = Vec::new();
        for y in 0..h - 1 {
            for x in 0..w - 1 {
                let i = (y * w + x) as u32;
                if (x * 7 + y * 3) % 11 != 0 {
                    faces.push([i, i + w as u32, i + 1]);
                    faces.push([i + 1, i + w as u32, i + w as u32 + 1]);
                }
            }
        }
        let mesh = Mesh { vertices: vec![[0.0; 3]; w * h], faces, ..Mesh::default() };
        assert_eq!(mesh_stats(&mesh), mesh_stats_sorted(&mesh));
    }

    /// A 60×40 camera (f 1800 px) beside a 800×600 projector (f 1000 px) 100 mm away:
    /// one projector column is ~3.6 mm of depth at 600 mm, a pixel footprint 0.33 mm.
    fn rig() -> Rig {
        Rig {
            camera: CameraModel::pinhole(60, 40, 1800.0),
            projector: CameraModel::pinhole(800, 600, 1000.0),
            projector_from_camera: Pose::new(Matrix3::identity(), Vector3::new(-100.0, 0.0, 0.0)),
        }
    }

    /// The correspondence of the plane `z = 600 + 0.1 y`, columns rounded like a Gray code.
    fn staircase(rig: &Rig, round: bool) -> Correspondence {
        let (w, h) = (60, 40);
        let mut px = Image::new(w, h, f32::NAN);
        for y in 0..h {
            for x in 0..w {
                let r = rig.camera.ray(x as f64, y as f64).unwrap();
                let t = 600.0 / (r.dir.z - 0.1 * r.dir.y);
                let q = rig.projector.project(&rig.projector_from_camera.transform_point(&r.at(t))).unwrap();
                px[(x, y)] = if round { q.x.round() as f32 } else { q.x as f32 };
            }
        }
        Correspondence {
            proj_x: Some(px),
            proj_y: None,
            status: Image::new(w, h, Status::Valid as u8),
            quality: Image::from_fn(w, h, |x, _| x as f32),
            texture: Image::new(w, h, 10.0),
            projector_size: (800, 600),
        }
    }

    #[test]
    fn an_integer_column_staircase_is_one_piece_and_the_footprint_rule_alone_cuts_it() {
        let rig = rig();
        let corr = staircase(&rig, true);
        let map = crate::geom::triangulate::triangulate(&corr, &rig, &Default::default()).unwrap();
        assert_eq!(map.valid_count(), 60 * 40);
        let s = surface_from_rig(
            &map,
            &corr,
            &rig,
            None,
            Some(ColumnSigma::Uniform(0.288_675)),
            None,
            &SurfaceOptions::default(),
        )
        .unwrap();
        assert_eq!(s.surface.stats.pieces, 1);
        assert_eq!(s.surface.mesh.faces.len(), 2 * 59 * 39);
        assert_eq!(s.surface.stats.boundary_edges, 2 * (59 + 39));
        // The cause of the crumbs: without the column step the risers are depth jumps.
        let plain =
            build_surface(&map, &corr, &rig.camera, &SurfaceInputs::default(), &SurfaceOptions::default()).unwrap();
        assert!(plain.mesh.faces.len() < s.surface.mesh.faces.len() / 2, "{} faces", plain.mesh.faces.len());
        // σ along the ray: column step × σ_column, ~1 mm here.
        let sigma = &s.surface.cloud.sigma_mm;
        assert_eq!(sigma.len(), 60 * 40);
        assert!(sigma.iter().all(|v| (0.8..1.4).contains(v)), "{:?}", &sigma[..4]);
        // Quality normalised to 0..=1 (quality = column index here, 99.5th percentile 59).
        let q = &s.surface.cloud.quality;
        assert!((q[59] - 1.0).abs() < 1e-6 && q[0] == 0.0 && q.iter().all(|v| (0.0..=1.0).contains(v)));
    }

    #[test]
    fn normals_face_the_camera_and_follow_the_surface() {
        let rig = rig();
        // Sub-pixel columns: a smooth surface (an integer code's staircase is ~10
        // footprints deep here, more than a 5×5 window can average out).
        let corr = staircase(&rig, false);
        let map = crate::geom::triangulate::triangulate(&corr, &rig, &Default::default()).unwrap();
        let s = surface_from_rig(&map, &corr, &rig, None, None, None, &SurfaceOptions::default()).unwrap();
        let want = Vector3::new(0.0, 0.1, -1.0).normalize();
        let mut mean = Vector3::zeros();
        for (n, p) in s.surface.cloud.normals.iter().zip(&s.surface.cloud.points) {
            let (n, p) = (Vector3::from(*n).cast::<f64>(), Vector3::from(*p).cast::<f64>());
            assert!(n.dot(&-p) > 0.0, "normal {n:?} faces away at {p:?}");
            assert!((n.norm() - 1.0).abs() < 1e-5);
            assert!(n.dot(&want) > 0.999, "normal {n:?} off the plane's {want:?}");
            mean += n;
        }
        assert!(mean.normalize().dot(&want) > 0.999, "{mean:?}");
        assert_eq!(s.surface.mesh.normals.len(), s.surface.mesh.vertices.len());
        assert!(s.surface.cloud.sigma_mm.is_empty(), "no σ without a codec σ");
    }

    fn flat_map(valid: &[(usize, usize)], w: usize, h: usize) -> (CameraModel, PointMap, Correspondence) {
        let cam = CameraModel::pinhole(w as u32, h as u32, 100.0);
        let mut points = Image::new(w, h, [f32::NAN; 3]);
        for &(x, y) in valid {
            let r = cam.ray(x as f64, y as f64).unwrap();
            let p = r.at(500.0 / r.dir.z);
            points[(x, y)] = [p.x as f32, p.y as f32, p.z as f32];
        }
        let corr = Correspondence {
            proj_x: None,
            proj_y: None,
            status: Image::new(w, h, Status::Valid as u8),
            quality: Image::new(w, h, 1.0),
            texture: Image::new(w, h, 1.0),
            projector_size: (10, 10),
        };
        (cam, PointMap { points, ray_gap_mm: None }, corr)
    }

    #[test]
    fn a_bow_tie_vertex_is_split_and_unreferenced_points_leave_the_mesh() {
        // Two 2×2 blocks meeting at pixel (1, 1), and a lone point at (4, 4).
        let valid = [(0, 0), (1, 0), (0, 1), (1, 1), (2, 1), (1, 2), (2, 2), (4, 4)];
        let (cam, map, corr) = flat_map(&valid, 6, 6);
        let s = build_surface(&map, &corr, &cam, &SurfaceInputs::default(), &SurfaceOptions::default()).unwrap();
        assert_eq!(s.cloud.len(), 8, "the cloud keeps every point");
        assert_eq!(s.mesh.faces.len(), 4);
        assert_eq!(s.mesh.vertices.len(), 8, "7 referenced pixels, (1, 1) twice");
        assert_eq!(s.mesh.pixel.iter().filter(|p| **p == [1, 1]).count(), 2);
        assert!(!s.mesh.pixel.contains(&[4, 4]));
        assert_eq!(s.stats.non_manifold_vertices, 0);
        assert_eq!(s.stats.unreferenced_vertices, 0);
        assert_eq!(s.stats.pieces, 2);
        assert_eq!(s.stats.boundary_edges, 8);
        // The same faces on one shared vertex: what mesh_stats calls non-manifold.
        let mut joined = s.mesh.clone();
        let copies: Vec<u32> = (0..joined.pixel.len() as u32).filter(|&i| joined.pixel[i as usize] == [1, 1]).collect();
        for f in &mut joined.faces {
            for v in f.iter_mut() {
                if *v == copies[1] {
                    *v = copies[0];
                }
            }
        }
        let st = mesh_stats(&joined);
        assert_eq!((st.non_manifold_vertices, st.unreferenced_vertices), (1, 1));
    }

    #[test]
    fn bad_options_are_refused_with_their_names() {
        let (cam, map, corr) = flat_map(&[(0, 0)], 3, 3);
        let bad = SurfaceOptions { max_edge_ratio: f64::NAN, ..SurfaceOptions::default() };
        let e = build_surface(&map, &corr, &cam, &SurfaceInputs::default(), &bad).unwrap_err();
        assert_eq!(e.to_string(), "max_edge_ratio must be a positive number, got NaN");
        let bad = SurfaceOptions { column_steps: -1.0, ..SurfaceOptions::default() };
        let e = build_surface(&map, &corr, &cam, &SurfaceInputs::default(), &bad).unwrap_err();
        assert_eq!(e.to_string(), "column_steps must be a number >= 0, got -1");
        let mask = Image::new(2, 3, false);
        let inputs = SurfaceInputs { filled: Some(&mask), ..SurfaceInputs::default() };
        let e = build_surface(&map, &corr, &cam, &inputs, &SurfaceOptions::default()).unwrap_err();
        assert_eq!(e.to_string(), "the filled mask is 2x3, the point map is 3x3");
    }
}
