"""``benchmarks/streams.py --smoke`` still runs (its recorded figures are in docs/benchmarks.md)."""

from __future__ import annotations

from test_benchmarks import run_benchmark


def test_streams_benchmark_smoke_runs() -> None:
    out = run_benchmark("streams.py", "--smoke")
    row = next(line for line in out.splitlines() if line.startswith("| **all** |"))
    cells = [c.strip() for c in row.strip("|").split("|")]
    assert float(cells[2]) < 1.0  # median offset error, ms
    e2e = [line for line in out.splitlines() if "| tum files |" in line]
    assert len(e2e) == 1, out[-2000:]
    for line in e2e:
        cells = [c.strip() for c in line.strip("|").split("|")]
        assert abs(float(cells[7])) < 5 * float(cells[8])  # offset error within 5 sigma
