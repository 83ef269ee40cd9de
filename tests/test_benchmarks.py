"""The benchmark scripts still run, each on a few trials: a renamed key or argument breaks a test
rather than the next recorded run (the figures themselves are in docs/benchmarks.md)."""

from __future__ import annotations

import contextlib
import io
import os
import runpy
import sys

import pytest

from conftest import REPO


def run_benchmark(*argv: str) -> str:
    """Run ``benchmarks/ARGV[0]`` with the other arguments as ``__main__`` in this process (the
    imports of a fresh interpreter, about 0.7 s a script, are not paid again), its standard
    output returned; a non-zero exit fails with the end of its standard error."""
    script = REPO / "benchmarks" / argv[0]
    out, err = io.StringIO(), io.StringIO()
    saved_argv, saved_path, saved_env = sys.argv, list(sys.path), dict(os.environ)
    cv2 = sys.modules.get("cv2")
    threads = cv2.getNumThreads() if cv2 is not None else None
    sys.argv = [str(script), *argv[1:]]
    sys.path.insert(0, str(script.parent))  # as ``python SCRIPT`` puts the script's folder first
    code: object = 0
    try:
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            runpy.run_path(str(script), run_name="__main__")
    except SystemExit as exc:
        code = exc.code
    finally:  # what a script sets for itself (threads, the path) is not left to the next tests
        sys.argv, sys.path[:] = saved_argv, saved_path
        os.environ.clear()
        os.environ.update(saved_env)
        cv2 = sys.modules.get("cv2")
        if cv2 is not None:
            cv2.setNumThreads(threads if threads is not None else cv2.getNumberOfCPUs())
    assert code in (0, None), f"exit {code!r}: {err.getvalue()[-3000:]}"
    return out.getvalue()


def test_accuracy_sections_run() -> None:
    pytest.importorskip("cv2")
    out = run_benchmark(
        "accuracy.py", "2", "--smoke", "--processes", "1",
        "--section", "closed-forms", "doctor",
    )  # fmt: skip
    for heading in ("### eye-in-hand: X, median error", "## The convention doctor"):
        assert heading in out, out[-2000:]


def test_rendered_sets_run() -> None:
    pytest.importorskip("cv2")
    out = run_benchmark(
        "rendered_sets.py", "--sets", "1", "--images", "8", "--workers", "1",
        "--setups", "eye-to-hand", "--boards", "chessboard:9x6:0.015",
    )  # fmt: skip
    assert "eye-to-hand: X error over 1 sets" in out and "| ours |" in out, out[-2000:]


def test_big_inputs_quick_runs() -> None:
    out = run_benchmark("big_inputs.py", "--quick")
    row = next(line for line in out.splitlines() if line.startswith("| 1200 |"))
    cells = [c.strip() for c in row.strip("|").split("|")]
    assert float(cells[4]) < 0.05 and float(cells[5]) < 1.0  # X error: deg, mm
    assert cells[7].endswith(f"of {1200 * 1199 // 2}")  # the pre-filter's sample is stated


def test_scale_benchmark_runs() -> None:
    out = run_benchmark("scale.py", "--smoke")
    assert "| 10 |" in out and "scale='auto' held the scale at 1" in out, out[-2000:]


def test_image_adequacy_runs() -> None:
    pytest.importorskip("cv2")
    out = run_benchmark(
        "image_adequacy.py", "--projected", "--pools", "1", "--pool", "8", "--sizes", "8",
    )  # fmt: skip
    assert "| 8 | 4 |" in out and "projected corners" in out, out[-2000:]


def test_uncertainty_benchmark_runs() -> None:
    out = run_benchmark("uncertainty.py", "--smoke")
    assert "| eye-to-hand | 10 |" in out and "| heteroscedastic | 10 |" in out, out[-2000:]


def test_robot_model_benchmark_runs() -> None:
    """benchmarks/robot_model.py --smoke: the link model's table, against both truths."""
    pytest.importorskip("cv2", reason="the benchmark runs OpenCV side by side")
    out = run_benchmark("robot_model.py", "--smoke", "--processes", "1")
    assert "| ur5e | eye-in-hand | 10 | physical |" in out
    assert "| ur5e | eye-to-hand | 10 | effective |" in out
    assert "95% ellipsoid holds X_eff" in out
