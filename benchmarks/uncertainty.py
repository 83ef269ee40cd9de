"""The model-adequacy test and the kind of uncertainty (``handeye.estimation.uncertainty``).

1. The bound: the statistic ``T = tr(S C_jack) / p`` of ``auto`` on white-noise simulations
   (``Noise.typical()``, eye-in-hand and eye-to-hand), its percentiles per number of poses against
   ``adequacy_bound``, and the share of sets called inadequate (the false-alarm rate; the bound is
   meant to cover the 99th percentile).
2. Coverage when the model is wrong: camera noise that is not the model's (depth-dominant PnP
   noise, 5 mm along the line of sight and 0.3 mm across; Student-t tails with 3 degrees of
   freedom; heteroscedastic, half of the poses 4 times noisier), robot noise 0.02 deg / 0.2 mm:
   the share of per-axis 95% intervals of X (6 axes) that contain the truth, for the linearised
   covariance, the jackknife, and what ``auto`` reports (``uncertainty.kind`` chosen by the test),
   and how often the test chose the jackknife.

Run: ``PYTHONPATH=src python benchmarks/uncertainty.py [--sets N] [--smoke]``. Tables (markdown)
go to stdout.
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import sys  # noqa: E402
from collections.abc import Callable  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent))
import handeye  # noqa: E402
from accuracy import generator, tangent_error  # noqa: E402
from handeye.estimation.uncertainty import adequacy_bound  # noqa: E402
from handeye.geometry import matrix_from_rotvec  # noqa: E402
from handeye.sim import Noise, SimulatedData, simulate  # noqa: E402

Z_95 = 1.959964


def _camera(d: SimulatedData, rng: np.random.Generator, lateral: np.ndarray, along: np.ndarray,
            rot_deg: np.ndarray) -> np.ndarray:  # fmt: skip
    """The true camera poses with translation noise ``lateral`` (n,) across and ``along`` (n,)
    the line of sight (metres) and rotation noise ``rot_deg`` (n,), 1-sigma per axis."""
    T = d.true_T_cam_target.copy()
    t = T[:, :3, 3]
    u = t / np.linalg.norm(t, axis=1, keepdims=True)
    k = len(T)
    T[:, :3, 3] = (
        t
        + rng.normal(size=(k, 3)) * lateral[:, None]
        + u * (rng.normal(size=(k, 1)) * along[:, None])
    )
    rot = rng.normal(size=(k, 3)) * np.radians(rot_deg)[:, None]
    T[:, :3, :3] = T[:, :3, :3] @ matrix_from_rotvec(rot)
    return T  # fmt: skip


def depth(d: SimulatedData, rng: np.random.Generator) -> np.ndarray:
    k = len(d.true_T_cam_target)
    return _camera(d, rng, np.full(k, 0.3e-3), np.full(k, 5e-3), np.full(k, 0.05))


def heavy(d: SimulatedData, rng: np.random.Generator) -> np.ndarray:
    k = len(d.true_T_cam_target)
    s = np.sqrt(3.0 / rng.chisquare(3, size=k))
    return _camera(d, rng, 1e-3 * s, np.zeros(k), 0.1 * s)


def mixed(d: SimulatedData, rng: np.random.Generator) -> np.ndarray:
    k = len(d.true_T_cam_target)
    s = np.where(np.arange(k) % 2 == 0, 1.0, 4.0)
    return _camera(d, rng, 1e-3 * s, np.zeros(k), 0.1 * s)


CASES: dict[str, Callable[[SimulatedData, np.random.Generator], np.ndarray]] = {
    "depth-dominant": depth,
    "Student-t 3": heavy,
    "heteroscedastic": mixed,
}


def section_bound(sets: int, poses: tuple[int, ...]) -> None:
    print("\n### The bound: T on white noise (Noise.typical())\n")
    print("| setup | poses | median T | 95th | 99th | bound | called inadequate |")
    print("|---|---:|---:|---:|---:|---:|---:|")
    for setup in ("eye-in-hand", "eye-to-hand"):
        for n in poses:
            T = []
            for s in range(sets):
                d = simulate(n, setup=setup, noise=Noise.typical(), rng=generator(41, n, s))
                cal = handeye.calibrate(d.T_base_gripper, d.T_cam_target, setup=setup)
                T.append(cal.uncertainty.statistic)
            q = np.percentile(T, [50, 95, 99])
            bound = adequacy_bound(n)
            print(
                f"| {setup} | {n} | {q[0]:.3f} | {q[1]:.3f} | {q[2]:.3f} | {bound:.3f} | "
                f"{100 * np.mean(np.array(T) > bound):.1f}% |"
            )


def section_coverage(sets: int, poses: tuple[int, ...]) -> None:
    print("\n### Coverage of the per-axis 95% intervals of X when the noise model is wrong\n")
    print("| camera noise | poses | linearised | jackknife | reported | jackknife chosen |")
    print("|---|---:|---:|---:|---:|---:|")
    for name, make in CASES.items():
        for n in poses:
            rows = []
            for s in range(sets):
                d = simulate(n, noise=Noise(0.02, 0.2, 0.0, 0.0), rng=generator(42, n, s))
                T = make(d, generator(43, n, s))
                cal = handeye.calibrate(d.T_base_gripper, T)
                e, u = tangent_error(cal.X, d.X), cal.uncertainty
                inside = [
                    np.mean(np.abs(e) / np.sqrt(np.diag(c)) < Z_95)
                    for c in (u.linearised_X, u.jackknife_X, cal.covariance_X)
                ]
                rows.append((*inside, u.kind == "jackknife"))
            m = np.mean(rows, axis=0)
            print(
                f"| {name} | {n} | {100 * m[0]:.1f}% | {100 * m[1]:.1f}% | {100 * m[2]:.1f}% | "
                f"{100 * m[3]:.0f}% |"
            )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sets", type=int, default=300)
    parser.add_argument("--smoke", action="store_true", help="a few sets (the test suite's run)")
    args = parser.parse_args()
    sets, poses = (3, (10,)) if args.smoke else (args.sets, (6, 10, 20, 40, 80))
    print(f"{sets} sets per row; handeye {handeye.__version__}")
    section_bound(sets, poses)
    section_coverage(sets if args.smoke else sets // 3, poses[1:] if not args.smoke else poses)


if __name__ == "__main__":
    main()
