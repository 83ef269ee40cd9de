"""The camera translation scale: ``auto`` with ``scale="estimate"`` against Andreff's method with
scale, on board or focal-length errors (0.9-1.1) and arbitrary monocular scales (0.1-10), and how
often ``scale="auto"`` estimates a scale when there is none.

Data: ``handeye.sim.simulate``, 20 poses, robot noise 0.02 deg / 0.2 mm, camera 0.1 or 0.3 deg
and 1 mm (metric), both setups; the camera's translations are then divided by the true scale (so the
estimate should return it: metres per camera unit). Andreff's method with scale (Andreff, Horaud
and Espiau 2001, section 5): R_X from the null vector of ``sum (I - R_A (x) R_B)`` (their
eq. 10's rotation rows), then ``(R_A - I) t_X - lambda R_X t_B = -t_A`` in least squares for
``t_X`` and ``lambda``, on all pairs of poses; eye-to-hand through the camera chain.

Run: ``PYTHONPATH=src python benchmarks/scale.py [--sets N] [--processes P] [--smoke]``.
Tables (markdown) go to stdout, progress to stderr.
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import sys  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent))
import handeye  # noqa: E402
from accuracy import errors, generator, run_trials  # noqa: E402
from handeye.estimation.likelihood import cramer_rao_bound  # noqa: E402
from handeye.poses import Poses  # noqa: E402
from handeye.sim import Noise, simulate  # noqa: E402
from handeye.solvers.rotation import nearest_rotation  # noqa: E402

FACTORS = (0.9, 0.95, 1.05, 1.1, 0.1, 0.3, 3.0, 10.0)
#: Camera noise regimes at 1 mm: PnP on a board near (0.1 deg) and far (0.3 deg).
NOISES = {
    "camera 0.1 deg / 1 mm": Noise(0.02, 0.2, 0.1, 1.0),
    "camera 0.3 deg / 1 mm": Noise(0.02, 0.2, 0.3, 1.0),
}


def andreff_with_scale(G: np.ndarray, C: np.ndarray) -> tuple[np.ndarray, float]:
    """Andreff's linear solution with an unknown camera scale (module docstring): X, lambda."""
    n = len(G)
    i, j = np.triu_indices(n, 1)
    inv = np.linalg.inv
    A = inv(G[i]) @ G[j]  # gripper motions
    B = C[i] @ inv(C[j])  # camera motions (A X = X B with G X C = Y)
    K = np.eye(9)[None] - np.einsum("nij,nkl->nikjl", A[:, :3, :3], B[:, :3, :3]).reshape(-1, 9, 9)
    _, _, vt = np.linalg.svd(K.reshape(-1, 9), full_matrices=False)
    R = vt[-1].reshape(3, 3)
    R = nearest_rotation(R * np.sign(np.linalg.det(R)))
    rows = np.concatenate([A[:, :3, :3] - np.eye(3), -(R @ B[:, :3, 3:4])], axis=2)
    sol = np.linalg.lstsq(rows.reshape(-1, 4), -A[:, :3, 3].reshape(-1), rcond=None)[0]
    X = np.eye(4)
    X[:3, :3], X[:3, 3] = R, sol[:3]
    return X, float(sol[3])


def trial(task: tuple[str, str, float, int]) -> dict[str, float]:
    setup, regime, factor, seed = task
    rng = generator(7, int(1000 * factor), seed, list(NOISES).index(regime))
    d = simulate(20, setup=setup, noise=NOISES[regime], rng=rng)
    T = d.T_cam_target.copy()
    T[:, :3, 3] /= factor
    C = Poses.checked(d.T_base_gripper, T, setup).C
    out: dict[str, float] = {}
    crb = cramer_rao_bound(
        d.true_T_base_gripper,
        d.true_T_cam_target,
        d.X,
        d.Y,
        setup=setup,
        noise=d.noise.model(),
        scale=1.0,
    )  # the bound with the scale estimated (at 1: it does not depend on the scale's value)
    out["bound_mm2"] = 1e6 * float(np.trace(crb[3:6, 3:6]))
    Xa, lam = andreff_with_scale(d.T_base_gripper, C)
    out["andreff_rot"], out["andreff_mm"] = errors(Xa, d.X)
    out["andreff_scale"] = abs(lam / factor - 1)
    cal = handeye.calibrate(d.T_base_gripper, T, setup=setup, scale="estimate")
    out["ours_rot"], out["ours_mm"] = errors(cal.X, d.X)
    out["ours_scale"] = abs(cal.scale.value / factor - 1)
    out["ours_z"] = abs(cal.scale.value - factor) / cal.scale.std
    if factor == FACTORS[0]:  # once per set: no scale error, does auto hold the scale at 1?
        right = handeye.calibrate(d.T_base_gripper, d.T_cam_target, setup=setup, scale="auto")
        out["auto_held"] = float(right.scale.source == "fixed")
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sets", type=int, default=200)
    parser.add_argument("--processes", type=int, default=1)
    parser.add_argument("--smoke", action="store_true", help="two sets, one setup (the test)")
    args = parser.parse_args()
    sets = 2 if args.smoke else args.sets
    setups = ("eye-in-hand",) if args.smoke else ("eye-in-hand", "eye-to-hand")
    for setup in setups:
        for regime in NOISES:
            table(setup, regime, sets, args.processes)


def table(setup: str, regime: str, sets: int, processes: int) -> None:
    """One table: every true scale, ours against Andreff's with scale."""
    tasks = [(setup, regime, f, s) for f in FACTORS for s in range(sets)]
    results = run_trials(trial, tasks, processes, f"{setup}, {regime}")
    print(f"\n### {setup}, {regime}: X error and scale error, median over {sets} sets, 20 poses\n")
    print(
        "| true scale | Andreff+scale rot (deg) | ours rot (deg) | Andreff+scale trans (mm) "
        "| ours trans (mm) | ratio trans | Andreff scale err | ours scale err "
        "| ours within 2 sigma | RMS trans: bound, Andreff, ours (mm) | bound / Andreff "
        "| ours / bound |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|---|---|")
    for f in FACTORS:
        rows = [r for (_, _, g, _), r in zip(tasks, results, strict=True) if g == f]
        med = {k: float(np.median([r[k] for r in rows])) for k in rows[0] if k != "auto_held"}
        within = np.mean([r["ours_z"] <= 2.0 for r in rows])
        rms = {
            k: float(np.sqrt(np.mean([r[k] ** 2 for r in rows]))) for k in ("andreff_mm", "ours_mm")
        }
        bound = float(np.sqrt(np.mean([r["bound_mm2"] for r in rows])))
        print(
            f"| {f:g} | {med['andreff_rot']:.3f} | {med['ours_rot']:.3f} | "
            f"{med['andreff_mm']:.2f} | {med['ours_mm']:.2f} | "
            f"{med['ours_mm'] / med['andreff_mm']:.2f} | {100 * med['andreff_scale']:.2f}% | "
            f"{100 * med['ours_scale']:.2f}% | {100 * within:.0f}% | "
            f"{bound:.2f}, {rms['andreff_mm']:.2f}, {rms['ours_mm']:.2f} | "
            f"{bound / rms['andreff_mm']:.2f} | {rms['ours_mm'] / bound:.2f} |"
        )
    held = [r["auto_held"] for r in results if "auto_held" in r]
    print(
        f"\nWithout a scale error, scale='auto' held the scale at 1 in "
        f"{100 * np.mean(held):.1f}% of {len(held)} sets."
    )


if __name__ == "__main__":
    main()
