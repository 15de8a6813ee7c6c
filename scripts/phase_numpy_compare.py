#!/usr/bin/env python3
"""Times a plain numpy phase decoder against lumetric's on the same frames (reference peer).

Data: `lumetric simulate --codec phase --scene demo --out <out>/capture`
(skipped if <out>/capture exists): 21 frames frame_00.png … frame_20.png,
1280x1024 8-bit grey, 3-step phase, vertical fringes, ladder 1, 2, 4, …, 64
fringes across the 1024-px projector axis; frame 3k+j is step j of ladder[k].

numpy decoder (float32, vectorised over the whole image, the rules of
crates/lumetric/src/codec/phase.rs):
  * δ_j = 2πj/N; S = Σ I_j sin δ_j, C = Σ I_j cos δ_j; φ = atan2(−S, C);
    B = (2/N)·√(S² + C²).
  * Temporal unwrapping: Φ_0 = φ_0; for k ≥ 1, e = (t_k/t_{k−1})·Φ_{k−1} − φ_k,
    m = round(e/2π) (ties to even), Φ_k = φ_k + 2πm, residual |e − 2πm|.
  * Status (lumetric's codes): 3 saturated (a sample is 255), 2 low contrast
    (B < 5 at some fringe count), 6 unwrap (largest residual > π/2),
    4 out of range (Φ_top outside [−64π, 64π)), else 0 valid.
  Timed best of --runs with the frames already in memory (a (21, H, W) uint8
  array); it returns the unwrapped top phase (NaN where invalid) and the status.
  Single-threaded; numpy's elementwise maths uses no BLAS.

lumetric: `lumetric decode <out>/capture --out <out>/decoded --repeat 20 --json`;
decode_best_s from decoded/decode.json is its best in-memory decode of the 20
(multi-threaded; it also computes the offset, modulation and projector
coordinate maps). Agreement is checked against decoded/phase.tiff (float32, NaN
where invalid) and decoded/status.png (0 = valid): pixels whose validity
differs, and max / RMS |Φ_numpy − Φ_lumetric| on pixels valid in both.
Lumetric's polynomial atan2 errs by < 2e-5 rad. Φ_top = φ_top + 2πm with an
integer m, so where both pick the same m the difference is that of φ_top alone
(a different m would show as a ≥ 2π jump); a few validity mismatches are
expected where a residual or B sits on its threshold (e.g. a residual of
exactly π/2 that the two atan2s round to either side).

Writes <out>/compare.md (markdown table for BENCHMARKS.md) and <out>/compare.json,
and prints the same table. The machine load (os.getloadavg) is noted.

Run with the peers venv (scripts/setup_peers.sh), with OPENBLAS_CORETYPE and
OPENBLAS_L2_SIZE unset (the script also drops them before importing numpy):
    env -u OPENBLAS_CORETYPE -u OPENBLAS_L2_SIZE /tmp/peers/bin/python \\
        scripts/phase_numpy_compare.py --lumetric target/release/lumetric \\
        --out /tmp/phase_compare --runs 5
"""

import argparse
import json
import os
import subprocess
import sys
import time

# OpenBLAS reads these when numpy loads it; make sure they are unset for the timing.
OPENBLAS_VARS = ("OPENBLAS_CORETYPE", "OPENBLAS_L2_SIZE")
OPENBLAS_WERE_SET = {v: os.environ.pop(v) for v in OPENBLAS_VARS if v in os.environ}

import cv2  # noqa: E402
import numpy as np  # noqa: E402

cv2.utils.logging.setLogLevel(cv2.utils.logging.LOG_LEVEL_ERROR)  # lumetric's TIFF tag 317 warning

STEPS = 3
LADDER = (1, 2, 4, 8, 16, 32, 64)
N_FRAMES = STEPS * len(LADDER)  # 21
MIN_MODULATION = 5.0
MAX_UNWRAP_RESIDUAL = np.pi / 2
SATURATED = 255

VALID, LOW_CONTRAST, SATURATED_CODE, OUT_OF_RANGE, UNWRAP = 0, 2, 3, 4, 6


def load_frames(cdir):
    frames = []
    for i in range(N_FRAMES):
        path = os.path.join(cdir, f"frame_{i:02d}.png")
        im = cv2.imread(path, cv2.IMREAD_UNCHANGED)
        if im is None:
            sys.exit(f"cannot read {path}")
        if im.dtype != np.uint8 or im.ndim != 2:
            sys.exit(f"{path}: expected 8-bit grey, got {im.dtype} {im.shape}")
        frames.append(im)
    return np.stack(frames)


def numpy_decode(frames, ladder=LADDER, steps=STEPS):
    """(Φ_top float32 with NaN where invalid, status uint8) of a (steps·len(ladder), H, W) uint8 stack."""
    f32 = np.float32
    tau = f32(2 * np.pi)
    delta = 2 * np.pi * np.arange(steps) / steps
    sin_d = np.sin(delta).astype(f32)
    cos_d = np.cos(delta).astype(f32)
    scale2 = f32(2.0 / steps) ** 2
    min_b2 = f32(MIN_MODULATION) ** 2

    saturated = (frames >= SATURATED).any(axis=0)
    low = np.zeros(frames.shape[1:], dtype=bool)
    worst = np.zeros(frames.shape[1:], dtype=f32)
    unwrapped = None
    for k, periods in enumerate(ladder):
        s = np.zeros(frames.shape[1:], dtype=f32)
        c = np.zeros(frames.shape[1:], dtype=f32)
        for j in range(steps):
            v = frames[steps * k + j].astype(f32)
            s += v * sin_d[j]
            c += v * cos_d[j]
        low |= (s * s + c * c) * scale2 < min_b2  # B² < min²
        phi = np.arctan2(-s, c)
        if k == 0:
            unwrapped = phi
            continue
        e = f32(periods / ladder[k - 1]) * unwrapped - phi
        m = np.rint(e * f32(1 / (2 * np.pi)))
        unwrapped = phi + tau * m
        np.maximum(worst, np.abs(e - tau * m), out=worst)

    top = f32(ladder[-1]) * f32(np.pi)
    inside = (unwrapped >= -top) & (unwrapped < top)
    status = np.full(frames.shape[1:], VALID, dtype=np.uint8)
    # Assigned from lowest to highest priority, as lumetric tests them in the other order.
    status[~inside] = OUT_OF_RANGE
    status[worst > f32(MAX_UNWRAP_RESIDUAL)] = UNWRAP
    status[low] = LOW_CONTRAST
    status[saturated] = SATURATED_CODE
    unwrapped[status != VALID] = np.nan
    return unwrapped, status


def load_str(load):
    return " / ".join(f"{x:.2f}" for x in load)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--lumetric", default="target/release/lumetric", help="lumetric binary")
    ap.add_argument("--out", default="/tmp/phase_compare", help="output folder")
    ap.add_argument("--runs", type=int, default=5, help="numpy decodes to take the best of")
    args = ap.parse_args()

    lumetric = os.path.abspath(args.lumetric)
    if not os.access(lumetric, os.X_OK):
        sys.exit(f"lumetric binary not found at {lumetric} (build it with cargo build --release)")
    os.makedirs(args.out, exist_ok=True)
    cdir = os.path.join(args.out, "capture")
    ddir = os.path.join(args.out, "decoded")

    if not os.path.isdir(cdir):
        subprocess.run([lumetric, "simulate", "--codec", "phase", "--scene", "demo", "--out", cdir], check=True)
    frames = load_frames(cdir)
    _, h, w = frames.shape
    mpx = h * w / 1e6

    load_start = os.getloadavg()
    numpy_decode(frames)  # warm-up
    times = []
    for _ in range(max(1, args.runs)):
        t = time.perf_counter()
        np_phase, np_status = numpy_decode(frames)
        times.append(time.perf_counter() - t)
    np_best = min(times)

    subprocess.run([lumetric, "decode", cdir, "--out", ddir, "--repeat", "20", "--json"],
                   check=True, stdout=subprocess.DEVNULL)
    load_end = os.getloadavg()
    with open(os.path.join(ddir, "decode.json")) as fh:
        summary = json.load(fh)
    lum_best = float(summary["decode_best_s"])
    lum_phase = cv2.imread(os.path.join(ddir, "phase.tiff"), cv2.IMREAD_UNCHANGED)
    lum_status = cv2.imread(os.path.join(ddir, "status.png"), cv2.IMREAD_UNCHANGED)
    if lum_phase is None or lum_status is None or lum_phase.shape != (h, w) or lum_status.shape != (h, w):
        sys.exit("cannot read lumetric's phase.tiff / status.png at the camera size")

    np_valid = np_status == VALID
    lum_valid = lum_status == VALID
    mismatch = int(np.count_nonzero(np_valid != lum_valid))
    status_mismatch = int(np.count_nonzero(np_status != lum_status))
    both = np_valid & lum_valid
    diff = np.abs(np_phase[both].astype(np.float64) - lum_phase[both].astype(np.float64))
    max_diff = float(diff.max()) if diff.size else float("nan")
    rms_diff = float(np.sqrt(np.mean(diff * diff))) if diff.size else float("nan")
    nonfinite = int(np.count_nonzero(~np.isfinite(lum_phase[both])))

    np_mpx_s = mpx / np_best
    lum_mpx_s = mpx / lum_best
    ratio = lum_mpx_s / np_mpx_s

    lines = [
        f"Phase decoding, {w}x{h} camera, {STEPS}-step, ladder {', '.join(map(str, LADDER))} "
        f"({N_FRAMES} frames in memory, `simulate --scene demo`); {os.cpu_count()} CPUs, "
        f"load average (1/5/15 min) {load_str(load_start)} before, {load_str(load_end)} after.",
        "",
        "| decoder | seconds | Mpx/s |",
        "|---|---:|---:|",
        f"| numpy {np.__version__} (float32, 1 thread, best of {len(times)}) | {np_best:.4f} | {np_mpx_s:.1f} |",
        f"| lumetric decode (best of {summary.get('decode_repeats', 20)}) | {lum_best:.4f} | {lum_mpx_s:.1f} |",
        "",
        f"Ratio lumetric/numpy (Mpx/s): {ratio:.1f}x",
        f"Validity mismatches: {mismatch} px ({100 * mismatch / (h * w):.4f} %); "
        f"status code mismatches: {status_mismatch} px; valid numpy {int(np_valid.sum())}, "
        f"lumetric {int(lum_valid.sum())}, both {int(both.sum())}.",
        f"|Φ_numpy − Φ_lumetric| on pixels valid in both: max {max_diff:.3g} rad, RMS {rms_diff:.3g} rad.",
    ]
    if nonfinite:
        lines.append(f"Warning: {nonfinite} pixels valid in status.png have a non-finite phase.tiff value.")
    if OPENBLAS_WERE_SET:
        lines.append(f"Note: {', '.join(OPENBLAS_WERE_SET)} were set and dropped before importing numpy.")
    text = "\n".join(lines) + "\n"
    print(text, end="")
    with open(os.path.join(args.out, "compare.md"), "w") as fh:
        fh.write(text)

    result = {
        "camera_size": [w, h],
        "steps": STEPS,
        "ladder": list(LADDER),
        "cpus": os.cpu_count(),
        "loadavg_before": list(load_start),
        "loadavg_after": list(load_end),
        "openblas_vars_dropped": sorted(OPENBLAS_WERE_SET),
        "numpy": {"version": np.__version__, "best_s": np_best, "runs_s": times, "mpx_per_s": np_mpx_s},
        "lumetric": {"binary": lumetric, "decode_best_s": lum_best, "mpx_per_s": lum_mpx_s,
                     "repeats": summary.get("decode_repeats")},
        "ratio_lumetric_over_numpy": ratio,
        "agreement": {
            "validity_mismatch_px": mismatch,
            "validity_mismatch_pct": 100 * mismatch / (h * w),
            "status_mismatch_px": status_mismatch,
            "valid_numpy": int(np_valid.sum()),
            "valid_lumetric": int(lum_valid.sum()),
            "valid_both": int(both.sum()),
            "max_abs_phase_diff_rad": max_diff,
            "rms_phase_diff_rad": rms_diff,
        },
    }
    with open(os.path.join(args.out, "compare.json"), "w") as fh:
        json.dump(result, fh, indent=2)


if __name__ == "__main__":
    main()
