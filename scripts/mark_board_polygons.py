#!/usr/bin/env python3
"""Mark the chessboard polygon of each kamino410 capture (one-time test fixture).

For every pose capture_N of procam-graycode-kamino410, finds the 9x7 inner
chessboard corners in the all-white frame graycode_40.png and writes the
polygon through the four outermost inner corners (the corner grid extremes)
to crates/lumetric/tests/data/kamino410_board_polygons.json.

Corners come from cv2.findChessboardCornersSB (EXHAUSTIVE | ACCURACY). As a
cross-check, cv2.findChessboardCorners + cv2.cornerSubPix is run too and the
largest distance between the two corner sets is printed and stored.

Coordinates are image pixels with pixel centres at integers (OpenCV's
convention). The polygon is ordered around the board: grid corner
(row 0, col 0), (row 0, col 8), (row 6, col 8), (row 6, col 0) in OpenCV's
row-major corner order.

Run with the peers venv (scripts/setup_peers.sh):
    /tmp/peers/bin/python scripts/mark_board_polygons.py \
        [--data /work/shared/data/procam-graycode-kamino410] [--out PATH]
"""

import argparse
import json
import os
import sys

import cv2
import numpy as np

PATTERN = (9, 7)  # inner corners per row, per column (as the authors' calibrate.py)
POSES = 5


def find_corners(white):
    """Return (63x2 SB corners, max distance to classic+cornerSubPix corners)."""
    flags = cv2.CALIB_CB_EXHAUSTIVE | cv2.CALIB_CB_ACCURACY
    ok, sb = cv2.findChessboardCornersSB(white, PATTERN, flags=flags)
    if not ok:
        raise RuntimeError("findChessboardCornersSB found no 9x7 board")
    sb = sb.reshape(-1, 2).astype(np.float64)

    ok, classic = cv2.findChessboardCorners(white, PATTERN)
    cross = None
    if ok:
        criteria = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER, 100, 1e-3)
        classic = cv2.cornerSubPix(white, classic, (11, 11), (-1, -1), criteria)
        classic = classic.reshape(-1, 2).astype(np.float64)
        # The two detectors may number the grid differently: match nearest.
        d = np.linalg.norm(sb[:, None, :] - classic[None, :, :], axis=2)
        cross = float(d.min(axis=1).max())
    return sb, cross


def polygon(corners):
    """Four outermost inner corners, ordered around the grid."""
    cols, rows = PATTERN
    grid = corners.reshape(rows, cols, 2)
    return [grid[0, 0], grid[0, cols - 1], grid[rows - 1, cols - 1], grid[rows - 1, 0]]


def main():
    here = os.path.dirname(os.path.abspath(__file__))
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--data", default="/work/shared/data/procam-graycode-kamino410")
    ap.add_argument(
        "--out",
        default=os.path.join(here, "..", "crates", "lumetric", "tests", "data",
                             "kamino410_board_polygons.json"),
    )
    args = ap.parse_args()

    poses = {}
    cross = {}
    for n in range(POSES):
        path = os.path.join(args.data, "sample_data", f"capture_{n}", "graycode_40.png")
        white = cv2.imread(path, cv2.IMREAD_GRAYSCALE)
        if white is None:
            sys.exit(f"cannot read {path}")
        corners, dist = find_corners(white)
        poly = polygon(corners)
        poses[f"capture_{n}"] = [[round(float(x), 3), round(float(y), 3)] for x, y in poly]
        cross[f"capture_{n}"] = None if dist is None else round(dist, 3)
        print(f"capture_{n}: polygon {poses[f'capture_{n}']}  "
              f"SB vs classic+cornerSubPix max corner distance: {cross[f'capture_{n}']} px")

    doc = {
        "source": (
            "procam-graycode-kamino410 sample_data/capture_N/graycode_40.png (all-white frame), "
            f"9x7 inner corners by cv2.findChessboardCornersSB(EXHAUSTIVE|ACCURACY), OpenCV {cv2.__version__}, "
            "made by scripts/mark_board_polygons.py. Polygon = the four outermost inner corners "
            "(grid (row0,col0), (row0,col8), (row6,col8), (row6,col0)), ordered around the polygon, "
            "image pixel coordinates with pixel centres at integers (OpenCV convention). "
            "cross_check_px = max distance of SB corners to findChessboardCorners+cornerSubPix(11x11)."
        ),
        "pattern_inner_corners": list(PATTERN),
        "image_size": [1280, 1024],
        "cross_check_px": cross,
        "poses": poses,
    }
    out = os.path.normpath(args.out)
    os.makedirs(os.path.dirname(out), exist_ok=True)
    with open(out, "w") as f:
        json.dump(doc, f, indent=2)
        f.write("\n")
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
