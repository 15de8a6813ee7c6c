#!/usr/bin/env python3
"""Compares lumetric's camera-projector calibration with OpenCV's on the same images (issue 4).

Usage:
    /tmp/peers/bin/python scripts/opencv_calib_compare.py OUT [--capture-root DIR] [--markdown FILE]

OUT is the folder `lumetric calibrate rig ... --out OUT` wrote. It reads:
  OUT/corners.json  {"board": {"cols", "rows", "square_mm"}, "camera_size": [w, h],
                     "projector_size": [w, h], "fix_k3": bool,
                     "views": [{"name", "white_image", "object_mm": [[x, y]...],
                                "camera_px": [[u, v]...], "projector_px": [[u, v] or null ...]}]}
  OUT/report.json   camera_rms_px, projector_rms_px, stereo_rms_px, ...
  OUT/rig.yml       OpenCV FileStorage (lumetric writes SLMaster keys M1, D1, S, M4, D4, S4, Rlp, Tlp;
                    the stereo set cam_int/cam_dist/proj_int/proj_dist/R/T and cam_K/proj_K are accepted too)

What it does:
  1. Corners: for every view, cv2.findChessboardCornersSB (EXHAUSTIVE | ACCURACY) and
     cv2.findChessboardCorners + cv2.cornerSubPix (11x11 window) on the white image. OpenCV's order is
     matched to lumetric's by trying the four grid symmetries that keep the pattern size (identity,
     180 degree turn, row flip, column flip) and keeping the closest; mean and max |difference| in px.
  2. Camera: cv2.calibrateCamera on OpenCV's own SB corners and on lumetric's corners (CALIB_FIX_K3
     when corners.json says fix_k3).
  3. Projector and pose, on lumetric's camera and projector corners (corners whose projector point is
     null are dropped from both devices):
       "separate": cv2.calibrateCamera of camera and of projector, then cv2.stereoCalibrate with
                   CALIB_FIX_INTRINSIC (only R, T estimated);
       "joint":    cv2.stereoCalibrate from the separate result with CALIB_USE_INTRINSIC_GUESS, every
                   intrinsic free (k3 fixed if fix_k3): the joint refinement lumetric's stereo_rms_px
                   describes.
  4. Prints a markdown table (lumetric's rig.yml vs OpenCV, with % differences) and the RMS values.

All RMS values are OpenCV's definition: sqrt(mean of squared 2D reprojection distances) over the
points of one device; stereoCalibrate's over the points of both devices.
"""

import argparse
import json
import math
import os
import sys

import cv2
import numpy as np

SB_FLAGS = cv2.CALIB_CB_EXHAUSTIVE | cv2.CALIB_CB_ACCURACY
CLASSIC_FLAGS = cv2.CALIB_CB_ADAPTIVE_THRESH | cv2.CALIB_CB_NORMALIZE_IMAGE
SUBPIX_CRITERIA = (cv2.TERM_CRITERIA_EPS | cv2.TERM_CRITERIA_MAX_ITER, 100, 1e-4)
SOLVE_CRITERIA = (cv2.TERM_CRITERIA_EPS | cv2.TERM_CRITERIA_MAX_ITER, 200, 1e-12)

# (camera K, camera dist, camera size, projector K, projector dist, projector size, R, T)
KEY_SETS = [
    ("M1", "D1", "S", "M4", "D4", "S4", "Rlp", "Tlp"),
    ("cam_int", "cam_dist", ("cam_width", "cam_height"), "proj_int", "proj_dist", ("proj_width", "proj_height"), "R", "T"),
    ("cam_K", "cam_dist", "cam_size", "proj_K", "proj_dist", "proj_size", "R", "T"),
]


def fail(msg):
    print(f"error: {msg}", file=sys.stderr)
    sys.exit(1)


def load_json(path):
    try:
        with open(path) as f:
            return json.load(f)
    except (OSError, ValueError) as e:
        fail(f"{path}: {e}")


def read_size(fs, key):
    if isinstance(key, tuple):
        w, h = fs.getNode(key[0]), fs.getNode(key[1])
        if w.empty() or h.empty():
            return None
        return [int(w.real()), int(h.real())]
    node = fs.getNode(key)
    if node.empty():
        return None
    if node.isSeq():
        return [int(node.at(i).real()) for i in range(node.size())]
    m = node.mat()
    return None if m is None else [int(v) for v in m.ravel()]


def read_rig(path):
    """The rig from an OpenCV FileStorage file; fails when OpenCV cannot read it."""
    fs = cv2.FileStorage(path, cv2.FILE_STORAGE_READ)
    if not fs.isOpened():
        fail(f"cv2.FileStorage cannot open {path}")
    for keys in KEY_SETS:
        ck, cd, cs, pk, pd, ps, rk, tk = keys
        if fs.getNode(ck).empty():
            continue
        mats = {}
        for name, key in [("cam_K", ck), ("cam_dist", cd), ("proj_K", pk), ("proj_dist", pd), ("R", rk), ("T", tk)]:
            m = fs.getNode(key).mat()
            if m is None:
                fail(f"{path}: key {key} is not a matrix")
            mats[name] = np.asarray(m, dtype=np.float64)
        if mats["R"].size == 3:
            mats["R"], _ = cv2.Rodrigues(mats["R"].reshape(3, 1))
        mats["R"] = mats["R"].reshape(3, 3)
        mats["T"] = mats["T"].reshape(3)
        mats["cam_dist"] = pad5(mats["cam_dist"])
        mats["proj_dist"] = pad5(mats["proj_dist"])
        mats["cam_size"] = read_size(fs, cs)
        mats["proj_size"] = read_size(fs, ps)
        mats["keys"] = f"{ck}/{cd}/{pk}/{pd}/{rk}/{tk}"
        fs.release()
        return mats
    fail(f"{path}: none of the key sets {[k[0] for k in KEY_SETS]} is present")


def pad5(d):
    d = np.asarray(d, dtype=np.float64).ravel()
    out = np.zeros(5)
    out[: min(5, d.size)] = d[:5]
    return out


def grid_variants(pts, cols, rows):
    """OpenCV corners (N x 2) under the four symmetries of a cols x rows grid, with names."""
    g = pts.reshape(rows, cols, 2)
    return [
        ("identity", g.reshape(-1, 2)),
        ("180", g[::-1, ::-1].reshape(-1, 2)),
        ("flip-rows", g[::-1, :].reshape(-1, 2)),
        ("flip-cols", g[:, ::-1].reshape(-1, 2)),
    ]


def match_order(ocv, lum, cols, rows):
    """(name, reordered OpenCV corners, per-corner distances) of the variant closest to lumetric's."""
    best = None
    for name, v in grid_variants(ocv, cols, rows):
        d = np.linalg.norm(v - lum, axis=1)
        if best is None or d.mean() < best[2].mean():
            best = (name, v, d)
    return best


def detect(gray, cols, rows):
    """{'sb': corners or None, 'classic': corners or None}, each N x 2 float64 in OpenCV's order."""
    out = {}
    ok, c = cv2.findChessboardCornersSB(gray, (cols, rows), flags=SB_FLAGS)
    out["sb"] = c.reshape(-1, 2).astype(np.float64) if ok else None
    ok, c = cv2.findChessboardCorners(gray, (cols, rows), flags=CLASSIC_FLAGS)
    if ok:
        c = cv2.cornerSubPix(gray, c, (11, 11), (-1, -1), SUBPIX_CRITERIA)
        out["classic"] = c.reshape(-1, 2).astype(np.float64)
    else:
        out["classic"] = None
    return out


def obj3(obj_mm):
    o = np.zeros((len(obj_mm), 3), np.float32)
    o[:, :2] = np.asarray(obj_mm, np.float32)
    return o


def calibrate(objs, imgs, size, flags):
    rms, K, D, rvecs, tvecs = cv2.calibrateCamera(
        objs, imgs, tuple(int(v) for v in size), None, None, flags=flags, criteria=SOLVE_CRITERIA
    )
    return rms, K, pad5(D), rvecs, tvecs


def pct(a, b):
    """Relative difference of a to b in %, or '' when b is ~0."""
    if b is None or a is None or not np.isfinite(a) or abs(b) < 1e-12:
        return ""
    return f"{100.0 * (a - b) / abs(b):+.3f}%"


def fmt(v, nd=4):
    if v is None:
        return "-"
    if isinstance(v, str):
        return v
    if not np.isfinite(v):
        return "nan"
    if abs(v) >= 100:
        return f"{v:.2f}"
    return f"{v:.{nd}g}" if abs(v) < 1e-3 and v != 0 else f"{v:.{nd}f}"


def rotation_deg(R):
    rvec, _ = cv2.Rodrigues(np.asarray(R, np.float64))
    return math.degrees(float(np.linalg.norm(rvec)))


def intrinsic_rows(device, ref_K, ref_D, columns):
    """Markdown rows fx..k3 of one device: lumetric's value, then each column's value (and % to lumetric)."""
    rows = []
    names = [("fx", (0, 0)), ("fy", (1, 1)), ("cx", (0, 2)), ("cy", (1, 2))]
    for name, ij in names:
        ref = float(ref_K[ij])
        cells = []
        for K, _ in columns:
            if K is None:
                cells.append("-")
                continue
            x = float(K[ij])
            px = f", {x - ref:+.2f} px" if name in ("cx", "cy") else ""
            cells.append(f"{fmt(x)} ({pct(x, ref)}{px})")
        rows.append(f"| {device} {name} | {fmt(ref)} | " + " | ".join(cells) + " |")
    for k, name in enumerate(["k1", "k2", "p1", "p2", "k3"]):
        ref = float(ref_D[k])
        cells = []
        for _, D in columns:
            if D is None:
                cells.append("-")
            else:
                p = pct(float(D[k]), ref)
                cells.append(f"{fmt(float(D[k]))}" + (f" ({p})" if p else ""))
        rows.append(f"| {device} {name} | {fmt(ref)} | " + " | ".join(cells) + " |")
    return rows


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("out", help="lumetric calibrate rig --out folder")
    ap.add_argument(
        "--capture-root",
        help="folder holding the capture folders, used when a view's white_image path does not exist "
        "(the view name is taken as the capture folder's name, the file name is kept)",
    )
    ap.add_argument("--markdown", help="also write the tables to this file")
    args = ap.parse_args()

    corners = load_json(os.path.join(args.out, "corners.json"))
    report = load_json(os.path.join(args.out, "report.json"))
    rig = read_rig(os.path.join(args.out, "rig.yml"))

    cols, rows = int(corners["board"]["cols"]), int(corners["board"]["rows"])
    cam_size = corners["camera_size"]
    proj_size = corners["projector_size"]
    fix_k3 = bool(corners.get("fix_k3", False))
    flags = cv2.CALIB_FIX_K3 if fix_k3 else 0
    views = corners["views"]
    if not views:
        fail("corners.json has no views")
    lines = []

    def out(s=""):
        print(s)
        lines.append(s)

    out(f"# OpenCV {cv2.__version__} vs lumetric: {len(views)} views, board {cols}x{rows}, "
        f"square {corners['board']['square_mm']} mm, fix_k3 = {fix_k3}")
    out(f"rig.yml read by cv2.FileStorage (keys {rig['keys']}), camera size {rig['cam_size']}, "
        f"projector size {rig['proj_size']}")
    out()

    # 1. Corners.
    out("## Corners: OpenCV vs lumetric (px)")
    out()
    out("| view | SB order | SB mean | SB max | classic order | classic mean | classic max |")
    out("|---|---|---|---|---|---|---|")
    ocv_sb_all = []  # (obj, corners) of views where SB found the board, in lumetric's order
    ocv_cl_all = []  # the same for findChessboardCorners + cornerSubPix
    sb_means, cl_means = [], []
    for v in views:
        path = v["white_image"]
        if not os.path.exists(path) and args.capture_root:
            path = os.path.join(args.capture_root, v["name"], os.path.basename(path))
        gray = cv2.imread(path, cv2.IMREAD_GRAYSCALE)
        if gray is None:
            fail(f"view {v['name']}: cannot read the white image {path}")
        if [gray.shape[1], gray.shape[0]] != list(cam_size):
            fail(f"view {v['name']}: {path} is {gray.shape[1]}x{gray.shape[0]}, camera_size is {cam_size}")
        lum = np.asarray(v["camera_px"], np.float64)
        if lum.shape != (cols * rows, 2):
            fail(f"view {v['name']}: camera_px has {len(lum)} corners, expected {cols * rows}")
        det = detect(gray, cols, rows)
        cells = []
        for key, acc in [("sb", sb_means), ("classic", cl_means)]:
            if det[key] is None:
                cells += ["not found", "-", "-"]
                continue
            name, reordered, d = match_order(det[key], lum, cols, rows)
            acc.append(d.mean())
            cells += [name, f"{d.mean():.3f}", f"{d.max():.3f}"]
            if key == "sb":
                ocv_sb_all.append((obj3(v["object_mm"]), reordered.astype(np.float32)))
            else:
                ocv_cl_all.append((obj3(v["object_mm"]), reordered.astype(np.float32)))
        out(f"| {v['name']} | " + " | ".join(cells) + " |")
    if sb_means:
        out(f"| **mean** | | {np.mean(sb_means):.3f} | | | {np.mean(cl_means) if cl_means else float('nan'):.3f} | |")
    out()

    # 2. Camera.
    lum_objs = [obj3(v["object_mm"]) for v in views]
    lum_cam = [np.asarray(v["camera_px"], np.float32) for v in views]
    cam_lum = calibrate(lum_objs, lum_cam, cam_size, flags)
    cam_ocv = calibrate([o for o, _ in ocv_sb_all], [c for _, c in ocv_sb_all], cam_size, flags) if len(ocv_sb_all) >= 3 else None
    cam_ocv_cl = calibrate([o for o, _ in ocv_cl_all], [c for _, c in ocv_cl_all], cam_size, flags) if len(ocv_cl_all) >= 3 else None

    # 3. Projector and pose on lumetric's corners, null projector points dropped.
    st_objs, st_cam, st_proj = [], [], []
    for v in views:
        keep = [i for i, p in enumerate(v["projector_px"]) if p is not None]
        if len(keep) < 6:
            continue
        st_objs.append(obj3([v["object_mm"][i] for i in keep]))
        st_cam.append(np.asarray([v["camera_px"][i] for i in keep], np.float32))
        st_proj.append(np.asarray([v["projector_px"][i] for i in keep], np.float32))
    if len(st_objs) < 3:
        fail(f"only {len(st_objs)} views have 6 or more projector corners, expected at least 3")
    cam_sep = calibrate(st_objs, st_cam, cam_size, flags)
    proj_sep = calibrate(st_objs, st_proj, proj_size, flags)
    sep = cv2.stereoCalibrate(
        st_objs, st_cam, st_proj, cam_sep[1], cam_sep[2], proj_sep[1], proj_sep[2], tuple(cam_size),
        flags=cv2.CALIB_FIX_INTRINSIC, criteria=SOLVE_CRITERIA,
    )
    joint = cv2.stereoCalibrate(
        st_objs, st_cam, st_proj, cam_sep[1].copy(), cam_sep[2].copy(), proj_sep[1].copy(), proj_sep[2].copy(),
        tuple(cam_size), flags=cv2.CALIB_USE_INTRINSIC_GUESS | flags, criteria=SOLVE_CRITERIA,
    )
    sep_rms, _, _, _, _, sep_R, sep_T = sep[:7]
    j_rms, jK1, jD1, jK2, jD2, j_R, j_T = joint[:7]
    jD1, jD2 = pad5(jD1), pad5(jD2)

    # 4. Tables.
    out("## Intrinsics: lumetric rig.yml vs OpenCV (value, % difference to lumetric)")
    out()
    out("Columns: OpenCV calibrateCamera on its own SB corners | calibrateCamera on lumetric's corners "
        "(separate) | stereoCalibrate joint refinement (all intrinsics free) on lumetric's corners")
    out()
    out("| quantity | lumetric | OpenCV own corners | OpenCV separate | OpenCV joint |")
    out("|---|---|---|---|---|")
    cam_cols = [
        (cam_ocv[1], cam_ocv[2]) if cam_ocv else (None, None),
        (cam_lum[1], cam_lum[2]),
        (jK1, jD1),
    ]
    for r in intrinsic_rows("camera", rig["cam_K"], rig["cam_dist"], cam_cols):
        out(r)
    proj_cols = [(None, None), (proj_sep[1], proj_sep[2]), (jK2, jD2)]
    for r in intrinsic_rows("projector", rig["proj_K"], rig["proj_dist"], proj_cols):
        out(r)
    base_l = float(np.linalg.norm(rig["T"]))
    rot_l = rotation_deg(rig["R"])
    for name, ref, vals in [
        ("baseline (mm)", base_l, [None, float(np.linalg.norm(sep_T)), float(np.linalg.norm(j_T))]),
        ("rotation (deg)", rot_l, [None, rotation_deg(sep_R), rotation_deg(j_R)]),
    ]:
        cells = ["-" if x is None else f"{fmt(x)} ({pct(x, ref)})" for x in vals]
        out(f"| {name} | {fmt(ref)} | " + " | ".join(cells) + " |")
    out()
    out("## RMS reprojection error (px)")
    out()
    out("| quantity | lumetric report.json | OpenCV own corners | OpenCV on lumetric's corners |")
    out("|---|---|---|---|")
    rep = lambda k: report.get(k)  # noqa: E731
    out(f"| corners, mean px diff to lumetric (SB) | - | {np.mean(sb_means):.3f} | - |" if sb_means else
        "| corners, mean px diff to lumetric (SB) | - | not found | - |")
    out(f"| camera RMS, camera alone (calibrateCamera; OpenCV's own corners: SB) | {fmt(rep('separate_camera_rms_px'))} | {fmt(cam_ocv[0]) if cam_ocv else '-'} | {fmt(cam_lum[0])} |")
    out(f"| camera RMS, camera alone (OpenCV's own corners: findChessboardCorners + cornerSubPix) | {fmt(rep('separate_camera_rms_px'))} | {fmt(cam_ocv_cl[0]) if cam_ocv_cl else '-'} | {fmt(cam_lum[0])} |")
    out(f"| projector RMS, projector alone (calibrateCamera) | {fmt(rep('separate_projector_rms_px'))} | - | {fmt(proj_sep[0])} |")
    out(f"| camera RMS after the joint refinement | {fmt(rep('camera_rms_px'))} | - | - |")
    out(f"| projector RMS after the joint refinement | {fmt(rep('projector_rms_px'))} | - | - |")
    out(f"| stereo RMS, separate intrinsics + R,T (CALIB_FIX_INTRINSIC) | - | - | {fmt(sep_rms)} |")
    out(f"| stereo RMS, joint refinement (CALIB_USE_INTRINSIC_GUESS) | {fmt(rep('stereo_rms_px'))} | - | {fmt(j_rms)} |")
    out()
    if rep("stereo_rms_px") is not None:
        verdict = "as good as or better than" if rep("stereo_rms_px") <= j_rms + 1e-6 else "WORSE than"
        out(f"lumetric's stereo RMS {rep('stereo_rms_px'):.4f} px is {verdict} OpenCV's joint {j_rms:.4f} px "
            f"on the same corners.")
    if args.markdown:
        with open(args.markdown, "w") as f:
            f.write("\n".join(lines) + "\n")


if __name__ == "__main__":
    main()
