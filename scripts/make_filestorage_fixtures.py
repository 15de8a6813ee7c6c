#!/usr/bin/env python3
"""Writes the FileStorage fixtures of crates/lumetric/tests/fixtures/filestorage/ with real
cv2.FileStorage, and the values written (expected.json), for lumetric's round-trip tests
(crates/lumetric/tests/filestorage_fixtures.rs), which need no Python.

Run with the peers venv:
    bash scripts/setup_peers.sh
    /tmp/peers/bin/python scripts/make_filestorage_fixtures.py

It also reads back, with cv2.FileStorage, the rig files lumetric writes
(lumetric_rig.yml / .xml / .json in the same folder, written by
`LUMETRIC_WRITE_FIXTURES=1 cargo test -p lumetric --test filestorage_fixtures`) and stores
what OpenCV read in cv2_readback.json, which the tests compare with the rig.
"""
import json
import math
import os
import sys

import cv2
import numpy as np

OUT = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "crates", "lumetric", "tests", "fixtures", "filestorage")


def real(v):
    v = float(v)
    return "nan" if math.isnan(v) else ("inf" if v == math.inf else ("-inf" if v == -math.inf else v))


def mat_repr(a, dt):
    a = np.asarray(a)
    if a.ndim >= 4 or (a.ndim == 3 and a.shape[2] > 4):
        return {"type": "matrix", "sizes": list(a.shape), "dt": dt, "data": [real(v) for v in a.ravel()]}
    rows, cols = a.shape[0], (a.shape[1] if a.ndim > 1 else 1)
    ch = a.shape[2] if a.ndim == 3 else 1
    return {"type": "matrix", "rows": rows, "cols": cols, "dt": (f"{ch}{dt}" if ch > 1 else dt), "sizes": [],
            "data": [real(v) for v in a.ravel()]}


class Writer:
    """cv2.FileStorage plus a record of what was written, in lumetric's terms."""

    def __init__(self, path):
        self.fs = cv2.FileStorage(path, cv2.FILE_STORAGE_WRITE)
        self.stack = [{"type": "map", "entries": []}]

    def _put(self, name, value):
        top = self.stack[-1]
        if top["type"] == "map":
            top["entries"].append([name, value])
        else:
            top["items"].append(value)

    def write(self, name, value):
        top_is_seq = self.stack[-1]["type"] == "seq"
        key = "" if top_is_seq else name
        if isinstance(value, np.ndarray):
            self.fs.write(key, value)
            dt = {np.float64: "d", np.float32: "f", np.int32: "i", np.uint8: "u"}[value.dtype.type]
            self._put(name, mat_repr(value, dt))
        elif isinstance(value, tuple):
            # cv2 writes a tuple of numbers as an n x 1 matrix of doubles.
            self.fs.write(key, value)
            self._put(name, mat_repr(np.array(value, dtype=np.float64).reshape(-1, 1), "d"))
        elif isinstance(value, bool):
            raise TypeError(value)
        elif isinstance(value, int):
            self.fs.write(key, value)
            self._put(name, {"type": "int", "value": value})
        elif isinstance(value, float):
            self.fs.write(key, value)
            self._put(name, {"type": "real", "value": real(value)})
        else:
            self.fs.write(key, value)
            self._put(name, {"type": "str", "value": value})

    def start(self, name, kind, flow=False):
        flags = (cv2.FileNode_SEQ if kind == "seq" else cv2.FileNode_MAP) | (cv2.FileNode_FLOW if flow else 0)
        key = "" if self.stack[-1]["type"] == "seq" else name
        self.fs.startWriteStruct(key, flags)
        node = {"type": "seq", "items": []} if kind == "seq" else {"type": "map", "entries": []}
        self._put(name, node)
        self.stack.append(node)

    def end(self):
        self.fs.endWriteStruct()
        self.stack.pop()

    def close(self):
        self.fs.release()
        return self.stack[0]["entries"]


def shapes(w):
    """Every shape cv2.FileStorage writes that lumetric reads."""
    w.write("K", np.array([[1754.1123627841946, 0.0, 645.384741542759], [0.0, 1752.9027557721547, 529.4902280989559],
                           [0.0, 0.0, 1.0]]))
    w.write("dist", np.array([[-0.0711, -0.185, 0.00023, 0.00055, 1.84]]))
    w.write("img_shape", (1024, 1280))
    w.write("rms", 0.1234567890123)
    w.write("flags", 14)
    w.write("negative", -3)
    w.write("when", "Fri Jan  3 10:00:00 2025")
    # rvecs / tvecs as calibrateCamera returns them, stacked: N x 1, 3 channels.
    w.write("rvecs", np.array([[[0.1, -0.2, 0.3]], [[0.01, 0.02, -0.03]], [[1.5, -1e-9, 2e-5]]]))
    w.write("tvecs_f", np.array([[[10.0, 20.0, 700.0]], [[-5.5, 0.25, 650.0]]], dtype=np.float32))
    w.write("labels", np.array([[1, 2, 3], [4, 5, 6]], dtype=np.int32))
    w.write("mask", np.array([[0, 255], [7, 9]], dtype=np.uint8))
    w.write("volume", np.arange(16, dtype=np.float64).reshape(2, 2, 2, 2) * 0.5)
    w.start("numbers", "seq")
    for v in (1, 2.5, -7):
        w.write("", v)
    w.write("", "a string")
    w.end()
    w.start("views", "seq")
    for i, (name, err) in enumerate([("view_0.png", 0.12), ("view 1.png", 0.25)]):
        w.start("", "map")
        w.write("file", name)
        w.write("rms_px", err)
        w.write("index", i)
        w.end()
    w.end()
    w.start("rvec_list", "seq")
    w.write("", np.array([[0.1], [0.2], [0.3]]))
    w.write("", np.array([[-0.1], [0.0], [0.05]]))
    w.end()
    w.start("grid", "seq")
    for row in ([1, 2, 3], [4, 5, 6]):
        w.start("", "seq")
        for v in row:
            w.write("", v)
        w.end()
    w.end()
    w.start("flow_seq", "seq", flow=True)
    w.write("", 1)
    w.write("", 2)
    w.start("", "seq", flow=True)
    w.write("", 3)
    w.write("", 4.5)
    w.end()
    w.end()
    w.start("flow_map", "map", flow=True)
    w.write("width", 1920)
    w.write("height", 1080)
    w.write("label", "projector one")
    w.end()
    w.start("nested", "map")
    w.start("camera", "map")
    w.write("model", "pinhole")
    w.write("K", np.eye(3, dtype=np.float32) * 2.0)
    w.start("size", "map", flow=True)
    w.write("w", 640)
    w.write("h", 480)
    w.end()
    w.end()
    w.write("serial", "A-113")
    w.end()


def write_all(expected, name, fill):
    path = os.path.join(OUT, name)
    w = Writer(path)
    fill(w)
    expected[name] = w.close()
    size = os.path.getsize(path)
    assert size < 10_000, f"{name}: {size} bytes"


def procam(w, keys, size_keys=True):
    cam_k, cam_d, pro_k, pro_d, rot, tra = keys
    w.write(cam_k, np.array([[1754.1123627841946, 0.0, 645.384741542759], [0.0, 1752.9027557721547, 529.4902280989559],
                             [0.0, 0.0, 1.0]]))
    w.write(cam_d, np.array([[-0.0711, -0.185, 0.00023, 0.00055, 1.84]]))
    w.write(pro_k, np.array([[2496.633146421478, 0.0, 990.3216733040263], [0.0, 2495.8149904072193, 547.0095947242822],
                             [0.0, 0.0, 1.0]]))
    w.write(pro_d, np.array([[-0.0425, -0.66, -0.00069, 0.00106, 3.457]]))
    r, _ = cv2.Rodrigues(np.array([0.004, 0.0898, 0.0098]))
    w.write(rot, r)
    w.write(tra, np.array([[-108.18012009065924], [-5.1567303113233223], [-15.731733622707548]]))


def main():
    os.makedirs(OUT, exist_ok=True)
    expected = {}
    shape_files = ("shapes.yml", "shapes.xml", "shapes.json", "shapes.yml.gz", "shapes.xml.gz")
    for name in shape_files:
        write_all(expected, name, shapes)
    # The five hold the same entries: stored once.
    assert all(expected[n] == expected["shapes.yml"] for n in shape_files)
    for name in shape_files[1:]:
        del expected[name]

    # OpenCV's samples/cpp/stereo_calib.cpp: intrinsics.yml and extrinsics.yml, no image sizes.
    # (The sample uses CALIB_RATIONAL_MODEL: 8 coefficients; the rational terms are 0 here.)
    def intrinsics(w):
        w.write("M1", np.array([[1754.1123627841946, 0.0, 645.384741542759], [0.0, 1752.9027557721547, 529.4902280989559],
                                [0.0, 0.0, 1.0]]))
        w.write("D1", np.array([[-0.0711, -0.185, 0.00023, 0.00055, 1.84, 0.0, 0.0, 0.0]]))
        w.write("M2", np.array([[2496.633146421478, 0.0, 990.3216733040263], [0.0, 2495.8149904072193, 547.0095947242822],
                                [0.0, 0.0, 1.0]]))
        w.write("D2", np.array([[-0.0425, -0.66, -0.00069, 0.00106, 3.457, 0.0, 0.0, 0.0]]))

    def extrinsics(w):
        r, _ = cv2.Rodrigues(np.array([0.004, 0.0898, 0.0098]))
        t = np.array([[-108.18012009065924], [-5.1567303113233223], [-15.731733622707548]])
        k1 = np.array([[1754.1, 0, 645.4], [0, 1752.9, 529.5], [0, 0, 1.0]])
        k2 = np.array([[2496.6, 0, 990.3], [0, 2495.8, 547.0], [0, 0, 1.0]])
        r1, r2, p1, p2, q, _, _ = cv2.stereoRectify(k1, np.zeros(5), k2, np.zeros(5), (1280, 1024), r, t)
        for k, v in (("R", r), ("T", t), ("R1", r1), ("R2", r2), ("P1", p1), ("P2", p2), ("Q", q)):
            w.write(k, v)

    write_all(expected, "intrinsics.yml", intrinsics)
    write_all(expected, "extrinsics.yml", extrinsics)

    # kamino410/procam-calibration calibrate.py: calibration_result.xml (img_shape is
    # the camera image's numpy shape, (height, width); the projector size is not stored).
    def kamino(w):
        w.write("img_shape", (1024, 1280))
        w.write("rms", 0.42542493326352931)
        procam(w, ("cam_int", "cam_dist", "proj_int", "proj_dist", "rotation", "translation"))

    write_all(expected, "calibration_result.xml", kamino)
    write_all(expected, "calibration_result.yml", kamino)

    # A file with other key names, read through a key map (keys.toml beside it).
    def other(w):
        procam(w, ("CamMat", "CamDist", "ProMat", "ProDist", "R", "T"))
        w.write("CamSize", (1280, 1024))
        w.write("ProSize", (1920, 1080))

    write_all(expected, "cammat.yml", other)
    write_all(expected, "cammat.json", other)

    # One line per file (shapes.yml stands for every shapes.* file): small and diffable.
    with open(os.path.join(OUT, "expected.json"), "w") as f:
        f.write("{\n")
        f.write(",\n".join(f"{json.dumps(k)}: {json.dumps(v, separators=(',', ':'))}" for k, v in expected.items()))
        f.write("\n}\n")

    # What OpenCV reads from the files lumetric writes.
    readback = {}
    for name in ("lumetric_rig.yml", "lumetric_rig.xml", "lumetric_rig.json"):
        path = os.path.join(OUT, name)
        if not os.path.exists(path):
            print(f"{name}: missing (write it with LUMETRIC_WRITE_FIXTURES=1 cargo test -p lumetric --test filestorage_fixtures)")
            continue
        fs = cv2.FileStorage(path, cv2.FILE_STORAGE_READ)
        if not fs.isOpened():
            print(f"{name}: cv2.FileStorage cannot open it")
            sys.exit(1)
        got = {}
        for key in fs.root().keys():
            node = fs.getNode(key)
            if node.isString():
                got[key] = {"type": "str", "value": node.string()}
            elif node.isInt():
                got[key] = {"type": "int", "value": int(node.real())}
            elif node.isReal():
                got[key] = {"type": "real", "value": real(node.real())}
            else:
                m = node.mat()
                got[key] = {"type": "matrix", "rows": int(m.shape[0]), "cols": int(m.shape[1]) if m.ndim > 1 else 1,
                            "data": [real(v) for v in m.ravel()]}
        fs.release()
        readback[name] = got
        print(f"{name}: cv2.FileStorage read {len(got)} keys: {', '.join(got)}")
    with open(os.path.join(OUT, "cv2_readback.json"), "w") as f:
        json.dump({"opencv": cv2.__version__, "files": readback}, f, indent=1)
        f.write("\n")
    for name in sorted(os.listdir(OUT)):
        print(f"{name}: {os.path.getsize(os.path.join(OUT, name))} bytes")


if __name__ == "__main__":
    main()
