"""``benchmarks/boards.py`` still runs (printed sheets and one tag eye-to-hand), on one sheet and
one small set: a renamed key or argument breaks a test rather than the next recorded run (the
figures are in docs/benchmarks.md)."""

from __future__ import annotations

import shutil

import pytest

from test_benchmarks import run_benchmark


def test_boards_benchmark_smoke() -> None:
    pytest.importorskip("cv2")
    if shutil.which("chromium") is None and shutil.which("chromium-browser") is None:
        pytest.skip("headless Chromium not found")
    out = run_benchmark("boards.py", "--smoke")
    row = next(line for line in out.splitlines() if line.startswith("| `marker:"))
    cells = [c.strip() for c in row.strip("|").split("|")]
    assert float(cells[2]) < 0.01 and float(cells[4]) < 0.01  # page and marker size, mm
    assert cells[6] == "1/1" and float(cells[7]) < 0.1  # the view's corner RMS, px
    assert "## One tag, eye-to-hand: X error over 1 sets of 5 views" in out
    ours = next(line for line in out.splitlines() if line.startswith("| ours |"))
    assert float(ours.split("|")[4]) < 1.0  # translation median, mm
    assert "ours / best OpenCV, median:" in out
