"""Two-camera calibration through Python: `calibrate_stereo` on board pairs rendered by the
virtual two-camera rig recovers the true rig with the bars of crates/lumetric-cli/tests/
stereo_cli.rs (calibrate_stereo_recovers_the_virtual_pair), its figures equal `lumetric
calibrate stereo`'s report.json and rig2.toml on the same images, and bad input is one line."""

import json
import subprocess

import cv2
import numpy as np
import pytest

import lumetric

BOARD = lumetric.Board.chessboard((9, 7), 12.0)


@pytest.fixture(scope="module")
def pairs():
    """The half-size demo pair and 8 board poses seen by both cameras (the CLI test's)."""
    vr = lumetric.VirtualStereoRig(0.5)
    return vr, vr.render_board_pairs(BOARD, 8, seed=11)


@pytest.fixture(scope="module")
def folders(pairs, tmp_path_factory):
    """The pairs as PNG files, camera 1's and camera 2's named alike."""
    _, views = pairs
    root = tmp_path_factory.mktemp("stereo_boards")
    a, b = root / "cam1", root / "cam2"
    a.mkdir()
    b.mkdir()
    for i, (f1, f2) in enumerate(zip(views["images1"], views["images2"])):
        assert cv2.imwrite(str(a / f"pose_{i:02}.png"), f1) and cv2.imwrite(str(b / f"pose_{i:02}.png"), f2)
    return root, a, b


def rotation_deg(r):
    return np.degrees(np.arccos(np.clip((np.trace(r) - 1.0) / 2.0, -1.0, 1.0)))


def test_calibrate_stereo_recovers_the_virtual_pair(pairs):
    vr, views = pairs
    assert views["images1"].shape == (8, 512, 640) and views["images2"].shape == (8, 512, 640)
    rig, report = lumetric.calibrate_stereo(list(views["images1"]), list(views["images2"]), BOARD)
    truth = vr.rig
    rms = report["stereo_rms_px"]
    deg = rotation_deg(np.asarray(rig.R) @ np.asarray(truth.R).T)
    dist = np.linalg.norm(np.subtract(rig.T, truth.T))
    assert rms < 0.2, rms
    assert deg < 0.1 and dist < 1.0, (deg, dist)
    assert abs(rig.K1[0, 0] / truth.K1[0, 0] - 1) < 0.005 and abs(rig.K2[0, 0] / truth.K2[0, 0] - 1) < 0.005
    assert report["paired"] == [True] * 8 and report["corners_per_view_camera1"] == [63] * 8
    assert report["camera2_from_camera1"]["baseline"] == pytest.approx(rig.baseline, rel=1e-12)
    assert report["fix_k3"] is True and rig.dist1[4] == 0.0
    # A view camera 2 did not see calibrates camera 1 only.
    rig2, r2 = lumetric.calibrate_stereo(list(views["images1"]), [None] + list(views["images2"][1:]), BOARD)
    assert r2["paired"] == [False] + [True] * 7 and r2["corners_per_view_camera2"][0] == 0
    assert r2["stereo_rms_px"] < 0.2 and np.linalg.norm(np.subtract(rig2.T, truth.T)) < 1.0


def test_calibrate_stereo_equals_the_cli(pairs, folders, cli):
    root, a, b = folders
    out = root / "cal"
    subprocess.run([str(cli), "calibrate", "stereo", "--camera1", str(a), "--camera2", str(b), "--board", "9x7",
                    "--square", "12", "--out", str(out)], check=True, capture_output=True)
    cli_report = json.loads((out / "report.json").read_text())
    cli_rig = lumetric.StereoRig.load(out / "rig2.toml")
    rig, report = lumetric.calibrate_stereo(a, b, BOARD)
    for key, value in report.items():
        assert value == cli_report[key], key
    np.testing.assert_array_equal(rig.K1, cli_rig.K1)
    np.testing.assert_array_equal(rig.K2, cli_rig.K2)
    np.testing.assert_array_equal(rig.R, cli_rig.R)
    assert rig.dist1 == cli_rig.dist1 and rig.dist2 == cli_rig.dist2 and rig.T == cli_rig.T
    # The arrays give the same figures as the files they were written to.
    _, views = pairs
    _, from_arrays = lumetric.calibrate_stereo(list(views["images1"]), list(views["images2"]), BOARD)
    for key in ("stereo_rms_px", "camera1_rms_px", "camera2_rms_px", "per_view_camera2_rms_px", "camera2_from_camera1"):
        assert from_arrays[key] == report[key], key


def test_bad_stereo_input_is_one_line(pairs, folders):
    _, views = pairs
    root, a, b = folders
    one = list(views["images1"])
    with pytest.raises(lumetric.BadInputError, match=r"^images1, images2: 8 and 7 images, expected one camera-2"):
        lumetric.calibrate_stereo(one, one[:7], BOARD)
    with pytest.raises(lumetric.BadInputError, match=r"^images2: 2 images, expected at least 3 board poses"):
        lumetric.calibrate_stereo(one, one[:2] + [None] * 6, BOARD)
    with pytest.raises(lumetric.BadInputError, match=r"^images1 .*: not a folder"):
        lumetric.calibrate_stereo(root / "absent", b, BOARD)
    lone = root / "lone"
    lone.mkdir()
    cv2.imwrite(str(lone / "extra.png"), views["images2"][0])
    with pytest.raises(lumetric.BadInputError, match=r"extra has no image of the same name in images1"):
        lumetric.calibrate_stereo(a, lone, BOARD)
    for e in (lumetric.BadInputError,):
        with pytest.raises(e) as info:
            lumetric.calibrate_stereo(one, list(views["images2"][:4]) + [np.zeros((10, 10), np.uint8)] * 4, BOARD)
        assert "\n" not in str(info.value) and "images2[4]" in str(info.value)
