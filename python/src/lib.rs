//! `lumetric` for Python: the library's capabilities with numpy arrays in and out.
//!
//! Only wrapping lives here (no measurement logic of its own): frames are lent to the
//! decoders without a copy when the array allows it ([`frames`]), long work runs with the
//! GIL released, and errors become `lumetric.LumetricError` subclasses carrying the
//! library's one-line messages.

/// Every Rust allocation of the extension (each output map lent to numpy) comes from mimalloc,
/// which keeps freed pages for the next call: glibc unmapped a decode's outputs after each call
/// and the kernel zeroed them again on the next (about half of a kamino410 decode's CPU).
#[global_allocator]
static ALLOCATOR: mimalloc::MiMalloc = mimalloc::MiMalloc;

mod calib;
mod decode;
mod errors;
mod frames;
mod geom;
mod integral;
mod metrology;
mod photometry;
mod sim;
mod stereo;
mod weightmap;

use pyo3::prelude::*;

/// The native module; `lumetric/__init__.py` re-exports it.
#[pymodule]
fn _lumetric(m: &Bound<'_, PyModule>) -> PyResult<()> {
    let py = m.py();
    m.add("LumetricError", py.get_type::<errors::LumetricError>())?;
    m.add("BadInputError", py.get_type::<errors::BadInputError>())?;
    m.add("LimitError", py.get_type::<errors::LimitError>())?;
    m.add("NumericalError", py.get_type::<errors::NumericalError>())?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    m.add_class::<decode::Capture>()?;
    m.add_class::<decode::PyCorrespondence>()?;
    m.add_class::<decode::Phase>()?;
    m.add_class::<geom::PyRig>()?;
    m.add_class::<geom::Cloud>()?;
    m.add_class::<geom::PyMesh>()?;
    m.add_class::<sim::PyVirtualRig>()?;
    m.add_class::<integral::PySet>()?;
    m.add_class::<stereo::PyStereoRig>()?;
    m.add_class::<stereo::PyVirtualStereoRig>()?;
    m.add_class::<calib::PyBoard>()?;
    m.add_function(wrap_pyfunction!(decode::load_capture, m)?)?;
    m.add_function(wrap_pyfunction!(decode::decode, m)?)?;
    m.add_function(wrap_pyfunction!(decode::frames_info, m)?)?;
    m.add_function(wrap_pyfunction!(decode::patterns, m)?)?;
    m.add_function(wrap_pyfunction!(decode::status_names, m)?)?;
    m.add_function(wrap_pyfunction!(geom::triangulate, m)?)?;
    m.add_function(wrap_pyfunction!(geom::reconstruct, m)?)?;
    m.add_function(wrap_pyfunction!(sim::gray_manifest, m)?)?;
    m.add_function(wrap_pyfunction!(sim::phase_manifest, m)?)?;
    m.add_function(wrap_pyfunction!(metrology::height_from_phase, m)?)?;
    m.add_function(wrap_pyfunction!(metrology::sigma_phase_map, m)?)?;
    m.add_function(wrap_pyfunction!(metrology::region_stats, m)?)?;
    m.add_function(wrap_pyfunction!(metrology::step_height, m)?)?;
    m.add_function(wrap_pyfunction!(metrology::calibrate_sensitivity, m)?)?;
    m.add_function(wrap_pyfunction!(integral::rail_ranging_scene, m)?)?;
    m.add_function(wrap_pyfunction!(calib::detect_chessboard, m)?)?;
    m.add_function(wrap_pyfunction!(calib::calibrate_camera, m)?)?;
    m.add_function(wrap_pyfunction!(calib::calibrate_rig, m)?)?;
    m.add_function(wrap_pyfunction!(calib::calibrate_camera_images, m)?)?;
    m.add_function(wrap_pyfunction!(sim::render_board_views, m)?)?;
    m.add_function(wrap_pyfunction!(stereo::reconstruct_stereo, m)?)?;
    m.add_function(wrap_pyfunction!(stereo::calibrate_stereo, m)?)?;
    photometry::register(m)?;
    weightmap::register(m)?;
    Ok(())
}
