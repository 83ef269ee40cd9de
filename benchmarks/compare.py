"""``handeye.compare``: the false alarm rate of its "moved" test on pairs of calibrations of an
unchanged rig, and how often it detects a camera that moved by 1 mm and 0.1 deg.

A pair: one rig (X, Y), two pose sets of 20 poses each (the two halves of one simulated set of
40: other stations, independent noise), each calibrated with ``auto`` (noise levels estimated, or
given where the table says so), then ``handeye.compare(old, new)`` at the 5% level. For a
moved camera, the second half's camera poses are those of the camera moved by ``delta``
(1 mm in a random direction, 0.1 deg about a random axis, in the camera's frame: eye-in-hand
``X' = X delta``, eye-to-hand ``Y' = Y delta``) from the same true robot poses, with fresh
camera noise. Setups alternate (even seeds eye-in-hand, odd eye-to-hand).

Regimes: ``handeye.sim.simulate`` with its typical noise (robot 0.02 deg / 0.2 mm, camera 0.1
deg / 1 mm) and with a precise camera (0.05 deg / 0.5 mm); ``handeye.sim.simulate_arm`` (UR5e,
Panda, iiwa 14 in turn: the arm's systematic errors, identical in both halves, as for one robot
recalibrated; camera 0.05 deg / 0.5 mm), and the same calibrated with the joint readings and
the arm's chain (``robot_model="auto"``: the link model where held-out prediction chooses it;
compare takes the part of the intervals the arm's link errors account for, the same in both
halves, out of the covariance of their difference). Each with the full covariance
(Calibration objects, or result files with their ``covariance``) and with the per-axis sigmas
alone (result files without it).

Run: ``PYTHONPATH=src python benchmarks/compare.py [--pairs N] [--processes P] [--regimes K ...]
[--smoke]`` (``--regimes``: the rows' indices, 0-3 the rows of :data:`REGIMES`, 4 the first
with the noise levels given).
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import contextlib  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent))
import handeye  # noqa: E402
from accuracy import run_trials  # noqa: E402
from handeye.geometry import matrix_from_rotvec, transform_from, transform_inverse  # noqa: E402
from handeye.sim import Noise, add_noise, simulate  # noqa: E402
from handeye.sim.arms import ARMS, ArmErrors, simulate_arm  # noqa: E402

REGIMES = {
    "simulate, camera 0.1 deg / 1 mm": ("sim", Noise(0.02, 0.2, 0.1, 1.0)),
    "simulate, camera 0.05 deg / 0.5 mm": ("sim", Noise(0.02, 0.2, 0.05, 0.5)),
    "real arms, camera 0.05 deg / 0.5 mm": ("arm", Noise(0.0, 0.0, 0.05, 0.5)),
    "real arms with joints, camera 0.05 deg / 0.5 mm": ("joints", Noise(0.0, 0.0, 0.05, 0.5)),
}
LEVEL = 0.05


def pair_data(regime: str, seed: int, n: int) -> tuple:
    """(setup, X, Y, reported G, true G, measured C, camera noise, joint readings, chain) of 2n
    poses (no joints or chain for ``simulate``)."""
    kind, noise = REGIMES[regime]
    setup = "eye-in-hand" if seed % 2 == 0 else "eye-to-hand"
    if kind == "sim":
        d = simulate(2 * n, setup=setup, noise=noise, rng=seed)
        G, G_true, C = d.T_base_gripper, d.true_T_base_gripper, d.T_cam_target
        return setup, d.X, d.Y, G, G_true, C, noise, None, None
    arm = list(ARMS)[seed % len(ARMS)]
    d = simulate_arm(
        arm,
        2 * n,
        setup=setup,
        errors=ArmErrors.realistic(),
        camera_rotation_deg=noise.camera_rotation_deg,
        camera_translation_mm=noise.camera_translation_mm,
        rng=seed,
    )
    G, G_true, C = d.T_base_gripper, d.true_T_base_gripper, d.T_cam_target
    if kind == "arm":
        return setup, d.X, d.Y, G, G_true, C, noise, None, None
    return setup, d.X, d.Y, G, G_true, C, noise, d.joint_readings, ARMS[arm].chain()


def camera_move(gen: np.random.Generator) -> np.ndarray:
    """The camera's move: 0.1 deg about a random axis, 1 mm in a random direction."""
    axis, direction = gen.standard_normal(3), gen.standard_normal(3)
    return transform_from(
        matrix_from_rotvec(np.radians(0.1) * axis / np.linalg.norm(axis)),
        1e-3 * direction / np.linalg.norm(direction),
    )


def moved_camera(setup, X, Y, G_true, noise, gen):
    """Camera poses (n, 4, 4) seen after the camera moved by 1 mm and 0.1 deg."""
    delta = camera_move(gen)
    if setup == "eye-in-hand":
        C = transform_inverse(X @ delta) @ transform_inverse(G_true) @ Y
    else:
        C = transform_inverse(Y @ delta) @ G_true @ X
    return add_noise(
        C, np.radians(noise.camera_rotation_deg), noise.camera_translation_mm / 1e3, gen
    )


def bound(setup, X, Y, G_true, noise, n):
    """The summed Cramér-Rao bounds (12, 12) of the two halves' estimates of (X, Y): the
    covariance of their difference with the covariances known exactly (``simulate`` only: for an
    arm, the systematic errors are not in it)."""
    from handeye.estimation.likelihood import cramer_rao_bound

    if setup == "eye-in-hand":
        C0 = transform_inverse(X) @ transform_inverse(G_true) @ Y
    else:
        C0 = transform_inverse(Y) @ G_true @ X
    kw = {"setup": setup, "noise": noise.model()}
    return sum(cramer_rao_bound(G_true[h], C0[h], X, Y, **kw) for h in (slice(n), slice(n, None)))


def smaller_p(S: np.ndarray):
    """The smaller "only it changed" p-value (chi-square, 6 dof) of differences (k, 12) whose
    covariance ``S`` is known: ``handeye.compare``'s decision with it is ``smaller_p(d) < LEVEL /
    2`` (Bonferroni)."""
    from scipy.stats import chi2

    from handeye.compare import _whitening

    B = [_whitening(S, np.arange(12) // 6 == k) for k in (0, 1)]

    def p_min(d: np.ndarray) -> np.ndarray:
        return np.minimum(*(chi2.sf(np.sum((d @ b) ** 2, axis=1), 6) for b in B))

    return p_min


def trial(task: tuple) -> dict:
    from scipy.stats import chi2

    from handeye.geometry import tangent_difference

    regime, seed, n, given = task
    setup, X, Y, G, G_true, C, noise, q, chain = pair_data(regime, seed, n)
    model = noise.model() if given and REGIMES[regime][0] == "sim" else None
    kw: dict = {"setup": setup, "noise": model}
    first, second = dict(kw), dict(kw)
    if q is not None:  # the robot's link model chosen from the joint readings
        first.update(joints=q[:n], kinematics=chain)
        second.update(joints=q[n:], kinematics=chain)
    a = handeye.calibrate(G[:n], C[:n], **first)
    b = handeye.calibrate(G[n:], C[n:], **second)
    gen = np.random.default_rng(10_000 + seed)
    m = handeye.calibrate(G[n:], moved_camera(setup, X, Y, G_true[n:], noise, gen), **second)
    out = {}
    sim = REGIMES[regime][0] == "sim"
    exact = smaller_p(bound(setup, X, Y, G_true, noise, n)) if sim else None
    for label, new in (("null", b), ("moved", m)):
        d = tangent_difference(np.stack([new.X, new.Y]), np.stack([a.X, a.Y])).reshape(1, 12)
        out[f"{label} exact"] = bool(exact(d)[0] < LEVEL / 2) if exact else float("nan")
        full = handeye.compare(a, new, alpha=LEVEL)
        diag = handeye.compare(a.to_dict(), new.to_dict(), alpha=LEVEL)
        cam = full.camera
        t = full.total
        out[label] = (
            full.moved,  # the decision: X or Y alone, Bonferroni
            t.p_value < LEVEL,  # the joint test of 12 components
            getattr(full, cam).p_value < LEVEL,
            diag.moved,
            t.statistic,
            chi2.sf(t.statistic, t.dof) < LEVEL,  # the chi-square law alone
            t.denominator_dof,
        )
    out["jackknife"] = a.uncertainty is not None and a.uncertainty.kind == "jackknife"
    out["links"] = a.robot_model is not None and a.robot_model.chosen == "links"
    return out


def table(results: dict, pairs: int) -> None:
    se = np.sqrt(LEVEL * (1 - LEVEL) / pairs)
    print(f"\nFalse alarms (unchanged rig) and detections (camera moved 1 mm / 0.1 deg) of "
          f"handeye.compare at the {LEVEL:.0%} level; {pairs} pairs of 20-pose calibrations "
          f"per row (binomial SE of a 5% rate: {se:.1%}).\n")  # fmt: skip
    print(
        "| data | noise levels | false alarm: moved (X or Y alone, Bonferroni) | false alarm: "
        "X and Y jointly (12 dof) | false alarm: camera alone (6 dof) | false alarm: per-axis "
        "sigmas only | detected: moved | detected: X and Y jointly | detected: camera alone | "
        "detected: per-axis sigmas only | mean joint chi2 (12 expected) | false alarm: joint, "
        "chi-square law alone | median denominator dof m | link model chosen (OLD) | false "
        "alarm: moved, covariances exact (the same estimates) | detected: the same |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|")
    for (regime, given), rows in results.items():
        null = np.array([r["null"][:4] for r in rows], dtype=float)
        moved = np.array([r["moved"][:4] for r in rows], dtype=float)
        chi2 = np.mean([r["null"][4] for r in rows])
        before = np.mean([r["null"][5] for r in rows])
        m = np.median([r["null"][6] for r in rows])
        links = np.mean([r["links"] for r in rows])
        exact = [np.mean([r[f"{k} exact"] for r in rows]) for k in ("null", "moved")]
        cells = [f"{v:.1%}" for v in (*null.mean(0), *moved.mean(0))]
        print(f"| {regime} | {'given' if given else 'estimated'} | " + " | ".join(cells)
              + f" | {chi2:.2f} | {before:.1%} | {m:.0f} | {links:.0%} | "
              + " | ".join("-" if np.isnan(v) else f"{v:.1%}" for v in exact) + " |")  # fmt: skip


def oracle(regime: str, seed: int, n: int) -> tuple[float, ...]:
    """The power of each test at the Cramér-Rao bound (both covariances known exactly) for this
    pair's move: the ceiling of any estimate of them. Neyman-Pearson knowing the move's direction,
    the joint chi-square (12 dof), the camera's block alone (6 dof), the camera's "only it
    changed" (6 dof), and the decision (either, Bonferroni: by Monte Carlo)."""
    from scipy.stats import chi2, ncx2, norm

    from handeye.geometry import tangent_difference

    setup, X, Y, _, G_true, _, noise, _, _ = pair_data(regime, seed, n)
    S = bound(setup, X, Y, G_true, noise, n)
    delta = camera_move(np.random.default_rng(10_000 + seed))  # the same move as trial()'s
    X2, Y2 = (X @ delta, Y) if setup == "eye-in-hand" else (X, Y @ delta)
    d = tangent_difference(np.stack([X2, Y2]), np.stack([X, Y])).ravel()
    cam = slice(0, 6) if setup == "eye-in-hand" else slice(6, 12)
    lam = float(d @ np.linalg.solve(S, d))  # "only the camera changed" reads all of it
    lam_block = float(d[cam] @ np.linalg.solve(S[cam, cam], d[cam]))
    # the decision itself, by Monte Carlo of the difference: either "only it changed" test
    draws = np.random.default_rng(seed).multivariate_normal(d, S, size=400)
    p_min = smaller_p(S)(draws)
    return (
        float(norm.sf(norm.isf(LEVEL) - np.sqrt(lam))),
        float(ncx2.sf(chi2.isf(LEVEL, 12), 12, lam)),
        float(ncx2.sf(chi2.isf(LEVEL, 6), 6, lam_block)),
        float(ncx2.sf(chi2.isf(LEVEL, 6), 6, lam)),
        float(np.mean(p_min < LEVEL / 2)),
    )


def oracle_table(pairs: int, n: int) -> None:
    print(f"\nPower at the Cramér-Rao bound (covariances known exactly), the move of the same "
          f"{pairs} pairs:\n")  # fmt: skip
    print("| data | any test knowing the move's direction (Neyman-Pearson) | X and Y jointly "
          "(12 dof) | the camera's block alone (6 dof) | the camera alone, \"only it changed\" "
          "(6 dof) | moved: X or Y alone, Bonferroni (400 draws per pair) |")  # fmt: skip
    print("|---|---|---|---|---|---|")
    for regime in REGIMES:
        if REGIMES[regime][0] == "sim":
            power = np.mean([oracle(regime, seed, n) for seed in range(pairs)], axis=0)
            print(f"| {regime} | " + " | ".join(f"{v:.1%}" for v in power) + " |")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--pairs", type=int, default=500)
    parser.add_argument("--poses", type=int, default=20)
    parser.add_argument("--processes", type=int, default=os.cpu_count() or 1)
    parser.add_argument("--smoke", action="store_true", help="2 pairs per row, one process")
    parser.add_argument("--oracle", action="store_true", help="only the power at the bound")
    parser.add_argument("--regimes", type=int, nargs="+", help="the rows to run (0-4)")
    args = parser.parse_args()
    pairs = 2 if args.smoke else args.pairs
    if args.oracle or args.smoke:
        oracle_table(pairs, args.poses)
    if args.oracle:
        return
    processes = 1 if args.smoke else args.processes
    start = time.perf_counter()
    results = {}
    rows = [(regime, False) for regime in REGIMES] + [(next(iter(REGIMES)), True)]
    if args.regimes:
        rows = [rows[k] for k in args.regimes]
    for regime, given in rows:
        tasks = [(regime, seed, args.poses, given) for seed in range(pairs)]
        results[(regime, given)] = run_trials(trial, tasks, processes, f"{regime} {given}")
        with contextlib.redirect_stdout(sys.stderr):  # the rows so far, kept if a later one fails
            table(results, pairs)
    table(results, pairs)
    print(f"\n{time.perf_counter() - start:.0f} s on {processes} processes")


if __name__ == "__main__":
    main()
