"""``handeye simulate --cameras`` and ``handeye calibrate --camera C1 --camera C2``: files, names,
missing views, the result's ``cameras``, and the errors."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from handeye.cli import main
from handeye.geometry import rotation_distance


def run(capsys: pytest.CaptureFixture[str], *argv: object) -> tuple[int, str, str]:
    code = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


@pytest.mark.parametrize("setup", ["eye-in-hand", "eye-to-hand"])
def test_simulate_then_calibrate_two_cameras(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], setup: str
) -> None:
    code, out, _ = run(
        capsys, "simulate", "-o", tmp_path, "--cameras", 2, "--missing", 0.15, "--poses", 18,
        "--setup", setup, "--seed", 2,
    )  # fmt: skip
    assert code == 0 and "2 cameras" in out
    truth = json.loads((tmp_path / "truth.json").read_text())
    result = tmp_path / "rig.json"
    code, out, err = run(
        capsys, "calibrate", "--robot", tmp_path / "robot.csv", "--setup", setup,
        "--camera", tmp_path / "camera0.csv", "--camera", tmp_path / "camera1.csv",
        "--frames", "base_link,tool0,left,right,board", "-o", result,
        "--report", tmp_path / "rig.html",
    )  # fmt: skip
    assert code == 0, err
    page = (tmp_path / "rig.html").read_text()
    assert "2 cameras, calibrated jointly (the cards: left)" in page and "<td>right</td>" in page
    assert "2 cameras (joint" in out and "right:" in out
    d = json.loads(result.read_text())
    assert [c["name"] for c in d["cameras"]] == ["left", "right"]
    assert d["X"]["parent"] == "tool0" and d["Y"]["parent"] == "base_link"
    for c, cam in enumerate(d["cameras"]):
        missing = truth["cameras"][c]["missing"]
        assert cam["n_poses"] <= 18 - len(missing)
        rel, rel_true = (
            np.asarray(cam["T_cam0_cam"]["matrix"]),
            np.asarray(truth["cameras"][c]["T_cam0_cam"]),
        )
        assert np.linalg.norm(rel[:3, 3] - rel_true[:3, 3]) < 3e-3
        assert np.degrees(rotation_distance(rel, rel_true)) < 0.3
    assert d["inputs"]["cameras"][1]["pairs"] == 18 - len(truth["cameras"][1]["missing"])


def test_a_row_of_nan_pairs_by_order(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """Files without stamps pair by order: a missing view is a row of nan."""
    assert run(capsys, "simulate", "-o", tmp_path, "--cameras", 2, "--poses", 12)[0] == 0
    lines = (tmp_path / "camera1.csv").read_text().splitlines()
    assert lines[0] == "x,y,z,qw,qx,qy,qz"
    lines[4] = ",".join(["nan"] * 7)
    (tmp_path / "camera1.csv").write_text("\n".join(lines) + "\n")
    code, out, err = run(
        capsys, "calibrate", "--robot", tmp_path / "robot.csv", "--camera-names", "a,b",
        "--camera", tmp_path / "camera0.csv", "--camera", tmp_path / "camera1.csv", "--json",
    )  # fmt: skip
    assert code == 0, err
    d = json.loads(out)
    assert [c["name"] for c in d["cameras"]] == ["a", "b"]
    assert d["inputs"]["cameras"][1]["pairs"] == 11 and d["cameras"][1]["n_poses"] <= 11


def test_json_on_stdout_and_the_errors(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert run(capsys, "simulate", "-o", tmp_path, "--cameras", 2, "--poses", 12)[0] == 0
    two = ["--camera", tmp_path / "camera0.csv", "--camera", tmp_path / "camera1.csv"]
    code, out, err = run(capsys, "calibrate", "--robot", tmp_path / "robot.csv", *two, "--json")
    assert code == 0, err
    d = json.loads(out)
    assert [c["name"] for c in d["cameras"]] == ["camera0", "camera1"]
    lines = (tmp_path / "camera1.csv").read_text().splitlines()
    (tmp_path / "short.csv").write_text("\n".join(lines[:-1]) + "\n")
    cases = [
        (["--camera", tmp_path / "camera0.csv", "--camera", tmp_path / "short.csv"],
         "short.csv has 11"),
        ([*two, "--method", "tsai"], "--method is not available with several cameras"),
        ([*two, "--camera-names", "a,b,c"], "--camera-names: 2 names expected, got 3"),
        ([*two, "--frames", "b,g,c,t"], "with 2 cameras expected 5 names"),
        ([*two, "--frames", "b,g,l,r,t", "--camera-names", "x,y"], "differ"),
        (["--camera", tmp_path / "camera0.csv", "--camera-names", "a"], "needs several cameras"),
    ]  # fmt: skip
    for extra, message in cases:
        code, _, err = run(capsys, "calibrate", "--robot", tmp_path / "robot.csv", *extra)
        assert code == 2 and message in err, (extra, err)


def test_the_benchmark_runs() -> None:
    pytest.importorskip("cv2")
    from test_benchmarks import run_benchmark

    out = run_benchmark("cameras.py", "--smoke")
    assert "| eye-to-hand | 3 | 2 | 2 |" in out and "ellipsoid (6 dof)" in out, out[-2000:]


def test_images_of_two_cameras(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """Two rendered image folders of one rig: each through the image pipeline, then jointly."""
    pytest.importorskip("cv2")
    from handeye import io
    from handeye.geometry import transform_inverse
    from handeye.sim import Noise
    from handeye.sim.cameras import simulate_cameras
    from handeye.sim.images import CAMERA, ImageNoise, board_frame, write_views
    from handeye.vision.intrinsics import Intrinsics, write_intrinsics

    K = np.diag([0.5, 0.5, 1.0]) @ CAMERA.K  # half the resolution: a quick test
    camera = Intrinsics(K=K, dist=CAMERA.dist, image_size=(512, 384))

    spec = "chessboard:9x6:0.02"
    d = simulate_cameras(8, 2, noise=Noise(0.01, 0.05), rng=3)
    G, gen = d.true_T_base_gripper, np.random.default_rng(0)
    for c in range(2):
        C = transform_inverse(d.X[c]) @ transform_inverse(G) @ d.Y[c]
        (tmp_path / f"cam{c}").mkdir()
        write_views(
            tmp_path / f"cam{c}", parse(spec), camera, C @ board_frame(spec), ImageNoise(), gen, 1
        )
    io.write_poses(tmp_path / "robot.csv", d.T_base_gripper)
    write_intrinsics(camera, tmp_path / "intrinsics.json")
    code, out, err = run(
        capsys, "calibrate", "--robot", tmp_path / "robot.csv", "--board", spec,
        "--images", tmp_path / "cam0", "--images", tmp_path / "cam1", "--no-cache", "--quiet",
        "--intrinsics", tmp_path / "intrinsics.json", "--intrinsics", tmp_path / "intrinsics.json",
        "--json",
    )  # fmt: skip
    assert code == 0, err
    rel = json.loads(out)["cameras"][1]["T_cam0_cam"]
    assert np.linalg.norm(np.asarray(rel["matrix"])[:3, 3] - d.T_cam0_cam[1][:3, 3]) < 1e-3
    code, _, err = run(
        capsys, "calibrate", "--robot", tmp_path / "robot.csv", "--board", spec,
        "--images", tmp_path / "cam0", "--images", tmp_path / "cam1",
        "--intrinsics", tmp_path / "intrinsics.json",
    )  # fmt: skip
    assert code == 2 and "once per --images folder (2), got 1" in err


def parse(spec: str):  # type: ignore[no-untyped-def]
    from handeye.vision.boards import parse_board

    return parse_board(spec)


def test_one_camera_is_the_one_camera_calibration(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """One --camera: no ``cameras`` key, and X, Y exactly those of ``handeye.calibrate``."""
    import handeye
    from handeye import io

    assert run(capsys, "simulate", "-o", tmp_path, "--poses", 12)[0] == 0
    code, out, err = run(
        capsys, "calibrate", "--robot", tmp_path / "robot.csv", "--camera", tmp_path / "camera.csv",
        "--json",
    )  # fmt: skip
    assert code == 0, err
    d = json.loads(out)
    G, C = (io.read_poses(tmp_path / f"{n}.csv").poses for n in ("robot", "camera"))
    expected = handeye.calibrate(G, C).to_dict()
    assert "cameras" not in d and d["X"] == expected["X"] and d["Y"] == expected["Y"]
    assert set(d) == {*expected, "inputs", "covariance"}
