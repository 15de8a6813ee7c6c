#!/usr/bin/env python3
"""Reads lumetric's output files with other people's readers and prints what they saw.

Used by crates/lumetric-cli/tests/formats_cli.rs (through the checks venv that
scripts/setup_checks.sh makes). Each subcommand prints one JSON object on stdout and
exits 0, or prints a one-line reason on stderr and exits 1 (3: a reader package is
not installed). Sample values are
summarised (counts, sums, first rows) so that a Rust test compares them with what it
wrote.

    check_outputs.py tiff FILE...     cv2.imread + tifffile: warnings, values, description, pages
    check_outputs.py cv2 FILE...      cv2.imread alone: warnings (any venv with OpenCV)
    check_outputs.py ply FILE         Open3D: points, normals, colours (plus plyfile's properties)
    check_outputs.py obj FILE         trimesh: vertices, faces, normals, UVs, texture size
    check_outputs.py e57 FILE         pye57: points (metres), intensity, colours, pose
    check_outputs.py las FILE         laspy: points, scale/offset, colours, extra dimensions
"""

import json
import os
import sys
import tempfile


def capture_stderr(fn):
    """Runs fn() with the process's stderr (fd 2, where libtiff warns) sent to a file."""
    sys.stderr.flush()
    saved = os.dup(2)
    with tempfile.TemporaryFile(mode="w+b") as tmp:
        os.dup2(tmp.fileno(), 2)
        try:
            result = fn()
        finally:
            sys.stderr.flush()
            os.dup2(saved, 2)
            os.close(saved)
        tmp.seek(0)
        text = tmp.read().decode("utf-8", "replace")
    return result, text


def first_rows(a, n=3):
    return [[None if x != x else float(x) for x in row] for row in a.reshape(len(a), -1)[:n].tolist()]


def tiff(paths):
    import cv2
    import numpy as np
    import tifffile

    out = []
    for p in paths:
        img, warnings = capture_stderr(lambda: cv2.imread(p, cv2.IMREAD_UNCHANGED))
        if img is None:
            raise SystemExit(f"{p}: cv2.imread read nothing")
        with tifffile.TiffFile(p) as t:
            pages = [pg.asarray() for pg in t.pages]
            desc = t.pages[0].description
            names = [pg.tags["PageName"].value if "PageName" in pg.tags else None for pg in t.pages]
            compression = int(t.pages[0].compression)
        same = bool(np.array_equal(img, pages[0], equal_nan=True))
        finite = pages[0][np.isfinite(pages[0])]
        out.append(
            {
                "path": p,
                "cv2_stderr": warnings.strip(),
                "cv2_dtype": str(img.dtype),
                "cv2_shape": list(img.shape),
                "cv2_equals_tifffile": same,
                "description": desc,
                "pages": len(pages),
                "page_names": names,
                "compression": compression,
                "nan": int(np.isnan(pages[0]).sum()),
                "finite_sum": float(finite.astype(np.float64).sum()),
                "page_sums": [float(np.nansum(pg.astype(np.float64))) for pg in pages],
            }
        )
    return out


def cv2_only(paths):
    """cv2.imread alone (for a venv without tifffile, e.g. the peers venv's OpenCV 5)."""
    import cv2

    out = []
    for p in paths:
        img, warnings = capture_stderr(lambda: cv2.imread(p, cv2.IMREAD_UNCHANGED))
        out.append({"path": p, "cv2_version": cv2.__version__, "cv2_stderr": warnings.strip(), "read": img is not None})
    return out


def ply(path):
    import numpy as np
    import open3d as o3d
    import plyfile

    pc = o3d.io.read_point_cloud(path)
    d = plyfile.PlyData.read(path)
    v = d["vertex"]
    props = [p.name for p in v.properties]
    pts = np.asarray(pc.points)
    res = {
        "points": len(pts),
        "has_normals": bool(pc.has_normals()),
        "has_colors": bool(pc.has_colors()),
        "first_points": first_rows(pts),
        "first_normals": first_rows(np.asarray(pc.normals)) if pc.has_normals() else [],
        "first_colors_255": [[round(c * 255) for c in row] for row in np.asarray(pc.colors)[:3].tolist()],
        "properties": props,
        "comments": list(d.comments),
        "columns": {p: first_rows(np.asarray(v[p], dtype=np.float64).reshape(-1, 1))[:3] for p in props},
    }
    if "face" in d:
        res["faces"] = len(d["face"])
        m = o3d.io.read_triangle_mesh(path)
        res["o3d_triangles"] = len(np.asarray(m.triangles))
        res["o3d_vertex_normals"] = bool(m.has_vertex_normals())
    return res


def obj(path):
    import numpy as np
    import trimesh

    m = trimesh.load(path, process=False, force="mesh")
    res = {
        "vertices": len(m.vertices),
        "faces": len(m.faces),
        "first_vertices": first_rows(np.asarray(m.vertices)),
        "first_faces": np.asarray(m.faces)[:3].tolist(),
    }
    vis = m.visual
    uv = getattr(vis, "uv", None)
    res["uv"] = first_rows(np.asarray(uv)) if uv is not None else []
    res["uv_count"] = 0 if uv is None else len(uv)
    mat = getattr(vis, "material", None)
    img = getattr(mat, "image", None) if mat is not None else None
    if img is None and mat is not None:
        img = getattr(mat, "baseColorTexture", None)
    res["texture_size"] = list(img.size) if img is not None else None
    # Normals as written (vn), not recomputed: read the file's own.
    with open(path) as f:
        vn = [line.split()[1:4] for line in f if line.startswith("vn ")]
    res["vn_count"] = len(vn)
    res["first_vn"] = [[float(x) for x in r] for r in vn[:3]]
    return res


def e57(path):
    import numpy as np
    import pye57

    f = pye57.E57(path)
    n = f.scan_count
    h = f.get_header(0)
    d = f.read_scan(0, intensity=True, colors=True, row_column=True, transform=False, ignore_missing_fields=True)
    xyz = np.stack([d["cartesianX"], d["cartesianY"], d["cartesianZ"]], axis=1)
    res = {
        "scans": n,
        "points": int(h.point_count),
        "fields": list(h.point_fields),
        "first_points_m": first_rows(xyz),
        "rotation": [float(x) for x in h.rotation],
        "translation": [float(x) for x in h.translation],
        "first_intensity": [float(x) for x in d.get("intensity", [])[:3]],
        "first_colors": [[int(d[c][i]) for c in ("colorRed", "colorGreen", "colorBlue")] for i in range(min(3, len(xyz)))]
        if "colorRed" in d
        else [],
        "first_row_column": [[int(d["rowIndex"][i]), int(d["columnIndex"][i])] for i in range(min(3, len(xyz)))]
        if "rowIndex" in d
        else [],
        "sum_m": [float(xyz[:, k].sum()) for k in range(3)],
    }
    return res


def las(path):
    import numpy as np
    import laspy

    f = laspy.read(path)
    h = f.header
    xyz = np.stack([np.asarray(f.x), np.asarray(f.y), np.asarray(f.z)], axis=1)
    extra = list(f.point_format.extra_dimension_names)
    res = {
        "points": int(h.point_count),
        "version": f"{h.version.major}.{h.version.minor}",
        "point_format": int(h.point_format.id),
        "scales": [float(x) for x in h.scales],
        "offsets": [float(x) for x in h.offsets],
        "system_identifier": h.system_identifier,
        "generating_software": h.generating_software,
        "vlr_descriptions": [v.description for v in h.vlrs],
        "first_points": first_rows(xyz),
        "sum": [float(xyz[:, k].sum()) for k in range(3)],
        "first_intensity": [int(x) for x in np.asarray(f.intensity)[:3]],
        "extra_dimensions": extra,
        "first_extra": {e: [float(x) for x in np.asarray(f[e])[:3]] for e in extra},
    }
    if "red" in f.point_format.dimension_names:
        res["first_colors"] = [[int(f.red[i]), int(f.green[i]), int(f.blue[i])] for i in range(min(3, len(xyz)))]
    return res


def main(argv):
    if len(argv) < 3:
        raise SystemExit(__doc__)
    cmd, files = argv[1], argv[2:]
    if cmd not in ("tiff", "cv2", "ply", "obj", "e57", "las"):
        raise SystemExit(f"unknown subcommand {cmd}; expected tiff, cv2, ply, obj, e57 or las")
    try:
        if cmd == "tiff":
            res = tiff(files)
        elif cmd == "cv2":
            res = cv2_only(files)
        else:
            res = globals()[cmd](files[0])
    except ImportError as e:
        # Exit 3: a reader is not installed (the tests skip with this line as the reason).
        print(f"check_outputs.py: missing Python package {e.name}", file=sys.stderr)
        sys.exit(3)
    print(json.dumps(res))


if __name__ == "__main__":
    main(sys.argv)
