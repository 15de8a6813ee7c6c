"""Type stubs of the native module (re-exported by `lumetric`). Units: mm (or the rig
file's unit), grey levels DN, projector px; arrays are numpy."""

from os import PathLike
from typing import Any, Dict, List, Optional, Sequence, Tuple, Union

import numpy as np
import numpy.typing as npt

_Path = Union[str, PathLike]
_Manifest = Union[str, Dict[str, Any]]
_Size = Tuple[int, int]

__version__: str

class LumetricError(Exception): ...
class BadInputError(LumetricError): ...
class LimitError(LumetricError): ...
class NumericalError(LumetricError): ...

class Phase:
    @property
    def unwrapped(self) -> npt.NDArray[np.float32]: ...
    @property
    def wrapped(self) -> List[npt.NDArray[np.float32]]: ...
    @property
    def modulation(self) -> List[npt.NDArray[np.float32]]: ...
    @property
    def offset(self) -> npt.NDArray[np.float32]: ...
    @property
    def unwrap_residual(self) -> npt.NDArray[np.float32]: ...

class Correspondence:
    def __init__(
        self,
        status: npt.NDArray[np.uint8],
        projector_size: _Size,
        proj_x: Optional[npt.NDArray[np.float32]] = None,
        proj_y: Optional[npt.NDArray[np.float32]] = None,
        quality: Optional[npt.NDArray[np.float32]] = None,
        texture: Optional[npt.NDArray[np.float32]] = None,
    ) -> None: ...
    @property
    def proj_x(self) -> Optional[npt.NDArray[np.float32]]: ...
    @property
    def proj_y(self) -> Optional[npt.NDArray[np.float32]]: ...
    @property
    def status(self) -> npt.NDArray[np.uint8]: ...
    @property
    def quality(self) -> npt.NDArray[np.float32]: ...
    @property
    def texture(self) -> npt.NDArray[np.float32]: ...
    @property
    def proj_x_sigma(self) -> Optional[npt.NDArray[np.float32]]:
        """σ of proj_x from the camera noise, projector px (phase codes along x), else None."""
    @property
    def phase(self) -> Optional[Phase]: ...
    @property
    def projector_size(self) -> _Size: ...
    @property
    def camera_size(self) -> _Size: ...
    @property
    def codec(self) -> str: ...
    @property
    def valid_count(self) -> int: ...
    @property
    def status_counts(self) -> Dict[str, int]: ...

class Capture:
    @property
    def frames(self) -> npt.NDArray[Any]: ...
    @property
    def manifest(self) -> str: ...
    @property
    def kinds(self) -> List[str]: ...
    @property
    def files(self) -> List[str]: ...
    @property
    def colour(self) -> Optional[npt.NDArray[np.uint8]]: ...
    def decode(
        self,
        *,
        shadow_dn: Optional[float] = None,
        contrast_dn: Optional[float] = None,
        global_ratio: Optional[float] = None,
        min_modulation_dn: Optional[float] = None,
    ) -> Correspondence: ...
    def decode_classified(
        self,
        *,
        noise_dn: Optional[float] = None,
        black_level: Optional[float] = None,
        global_ratio: Optional[float] = None,
    ) -> Dict[str, Any]:
        """Direct/global separation (`direct`, `global`, `black`: (H, W) float32 DN) and
        the robust classified decode (`rule` (H, W) uint8, `rule_names`, `rule_counts`,
        `correspondence`), as `lumetric decode --separate`."""

def load_capture(
    path: _Path, *, layout: Optional[str] = None, projector_size: Optional[_Size] = None,
    allow_outside_paths: bool = False,
) -> Capture: ...
def decode(
    frames: npt.NDArray[Any],
    manifest: Optional[_Manifest] = None,
    *,
    layout: Optional[str] = None,
    projector_size: Optional[_Size] = None,
    shadow_dn: Optional[float] = None,
    contrast_dn: Optional[float] = None,
    global_ratio: Optional[float] = None,
    min_modulation_dn: Optional[float] = None,
) -> Correspondence: ...
def frames_info(frames: npt.NDArray[Any]) -> Dict[str, Any]: ...
def patterns(manifest: _Manifest) -> npt.NDArray[np.uint8]: ...
def status_names() -> Dict[int, str]: ...
def gray_manifest(projector_size: _Size, *, columns: bool = True, rows: bool = True) -> str: ...
def phase_manifest(
    projector_size: _Size, *, steps: int = 4, ladder: Sequence[int] = (1, 4, 16), axis: str = "x"
) -> str: ...

class Rig:
    @staticmethod
    def load(
        paths: Union[_Path, Sequence[_Path]], *, projector_size: Optional[_Size] = None,
        camera_size: Optional[_Size] = None, keys: Optional[str] = None, units: Optional[str] = None,
    ) -> "Rig": ...
    @staticmethod
    def from_opencv(
        K: npt.ArrayLike, dist: Optional[npt.ArrayLike], K_proj: npt.ArrayLike, dist_proj: Optional[npt.ArrayLike],
        R: npt.ArrayLike, T: npt.ArrayLike, camera_size: _Size, projector_size: _Size,
    ) -> "Rig": ...
    def save(self, path: _Path) -> None: ...
    def to_toml(self) -> str: ...
    def to_opencv_yaml(self) -> str: ...
    @property
    def K(self) -> npt.NDArray[np.float64]: ...
    @property
    def K_proj(self) -> npt.NDArray[np.float64]: ...
    @property
    def dist(self) -> Tuple[float, float, float, float, float]: ...
    @property
    def dist_proj(self) -> Tuple[float, float, float, float, float]: ...
    @property
    def R(self) -> npt.NDArray[np.float64]: ...
    @property
    def T(self) -> Tuple[float, float, float]: ...
    @property
    def camera_size(self) -> _Size: ...
    @property
    def projector_size(self) -> _Size: ...
    @property
    def baseline(self) -> float: ...
    @property
    def units(self) -> str: ...

class Cloud:
    @property
    def points(self) -> npt.NDArray[np.float32]: ...
    @property
    def colours(self) -> Optional[npt.NDArray[np.uint8]]: ...
    @property
    def intensity(self) -> Optional[npt.NDArray[np.float32]]: ...
    @property
    def normals(self) -> Optional[npt.NDArray[np.float32]]: ...
    @property
    def sigma(self) -> Optional[npt.NDArray[np.float32]]: ...
    @property
    def quality(self) -> Optional[npt.NDArray[np.float32]]: ...
    @property
    def pixel(self) -> npt.NDArray[np.uint32]: ...
    @property
    def filled(self) -> Optional[npt.NDArray[np.bool_]]: ...
    def __len__(self) -> int: ...
    def write_ply(self, path: _Path, *, ascii: bool = False) -> None: ...
    def write_e57(self, path: _Path, *, metres_per_unit: float = 0.001) -> None: ...
    def write_las(self, path: _Path, *, metres_per_unit: float = 0.001, compressed: bool = False) -> None: ...

class Mesh:
    @property
    def vertices(self) -> npt.NDArray[np.float32]: ...
    @property
    def faces(self) -> npt.NDArray[np.uint32]: ...
    @property
    def normals(self) -> Optional[npt.NDArray[np.float32]]: ...
    @property
    def sigma(self) -> Optional[npt.NDArray[np.float32]]: ...
    def write_ply(self, path: _Path, *, ascii: bool = False) -> None: ...
    def write_obj(self, path: _Path) -> None: ...

def triangulate(
    corr: Correspondence, rig: Rig, *, method: str = "auto", max_ray_gap_mm: float = 1.0,
    z_range_mm: Tuple[float, float] = (0.0, float("inf")),
) -> Dict[str, npt.NDArray[np.float32]]: ...
def reconstruct(
    corr: Correspondence, rig: Rig, *, method: str = "auto", max_ray_gap_mm: float = 1.0,
    z_range_mm: Tuple[float, float] = (0.0, float("inf")), max_edge_ratio: float = 4.0,
    fill_holes_px: int = 64, colour: Optional[npt.NDArray[np.uint8]] = None,
) -> Tuple[Cloud, Mesh]: ...

class VirtualRig:
    def __init__(self, scene: str = "small_demo", *, options: Optional[Dict[str, Any]] = None,
                 noiseless: bool = False, stage_mm: float = 0.0) -> None: ...
    @property
    def projector_size(self) -> _Size: ...
    @property
    def camera_size(self) -> _Size: ...
    @property
    def rig(self) -> Rig: ...
    def capture(self, pattern: npt.NDArray[np.uint8]) -> npt.NDArray[Any]: ...
    def capture_manifest(self, manifest: _Manifest) -> npt.NDArray[Any]: ...
    @property
    def ground_truth(self) -> Dict[str, npt.NDArray[Any]]: ...

def height_from_phase(
    object_phase: npt.NDArray[np.float32], reference_phase: npt.NDArray[np.float32],
    mm_per_rad: Union[float, npt.NDArray[np.float32]], *, sigma_phase: Optional[npt.NDArray[np.float32]] = None,
) -> Dict[str, npt.NDArray[np.float32]]: ...
def sigma_phase_map(
    modulation: npt.NDArray[np.float32], steps: int, sigma_dn: float, *, quantisation_dn: float = 1.0,
    estimator: str = "exact",
) -> npt.NDArray[np.float32]: ...
def calibrate_sensitivity(phases: npt.NDArray[np.float32], heights_mm: Sequence[float]) -> Dict[str, Any]: ...
_Region = Union[Tuple[int, int], Tuple[int, int, int, int], Sequence[Tuple[float, float]]]
def region_stats(
    height_mm: npt.NDArray[np.float32], region: _Region, *, sigma_mm: Optional[npt.NDArray[np.float32]] = None,
    variance_factor: float = 1.0,
) -> Dict[str, Any]: ...
def step_height(
    height_mm: npt.NDArray[np.float32], a: _Region, b: _Region, *, sigma_mm: Optional[npt.NDArray[np.float32]] = None,
    k: float = 3.0, variance_factor: float = 1.0, nominal_mm: Optional[float] = None,
    tolerance_mm: Optional[float] = None,
) -> Dict[str, Any]: ...

class ElementalSet:
    def __init__(
        self, images: npt.NDArray[np.float32], positions_m: npt.NDArray[np.float64], focal_m: float,
        pixel_pitch_m: float, *, reference: int = 0, corrections_px: Optional[npt.NDArray[np.float64]] = None,
    ) -> None: ...
    def __len__(self) -> int: ...
    @property
    def reference(self) -> int: ...
    @property
    def images(self) -> npt.NDArray[np.float32]: ...
    def mlr_m(self, z_m: float) -> float: ...
    def reconstruct(self, z_m: float) -> Tuple[npt.NDArray[np.float32], npt.NDArray[np.uint16]]: ...
    def focal_stack(self, ranges_m: Sequence[float]) -> npt.NDArray[np.float32]: ...
    def range_search(
        self, template: Tuple[int, int, int, int], *, z_min_m: float = 10.0, z_max_m: float = 10000.0,
        trim_fraction: float = 0.0,
    ) -> Dict[str, Any]: ...
    def range_map(
        self, z_min_m: float, z_max_m: float, *, smooth_px: Optional[float] = None,
        h_fraction: Optional[float] = None, max_segments: Optional[int] = None,
        min_segment_px: Optional[int] = None, max_chip_px: Optional[int] = None,
    ) -> Dict[str, Any]:
        """Watershed segments of the reference image, each ranged: `range_m` (H, W) float32 m
        (NaN: rejected), `labels` (H, W) uint32, `segments` [{label, bbox, range_m,
        sigma_range_m, mlr_m, rejected}]."""
    def depth_map(
        self, near_m: float, far_m: float, *, candidates: int = 64,
        filter_radius_px: Optional[int] = None, median_radius_px: Optional[int] = None,
        best_views: Optional[int] = None,
    ) -> Dict[str, Any]:
        """Per-pixel depth: `range_m` (H, W) float32 m, `disparity_per_m` (H, W) float32 px
        per metre of baseline, `confidence` (H, W) float32 in 0..1."""

def rail_ranging_scene(
    *, views: int = 15, length_m: float = 9.0, supersample: int = 2, noiseless: bool = False
) -> Tuple[ElementalSet, Dict[str, Any]]: ...

def detect_chessboard(image: npt.NDArray[np.uint8], inner: Tuple[int, int]) -> npt.NDArray[np.float64]: ...
def calibrate_camera(
    object_points: Sequence[npt.NDArray[np.float64]], image_points: Sequence[npt.NDArray[np.float64]],
    image_size: _Size, *, fix_k3: bool = False,
) -> Dict[str, Any]: ...
def calibrate_rig(
    views: Sequence[Tuple[npt.NDArray[Any], Correspondence]], inner: Optional[Tuple[int, int]] = None,
    square_mm: Optional[float] = None, *, board: Optional["Board"] = None, fix_k3: bool = True,
    window_px: int = 20,
) -> Tuple[Rig, Dict[str, Any]]:
    """Camera + projector from board poses (`calibrate rig`): each view the white frame
    (H, W) uint8/uint16 and its decoded Gray code; the board as `board` (chessboard or
    ChArUco) or a chessboard's `inner` (cols, rows) and `square_mm` (mm). Report:
    `camera_rms_px`, `projector_rms_px`, `stereo_rms_px` (px), per-view RMS (px),
    `corners_per_view`, `projector_corners`."""

class Board:
    """A calibration board: a chessboard or a ChArUco board (OpenCV's layout since 4.6)."""
    @staticmethod
    def chessboard(inner: Tuple[int, int], square_mm: float, *, partial: Optional[int] = None) -> "Board":
        """`inner` (cols, rows) inner corners, squares of `square_mm` mm; `partial` = N
        accepts boards seen in part with at least N corners."""
    @staticmethod
    def charuco(
        squares: Tuple[int, int], square_mm: float, marker_mm: float, dictionary: str, *,
        min_corners: Optional[int] = None,
    ) -> "Board":
        """`squares` (cols, rows) squares (not inner corners) of `square_mm` mm, markers of
        `marker_mm` mm (border included, smaller than the square) from `dictionary`
        (e.g. "DICT_5X5_100"); seen in part with at least `min_corners` (default 6)."""
    @property
    def kind(self) -> str: ...
    @property
    def inner(self) -> Tuple[int, int]: ...
    @property
    def square_mm(self) -> float: ...
    def detect(self, image: npt.NDArray[Any]) -> Dict[str, npt.NDArray[Any]]:
        """The board in a grey (H, W) uint8/uint16 image: `corners` (N, 2) float64 px,
        `labels` (N, 2) int64 (col, row), `object_points` (N, 2) float64 mm."""

def calibrate_camera_images(
    images: Union[_Path, Sequence[npt.NDArray[Any]]], board: Board, *, fix_k3: bool = True
) -> Dict[str, Any]:
    """A camera from a folder of images or a list of grey arrays of `board` (`calibrate
    camera --board ...`): the dict of
    `calibrate_camera` (`K` px, `dist`, `rms_px`, `per_view_rms_px`, `R`/`t` mm,
    `std_errors`) plus `corners_per_view` and `views` (each view's detect() dict)."""

def render_board_views(
    board: Board, K: npt.NDArray[np.float64], dist: Optional[Sequence[float]], camera_size: _Size, n: int, *,
    seed: int = 11, options: Optional[Dict[str, Any]] = None,
) -> Dict[str, Any]:
    """`n` simulated camera-only views of `board` (K px, dist k1 k2 p1 p2 k3, size (W, H)):
    `images` (n, H, W) uint8, `corners` (n, cols*rows, 2) true corners px (NaN: behind
    the camera), `R` (n, 3, 3) and `t` (n, 3) mm camera_from_board."""

class StereoRig:
    """Two calibrated cameras (camera 1's frame is the world): p_cam2 = R @ p_cam1 + T,
    lengths in the rig's unit (mm unless the file says otherwise)."""
    @staticmethod
    def load(path: _Path) -> "StereoRig":
        """A two-camera rig TOML (as `calibrate stereo` writes rig2.toml)."""
    @staticmethod
    def from_opencv(
        K1: npt.NDArray[np.float64], dist1: Optional[Sequence[float]], K2: npt.NDArray[np.float64],
        dist2: Optional[Sequence[float]], R: npt.NDArray[np.float64], T: Sequence[float],
        camera1_size: _Size, camera2_size: _Size, *, units: str = "mm",
    ) -> "StereoRig":
        """From cv2.stereoCalibrate's matrices: K px, dist (k1, k2, p1, p2[, k3]), R 3x3 or
        Rodrigues, T (3,) in `units`, sizes (W, H) px."""
    def save(self, path: _Path) -> None: ...
    def to_toml(self) -> str: ...
    @property
    def K1(self) -> npt.NDArray[np.float64]: ...
    @property
    def K2(self) -> npt.NDArray[np.float64]: ...
    @property
    def dist1(self) -> Tuple[float, float, float, float, float]: ...
    @property
    def dist2(self) -> Tuple[float, float, float, float, float]: ...
    @property
    def R(self) -> npt.NDArray[np.float64]: ...
    @property
    def T(self) -> Tuple[float, float, float]:
        """Camera 1 -> camera 2 translation, rig units."""
    @property
    def camera1_size(self) -> _Size: ...
    @property
    def camera2_size(self) -> _Size: ...
    @property
    def baseline(self) -> float:
        """Distance between the camera centres, rig units."""
    @property
    def units(self) -> str: ...
    @property
    def projector_rig(self) -> Optional[Rig]: ...

def reconstruct_stereo(
    corr1: Correspondence, corr2: Correspondence, rig: StereoRig, *, max_ray_gap_mm: float = 1.0,
    z_range_mm: Tuple[float, float] = (0.0, float("inf")), max_edge_ratio: float = 4.0,
    fill_holes_px: int = 64, colour: Optional[npt.NDArray[np.uint8]] = None,
) -> Tuple[Cloud, Mesh, Dict[str, Any]]:
    """Two cameras under one projection (`reconstruct --camera2`): camera 1's pixels
    matched in camera 2 by projector code, triangulated ray with ray (rig units, camera 1's
    frame; no sigma). Maps: `depth` (H, W) float32, `camera2_u`/`camera2_v` (H, W) float32
    camera-2 px, `ray_gap` (H, W) float32 rig units; counts `matched_pixels`, `points`,
    `filled_points`; `ray_gap_rms` rig units."""

def calibrate_stereo(
    images1: Union[_Path, Sequence[npt.NDArray[Any]]],
    images2: Union[_Path, Sequence[Optional[npt.NDArray[Any]]]],
    board: "Board", *, fix_k3: bool = True,
) -> Tuple[StereoRig, Dict[str, Any]]:
    """Two cameras from board images (`calibrate stereo --camera1 A --camera2 B`): two
    folders paired by file stem, or two lists of grey (H, W) uint8/uint16 arrays
    (`images2[i]` None: camera 1 only); at least 3 poses seen by both. Returns the rig (mm)
    and report.json's figures: `camera1_rms_px`, `camera2_rms_px`, `stereo_rms_px` (px),
    per-view and separate RMS (px), `views`, `paired`, `corners_per_view_camera1/2`,
    `outlier_views`, `camera1`/`camera2` intrinsics (px), `camera2_from_camera1`
    (translation and baseline mm, rotation_deg), `fix_k3`."""

class VirtualStereoRig:
    """The demo scene seen by two cameras and one projector (mm, camera 1's frame)."""
    def __init__(self, scale: float = 0.25, *, options: Optional[Dict[str, Any]] = None,
                 noiseless: bool = False) -> None: ...
    @property
    def projector_size(self) -> _Size: ...
    @property
    def rig(self) -> StereoRig: ...
    def capture_manifest(self, manifest: _Manifest) -> Tuple[npt.NDArray[Any], npt.NDArray[Any]]:
        """(frames1, frames2), each (N, H, W) uint8 (uint16 when bit_depth > 8)."""
    @property
    def ground_truth(self) -> Dict[str, npt.NDArray[Any]]:
        """Camera 1's truth: depth mm, points mm, proj_x/proj_y projector px, lit, ..."""
    @property
    def ground_truth2(self) -> Dict[str, npt.NDArray[Any]]: ...
    def render_board_pairs(self, board: "Board", n: int, *, seed: int = 11,
                           options: Optional[Dict[str, Any]] = None) -> Dict[str, Any]:
        """`n` board poses seen by both cameras under uniform light: "images1", "images2"
        (n, H, W) uint8, "R" (n, 3, 3) and "t" (n, 3) mm camera1_from_board."""

class CoaxialMap:
    """The coaxial camera -> projector map of the HDR weight map."""
    @staticmethod
    def from_correspondence(corr: Correspondence) -> "CoaxialMap":
        """From a decoded Gray code with columns and rows (`hdr calibrate-coaxial CAPTURE`)."""
    @staticmethod
    def load(path: _Path) -> "CoaxialMap": ...
    def save(self, dir: _Path) -> None:
        """coaxial.json, coaxial_x.tiff, coaxial_y.tiff into `dir`."""
    @property
    def camera_size(self) -> _Size: ...
    @property
    def projector_size(self) -> _Size: ...
    @property
    def mapped_pixels(self) -> int: ...
    @property
    def addressed_pixels(self) -> int: ...
    @property
    def counts(self) -> npt.NDArray[np.uint32]:
        """Camera pixels per projector pixel, (PH, PW)."""
    @property
    def targets(self) -> Tuple[npt.NDArray[np.float32], npt.NDArray[np.float32]]:
        """Projector (x, y) px per camera pixel, (H, W) each, NaN where unmapped."""

class ProjectorGamma:
    """The projector's level -> linear energy map g (g(0) = 0, g(255) = 1)."""
    @staticmethod
    def power(gamma: float) -> "ProjectorGamma": ...
    @staticmethod
    def from_response(levels: Sequence[int], perceived_dn: Sequence[float]) -> "ProjectorGamma":
        """From projected levels (0..255) and the camera's mean grey level at each (DN)."""
    @staticmethod
    def from_table(table: Sequence[float]) -> "ProjectorGamma": ...
    @staticmethod
    def load(path: _Path) -> "ProjectorGamma": ...
    def save(self, path: _Path) -> None: ...
    @property
    def table(self) -> npt.NDArray[np.float64]:
        """g(0..=255), (256,) fractions of full energy."""

def weight_map_step(
    map: CoaxialMap, frames: Sequence[Tuple[npt.NDArray[Any], float]], *, saturation_dn: Optional[int] = None,
    previous: Optional[npt.NDArray[np.float32]] = None, iterations: int = 3, target_fraction: float = 0.5,
    blur_px: float = 1.0,
) -> Dict[str, Any]:
    """One step of the loop (`hdr weightmap --frame FILE:EXPOSURE`): frames of white through
    `previous` (PH, PW) with relative exposures; `saturation_dn` DN, `blur_px` projector px.
    Returns `weights` (PH, PW) float32 in 0..1, `converged`, `capture` (iteration, frames,
    over_exposed px, weight_range, max_radiance)."""
def apply_weights(
    pattern: npt.NDArray[np.uint8], weights: npt.NDArray[np.float32], gamma: ProjectorGamma
) -> npt.NDArray[np.uint8]:
    """I' = g^-1(g(I) W) per projector pixel (`patterns --weights`)."""

class VirtualHdr:
    """The virtual HDR scene's geometry and coaxial cameras (`hdr ... --virtual`,
    `simulate --scene hdr-smiss`); every call starts from the rigs as built."""
    def __init__(self, ratio: float = 400.0, *, polarisers: Optional[float] = None, seed: int = 1) -> None: ...
    @property
    def projector_size(self) -> _Size: ...
    @property
    def coaxial_camera_size(self) -> _Size: ...
    @property
    def exposure(self) -> float:
        """The weight map's default exposure, relative."""
    @property
    def rig(self) -> Rig: ...
    @property
    def ground_truth(self) -> Dict[str, npt.NDArray[Any]]: ...
    def calibrate_coaxial(self) -> Tuple[CoaxialMap, ProjectorGamma, int]:
        """(map, measured g, frames captured)."""
    def build_weight_map(
        self, map: CoaxialMap, gamma: ProjectorGamma, *, iterations: int = 3, target_fraction: float = 0.5,
        blur_px: float = 1.0,
    ) -> Dict[str, Any]:
        """`weights` (PH, PW) float32 in 0..1, `converged`, `frames`, `iterations` (summaries)."""
    def capture_manifest(
        self, manifest: _Manifest, *, weights: Optional[npt.NDArray[np.float32]] = None,
        gamma: Optional[ProjectorGamma] = None,
    ) -> npt.NDArray[Any]:
        """The geometry camera's frames (N, H, W) at the weight map's exposure, through `weights`."""

def fuse_exposures(
    brackets: Sequence[npt.NDArray[Any]], exposures: Sequence[float], *,
    saturation_dn: Optional[float] = None, noise_floor_dn: Optional[float] = None,
) -> Dict[str, Any]:
    """Multi-exposure HDR: `frames` (N, H, W) uint16 fused units, `scale` fused units per DN
    at relative exposure 1, `units_per_dn` per DN of the longest exposure, `dn_scale`
    (H, W) float32, `saturation_dn`, `noise_floor_dn`."""
def linearising_lut(levels: Sequence[int], perceived_dn: Sequence[float]) -> Dict[str, Any]:
    """The projector's linearising LUT of a measured response: `table` (256,) uint8,
    `perceivable_range` (lo, hi) levels, `perceived_range_dn` (lo, hi) DN."""
def apply_lut(table: Sequence[int], pattern: npt.NDArray[np.uint8]) -> npt.NDArray[np.uint8]: ...
