#!/usr/bin/env python3
"""lumetric's ChArUco detection against cv2.aruco on boards OpenCV draws itself.

Not part of CI. Needs the peers venv (bash scripts/setup_peers.sh) and a built
`lumetric` binary:

    /tmp/peers/bin/python scripts/opencv_charuco_compare.py [--lumetric PATH] [--keep DIR]

What it does: OpenCV draws a 7x5-square ChArUco board (30 mm squares, 22 mm
DICT_5X5_100 markers, its >= 4.6 layout) with `CharucoBoard.generateImage`;
the board is seen by a pinhole camera (no distortion: a homography warp of
the drawing, blurred and with noise) in 10 poses, some running off the
image. Both OpenCV (`CharucoDetector.detectBoard` + `calibrateCamera`) and
`lumetric calibrate camera --board charuco` find the corners and calibrate;
the script prints per view the corners each found, the corner ids on which
they agree, the largest distance between their corners of the same id, and
both calibrations against the true camera matrix.

lumetric labels corner id k as [k mod (cols-1), k div (cols-1)] with object
point label*square; OpenCV's object point of id k is one square further on
both axes. The script checks that mapping on every corner.
"""
import argparse
import json
import pathlib
import subprocess
import sys
import tempfile

import cv2
import numpy as np

SQUARES = (7, 5)
SQUARE_MM = 30.0
MARKER_MM = 22.0
DICT = "DICT_5X5_100"
W, H = 1280, 960
K = np.array([[1500.0, 0, 643.2], [0, 1502.0, 478.9], [0, 0, 1]])


def rot(ax, ay, az):
    rx, _ = cv2.Rodrigues(np.array([ax, 0.0, 0.0]))
    ry, _ = cv2.Rodrigues(np.array([0.0, ay, 0.0]))
    rz, _ = cv2.Rodrigues(np.array([0.0, 0.0, az]))
    return rz @ ry @ rx


def main():
    ap = argparse.ArgumentParser()
    root = pathlib.Path(__file__).resolve().parent.parent
    ap.add_argument("--lumetric", default=str(root / "target/release/lumetric"))
    ap.add_argument("--keep", help="write the images and outputs here instead of a temporary folder")
    args = ap.parse_args()

    dictionary = cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, DICT))
    board = cv2.aruco.CharucoBoard(SQUARES, SQUARE_MM, MARKER_MM, dictionary)
    px_per_mm = 10.0
    bw, bh = int(SQUARES[0] * SQUARE_MM * px_per_mm), int(SQUARES[1] * SQUARE_MM * px_per_mm)
    drawing = board.generateImage((bw, bh), marginSize=0, borderBits=1)
    # A white margin of one square round the drawing (as printed).
    m = int(SQUARE_MM * px_per_mm)
    drawing = cv2.copyMakeBorder(drawing, m, m, m, m, cv2.BORDER_CONSTANT, value=255)

    rng = np.random.default_rng(7)
    work = pathlib.Path(args.keep) if args.keep else pathlib.Path(tempfile.mkdtemp(prefix="charuco_cmp_"))
    work.mkdir(parents=True, exist_ok=True)
    files = []
    centre = np.array([SQUARES[0] * SQUARE_MM / 2, SQUARES[1] * SQUARE_MM / 2, 0.0])
    for i in range(10):
        r = rot(rng.uniform(-0.6, 0.6), rng.uniform(-0.6, 0.6), rng.uniform(-0.3, 0.3))
        dist = rng.uniform(450, 700)
        # Views 4..9 move the board towards the image border, so part of it runs off.
        off = np.array([0.0, 0.0]) if i < 4 else rng.uniform(-1, 1, 2) * np.array([0.45, 0.4]) * dist
        t = np.array([off[0], off[1], dist]) - r @ centre
        # drawing pixel (u, v) -> board mm (u/px_per_mm - margin, v/px_per_mm - margin) -> image
        s = np.array([[1 / px_per_mm, 0, -SQUARE_MM], [0, 1 / px_per_mm, -SQUARE_MM], [0, 0, 1]])
        hmat = K @ np.column_stack([r[:, 0], r[:, 1], t]) @ s
        img = cv2.warpPerspective(drawing, hmat, (W, H), flags=cv2.INTER_AREA, borderValue=90)
        img = cv2.GaussianBlur(img, (0, 0), 0.7)
        img = np.clip(img.astype(np.float64) * 0.8 + 20 + rng.normal(0, 1.5, img.shape), 0, 255).astype(np.uint8)
        p = work / f"view_{i:02d}.png"
        cv2.imwrite(str(p), img)
        files.append(p)

    # OpenCV.
    det = cv2.aruco.CharucoDetector(board)
    cv_views = []
    obj_all, img_all = [], []
    for p in files:
        img = cv2.imread(str(p), cv2.IMREAD_GRAYSCALE)
        corners, ids, _, _ = det.detectBoard(img)
        found = {} if ids is None else {int(k): c.reshape(2) for k, c in zip(ids.ravel(), corners)}
        cv_views.append(found)
        if len(found) >= 6:
            o, q = board.matchImagePoints(corners, ids)
            obj_all.append(o)
            img_all.append(q)
    flags = cv2.CALIB_FIX_K3
    rms_cv, k_cv, _, _, _ = cv2.calibrateCamera(obj_all, img_all, (W, H), None, None, flags=flags)

    # lumetric.
    out = work / "lumetric_cal"
    cmd = [args.lumetric, "calibrate", "camera", "--board", "charuco", "--squares", f"{SQUARES[0]}x{SQUARES[1]}",
           "--square", str(SQUARE_MM), "--marker", str(MARKER_MM), "--dictionary", DICT, "--out", str(out)]
    cmd += [str(p) for p in files]
    run = subprocess.run(cmd, capture_output=True, text=True)
    if run.returncode != 0:
        sys.exit(f"lumetric failed: {run.stderr.strip()}")
    rep = json.loads((out / "report.json").read_text())
    cj = json.loads((out / "corners.json").read_text())
    inner_cols = SQUARES[0] - 1
    worst = 0.0
    print(f"{'view':8} {'cv2':>5} {'lumetric':>8} {'same id':>7} {'max |d| px':>10}")
    for i, (v, cv) in enumerate(zip(cj["views"], cv_views)):
        lum = {}
        for (c, r), p, o in zip(v["labels"], v["camera_px"], v["object_mm"]):
            k = r * inner_cols + c
            lum[k] = np.array(p)
            # OpenCV's object point of id k is one square further along both axes.
            ocv = board.getChessboardCorners()[k][:2]
            assert np.allclose(np.array(o) + SQUARE_MM, ocv), (k, o, ocv)
        same = sorted(set(lum) & set(cv))
        d = max((np.linalg.norm(lum[k] - cv[k]) for k in same), default=float("nan"))
        worst = max(worst, d) if same else worst
        print(f"{i:<8} {len(cv):>5} {len(lum):>8} {len(same):>7} {d:>10.3f}")
    cam = rep["camera"]
    print(f"largest distance between the two detectors' corners of one id: {worst:.3f} px")
    print(f"truth    fx {K[0,0]:.2f} fy {K[1,1]:.2f} cx {K[0,2]:.2f} cy {K[1,2]:.2f}")
    print(f"cv2      fx {k_cv[0,0]:.2f} fy {k_cv[1,1]:.2f} cx {k_cv[0,2]:.2f} cy {k_cv[1,2]:.2f}  RMS {rms_cv:.4f} px")
    print(f"lumetric fx {cam['fx']:.2f} fy {cam['fy']:.2f} cx {cam['cx']:.2f} cy {cam['cy']:.2f}  "
          f"RMS {rep['camera_rms_px']:.4f} px")
    print(f"images and outputs in {work}")


if __name__ == "__main__":
    main()
