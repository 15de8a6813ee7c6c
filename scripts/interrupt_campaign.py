#!/usr/bin/env python3
"""Interrupted runs (Python 3.11 standard library only).

Runs real lumetric commands (decode, reconstruct, patterns, integral
reconstruct, height) and kills each with SIGINT or SIGKILL at a random moment
(seeded), into a fresh --out or one holding a previous complete run's output.
Then checks:

after SIGINT   exit 130 (or 0 when the run finished first); no temporary file
               (.NAME.PID.N.tmp) or staging folder (.NAME.lumetric-PID-N) left
               anywhere; --out absent, or as it was before, or complete
after SIGKILL  never a half-written file under a final name: every file in
               --out parses completely (PNG, TIFF, PLY, JSON, TOML) and the
               lumetric-files.json record lists exactly what is there
always         the inputs are unchanged

  python3 scripts/interrupt_campaign.py --bin target/release/lumetric --runs 120 --seed 1
"""

from __future__ import annotations

import argparse
import collections
import hashlib
import json
import os
import random
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import lumetric_inputs as li  # noqa: E402

COMMANDS = {
    "decode": ({"cap": "cap_gray"}, ["decode", "cap", "--out", "out"], "dec_gray"),
    "decode-phase": ({"cap": "cap_phase"}, ["decode", "cap", "--out", "out"], "dec_phase"),
    "reconstruct": ({"dec": "dec_gray", "rig.toml": "cap_gray/rig.toml"},
                    ["reconstruct", "dec", "--rig", "rig.toml", "--obj", "--out", "out"], "rec_gray"),
    "patterns": ({}, ["patterns", "--projector", "1024x768", "--out", "out"], "pat_big"),
    "integral reconstruct": ({"set": "iset"}, ["integral", "reconstruct", "set/set.toml", "--stack", "0.5,5,24",
                                               "--out", "out"], "istack"),
    "height": ({"obj": "cap_phase", "ref": "cap_phase2"},
               ["height", "obj", "--reference", "ref", "--sensitivity-um-per-rad", "385.5", "--out", "out"], "height"),
}


def hashes(root: Path) -> dict[str, str]:
    if root.is_file():
        return {"": hashlib.sha256(root.read_bytes()).hexdigest()}
    return {os.path.relpath(p, root): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(root.rglob("*")) if p.is_file()}


def out_problems(out: Path) -> list[str]:
    """Why `out` is not a complete run's folder (empty list: it is)."""
    probs = []
    why = li.record_mismatch(out)
    if why:
        probs.append(f"record: {why}")
    for f in sorted(out.iterdir()):
        if f.is_file() and not li.is_temp_name(f.name):
            bad = li.file_complete(f)
            if bad:
                probs.append(f"{f.name}: {bad}")
    return probs


def build(lumetric: str, base: Path) -> None:
    base.mkdir(parents=True, exist_ok=True)

    def lum(*a: str) -> None:
        li.run(lumetric, list(a), base)

    lum("simulate", "--scene", "small", "--out", "cap_gray")
    lum("simulate", "--scene", "small", "--codec", "phase", "--out", "cap_phase")
    lum("simulate", "--scene", "small", "--codec", "phase", "--seed", "2", "--out", "cap_phase2")
    iset = base / "iset"
    iset.mkdir(exist_ok=True)
    views = []
    for k in range(9):
        li.write_png(iset / f"view_{k}.png", 160, 120, lambda x, y, s=12.0 * k: li.texture(x + s, y))
        views.append(f'[[view]]\nimage = "view_{k}.png"\nx_m = {0.005 * k}\n')
    (iset / "set.toml").write_text("focal_mm = 50.0\npixel_pitch_um = 10.0\n\n" + "\n".join(views))
    # The outputs a previous complete run leaves, to interrupt a run over them.
    for name, (inputs, argv, prev) in COMMANDS.items():
        if (base / prev).exists():
            continue
        tmp = base / f"_prev_{prev}"
        tmp.mkdir()
        for dst, src in inputs.items():
            s = base / src
            (shutil.copytree if s.is_dir() else shutil.copyfile)(s, tmp / dst)
        li.run(lumetric, argv, tmp)
        shutil.move(str(tmp / "out"), str(base / prev))
        shutil.rmtree(tmp)


def one_run(cfg, name: str, sig: int, delay: float, prefill: bool, idx: int) -> dict:
    inputs, argv, prev = COMMANDS[name]
    cdir = Path(tempfile.mkdtemp(prefix=f"i{idx}-", dir=cfg.work))
    for dst, src in inputs.items():
        s = cfg.base / src
        (shutil.copytree if s.is_dir() else shutil.copyfile)(s, cdir / dst)
    out = cdir / "out"
    if prefill:
        shutil.copytree(cfg.base / prev, out)
    before_in = {d: hashes(cdir / d) for d in inputs}
    before_out = hashes(out) if prefill else None
    env = {k: v for k, v in os.environ.items() if k != "RUST_BACKTRACE" and not k.startswith("LUMETRIC_LIMIT_")}
    p = subprocess.Popen([cfg.bin, *argv], cwd=cdir, stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
                         stderr=subprocess.PIPE, env=env)
    t0 = time.monotonic()
    interrupted = False
    try:
        p.wait(timeout=delay)
    except subprocess.TimeoutExpired:
        p.send_signal(sig)
        interrupted = True
    hung = False
    try:
        _, err = p.communicate(timeout=15)
    except subprocess.TimeoutExpired:
        hung = True
        p.kill()
        _, err = p.communicate()
    secs = time.monotonic() - t0
    rc = p.returncode
    problems: list[str] = []
    sname = "SIGINT" if sig == signal.SIGINT else "SIGKILL"
    if hung:
        problems.append("still running 15 s after SIGINT")
    for d, h in before_in.items():
        if hashes(cdir / d) != h:
            problems.append(f"input {d} changed")
    left = li.temp_leftovers(cdir)
    finished = rc == 0
    if sig == signal.SIGINT and not hung:
        if interrupted and rc not in (0, 130):
            problems.append(f"exit {rc} after SIGINT, expected 130: {err.decode(errors='replace').strip()[:200]}")
        if left:
            problems.append(f"temporary files left after SIGINT: {left[:5]}")
    if out.exists():
        if out.is_dir():
            now = hashes(out)
            unchanged = prefill and now == before_out
            if not unchanged:
                if not finished and sig == signal.SIGINT and not any(out.iterdir()):
                    problems.append("an empty --out folder after SIGINT")
                elif any(out.iterdir()) or finished:
                    problems.extend(out_problems(out))
        else:
            problems.append("--out is not a folder")
    elif finished:
        problems.append("exit 0 but no --out folder")
    shutil.rmtree(cdir, ignore_errors=True)
    return {"command": name, "signal": sname, "delay_s": round(delay, 3), "prefilled": prefill,
            "interrupted": interrupted and not finished, "returncode": rc, "seconds": round(secs, 3),
            "temp_leftovers": len(left), "problems": problems}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--bin", default=os.environ.get("LUMETRIC", "target/release/lumetric"))
    ap.add_argument("--runs", type=int, default=120)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--results", default="fuzz-results/interrupt")
    args = ap.parse_args()
    binary = shutil.which(args.bin) or args.bin
    if not Path(binary).is_file():
        print(f"error: {args.bin}: no lumetric binary (cargo build --release -p lumetric-cli)", file=sys.stderr)
        return 2

    class Cfg:
        pass

    cfg = Cfg()
    cfg.bin = str(Path(binary).resolve())
    shm = Path("/dev/shm")
    work = Path(tempfile.mkdtemp(prefix="lumetric-interrupt-", dir=shm if shm.is_dir() else None))
    cfg.base, cfg.work = work / "base", work / "runs"
    cfg.work.mkdir(parents=True)
    print(f"building base inputs in {cfg.base} ...", flush=True)
    build(cfg.bin, cfg.base)
    # How long each command takes uninterrupted: the kills land across that span.
    span = {}
    for name in COMMANDS:
        r = one_run(cfg, name, signal.SIGINT, 120.0, False, -1)
        span[name] = max(0.05, r["seconds"])  # the process alone, not the copying around it
        if r["problems"]:
            print(f"  uninterrupted {name}: {r['problems']}")
    print("uninterrupted durations: " + ", ".join(f"{k} {v:.2f} s" for k, v in span.items()), flush=True)
    rng = random.Random(args.seed)
    records = []
    names = list(COMMANDS)
    for i in range(args.runs):
        name = names[i % len(names)]
        sig = signal.SIGINT if rng.random() < 0.5 else signal.SIGKILL
        delay = rng.uniform(0.02, 0.95 * span[name])
        prefill = rng.random() < 0.35
        r = one_run(cfg, name, sig, delay, prefill, i)
        records.append(r)
        if r["problems"]:
            print(f"  run {i} {name} {r['signal']} at {delay:.2f} s{' over a previous run' if prefill else ''}: "
                  f"{'; '.join(r['problems'])[:300]}", flush=True)
    shutil.rmtree(work, ignore_errors=True)
    failed = [r for r in records if r["problems"]]
    table = collections.Counter((r["command"], r["signal"], "interrupted" if r["interrupted"] else "finished first")
                                for r in records)
    print("\nruns:")
    for (c, s, how), n in sorted(table.items()):
        bad = sum(1 for r in failed if (r["command"], r["signal"]) == (c, s) and
                  ("interrupted" if r["interrupted"] else "finished first") == how)
        print(f"  {c:<22} {s:<8} {how:<15} {n:>4}  {bad} failed")
    kinds = collections.Counter(p.split(":")[0] for r in failed for p in r["problems"])
    sigkill_temps = sum(r["temp_leftovers"] for r in records if r["signal"] == "SIGKILL")
    print(f"\nproblems by kind: {dict(kinds) or 'none'}")
    print(f"temporary files left after SIGKILL (cannot be cleaned up, never under a final name): {sigkill_temps}")
    res = Path(args.results)
    res.mkdir(parents=True, exist_ok=True)
    summary = {"seed": args.seed, "binary": cfg.bin, "runs": len(records), "failed": len(failed),
               "interrupted": sum(r["interrupted"] for r in records), "durations_s": span,
               "problems_by_kind": dict(kinds), "sigkill_temp_leftovers": sigkill_temps, "records": records}
    (res / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    print(f"summary: {res / 'summary.json'}")
    print(f"{len(records) - len(failed)} passed, {len(failed)} failed")
    return 0 if not failed else 1


if __name__ == "__main__":
    sys.exit(main())
