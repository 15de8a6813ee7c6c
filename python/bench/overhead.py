"""Overhead of the Python bindings: decoding kamino410 capture_0's 42 in-memory frames
through `lumetric.decode(frames, manifest)` vs the same library call from Rust (criterion,
python/benches/decode_overhead.rs: the frames one C-contiguous buffer lent as a FramesRef,
the codec configured from the manifest, `decode_configured`), in one run.

Run from the repository root, with the extension installed in the venv:
    python python/bench/overhead.py [--rounds 5]
    python python/bench/overhead.py --calls N   # N calls after one warm-up, nothing else
The second form is for instruction counts: `valgrind --tool=callgrind` of it with N = 2
and N = 0, against the same of python/benches/decode_calls.rs (the Rust side's calls).
Each round times the Python call (timeit, and process CPU time with time.process_time)
and runs the criterion bench once (wall, and process CPU time via iter_custom with
CLOCK_PROCESS_CPUTIME_ID: every thread, the same clock); the order alternates from round
to round so that a drifting load hits both sides alike. It prints, as JSON, both sides'
median per round, the per-round ratios Python / Rust with their min / median / max, the
Python call's user / system split and page faults per call (getrusage), a Fortran-ordered
copy of the frames (which must be copied) for contrast, and the load average.
"""

import argparse
import json
import os
import resource
import subprocess
import sys
import time
import timeit
from pathlib import Path

import numpy as np

import lumetric

ROOT = Path(__file__).resolve().parents[2]
CAPTURE = ROOT.parent / "shared" / "data" / "procam-graycode-kamino410" / "sample_data" / "capture_0"
MANIFEST = ROOT / "python" / "Cargo.toml"


def target_dir() -> Path:
    meta = subprocess.run(["cargo", "metadata", "--format-version", "1", "--no-deps", "--manifest-path", str(MANIFEST)],
                          check=True, capture_output=True, text=True)
    return Path(json.loads(meta.stdout)["target_directory"])


def rust_round_s(target: Path) -> dict:
    """One criterion run: its median wall and CPU seconds per call."""
    subprocess.run(["cargo", "bench", "--manifest-path", str(MANIFEST), "--bench", "decode_overhead", "--",
                    "--noplot", "--warm-up-time", "1", "--measurement-time", "4"],
                   check=True, stdout=sys.stderr, stderr=sys.stderr)
    out = {}
    for key, name in (("wall", "rust_decode_kamino410_capture_0"), ("cpu", "rust_decode_kamino410_capture_0_cpu")):
        est = target / "criterion" / "python_overhead" / name / "new" / "estimates.json"
        out[key] = json.loads(est.read_text())["median"]["point_estimate"] / 1e9
    return out


def python_round_s(frames, manifest, repeat=15) -> dict:
    """Median wall (timeit) and CPU (process_time) seconds per call, and getrusage per call."""
    call = lambda: lumetric.decode(frames, manifest)  # noqa: E731
    call()  # warm up
    wall = timeit.repeat(call, number=1, repeat=repeat)
    cpu = []
    r0 = resource.getrusage(resource.RUSAGE_SELF)
    for _ in range(repeat):
        c = time.process_time()
        call()
        cpu.append(time.process_time() - c)
    r1 = resource.getrusage(resource.RUSAGE_SELF)
    return {"wall": float(np.median(wall)), "cpu": float(np.median(cpu)),
            "user": (r1.ru_utime - r0.ru_utime) / repeat, "sys": (r1.ru_stime - r0.ru_stime) / repeat,
            "minflt": (r1.ru_minflt - r0.ru_minflt) / repeat}


def spread(v) -> dict:
    return {"min": float(np.min(v)), "median": float(np.median(v)), "max": float(np.max(v))}


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rounds", type=int, default=5, help="alternating Python / Rust rounds (default 5)")
    ap.add_argument("--calls", type=int, default=None,
                    help="only make this many calls after one warm-up (for callgrind), print getrusage per call")
    args = ap.parse_args()
    if not CAPTURE.is_dir():
        sys.exit(f"overhead: {CAPTURE} is absent")
    if args.rounds < 1:
        sys.exit(f"overhead: --rounds {args.rounds}, expected at least 1")
    cap = lumetric.load_capture(CAPTURE, layout="opencv-graycode", projector_size=(1024, 768))
    frames, manifest = cap.frames, cap.manifest
    if args.calls is not None:
        lumetric.decode(frames, manifest)
        r0 = resource.getrusage(resource.RUSAGE_SELF)
        for _ in range(args.calls):
            lumetric.decode(frames, manifest)
        r1 = resource.getrusage(resource.RUSAGE_SELF)
        n = max(args.calls, 1)
        print(json.dumps({"calls": args.calls,
                          "cpu_s_per_call": (r1.ru_utime + r1.ru_stime - r0.ru_utime - r0.ru_stime) / n,
                          "sys_s_per_call": (r1.ru_stime - r0.ru_stime) / n,
                          "page_faults_per_call": (r1.ru_minflt - r0.ru_minflt) / n}))
        return
    assert lumetric.frames_info(frames)["borrowed"], "C-contiguous frames must be lent"
    fortran = np.asfortranarray(frames)
    assert not lumetric.frames_info(fortran)["borrowed"]
    target = target_dir()
    load_before = os.getloadavg()
    py, rs = [], []
    for i in range(args.rounds):
        if i % 2 == 0:
            py.append(python_round_s(frames, manifest))
            rs.append(rust_round_s(target))
        else:
            rs.append(rust_round_s(target))
            py.append(python_round_s(frames, manifest))
    copied = float(np.median(timeit.repeat(lambda: lumetric.decode(fortran, manifest), number=1, repeat=5)))
    print(json.dumps({
        "frames": list(frames.shape),
        "rounds": args.rounds,
        "rust_wall_s": [r["wall"] for r in rs],
        "python_wall_s": [p["wall"] for p in py],
        "python_over_rust_wall": spread([p["wall"] / r["wall"] for p, r in zip(py, rs)]),
        "rust_cpu_s": [r["cpu"] for r in rs],
        "python_cpu_s": [p["cpu"] for p in py],
        "python_over_rust_cpu": spread([p["cpu"] / r["cpu"] for p, r in zip(py, rs)]),
        "python_user_s_per_call": spread([p["user"] for p in py]),
        "python_sys_s_per_call": spread([p["sys"] for p in py]),
        "python_page_faults_per_call": spread([p["minflt"] for p in py]),
        "python_fortran_copy_median_s": copied,
        "loadavg_before": load_before,
        "loadavg_after": os.getloadavg(),
    }, indent=2))


if __name__ == "__main__":
    main()
