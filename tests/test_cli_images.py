"""``handeye calibrate --images`` and ``handeye detect``: outputs, the report entries, bad input."""

from __future__ import annotations

import base64
import json
import re
import shutil
from pathlib import Path

import numpy as np
import pytest

from handeye import io
from handeye.cli import main
from handeye.geometry import rotation_distance, translation_distance

cv2 = pytest.importorskip("cv2")


def run(capsys: pytest.CaptureFixture[str], *argv: str) -> tuple[int, str, str]:
    code = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


def images_args(rs, tmp_path: Path, *extra, robot=None, images=None, board=None) -> list:
    """``handeye calibrate --robot --images --board`` on a rendered set, parts replaced; the
    detection cache is shared by the tests of the session."""
    return [
        *("calibrate", "--robot", robot or rs.robot_path, "--images", images or rs.folder),
        *("--board", board or rs.board, "--cache-dir", rs.folder.parent / "cache", *extra),
    ]


STAGE_LINE = re.compile(r"^handeye: (detection|intrinsics|selection|start|refinement): ")


def assert_one_line_error(code: int, err: str, pattern: str) -> None:
    """One error line, no traceback (the plain stage lines before it, of a stderr that is not a
    terminal, aside)."""
    assert code == 2
    assert "Traceback" not in err
    lines = [line for line in err.strip().splitlines() if not STAGE_LINE.match(line)]
    assert len(lines) == 1 and lines[0].startswith("handeye: error: "), err
    assert pattern in lines[0], lines[0]


def test_calibrate_from_images_writes_the_image_fields(rendered_set, tmp_path, capsys) -> None:
    result = tmp_path / "result.json"
    code, out, _ = run(capsys, *images_args(rendered_set, tmp_path, "-o", result))
    assert code == 0
    assert "intrinsics (plumb_bob, calibrated from the images, RMS" in out
    assert "corners through the robot chain: RMS" in out and "over 8 of 8 images" in out
    d = json.loads(result.read_text())
    assert set(d["intrinsics"]) >= {"K", "dist", "image_size", "model", "rms"}
    assert d["intrinsics"]["image_size"] == [640, 480]
    assert len(d["reprojection_px"]["per_image"]) == 8 and d["reprojection_px"]["rms"] < 0.5
    assert [im["name"] for im in d["images"]] == [f"image_{k:03d}.png" for k in range(8)]
    assert all(im["used"] for im in d["images"])
    assert d["inputs"]["pairs"] == 8 and d["inputs"]["board"] == rendered_set.board
    X = np.array(d["X"]["matrix"])
    assert rotation_distance(X, rendered_set.X) < np.radians(0.6)
    assert translation_distance(X, rendered_set.X) < 3e-3


def test_given_intrinsics_and_json_on_stdout(rendered_set, tmp_path, capsys) -> None:
    intrinsics = rendered_set.folder / "intrinsics.json"
    args = images_args(rendered_set, tmp_path, "--intrinsics", intrinsics, "--json")
    code, out, _ = run(capsys, *args, "--no-cache")
    assert code == 0
    d = json.loads(out)
    assert d["intrinsics"]["source"] == "given" and not d["intrinsics"]["refined_through_chain"]
    np.testing.assert_allclose(d["intrinsics"]["K"], rendered_set.intrinsics.K)
    assert d["inputs"]["intrinsics"] == str(intrinsics)


def test_report(rendered_set, tmp_path, capsys) -> None:
    report = tmp_path / "report.html"
    code, _, err = run(capsys, *images_args(rendered_set, tmp_path, "--report", report))
    assert code == 0, err
    html = report.read_text()
    assert report.stat().st_size < 5e6
    assert html.count('<figure class="image') == 8 and "px RMS" in html


def test_report_entries(kuka_calibration) -> None:
    """The ``images=`` list for ``handeye.report.write_report``: 28 thumbnails, small enough for a
    report under 5 MB, with the detected and predicted corners in thumbnail coordinates."""
    from handeye.vision.overlays import THUMBNAIL_SIDE, report_images

    entries = report_images(kuka_calibration)
    assert len(entries) == 28
    total = sum(len(e["png_base64"]) for e in entries)
    assert total < 4e6
    first = entries[0]
    assert first["name"] == "im_01.png" and first["used"] and first["reason"] is None
    assert first["size"] == [THUMBNAIL_SIDE, 200]  # 1920x1200 scaled by 1/6
    png = base64.b64decode(first["png_base64"])
    thumb = cv2.imdecode(np.frombuffer(png, np.uint8), cv2.IMREAD_UNCHANGED)
    assert thumb.shape == (200, THUMBNAIL_SIDE)
    detected, predicted = np.array(first["detected"]), np.array(first["predicted"])
    assert detected.shape == predicted.shape == (408, 2)
    record = kuka_calibration.images[0]
    np.testing.assert_allclose(detected, (record.image_points + 0.5) / 6.0)
    # predicted through the chain: a thumbnail pixel or so from the detected corners
    rms_full = np.sqrt(np.mean(np.sum((6.0 * (predicted - detected)) ** 2, axis=1)))
    assert rms_full == pytest.approx(first["rms_px"], rel=1e-6)


def test_detect_writes_poses_and_a_per_image_report(rendered_set, tmp_path, capsys) -> None:
    camera = tmp_path / "camera.csv"
    code, out, _ = run(
        capsys, "detect", "--images", rendered_set.folder, "--board", rendered_set.board,
        "--intrinsics", rendered_set.folder / "intrinsics.json", "-o", camera, "--no-cache",
    )  # fmt: skip
    assert code == 0
    assert "8 of 8 images with a pose" in out
    assert all(f"image_{k:03d}.png" in out for k in range(8))
    poses = io.read_poses(camera).poses
    assert poses.shape == (8, 4, 4)
    # best-RMS PnP with the true camera: the true board poses, to PnP's accuracy on a small board
    assert np.all(np.degrees(rotation_distance(poses, rendered_set.T_cam_target)) < 1.0)
    assert np.all(translation_distance(poses, rendered_set.T_cam_target) < 3e-3)


def test_detect_with_the_robot(rendered_set, tmp_path, capsys) -> None:
    folder = tmp_path / "images"
    shutil.copytree(rendered_set.folder, folder)
    (folder / "image_002.png").write_bytes(b"\x89PNG broken")
    camera, robot = tmp_path / "camera.tum", tmp_path / "robot.tum"
    code, out, _ = run(
        capsys, "detect", "--images", folder, "--board", rendered_set.board,
        "-o", camera, "--robot", rendered_set.robot_path, "--robot-out", robot,
        "--intrinsics-out", tmp_path / "camera.yaml", "--cache-dir", tmp_path / "cache",
    )  # fmt: skip
    assert code == 0
    assert "7 of 8 images with a pose" in out and "unreadable image" in out
    assert "chain px" in out
    cam, rob = io.read_poses(camera).poses, io.read_poses(robot).poses
    assert cam.shape == rob.shape == (7, 4, 4)
    keep = [k for k in range(8) if k != 2]
    np.testing.assert_allclose(rob, rendered_set.T_base_gripper[keep], atol=1e-9)
    assert (tmp_path / "camera.yaml").is_file()
    # the pairs calibrate again from the files
    code, out, _ = run(capsys, "calibrate", "--robot", robot, "--camera", camera)
    assert code == 0 and "over 7 poses" in out


def test_unreadable_image_is_reported_not_fatal(rendered_set, tmp_path, capsys) -> None:
    folder = tmp_path / "images"
    shutil.copytree(rendered_set.folder, folder)
    (folder / "image_005.png").write_text("text, not an image")
    code, out, _ = run(capsys, *images_args(rendered_set, tmp_path, "-o", tmp_path / "r.json",
                                            images=folder))  # fmt: skip
    assert code == 0
    assert "not used: image_005.png (unreadable image" in out
    assert "over 7 of 8 images" in out
    used = [im["used"] for im in json.loads((tmp_path / "r.json").read_text())["images"]]
    assert used == [True] * 5 + [False] + [True] * 2


@pytest.mark.parametrize(("lines", "expected"), [(7, "8 images but 7 robot poses"),
                                                 (9, "8 images but 9 robot poses")])  # fmt: skip
def test_counts_must_match(rendered_set, tmp_path, capsys, lines: int, expected: str) -> None:
    robot = tmp_path / "robot.csv"
    poses = np.concatenate([rendered_set.T_base_gripper] * 2)[:lines]
    io.write_poses(robot, poses)
    code, _, err = run(capsys, *images_args(rendered_set, tmp_path, robot=robot))
    assert_one_line_error(code, err, expected)


def test_bad_input_is_one_line(rendered_set, tmp_path, capsys) -> None:
    empty = tmp_path / "empty"
    empty.mkdir()
    cases = [
        ({"images": empty}, "no images"),
        ({"board": "chessboard:6x4:0.02"}, "not found in any of the 8 images"),
        ({"board": "chessboard:6x4"}, "chessboard takes 3 fields"),
        ({"board": "chessboard:8x5:20"}, "20 mm is 0.02"),
    ]
    for change, expected in cases:
        code, _, err = run(capsys, *images_args(rendered_set, tmp_path, **change))
        assert_one_line_error(code, err, expected)
    missing = images_args(rendered_set, tmp_path, "--intrinsics", tmp_path / "missing.yaml")
    assert_one_line_error(*run(capsys, *missing)[::2], "no such intrinsics file")
    code, _, err = run(capsys, "calibrate", "--robot", rendered_set.robot_path, "--images",
                       rendered_set.folder)  # fmt: skip
    assert_one_line_error(code, err, "needs --robot FILE, --images DIR and --board SPEC")
    code, _, err = run(capsys, "detect", "--images", empty, "--board", rendered_set.board)
    assert_one_line_error(code, err, "no images")


@pytest.mark.parametrize(
    ("option", "name", "expected"),
    [
        ("-o", "camera.dat", "cannot tell a pose format from the name"),
        ("--robot-out", "robot.dat", "cannot tell a pose format from the name"),
        ("--intrinsics-out", "camera.ini", "cannot write intrinsics as format of suffix '.ini'"),
    ],
)
def test_detect_output_names_are_checked_before_anything_is_written(
    rendered_set, tmp_path, capsys, option: str, name: str, expected: str
) -> None:
    outputs = {"-o": "camera.csv", "--robot-out": "robot.csv", "--intrinsics-out": "camera.yaml"}
    outputs[option] = name
    args = [a for opt, file in outputs.items() for a in (opt, tmp_path / file)]
    code, _, err = run(
        capsys, "detect", "--images", rendered_set.folder, "--board", rendered_set.board,
        "--robot", rendered_set.robot_path, "--cache-dir", tmp_path / "cache", *args,
    )  # fmt: skip
    assert_one_line_error(code, err, expected)
    assert list(tmp_path.iterdir()) == []  # nothing written, no detection run (no cache)
