"""Big inputs: `handeye calibrate -o r.json --report r.html` end to end on simulated files.

For each pose count, `handeye simulate` writes the robot and camera files (typical noise:
0.02 deg / 0.2 mm robot, 0.1 deg / 1 mm camera, 1 sigma per axis) and the truth; the command
then runs in its own process, timed (wall clock) with its peak resident memory (the child's
``ru_maxrss`` from ``os.wait4``), and the X it wrote is compared with the truth.

    python benchmarks/big_inputs.py              # 1000, 5000, 20000, 100000 poses
    python benchmarks/big_inputs.py 5000 --no-report
    python benchmarks/big_inputs.py --quick      # 1200 poses, a smoke test of a few seconds

Prints a markdown table: poses, wall time (s), CPU time (user + system, s: what the wall time
is on an otherwise idle machine, up to BLAS threads), peak RSS (MB), X error (rotation deg,
translation mm), the poses kept as inliers, and the screening's sample of pose pairs.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

NOISE = "0.02,0.2,0.1,1.0"
COUNTS = (1000, 5000, 20000, 100000)


def _cli(*args: str) -> list[str]:
    return [sys.executable, "-m", "handeye", *args]


def run_measured(argv: list[str]) -> tuple[float, float, float]:
    """Wall time (s), CPU time (user + system, s) and peak RSS (MB) of one child process;
    raises on a non-zero exit."""
    start = time.perf_counter()
    child = subprocess.Popen(argv, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    _, status, usage = os.wait4(child.pid, 0)
    wall = time.perf_counter() - start
    err = child.stderr.read().decode() if child.stderr else ""
    if os.waitstatus_to_exitcode(status) != 0:
        raise RuntimeError(f"{' '.join(argv)} failed: {err[-2000:]}")
    return wall, usage.ru_utime + usage.ru_stime, usage.ru_maxrss / 1024.0  # kB on Linux


def _x_error(result: Path, truth: Path) -> tuple[float, float]:
    """Rotation (deg) and translation (mm) error of the X written against the truth."""
    X = np.array(json.loads(result.read_text())["X"]["matrix"])
    X_true = np.array(json.loads(truth.read_text())["X"])
    cos = (np.trace(X[:3, :3].T @ X_true[:3, :3]) - 1.0) / 2.0
    return float(np.degrees(np.arccos(np.clip(cos, -1.0, 1.0)))), float(
        1e3 * np.linalg.norm(X[:3, 3] - X_true[:3, 3])
    )


def run(n: int, folder: Path, report: bool, seed: int) -> dict[str, float | int | str]:
    """One row of the table for ``n`` poses."""
    data = folder / f"sim{n}"
    subprocess.run(
        _cli("simulate", "-o", str(data), "--poses", str(n), "--noise", NOISE, "--seed", str(seed)),
        check=True,
        stdout=subprocess.DEVNULL,
    )
    out = folder / f"r{n}.json"
    argv = _cli(
        "calibrate", "--robot", str(data / "robot.csv"), "--camera", str(data / "camera.csv"),
        "-o", str(out),
    )  # fmt: skip
    if report:
        argv += ["--report", str(folder / f"r{n}.html")]
    wall, cpu, rss = run_measured(argv)
    rot, trans = _x_error(out, data / "truth.json")
    result = json.loads(out.read_text())
    return {
        "n": n,
        "wall_s": wall,
        "cpu_s": cpu,
        "rss_mb": rss,
        "rot_deg": rot,
        "trans_mm": trans,
        "inliers": int(np.sum(result["inliers"])),
        "pairs": _screened_pairs(n),
    }


def _screened_pairs(n: int) -> str:
    """The congruence pre-filter's pose pairs: all of them, or the partner sample."""
    from handeye.estimation.robust import screening_pairs

    used, total = screening_pairs(n)
    return f"all {total}" if used == total else f"{used} of {total}"


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("counts", nargs="*", type=int, help=f"pose counts (default {COUNTS})")
    parser.add_argument("--quick", action="store_true", help="1200 poses only (smoke test)")
    parser.add_argument("--no-report", action="store_true", help="without --report")
    parser.add_argument("--seed", type=int, default=1)
    args = parser.parse_args(argv)
    counts = (1200,) if args.quick else tuple(args.counts) or COUNTS
    print(f"`handeye calibrate -o r.json{'' if args.no_report else ' --report r.html'}`, "
          f"simulated files (noise {NOISE}), {os.cpu_count()} cores\n")  # fmt: skip
    print(f"load average before: {os.getloadavg()[0]:.1f}\n")
    print("| poses | wall time (s) | CPU time (s) | peak RSS (MB) | X error (deg) | X error (mm) "
          "| inliers | pre-filter pairs |")  # fmt: skip
    print("|---:|---:|---:|---:|---:|---:|---:|---|")
    with tempfile.TemporaryDirectory() as tmp:
        for n in counts:
            r = run(n, Path(tmp), not args.no_report, args.seed)
            print(
                f"| {r['n']} | {r['wall_s']:.1f} | {r['cpu_s']:.1f} | {r['rss_mb']:.0f} "
                f"| {r['rot_deg']:.4f} "
                f"| {r['trans_mm']:.3f} | {r['inliers']} | {r['pairs']} |",
                flush=True,
            )


if __name__ == "__main__":
    main()
