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
    )  # fmt: skip
    assert code == 0, err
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
