#!/usr/bin/env python3
"""Times a numpy shift-and-sum reconstruction (reference peer for lumetric::integral).

Set (the same as crates/lumetric/benches/integral.rs, built from the same
closed-form texture, so no data is exchanged): 81 views on a 9x9 grid of
1 cm pitch, 512x512 float32, f = 50 mm, pixel 5 um, reference the centre view,
a textured plane at 37.3 m (2.681 px of disparity per grid step);
view k = row*9 + column at X = (column-4)*pitch, Y = (row-4)*pitch has the image
tex(u + X*d, v + Y*d), d = f/(c*z).

numpy reconstruction (float32, vectorised per view over the whole image, the
rules of crates/lumetric/src/integral/reconstruct.rs): view k samples reference
pixel (x, y) at (x, y) + o_k, o_k = -(X_k - X_ref, Y_k - Y_ref)*f/(c*z); a sample
counts when it lies in [0, w-1]x[0, h-1]; bilinear interpolation with the
right/bottom neighbour clamped to the last column/row; R = sum / overlap, NaN
where the overlap is 0. The offset is the same for every pixel, so each view
is four slices of its (edge-padded, padded once outside the timing) image
with constant weights, added over its valid rectangle. Single-threaded.

Timings: one plane at 37.3 m (median of --runs), and a focal stack of 64
ranges 25..60 m (run in full unless --stack-sample N is given, then N ranges
are timed and the figure is extrapolated to 64; the output says which).
Mpx/s counts output pixels x views per second, as the Rust bench does.

Run:
    /tmp/peers/bin/python scripts/integral_numpy_compare.py --runs 5
Rust figures:
    cargo bench -p lumetric --bench integral -- --warm-up-time 1 --measurement-time 3
"""

import argparse
import os
import statistics
import time

os.environ.pop("OPENBLAS_CORETYPE", None)
os.environ.pop("OPENBLAS_L2_SIZE", None)
import numpy as np  # noqa: E402

SIZE, GRID, PITCH_M, FOCAL_M, PIXEL_M, PLANE_M = 512, 9, 0.01, 0.05, 5e-6, 37.3


def tex(x, y):
    return (0.5 + 0.25 * np.sin(0.21 * x + 0.6 * np.sin(0.033 * y)) * np.cos(0.17 * y + 0.4)
            + 0.2 * np.sin(0.047 * x - 0.061 * y))


def grid_set():
    d = FOCAL_M / PIXEL_M / PLANE_M
    v, u = np.mgrid[0:SIZE, 0:SIZE].astype(np.float64)
    positions, images = [], []
    for j in range(GRID):
        for i in range(GRID):
            p = ((i - 4.0) * PITCH_M, (j - 4.0) * PITCH_M)
            positions.append(p)
            images.append(tex(u + p[0] * d, v + p[1] * d).astype(np.float32))
    return np.array(positions), images, GRID * GRID // 2


def valid_interval(o, n):
    """Integers i in [0, n) with 0 <= i + o <= n - 1, as [lo, hi)."""
    lo = max(0, int(np.ceil(-o)))
    hi = min(n, int(np.floor(n - 1 - o)) + 1)
    return lo, max(lo, hi)


def reconstruct(padded, positions, ref, z, h, w):
    d = FOCAL_M / PIXEL_M / z
    acc = np.zeros((h, w), np.float32)
    cnt = np.zeros((h, w), np.uint16)
    for img, p in zip(padded, positions):
        ox, oy = -(p[0] - positions[ref][0]) * d, -(p[1] - positions[ref][1]) * d
        xa, xb = valid_interval(ox, w)
        ya, yb = valid_interval(oy, h)
        if xa >= xb or ya >= yb:
            continue
        ix, iy = int(np.floor(ox)), int(np.floor(oy))
        fx, fy = np.float32(ox - ix), np.float32(oy - iy)
        sx, sy = xa + ix, ya + iy
        nx, ny = xb - xa, yb - ya
        t0 = img[sy:sy + ny, sx:sx + nx]
        t1 = img[sy:sy + ny, sx + 1:sx + 1 + nx]
        b0 = img[sy + 1:sy + 1 + ny, sx:sx + nx]
        b1 = img[sy + 1:sy + 1 + ny, sx + 1:sx + 1 + nx]
        gx, gy = np.float32(1) - fx, np.float32(1) - fy
        acc[ya:yb, xa:xb] += (t0 * gx + t1 * fx) * gy + (b0 * gx + b1 * fx) * fy
        cnt[ya:yb, xa:xb] += 1
    with np.errstate(invalid="ignore", divide="ignore"):
        out = acc / cnt
    out[cnt == 0] = np.nan
    return out, cnt


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--runs", type=int, default=5, help="plane timings (median reported)")
    ap.add_argument("--stack-sample", type=int, default=0,
                    help="time only this many of the 64 ranges and extrapolate (0: all 64)")
    a = ap.parse_args()
    positions, images, ref = grid_set()
    h, w = images[0].shape
    # Edge padding by one column/row: the clamped right/bottom neighbour.
    padded = [np.pad(im, ((0, 1), (0, 1)), mode="edge") for im in images]
    views = len(images)

    r, cnt = reconstruct(padded, positions, ref, PLANE_M, h, w)
    truth = tex(*np.mgrid[0:SIZE, 0:SIZE][::-1].astype(np.float64)).astype(np.float32)
    inner = cnt == views
    print(f"check: in-focus plane vs texture, max |error| on full-overlap pixels "
          f"{np.nanmax(np.abs(r - truth)[inner]):.2e} ({inner.sum()} px)")

    times = []
    for _ in range(a.runs):
        t = time.perf_counter()
        reconstruct(padded, positions, ref, PLANE_M, h, w)
        times.append(time.perf_counter() - t)
    plane = statistics.median(times)
    mpx = h * w * views / plane / 1e6
    print(f"numpy plane ({views} views, {w}x{h}): median of {a.runs} {plane:.3f} s, {mpx:.1f} Mpx/s "
          f"(output px x views / s)")

    ranges = [25.0 + 35.0 * i / 63.0 for i in range(64)]
    sample = ranges if a.stack_sample <= 0 else ranges[:: max(1, 64 // a.stack_sample)][: a.stack_sample]
    t = time.perf_counter()
    for z in sample:
        reconstruct(padded, positions, ref, z, h, w)
    el = time.perf_counter() - t
    stack = el * 64 / len(sample)
    how = "timed in full" if len(sample) == 64 else f"{len(sample)} ranges timed, extrapolated x{64 / len(sample):g}"
    print(f"numpy focal stack of 64 ranges: {stack:.2f} s ({how}), "
          f"{h * w * views * 64 / stack / 1e6:.1f} Mpx/s")
    print(f"machine load (1/5/15 min): {os.getloadavg()}")
    print("Rust: cargo bench -p lumetric --bench integral -- --warm-up-time 1 --measurement-time 3")


if __name__ == "__main__":
    main()
