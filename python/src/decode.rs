//! Captures and decoding: a folder or an `(N, H, W)` array with its manifest → a
//! [`Correspondence`] (projector x/y, status, quality, texture; phase maps for phase codes).

use std::path::PathBuf;

use lumetric::capture::configure::{
    configured_codec, coordinate_sigma, decode_configured, ConfigureError, Threshold, ThresholdOverrides,
};
use lumetric::capture::load::{load_capture_with, Bracket};
use lumetric::capture::manifest::{Layout, Manifest};
use lumetric::codec::phase::PhaseMaps;
use lumetric::codec::{AnyCodec, Codec, Correspondence, FrameKind, Status};
use lumetric::frames::{FrameStack, FramesRef};
use lumetric::io::ColorPolicy;
use numpy::{PyArray1, PyArrayMethods};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList};

use crate::errors::{bad, bad_msg};
use crate::frames::{self, Frames};

/// An image as a `(H, W)` numpy array (one copy out of the library's buffer).
pub fn image_to_np<'py, T: numpy::Element + Clone>(
    py: Python<'py>,
    img: &lumetric::Image<T>,
) -> PyResult<Bound<'py, PyAny>> {
    let (w, h) = img.size();
    Ok(PyArray1::from_vec(py, img.as_slice().to_vec()).reshape([h, w])?.into_any())
}

/// Decoding thresholds given by the caller, checked and spelled as the keywords are.
fn overrides(
    shadow_dn: Option<f32>,
    contrast_dn: Option<f32>,
    global_ratio: Option<f32>,
    min_modulation_dn: Option<f32>,
) -> PyResult<ThresholdOverrides> {
    let t = ThresholdOverrides { shadow_dn, contrast_dn, global_ratio, min_modulation_dn };
    t.check().map_err(|(which, why)| bad_msg(format!("{}: {why}", keyword(which))))?;
    Ok(t)
}

/// The Python keyword of a threshold.
fn keyword(t: Threshold) -> &'static str {
    match t {
        Threshold::Shadow => "shadow_dn",
        Threshold::Contrast => "contrast_dn",
        Threshold::GlobalRatio => "global_ratio",
        Threshold::MinModulation => "min_modulation_dn",
    }
}

/// The manifest's codec with the caller's thresholds, as `lumetric decode` configures it
/// (the library's [`configured_codec`]).
fn configured(manifest: &Manifest, t: &ThresholdOverrides, bracket: Option<&Bracket>) -> PyResult<AnyCodec> {
    configured_codec(manifest, t, bracket).map_err(|e| match e {
        ConfigureError::NotApplicable { threshold, .. } => bad_msg(format!("{}: {e}", keyword(threshold))),
        ConfigureError::Manifest(m) => bad(m),
    })
}

/// Decodes `frames` of `kinds` with `codec`; `what` names the input in errors.
fn run_decode(
    codec: &AnyCodec,
    frames: &FramesRef<'_>,
    kinds: &[FrameKind],
    bracket: Option<&Bracket>,
    what: &str,
) -> Result<(Correspondence, Option<PhaseMaps>), String> {
    let d = decode_configured(codec, frames, kinds, bracket).map_err(|e| format!("{what}: {e}"))?;
    Ok((d.corr, d.phase))
}

/// A layout name as `lumetric decode --layout` spells it.
pub fn parse_layout(layout: Option<&str>, projector_size: Option<(u32, u32)>) -> PyResult<Option<Layout>> {
    match layout {
        None => Ok(None),
        Some("opencv-graycode") => {
            let (width, height) = projector_size.ok_or_else(|| {
                bad_msg("layout='opencv-graycode' needs projector_size=(W, H), the size of the projected patterns in px (e.g. (1024, 768))")
            })?;
            Ok(Some(Layout::OpenCvGrayCode { width, height }))
        }
        Some("slmaster-sinus-cgc") => Ok(Some(Layout::SlmasterSinusCgc)),
        Some(other) => Err(bad_msg(format!("layout: '{other}', expected 'opencv-graycode' or 'slmaster-sinus-cgc'"))),
    }
}

/// The last manifest text parsed and its manifest: a loop of `decode(frames, text)` calls
/// parses the text once (parsing a 42-frame capture.toml costs about 0.16 ms, ~1 % of
/// decoding its frames), as a Rust caller parses it once and keeps the manifest.
static LAST_MANIFEST: std::sync::Mutex<Option<(String, Manifest)>> = std::sync::Mutex::new(None);

/// A manifest given as TOML text or as a dict (the same keys as capture.toml).
pub fn parse_manifest(py: Python<'_>, manifest: &Bound<'_, PyAny>) -> PyResult<Manifest> {
    if let Ok(text) = manifest.cast::<pyo3::types::PyString>() {
        let text = text.to_cow()?;
        let text: &str = &text;
        // A poisoned lock only means another call panicked mid-way: the cache is then ignored.
        if let Ok(last) = LAST_MANIFEST.lock() {
            if let Some((_, m)) = last.as_ref().filter(|(t, _)| t == text) {
                return Ok(m.clone());
            }
        }
        let m = Manifest::parse(text, "manifest").map_err(bad)?;
        if let Ok(mut last) = LAST_MANIFEST.lock() {
            *last = Some((text.to_owned(), m.clone()));
        }
        return Ok(m);
    }
    if manifest.cast::<PyDict>().is_ok() {
        let json = py.import("json")?.call_method1("dumps", (manifest,))?.extract::<String>()?;
        let m: Manifest = serde_json::from_str(&json).map_err(|e| bad_msg(format!("manifest: {e}")))?;
        m.validate().map_err(|e| bad_msg(format!("manifest: {e}")))?;
        return Ok(m);
    }
    Err(bad_msg("manifest: expected capture.toml text (str) or a dict of its keys"))
}

/// Phase maps of a phase capture (radians and grey levels).
#[pyclass(module = "lumetric", frozen)]
pub struct Phase {
    maps: PhaseMaps,
}

#[pymethods]
impl Phase {
    /// Unwrapped phase, rad, (H, W) float32; NaN where not decoded.
    #[getter]
    fn unwrapped<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        image_to_np(py, &self.maps.unwrapped)
    }
    /// Wrapped phase per fringe frequency, rad in [-π, π), list of (H, W) float32.
    #[getter]
    fn wrapped<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyList>> {
        let v: PyResult<Vec<_>> = self.maps.wrapped.iter().map(|m| image_to_np(py, m)).collect();
        PyList::new(py, v?)
    }
    /// Fringe modulation B per frequency, grey levels (DN), list of (H, W) float32.
    #[getter]
    fn modulation<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyList>> {
        let v: PyResult<Vec<_>> = self.maps.modulation.iter().map(|m| image_to_np(py, m)).collect();
        PyList::new(py, v?)
    }
    /// Offset A (mean level), DN, (H, W) float32.
    #[getter]
    fn offset<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        image_to_np(py, &self.maps.offset)
    }
    /// Unwrapping residual, rad, (H, W) float32.
    #[getter]
    fn unwrap_residual<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        image_to_np(py, &self.maps.unwrap_residual)
    }
}

/// Camera pixel → projector coordinates: what every codec decodes to.
#[pyclass(module = "lumetric", name = "Correspondence", frozen)]
pub struct PyCorrespondence {
    pub corr: Correspondence,
    pub phase: Option<Py<Phase>>,
    pub codec: String,
    /// σ of proj_x from the camera noise (phase codes), projector px.
    pub sigma: Option<lumetric::Image<f32>>,
}

#[pymethods]
impl PyCorrespondence {
    /// Builds a correspondence from maps (e.g. your own decoder's): `status` (H, W) uint8
    /// codes (0 = valid), `proj_x` / `proj_y` (H, W) float32 projector px (NaN where invalid),
    /// `quality` and `texture` (H, W) float32 (zeros when omitted), projector (W, H) px.
    #[new]
    #[pyo3(signature = (status, projector_size, proj_x=None, proj_y=None, quality=None, texture=None))]
    fn new(
        status: numpy::PyReadonlyArray2<'_, u8>,
        projector_size: (u32, u32),
        proj_x: Option<numpy::PyReadonlyArray2<'_, f32>>,
        proj_y: Option<numpy::PyReadonlyArray2<'_, f32>>,
        quality: Option<numpy::PyReadonlyArray2<'_, f32>>,
        texture: Option<numpy::PyReadonlyArray2<'_, f32>>,
    ) -> PyResult<Self> {
        let s = status.as_array();
        let (h, w) = s.dim();
        if let Some(bad) = s.iter().find(|&&c| Status::from_code(c).is_none()) {
            return Err(bad_msg(format!("status: code {bad} is not a lumetric status (0..=6)")));
        }
        let status = lumetric::Image::from_fn(w, h, |x, y| s[[y, x]]);
        let map = |name: &str, a: Option<numpy::PyReadonlyArray2<'_, f32>>| -> PyResult<Option<lumetric::Image<f32>>> {
            let Some(a) = a else { return Ok(None) };
            let a = a.as_array();
            if a.dim() != (h, w) {
                return Err(bad_msg(format!("{name}: shape {:?}, expected {:?} like status", a.dim(), (h, w))));
            }
            Ok(Some(lumetric::Image::from_fn(w, h, |x, y| a[[y, x]])))
        };
        let proj_x = map("proj_x", proj_x)?;
        let proj_y = map("proj_y", proj_y)?;
        if proj_x.is_none() && proj_y.is_none() {
            return Err(bad_msg("proj_x, proj_y: give at least one projector coordinate map"));
        }
        let quality = map("quality", quality)?.unwrap_or_else(|| lumetric::Image::new(w, h, 0.0));
        let texture = map("texture", texture)?.unwrap_or_else(|| lumetric::Image::new(w, h, 0.0));
        let corr = Correspondence { proj_x, proj_y, status, quality, texture, projector_size };
        Ok(Self { corr, phase: None, codec: "user".into(), sigma: None })
    }

    /// Projector column per camera pixel, projector px, (H, W) float32, NaN where invalid; None when columns were not coded.
    #[getter]
    fn proj_x<'py>(&self, py: Python<'py>) -> PyResult<Option<Bound<'py, PyAny>>> {
        self.corr.proj_x.as_ref().map(|m| image_to_np(py, m)).transpose()
    }
    /// Projector row per camera pixel, projector px, (H, W) float32, NaN where invalid; None when rows were not coded.
    #[getter]
    fn proj_y<'py>(&self, py: Python<'py>) -> PyResult<Option<Bound<'py, PyAny>>> {
        self.corr.proj_y.as_ref().map(|m| image_to_np(py, m)).transpose()
    }
    /// Status code per pixel, (H, W) uint8; names in `status_names` (0 = valid).
    #[getter]
    fn status<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        image_to_np(py, &self.corr.status)
    }
    /// Decoding quality per pixel, (H, W) float32 (Gray: the smallest |positive − inverse|, DN).
    #[getter]
    fn quality<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        image_to_np(py, &self.corr.quality)
    }
    /// White − black per pixel, DN, (H, W) float32: the scene's texture under projector light.
    #[getter]
    fn texture<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        image_to_np(py, &self.corr.texture)
    }
    /// Standard uncertainty of proj_x from the camera noise, projector px, (H, W) float32
    /// (NaN where not decoded), as `lumetric decode` writes proj_x_sigma.tiff: phase codes
    /// along x from unbracketed frames, with the manifest's `[camera] read_noise_dn` and
    /// `gain_e_per_dn` (else the threshold noise_dn as read noise). None for other codes
    /// (an integer code's σ is 1/√12 column, which `reconstruct` applies).
    #[getter]
    fn proj_x_sigma<'py>(&self, py: Python<'py>) -> PyResult<Option<Bound<'py, PyAny>>> {
        self.sigma.as_ref().map(|m| image_to_np(py, m)).transpose()
    }
    /// Phase maps of a phase capture, else None.
    #[getter]
    fn phase(&self, py: Python<'_>) -> Option<Py<Phase>> {
        self.phase.as_ref().map(|p| p.clone_ref(py))
    }
    /// Projector (width, height), px.
    #[getter]
    fn projector_size(&self) -> (u32, u32) {
        self.corr.projector_size
    }
    /// Camera (width, height), px.
    #[getter]
    fn camera_size(&self) -> (usize, usize) {
        self.corr.size()
    }
    /// The codec that decoded it (e.g. "gray").
    #[getter]
    fn codec(&self) -> &str {
        &self.codec
    }
    /// Number of valid pixels.
    #[getter]
    fn valid_count(&self) -> usize {
        self.corr.valid_count()
    }
    /// Pixels per status name.
    #[getter]
    fn status_counts<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let d = PyDict::new(py);
        let c = self.corr.status_counts();
        for s in Status::ALL {
            d.set_item(s.name(), c[s as usize])?;
        }
        Ok(d)
    }
    fn __repr__(&self) -> String {
        let (w, h) = self.corr.size();
        format!(
            "Correspondence({} {w}x{h}, {} valid pixels, projector {}x{})",
            self.codec,
            self.corr.valid_count(),
            self.corr.projector_size.0,
            self.corr.projector_size.1
        )
    }
}

/// Status names by code: {0: "valid", 1: "shadow", …}.
#[pyfunction]
pub fn status_names(py: Python<'_>) -> PyResult<Bound<'_, PyDict>> {
    let d = PyDict::new(py);
    for s in Status::ALL {
        d.set_item(s as u8, s.name())?;
    }
    Ok(d)
}

/// The decode as Python holds it, with the σ of its column (`lumetric decode`'s rule).
fn wrap(
    py: Python<'_>,
    corr: Correspondence,
    phase: Option<PhaseMaps>,
    codec: &AnyCodec,
    manifest: &Manifest,
    bracketed: bool,
) -> PyResult<PyCorrespondence> {
    let sigma = coordinate_sigma(codec, phase.as_ref(), manifest, bracketed).map(|(m, _, _)| m);
    let phase = phase.map(|maps| Py::new(py, Phase { maps })).transpose()?;
    Ok(PyCorrespondence { corr, phase, codec: codec.name().to_string(), sigma })
}

/// A capture read from a folder: frames, manifest, frame kinds and files.
#[pyclass(module = "lumetric", frozen)]
pub struct Capture {
    cap: lumetric::capture::load::Capture,
}

#[pymethods]
impl Capture {
    /// The frames, (N, H, W) uint8 or uint16 (one copy, made on each access).
    #[getter]
    fn frames<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        frames::to_array(py, &self.cap.frames)
    }
    /// The manifest as capture.toml text (the layout's, for a folder read with a layout).
    #[getter]
    fn manifest(&self) -> String {
        self.cap.manifest.to_toml_string()
    }
    /// What each frame is, e.g. "gray x bit 9".
    #[getter]
    fn kinds(&self) -> Vec<String> {
        self.cap.kinds.iter().map(FrameKind::describe).collect()
    }
    /// The frame files, in capture order.
    #[getter]
    fn files(&self) -> Vec<PathBuf> {
        self.cap.files.clone()
    }
    /// The white frame's colour, (H, W, 3) uint8, for a colour capture; else None.
    #[getter]
    fn colour<'py>(&self, py: Python<'py>) -> PyResult<Option<Bound<'py, PyAny>>> {
        let Some(rgb) = &self.cap.colour else { return Ok(None) };
        let (w, h) = rgb.size();
        let flat: Vec<u8> = rgb.as_slice().iter().flatten().copied().collect();
        Ok(Some(PyArray1::from_vec(py, flat).reshape([h, w, 3])?.into_any()))
    }
    /// Decodes as `lumetric decode` does (the same maps, pixel for pixel); thresholds in grey
    /// levels (DN), None = the manifest's or the defaults (shadow 40, contrast 5, modulation 5).
    #[pyo3(signature = (*, shadow_dn=None, contrast_dn=None, global_ratio=None, min_modulation_dn=None))]
    fn decode(
        &self,
        py: Python<'_>,
        shadow_dn: Option<f32>,
        contrast_dn: Option<f32>,
        global_ratio: Option<f32>,
        min_modulation_dn: Option<f32>,
    ) -> PyResult<PyCorrespondence> {
        let t = overrides(shadow_dn, contrast_dn, global_ratio, min_modulation_dn)?;
        let codec = configured(&self.cap.manifest, &t, self.cap.bracket.as_ref())?;
        let what = self.cap.dir.display().to_string();
        let cap = &self.cap;
        let (corr, phase) = py
            .detach(|| run_decode(&codec, &cap.frames.view(), &cap.kinds, cap.bracket.as_ref(), &what))
            .map_err(bad_msg)?;
        wrap(py, corr, phase, &codec, &cap.manifest, cap.bracket.is_some())
    }
    /// Direct/global separation and the robust classified decode, as `lumetric decode
    /// --separate` (Gray captures): a dict with `direct`, `global`, `black` (H, W) float32
    /// grey levels (DN) under full white, `rule` (H, W) uint8 codes of the rule deciding each
    /// pixel (`rule_names`, `rule_counts`), `from_separation_frames` (else the finest Gray
    /// bits) and the classified `correspondence`. `noise_dn`: σ of one sample, DN (default
    /// 1.5); `black_level`: the projector's black, a fraction of its white in [0, 1)
    /// (default 0); `global_ratio`: largest L_g/L_d before a pixel is "global" (default 4).
    #[pyo3(signature = (*, noise_dn=None, black_level=None, global_ratio=None))]
    fn decode_classified<'py>(
        &self,
        py: Python<'py>,
        noise_dn: Option<f32>,
        black_level: Option<f32>,
        global_ratio: Option<f32>,
    ) -> PyResult<Bound<'py, PyDict>> {
        crate::photometry::classified(py, &self.cap, noise_dn, black_level, global_ratio)
    }
    fn __repr__(&self) -> String {
        let (w, h) = self.cap.frames.size();
        format!("Capture({}, {} frames of {w}x{h})", self.cap.dir.display(), self.cap.frames.len())
    }
}

/// Reads a capture folder (capture.toml beside the frames, or a `layout`: "opencv-graycode"
/// with `projector_size=(W, H)` px, or "slmaster-sinus-cgc"). Colour frames become grey.
#[pyfunction]
#[pyo3(signature = (path, *, layout=None, projector_size=None, allow_outside_paths=false))]
pub fn load_capture(
    py: Python<'_>,
    path: PathBuf,
    layout: Option<&str>,
    projector_size: Option<(u32, u32)>,
    allow_outside_paths: bool,
) -> PyResult<Capture> {
    let layout = parse_layout(layout, projector_size)?;
    let cap = py.detach(|| load_capture_with(&path, layout, ColorPolicy::ToGrey, allow_outside_paths)).map_err(bad)?;
    Ok(Capture { cap })
}

/// Decodes in-memory frames: `frames` (N, H, W) uint8/uint16 (borrowed, not copied, when
/// C-contiguous), described by `manifest` (capture.toml text or a dict of its keys) or by a
/// `layout` (as in `load_capture`). Thresholds in grey levels (DN).
#[pyfunction]
#[pyo3(signature = (frames, manifest=None, *, layout=None, projector_size=None, shadow_dn=None, contrast_dn=None, global_ratio=None, min_modulation_dn=None))]
#[allow(clippy::too_many_arguments)]
pub fn decode(
    py: Python<'_>,
    frames: &Bound<'_, PyAny>,
    manifest: Option<&Bound<'_, PyAny>>,
    layout: Option<&str>,
    projector_size: Option<(u32, u32)>,
    shadow_dn: Option<f32>,
    contrast_dn: Option<f32>,
    global_ratio: Option<f32>,
    min_modulation_dn: Option<f32>,
) -> PyResult<PyCorrespondence> {
    let t = overrides(shadow_dn, contrast_dn, global_ratio, min_modulation_dn)?;
    let f: Frames = frames::from_array(frames)?;
    let manifest = match (manifest, parse_layout(layout, projector_size)?) {
        (Some(m), None) => parse_manifest(py, m)?,
        (None, Some(l)) => {
            let names: Vec<String> = (0..f.len()).map(|i| format!("frame {i}")).collect();
            l.manifest(&names).map_err(|e| bad_msg(format!("frames: {e}")))?
        }
        (Some(_), Some(_)) => return Err(bad_msg("manifest, layout: give one, not both")),
        (None, None) => {
            return Err(bad_msg(
                "manifest: missing; give capture.toml text or a dict, or a layout such as layout='opencv-graycode'",
            ))
        }
    };
    let kinds = manifest.kinds().map_err(bad)?;
    let codec = configured(&manifest, &t, None)?;
    let view = f.view()?;
    let (corr, phase) = py.detach(|| run_decode(&codec, &view, &kinds, None, "frames")).map_err(bad_msg)?;
    drop(view);
    drop(f);
    wrap(py, corr, phase, &codec, &manifest, false)
}

/// How `decode` would hold `frames`: {"borrowed": bool, "data_ptr": address of frame 0's
/// first sample as the decoder reads it}. Equal to `frames.ctypes.data` when not copied.
#[pyfunction]
pub fn frames_info<'py>(py: Python<'py>, frames: &Bound<'py, PyAny>) -> PyResult<Bound<'py, PyDict>> {
    let f = frames::from_array(frames)?;
    let ptr = match f.view()? {
        FramesRef::U8(v) => v[0].as_slice().as_ptr() as usize,
        FramesRef::U16(v) => v[0].as_slice().as_ptr() as usize,
    };
    let d = PyDict::new(py);
    d.set_item("borrowed", f.borrowed())?;
    d.set_item("data_ptr", ptr)?;
    Ok(d)
}

/// The patterns of the codec a manifest describes, (N, H, W) uint8, in the manifest's frame order.
#[pyfunction]
pub fn patterns<'py>(py: Python<'py>, manifest: &Bound<'py, PyAny>) -> PyResult<Bound<'py, PyAny>> {
    let m = parse_manifest(py, manifest)?;
    let codec = m.codec().map_err(bad)?;
    let kinds = m.kinds().map_err(bad)?;
    let (pw, ph) = codec.projector_size();
    lumetric::limits::check_pixels("manifest: codec projector", u64::from(pw), u64::from(ph)).map_err(bad)?;
    let imgs: Vec<_> = py.detach(|| kinds.iter().map(|k| codec.pattern(k)).collect());
    frames::to_array(py, &FrameStack::U8(imgs))
}
