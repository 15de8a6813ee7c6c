//! Two cameras and one projector: the two-camera rig (TOML files, OpenCV matrices),
//! `reconstruct --camera2` (match by projector code, triangulate camera ray with camera
//! ray) and the virtual two-camera rig.

use std::path::PathBuf;

use lumetric::calib::camera::{BoardView, CalibrationError, CameraCalibOptions};
use lumetric::calib::chessboard::BoardCorners;
use lumetric::calib::procam::MIN_VIEWS;
use lumetric::calib::stereo::StereoOptions;
use lumetric::calib::stereo_pair::{calibrate_camera_pair, pair_images, pair_report, StereoPairError};
use lumetric::frames::{Frame, FrameStack};
use lumetric::geom::camera::Pose;
use lumetric::geom::mesh::surface_from_camera;
use lumetric::geom::rig::RigMetadata;
use lumetric::geom::stereo_match::{reconstruct_stereo as lib_reconstruct_stereo, StereoMatchOptions};
use lumetric::geom::stereo_rig::StereoRig;
use lumetric::geom::triangulate::depth_image;
use lumetric::geom::units::LengthUnit;
use lumetric::hw::ProCam;
use lumetric_sim::stereo::{demo_stereo_rig, stereo_board_poses, StereoVirtualRig};
use nalgebra::{Matrix3, Vector3};
use numpy::{PyReadonlyArray2, PyReadonlyArray3};
use pyo3::prelude::*;
use pyo3::types::PyDict;

use crate::decode::{image_to_np, PyCorrespondence};
use crate::errors::{bad, bad_msg};
use crate::geom::{check_gap_and_range, device, flat, mat_np, surface_keywords, unit_text, Cloud, PyMesh};

/// A calibrated pair of cameras (and optionally the projector): camera 1's frame is the
/// world frame, `p_cam2 = R @ p_cam1 + T` (OpenCV's stereoCalibrate convention), lengths
/// in the rig's unit (mm unless the file says otherwise).
#[pyclass(module = "lumetric", name = "StereoRig", frozen)]
#[derive(Clone)]
pub struct PyStereoRig {
    pub rig: StereoRig,
    pub meta: RigMetadata,
}

fn rotation(name: &str, r: &Bound<'_, PyAny>) -> PyResult<Matrix3<f64>> {
    let r = flat(name, r)?;
    match r.len() {
        9 => Ok(Matrix3::from_row_slice(&r)),
        3 => Ok(Pose::from_rotation_vector(Vector3::new(r[0], r[1], r[2]), Vector3::zeros()).rotation),
        n => Err(bad_msg(format!("{name}: {n} numbers, expected a 3x3 matrix or a Rodrigues 3-vector"))),
    }
}

fn translation(name: &str, t: &Bound<'_, PyAny>) -> PyResult<Vector3<f64>> {
    let t = flat(name, t)?;
    let [x, y, z] = t[..] else {
        return Err(bad_msg(format!("{name}: {} numbers, expected 3 (rig units)", t.len())));
    };
    Ok(Vector3::new(x, y, z))
}

#[pymethods]
impl PyStereoRig {
    /// Reads a two-camera rig TOML (as `lumetric calibrate stereo` writes rig2.toml).
    #[staticmethod]
    fn load(path: PathBuf) -> PyResult<Self> {
        let (rig, meta) = StereoRig::load(&path).map_err(bad)?;
        Ok(Self { rig, meta })
    }

    /// A rig from OpenCV-style matrices (as cv2.stereoCalibrate returns them): `K1`, `dist1`,
    /// `K2`, `dist2` (k1, k2, p1, p2[, k3]), `R` (3×3 or a Rodrigues 3-vector) and `T` (3,)
    /// taking camera-1 points to camera 2, both sizes (W, H) px; lengths in `units` ("mm").
    #[staticmethod]
    #[pyo3(signature = (K1, dist1, K2, dist2, R, T, camera1_size, camera2_size, *, units="mm"))]
    #[allow(non_snake_case, clippy::too_many_arguments)]
    fn from_opencv(
        K1: PyReadonlyArray2<'_, f64>,
        dist1: Option<&Bound<'_, PyAny>>,
        K2: PyReadonlyArray2<'_, f64>,
        dist2: Option<&Bound<'_, PyAny>>,
        R: &Bound<'_, PyAny>,
        T: &Bound<'_, PyAny>,
        camera1_size: (u32, u32),
        camera2_size: (u32, u32),
        units: &str,
    ) -> PyResult<Self> {
        let unit = LengthUnit::parse(units).map_err(|m| bad_msg(format!("units: {m}")))?;
        let rig = StereoRig {
            camera1: device("camera1", &K1, dist1, camera1_size)?,
            camera2: device("camera2", &K2, dist2, camera2_size)?,
            camera2_from_camera1: Pose::new(rotation("R", R)?, translation("T", T)?),
            projector: None,
            units: units.to_string(),
        };
        rig.validate().map_err(bad)?;
        Ok(Self { rig, meta: RigMetadata { units: unit, ..RigMetadata::default() } })
    }

    /// Writes the rig as two-camera TOML (what `reconstruct --camera2 --rig` reads).
    fn save(&self, path: PathBuf) -> PyResult<()> {
        let text = self.to_toml();
        lumetric::io::write_atomic(&path, |f| std::io::Write::write_all(f, text.as_bytes())).map_err(bad)
    }
    /// The rig as two-camera TOML text.
    fn to_toml(&self) -> String {
        self.rig.to_toml_string_with(&self.meta)
    }
    /// Camera 1's matrix K, 3×3 float64 (px).
    #[getter]
    #[allow(non_snake_case)]
    fn K1<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        mat_np(py, &self.rig.camera1.k_matrix())
    }
    /// Camera 2's matrix K, 3×3 float64 (px).
    #[getter]
    #[allow(non_snake_case)]
    fn K2<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        mat_np(py, &self.rig.camera2.k_matrix())
    }
    /// Camera 1's distortion (k1, k2, p1, p2, k3), OpenCV order.
    #[getter]
    fn dist1(&self) -> [f64; 5] {
        self.rig.camera1.distortion.to_array()
    }
    /// Camera 2's distortion (k1, k2, p1, p2, k3).
    #[getter]
    fn dist2(&self) -> [f64; 5] {
        self.rig.camera2.distortion.to_array()
    }
    /// Rotation camera 1 → camera 2, 3×3.
    #[getter]
    #[allow(non_snake_case)]
    fn R<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        mat_np(py, &self.rig.camera2_from_camera1.rotation)
    }
    /// Translation camera 1 → camera 2, (3,), rig units.
    #[getter]
    #[allow(non_snake_case)]
    fn T(&self) -> [f64; 3] {
        let t = self.rig.camera2_from_camera1.translation;
        [t.x, t.y, t.z]
    }
    /// Camera 1 (W, H), px.
    #[getter]
    fn camera1_size(&self) -> (u32, u32) {
        (self.rig.camera1.width, self.rig.camera1.height)
    }
    /// Camera 2 (W, H), px.
    #[getter]
    fn camera2_size(&self) -> (u32, u32) {
        (self.rig.camera2.width, self.rig.camera2.height)
    }
    /// Distance between the two camera centres, rig units.
    #[getter]
    fn baseline(&self) -> f64 {
        self.rig.baseline()
    }
    /// The rig's length unit, e.g. "mm".
    #[getter]
    fn units(&self) -> String {
        self.rig.units.clone()
    }
    /// Camera 1 and the projector as a one-camera `Rig`, when the projector is calibrated.
    #[getter]
    fn projector_rig(&self) -> Option<crate::geom::PyRig> {
        self.rig.projector_rig().map(|rig| crate::geom::PyRig { rig, units: self.meta.units })
    }
    fn __repr__(&self) -> String {
        format!(
            "StereoRig(camera1 {}x{}, camera2 {}x{}, baseline {:.3} {})",
            self.rig.camera1.width,
            self.rig.camera1.height,
            self.rig.camera2.width,
            self.rig.camera2.height,
            self.rig.baseline(),
            self.rig.units
        )
    }
}

/// Reconstructs a scene seen by two cameras under one projection, as `lumetric reconstruct
/// DECODED1 --camera2 DECODED2 --rig rig2.toml` does: camera 1's pixels are matched in
/// camera 2 by their decoded projector code and triangulated camera ray with camera ray
/// (the projector's calibration is not used). `corr1`, `corr2` the two cameras' decodes of
/// one projection; `max_ray_gap_mm` and `z_range_mm` (MIN, MAX) in rig units. Returns
/// (Cloud, Mesh, maps): camera 1's frame and pixels (no σ: there is no column code), and a
/// dict with "depth" (H, W) float32 z along camera 1's axis, "camera2_u" / "camera2_v"
/// (H, W) float32 camera-2 px of each match, "ray_gap" (H, W) float32 rig units (NaN where
/// none), "matched_pixels", "points", "filled_points", "ray_gap_rms".
#[pyfunction]
#[pyo3(signature = (corr1, corr2, rig, *, max_ray_gap_mm=1.0, z_range_mm=(0.0, f64::INFINITY), max_edge_ratio=4.0, fill_holes_px=64, colour=None))]
#[allow(clippy::too_many_arguments)]
pub fn reconstruct_stereo<'py>(
    py: Python<'py>,
    corr1: &PyCorrespondence,
    corr2: &PyCorrespondence,
    rig: &PyStereoRig,
    max_ray_gap_mm: f64,
    z_range_mm: (f64, f64),
    max_edge_ratio: f64,
    fill_holes_px: usize,
    colour: Option<PyReadonlyArray3<'py, u8>>,
) -> PyResult<(Cloud, PyMesh, Bound<'py, PyDict>)> {
    check_gap_and_range(max_ray_gap_mm, z_range_mm)?;
    let (sopts, holes, rgb) = surface_keywords(max_edge_ratio, fill_holes_px, colour, corr1.corr.size())?;
    let opts = StereoMatchOptions { max_ray_gap: max_ray_gap_mm, z_range: z_range_mm, ..StereoMatchOptions::default() };
    let (c1, c2, r) = (&corr1.corr, &corr2.corr, &rig.rig);
    let (matches, points) = py.detach(|| lib_reconstruct_stereo(c1, c2, r, &opts)).map_err(bad)?;
    let measured = points.valid_count();
    let matched = matches.as_slice().iter().filter(|m| m[0].is_finite()).count();
    if measured == 0 {
        let (v1, v2) = (c1.valid_count(), c2.valid_count());
        if v1 == 0 || v2 == 0 {
            let which = if v1 == 0 { "corr1" } else { "corr2" };
            return Err(bad_msg(format!("{which}: no valid pixel, so no point to triangulate")));
        }
        return Err(bad_msg(format!(
            "none of camera 1's {v1} valid pixels triangulated ({matched} matched in camera 2): check that both correspondences decode one projection, the rig (camera order, R and T), max_ray_gap_mm and z_range_mm"
        )));
    }
    let surf = py
        .detach(|| surface_from_camera(&points, c1, &r.camera1, holes.as_ref(), rgb.as_ref(), &sopts))
        .map_err(bad)?;
    let d = PyDict::new(py);
    d.set_item("depth", image_to_np(py, &depth_image(&points))?)?;
    d.set_item("camera2_u", image_to_np(py, &matches.map(|m| m[0]))?)?;
    d.set_item("camera2_v", image_to_np(py, &matches.map(|m| m[1]))?)?;
    let gaps: Vec<f64> = points
        .ray_gap_mm
        .as_ref()
        .map(|g| g.as_slice().iter().filter(|v| v.is_finite()).map(|&v| f64::from(v)).collect())
        .unwrap_or_default();
    if let Some(g) = &points.ray_gap_mm {
        d.set_item("ray_gap", image_to_np(py, g)?)?;
    }
    d.set_item("ray_gap_rms", (gaps.iter().map(|g| g * g).sum::<f64>() / gaps.len().max(1) as f64).sqrt())?;
    d.set_item("matched_pixels", matched)?;
    d.set_item("points", measured)?;
    d.set_item("filled_points", surf.holes.filled_px())?;
    let unit = unit_text(rig.meta.units);
    let cloud = Cloud { cloud: surf.surface.cloud, unit: unit.clone() };
    Ok((cloud, PyMesh { mesh: surf.surface.mesh, unit }, d))
}

/// Two simulated cameras and one projector looking at the demo scene (mm, camera 1's frame).
#[pyclass(module = "lumetric", name = "VirtualStereoRig")]
pub struct PyVirtualStereoRig {
    rig: StereoVirtualRig,
}

#[pymethods]
impl PyVirtualStereoRig {
    /// The demo scene seen by two cameras at `scale` of full size (1: 1280×1024 cameras,
    /// a 1024×768 projector, camera 2 250 mm beside camera 1); `options` and `noiseless`
    /// as for `VirtualRig`.
    #[new]
    #[pyo3(signature = (scale=0.25, *, options=None, noiseless=false))]
    fn new(py: Python<'_>, scale: f64, options: Option<&Bound<'_, PyDict>>, noiseless: bool) -> PyResult<Self> {
        let opts = crate::sim::sim_options(py, options, noiseless)?;
        let rig = py.detach(|| demo_stereo_rig(scale, opts)).map_err(|e| bad_msg(format!("scale: {e}")))?;
        Ok(Self { rig })
    }
    /// Projector (W, H), px.
    #[getter]
    fn projector_size(&self) -> (u32, u32) {
        self.rig.camera1.projector_size()
    }
    /// The exact two-camera calibration (with the projector), mm.
    #[getter]
    fn rig(&self) -> PyStereoRig {
        PyStereoRig { rig: self.rig.true_rig(), meta: RigMetadata::default() }
    }
    /// Captures every pattern of the code `manifest` describes with both cameras:
    /// (frames1, frames2), each (N, H, W) uint8 (uint16 when bit_depth > 8).
    fn capture_manifest<'py>(
        &mut self,
        py: Python<'py>,
        manifest: &Bound<'py, PyAny>,
    ) -> PyResult<(Bound<'py, PyAny>, Bound<'py, PyAny>)> {
        let patterns = crate::sim::manifest_patterns(py, manifest, self.rig.camera1.projector_size())?;
        let rig = &mut self.rig;
        let (f1, f2) = py.detach(|| rig.scan(&patterns)).map_err(bad)?;
        Ok((crate::frames::to_array(py, &f1)?, crate::frames::to_array(py, &f2)?))
    }
    /// Renders `n` views of `board` (a `Board`) seen by both cameras under uniform light
    /// (camera-only images, as `calibrate stereo`'s test renders them; reproducible for
    /// `seed`; `options` as for `VirtualRig`, ambient light 1 unless given). Returns a dict:
    /// "images1", "images2" (n, H, W) uint8 of cameras 1 and 2 (pair i is one board pose),
    /// "R" (n, 3, 3) and "t" (n, 3) mm camera1_from_board.
    #[pyo3(signature = (board, n, *, seed=11, options=None))]
    fn render_board_pairs<'py>(
        &self,
        py: Python<'py>,
        board: PyRef<'py, crate::calib::PyBoard>,
        n: usize,
        seed: u64,
        options: Option<&Bound<'py, PyDict>>,
    ) -> PyResult<Bound<'py, PyDict>> {
        use lumetric_sim::board::render_camera_view;
        lumetric::limits::check_count("n", n, lumetric::limits::Limit::Views).map_err(bad)?;
        let spec = crate::sim::board_spec(&board.board);
        let light = crate::sim::board_light(py, options)?;
        let (cam1, cam2, c21) =
            (*self.rig.camera1.camera(), *self.rig.camera2.camera(), self.rig.camera2_from_camera1());
        let poses = stereo_board_poses(&spec, &cam1, &cam2, &c21, n, seed);
        if poses.len() < n {
            return Err(bad_msg(format!("n: {n} views asked, {} fit both cameras' images", poses.len())));
        }
        let (f1, f2) = py
            .detach(|| -> Result<_, String> {
                let render = |cam, pose: &Pose| render_camera_view(&spec, cam, pose, &light).map_err(|e| e.to_string());
                let f1: Vec<Frame> = poses.iter().map(|p| render(&cam1, p)).collect::<Result<_, _>>()?;
                let f2: Vec<Frame> = poses.iter().map(|p| render(&cam2, &c21.compose(p))).collect::<Result<_, _>>()?;
                Ok((f1, f2))
            })
            .map_err(bad_msg)?;
        let d = PyDict::new(py);
        for (key, f) in [("images1", f1), ("images2", f2)] {
            d.set_item(key, crate::frames::to_array(py, &FrameStack::from_frames(f, &[]).map_err(bad)?)?)?;
        }
        let rs: Vec<Vec<Vec<f64>>> =
            poses.iter().map(|p| (0..3).map(|r| (0..3).map(|k| p.rotation[(r, k)]).collect()).collect()).collect();
        d.set_item("R", rs)?;
        d.set_item("t", poses.iter().map(|p| [p.translation.x, p.translation.y, p.translation.z]).collect::<Vec<_>>())?;
        Ok(d)
    }
    /// Camera 1's exact answers per pixel (the dict of `VirtualRig.ground_truth`).
    #[getter]
    fn ground_truth<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        crate::sim::truth_dict(py, self.rig.camera1.ground_truth())
    }
    /// Camera 2's exact answers per pixel, in camera 2's own frame.
    #[getter]
    fn ground_truth2<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        crate::sim::truth_dict(py, self.rig.camera2.ground_truth())
    }
}

/// One camera's board views: frames and their names (file paths, or `imagesN[i]`).
type Views = Vec<(String, Frame)>;

/// The views' names (file stems, or `images1[i]`), camera 1's views, camera 2's (None: not seen).
type StereoInputs = (Vec<String>, Views, Vec<Option<(String, Frame)>>);

/// The two cameras' images: two folders paired by file stem (`calibrate stereo`'s rule),
/// or two lists of arrays (`images2[i]` None where camera 2 did not see view i).
fn stereo_inputs(images1: &Bound<'_, PyAny>, images2: &Bound<'_, PyAny>) -> PyResult<StereoInputs> {
    let read = |p: &std::path::Path| -> Result<(String, Frame), String> {
        let f = lumetric::io::read_frame_with(p, lumetric::io::ColorPolicy::ToGrey).map_err(|e| e.to_string())?;
        Ok((p.display().to_string(), f))
    };
    if let (Ok(d1), Ok(d2)) = (images1.extract::<PathBuf>(), images2.extract::<PathBuf>()) {
        let py = images1.py();
        return py
            .detach(|| -> Result<_, String> {
                let pairs = pair_images(&d1, "images1", &d2, "images2").map_err(|e| e.to_string())?;
                let stems = pairs.camera1.iter().map(|(s, _)| s.clone()).collect();
                let v1 = pairs.camera1.iter().map(|(_, p)| read(p)).collect::<Result<_, _>>()?;
                let v2 = pairs.camera2.iter().map(|p| p.as_deref().map(read).transpose()).collect::<Result<_, _>>()?;
                Ok((stems, v1, v2))
            })
            .map_err(bad_msg);
    }
    let l1: Vec<Bound<'_, PyAny>> = images1
        .extract()
        .map_err(|_| bad_msg("images1: expected a folder of board images or a list of (H, W) arrays"))?;
    let l2: Vec<Option<Bound<'_, PyAny>>> = images2.extract().map_err(|_| {
        bad_msg("images2: expected a folder of board images or a list of (H, W) arrays (None: not seen)")
    })?;
    if l1.len() != l2.len() {
        return Err(bad_msg(format!(
            "images1, images2: {} and {} images, expected one camera-2 image (or None) per camera-1 image",
            l1.len(),
            l2.len()
        )));
    }
    lumetric::limits::check_count("images1", l1.len(), lumetric::limits::Limit::Views).map_err(bad)?;
    let name = |k: usize, i: usize| format!("images{k}[{i}]");
    let v1: Views = l1
        .iter()
        .enumerate()
        .map(|(i, a)| Ok((name(1, i), crate::calib::grey_frame(&name(1, i), a)?)))
        .collect::<PyResult<_>>()?;
    let v2 = l2
        .iter()
        .enumerate()
        .map(|(i, a)| a.as_ref().map(|a| Ok((name(2, i), crate::calib::grey_frame(&name(2, i), a)?))).transpose())
        .collect::<PyResult<Vec<_>>>()?;
    let pairs = v2.iter().filter(|v| v.is_some()).count();
    if pairs < MIN_VIEWS {
        return Err(bad_msg(format!(
            "images2: {pairs} images, expected at least {MIN_VIEWS} board poses seen by both cameras"
        )));
    }
    Ok(((0..v1.len()).map(|i| name(1, i)).collect(), v1, v2))
}

/// The common size of a camera's frames, or an error naming the odd one out.
fn one_size<'a>(frames: impl Iterator<Item = &'a (String, Frame)>) -> PyResult<(u32, u32)> {
    let mut first: Option<(&str, (usize, usize))> = None;
    for (n, f) in frames {
        match first {
            None => first = Some((n, f.size())),
            Some((n0, s0)) if s0 != f.size() => {
                let s = f.size();
                return Err(bad_msg(format!("{n}: {}x{}, {n0} is {}x{}; expected one camera", s.0, s.1, s0.0, s0.1)));
            }
            Some(_) => {}
        }
    }
    let (w, h) = first.map(|f| f.1).unwrap_or_default();
    Ok((u32::try_from(w).unwrap_or(u32::MAX), u32::try_from(h).unwrap_or(u32::MAX)))
}

/// Calibrates two cameras from board images, as `lumetric calibrate stereo --camera1 A
/// --camera2 B` does: `images1` / `images2` two folders of board images paired by file
/// stem (the same name is the same pose; a camera-1 image without a partner calibrates
/// camera 1 only; colour read as grey), or two lists of grey (H, W) uint8/uint16 arrays,
/// `images2[i]` None where camera 2 did not see view i; at least 3 poses seen by both.
/// `board` a `Board` (chessboard or ChArUco, squares in mm); `fix_k3` holds the r⁶
/// distortion term at 0 (the CLI's default; False is `--free-k3`). Returns (StereoRig in
/// mm, report): the report holds report.json's figures: "views", "paired",
/// "corners_per_view_camera1/2", "camera1_rms_px", "camera2_rms_px", "stereo_rms_px" (px,
/// as cv2.stereoCalibrate's RMS), "per_view_camera1/2_rms_px", "separate_camera1/2_rms_px"
/// (each camera alone), "outlier_views", "camera1", "camera2" (fx, fy, cx, cy px and
/// distortion), "camera2_from_camera1" (rotation, translation and baseline mm,
/// rotation_deg) and "fix_k3".
#[pyfunction]
#[pyo3(signature = (images1, images2, board, *, fix_k3=true))]
pub fn calibrate_stereo<'py>(
    py: Python<'py>,
    images1: &Bound<'py, PyAny>,
    images2: &Bound<'py, PyAny>,
    board: PyRef<'py, crate::calib::PyBoard>,
    fix_k3: bool,
) -> PyResult<(PyStereoRig, Bound<'py, PyDict>)> {
    let (names, v1, v2) = stereo_inputs(images1, images2)?;
    let size1 = one_size(v1.iter())?;
    let size2 = one_size(v2.iter().flatten())?;
    let b = board.board;
    let (found1, found2) = py
        .detach(|| -> Result<_, String> {
            use rayon::prelude::*;
            let detect = |(n, f): &(String, Frame)| b.detect(f).map_err(|e| format!("{n}: {e}"));
            let found1: Vec<BoardCorners> = v1.par_iter().map(detect).collect::<Result<_, _>>()?;
            let found2: Vec<Option<BoardCorners>> =
                v2.par_iter().map(|v| v.as_ref().map(detect).transpose()).collect::<Result<_, _>>()?;
            Ok((found1, found2))
        })
        .map_err(bad_msg)?;
    let view = |c: &BoardCorners| BoardView { object: c.object_points(b.square_mm), image: c.corners.clone() };
    let views1: Vec<BoardView> = found1.iter().map(view).collect();
    let views2: Vec<BoardView> =
        found2.iter().map(|c| c.as_ref().map_or(BoardView { object: vec![], image: vec![] }, view)).collect();
    let cam = CameraCalibOptions { fix_k3, ..CameraCalibOptions::default() };
    let opts = StereoOptions { camera: cam, projector: cam, ..StereoOptions::default() };
    let cal = py.detach(|| calibrate_camera_pair(&views1, &views2, size1, size2, &opts)).map_err(|e| match &e {
        StereoPairError::Camera1(c) | StereoPairError::Camera2(c)
            if matches!(c, CalibrationError::Degenerate | CalibrationError::Refinement { .. }) =>
        {
            crate::errors::numerical(e)
        }
        _ => bad(e),
    })?;
    let rig = StereoRig {
        camera1: cal.camera,
        camera2: cal.projector,
        camera2_from_camera1: cal.projector_from_camera,
        projector: None,
        units: "mm".into(),
    };
    rig.validate().map_err(bad)?;
    let stems: Vec<&str> = names.iter().map(String::as_str).collect();
    let corners1: Vec<usize> = found1.iter().map(|c| c.corners.len()).collect();
    let corners2: Vec<Option<usize>> = found2.iter().map(|c| c.as_ref().map(|c| c.corners.len())).collect();
    let mut report = pair_report(&cal, &stems, &corners1, &corners2, &rig.units);
    report["fix_k3"] = serde_json::json!(fix_k3);
    let d = py.import("json")?.call_method1("loads", (report.to_string(),))?.cast_into::<PyDict>()?;
    let meta = RigMetadata { rms_px: Some(cal.stereo_rms_px), ..RigMetadata::default() };
    Ok((PyStereoRig { rig, meta }, d))
}
