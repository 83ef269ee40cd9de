"""The failed-fit test of ``handeye.calibrate`` (docs/benchmarks.md, "Security and robustness").

Two measurements:

- false alarms: :func:`handeye.calibration.fit_failure` on clean and noisy simulations (the noise
  regimes of the tests and of ``benchmarks/accuracy.py``, 5 to 20 poses, narrow and wide spreads,
  10-40% outliers), with the worst residual RMS seen;
- failures: how ``handeye.calibrate`` ends on camera poses paired with the wrong instants, robot
  translations of zero, and 5 poses of which 4 are outliers, over 20 seeds and both setups.

Run: ``PYTHONPATH=src python benchmarks/robustness.py`` (about 60 s on 2 shared cores);
``--failures`` runs the second part alone (it also runs on versions before the failed-fit test).
"""

from __future__ import annotations

import collections
import itertools
import sys
import time
import warnings

import numpy as np

import handeye
from handeye.geometry import rotation_distance
from handeye.sim import Noise, simulate

SETUPS = ("eye-in-hand", "eye-to-hand")
REGIMES = {
    "none": Noise.none(),
    "typical": Noise.typical(),
    "camera-dominant": Noise(0.005, 0.05, 0.1, 1.0),
    "robot-dominant": Noise(0.1, 1.0, 0.01, 0.1),
    "equal": Noise(0.05, 0.5, 0.05, 0.5),
    "rotation-heavy": Noise(0.1, 0.1, 0.1, 0.1),
    "translation-heavy": Noise(0.01, 1.0, 0.01, 1.0),
    "equal x5": Noise(0.25, 2.5, 0.25, 2.5),
    "noisy camera": Noise(0.1, 1.0, 0.5, 5.0),
}


def false_alarms() -> None:
    from handeye.calibration import fit_failure

    runs = alarms = 0
    worst_rot = worst_trans = 0.0
    grid = itertools.product(SETUPS, REGIMES.values(), (5, 10, 20), (10.0, 40.0), (0, 1))
    for setup, noise, n, spread, seed in grid:
        d = simulate(n, setup=setup, rng=seed, noise=noise, spread_deg=spread)
        cal = handeye.calibrate(d.T_base_gripper, d.T_cam_target, setup=setup, force=True)
        runs, alarms = runs + 1, alarms + (fit_failure(cal) is not None)
        worst_rot = max(worst_rot, cal.residuals.rotation_rms_deg)
        worst_trans = max(worst_trans, cal.residuals.translation_rms_mm)
    for setup, fraction, seed in itertools.product(SETUPS, (0.1, 0.2, 0.3, 0.4), range(5)):
        d = simulate(20, setup=setup, rng=seed, outlier_fraction=fraction)
        cal = handeye.calibrate(d.T_base_gripper, d.T_cam_target, setup=setup, force=True)
        runs, alarms = runs + 1, alarms + (fit_failure(cal) is not None)
    print(
        f"false alarms: {alarms} of {runs} fits; worst residuals {worst_rot:.2f} deg / "
        f"{worst_trans:.2f} mm RMS"
    )


def _cases(setup: str, seed: int) -> dict[str, tuple[np.ndarray, np.ndarray, np.ndarray]]:
    d = simulate(20, setup=setup, rng=seed)
    still = d.T_base_gripper.copy()
    still[:, :3, 3] = 0.0
    permutation = np.random.default_rng(seed).permutation(20)
    few = simulate(5, setup=setup, rng=seed, outlier_fraction=0.8)
    return {
        "shuffled camera stamps": (d.T_base_gripper, d.T_cam_target[permutation], d.X),
        "robot translations zero": (still, d.T_cam_target, d.X),
        "5 poses, 4 outliers": (few.T_base_gripper, few.T_cam_target, few.X),
    }


def failures() -> None:
    ends: collections.Counter[tuple[str, str]] = collections.Counter()
    for setup, seed in itertools.product(SETUPS, range(20)):
        for case, (G, C, X) in _cases(setup, seed).items():
            try:
                cal = handeye.calibrate(G, C, setup=setup)
                right = np.degrees(rotation_distance(cal.X, X)) < 1.0
                ends[(case, "exit 0, X right" if right else "exit 0, X wrong")] += 1
            except handeye.HandEyeError as exc:
                ends[(case, type(exc).__name__)] += 1
    for (case, end), count in sorted(ends.items()):
        print(f"{case}: {end}: {count} of 40")


def main() -> None:
    warnings.simplefilter("ignore")
    start = time.perf_counter()
    if "--failures" not in sys.argv:
        false_alarms()
    failures()
    print(f"{time.perf_counter() - start:.0f} s")


if __name__ == "__main__":
    main()
