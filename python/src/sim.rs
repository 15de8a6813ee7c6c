//! The virtual rig: frames of any codec and the ground truth, as numpy arrays.

use lumetric::capture::manifest::Manifest;
use lumetric::codec::gray::GrayCode;
use lumetric::codec::phase::PhaseCode;
use lumetric::codec::{Axis, Codec};
use lumetric::frames::{Frame, FrameStack};
use lumetric::geom::rig::Rig;
use lumetric::geom::units::LengthUnit;
use lumetric::hw::ProCam;
use lumetric_sim::scenes::QcPart;
use lumetric_sim::{SimOptions, VirtualRig};
use numpy::{PyArray1, PyArrayMethods, PyReadonlyArray2};
use pyo3::prelude::*;
use pyo3::types::PyDict;

use crate::decode::{image_to_np, parse_manifest};
use crate::errors::{bad, bad_msg};
use crate::geom::PyRig;

pub fn frame_np<'py>(py: Python<'py>, f: &Frame) -> PyResult<Bound<'py, PyAny>> {
    match f {
        Frame::U8(i) => image_to_np(py, i),
        Frame::U16(i) => image_to_np(py, i),
    }
}

/// The simulator's options: the defaults (or noiseless) with the keys of `options` set.
pub fn sim_options(py: Python<'_>, options: Option<&Bound<'_, PyDict>>, noiseless: bool) -> PyResult<SimOptions> {
    let mut opts = if noiseless { SimOptions::noiseless() } else { SimOptions::default() };
    if let Some(d) = options {
        let base = serde_json::to_value(&opts).map_err(|e| bad_msg(format!("options: {e}")))?;
        let json = py.import("json")?.call_method1("dumps", (d,))?.extract::<String>()?;
        let given: serde_json::Value = serde_json::from_str(&json).map_err(|e| bad_msg(format!("options: {e}")))?;
        let mut merged = base;
        if let (Some(m), Some(g)) = (merged.as_object_mut(), given.as_object()) {
            for (k, v) in g {
                m.insert(k.clone(), v.clone());
            }
        }
        opts = serde_json::from_value(merged).map_err(|e| bad_msg(format!("options: {e}")))?;
    }
    opts.validate().map_err(bad)?;
    Ok(opts)
}

/// The patterns of the code `manifest` describes, in its frame order, checked against the
/// virtual projector's (W, H) px.
pub fn manifest_patterns(
    py: Python<'_>,
    manifest: &Bound<'_, PyAny>,
    projector_size: (u32, u32),
) -> PyResult<Vec<lumetric::Image<u8>>> {
    let m = parse_manifest(py, manifest)?;
    let codec = m.codec().map_err(bad)?;
    let kinds = m.kinds().map_err(bad)?;
    if codec.projector_size() != projector_size {
        let (a, b) = codec.projector_size();
        let (c, d) = projector_size;
        return Err(bad_msg(format!("manifest: projector {a}x{b}, the virtual rig's projector is {c}x{d}")));
    }
    Ok(py.detach(|| kinds.iter().map(|k| codec.pattern(k)).collect()))
}

/// A simulated camera + projector looking at a known scene (mm, camera frame).
#[pyclass(module = "lumetric", name = "VirtualRig")]
pub struct PyVirtualRig {
    rig: VirtualRig,
}

#[pymethods]
impl PyVirtualRig {
    /// `scene`: "demo" (camera 1280×1024, projector 1024×768), "small_demo" (320×256 /
    /// 256×192), "corner", "telecentric", or seed 000's telecentric QC gauge (camera 640×512
    /// at 10 px/mm, dz/dφ 0.3855 mm/rad at 64 fringes): "qc_reference" (the flat reference
    /// raised by `stage_mm`) and "qc_step" (a 2 mm block with a 0.315 mm step on it). `options`: a dict of the simulator's options
    /// (gamma, black_level, defocus_sigma_px, global_fraction, ambient, exposure_dn,
    /// gain_e_per_dn, read_noise_dn, bit_depth, seed, …), or `noiseless=True`.
    #[new]
    #[pyo3(signature = (scene="small_demo", *, options=None, noiseless=false, stage_mm=0.0))]
    fn new(
        py: Python<'_>,
        scene: &str,
        options: Option<&Bound<'_, PyDict>>,
        noiseless: bool,
        stage_mm: f64,
    ) -> PyResult<Self> {
        if !stage_mm.is_finite() {
            return Err(bad_msg(format!("stage_mm: {stage_mm}, expected a finite height in mm")));
        }
        let opts = sim_options(py, options, noiseless)?;
        let rig = py
            .detach(|| match scene {
                "demo" => lumetric_sim::scenes::demo_rig_with(opts).map_err(|e| e.to_string()),
                "small_demo" => lumetric_sim::scenes::small_demo_rig_with(opts).map_err(|e| e.to_string()),
                "corner" => lumetric_sim::scenes::corner_rig(opts).map_err(|e| e.to_string()),
                "telecentric" => {
                    let mut r = lumetric_sim::scenes::telecentric_rig().map_err(|e| e.to_string())?;
                    r.set_options(opts).map_err(|e| e.to_string())?;
                    Ok(r)
                }
                "qc_reference" => lumetric_sim::scenes::qc_rig(QcPart::Reference { stage_mm }, opts).map_err(|e| e.to_string()),
                "qc_step" => lumetric_sim::scenes::qc_rig(QcPart::SEED, opts).map_err(|e| e.to_string()),
                other => Err(format!(
                    "scene: '{other}', expected 'demo', 'small_demo', 'corner', 'telecentric', 'qc_reference' or 'qc_step'"
                )),
            })
            .map_err(bad_msg)?;
        Ok(Self { rig })
    }

    /// Projector (W, H), px.
    #[getter]
    fn projector_size(&self) -> (u32, u32) {
        self.rig.projector_size()
    }
    /// Camera (W, H), px.
    #[getter]
    fn camera_size(&self) -> (u32, u32) {
        self.rig.camera_size()
    }
    /// The rig's exact calibration (what a perfect calibration would find).
    #[getter]
    fn rig(&self) -> PyRig {
        let rig = Rig {
            camera: *self.rig.camera(),
            projector: *self.rig.projector(),
            projector_from_camera: self.rig.projector_from_camera(),
        };
        PyRig { rig, units: LengthUnit::Mm }
    }
    /// Captures one projector image `pattern` (H, W) uint8 of the projector's size: a frame
    /// (H, W) uint8 (uint16 when bit_depth > 8).
    fn capture<'py>(&mut self, py: Python<'py>, pattern: PyReadonlyArray2<'py, u8>) -> PyResult<Bound<'py, PyAny>> {
        let a = pattern.as_array();
        let (h, w) = a.dim();
        let img = lumetric::Image::from_fn(w, h, |x, y| a[[y, x]]);
        let rig = &mut self.rig;
        let f = py.detach(|| rig.capture(&img)).map_err(bad)?;
        frame_np(py, &f)
    }
    /// Captures every pattern of the code `manifest` describes, in its frame order:
    /// (N, H, W) uint8 (uint16 when bit_depth > 8), ready for `lumetric.decode(frames, manifest)`.
    fn capture_manifest<'py>(&mut self, py: Python<'py>, manifest: &Bound<'py, PyAny>) -> PyResult<Bound<'py, PyAny>> {
        let patterns = manifest_patterns(py, manifest, self.rig.projector_size())?;
        let rig = &mut self.rig;
        let frames = py.detach(|| lumetric::hw::scan(rig, &patterns)).map_err(bad)?;
        crate::frames::to_array(py, &frames)
    }
    /// Exact answers per camera pixel: proj_x, proj_y (projector px, NaN where not lit),
    /// depth (mm, NaN: no hit), points and normals (H, W, 3), lit (bool), shading, albedo.
    #[getter]
    fn ground_truth<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        truth_dict(py, self.rig.ground_truth())
    }
}

/// A simulator's ground truth as the dict `VirtualRig.ground_truth` returns.
pub fn truth_dict<'py>(py: Python<'py>, t: &lumetric_sim::GroundTruth) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("proj_x", image_to_np(py, &t.proj_x)?)?;
    d.set_item("proj_y", image_to_np(py, &t.proj_y)?)?;
    d.set_item("depth", image_to_np(py, &t.depth)?)?;
    d.set_item("lit", image_to_np(py, &t.lit)?)?;
    d.set_item("shading", image_to_np(py, &t.shading)?)?;
    d.set_item("albedo", image_to_np(py, &t.albedo)?)?;
    d.set_item("surface", image_to_np(py, &t.surface)?)?;
    for (name, m) in [("points", &t.points), ("normals", &t.normals)] {
        let (w, h) = m.size();
        let flat: Vec<f32> = m.as_slice().iter().flatten().copied().collect();
        d.set_item(name, PyArray1::from_vec(py, flat).reshape([h, w, 3])?)?;
    }
    Ok(d)
}

/// The capture.toml text of lumetric's Gray code (white, black, then every column and row
/// bit with its inverse) for a projector of `projector_size` (W, H) px.
#[pyfunction]
#[pyo3(signature = (projector_size, *, columns=true, rows=true))]
pub fn gray_manifest(projector_size: (u32, u32), columns: bool, rows: bool) -> PyResult<String> {
    let c = GrayCode::with_axes(projector_size.0, projector_size.1, columns, rows).map_err(bad)?;
    Ok(Manifest::for_gray(&c, &c.frames(), false).to_toml_string())
}

/// The capture.toml text of N-step phase shifting with temporal unwrapping: `steps` per
/// frequency, fringe counts `ladder` (e.g. [1, 4, 16]) across the projector, along "x" or "y".
#[pyfunction]
#[pyo3(signature = (projector_size, *, steps=4, ladder=vec![1, 4, 16], axis="x"))]
pub fn phase_manifest(projector_size: (u32, u32), steps: u32, ladder: Vec<u32>, axis: &str) -> PyResult<String> {
    let axis = match axis {
        "x" => Axis::X,
        "y" => Axis::Y,
        other => return Err(bad_msg(format!("axis: '{other}', expected 'x' or 'y'"))),
    };
    let c = PhaseCode::new(projector_size.0, projector_size.1, axis, steps, ladder).map_err(bad)?;
    Ok(Manifest::for_phase(&c, false).to_toml_string())
}

/// The simulator's print of a calibration board.
pub fn board_spec(b: &lumetric::calib::procam::Board) -> lumetric_sim::board::BoardSpec {
    use lumetric_sim::board::BoardSpec;
    match &b.charuco {
        Some(c) => BoardSpec::charuco(c.squares, c.square_mm, c.marker_mm, c.dictionary),
        None => BoardSpec { inner: b.inner, square_mm: b.square_mm, ..BoardSpec::default() },
    }
}

/// Simulation options for board images: `options` as for `VirtualRig`, ambient light 1 unless given.
pub fn board_light(py: Python<'_>, options: Option<&Bound<'_, PyDict>>) -> PyResult<SimOptions> {
    let mut base = sim_options(py, options, false)?;
    if options.is_none_or(|o| !o.contains("ambient").unwrap_or(false)) {
        base.ambient = 1.0;
    }
    Ok(base)
}

/// Renders `n` camera-only views of `board` (a `Board`) for a camera of matrix `K` (3×3 px),
/// distortion `dist` (k1, k2, p1, p2[, k3]) and `camera_size` (W, H) px: the board under
/// uniform light at poses reaching the image's corners and edges, most running off the
/// image (as `calibrate camera`'s ChArUco test renders them; reproducible for `seed`;
/// `options` as for `VirtualRig`, ambient light 1 unless given; view i's noise is seeded
/// 40 + i). Returns a dict: "images" (n, H, W) uint8, "corners" (n, cols·rows, 2) float64
/// true inner corners px (row-major labels, NaN behind the camera), "R" (n, 3, 3) and
/// "t" (n, 3) mm camera_from_board.
#[pyfunction]
#[pyo3(signature = (board, K, dist, camera_size, n, *, seed=11, options=None))]
#[allow(non_snake_case, clippy::too_many_arguments)]
pub fn render_board_views<'py>(
    py: Python<'py>,
    board: PyRef<'py, crate::calib::PyBoard>,
    K: numpy::PyReadonlyArray2<'py, f64>,
    dist: Option<&Bound<'py, PyAny>>,
    camera_size: (u32, u32),
    n: usize,
    seed: u64,
    options: Option<&Bound<'py, PyDict>>,
) -> PyResult<Bound<'py, PyDict>> {
    use lumetric_sim::board::{camera_truth_corners, coverage_poses, render_camera_view};
    lumetric::limits::check_count("n", n, lumetric::limits::Limit::Views).map_err(bad)?;
    let camera = crate::geom::device("camera", &K, dist, camera_size)?;
    let spec = board_spec(&board.board);
    let base = board_light(py, options)?;
    let (poses, frames) = py
        .detach(|| -> Result<_, String> {
            // A wide notional projector at the camera only steers the pose choice (lit boards).
            let projector = lumetric::geom::camera::CameraModel::pinhole(1600, 1280, 900.0);
            let identity = lumetric::geom::camera::Pose::identity();
            let poses = coverage_poses(&spec, &camera, &projector, &identity, n, seed);
            let frames: Vec<Frame> = poses
                .iter()
                .enumerate()
                .map(|(i, p)| {
                    let o = SimOptions { seed: 40 + i as u64, ..base.clone() };
                    render_camera_view(&spec, &camera, p, &o).map_err(|e| e.to_string())
                })
                .collect::<Result<_, _>>()?;
            Ok((poses, frames))
        })
        .map_err(bad_msg)?;
    if poses.len() < n {
        return Err(bad_msg(format!(
            "n: {n} views asked, {} fit: the board does not fit this camera's image at the poses tried",
            poses.len()
        )));
    }
    let stack = FrameStack::from_frames(frames, &[]).map_err(bad)?;
    let d = PyDict::new(py);
    d.set_item("images", crate::frames::to_array(py, &stack)?)?;
    let corners: Vec<Vec<[f64; 2]>> = poses.iter().map(|p| camera_truth_corners(&spec, &camera, p)).collect();
    d.set_item("corners", corners)?;
    let rs: Vec<Vec<Vec<f64>>> =
        poses.iter().map(|p| (0..3).map(|r| (0..3).map(|k| p.rotation[(r, k)]).collect()).collect()).collect();
    d.set_item("R", rs)?;
    d.set_item("t", poses.iter().map(|p| [p.translation.x, p.translation.y, p.translation.z]).collect::<Vec<_>>())?;
    Ok(d)
}
