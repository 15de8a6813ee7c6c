"""lumetric: images of coded light to trusted 3D measurements, with numpy arrays.

Lengths are millimetres (or the unit a rig file declares), grey levels are DN
(the camera's sample values), projector coordinates are projector pixels with
pixel centres at integers. Frames are ``(N, H, W)`` uint8/uint16 arrays; a
C-contiguous array is read in place (no copy).

Typical use::

    import lumetric
    cap = lumetric.load_capture("capture_0", layout="opencv-graycode",
                                projector_size=(1024, 768))
    corr = cap.decode()                      # or lumetric.decode(frames, manifest)
    rig = lumetric.Rig.load("calibration.yml")
    cloud, mesh = lumetric.reconstruct(corr, rig)
    cloud.write_ply("cloud.ply")

Every error is a :class:`LumetricError`: :class:`BadInputError` (input that
cannot be used), :class:`LimitError` (over the limits policy) or
:class:`NumericalError` (no convergence), with the CLI's one-line message.
"""

from ._lumetric import (  # noqa: F401
    Board,
    StereoRig,
    VirtualStereoRig,
    CoaxialMap,
    ProjectorGamma,
    VirtualHdr,
    calibrate_camera_images,
    render_board_views,
    reconstruct_stereo,
    calibrate_stereo,
    weight_map_step,
    apply_weights,
    detect_chessboard,
    fuse_exposures,
    linearising_lut,
    apply_lut,
    calibrate_rig,
    calibrate_camera,
    calibrate_sensitivity,
    step_height,
    sigma_phase_map,
    region_stats,
    rail_ranging_scene,
    height_from_phase,
    ElementalSet,
    BadInputError,
    Capture,
    Cloud,
    Correspondence,
    LimitError,
    LumetricError,
    Mesh,
    NumericalError,
    Phase,
    Rig,
    VirtualRig,
    __version__,
    decode,
    frames_info,
    gray_manifest,
    load_capture,
    patterns,
    phase_manifest,
    reconstruct,
    status_names,
    triangulate,
)

__all__ = [
    "Board",
    "StereoRig",
    "VirtualStereoRig",
    "CoaxialMap",
    "ProjectorGamma",
    "VirtualHdr",
    "calibrate_camera_images",
    "render_board_views",
    "reconstruct_stereo",
    "calibrate_stereo",
    "weight_map_step",
    "apply_weights",
    "detect_chessboard",
    "fuse_exposures",
    "linearising_lut",
    "apply_lut",
    "calibrate_rig",
    "calibrate_camera",
    "calibrate_sensitivity",
    "step_height",
    "sigma_phase_map",
    "region_stats",
    "rail_ranging_scene",
    "height_from_phase",
    "ElementalSet",
    "BadInputError",
    "Capture",
    "Cloud",
    "Correspondence",
    "LimitError",
    "LumetricError",
    "Mesh",
    "NumericalError",
    "Phase",
    "Rig",
    "VirtualRig",
    "__version__",
    "decode",
    "frames_info",
    "gray_manifest",
    "load_capture",
    "patterns",
    "phase_manifest",
    "reconstruct",
    "status_names",
    "triangulate",
]
