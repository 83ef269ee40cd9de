"""Several cameras on one robot: the joint calibration against each camera calibrated alone.

For 2 and 3 cameras, eye-in-hand (a stereo head on the gripper, one board: an X per camera, one
Y) and eye-to-hand (fixed cameras, one target on the gripper: one X, a Y per camera), seeded sets
of ``handeye.sim.cameras.simulate_cameras`` (the same robot poses for every camera, each camera
with its own noise, some views missing). Per camera, the error of its own transform (eye-in-hand
X = T_gripper_cam, eye-to-hand Y = T_base_cam) from ``handeye.calibrate_cameras`` (joint) and
from ``handeye.calibrate`` on that camera alone (``auto``, the same poses, equal noise), the ratio
of the medians, and OpenCV's ``calibrateHandEye`` on that camera alone (the best of its five
methods by median) side by side, and the ratio the Cramer-Rao bounds allow (joint over alone,
at the true poses: what no estimator can beat on that design). Then the coverage of the 95%
intervals of ``T_cam0_cam`` against the truth: the 6-dof ellipsoid (chi2, 6 dof) and each axis
(1.96 sigma).

Targets (issue 14): each camera's translation error at most 0.8x that of the camera alone; the
95% intervals contain the truth in 90-97% of sets.

    python benchmarks/cameras.py --sets 200          # the recorded run
    python benchmarks/cameras.py --smoke             # a few sets (the test suite)
"""

from __future__ import annotations

import argparse
import time
from multiprocessing import Pool
from typing import Any

import numpy as np

import handeye
from handeye.geometry import tangent_difference, transform_from, transform_inverse
from handeye.sim import Noise
from handeye.sim.cameras import simulate_cameras, simulate_cameras_on_arm
from real_arms import x_errors as errors  # the same folder: run as a script

HAND_EYE = ("TSAI", "PARK", "HORAUD", "ANDREFF", "DANIILIDIS")
CHI2_6_95 = 12.5916
Z_95 = 1.959964
TARGET_RATIO = 0.8
TARGET_COVERAGE = (0.90, 0.97)


def tangent_error(T: np.ndarray, T_true: np.ndarray) -> np.ndarray:
    """The truth in the tangent of the covariance at the estimate: ``(log(R_true R^T), t_true -
    t)``."""
    return tangent_difference(T_true, T)


def opencv_alone(G: np.ndarray, C: np.ndarray, setup: str) -> dict[str, np.ndarray]:
    """Each OpenCV method on one camera: eye-in-hand X (gripper2base, target2cam -> cam2gripper);
    eye-to-hand Y by OpenCV's recipe (base2gripper, target2cam -> cam2base)."""
    import cv2

    A = G if setup == "eye-in-hand" else transform_inverse(G)
    out = {}
    for name in HAND_EYE:
        try:
            R, t = cv2.calibrateHandEye(
                A[:, :3, :3], A[:, :3, 3:], C[:, :3, :3], C[:, :3, 3:],
                method=getattr(cv2, f"CALIB_HAND_EYE_{name}"),
            )  # fmt: skip
            out[name] = transform_from(R, t.ravel())
        except cv2.error:
            out[name] = np.full((4, 4), np.nan)
    return out


def bound_ratios(d: Any, levels: tuple[float, ...]) -> list[float]:
    """Per camera, the Cramer-Rao bound's translation ratio joint / alone at the true poses,
    ``sqrt(tr C_joint / tr C_alone)`` of the camera's own transform: the best any estimator can
    do on that design."""
    from handeye.estimation.cameras import Observations, RigProblem
    from handeye.estimation.engine import RobustLoss, State, covariance_of, normal_equations
    from handeye.estimation.likelihood import cramer_rao_bound

    k, n = d.T_cam_target.shape[:2]
    G = d.true_T_base_gripper
    chain = [
        transform_inverse(d.X[c]) @ transform_inverse(G) @ d.Y[c]
        if d.setup == "eye-in-hand"
        else transform_inverse(d.Y[c]) @ G @ d.X[c]
        for c in range(k)
    ]
    cam, pose = np.nonzero(np.ones((k, n), dtype=bool))
    s = Noise(*levels).model().as_array()
    shared = "Y" if d.setup == "eye-in-hand" else "X"
    obs = Observations(cam, pose, np.stack([chain[c][i] for c, i in zip(cam, pose, strict=True)]))
    p = RigProblem(G, obs, d.setup, shared, s[:2], np.tile(s[2:], (k, 1)), RobustLoss(), False)
    values: list[Any] = [None] * len(p.blocks)
    for c in range(k):
        values[p.x_block[c]], values[p.y_block[c]] = d.X[c], d.Y[c]
    state = State(tuple(values), G)
    ev = p.evaluate(state)
    cov = covariance_of(normal_equations(p.linearize(state, ev), ev, np.ones(len(ev.rows)), 0).S)
    model = Noise(*levels).model()
    own = 3 if d.setup == "eye-in-hand" else 9
    out = []
    for c in range(k):
        b = 6 * int(p.x_block[c] if d.setup == "eye-in-hand" else p.y_block[c]) + 3
        alone = cramer_rao_bound(G, chain[c], d.X[c], d.Y[c], setup=d.setup, noise=model)
        tr_alone = np.trace(alone[own : own + 3, own : own + 3])
        out.append(float(np.sqrt(np.trace(cov[b : b + 3, b : b + 3]) / tr_alone)))
    return out


def run_set(
    task: tuple[str, int, str | None, int, int, float, tuple[float, ...]],
) -> dict[str, Any]:
    """One seeded set: per camera the errors (joint, alone, each OpenCV method) of its own
    transform, and for cameras 1.. the coverage flags of ``T_cam0_cam``; on an ``arm`` the
    robot's error is that arm's (``levels`` sets the cameras only) and no bound is computed."""
    setup, k, arm, n, seed, missing, levels = task
    if arm is None:
        d = simulate_cameras(n, k, setup=setup, noise=Noise(*levels), rng=seed, missing=missing)
    else:
        d = simulate_cameras_on_arm(
            arm, n, k, setup=setup, camera_rotation_deg=levels[2],
            camera_translation_mm=levels[3], rng=seed, missing=missing,
        )  # fmt: skip
    start = time.perf_counter()
    try:
        r = handeye.calibrate_cameras(d.T_base_gripper, list(d.T_cam_target), setup=setup)
    except handeye.HandEyeError as exc:  # counted and named in the output, not a crash
        return {"failed": f"seed {seed}: {type(exc).__name__}: {str(exc)[:200]}"}
    seconds = time.perf_counter() - start
    own = "X" if setup == "eye-in-hand" else "Y"
    cams = []
    for c in range(k):
        truth = getattr(d, own)[c]
        seen = d.seen[c]
        row = {
            "joint": errors(getattr(r.cameras[c], own), truth),
            "alone": errors(getattr(r.alone[c], own), truth),
        }
        cv = opencv_alone(d.T_base_gripper[seen], d.T_cam_target[c][seen], setup)
        row.update({f"cv {m}": errors(T, truth) for m, T in cv.items()})
        if c > 0:
            e = tangent_error(r.T_cam0_cam[c], d.T_cam0_cam[c])
            cov = r.covariance_cam0_cam[c]
            row["ellipsoid"] = bool(e @ np.linalg.pinv(cov) @ e <= CHI2_6_95)
            row["axes"] = np.abs(e) <= Z_95 * np.sqrt(np.diag(cov))
        cams.append(row)
    bounds = bound_ratios(d, levels) if arm is None else [np.nan] * k
    for c, ratio in enumerate(bounds):
        cams[c]["bound"] = (ratio, ratio)
    return {"cameras": cams, "seconds": seconds}


def median_of(results: list[dict[str, Any]], c: int, key: str, axis: int) -> float:
    values = [res["cameras"][c][key][axis] for res in results]
    return float(np.nanmedian(values)) if np.isfinite(values).any() else float("nan")


def rms_ratio(results: list[dict[str, Any]], c: int) -> float:
    """``sqrt(mean e_joint^2 / mean e_alone^2)`` of the translation errors (what the bound
    ratio bounds)."""
    j = np.array([res["cameras"][c]["joint"][1] for res in results])
    a = np.array([res["cameras"][c]["alone"][1] for res in results])
    return float(np.sqrt(np.nanmean(j**2) / np.nanmean(a**2)))


def accuracy_rows(setup: str, k: int, results: list[dict[str, Any]]) -> list[str]:
    """Table rows: per camera, translation and rotation medians joint vs alone, best OpenCV."""
    rows = []
    for c in range(k):
        jt, at = median_of(results, c, "joint", 1), median_of(results, c, "alone", 1)
        jr, ar = median_of(results, c, "joint", 0), median_of(results, c, "alone", 0)
        cv = {m: median_of(results, c, f"cv {m}", 1) for m in HAND_EYE}
        best = min(cv, key=lambda m: cv[m])
        cvr = median_of(results, c, f"cv {best}", 0)
        ratio = jt / at
        bound = median_of(results, c, "bound", 1)
        rms = rms_ratio(results, c)
        rows.append(
            f"| {setup} | {k} | {c} | {len(results)} | {jt:.3f} | {at:.3f} | {ratio:.2f} | "
            f"{rms:.2f} | {bound:.2f} | "
            f"{cv[best]:.3f} ({best}) | {jt / cv[best]:.2f} | {jr:.4f} | {ar:.4f} | "
            f"{jr / ar:.2f} | {cvr:.4f} | {'met' if ratio <= TARGET_RATIO else 'MISSED'} |"
        )
    return rows


def coverage_rows(setup: str, k: int, results: list[dict[str, Any]]) -> list[str]:
    rows = []
    lo, hi = TARGET_COVERAGE
    for c in range(1, k):
        ell = float(np.mean([res["cameras"][c]["ellipsoid"] for res in results]))
        axes = np.mean([res["cameras"][c]["axes"] for res in results], axis=0)
        ok = lo <= ell <= hi and np.all((axes >= lo) & (axes <= hi))
        cells = " | ".join(f"{100 * a:.1f}" for a in axes)
        rows.append(
            f"| {setup} | {k} | {c} | {len(results)} | {100 * ell:.1f} | {cells} | "
            f"{'met' if ok else 'MISSED'} |"
        )
    return rows


def label(cell: tuple[str, int, str | None]) -> str:
    """The setup, with the arm's name on a real arm."""
    return cell[0] if cell[2] is None else f"{cell[2]} {cell[0]}"


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sets", type=int, default=200, help="seeded sets per row")
    parser.add_argument("--poses", type=int, default=20, help="robot poses per set")
    parser.add_argument("--missing", type=float, default=0.1, help="share of missing views")
    parser.add_argument(
        "--noise", default="0.02,0.2,0.1,1.0", metavar="RD,RMM,CD,CMM",
        help="1 sigma per axis: robot deg, robot mm, camera deg, camera mm",
    )  # fmt: skip
    parser.add_argument(
        "--arms", nargs="*", default=[], choices=("ur5e", "panda", "iiwa14"),
        help="also on these real arms (handeye.sim.arms: systematic robot error)",
    )  # fmt: skip
    parser.add_argument("--processes", type=int, default=2)
    parser.add_argument(
        "--smoke", action="store_true", help="2 sets of 12 poses per row, 1 process"
    )
    args = parser.parse_args()
    if args.smoke:
        args.sets, args.poses, args.processes = 2, 12, 1
    levels = tuple(float(v) for v in args.noise.split(","))
    cells = [
        (setup, k, arm)
        for arm in (None, *args.arms)
        for setup in ("eye-in-hand", "eye-to-hand")
        for k in (2, 3)
    ]
    tasks = {
        cell: [(*cell, args.poses, seed, args.missing, levels) for seed in range(args.sets)]
        for cell in cells
    }
    start = time.perf_counter()
    if args.processes > 1:
        with Pool(args.processes) as pool:
            everything = {cell: pool.map(run_set, tasks[cell]) for cell in cells}
    else:
        everything = {cell: [run_set(t) for t in tasks[cell]] for cell in cells}
    results = {cell: [r for r in everything[cell] if "failed" not in r] for cell in cells}
    failures = [(cell, r["failed"]) for cell in cells for r in everything[cell] if "failed" in r]
    print(
        f"## Several cameras: {args.sets} sets per row, {args.poses} poses, "
        f"{100 * args.missing:.0f}% views missing, noise {args.noise} (robot deg, mm, camera "
        "deg, mm; on a real arm the robot's error is the arm's)\n"
    )
    print(
        "| setup | cameras | camera | sets | translation joint (mm) | alone (mm) | ratio | "
        "RMS ratio | bound ratio | "
        "best OpenCV alone (mm) | joint / OpenCV | rotation joint (deg) | alone (deg) | ratio | "
        "OpenCV (deg) | target (t <= 0.8x alone) |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|")
    for cell in cells:
        print("\n".join(accuracy_rows(label(cell), cell[1], results[cell])))
    print("\nCoverage of the 95% intervals of T_cam0_cam (percent of sets):\n")
    print(
        "| setup | cameras | camera | sets | ellipsoid (6 dof) | rx | ry | rz | tx | ty | tz | "
        "target (90-97%) |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|---|---|")
    for cell in cells:
        print("\n".join(coverage_rows(label(cell), cell[1], results[cell])))
    print(f"\nsets that raised (left out of the tables): {len(failures)}")
    for cell, message in failures:
        print(f"- {label(cell)}, {cell[1]} cameras, {message}")
    seconds = [res["seconds"] for cell in cells for res in results[cell]]
    print(
        f"\ncalibrate_cameras: median {np.median(seconds):.2f} s per set; "
        f"total {time.perf_counter() - start:.0f} s"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
