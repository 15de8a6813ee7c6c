#!/usr/bin/env python3
"""Side-by-side check of lumetric's Gray-code decoder against OpenCV (reference peer).

Data: procam-graycode-kamino410 (5 poses x 42 frames, camera 1280x1024,
projector 1024x768, OpenCV GrayCodePattern frame order: 00..19 column bits MSB
first as (positive, inverse) pairs, 20..39 row bits, 40 white, 41 black).

Per pose:
  * OpenCV reference: cv2.structured_light.GrayCodePattern_create(1024, 768),
    setBlackThreshold(40), setWhiteThreshold(5); getProjPixel(patterns, x, y)
    for every camera pixel (err False = success). getProjPixel only checks the
    white threshold (|pos - inv| < 5 on any bit -> error) and the range
    (x >= 1024 or y >= 768 -> error). The shadow mask that
    GrayCodePattern::decode applies first (computeShadowMasks:
    |white - black| > blackThreshold) is applied here separately, in the same
    form. Results are cached as .npy in --out.
  * lumetric (unless --skip-lumetric):
        LUMETRIC decode <capture_dir> --layout opencv-graycode --projector 1024x768 --out <out>/lumetric_capture_N
    which writes proj_x.tiff, proj_y.tiff (float32, NaN = invalid) and
    status.png (uint8, 0 = valid).
  * Valid counts, exact agreement on pixels valid in both, and valid fractions
    inside the chessboard polygon (crates/lumetric/tests/data/kamino410_board_polygons.json).

Timings (one pose, frames already in memory, best of --runs):
  * OpenCV GrayCodePattern.decode (stereo API, DECODE_3D_UNDERWORLD) with the
    same 40 frames given as both cameras: Mpx/s = 2 cameras x W*H / time.
  * A plain vectorised numpy Gray decoder with the same rules (no BLAS is used,
    so OPENBLAS_CORETYPE / OPENBLAS_L2_SIZE do not matter here; unset them for
    the command that runs this script anyway).
  * The lumetric CLI wall time (includes its PNG reading and TIFF writing).

Writes <out>/compare.md (markdown table for BENCHMARKS.md) and <out>/compare.json.

Run with the peers venv (scripts/setup_peers.sh):
    env -u OPENBLAS_CORETYPE -u OPENBLAS_L2_SIZE /tmp/peers/bin/python \
        scripts/opencv_graycode_compare.py --skip-lumetric
"""

import argparse
import json
import os
import subprocess
import sys
import time

import cv2
import numpy as np

PROJ_W, PROJ_H = 1024, 768
COL_BITS, ROW_BITS = 10, 10
N_PATTERN = 2 * COL_BITS + 2 * ROW_BITS  # 40
WHITE_IDX, BLACK_IDX = 40, 41
POSES = 5
BLACK_THR = 40
WHITE_THR = 5

HERE = os.path.dirname(os.path.abspath(__file__))
DEFAULT_POLYGONS = os.path.normpath(
    os.path.join(HERE, "..", "crates", "lumetric", "tests", "data", "kamino410_board_polygons.json"))


# --------------------------------------------------------------------------- loading

def capture_dir(data, n):
    return os.path.join(data, "sample_data", f"capture_{n}")


def load_frames(cdir):
    frames = []
    for i in range(N_PATTERN + 2):
        path = os.path.join(cdir, f"graycode_{i:02d}.png")
        im = cv2.imread(path, cv2.IMREAD_GRAYSCALE)
        if im is None:
            sys.exit(f"cannot read {path}")
        frames.append(im)
    return frames


def read_float_tiff(path):
    im = cv2.imread(path, cv2.IMREAD_UNCHANGED)
    if im is None:
        try:
            import tifffile  # optional fallback
        except ImportError:
            sys.exit(f"cv2 cannot read {path} and tifffile is not installed")
        im = tifffile.imread(path)
    if im.dtype != np.float32:
        print(f"warning: {path} is {im.dtype}, expected float32", file=sys.stderr)
    return im.astype(np.float64)


# --------------------------------------------------------------------------- decoders

def opencv_shadow_mask(white, black, black_thr=BLACK_THR):
    """Same test as GrayCodePattern_Impl::computeShadowMasks: |white - black| > blackThreshold."""
    return np.abs(white.astype(np.int16) - black.astype(np.int16)) > black_thr


def opencv_getprojpixel_all(frames, cache_path, use_cache=True):
    """Call pattern.getProjPixel for every camera pixel. Returns (px, py, err) int16/int16/bool."""
    if use_cache and os.path.exists(cache_path):
        a = np.load(cache_path)
        return a[0], a[1], a[2].astype(bool)
    pattern = cv2.structured_light.GrayCodePattern_create(PROJ_W, PROJ_H)
    pattern.setBlackThreshold(BLACK_THR)
    pattern.setWhiteThreshold(WHITE_THR)
    pats = frames[:N_PATTERN]
    h, w = pats[0].shape
    out = np.zeros((3, h, w), np.int16)
    get = pattern.getProjPixel
    t0 = time.perf_counter()
    for y in range(h):
        rowx, rowy, rowe = out[0, y], out[1, y], out[2, y]
        for x in range(w):
            err, (px, py) = get(pats, x, y)
            rowx[x] = px
            rowy[x] = py
            rowe[x] = err
    print(f"    getProjPixel over {w}x{h}: {time.perf_counter() - t0:.1f} s", flush=True)
    np.save(cache_path, out)
    return out[0], out[1], out[2].astype(bool)


def numpy_decode(frames, black_thr=BLACK_THR, white_thr=WHITE_THR):
    """Vectorised Gray decode with OpenCV's rules. Returns (px, py, valid)."""
    stack = np.stack(frames[:N_PATTERN]).astype(np.int16)
    pos, inv = stack[0::2], stack[1::2]  # (20, H, W): 10 column bits then 10 row bits, MSB first
    gray = pos > inv
    strong = np.abs(pos - inv) >= white_thr
    # b9 = g9, b_k = b_{k+1} ^ g_k, separately for the column and the row code
    binary = np.concatenate([np.bitwise_xor.accumulate(gray[:COL_BITS], axis=0),
                             np.bitwise_xor.accumulate(gray[COL_BITS:], axis=0)])
    wcol = (1 << np.arange(COL_BITS - 1, -1, -1)).astype(np.int32)
    wrow = (1 << np.arange(ROW_BITS - 1, -1, -1)).astype(np.int32)
    px = np.tensordot(wcol, binary[:COL_BITS].astype(np.int32), axes=1)
    py = np.tensordot(wrow, binary[COL_BITS:].astype(np.int32), axes=1)
    valid = strong.all(axis=0)
    valid &= opencv_shadow_mask(frames[WHITE_IDX], frames[BLACK_IDX], black_thr)
    valid &= (px < PROJ_W) & (py < PROJ_H)
    return px, py, valid


def numpy_decode_fast(frames, black_thr=BLACK_THR, white_thr=WHITE_THR):
    """Same result as numpy_decode, written for speed (bit loop, no 20-deep temporaries)."""
    white = frames[WHITE_IDX].astype(np.int16)
    black = frames[BLACK_IDX].astype(np.int16)
    valid = np.abs(white - black) > black_thr
    out = []
    for axis_bits, base in ((COL_BITS, 0), (ROW_BITS, 2 * COL_BITS)):
        value = np.zeros(white.shape, np.int32)
        b = np.zeros(white.shape, bool)
        for k in range(axis_bits):
            pos = frames[base + 2 * k].astype(np.int16)
            inv = frames[base + 2 * k + 1].astype(np.int16)
            d = pos - inv
            valid &= np.abs(d) >= white_thr
            b ^= d > 0
            value = (value << 1) | b
        out.append(value)
    px, py = out
    valid &= (px < PROJ_W) & (py < PROJ_H)
    return px, py, valid


def plane_check(frames, cpx, cpy, cv_valid, inside, dark, bright):
    """The board is a plane: camera->projector is close to a homography there.

    Fit one (RANSAC) to the OpenCV-valid polygon pixels, then decode the polygon
    with thresholds off (black 0, white 0: every bit taken by pos > inv) and
    report how many pixels land within 1 / 2 projector px of it.
    Lens distortion is ignored, so the fit residual is reported too.
    """
    sel = cv_valid & inside
    ys, xs = np.nonzero(sel)
    src = np.stack([xs, ys], 1).astype(np.float64)
    dst = np.stack([cpx[sel], cpy[sel]], 1).astype(np.float64)
    if len(src) < 100:
        return None
    step = max(1, len(src) // 50000)
    H, _ = cv2.findHomography(src[::step], dst[::step], cv2.RANSAC, 2.0)
    hh, ww = cpx.shape
    gy, gx = np.mgrid[0:hh, 0:ww].astype(np.float64)
    den = H[2, 0] * gx + H[2, 1] * gy + H[2, 2]
    hx = (H[0, 0] * gx + H[0, 1] * gy + H[0, 2]) / den
    hy = (H[1, 0] * gx + H[1, 1] * gy + H[1, 2]) / den
    res_valid = np.maximum(np.abs(hx - cpx), np.abs(hy - cpy))[sel]
    px0, py0, _ = numpy_decode_fast(frames, black_thr=-1, white_thr=0)
    err0 = np.maximum(np.abs(hx - px0), np.abs(hy - py0))
    out = {"fit_residual_px_p50_p95": [float(np.percentile(res_valid, 50)),
                                       float(np.percentile(res_valid, 95))]}
    for key, m in (("all", inside), ("dark_squares", dark), ("bright_squares", bright)):
        e = err0[m]
        out[f"no_threshold_within_1px_pct_{key}"] = 100.0 * float(np.mean(e <= 1.0))
        out[f"no_threshold_within_2px_pct_{key}"] = 100.0 * float(np.mean(e <= 2.0))
    return out


def threshold_sweep(frames, inside, dark, bright):
    """Valid fraction in the polygon for other (black, white) thresholds."""
    rows = []
    for bt in (40, 20, 10, 5, 0):
        for wt in (5, 3, 1):
            _, _, v = numpy_decode_fast(frames, bt, wt)
            rows.append({"black_thr": bt, "white_thr": wt,
                         "polygon_pct": 100.0 * float(v[inside].mean()),
                         "dark_pct": 100.0 * float(v[dark].mean()),
                         "bright_pct": 100.0 * float(v[bright].mean())})
    return rows


def best_of(fn, runs):
    best = float("inf")
    for _ in range(runs):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


# --------------------------------------------------------------------------- geometry

def polygon_mask(poly, shape):
    """Pixel centres (integer coords) inside the polygon, even-odd rule."""
    h, w = shape
    ys, xs = np.mgrid[0:h, 0:w].astype(np.float64)
    inside = np.zeros(shape, bool)
    p = np.asarray(poly, np.float64)
    for i in range(len(p)):
        x1, y1 = p[i]
        x2, y2 = p[(i + 1) % len(p)]
        if y1 == y2:
            continue
        crosses = (y1 > ys) != (y2 > ys)
        xint = x1 + (ys - y1) * (x2 - x1) / (y2 - y1)
        inside ^= crosses & (xs < xint)
    return inside


def board_square_classes(white, inside):
    """Split polygon pixels into dark/bright squares by Otsu on the white frame."""
    vals = white[inside].reshape(-1, 1)
    thr, _ = cv2.threshold(vals, 0, 255, cv2.THRESH_BINARY + cv2.THRESH_OTSU)
    dark = inside & (white <= thr)
    bright = inside & (white > thr)
    return float(thr), dark, bright


# --------------------------------------------------------------------------- lumetric

def run_lumetric(binary, cdir, out_dir):
    # --repeat 20: lumetric decodes the frames already in memory 20 times and
    # reports the best time in decode.json (decode_best_s), the figure that
    # compares with OpenCV's in-memory decode below.
    cmd = [binary, "decode", cdir, "--layout", "opencv-graycode", "--projector", "1024x768", "--out", out_dir,
           "--repeat", "20"]
    t0 = time.perf_counter()
    res = subprocess.run(cmd, capture_output=True, text=True)
    dt = time.perf_counter() - t0
    if res.returncode != 0:
        sys.exit(f"{' '.join(cmd)} failed ({res.returncode}):\n{res.stderr}")
    px = read_float_tiff(os.path.join(out_dir, "proj_x.tiff"))
    py = read_float_tiff(os.path.join(out_dir, "proj_y.tiff"))
    status = cv2.imread(os.path.join(out_dir, "status.png"), cv2.IMREAD_UNCHANGED)
    if status is None:
        sys.exit(f"cannot read {out_dir}/status.png")
    finite = np.isfinite(px) & np.isfinite(py)
    valid = (status == 0) & finite
    inconsistent = int(np.count_nonzero((status == 0) != finite))
    with open(os.path.join(out_dir, "decode.json")) as fh:
        best = json.load(fh).get("decode_best_s")
    return px, py, valid, (dt, best), inconsistent


# --------------------------------------------------------------------------- main

def pct(a, b):
    return 100.0 * a / b if b else float("nan")


def main():
    ap = argparse.ArgumentParser(description="lumetric vs OpenCV Gray-code decode on kamino410 data")
    ap.add_argument("--data", default="/work/shared/data/procam-graycode-kamino410")
    ap.add_argument("--lumetric", default="target/release/lumetric")
    ap.add_argument("--out", default="/tmp/compare")
    ap.add_argument("--skip-lumetric", action="store_true", help="only OpenCV / numpy")
    ap.add_argument("--polygons", default=DEFAULT_POLYGONS)
    ap.add_argument("--no-cache", action="store_true", help="recompute getProjPixel results")
    ap.add_argument("--runs", type=int, default=5, help="timing runs (best of)")
    ap.add_argument("--timing-pose", type=int, default=0)
    ap.add_argument("--poses", type=int, nargs="*", default=list(range(POSES)))
    args = ap.parse_args()

    os.makedirs(args.out, exist_ok=True)
    with open(args.polygons) as f:
        polygons = json.load(f)["poses"]
    use_lumetric = not args.skip_lumetric
    if use_lumetric and not os.path.exists(args.lumetric):
        sys.exit(f"lumetric binary {args.lumetric} not found (build it or pass --skip-lumetric)")

    print(f"OpenCV {cv2.__version__}, numpy {np.__version__}; black thr {BLACK_THR}, white thr {WHITE_THR}")
    results = {"opencv_version": cv2.__version__, "numpy_version": np.__version__,
               "black_threshold": BLACK_THR, "white_threshold": WHITE_THR,
               "lumetric": use_lumetric, "poses": {}}
    totals = {}

    def add(key, v):
        totals[key] = totals.get(key, 0) + v

    timing_frames = None
    for n in args.poses:
        name = f"capture_{n}"
        cdir = capture_dir(args.data, n)
        print(f"{name}:", flush=True)
        frames = load_frames(cdir)
        if n == args.timing_pose:
            timing_frames = frames
        h, w = frames[0].shape
        white, black = frames[WHITE_IDX], frames[BLACK_IDX]

        cpx, cpy, cerr = opencv_getprojpixel_all(
            frames, os.path.join(args.out, f"opencv_{name}.npy"), use_cache=not args.no_cache)
        shadow_ok = opencv_shadow_mask(white, black)
        cv_valid = (~cerr) & shadow_ok

        # numpy decoders vs getProjPixel
        npx, npy_, nvalid = numpy_decode(frames)
        fpx, fpy, fvalid = numpy_decode_fast(frames)
        same_fast = bool(np.array_equal(nvalid, fvalid) and np.array_equal(npx[nvalid], fpx[fvalid])
                         and np.array_equal(npy_[nvalid], fpy[fvalid]))
        both_np = nvalid & cv_valid
        np_agree = int(np.count_nonzero(both_np & (npx == cpx) & (npy_ == cpy)))
        np_mask_mismatch = int(np.count_nonzero(nvalid != cv_valid))

        # board polygon statistics
        inside = polygon_mask(polygons[name], (h, w))
        n_in = int(np.count_nonzero(inside))
        thr, dark, bright = board_square_classes(white, inside)
        wb = white.astype(np.int16) - black.astype(np.int16)
        weak = ~strong_all(frames)

        def region(mask):
            m = int(np.count_nonzero(mask))
            return {
                "pixels": m,
                "opencv_valid_pct": pct(np.count_nonzero(cv_valid & mask), m),
                "fail_black_thr_pct": pct(np.count_nonzero(~shadow_ok & mask), m),
                "fail_white_thr_pct": pct(np.count_nonzero(weak & mask), m),
                "white_minus_black_p5_p50": [float(np.percentile(wb[mask], 5)),
                                             float(np.percentile(wb[mask], 50))] if m else None,
            }

        weak_bits = np.abs(np.stack(frames[:N_PATTERN:2]).astype(np.int16)
                           - np.stack(frames[1:N_PATTERN:2]).astype(np.int16)) < WHITE_THR
        pr = {
            "pixels": h * w,
            "white_thr_fail_pct_per_bit_dark": [round(100.0 * float(b[dark].mean()), 2) for b in weak_bits],
            "white_thr_fail_pct_per_bit_bright": [round(100.0 * float(b[bright].mean()), 2) for b in weak_bits],
            "plane_check": plane_check(frames, cpx, cpy, cv_valid, inside, dark, bright),
            "threshold_sweep": threshold_sweep(frames, inside, dark, bright),
            "opencv_valid": int(np.count_nonzero(cv_valid)),
            "opencv_getprojpixel_ok": int(np.count_nonzero(~cerr)),
            "opencv_shadow_ok": int(np.count_nonzero(shadow_ok)),
            "numpy_valid": int(np.count_nonzero(nvalid)),
            "numpy_vs_opencv_mask_mismatch": np_mask_mismatch,
            "numpy_vs_opencv_agree_pct": pct(np_agree, np.count_nonzero(both_np)),
            "numpy_fast_equals_reference": same_fast,
            "polygon": {"pixels": n_in, "otsu_threshold_white": thr,
                        "all": region(inside), "dark_squares": region(dark),
                        "bright_squares": region(bright)},
        }
        add("pixels", h * w)
        add("opencv_valid", pr["opencv_valid"])
        add("poly_pixels", n_in)
        add("poly_opencv_valid", int(np.count_nonzero(cv_valid & inside)))
        add("dark_pixels", int(np.count_nonzero(dark)))
        add("dark_opencv_valid", int(np.count_nonzero(cv_valid & dark)))
        add("np_agree", np_agree)
        add("np_both", int(np.count_nonzero(both_np)))
        add("np_mask_mismatch", np_mask_mismatch)

        if use_lumetric:
            out_dir = os.path.join(args.out, f"lumetric_{name}")
            lpx, lpy, lvalid, ldt, incons = run_lumetric(args.lumetric, cdir, out_dir)
            both = lvalid & cv_valid
            nb = int(np.count_nonzero(both))
            exact = both & (lpx == cpx) & (lpy == cpy)
            near = both & (np.abs(lpx - cpx) <= 1) & (np.abs(lpy - cpy) <= 1)
            dmax = float(max(np.abs(lpx - cpx)[both].max(), np.abs(lpy - cpy)[both].max())) if nb else None
            pr.update({
                "lumetric_valid": int(np.count_nonzero(lvalid)),
                "both_valid": nb,
                "agree_exact_pct": pct(np.count_nonzero(exact), nb),
                "agree_within_1_pct": pct(np.count_nonzero(near), nb),
                "max_abs_diff_px": dmax,
                "lumetric_only_valid": int(np.count_nonzero(lvalid & ~cv_valid)),
                "opencv_only_valid": int(np.count_nonzero(cv_valid & ~lvalid)),
                "status_nan_inconsistent": incons,
                "lumetric_cli_seconds": ldt[0],
                "lumetric_decode_best_s": ldt[1],
                "polygon_lumetric_valid_pct": pct(np.count_nonzero(lvalid & inside), n_in),
                "polygon_lumetric_valid_dark_pct": pct(np.count_nonzero(lvalid & dark),
                                                       np.count_nonzero(dark)),
            })
            add("lumetric_valid", pr["lumetric_valid"])
            add("both_valid", nb)
            add("agree_exact", int(np.count_nonzero(exact)))
            add("poly_lumetric_valid", int(np.count_nonzero(lvalid & inside)))
            add("dark_lumetric_valid", int(np.count_nonzero(lvalid & dark)))
        results["poses"][name] = pr
        a = pr["polygon"]
        print(f"  OpenCV valid {pr['opencv_valid']} / {h * w} ({pct(pr['opencv_valid'], h * w):.2f} %); "
              f"in polygon {a['all']['opencv_valid_pct']:.2f} % "
              f"(dark squares {a['dark_squares']['opencv_valid_pct']:.2f} %, "
              f"bright {a['bright_squares']['opencv_valid_pct']:.2f} %); "
              f"numpy vs getProjPixel: agree {pr['numpy_vs_opencv_agree_pct']:.4f} %, "
              f"mask mismatches {np_mask_mismatch}, fast==ref {same_fast}", flush=True)
        if use_lumetric:
            print(f"  lumetric valid {pr['lumetric_valid']}, both {pr['both_valid']}, "
                  f"exact agreement {pr['agree_exact_pct']:.4f} %, in polygon {pr['polygon_lumetric_valid_pct']:.2f} %")

    results["overall"] = {
        "opencv_valid_pct": pct(totals["opencv_valid"], totals["pixels"]),
        "polygon_opencv_valid_pct": pct(totals["poly_opencv_valid"], totals["poly_pixels"]),
        "polygon_dark_opencv_valid_pct": pct(totals["dark_opencv_valid"], totals["dark_pixels"]),
        "numpy_vs_opencv_agree_pct": pct(totals["np_agree"], totals["np_both"]),
        "numpy_vs_opencv_mask_mismatch": totals["np_mask_mismatch"],
    }
    if use_lumetric:
        results["overall"].update({
            "lumetric_valid_pct": pct(totals["lumetric_valid"], totals["pixels"]),
            "agree_exact_pct": pct(totals["agree_exact"], totals["both_valid"]),
            "polygon_lumetric_valid_pct": pct(totals["poly_lumetric_valid"], totals["poly_pixels"]),
            "polygon_dark_lumetric_valid_pct": pct(totals["dark_lumetric_valid"], totals["dark_pixels"]),
        })

    # ------------------------------------------------------------------ timings
    if timing_frames is None:
        timing_frames = load_frames(capture_dir(args.data, args.timing_pose))
    f = timing_frames
    h, w = f[0].shape
    mpx = w * h / 1e6
    pattern = cv2.structured_light.GrayCodePattern_create(PROJ_W, PROJ_H)
    pattern.setBlackThreshold(BLACK_THR)
    pattern.setWhiteThreshold(WHITE_THR)
    pats = f[:N_PATTERN]
    ok, _ = pattern.decode([pats, pats], None, [f[BLACK_IDX], f[BLACK_IDX]], [f[WHITE_IDX], f[WHITE_IDX]],
                           cv2.structured_light.DECODE_3D_UNDERWORLD)
    if not ok:
        sys.exit("GrayCodePattern.decode returned False")
    print(f"timing on capture_{args.timing_pose}, best of {args.runs} ...", flush=True)
    t_cv = best_of(lambda: pattern.decode([pats, pats], None, [f[BLACK_IDX], f[BLACK_IDX]],
                                          [f[WHITE_IDX], f[WHITE_IDX]],
                                          cv2.structured_light.DECODE_3D_UNDERWORLD), args.runs)
    t_np = best_of(lambda: numpy_decode(f), args.runs)
    t_npf = best_of(lambda: numpy_decode_fast(f), args.runs)
    t_load = best_of(lambda: load_frames(capture_dir(args.data, args.timing_pose)), 3)
    timing = {
        "pose": f"capture_{args.timing_pose}", "runs": args.runs, "camera_mpx": mpx,
        "opencv_decode_stereo_s": t_cv, "opencv_decode_mpx_per_s": 2 * mpx / t_cv,
        "numpy_decode_s": t_np, "numpy_decode_mpx_per_s": mpx / t_np,
        "numpy_decode_fast_s": t_npf, "numpy_decode_fast_mpx_per_s": mpx / t_npf,
        "cv2_png_load_42_frames_s": t_load,
        "load_average_1min_after": os.getloadavg()[0],
        "cpu_count": os.cpu_count(),
    }
    if use_lumetric:
        pose_r = results["poses"].get(f"capture_{args.timing_pose}", {})
        timing["lumetric_cli_s"] = pose_r.get("lumetric_cli_seconds")
        timing["lumetric_decode_best_s"] = pose_r.get("lumetric_decode_best_s")
        if timing["lumetric_decode_best_s"]:
            timing["lumetric_decode_mpx_per_s"] = mpx / timing["lumetric_decode_best_s"]
            timing["lumetric_over_opencv_per_camera"] = timing["lumetric_decode_mpx_per_s"] / timing[
                "opencv_decode_mpx_per_s"]
    results["timing"] = timing

    md = markdown(results, args)
    print()
    print(md)
    with open(os.path.join(args.out, "compare.md"), "w") as fh:
        fh.write(md)
    with open(os.path.join(args.out, "compare.json"), "w") as fh:
        json.dump(results, fh, indent=2)
        fh.write("\n")
    print(f"wrote {args.out}/compare.md and {args.out}/compare.json")


def strong_all(frames):
    stack = np.stack(frames[:N_PATTERN]).astype(np.int16)
    return (np.abs(stack[0::2] - stack[1::2]) >= WHITE_THR).all(axis=0)


def markdown(r, args):
    L = []
    lum = r["lumetric"]
    L.append(f"Gray-code decode, procam-graycode-kamino410 (1280x1024 camera, 1024x768 projector), "
             f"black threshold {r['black_threshold']}, white threshold {r['white_threshold']}. "
             f"OpenCV {r['opencv_version']} (opencv-contrib-python), numpy {r['numpy_version']}.")
    L.append("")
    head = "| pose | OpenCV valid % | in board polygon: OpenCV valid % | dark squares % | bright squares % |"
    sep = "|---|---:|---:|---:|---:|"
    if lum:
        head += " lumetric valid % | both valid | exact agreement % | polygon: lumetric valid % |"
        sep += "---:|---:|---:|---:|"
    L += [head, sep]
    for name, p in r["poses"].items():
        a = p["polygon"]
        row = (f"| {name} | {pct(p['opencv_valid'], p['pixels']):.2f} | {a['all']['opencv_valid_pct']:.2f} | "
               f"{a['dark_squares']['opencv_valid_pct']:.2f} | {a['bright_squares']['opencv_valid_pct']:.2f} |")
        if lum:
            row += (f" {pct(p['lumetric_valid'], p['pixels']):.2f} | {p['both_valid']} | "
                    f"{p['agree_exact_pct']:.4f} | {p['polygon_lumetric_valid_pct']:.2f} |")
        L.append(row)
    o = r["overall"]
    row = (f"| all | {o['opencv_valid_pct']:.2f} | {o['polygon_opencv_valid_pct']:.2f} | "
           f"{o['polygon_dark_opencv_valid_pct']:.2f} | |")
    if lum:
        row += (f" {o['lumetric_valid_pct']:.2f} | | {o['agree_exact_pct']:.4f} | "
                f"{o['polygon_lumetric_valid_pct']:.2f} |")
    L.append(row)
    L.append("")
    t = r["timing"]
    L.append(f"Timing, {t['pose']}, frames in memory, best of {t['runs']} "
             f"({t['camera_mpx']:.2f} Mpx per camera; 1-min load average {t['load_average_1min_after']:.1f} "
             f"on {t['cpu_count']} CPUs):")
    L.append("")
    L.append("| decoder | seconds | camera Mpx/s |")
    L.append("|---|---:|---:|")
    L.append(f"| OpenCV GrayCodePattern.decode (stereo, 2 cameras, DECODE_3D_UNDERWORLD) | "
             f"{t['opencv_decode_stereo_s']:.3f} | {t['opencv_decode_mpx_per_s']:.2f} |")
    L.append(f"| numpy vectorised (stacked) | {t['numpy_decode_s']:.3f} | {t['numpy_decode_mpx_per_s']:.2f} |")
    L.append(f"| numpy vectorised (bit loop) | {t['numpy_decode_fast_s']:.3f} | "
             f"{t['numpy_decode_fast_mpx_per_s']:.2f} |")
    if lum and t.get("lumetric_decode_best_s"):
        L.append(f"| lumetric GrayCode::decode_into (frames in memory, rayon on all cores, best of 20) | "
                 f"{t['lumetric_decode_best_s']:.4f} | {t['lumetric_decode_mpx_per_s']:.1f} |")
        L.append(f"| ratio lumetric / OpenCV (camera Mpx/s, per camera) | | "
                 f"{t['lumetric_over_opencv_per_camera']:.0f}x |")
    if lum and t.get("lumetric_cli_s"):
        L.append(f"| lumetric decode CLI (wall, incl. PNG read + TIFF write) | {t['lumetric_cli_s']:.3f} | "
                 f"{t['camera_mpx'] / t['lumetric_cli_s']:.2f} |")
    L.append(f"| (for reference: cv2.imread of the 42 PNGs) | {t['cv2_png_load_42_frames_s']:.3f} | |")
    L.append("")
    L.append("Board polygon diagnostics (OpenCV rules; dark/bright squares split by Otsu on the white frame):")
    L.append("")
    L.append("| pose | dark: white-black p5/p50 | dark: fail black thr % | dark: fail white thr % | "
             "bright: fail white thr % | homography fit residual p50/p95 px | "
             "no thresholds: dark within 1 px of plane % | bright within 1 px % |")
    L.append("|---|---:|---:|---:|---:|---:|---:|---:|")
    for name, p in r["poses"].items():
        a = p["polygon"]
        d, b = a["dark_squares"], a["bright_squares"]
        pc = p["plane_check"] or {}
        res = pc.get("fit_residual_px_p50_p95", [float("nan")] * 2)
        L.append(f"| {name} | {d['white_minus_black_p5_p50'][0]:.0f}/{d['white_minus_black_p5_p50'][1]:.0f} | "
                 f"{d['fail_black_thr_pct']:.1f} | {d['fail_white_thr_pct']:.1f} | {b['fail_white_thr_pct']:.1f} | "
                 f"{res[0]:.2f}/{res[1]:.2f} | {pc.get('no_threshold_within_1px_pct_dark_squares', float('nan')):.1f} | "
                 f"{pc.get('no_threshold_within_1px_pct_bright_squares', float('nan')):.1f} |")
    L.append("")
    L.append("Threshold sweep, valid % inside the board polygon (all / dark squares / bright squares):")
    L.append("")
    sweep0 = next(iter(r["poses"].values()))["threshold_sweep"]
    L.append("| pose | " + " | ".join(f"b{s['black_thr']} w{s['white_thr']}" for s in sweep0) + " |")
    L.append("|---|" + "---:|" * len(sweep0))
    for name, p in r["poses"].items():
        L.append(f"| {name} | " + " | ".join(
            f"{s['polygon_pct']:.0f}/{s['dark_pct']:.0f}/{s['bright_pct']:.0f}" for s in p["threshold_sweep"]) + " |")
    L.append("")
    L.append(f"numpy decoder vs getProjPixel+shadow mask: {o['numpy_vs_opencv_agree_pct']:.4f} % exact agreement "
             f"on pixels valid in both, {o['numpy_vs_opencv_mask_mismatch']} validity mismatches (all poses).")
    L.append("")
    return "\n".join(L)


if __name__ == "__main__":
    main()
