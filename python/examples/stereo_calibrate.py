"""Calibrate two cameras from board image pairs (`lumetric calibrate stereo --camera1 A
--camera2 B`): board poses rendered by the virtual two-camera rig here; pass your own two
folders (images paired by file name) or two lists of grey arrays the same way.

    python python/examples/stereo_calibrate.py
"""

import numpy as np

import lumetric

np.set_printoptions(suppress=True)

board = lumetric.Board.chessboard((9, 7), 12.0)  # 9x7 inner corners, 12 mm squares
vr = lumetric.VirtualStereoRig(0.5)  # the demo pair at half size: two 640x512 cameras
views = vr.render_board_pairs(board, 8)

rig, report = lumetric.calibrate_stereo(list(views["images1"]), list(views["images2"]), board)
# Or from folders: lumetric.calibrate_stereo("cam1/", "cam2/", board)
truth = vr.rig
print(f"stereo RMS {report['stereo_rms_px']:.4f} px (camera1 {report['camera1_rms_px']:.4f}, "
      f"camera2 {report['camera2_rms_px']:.4f} px)")
print(f"baseline {rig.baseline:.3f} mm (truth {truth.baseline:.3f}); fx1 {rig.K1[0, 0]:.2f} px "
      f"(truth {truth.K1[0, 0]:.2f}), fx2 {rig.K2[0, 0]:.2f} px (truth {truth.K2[0, 0]:.2f})")
print("T", np.round(rig.T, 3), "mm; R\n", np.round(rig.R, 5))
rig.save("/tmp/rig2.toml")  # the file `lumetric reconstruct --camera2 ... --rig` reads
