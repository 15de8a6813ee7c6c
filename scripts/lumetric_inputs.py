"""Shared helpers of the fuzz and interrupt campaigns (Python 3.11 standard library only).

Builds the valid base inputs with lumetric itself (simulate, patterns, decode,
reconstruct, height, calibrate) plus a few small hand-made ones that no
lumetric command writes (chessboard views, an elemental set, response levels,
an HCI and a VCR folder), and checks the files lumetric writes (PNG, TIFF, PLY,
JSON, TOML) for completeness.
"""

from __future__ import annotations

import json
import math
import os
import struct
import subprocess
import zlib
from pathlib import Path


def png_bytes(w: int, h: int, pixels: bytes, depth: int = 8, ctype: int = 0) -> bytes:
    """A PNG of `pixels` (rows top to bottom, no filter bytes): grey (ctype 0) or RGB (2)."""
    channels = {0: 1, 2: 3, 4: 2, 6: 4}[ctype]
    row = w * channels * depth // 8
    raw = b"".join(b"\x00" + pixels[y * row:(y + 1) * row] for y in range(h))

    def chunk(kind: bytes, data: bytes) -> bytes:
        return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data) & 0xFFFFFFFF)

    ihdr = struct.pack(">IIBBBBB", w, h, depth, ctype, 0, 0, 0)
    return b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", ihdr) + chunk(b"IDAT", zlib.compress(raw, 6)) + chunk(b"IEND", b"")


def write_png(path: Path, w: int, h: int, value) -> None:
    """Writes an 8-bit grey PNG whose pixel (x, y) is `value(x, y)` clamped to 0..255."""
    px = bytearray()
    for y in range(h):
        for x in range(w):
            px.append(max(0, min(255, int(value(x, y)))))
    path.write_bytes(png_bytes(w, h, bytes(px)))


def fix_png_crcs(data: bytearray) -> None:
    """Recomputes the CRC of every whole chunk, so a changed header field reaches the decoder's checks."""
    if not data.startswith(b"\x89PNG\r\n\x1a\n"):
        return
    at = 8
    while at + 12 <= len(data):
        (n,) = struct.unpack(">I", data[at:at + 4])
        end = at + 8 + n
        if end + 4 > len(data):
            return
        data[end:end + 4] = struct.pack(">I", zlib.crc32(bytes(data[at + 4:end])) & 0xFFFFFFFF)
        at = end + 4


def run(lumetric: str, args: list[str], cwd: Path) -> None:
    """Runs lumetric and fails loudly: the base inputs must build."""
    p = subprocess.run([lumetric, *args], cwd=cwd, capture_output=True, text=True, timeout=300)
    if p.returncode != 0:
        raise SystemExit(f"building the base inputs: lumetric {' '.join(args)} failed ({p.returncode}): {p.stderr.strip()}")


def texture(x: float, y: float) -> float:
    """A smooth, non-repeating grey texture for the elemental views."""
    return 128 + 50 * math.sin(0.37 * x + 0.11 * y) * math.cos(0.23 * y - 0.05 * x) + 30 * math.sin(0.9 * x * 0.31 + 1.7 * math.sin(0.13 * y))


def chessboard_view(path: Path, w: int, h: int, homography, cols: int = 8, rows: int = 6) -> None:
    """Renders a `cols`x`rows`-square board (inner corners (cols-1)x(rows-1)) with a white
    margin of one square, seen through `homography` (image -> board squares), 2x2 supersampled."""

    def sample(u: float, v: float) -> float:
        if -1 <= u < cols + 1 and -1 <= v < rows + 1:
            if 0 <= u < cols and 0 <= v < rows:
                return 230 if (math.floor(u) + math.floor(v)) % 2 == 0 else 25
            return 235
        return 110

    a, b, c, d, e, f, g, hh, i = homography
    px = bytearray()
    for y in range(h):
        for x in range(w):
            acc = 0.0
            for sx, sy in ((0.25, 0.25), (0.75, 0.25), (0.25, 0.75), (0.75, 0.75)):
                X, Y = x + sx, y + sy
                z = g * X + hh * Y + i
                acc += sample((a * X + b * Y + c) / z, (d * X + e * Y + f) / z)
            px.append(int(acc / 4))
    path.write_bytes(png_bytes(w, h, bytes(px)))


def build_bases(lumetric: str, base: Path, quick: bool = False) -> dict[str, Path]:
    """Makes every base input under `base`; returns name -> path."""
    base.mkdir(parents=True, exist_ok=True)
    b: dict[str, Path] = {}

    def lum(*args: str) -> None:
        run(lumetric, list(args), base)

    lum("simulate", "--scene", "small", "--out", "cap_gray")
    lum("simulate", "--scene", "small", "--codec", "phase", "--out", "cap_phase")
    lum("simulate", "--scene", "small", "--codec", "phase", "--seed", "2", "--out", "cap_phase2")
    lum("patterns", "--projector", "32x16", "--out", "pat_gray")
    lum("patterns", "--codec", "phase", "--projector", "64x8", "--steps", "3", "--ladder", "1,2,4", "--axes", "x", "--out", "pat_phase")
    lum("decode", "cap_gray", "--out", "dec_gray")
    lum("decode", "cap_phase", "--out", "dec_phase")
    lum("reconstruct", "dec_gray", "--rig", "cap_gray/rig.toml", "--out", "rec_gray")
    lum("height", "cap_phase", "--reference", "cap_phase2", "--sensitivity-um-per-rad", "385.5", "--out", "height")
    lum("calibrate", "sensitivity", "cap_phase2", "cap_phase", "--heights-mm", "0,0.5", "--out", "sens")
    lum("calibrate", "response", "--simulate", "--out", "resp")
    for n in ("cap_gray", "cap_phase", "cap_phase2", "pat_gray", "pat_phase", "dec_gray", "dec_phase", "rec_gray", "height", "sens", "resp"):
        b[n] = base / n

    # A layout capture: the Gray patterns themselves as camera frames, without capture.toml.
    lay = base / "layout_gray"
    lay.mkdir(exist_ok=True)
    for p in sorted((base / "pat_gray").glob("pattern_*.png")):
        (lay / p.name).write_bytes(p.read_bytes())
    b["layout_gray"] = lay

    # Repeated frames of a static scene, for `height --noise-frames`.
    noise = base / "noise"
    noise.mkdir(exist_ok=True)
    for k in range(3):
        write_png(noise / f"n_{k}.png", 320, 256, lambda x, y, k=k: 100 + ((x * 7 + y * 3 + k * 5) % 9))
    b["noise"] = noise

    # Projector response levels (gamma 2.2 with a black level) at 64x48.
    levels = base / "levels"
    levels.mkdir(exist_ok=True)
    for lv in range(0, 256, 17):
        dn = 5 + 250 * (lv / 255) ** 2.2
        write_png(levels / f"level_{lv:03d}.png", 64, 48, lambda x, y, dn=dn: dn + ((x + y) % 3) - 1)
    b["levels"] = levels

    # An elemental set: 5 views on a rail, a textured plane at 2 m (f 50 mm, 10 µm pixels: 25 px per cm).
    iset = base / "iset"
    iset.mkdir(exist_ok=True)
    views = []
    for k in range(5):
        shift = 25.0 * k
        write_png(iset / f"view_{k}.png", 64, 48, lambda x, y, s=shift: texture(x + s, y))
        views.append(f'[[view]]\nimage = "view_{k}.png"\nx_m = {0.01 * k}\n')
    (iset / "set.toml").write_text("focal_mm = 50.0\npixel_pitch_um = 10.0\nreference = 2\n\n" + "\n".join(views))
    b["iset"] = iset

    # A VCR-style 5x5 folder ({x}_{y}.png) and an HCI-style folder (9x9 views, parameters.cfg, PFM ground truth).
    vcr = base / "vcr"
    vcr.mkdir(exist_ok=True)
    for y in range(5):
        for x in range(5):
            write_png(vcr / f"{x}_{y}.png", 32, 24, lambda u, v, x=x, y=y: texture(u + 3 * x, v + 3 * y))
    b["vcr"] = vcr
    hci = base / "hci"
    hci.mkdir(exist_ok=True)
    n = 16
    for r in range(9):
        for c in range(9):
            write_png(hci / f"input_Cam{9 * r + c:03d}.png", n, n, lambda u, v, r=r, c=c: texture(u + 0.5 * c, v + 0.5 * r))
    (hci / "parameters.cfg").write_text(
        "[intrinsics]\nfocal_length_mm = 100.0\nimage_resolution_x_px = 16\nimage_resolution_y_px = 16\nsensor_size_mm = 35.0\n\n"
        "[extrinsics]\nnum_cams_x = 9\nnum_cams_y = 9\nbaseline_mm = 30.0\nfocus_distance_m = 8.0\n\n[meta]\ndisp_min = -1.5\ndisp_max = 1.5\n"
    )
    pfm = b"Pf\n%d %d\n-1.0\n" % (n, n) + b"".join(struct.pack("<f", 0.5 - 0.01 * i) for i in range(n * n))
    (hci / "gt_disp_lowres.pfm").write_bytes(pfm)
    b["hci"] = hci

    # Chessboard views (7x5 inner corners) under four perspectives, 320x240.
    board = base / "board"
    board.mkdir(exist_ok=True)
    s = 1 / 27
    hs = [
        (s, 0.0, -1 - 25 * s, 0.0, s, -1 - 12 * s, 0.0, 0.0, 1.0),
        (s * 0.97, s * 0.12, -1 - 40 * s, -s * 0.1, s * 0.98, -1 - 0 * s, 0.00012, 0.00004, 1.0),
        (s * 1.02, -s * 0.08, -1 - 10 * s, s * 0.09, s * 1.01, -1 - 20 * s, -0.0001, 0.00015, 1.0),
        (s * 0.95, 0.0, -1 - 30 * s, 0.0, s * 0.96, -1 - 15 * s, 0.0002, -0.0001, 1.0),
    ]
    for k, hm in enumerate(hs[: 2 if quick else 4]):
        chessboard_view(board / f"board_{k}.png", 320, 240, hm)
    b["board"] = board
    return b


# ----------------------------------------------------------------- checks

def png_complete(data: bytes) -> str | None:
    """None when `data` is a whole PNG (signature, chunks with good CRCs, IEND, inflatable IDAT)."""
    if not data.startswith(b"\x89PNG\r\n\x1a\n"):
        return "no PNG signature"
    at, idat, seen_end = 8, b"", False
    while at + 12 <= len(data):
        (n,) = struct.unpack(">I", data[at:at + 4])
        kind = data[at + 4:at + 8]
        body = data[at + 8:at + 8 + n]
        if len(body) != n or at + 12 + n > len(data):
            return "a chunk runs past the end"
        (crc,) = struct.unpack(">I", data[at + 8 + n:at + 12 + n])
        if crc != zlib.crc32(kind + body) & 0xFFFFFFFF:
            return f"bad CRC in {kind!r}"
        if kind == b"IDAT":
            idat += body
        at += 12 + n
        if kind == b"IEND":
            seen_end = True
            break
    if not seen_end:
        return "no IEND"
    try:
        zlib.decompress(idat)
    except zlib.error as e:
        return f"IDAT does not inflate: {e}"
    return None


def tiff_complete(data: bytes) -> str | None:
    """None when every IFD entry and strip of a TIFF lies inside the file."""
    if len(data) < 8 or data[:2] not in (b"II", b"MM"):
        return "no TIFF header"
    e = "<" if data[:2] == b"II" else ">"
    (magic,) = struct.unpack(e + "H", data[2:4])
    if magic != 42:
        return "not classic TIFF"
    (ifd,) = struct.unpack(e + "I", data[4:8])
    if ifd + 2 > len(data):
        return "first IFD past the end"
    (count,) = struct.unpack(e + "H", data[ifd:ifd + 2])
    tags: dict[int, list[int]] = {}
    sizes = {1: 1, 2: 1, 3: 2, 4: 4, 5: 8, 6: 1, 7: 1, 8: 2, 9: 4, 10: 8, 11: 4, 12: 8}
    for k in range(count):
        at = ifd + 2 + 12 * k
        if at + 12 > len(data):
            return "IFD past the end"
        tag, typ, n = struct.unpack(e + "HHI", data[at:at + 8])
        size = sizes.get(typ, 1) * n
        if size <= 4:
            raw = data[at + 8:at + 8 + size]
        else:
            (off,) = struct.unpack(e + "I", data[at + 8:at + 12])
            if off + size > len(data):
                return f"tag {tag} data past the end"
            raw = data[off:off + size]
        if typ in (3, 4):
            fmt = "H" if typ == 3 else "I"
            tags[tag] = list(struct.unpack(e + fmt * n, raw[: n * struct.calcsize(fmt)]))
    offs, counts = tags.get(273), tags.get(279)
    if not offs or not counts:
        return "no strips"
    for o, c in zip(offs, counts):
        if o + c > len(data):
            return "a strip runs past the end"
    return None


def ply_complete(data: bytes) -> str | None:
    """None when the header's element counts fit the body (binary: exact size; ASCII: enough lines)."""
    end = data.find(b"end_header\n")
    if not data.startswith(b"ply\n") or end < 0:
        return "no PLY header"
    header = data[:end].decode("ascii", "replace").splitlines()
    body = data[end + len("end_header\n"):]
    fmt = next((l.split()[1] for l in header if l.startswith("format ")), "")
    elements: list[tuple[int, list[str]]] = []
    for l in header:
        parts = l.split()
        if parts[:1] == ["element"]:
            elements.append((int(parts[2]), []))
        elif parts[:1] == ["property"] and elements:
            elements[-1][1].append(" ".join(parts[1:]))
    if fmt == "ascii":
        lines = [l for l in body.split(b"\n") if l.strip()]
        need = sum(n for n, _ in elements)
        return None if len(lines) == need else f"{len(lines)} body lines, the header says {need}"
    size = {"char": 1, "uchar": 1, "short": 2, "ushort": 2, "int": 4, "uint": 4, "float": 4, "double": 8,
            "int8": 1, "uint8": 1, "int16": 2, "uint16": 2, "int32": 4, "uint32": 4, "float32": 4, "float64": 8}
    total = 0
    at = 0
    for n, props in elements:
        if any(p.startswith("list") for p in props):
            # Faces: walk the lists.
            for _ in range(n):
                for p in props:
                    t = p.split()
                    if t[0] == "list":
                        if at + size[t[1]] > len(body):
                            return "a face list runs past the end"
                        cnt = int.from_bytes(body[at:at + size[t[1]]], "little")
                        at += size[t[1]] + cnt * size[t[2]]
                    else:
                        at += size[t[0]]
            total = at
        else:
            at += n * sum(size[p.split()[0]] for p in props)
            total = at
    return None if total == len(body) else f"body is {len(body)} bytes, the header says {total}"


def file_complete(path: Path) -> str | None:
    """None when a lumetric output file is whole, by its kind; else why not."""
    data = path.read_bytes()
    ext = path.suffix.lower()
    try:
        if ext == ".png":
            return png_complete(data)
        if ext in (".tif", ".tiff"):
            return tiff_complete(data)
        if ext == ".ply":
            return ply_complete(data)
        if ext == ".json":
            json.loads(data)
            return None
        if ext == ".toml":
            import tomllib

            tomllib.loads(data.decode())
            return None
        if ext == ".csv":
            return None if data.endswith(b"\n") or not data else "no final newline"
        if ext == ".obj":
            return None if data.endswith(b"\n") else "no final newline"
    except Exception as e:  # noqa: BLE001 - any parse failure means incomplete
        return f"does not parse: {e}"
    return None


def is_temp_name(name: str) -> bool:
    """A lumetric temporary: `.NAME.PID.N.tmp` files or `.NAME.lumetric-PID-N` staging folders."""
    return name.startswith(".") and (name.endswith(".tmp") or ".lumetric-" in name)


def temp_leftovers(root: Path) -> list[str]:
    """Every temporary file or staging folder under `root`."""
    out = []
    for dirpath, dirnames, filenames in os.walk(root):
        for n in dirnames + filenames:
            if is_temp_name(n):
                out.append(os.path.relpath(os.path.join(dirpath, n), root))
    return sorted(out)


def recorded(out: Path) -> set[str]:
    """The names `out`'s lumetric-files.json lists (empty without one)."""
    try:
        return set(json.loads((out / "lumetric-files.json").read_text())["files"])
    except Exception:  # noqa: BLE001
        return set()


def record_mismatch(out: Path, before: set[str] | None = None, before_listed: set[str] | None = None) -> str | None:
    """None when `out`'s lumetric-files.json lists exactly lumetric's files in it.

    `before` names what was in `out` before the run and `before_listed` what its record
    listed then: an unlisted entry that was there before and was not a previous run's
    output (a user's file beside the outputs) is not stale."""
    rec = out / "lumetric-files.json"
    if not rec.is_file():
        return "no lumetric-files.json"
    try:
        listed = set(json.loads(rec.read_text())["files"])
    except Exception as e:  # noqa: BLE001
        return f"lumetric-files.json does not parse: {e}"
    present = {p.name for p in out.iterdir() if p.name != rec.name}
    if before is not None:
        present -= {n for n in before if n not in (before_listed or set())}
    if not listed <= {p.name for p in out.iterdir()} or not present <= listed:
        extra = sorted(present - listed)
        missing = sorted(listed - present)
        return f"not listed: {extra[:5]}; listed but absent: {missing[:5]}"
    return None
