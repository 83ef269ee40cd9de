"""The benchmark scripts still run, each on a few trials: a renamed key or argument breaks a test
rather than the next recorded run (the figures themselves are in docs/benchmarks.md)."""

from __future__ import annotations

import os
import subprocess
import sys

import pytest

from conftest import REPO


def run_benchmark(*argv: str) -> str:
    env = {**os.environ, "PYTHONPATH": str(REPO / "src")}
    done = subprocess.run(
        [sys.executable, str(REPO / "benchmarks" / argv[0]), *argv[1:]],
        capture_output=True,
        text=True,
        env=env,
        timeout=600,
    )
    assert done.returncode == 0, done.stderr[-3000:]
    return done.stdout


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
