#!/usr/bin/env python3
"""Fuzz campaign over every `lumetric` command (Python 3.11 standard library only).

Builds valid base inputs with lumetric itself in a temporary folder, then runs
mutated input files (bytes, TOML values, PNG header fields, PFM and TIFF
headers, manifest paths) and mutated command-line values over every command,
each run with a timeout and an address-space limit, and classifies each run:

  ok        exit 0
  error     exit 1 with a one-line stderr message starting "error: " (<= 1000 chars)
  usage     exit 2 from the argument parser: "error: ..." then only its usual tail
  verdict   `measure` exit codes for FAIL / indeterminate (see VERDICT_CODES)
  panic     exit 101 or "panicked" in stderr
  abort     killed by a signal or aborted (stack overflow ...)
  timeout   longer than --timeout seconds
  memory    an allocation failed under the memory limit
  message   a failure whose stderr is several lines, over 1000 characters, or not "error: ..."
  exit-N    any other exit status
and after each run, whatever the exit status:
  input-changed   an input file's content changed (hash before/after) or an input vanished
  leftover        a temporary file (.NAME.PID.N.tmp) or staging folder (.NAME.lumetric-PID-N) remains
  empty-out       a failed run left an empty --out folder that was not there before
  partial-out     a failed run left files in an --out that was not there before
  mixed-out       a failed run changed an --out folder that existed before
  stale           a successful run's --out does not hold exactly what its lumetric-files.json lists
  incomplete      a successful run left an output file that does not parse completely

ok, error, usage and verdict pass; every other class fails. Each failing case is
saved under RESULTS/failures/CLASS/CASE/ (case.json with argv and the mutation,
stderr, the mutated files; the whole case folder when small) for reproduction.

  python3 scripts/fuzz_campaign.py --bin target/release/lumetric --seed 1
  python3 scripts/fuzz_campaign.py --quick          # smoke run, a few hundred cases
"""

from __future__ import annotations

import argparse
import collections
import hashlib
import json
import os
import random
import re
import resource
import shutil
import signal
import struct
import subprocess
import sys
import tempfile
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import lumetric_inputs as li  # noqa: E402

PASSING = {"ok", "error", "usage", "verdict"}
# `measure` exit codes that are verdicts, not failures (PASS is 0). Until issue 9's
# documented codes land, any of these with a verdict line on stdout counts as a verdict.
VERDICT_CODES = {2, 3, 4}

NUMBERS = [
    "0", "-0", "1", "-1", "2", "3", "255", "256", "65535", "65536", "2147483647", "2147483648", "-2147483649",
    "4294967295", "4294967296", "9223372036854775807", "9223372036854775808", "18446744073709551615",
    "18446744073709551616", "1e308", "-1e308", "1e309", "1e-308", "5e-324", "1e300", "-1e300", "1e9", "1e10",
    "0.0", "-0.0", "0.5", "nan", "NaN", "-nan", "inf", "-inf", "+inf", "Infinity", "1e", "0x10", "1_000",
    "99999999999999999999999999999999999999999", "9" * 400, "", " ", "abc", "1,2", "+5", " 7", "٣",
]
SIZES = ["0x0", "1x1", "1x0", "0x1", "65536x65536", "4294967295x48", "48x4294967295", "4294967296x2", "100000x100000",
         "-1x5", "5x-1", "1x", "x", "x5", "1024x768x3", "nanxnan", "1e9x1e9", "99999999999999999999x1", "3x2", ""]
LISTS = ["1,100,10000000", "0,0,0", "-1,-1,-1", "nan,nan,nan", "inf,1,2", "1e300,1e308,5", "1,2,18446744073709551616",
         "5,1,10", "1,1,1", "1", "", ",", "1,,2", "0.1,1e9,1000000000", "2,1", "1,2,3,4,5,6,7,8,9", "1e-300,1e-299"]
RECTS = ["0,0,0,0", "-1,-1,5,5", "4294967295,0,10,10", "18446744073709551615,0,2,2", "1,1,1e9,1", "0,0,100000,100000",
         "10,10", "0,0,1,1", "300,200,64,64", "9223372036854775807,9223372036854775807,2,2", "nan,0,4,4", "1,2,3"]
LIMIT_NAMES = ["frame_pixels", "capture_bytes", "views", "planes", "steps", "kernel_taps", "search_px", "text_bytes",
               "nesting", "bogus", ""]
LIMIT_VALUES = ["0", "1", "-1", "18446744073709551615", "18446744073709551616", "1e9", "nan", "", "x", "100"]
BAD_PATHS = ["", ".", "nonexistent", "nonexistent/deeper", "/etc/passwd", "/etc", "/dev/null", "/proc/self/status",
             "a" * 300, "../../../../etc/hostname"]
TEXT_VALUES = ['"../../etc/passwd"', '"/etc/hostname"', '""', '"."', '"nonexistent.png"', '"frame_00.png"',
               '"' + "x" * 5000 + '"', "true", "false", "[]", "{}", '"\\u0000"', "[1, 2]", '"gray"', '"phase"',
               '"sinus-cgc"', '"x"', '"y"', '"white"', '"black"']
INTERESTING_U32 = [0, 1, 2, 255, 256, 65535, 65536, 46341, 12000, 0x7FFFFFFF, 0x80000000, 0xFFFFFFFF]


# ----------------------------------------------------------------- scenarios

class Scenario:
    """One command with valid base inputs: what to copy into a case folder, the argv
    (paths relative to the case folder, the run's working folder), the mutable files
    (glob patterns relative to the case folder) and the --out kind."""

    def __init__(self, name, command, inputs, argv, mutable=(), out="out", out_kind="dir", weight=1.0,
                 prefill=None, argv_only=False):
        self.name, self.command, self.inputs, self.argv = name, command, inputs, argv
        self.mutable, self.out, self.out_kind, self.weight = list(mutable), out, out_kind, weight
        self.prefill, self.argv_only = prefill, argv_only


CAP = [("cap/capture.toml", "text", 5), ("cap/frame_*.png", "png", 3)]


def scenarios() -> list[Scenario]:
    S = Scenario
    return [
        S("patterns-gray", "patterns", {}, ["patterns", "--projector", "32x16", "--out", "out"], argv_only=True),
        S("patterns-phase", "patterns", {}, ["patterns", "--codec", "phase", "--steps", "3", "--ladder", "1,2,4",
                                             "--projector", "64x8", "--axes", "x", "--out", "out"], argv_only=True),
        S("patterns-lut", "patterns", {"lut.toml": "resp/lut.toml"},
          ["patterns", "--projector", "32x16", "--lut", "lut.toml", "--out", "out"], [("lut.toml", "text", 1)]),
        S("decode-gray", "decode", {"cap": "cap_gray"}, ["decode", "cap", "--out", "out"], CAP, weight=3,
          prefill="dec_phase"),
        S("decode-phase", "decode", {"cap": "cap_phase"},
          ["decode", "cap", "--out", "out", "--shadow", "20", "--contrast", "3", "--min-modulation", "4"], CAP,
          weight=2, prefill="dec_gray"),
        S("decode-layout", "decode", {"cap": "layout_gray"},
          ["decode", "cap", "--layout", "opencv-graycode", "--projector", "32x16", "--out", "out"],
          [("cap/pattern_*.png", "png", 1)]),
        S("decode-global", "decode", {"cap": "cap_gray"}, ["decode", "cap", "--global-ratio", "0.5", "--repeat", "1",
                                                            "--out", "out", "--json"], CAP),
        S("reconstruct", "reconstruct", {"dec": "dec_gray", "rig.toml": "cap_gray/rig.toml"},
          ["reconstruct", "dec", "--rig", "rig.toml", "--out", "out"],
          [("rig.toml", "text", 4), ("dec/capture.toml", "text", 1), ("dec/proj_x.tiff", "tiff", 2),
           ("dec/proj_y.tiff", "tiff", 1), ("dec/status.png", "png", 1), ("dec/texture.tiff", "tiff", 1),
           ("dec/lumetric-files.json", "text", 1)], weight=3, prefill="rec_gray"),
        S("reconstruct-opencv", "reconstruct", {"dec": "dec_gray", "rig.yml": "@fs_yaml", "rig.xml": "@fs_xml"},
          ["reconstruct", "dec", "--rig", "rig.yml", "--projector-size", "256x192", "--method", "column",
           "--z-range-mm", "100,2000", "--max-edge-ratio", "4", "--max-ray-gap-mm", "1", "--obj", "--out", "out"],
          [("rig.yml", "text", 3)], weight=2),
        S("reconstruct-xml", "reconstruct", {"dec": "dec_gray", "rig.xml": "@fs_xml"},
          ["reconstruct", "dec", "--rig", "rig.xml", "--projector-size", "256x192", "--ascii", "--out", "out"],
          [("rig.xml", "text", 3)], weight=2),
        S("height", "height", {"obj": "cap_phase", "ref": "cap_phase2"},
          ["height", "obj", "--reference", "ref", "--sensitivity-um-per-rad", "385.5", "--sigma-i", "1", "--out",
           "out"], [("obj/capture.toml", "text", 2), ("ref/frame_*.png", "png", 1)], weight=2, prefill="height"),
        S("height-map", "height", {"obj": "cap_phase", "ref": "cap_phase2", "sens.tiff": "sens/sensitivity.tiff",
                                   "noise": "noise"},
          ["height", "obj", "--reference", "ref", "--sensitivity-map", "sens.tiff", "--noise-frames", "noise",
           "--out", "out"], [("sens.tiff", "tiff", 3), ("noise/n_*.png", "png", 1)]),
        S("height-fit", "height", {"obj": "cap_phase", "ref": "cap_phase2", "sens.json": "sens/sensitivity.json"},
          ["height", "obj", "--reference", "ref", "--sensitivity-fit", "sens.json", "--seed-estimator", "--out", "out"],
          [("sens.json", "text", 2)]),
        S("measure", "measure", {"h": "height"},
          ["measure", "h", "--a", "10,10,20,20", "--b", "150,120,20,20", "--k", "3", "--nominal-um", "300",
           "--tolerance-um", "50"], [("h/height.tiff", "tiff", 2), ("h/sigma.tiff", "tiff", 1),
                                    ("h/height.json", "text", 1)], out=None, out_kind=None),
        S("measure-series", "measure", {"h": "height", "h2": "height"},
          ["measure", "h", "h2", "--a", "5,5", "--b", "100,100,8,8", "--reference-um", "315", "--json"],
          [("h2/height.tiff", "tiff", 1)], out=None, out_kind=None),
        S("calibrate-response", "calibrate response", {"levels": "levels"},
          ["calibrate", "response", "levels", "--projector", "64x48", "--out", "out"],
          [("levels/level_*.png", "png", 1)]),
        S("calibrate-response-sim", "calibrate response", {}, ["calibrate", "response", "--simulate", "--out", "out"],
          argv_only=True, weight=0.3),
        S("calibrate-sensitivity", "calibrate sensitivity", {"a": "cap_phase2", "b": "cap_phase"},
          ["calibrate", "sensitivity", "a", "b", "--heights-mm", "0,0.5", "--out", "out"],
          [("a/capture.toml", "text", 2), ("b/frame_*.png", "png", 1)]),
        S("calibrate-camera", "calibrate camera", {"board": "board"},
          ["calibrate", "camera", "board", "--board", "7x5", "--square", "10", "--out", "out"],
          [("board/board_*.png", "png", 1)], weight=1),
        S("calibrate-rig", "calibrate rig", {"pose": "cap_gray", "board": "board"},
          ["calibrate", "rig", "pose", "--board", "7x5", "--square", "10", "--window", "20", "--camera-views", "board",
           "--out", "out"], [("pose/capture.toml", "text", 1)], weight=0.5),
        S("integral-reconstruct", "integral reconstruct", {"set": "iset"},
          ["integral", "reconstruct", "set/set.toml", "--range-m", "1,2", "--out", "out"],
          [("set/set.toml", "text", 5), ("set/view_*.png", "png", 1)], weight=2),
        S("integral-stack", "integral reconstruct", {"set": "iset"},
          ["integral", "reconstruct", "set/set.toml", "--stack", "0.5,5,4", "--integer-shifts", "--out", "out"],
          [("set/set.toml", "text", 2)]),
        S("integral-range", "integral range", {"set": "iset"},
          ["integral", "range", "set/set.toml", "--template", "10,10,16,16", "--z-range", "0.5,5", "--steps", "16",
           "--out", "out"], [("set/set.toml", "text", 2)]),
        S("integral-rangemap", "integral rangemap", {"set": "iset"},
          ["integral", "rangemap", "set/set.toml", "--z-range", "0.5,5", "--min-segment-px", "20", "--smooth-px", "1",
           "--h-fraction", "0.1", "--max-segments", "16", "--out", "out"], [("set/set.toml", "text", 2)]),
        S("integral-corrections", "integral corrections", {"set": "iset"},
          ["integral", "corrections", "set/set.toml", "--target", "10,10,16,16", "--range-m", "2", "--search-px", "2",
           "--out", "corrected.toml"], [("set/set.toml", "text", 2)], out="corrected.toml", out_kind="file"),
        S("integral-hci", "integral reconstruct", {"hci": "hci"},
          ["integral", "reconstruct", "hci", "--preset", "hci-row", "--range-m", "8", "--out", "out"],
          [("hci/parameters.cfg", "text", 3), ("hci/gt_disp_lowres.pfm", "pfm", 3), ("hci/input_Cam04*.png", "png", 1)]),
        S("integral-vcr", "integral range", {"vcr": "vcr"},
          ["integral", "range", "vcr", "--preset", "vcr", "--template", "4,4,8,8", "--z-range", "0.5,5", "--steps",
           "8", "--out", "out"], [("vcr/*_2.png", "png", 1)]),
        S("simulate", "simulate", {}, ["simulate", "--scene", "small", "--seed", "3", "--noiseless", "--out", "out"],
          argv_only=True),
        S("simulate-qc", "simulate", {}, ["simulate", "--scene", "qc-reference", "--codec", "phase", "--stage-mm", "0.1",
                                          "--out", "out"], argv_only=True, weight=0.3),
        S("simulate-lut", "simulate", {"lut.toml": "resp/lut.toml"},
          ["simulate", "--scene", "small", "--lut", "lut.toml", "--out", "out"], [("lut.toml", "text", 1)]),
        # demo is slow (15-35 s): only values that must be refused at once are tried.
        S("demo", "demo", {}, ["demo", "--phase", "--repeats", "2", "--out", "out"], argv_only=True, weight=0.15),
    ]


# ----------------------------------------------------------------- mutation

def mutate_text(rng: random.Random, data: bytes) -> tuple[bytes, str]:
    text = data.decode("utf-8", "replace")
    lines = text.split("\n")
    op = rng.choice(["number"] * 6 + ["value"] * 3 + ["dropline", "dupline", "manylines", "nest", "flip", "truncate",
                                                       "unknownkey", "garbage", "empty", "megabyte"])
    if op == "number":
        spans = [m.span() for m in re.finditer(r"-?\d+(\.\d+)?([eE][+-]?\d+)?", text)]
        if spans:
            a, b = rng.choice(spans)
            v = rng.choice(NUMBERS[:-8])
            return (text[:a] + v + text[b:]).encode(), f"number {text[a:b]!r} -> {v[:40]!r}"
        op = "value"
    if op == "value":
        spans = [m.span(1) for m in re.finditer(r"=\s*(\"[^\"\n]*\"|[^\n#]+)", text)]
        if spans:
            a, b = rng.choice(spans)
            v = rng.choice(TEXT_VALUES + NUMBERS[:20])
            return (text[:a] + v + text[b:]).encode(), f"value {text[a:b][:40]!r} -> {v[:40]!r}"
        op = "flip"
    if op == "dropline" and len(lines) > 1:
        i = rng.randrange(len(lines))
        return "\n".join(lines[:i] + lines[i + 1:]).encode(), f"drop line {i + 1}"
    if op in ("dupline", "manylines") and lines:
        i = rng.randrange(len(lines))
        n = 2 if op == "dupline" else rng.choice([100, 10000, 50000])
        return "\n".join(lines[:i] + [lines[i]] * n + lines[i + 1:]).encode(), f"line {i + 1} x{n}"
    if op == "nest":
        at = rng.randrange(len(text) + 1)
        o = rng.choice(["[", "{", "[[a]]\n", "a = [", "<a>"])
        n = rng.choice([100, 5000, 50000])
        return (text[:at] + o * n + text[at:]).encode(), f"nest {o!r} x{n} at {at}"
    if op == "truncate":
        at = rng.randrange(len(data) + 1)
        return data[:at], f"truncate at {at}"
    if op == "unknownkey":
        return (text + "\nbogus_key = 1\n").encode(), "unknown key"
    if op == "garbage":
        at = rng.randrange(len(data) + 1)
        return data[:at] + b"\xff\xfe\x00" + data[at:], f"invalid UTF-8 at {at}"
    if op == "empty":
        return b"", "empty file"
    if op == "megabyte":
        rep = max(1, (1 << 20) // max(1, len(data)))
        return (data + b"\n") * rep, f"repeated to {rep * (len(data) + 1)} bytes"
    b = bytearray(data)
    for _ in range(rng.randint(1, 8)):
        if b:
            b[rng.randrange(len(b))] ^= 1 << rng.randrange(8)
    return bytes(b), "bit flips"


_ZERO_PNG: dict[tuple[int, int], bytes] = {}


def zero_png(w: int, h: int) -> bytes:
    """An all-zero grey PNG, small on disk, huge in memory."""
    if (w, h) not in _ZERO_PNG:
        import zlib

        row = b"\x00" * (w + 1)
        comp = zlib.compressobj(9)
        body = b"".join(comp.compress(row) for _ in range(h)) + comp.flush()

        def chunk(kind: bytes, d: bytes) -> bytes:
            return struct.pack(">I", len(d)) + kind + d + struct.pack(">I", zlib.crc32(kind + d) & 0xFFFFFFFF)

        _ZERO_PNG[(w, h)] = (b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", struct.pack(">IIBBBBB", w, h, 8, 0, 0, 0, 0))
                             + chunk(b"IDAT", body) + chunk(b"IEND", b""))
    return _ZERO_PNG[(w, h)]


def mutate_png(rng: random.Random, data: bytes) -> tuple[bytes, str]:
    b = bytearray(data)
    op = rng.choice(["width", "height", "depth", "ctype", "both", "flip", "flipcrc", "truncate", "zero", "other",
                     "empty", "interlace"])
    if op in ("width", "height", "both") and len(b) >= 24:
        v = rng.choice(INTERESTING_U32)
        if op in ("width", "both"):
            b[16:20] = struct.pack(">I", v)
        if op in ("height", "both"):
            b[20:24] = struct.pack(">I", v if op == "height" else rng.choice(INTERESTING_U32))
        li.fix_png_crcs(b)
        return bytes(b), f"IHDR {op} -> {v}"
    if op == "depth" and len(b) > 24:
        b[24] = rng.choice([0, 1, 2, 4, 8, 16, 3, 255])
        li.fix_png_crcs(b)
        return bytes(b), f"bit depth {b[24]}"
    if op == "ctype" and len(b) > 25:
        b[25] = rng.choice([0, 1, 2, 3, 4, 6, 7])
        li.fix_png_crcs(b)
        return bytes(b), f"colour type {b[25]}"
    if op == "interlace" and len(b) > 28:
        b[28] = rng.choice([1, 2, 255])
        li.fix_png_crcs(b)
        return bytes(b), f"interlace {b[28]}"
    if op in ("flip", "flipcrc") and b:
        for _ in range(rng.randint(1, 16)):
            b[rng.randrange(len(b))] ^= 1 << rng.randrange(8)
        if op == "flipcrc":
            li.fix_png_crcs(b)
        return bytes(b), op
    if op == "truncate":
        at = rng.randrange(len(b) + 1)
        return bytes(b[:at]), f"truncate at {at}"
    if op == "zero":
        w, h = rng.choice([(12000, 12000), (46341, 46341), (100000, 1), (1, 100000), (20000, 20000)])
        return zero_png(w, h), f"all-zero {w}x{h} PNG"
    if op == "other":
        return rng.choice([b"BM" + b"\x00" * 60, b"II*\x00" + b"\x00" * 20, b"GIF89a", b"\xff\xd8\xff\xe0"]), "other format"
    return b"", "empty file"


def mutate_tiff(rng: random.Random, data: bytes) -> tuple[bytes, str]:
    b = bytearray(data)
    op = rng.choice(["tag", "tag", "flip", "truncate", "empty", "offset"])
    if op in ("tag", "offset") and len(b) > 16:
        e = "<" if b[:2] == b"II" else ">"
        (ifd,) = struct.unpack(e + "I", b[4:8])
        if ifd + 2 <= len(b):
            (n,) = struct.unpack(e + "H", b[ifd:ifd + 2])
            if n:
                k = rng.randrange(n)
                at = ifd + 2 + 12 * k
                if at + 12 <= len(b):
                    v = rng.choice(INTERESTING_U32)
                    if op == "offset":
                        b[4:8] = struct.pack(e + "I", v)
                        return bytes(b), f"IFD offset -> {v}"
                    (tag,) = struct.unpack(e + "H", b[at:at + 2])
                    field = rng.choice([4, 8])  # count or value/offset
                    b[at + field:at + field + 4] = struct.pack(e + "I", v)
                    return bytes(b), f"tag {tag} {'count' if field == 4 else 'value'} -> {v}"
    if op == "truncate":
        at = rng.randrange(len(b) + 1)
        return bytes(b[:at]), f"truncate at {at}"
    if op == "empty":
        return b"", "empty file"
    for _ in range(rng.randint(1, 16)):
        if b:
            b[rng.randrange(min(len(b), 400))] ^= 1 << rng.randrange(8)
    return bytes(b), "bit flips in the header"


def mutate_pfm(rng: random.Random, data: bytes) -> tuple[bytes, str]:
    head_end = 0
    for _ in range(3):
        head_end = data.index(b"\n", head_end) + 1 if b"\n" in data[head_end:] else len(data)
    head, body = data[:head_end].decode("latin-1"), data[head_end:]
    op = rng.choice(["number", "number", "number", "magic", "truncate", "flip"])
    if op == "number":
        spans = [m.span() for m in re.finditer(r"-?\d+(\.\d+)?", head)]
        a, b = rng.choice(spans)
        v = rng.choice(NUMBERS[:-8])
        return (head[:a] + v + head[b:]).encode("latin-1") + body, f"header {head[a:b]!r} -> {v[:30]!r}"
    if op == "magic":
        m = rng.choice(["PF", "pf", "P6", "Pf\r", "", "Pfx"])
        return (m + head[2:]).encode("latin-1") + body, f"magic {m!r}"
    if op == "truncate":
        at = rng.randrange(len(data) + 1)
        return data[:at], f"truncate at {at}"
    b = bytearray(data)
    for _ in range(4):
        b[rng.randrange(len(b))] ^= 1 << rng.randrange(8)
    return bytes(b), "bit flips"


MUTATORS = {"text": mutate_text, "png": mutate_png, "tiff": mutate_tiff, "pfm": mutate_pfm}


def value_kind(v: str) -> str:
    if re.fullmatch(r"\d+x\d+", v):
        return "size"
    if re.fullmatch(r"-?[\d.]+(,-?[\d.]+){3}", v):
        return "rect"
    if "," in v:
        return "list"
    if re.fullmatch(r"-?[\d.]+(e-?\d+)?", v):
        return "number"
    return "word"


def mutate_argv(rng: random.Random, argv: list[str], inputs: list[str]) -> tuple[list[str], str]:
    a = list(argv)
    opts = [i for i, x in enumerate(a) if x.startswith("--") and i + 1 < len(a) and not a[i + 1].startswith("--")]
    positional = [i for i, x in enumerate(a) if i > 0 and not x.startswith("--") and (i == 0 or not a[i - 1].startswith("--"))]
    positional = [i for i in positional if a[i] not in ("reconstruct", "range", "rangemap", "corrections", "response",
                                                        "sensitivity", "rig", "camera")]
    op = rng.choice(["value"] * 8 + ["out"] * 2 + ["path", "drop", "dup", "limit", "limit", "unknown", "negative"])
    if op == "value" and opts:
        i = rng.choice(opts)
        if a[i] == "--out":
            op = "out"
        else:
            kind = value_kind(a[i + 1])
            pool = {"size": SIZES, "rect": RECTS, "list": LISTS, "number": NUMBERS}.get(kind, NUMBERS + BAD_PATHS)
            v = rng.choice(pool + NUMBERS[:10])
            old = a[i + 1]
            a[i + 1] = v
            return a, f"{a[i]} {old} -> {v[:40]!r}"
    if op == "out" and "--out" in a:
        i = a.index("--out")
        choices = inputs + [f"{p}/frame_00.png" for p in inputs] + [f"{p}/sub" for p in inputs] + ["", ".", "out/../out"]
        v = rng.choice(choices)
        a[i + 1] = v
        return a, f"--out -> {v!r}"
    if op == "path" and positional:
        i = rng.choice(positional)
        old = a[i]
        a[i] = rng.choice(BAD_PATHS + inputs)
        return a, f"positional {old} -> {a[i][:40]!r}"
    if op == "drop" and opts:
        i = rng.choice(opts)
        return a[:i] + a[i + 2:], f"drop {a[i]}"
    if op == "dup" and opts:
        i = rng.choice(opts)
        v = rng.choice(NUMBERS)
        return a + [a[i], v], f"repeat {a[i]} {v[:30]!r}"
    if op == "limit":
        s = f"{rng.choice(LIMIT_NAMES)}={rng.choice(LIMIT_VALUES)}"
        if rng.random() < 0.5:
            return [a[0], "--limit", s] + a[1:], f"--limit {s} (before the command)"
        return a + ["--limit", s], f"--limit {s}"
    if op == "negative" and opts:
        i = rng.choice(opts)
        if a[i] != "--out":
            old = a[i + 1]
            a[i + 1] = "-" + old.lstrip("-")
            return a, f"{a[i]} {old} -> {a[i + 1]} (negative after a space)"
    return a + ["--bogus-flag"], "unknown flag"


# ----------------------------------------------------------------- running

def tree_hashes(root: Path) -> dict[str, str]:
    out = {}
    if root.is_file():
        return {"": hashlib.sha256(root.read_bytes()).hexdigest()}
    for dirpath, _, filenames in os.walk(root):
        for n in filenames:
            p = Path(dirpath) / n
            try:
                out[os.path.relpath(p, root)] = hashlib.sha256(p.read_bytes()).hexdigest() if p.is_file() else "?"
            except OSError:
                out[os.path.relpath(p, root)] = "unreadable"
    return out


def limit_memory(mem_mb: int):
    def pre():
        limit = mem_mb * 1024 * 1024
        resource.setrlimit(resource.RLIMIT_AS, (limit, limit))
        resource.setrlimit(resource.RLIMIT_CORE, (0, 0))
        os.setsid()

    return pre


def classify(rc: int | None, stderr: str, stdout: str, timed_out: bool, command: str) -> str:
    if timed_out:
        return "panic" if "panicked" in stderr else "timeout"
    if "memory allocation of" in stderr or "MemoryError" in stderr or "out of memory" in stderr.lower():
        return "memory"
    if rc == 101 or "panicked" in stderr:
        return "panic"
    if rc is None or rc < 0 or rc in (134, 137, 139):
        return "abort"
    lines = [l for l in stderr.splitlines() if l.strip()]
    if rc == 0:
        return "ok"
    if command == "measure" and rc in VERDICT_CODES and not stderr.startswith("error:") and stdout.strip():
        return "verdict"
    if rc == 1:
        if len(lines) == 1 and lines[0].startswith("error: ") and len(lines[0]) <= 1000:
            return "error"
        return "message"
    if rc == 2:
        tail_ok = all(l.startswith(("Usage:", "For more information", "  tip:", "tip:", "  ", "error: ")) for l in lines[1:])
        if lines and lines[0].startswith("error: ") and len(lines[0]) <= 1000 and tail_ok and len(lines) <= 8:
            return "usage"
        return "message"
    return f"exit-{rc}"


def run_case(case: dict, cfg) -> dict:
    """Sets up one case folder, runs it, checks it; returns the record (with its classes)."""
    sc: Scenario = SCEN[case["scenario"]]
    cdir = Path(tempfile.mkdtemp(prefix=f"c{case['id']}-", dir=cfg.work))
    for dst, src in sc.inputs.items():
        s = (cfg.base / src) if not src.startswith("@") else cfg.extra[src[1:]]
        d = cdir / dst
        if s.is_dir():
            shutil.copytree(s, d)
        else:
            d.parent.mkdir(parents=True, exist_ok=True)
            shutil.copyfile(s, d)
    for rel, data in case.get("files", {}).items():
        (cdir / rel).write_bytes(data)
    argv = case["argv"]
    out_rel = argv[argv.index("--out") + 1] if "--out" in argv and argv.index("--out") + 1 < len(argv) else None
    out_path = (cdir / out_rel) if out_rel else None
    if sc.prefill and case.get("prefill") and out_rel == sc.out:
        shutil.copytree(cfg.base / sc.prefill, cdir / sc.out)
    input_roots = [cdir / d for d in sc.inputs]
    before = {str(r): tree_hashes(r) for r in input_roots}
    out_existed = out_path is not None and out_path.exists()
    out_before = tree_hashes(out_path) if out_existed and out_path.is_dir() else None
    names_before = {p.name for p in out_path.iterdir()} if out_before is not None else set()
    listed_before = li.recorded(out_path) if out_before is not None else set()
    t0 = time.monotonic()
    timed_out = False
    try:
        p = subprocess.Popen([cfg.bin, *argv], cwd=cdir, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                             stdin=subprocess.DEVNULL, preexec_fn=limit_memory(cfg.mem_mb), env=cfg.env)
        try:
            so, se = p.communicate(timeout=cfg.timeout)
        except subprocess.TimeoutExpired:
            timed_out = True
            os.killpg(p.pid, signal.SIGKILL)
            so, se = p.communicate()
        rc = p.returncode
    except OSError as e:
        rc, so, se = None, b"", str(e).encode()
    secs = time.monotonic() - t0
    stderr = se.decode("utf-8", "replace")
    stdout = so.decode("utf-8", "replace")
    classes = [classify(rc, stderr, stdout, timed_out, sc.command)]
    reasons = []
    # Inputs never change.
    for r in input_roots:
        after = tree_hashes(r) if r.exists() else {}
        b = before[str(r)]
        changed = sorted(k for k in b if after.get(k) != b[k])
        if changed:
            classes.append("input-changed")
            reasons.append(f"input {r.name}: changed or removed {changed[:5]}")
    left = li.temp_leftovers(cdir)
    if left and not timed_out:
        classes.append("leftover")
        reasons.append(f"temporary files left: {left[:5]}")
    failed = rc != 0 or timed_out
    if out_path is not None and sc.out_kind == "dir" and not timed_out:
        if failed:
            if not out_existed and out_path.is_dir():
                if any(out_path.iterdir()):
                    classes.append("partial-out")
                    reasons.append(f"failed run left files in --out: {sorted(p.name for p in out_path.iterdir())[:5]}")
                else:
                    classes.append("empty-out")
                    reasons.append("failed run left an empty --out folder")
            elif out_existed and out_before is not None and out_path.is_dir() and tree_hashes(out_path) != out_before:
                classes.append("mixed-out")
                reasons.append("failed run changed the existing --out folder")
        elif out_path.is_dir():
            why = li.record_mismatch(out_path, names_before, listed_before)
            if why:
                classes.append("stale")
                reasons.append(why)
            for f in sorted(out_path.iterdir()):
                if f.is_file():
                    bad = li.file_complete(f)
                    if bad:
                        classes.append("incomplete")
                        reasons.append(f"{f.name}: {bad}")
                        break
    elif out_path is not None and sc.out_kind == "file" and not failed and out_path.is_file():
        bad = li.file_complete(out_path)
        if bad:
            classes.append("incomplete")
            reasons.append(f"{out_path.name}: {bad}")
    rec = {
        "id": case["id"], "scenario": sc.name, "command": sc.command, "mode": case["mode"], "argv": argv,
        "mutation": case["desc"], "returncode": rc, "seconds": round(secs, 3), "classes": classes,
        "reasons": reasons, "stderr": stderr[-2000:], "prefill": bool(case.get("prefill")),
    }
    if any(c not in PASSING for c in classes):
        save_failure(case, rec, cdir, cfg)
    shutil.rmtree(cdir, ignore_errors=True)
    case.pop("files", None)  # up to 1 MB a case: not kept once run
    return rec


def save_failure(case: dict, rec: dict, cdir: Path, cfg) -> None:
    cls = next(c for c in rec["classes"] if c not in PASSING)
    dest = cfg.results / "failures" / cls / f"{case['id']:06d}-{rec['scenario']}"
    dest.mkdir(parents=True, exist_ok=True)
    (dest / "case.json").write_text(json.dumps(rec, indent=2) + "\n")
    size = sum(f.stat().st_size for f in cdir.rglob("*") if f.is_file())
    with cfg.lock:
        cfg.saved[cls] = cfg.saved.get(cls, 0) + 1
        whole = size < 20 << 20 and cfg.saved[cls] <= 40
    if whole:
        shutil.copytree(cdir, dest / "case", symlinks=True, dirs_exist_ok=True)
    for rel, data in case.get("files", {}).items():
        p = dest / "mutated" / rel
        p.parent.mkdir(parents=True, exist_ok=True)
        p.write_bytes(data[: 4 << 20])
    argv = " ".join(subprocess.list2cmdline([x]) for x in rec["argv"])
    (dest / "repro.sh").write_text(
        f"#!/bin/sh\n# {rec['mutation']}\ncd \"$(dirname \"$0\")/case\" && exec \"${{LUMETRIC:-lumetric}}\" {argv}\n")


def make_cases(rng: random.Random, n_files: int, n_argv: int) -> list[dict]:
    scs = list(SCEN.values())
    file_scs = [s for s in scs if s.mutable and not s.argv_only]
    cases = []
    cid = 0
    # Every command gets argv mutants; weights shape the rest.
    for mode, n, pool in (("file", n_files, file_scs), ("argv", n_argv, scs)):
        weights = [s.weight for s in pool]
        for k in range(n):
            sc = pool[k % len(pool)] if k < len(pool) else rng.choices(pool, weights)[0]
            crng = random.Random(rng.getrandbits(64))
            case = {"id": cid, "scenario": sc.name, "mode": mode, "argv": list(sc.argv), "files": {},
                    "prefill": sc.prefill is not None and crng.random() < 0.2}
            if mode == "file":
                pats = [(g, kind) for g, kind, w in sc.mutable for _ in range(w)]
                glob, kind = crng.choice(pats)
                case["glob"], case["kind"] = glob, kind
                case["desc"] = ""
            else:
                inputs = list(sc.inputs) or ["out"]
                argv, desc = mutate_argv(crng, sc.argv, inputs)
                if sc.name == "demo":
                    # Keep demo runs short: only the numbers that must be refused at once.
                    argv = ["demo", "--phase", "--repeats", crng.choice(["0", "-1", "nan", "1e9", "18446744073709551616",
                                                                         "", "x"]), "--out", "out"]
                    desc = f"--repeats {argv[3]!r}"
                case["argv"], case["desc"] = argv, desc
                case["seed"] = crng.getrandbits(32)
            case["rng"] = crng.getrandbits(64)
            cases.append(case)
            cid += 1
    return cases


def materialise(case: dict, cfg) -> dict:
    """Picks the concrete file and its mutant (needs the base folder; deterministic per case)."""
    if case["mode"] != "file":
        return case
    sc = SCEN[case["scenario"]]
    crng = random.Random(case["rng"])
    dst_root, rest = case["glob"].split("/", 1) if "/" in case["glob"] else (case["glob"], "")
    src = sc.inputs[dst_root]
    src_path = cfg.extra[src[1:]] if src.startswith("@") else cfg.base / src
    if rest:
        found = sorted(src_path.glob(rest))
        if not found:
            case["desc"] = f"no file matches {case['glob']}"
            return case
        f = crng.choice(found)
        rel = f"{dst_root}/{f.relative_to(src_path)}"
    else:
        f = src_path
        rel = dst_root
    data, desc = MUTATORS[case["kind"]](crng, f.read_bytes())
    case["files"] = {rel: data}
    case["desc"] = f"{rel}: {desc}"
    return case


SCEN: dict[str, Scenario] = {}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--bin", default=os.environ.get("LUMETRIC", "target/release/lumetric"))
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--files", type=int, default=10000, help="mutated-file runs (default 10000)")
    ap.add_argument("--argv", type=int, default=2000, help="mutated command-line runs (default 2000)")
    ap.add_argument("--quick", action="store_true", help="smoke run: 300 file and 100 argv runs")
    ap.add_argument("--timeout", type=float, default=20.0)
    ap.add_argument("--mem-mb", type=int, default=2048)
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--results", default="fuzz-results/campaign")
    ap.add_argument("--keep-work", action="store_true")
    args = ap.parse_args()
    if args.quick:
        args.files, args.argv = min(args.files, 300), min(args.argv, 100)
    binary = shutil.which(args.bin) or args.bin
    if not Path(binary).is_file():
        print(f"error: {args.bin}: no lumetric binary (cargo build --release -p lumetric-cli)", file=sys.stderr)
        return 2
    repo = Path(__file__).resolve().parent.parent
    results = Path(args.results)
    if results.exists():
        shutil.rmtree(results)
    results.mkdir(parents=True)
    shm = Path("/dev/shm")
    work = Path(tempfile.mkdtemp(prefix="lumetric-campaign-", dir=shm if shm.is_dir() else None))

    class Cfg:
        pass

    cfg = Cfg()
    cfg.bin, cfg.timeout, cfg.mem_mb, cfg.results = str(Path(binary).resolve()), args.timeout, args.mem_mb, results
    cfg.base, cfg.work = work / "base", work / "cases"
    cfg.work.mkdir(parents=True)
    import threading

    cfg.lock, cfg.saved = threading.Lock(), {}
    # As a user runs it: no backtraces (slow to print, and not what a user sees), no limit overrides.
    cfg.env = {k: v for k, v in os.environ.items() if k != "RUST_BACKTRACE" and not k.startswith("LUMETRIC_LIMIT_")}
    cfg.extra = {"fs_yaml": repo / "fuzz/corpus/fs_yaml/rig.yml", "fs_xml": repo / "fuzz/corpus/fs_xml/rig.xml"}
    for s in scenarios():
        SCEN[s.name] = s
    t0 = time.monotonic()
    print(f"building base inputs in {cfg.base} ...", flush=True)
    li.build_bases(cfg.bin, cfg.base, quick=args.quick)
    rng = random.Random(args.seed)
    cases = make_cases(rng, args.files, args.argv)
    print(f"{len(cases)} cases ({args.files} mutated files, {args.argv} mutated command lines) over "
          f"{len({s.command for s in SCEN.values()})} commands, {args.jobs} at a time", flush=True)
    records = []
    counts = collections.Counter()
    done = 0
    with ThreadPoolExecutor(max_workers=args.jobs) as ex:
        futures = [ex.submit(lambda c: run_case(materialise(c, cfg), cfg), c) for c in cases]
        for f in futures:
            r = f.result()
            records.append(r)
            for c in set(r["classes"]):
                counts[c] += 1
            done += 1
            if done % 500 == 0:
                bad = sum(1 for x in records if any(c not in PASSING for c in x["classes"]))
                print(f"  {done}/{len(cases)} runs, {bad} failing, {time.monotonic() - t0:.0f} s", flush=True)
    failed = [r for r in records if any(c not in PASSING for c in r["classes"])]
    by_cmd = collections.defaultdict(collections.Counter)
    by_mode = collections.Counter(r["mode"] for r in records)
    for r in records:
        for c in set(r["classes"]):
            by_cmd[r["command"]][c] += 1
    summary = {
        "seed": args.seed, "binary": cfg.bin, "timeout_s": args.timeout, "memory_mb": args.mem_mb,
        "runs": len(records), "file_runs": by_mode["file"], "argv_runs": by_mode["argv"],
        "passed": len(records) - len(failed), "failed": len(failed), "classes": dict(sorted(counts.items())),
        "by_command": {k: dict(sorted(v.items())) for k, v in sorted(by_cmd.items())},
        "seconds": round(time.monotonic() - t0, 1),
        "failures": [{k: r[k] for k in ("id", "scenario", "mutation", "argv", "classes", "reasons", "returncode")}
                     | {"stderr": r["stderr"][-300:]} for r in failed[:2000]],
    }
    (results / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    print("\nclass counts (a run can be in more than one class):")
    for c, n in sorted(counts.items(), key=lambda x: (x[0] not in PASSING, x[0])):
        print(f"  {c:<14} {n:>6}{'' if c in PASSING else '   FAIL'}")
    print("\nper command (failing classes only):")
    for cmd, cnt in sorted(by_cmd.items()):
        bad = {c: n for c, n in cnt.items() if c not in PASSING}
        print(f"  {cmd:<24} {sum(1 for r in records if r['command'] == cmd):>6} runs  {bad or 'clean'}")
    print(f"\nsummary: {results / 'summary.json'}; failing cases under {results / 'failures'}")
    if not args.keep_work:
        shutil.rmtree(work, ignore_errors=True)
    print(f"{len(records) - len(failed)} passed, {len(failed)} failed")
    return 0 if not failed else 1


if __name__ == "__main__":
    sys.exit(main())
