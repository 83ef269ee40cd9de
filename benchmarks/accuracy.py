"""Accuracy on simulated data: the closed forms against OpenCV's, and ``auto`` (maximum likelihood)
against the Cramér-Rao bound and OpenCV, with outliers, coverage, degeneracy, the doctor and speed.

Sections (``--section``, several allowed; default ``closed-forms``, the original benchmark):

- ``closed-forms``: every closed-form method of ``handeye`` and OpenCV's of the same name, 15 poses,
  noise on both sides at multiples of ``Noise.typical()`` (a good arm, 0.02 deg / 0.2 mm, and PnP
  on a board, 0.1 deg / 1 mm); median rotation (degrees) / translation (mm) error of X and Y.
  OpenCV is called as docs/opencv.md maps it (eye-to-hand: X from the poses with the camera poses
  inverted, Y = T_base_cam from OpenCV's recipe with the robot poses inverted).
- ``efficiency``: ``auto`` (noise given, and estimated: the default) against the Cramér-Rao bound
  at the truth (RMS tangent error over sqrt(mean trace of the CRB block)) and against the best
  OpenCV method on the same data (ratio of median errors), over noise regimes, 5 to 50 poses and
  both setups; Monte-Carlo standard errors by the bootstrap over trials.
- ``outliers``: 0 to 40% of the camera poses replaced by random poses, or by the other IPPE
  solution of a planar target (:func:`ippe_flip`: the board reflected about the plane through it
  perpendicular to the line of sight, translation refitted; equal to OpenCV's second IPPE pose);
  success = rotation error of X below 3x the same method's error on the same data without the
  outliers, and against an oracle that knows the outliers.
- ``uncertainty``: coverage of the 95% intervals (per axis) and ellipsoids (chi-square(3)) from the
  reported covariance, noise estimated and given.
- ``degeneracy``: planar and single-joint robot motion (unobservable part named, ``strict`` raises)
  and the spread of the rotation axes (reported uncertainty against the actual error).
- ``doctor``: every convention mistake detected, and no finding on correct data.
- ``speed``: ``auto`` on 20 and 100 poses, with OpenCV's Daniilidis beside it (run alone).
- ``auto`` = all sections but ``closed-forms``; ``all`` = every section.

Run: ``PYTHONPATH=src python benchmarks/accuracy.py [TRIALS] [--section NAME ...] [--quick |
--smoke] [--processes 2]`` (TRIALS: data sets per cell of closed-forms, default 200). Tables go to
stdout (markdown), progress to stderr. ``--quick`` runs about a tenth of the trials (a quick
look, not figures to record), ``--smoke`` two a cell (the test that the script runs).
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")  # one thread per worker: the pool gives the parallelism

import argparse  # noqa: E402
import multiprocessing  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from collections.abc import Callable, Sequence  # noqa: E402
from typing import Any  # noqa: E402

import numpy as np  # noqa: E402

import handeye  # noqa: E402
from handeye.estimation.likelihood import cramer_rao_bound  # noqa: E402
from handeye.geometry import (  # noqa: E402
    matrix_from_quat,
    matrix_from_rotvec,
    quat_from_matrix,
    rotation_distance,
    rotvec_from_matrix,
    tangent_difference,
    transform_from,
    transform_inverse,
)
from handeye.sim import Noise, add_noise, simulate  # noqa: E402

HAND_EYE = ["tsai", "park", "horaud", "andreff", "daniilidis"]
ROBOT_WORLD = ["shah", "li"]
OPENCV = HAND_EYE + ROBOT_WORLD
SCALES = (0.5, 1.0, 2.0, 4.0)
POSES = 15
SETUPS = ("eye-in-hand", "eye-to-hand")
#: chi-square(3) 95% quantile and the two-sided normal 95% quantile
CHI2_3_95 = 7.8147
Z_95 = 1.959964
#: bootstrap resamples for the Monte-Carlo standard errors
BOOTSTRAP = 400


def _run_kind(args: argparse.Namespace) -> str:
    return "; QUICK run" if args.quick else "; SMOKE run" if args.smoke else ""


def trials_for(full: int, floor: int, scale: float) -> int:
    """Trials of a cell: ``full`` times ``scale`` (at least ``floor``); 2 for a smoke run
    (``scale`` 0: the script runs, the figures mean nothing)."""
    return 2 if scale == 0 else max(floor, round(full * scale))


def scaled(s: float) -> Noise:
    t = Noise.typical()
    return Noise(
        s * t.robot_rotation_deg,
        s * t.robot_translation_mm,
        s * t.camera_rotation_deg,
        s * t.camera_translation_mm,
    )


# --------------------------------------------------------------------------------------------
# OpenCV and error measures


def _cv2() -> Any:
    try:
        import cv2
    except ImportError:
        sys.exit("this benchmark needs OpenCV: pip install opencv-python-headless")
    cv2.setNumThreads(1)
    return cv2


def opencv(cv2: Any, method: str, G: np.ndarray, T_ct: np.ndarray, setup: str, with_Y=True):
    """OpenCV's (X, Y) for our setup, ``None`` where it gives none (eye-in-hand Y of AX=XB, or
    ``with_Y=False``)."""

    def T(R: np.ndarray, t: np.ndarray) -> np.ndarray:
        return transform_from(R, np.asarray(t).ravel())

    def hand_eye(G: np.ndarray, C: np.ndarray) -> np.ndarray:
        flag = getattr(cv2, f"CALIB_HAND_EYE_{method.upper()}")
        return T(
            *cv2.calibrateHandEye(G[:, :3, :3], G[:, :3, 3], C[:, :3, :3], C[:, :3, 3], method=flag)
        )

    if method in HAND_EYE:
        if setup == "eye-in-hand":
            return hand_eye(G, T_ct), None
        Y = hand_eye(transform_inverse(G), T_ct) if with_Y else None
        return hand_eye(G, transform_inverse(T_ct)), Y
    W = T_ct if setup == "eye-in-hand" else transform_inverse(T_ct)
    G_inv = transform_inverse(G)
    flag = getattr(cv2, f"CALIB_ROBOT_WORLD_HAND_EYE_{method.upper()}")
    R_bw, t_bw, R_gc, t_gc = cv2.calibrateRobotWorldHandEye(
        W[:, :3, :3], W[:, :3, 3:], G_inv[:, :3, :3], G_inv[:, :3, 3:], method=flag
    )
    return transform_inverse(T(R_gc, t_gc)), transform_inverse(T(R_bw, t_bw))


def opencv_X(cv2: Any, method: str, G: np.ndarray, T_ct: np.ndarray, setup: str) -> np.ndarray:
    """OpenCV's X, or NaN when OpenCV raises."""
    try:
        X = opencv(cv2, method, G, T_ct, setup, with_Y=False)[0]
    except cv2.error:
        return np.full((4, 4), np.nan)
    return X if np.all(np.isfinite(X)) else np.full((4, 4), np.nan)


def errors(T: np.ndarray | None, truth: np.ndarray) -> tuple[float, float]:
    if T is None:
        return (np.nan, np.nan)
    return float(np.degrees(rotation_distance(T, truth))), 1e3 * float(
        np.linalg.norm(T[:3, 3] - truth[:3, 3])
    )


def tangent_error(T: np.ndarray, truth: np.ndarray) -> np.ndarray:
    """(6,) error in the tangent of the reported covariances: rotation ``log(R R_true^T)`` about
    the parent frame's axes (radians), then translation (metres)."""
    if not np.all(np.isfinite(T)):
        return np.full(6, np.nan)
    return tangent_difference(T, truth)


def generator(*key: int) -> np.random.Generator:
    """A reproducible generator per (section, cell, trial), whatever process runs the trial."""
    return np.random.default_rng(list(key))


# --------------------------------------------------------------------------------------------
# running trials on a pool, statistics


def run_trials(fn: Callable[[Any], Any], tasks: Sequence[Any], processes: int, label: str) -> list:
    """``[fn(task) for task in tasks]`` on ``processes`` worker processes, progress on stderr."""
    start, out, total = time.perf_counter(), [], len(tasks)
    step = max(1, total // 20)

    def tick(i: int) -> None:
        if (i + 1) % step == 0 or i + 1 == total:
            elapsed = time.perf_counter() - start
            print(
                f"  {label}: {i + 1}/{total} trials, {elapsed:.0f} s "
                f"(about {elapsed / (i + 1) * (total - i - 1):.0f} s left)",
                file=sys.stderr,
                flush=True,
            )

    if processes <= 1:
        for i, task in enumerate(tasks):
            out.append(fn(task))
            tick(i)
        return out
    with multiprocessing.get_context("fork").Pool(processes) as pool:
        for i, result in enumerate(pool.imap(fn, tasks, chunksize=4)):
            out.append(result)
            tick(i)
    return out


def bootstrap_se(stat: Callable[..., np.ndarray], *arrays: np.ndarray, seed: int = 0) -> float:
    """Standard error of ``stat`` (reducing axis 1 of arrays (B, N, ...)) by the paired bootstrap
    over the N trials."""
    n = len(arrays[0])
    idx = np.random.default_rng(seed).integers(0, n, (BOOTSTRAP, n))
    return float(np.nanstd(stat(*(a[idx] for a in arrays))))


def rms_ratio(e2: np.ndarray, bound: np.ndarray) -> np.ndarray:
    """sqrt(mean squared error / mean bound) along axis -1 (trials)."""
    return np.sqrt(np.nanmean(e2, axis=-1) / np.mean(bound, axis=-1))


def median_ratio(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.nanmedian(a, axis=-1) / np.nanmedian(b, axis=-1)


def fmt(value: float, se: float | None = None, digits: int = 3) -> str:
    if not np.isfinite(value):
        return "-"
    return f"{value:.{digits}f}" if se is None else f"{value:.{digits}f} ± {se:.{digits}f}"


def percent(k: int, n: int) -> str:
    return f"{100.0 * k / n:.1f}% ({k}/{n})" if n else "-"


# --------------------------------------------------------------------------------------------
# section closed-forms (the original benchmark; unchanged figures for the same command)


def section_closed_forms(trials: int, processes: int) -> None:
    cv2 = _cv2()
    methods = handeye.solvers.names()
    rows = [(m, "handeye") for m in methods] + [(m, "OpenCV") for m in OPENCV]
    print(
        f"{trials} data sets of {POSES} poses per cell; noise scale 1 = Noise.typical(); "
        f"OpenCV {cv2.__version__}\n"
    )
    for setup in SETUPS:
        table: dict[tuple[str, str], list[np.ndarray]] = {row: [] for row in rows}
        for s in SCALES:
            rng = np.random.default_rng(int(10 * s))
            cell: dict[tuple[str, str], list[tuple[float, ...]]] = {row: [] for row in rows}
            for _ in range(trials):
                d = simulate(POSES, setup=setup, noise=scaled(s), rng=rng)
                G, T_ct = d.T_base_gripper, d.T_cam_target
                for m in methods:
                    cal = handeye.calibrate(G, T_ct, setup=setup, method=m)
                    cell[(m, "handeye")].append(errors(cal.X, d.X) + errors(cal.Y, d.Y))
                for m in OPENCV:
                    X, Y = opencv(cv2, m, G, T_ct, setup)
                    cell[(m, "OpenCV")].append(errors(X, d.X) + errors(Y, d.Y))
            for row in rows:
                table[row].append(np.median(np.array(cell[row]), axis=0))
            print(f"  closed-forms: {setup}, noise x{s:g} done", file=sys.stderr, flush=True)
        for part, offset in (("X", 0), ("Y", 2)):
            print(f"### {setup}: {part}, median error (degrees / mm)\n")
            print("| method | by | " + " | ".join(f"noise x{s:g}" for s in SCALES) + " |")
            print("|---|---|" + "---:|" * len(SCALES))
            for row in rows:
                cells = [
                    "-" if np.isnan(v[offset]) else f"{v[offset]:.4f} / {v[offset + 1]:.3f}"
                    for v in table[row]
                ]
                print(f"| {row[0]} | {row[1]} | " + " | ".join(cells) + " |")
            print()


# --------------------------------------------------------------------------------------------
# section efficiency

#: Noise regimes, 1 sigma per axis: robot deg, robot mm, camera deg, camera mm. At the lever arms
#: of the simulation (0.3-0.6 m), 0.1 deg of rotation noise moves the far end by about 0.5-1 mm.
REGIMES: dict[str, Noise] = {
    "typical": Noise.typical(),  # 0.02 deg / 0.2 mm robot, 0.1 deg / 1 mm camera
    "camera-dominant": Noise(0.005, 0.05, 0.1, 1.0),
    "robot-dominant": Noise(0.1, 1.0, 0.01, 0.1),
    "equal": Noise(0.05, 0.5, 0.05, 0.5),
    "rotation-heavy": Noise(0.1, 0.1, 0.1, 0.1),
    "translation-heavy": Noise(0.01, 1.0, 0.01, 1.0),
    "equal x0.2": Noise(0.01, 0.1, 0.01, 0.1),
    "equal x5": Noise(0.25, 2.5, 0.25, 2.5),
}
EFFICIENCY_POSES = (5, 10, 20, 50)
#: (regime, poses) cells run with more trials (the headline figures)
HEADLINE = {("typical", 10), ("typical", 20), ("equal", 10), ("equal", 20)}
#: rows of the efficiency records: auto with the noise given, auto estimating it, then OpenCV
EFFICIENCY_ROWS = ["auto (noise given)", "auto (estimated)"] + [f"OpenCV {m}" for m in OPENCV]


def efficiency_trial(
    task: tuple[str, str, int, int, int],
) -> tuple[np.ndarray, np.ndarray, int, np.ndarray]:
    """Tangent errors (9, 6) of X for EFFICIENCY_ROWS, the CRB traces (rotation, translation),
    how many ``auto`` calls raised, and how many (good) poses each ``auto`` call set aside."""
    setup, regime, n, cell, trial = task
    cv2 = _cv2()
    d = simulate(n, setup=setup, noise=REGIMES[regime], rng=generator(1, cell, trial))
    G, T_ct, model = d.T_base_gripper, d.T_cam_target, d.noise.model()
    crb = cramer_rao_bound(
        d.true_T_base_gripper, d.true_T_cam_target, d.X, d.Y, setup=setup, noise=model
    )[:6, :6]
    errs = np.full((len(EFFICIENCY_ROWS), 6), np.nan)
    failed, dropped = 0, np.zeros(2)
    for row, noise in enumerate((model, None)):
        try:
            cal = handeye.calibrate(G, T_ct, setup=setup, noise=noise)
        except handeye.HandEyeError:
            failed += 1
            continue
        errs[row] = tangent_error(cal.X, d.X)
        dropped[row] = n - int(cal.inliers.sum())
    for k, m in enumerate(OPENCV):
        errs[2 + k] = tangent_error(opencv_X(cv2, m, G, T_ct, setup), d.X)
    return errs, np.array([np.trace(crb[:3, :3]), np.trace(crb[3:, 3:])]), failed, dropped


def section_efficiency(scale: float, processes: int) -> None:
    base, head = trials_for(200, 20, scale), trials_for(800, 40, scale)
    cells = [(setup, regime, n) for setup in SETUPS for regime in REGIMES for n in EFFICIENCY_POSES]
    tasks = [
        (setup, regime, n, c, t)
        for c, (setup, regime, n) in enumerate(cells)
        for t in range(head if (regime, n) in HEADLINE else base)
    ]
    records = run_trials(efficiency_trial, tasks, processes, "efficiency")
    by_cell: dict[int, list] = {}
    for task, rec in zip(tasks, records, strict=True):
        by_cell.setdefault(task[3], []).append(rec)

    print("### Noise regimes (1 sigma per axis)\n")
    print("| regime | robot deg | robot mm | camera deg | camera mm |")
    print("|---|---:|---:|---:|---:|")
    for name, nz in REGIMES.items():
        print(
            f"| {name} | {nz.robot_rotation_deg:g} | {nz.robot_translation_mm:g} | "
            f"{nz.camera_rotation_deg:g} | {nz.camera_translation_mm:g} |"
        )
    print()
    summary: dict[str, list[tuple[float, float]]] = {}
    failures = 0
    for setup in SETUPS:
        for part, sl, unit, to_unit in (
            ("rotation", slice(0, 3), "deg", np.degrees(1.0)),
            ("translation", slice(3, 6), "mm", 1e3),
        ):
            print(
                f"### {setup}: {part} of X, `auto` against the Cramér-Rao bound and the best "
                "OpenCV method\n"
            )
            print(
                f"| noise | poses | trials | CRB RMS ({unit}) | auto, noise given / CRB | "
                "auto, estimated / CRB | best OpenCV (median) | its RMS / CRB | "
                "auto (estimated) / best OpenCV, median | auto / OpenCV daniilidis, median |"
            )
            print("|---|---:|---:|---:|---:|---:|---|---:|---:|---:|")
            for c, (s, regime, n) in enumerate(cells):
                if s != setup:
                    continue
                recs = by_cell[c]
                errs = np.array([r[0] for r in recs])  # (N, 9, 6)
                bound = np.array([r[1][0 if part == "rotation" else 1] for r in recs])
                if part == "rotation":
                    failures += sum(r[2] for r in recs)
                e2 = np.sum(errs[:, :, sl] ** 2, axis=2).T  # (9, N)
                norm = np.sqrt(e2)
                ratios = []
                for row in (0, 1):
                    ratios.append(
                        (
                            float(rms_ratio(e2[row], bound)),
                            bootstrap_se(rms_ratio, e2[row], bound, seed=c),
                        )
                    )
                medians = np.nanmedian(norm[2:], axis=1)
                best = 2 + int(np.nanargmin(medians))
                cv_crb = float(rms_ratio(e2[best], bound))
                med = (
                    float(median_ratio(norm[1], norm[best])),
                    bootstrap_se(median_ratio, norm[1], norm[best], seed=c),
                )
                dq = 2 + OPENCV.index("daniilidis")
                med_dq = float(median_ratio(norm[1], norm[dq]))
                summary.setdefault(f"{part} given", []).append(ratios[0])
                summary.setdefault(f"{part} estimated", []).append(ratios[1])
                summary.setdefault(f"{part} median", []).append(med)
                summary.setdefault(f"{part} opencv crb", []).append((cv_crb, 0.0))
                summary.setdefault(f"{part} cells", []).append((regime, n, setup))  # type: ignore[arg-type]
                print(
                    f"| {regime} | {n} | {len(recs)} | "
                    f"{to_unit * np.sqrt(np.mean(bound)):.4f} | {fmt(*ratios[0])} | "
                    f"{fmt(*ratios[1])} | {EFFICIENCY_ROWS[best][7:]} | {fmt(cv_crb)} | "
                    f"{fmt(*med)} | {fmt(med_dq)} |"
                )
            print()

    print("### Efficiency: targets over all cells\n")
    print(
        "Counted per cell (regime x poses x setup); 'within 2 SE' counts a cell as meeting the "
        "target when the ratio minus twice its Monte-Carlo standard error is at or below it.\n"
    )
    print(
        "| figure | target | cells meeting | within 2 SE | cells with >= 10 poses meeting | "
        "within 2 SE | median | worst (cell) | worst, >= 10 poses |"
    )
    print("|---|---:|---:|---:|---:|---:|---:|---|---|")
    for part in ("rotation", "translation"):
        cells_of = summary[f"{part} cells"]
        big = np.array([cell[1] >= 10 for cell in cells_of])
        for key, target, label in (
            ("given", 1.05, "auto, noise given / CRB"),
            ("estimated", 1.15, "auto, estimated / CRB"),
            ("median", 0.5, "auto / best OpenCV, median"),
            ("opencv crb", float("nan"), "best OpenCV (median) / CRB"),
        ):
            vals = np.array(summary[f"{part} {key}"])
            out = []
            for pick in (np.ones(len(vals), dtype=bool), big):
                v = vals[pick]
                if np.isfinite(target):
                    out += [
                        f"{int(np.sum(v[:, 0] <= target))}/{len(v)}",
                        f"{int(np.sum(v[:, 0] - 2 * v[:, 1] <= target))}/{len(v)}",
                    ]
                else:
                    out += ["-", "-"]
            worst = []
            for pick in (np.ones(len(vals), dtype=bool), big):
                i = np.flatnonzero(pick)[int(np.argmax(vals[pick, 0]))]
                r, n, s = cells_of[i]
                worst.append(f"{vals[i, 0]:.3f} ({r}, {n} poses, {s})")
            targ = "-" if not np.isfinite(target) else f"<= {target:g}"
            print(
                f"| {part}: {label} | {targ} | "
                + " | ".join(out)
                + f" | {np.median(vals[:, 0]):.3f} | {worst[0]} | {worst[1]} |"
            )
    print()
    # pooled over the regimes and setups, per number of poses: the squared ratios averaged
    print("### Efficiency pooled over regimes and setups (RMS of the per-cell ratios)\n")
    print(
        "| poses | rot given / CRB | rot estimated / CRB | trans given / CRB | "
        "trans estimated / CRB | rot best OpenCV / CRB | trans best OpenCV / CRB |"
    )
    print("|---:|---:|---:|---:|---:|---:|---:|")
    for n in EFFICIENCY_POSES:
        out = []
        for key in (
            "rotation given",
            "rotation estimated",
            "translation given",
            "translation estimated",
            "rotation opencv crb",
            "translation opencv crb",
        ):
            part = key.split()[0]
            pick = [i for i, cell in enumerate(summary[f"{part} cells"]) if cell[1] == n]
            vals = np.array(summary[key])[pick]
            pooled = np.sqrt(np.mean(vals[:, 0] ** 2))
            se = np.sqrt(np.sum((2 * vals[:, 0] * vals[:, 1]) ** 2)) / len(vals) / (2 * pooled)
            out.append(fmt(pooled, se if "opencv" not in key else None))
        print(f"| {n} | " + " | ".join(out) + " |")
    print()
    print(f"`auto` raised in {failures} of {2 * len(tasks)} calls (counted as missing).\n")
    print("### Good poses set aside by `auto`'s inlier test (no outliers in these data)\n")
    print(
        "The inlier test drops a pose whose squared Mahalanobis distance is beyond the 99.9% "
        "quantile of chi-square(6) (noise given) or of 6 F(6, 6n - 15) (noise estimated), so "
        "about 0.1% of the poses are expected to go (fewer: the residuals at the fit are "
        "smaller than the noise).\n"
    )
    print(
        "| poses | trials | noise given: poses dropped | trials with a drop | "
        "estimated: poses dropped | trials with a drop | estimated, >= 2 dropped |"
    )
    print("|---:|---:|---:|---:|---:|---:|---:|")
    for n in EFFICIENCY_POSES:
        drops = np.array([r[3] for task, r in zip(tasks, records, strict=True) if task[2] == n])
        total = n * len(drops)
        print(
            f"| {n} | {len(drops)} | {percent(int(drops[:, 0].sum()), total)} | "
            f"{percent(int(np.sum(drops[:, 0] > 0)), len(drops))} | "
            f"{percent(int(drops[:, 1].sum()), total)} | "
            f"{percent(int(np.sum(drops[:, 1] > 0)), len(drops))} | "
            f"{percent(int(np.sum(drops[:, 1] >= 2)), len(drops))} |"
        )
    print()


# --------------------------------------------------------------------------------------------
# section outliers


#: The planar target of the flips: 7 x 5 points at 3 cm (the inner corners of an 8 x 6
#: chessboard), centred on the target origin, in its z = 0 plane.
BOARD = np.array([[0.03 * i - 0.09, 0.03 * j - 0.06, 0.0] for j in range(5) for i in range(7)])


def ippe_flip(T_cam_target: np.ndarray, board: np.ndarray = BOARD) -> np.ndarray:
    """The other IPPE solution of a planar target seen at ``T_cam_target`` (n, 4, 4).

    Rotation. For a planar board seen along the unit ray ``u = t / |t|`` (camera to the board's
    centre, here the target origin), the image cannot tell the board from its mirror image in
    the plane through the centre perpendicular to ``u`` (exactly under weak perspective, nearly
    in perspective: that is why PnP on planar targets returns two poses). With the reflection
    ``H = I - 2 u u^T``, the board axes in its plane map to ``H R e1`` and ``H R e2`` (their
    components along the line of sight change sign, those across it do not, so the image is the
    same), and the normal, their cross product, to ``-H R e3 = 2 (u . n) u - n``: the board
    normal ``n`` reflected about the line of sight. So ``R' = H R diag(1, 1, -1)``, a proper
    rotation (two reflections) at twice the angle between the normal and the line of sight
    from ``R``: boards seen head-on flip little, tilted ones by tens of degrees.

    Translation. As IPPE does, the least-squares ``t'`` for ``R'`` of the board's image in
    normalised coordinates (``x (r3 . p + t_z) = r1 . p + t_x``, the same for y), here the image
    of ``board`` under the given pose. Both agree with the second solution of OpenCV's
    ``solvePnPGeneric(..., SOLVEPNP_IPPE)`` to rounding (the outliers section checks it).
    """
    T = np.array(T_cam_target, dtype=np.float64)
    R, t = T[:, :3, :3], T[:, :3, 3]
    u = t / np.linalg.norm(t, axis=-1, keepdims=True)
    H = np.eye(3) - 2.0 * u[:, :, None] * u[:, None, :]
    R2 = H @ R @ np.diag([1.0, 1.0, -1.0])
    p = np.einsum("nij,kj->nki", R, board) + t[:, None, :]
    m = p[:, :, :2] / p[:, :, 2:]  # (n, k, 2) normalised image points
    q = np.einsum("nij,kj->nki", R2, board)
    A = np.zeros((len(T), 2 * len(board), 3))
    A[:, 0::2, 0] = 1.0
    A[:, 1::2, 1] = 1.0
    A[:, 0::2, 2] = -m[:, :, 0]
    A[:, 1::2, 2] = -m[:, :, 1]
    b = np.empty((len(T), 2 * len(board)))
    b[:, 0::2] = m[:, :, 0] * q[:, :, 2] - q[:, :, 0]
    b[:, 1::2] = m[:, :, 1] * q[:, :, 2] - q[:, :, 1]
    AtA = np.swapaxes(A, 1, 2) @ A
    t2 = np.linalg.solve(AtA, np.einsum("nki,nk->ni", A, b)[:, :, None])[:, :, 0]
    return transform_from(R2, t2)


def opencv_ippe_difference(cv2: Any, T_cam_target: np.ndarray, flipped: np.ndarray) -> np.ndarray:
    """(rotation deg, translation mm) between ``flipped`` and the second solution of OpenCV's
    IPPE on the noise-free image of BOARD under ``T_cam_target``, per pose (n, 2)."""
    out = np.zeros((len(T_cam_target), 2))
    for i, (T, F) in enumerate(zip(T_cam_target, flipped, strict=True)):
        p = BOARD @ T[:3, :3].T + T[:3, 3]
        m = np.ascontiguousarray(p[:, :2] / p[:, 2:])
        _, rvecs, tvecs, _ = cv2.solvePnPGeneric(BOARD, m, np.eye(3), None, flags=cv2.SOLVEPNP_IPPE)
        Rs = [cv2.Rodrigues(r)[0] for r in rvecs]
        k = int(np.argmax([rotation_distance(Ri, T[:3, :3]) for Ri in Rs]))
        out[i] = (
            np.degrees(rotation_distance(Rs[k], F[:3, :3])),
            1e3 * np.linalg.norm(tvecs[k].ravel() - F[:3, 3]),
        )
    return out


OUTLIER_POSES = (10, 20, 30)
OUTLIER_FRACTIONS = (0.1, 0.2, 0.3, 0.4)
OUTLIER_KINDS = ("random", "flip")
OUTLIER_ROWS = ["auto", "oracle"] + [f"OpenCV {m}" for m in OPENCV]
#: OpenCV runs on the first so many trials of each cell (it fails on nearly all of them)
OUTLIER_OPENCV_TRIALS = 50


def outlier_trial(task: tuple[str, str, float, int, int, int]) -> dict[str, Any]:
    """Rotation errors (deg) of X for OUTLIER_ROWS on the data with and without outliers, whether
    auto's inliers are exactly the good poses, the flip angles, and auto's error if it raised.

    ``oracle`` is ``auto`` given only the good poses: what an estimator that knew the outliers
    would do, under the same success rule (its reference is ``auto`` on the clean data)."""
    setup, kind, fraction, n, cell, trial = task
    cv2 = _cv2()
    key = (2, cell, trial)
    clean = simulate(n, setup=setup, rng=generator(*key))
    if kind == "random":  # the same draws: the outliers replace some of the clean camera poses
        dirty = simulate(n, setup=setup, rng=generator(*key), outlier_fraction=fraction)
        bad, C = dirty.outliers, dirty.T_cam_target
    else:
        rng = generator(*key, 1)
        bad = np.zeros(n, dtype=bool)
        bad[rng.choice(n, size=round(fraction * n), replace=False)] = True
        C = clean.T_cam_target.copy()
        C[bad] = ippe_flip(C[bad])
    G = clean.T_base_gripper
    flip_deg = np.degrees(rotation_distance(C[bad], clean.T_cam_target[bad]))
    flip_mm = 1e3 * np.linalg.norm(C[bad, :3, 3] - clean.T_cam_target[bad, :3, 3], axis=1)
    out: dict[str, Any] = {"flip_deg": flip_deg, "flip_mm": flip_mm, "error": None, "exact": False}
    if kind == "flip" and trial < OUTLIER_OPENCV_TRIALS:
        out["vs_opencv"] = opencv_ippe_difference(cv2, clean.T_cam_target[bad], C[bad])
    errs = np.full((len(OUTLIER_ROWS), 2), np.nan)  # (with outliers, without)

    def auto(G: np.ndarray, T_ct: np.ndarray) -> Any:
        try:
            return handeye.calibrate(G, T_ct, setup=setup)
        except handeye.HandEyeError as exc:
            out["error"] = f"{type(exc).__name__}: {str(exc)[:160]}"
            return None

    for j, T_ct in enumerate((C, clean.T_cam_target)):
        cal = auto(G, T_ct)
        if cal is not None:
            errs[0, j] = np.degrees(rotation_distance(cal.X, clean.X))
            if j == 0:
                out["exact"] = bool(np.array_equal(cal.inliers, ~bad))
                out["missed"] = int(np.sum(cal.inliers & bad))
                out["dropped"] = int(np.sum(~cal.inliers & ~bad))
        if trial < OUTLIER_OPENCV_TRIALS:
            for k, m in enumerate(OPENCV):
                errs[2 + k, j] = np.degrees(
                    rotation_distance(opencv_X(cv2, m, G, T_ct, setup), clean.X)
                )
    oracle = auto(G[~bad], C[~bad])
    errs[1] = (np.degrees(rotation_distance(oracle.X, clean.X)) if oracle else np.nan, errs[0, 1])
    out["errors"] = errs
    return out


def section_outliers(scale: float, processes: int) -> None:
    trials = trials_for(150, 10, scale)
    cells = [
        (setup, kind, f, n)
        for kind in OUTLIER_KINDS
        for f in OUTLIER_FRACTIONS
        for setup in SETUPS
        for n in OUTLIER_POSES
    ]
    tasks = [(*cell, c, t) for c, cell in enumerate(cells) for t in range(trials)]
    records = run_trials(outlier_trial, tasks, processes, "outliers")
    groups: dict[tuple[str, float], list] = {}
    per_n: dict[tuple[str, float, int], list] = {}
    for task, rec in zip(tasks, records, strict=True):
        kind, f, n = task[1:4]
        groups.setdefault((kind, f), []).append(rec)
        per_n.setdefault((kind, f, n), []).append(rec)

    def success(recs: list) -> tuple[np.ndarray, np.ndarray]:
        """(N, rows) success, and which trials ran the method (OpenCV: the first trials)."""
        e = np.array([r["errors"] for r in recs])  # (N, rows, 2)
        return (e[:, :, 0] < 3.0 * e[:, :, 1]) & np.isfinite(e[:, :, 0]), np.isfinite(e[:, :, 1])

    print(
        f"{trials} trials per (kind, fraction, setup, poses); poses {OUTLIER_POSES}, both setups, "
        "Noise.typical(). Success: rotation error of X below 3x the same method's error on the "
        "same data without the outliers. 'oracle' is `auto` given only the good poses (as if it "
        "knew the outliers), under the same rule: the rate no robust method can beat, since "
        "losing 10-40% of the poses alone raises the error, sometimes 3x above a lucky "
        f"outlier-free one. OpenCV ran on the first {OUTLIER_OPENCV_TRIALS} trials of each "
        "cell.\n"
    )
    for kind in OUTLIER_KINDS:
        what = (
            "random camera poses (`simulate(outlier_fraction=)`)"
            if kind == "random"
            else "the other IPPE pose of the planar target (`ippe_flip`)"
        )
        print(f"### Outliers: {what}, success rate\n")
        print(
            "| outliers | trials (auto / OpenCV) | "
            + " | ".join(OUTLIER_ROWS)
            + " | auto below 3x the oracle's error |"
        )
        print("|---:|---:|" + "---:|" * (len(OUTLIER_ROWS) + 1))
        for f in OUTLIER_FRACTIONS:
            recs = groups[(kind, f)]
            ok, ran = success(recs)
            cells = [
                f"{100 * np.sum(ok[:, k]) / max(1, np.sum(ran[:, k])):.1f}%"
                for k in range(len(OUTLIER_ROWS))
            ]
            e = np.array([r["errors"] for r in recs])
            versus = np.mean(e[:, 0, 0] < 3.0 * e[:, 1, 0])  # auto against the oracle
            print(
                f"| {100 * f:.0f}% | {len(recs)} / {int(ran[:, -1].sum())} | "
                + " | ".join(cells)
                + f" | {100 * versus:.1f}% |"
            )
        print()
    print("### Outliers: `auto` in detail\n")
    print(
        "| kind | outliers | poses | success | oracle success | inliers exactly the good poses "
        "| outliers kept "
        "| good poses dropped | raised | flip: rotation deg / translation mm, median (range) |"
    )
    print("|---|---:|---:|---:|---:|---:|---:|---:|---:|---|")
    for kind in OUTLIER_KINDS:
        for f in OUTLIER_FRACTIONS:
            for n in OUTLIER_POSES:
                recs = per_n[(kind, f, n)]
                ok = success(recs)[0][:, 0]
                oracle = success(recs)[0][:, 1]
                exact = sum(r["exact"] for r in recs)
                missed = sum(r.get("missed", 0) for r in recs)
                dropped = sum(r.get("dropped", 0) for r in recs)
                raised = sum(r["error"] is not None for r in recs)
                flips = np.concatenate([r["flip_deg"] for r in recs])
                shift = np.concatenate([r["flip_mm"] for r in recs])
                flip = (
                    f"{np.median(flips):.1f} ({flips.min():.1f}-{flips.max():.1f}) / "
                    f"{np.median(shift):.0f} ({shift.min():.0f}-{shift.max():.0f})"
                    if kind == "flip"
                    else "-"
                )
                print(
                    f"| {kind} | {100 * f:.0f}% | {n} | {percent(int(ok.sum()), len(ok))} | "
                    f"{percent(int(oracle.sum()), len(ok))} | "
                    f"{percent(exact, len(recs))} | {missed} | {dropped} | {raised} | {flip} |"
                )
    print()
    checks = [r["vs_opencv"] for r in records if "vs_opencv" in r and len(r["vs_opencv"])]
    if checks:
        worst = np.max(np.concatenate(checks), axis=0)
        print(
            f"`ippe_flip` against OpenCV's IPPE (second solution of `solvePnPGeneric` on the "
            f"board's noise-free image), {sum(len(c) for c in checks)} flipped poses: largest "
            f"difference {worst[0]:.1e} deg, {worst[1]:.1e} mm.\n"
        )
    errors_seen = sorted({r["error"] for r in records if r["error"] is not None})
    for e in errors_seen[:10]:
        print(f"- raised: {e}")
    if errors_seen:
        print()
    failures = [
        (task, rec)
        for task, rec in zip(tasks, records, strict=True)
        if not (rec["errors"][0, 0] < 3.0 * rec["errors"][0, 1])
    ]
    if failures:
        print(
            "`auto` failures (first 10): setup, kind, fraction, poses, trial: "
            "error dirty / clean (deg)\n"
        )
        for task, rec in failures[:10]:
            print(
                f"- {task[0]}, {task[1]}, {task[2]:g}, {task[3]}, cell {task[4]} trial {task[5]}: "
                f"{rec['errors'][0, 0]:.4f} / {rec['errors'][0, 1]:.4f}"
            )
        print()


# --------------------------------------------------------------------------------------------
# section uncertainty

UNCERTAINTY_POSES = (5, 10, 20, 50)


def uncertainty_trial(task: tuple[str, int, int, int]) -> dict[str, Any]:
    """Tangent errors and reported covariances of X and Y, noise estimated and given."""
    setup, n, cell, trial = task
    d = simulate(n, setup=setup, rng=generator(3, cell, trial))
    out: dict[str, Any] = {}
    for source, noise in (("estimated", None), ("given", d.noise.model())):
        try:
            cal = handeye.calibrate(d.T_base_gripper, d.T_cam_target, setup=setup, noise=noise)
        except handeye.HandEyeError:
            out[source] = None
            continue
        out[source] = (
            tangent_error(cal.X, d.X),
            cal.covariance_X,
            tangent_error(cal.Y, d.Y),
            cal.covariance_Y,
        )
    return out


def coverage(e: np.ndarray, cov: np.ndarray) -> tuple[np.ndarray, float]:
    """Per-axis 95% interval coverage (3,) and chi-square(3) ellipsoid coverage of a block."""
    sd = np.sqrt(np.einsum("nii->ni", cov))
    axes = np.mean(np.abs(e) <= Z_95 * sd, axis=0)
    d2 = np.einsum("ni,nij,nj->n", e, np.linalg.inv(cov), e)
    return axes, float(np.mean(d2 <= CHI2_3_95))


def section_uncertainty(scale: float, processes: int) -> None:
    trials = trials_for(800, 50, scale)
    cells = [(setup, n) for setup in SETUPS for n in UNCERTAINTY_POSES]
    tasks = [(*cell, c, t) for c, cell in enumerate(cells) for t in range(trials)]
    records = run_trials(uncertainty_trial, tasks, processes, "uncertainty")
    se = 100 * np.sqrt(0.95 * 0.05 / trials)
    print(
        f"{trials} trials per row, Noise.typical(); coverage of the truth by the 95% intervals "
        "(per axis of the parent frame: x, y, z) and by the 95% ellipsoids (chi-square(3), 3-D) "
        f"from the reported covariance. Monte-Carlo standard error at 95%: {se:.1f} points.\n"
    )
    print(
        "| setup | poses | noise | X rot per axis | X rot ellipsoid | X trans per axis | "
        "X trans ellipsoid | Y rot ellipsoid | Y trans ellipsoid |"
    )
    print("|---|---:|---|---|---:|---|---:|---:|---:|")
    for c, (setup, n) in enumerate(cells):
        recs = [r for task, r in zip(tasks, records, strict=True) if task[2] == c]
        for source in ("estimated", "given"):
            got = [r[source] for r in recs if r[source] is not None]
            eX = np.array([g[0] for g in got])
            cX = np.array([g[1] for g in got])
            eY = np.array([g[2] for g in got])
            cY = np.array([g[3] for g in got])
            parts = []
            for e, cov in ((eX, cX),):
                for sl in (slice(0, 3), slice(3, 6)):
                    axes, ell = coverage(e[:, sl], cov[:, sl, sl])
                    parts += ["/".join(f"{100 * a:.1f}" for a in axes), f"{100 * ell:.1f}"]
            for sl in (slice(0, 3), slice(3, 6)):
                parts.append(f"{100 * coverage(eY[:, sl], cY[:, sl, sl])[1]:.1f}")
            missing = len(recs) - len(got)
            note = f" ({missing} raised)" if missing else ""
            print(f"| {setup} | {n} | {source}{note} | " + " | ".join(parts) + " |")
    print()


# --------------------------------------------------------------------------------------------
# section degeneracy


def degenerate_poses(
    kind: str, setup: str, n: int, rng: np.random.Generator
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Noisy (T_base_gripper, T_cam_target), X, Y and the true common rotation axis (gripper
    frame) of a planar (``kind="planar"``: rotations about parallel vertical axes, translations
    in a horizontal plane) or single-joint (``"single-joint"``: rotations about one vertical
    line) robot trajectory, the camera looking at the target (down at it, eye-in-hand; up at it
    from the gripper, eye-to-hand). X and Y are those of ``simulate``; Noise.typical()."""
    truth = simulate(n, setup=setup, rng=rng, noise=Noise.none())
    X, Y = truth.X, truth.Y
    theta = rng.uniform(-np.pi / 2, np.pi / 2, n)
    Rz = matrix_from_rotvec(np.outer(theta, [0.0, 0.0, 1.0]))
    if setup == "eye-in-hand":  # the moving frame is the camera, above the target, looking down
        R0 = matrix_from_rotvec([np.pi, 0.0, 0.0])
        centre = Y[:3, 3] + [0.0, 0.0, rng.uniform(0.35, 0.55)]
    else:  # the moving frame is the target, below the fixed camera, facing it
        R0 = np.eye(3)
        centre = Y[:3, 3] - [0.0, 0.0, rng.uniform(0.35, 0.55)]
    if kind == "planar":
        offsets = np.column_stack([rng.uniform(-0.15, 0.15, (n, 2)), np.zeros(n)])
        moving = transform_from(Rz @ R0, centre + offsets)
    else:  # about the vertical line through `centre`, the frame 8 cm off the line
        arm = np.array([0.06, 0.05, 0.0])
        moving = transform_from(Rz @ R0, centre + Rz @ arm)
    G = moving @ transform_inverse(X)
    C = transform_inverse(moving) @ Y if setup == "eye-in-hand" else transform_inverse(Y) @ moving
    axis = G[0, :3, :3].T @ [0.0, 0.0, 1.0]  # the base's vertical seen from the gripper
    return (*noisy(G, C, Noise.typical(), rng), X, Y, axis)


def noisy(
    G: np.ndarray, C: np.ndarray, noise: Noise, rng: np.random.Generator
) -> tuple[np.ndarray, np.ndarray]:
    """Robot and camera poses with the noise model of ``handeye.sim``."""
    G = add_noise(G, np.radians(noise.robot_rotation_deg), noise.robot_translation_mm / 1e3, rng)
    C = add_noise(C, np.radians(noise.camera_rotation_deg), noise.camera_translation_mm / 1e3, rng)
    return G, C


def cone_poses(
    setup: str, n: int, spread_deg: float, rng: np.random.Generator
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Noisy (T_base_gripper, T_cam_target), X, Y with the rotation axes spread by
    ``spread_deg``: the camera (eye-in-hand; the target, eye-to-hand, as ``simulate`` places
    them) looks straight at the target's origin from 0.3-0.6 m, its line of sight tilted from
    the target's normal by up to ``spread_deg`` (uniform on the cap) and rolled about it by up to
    +-90 degrees; unlike ``simulate(spread_deg=)``, no extra random tilt, so small spreads come
    close to rotations about one line (single-joint motion)."""
    truth = simulate(n, setup=setup, rng=rng, noise=Noise.none())
    tilt = np.radians(spread_deg) * np.sqrt(rng.uniform(0.0, 1.0, n))
    phi = rng.uniform(0.0, 2 * np.pi, n)
    R_tilt = matrix_from_rotvec(
        tilt[:, None] * np.column_stack([np.cos(phi), np.sin(phi), 0 * phi])
    )
    roll = matrix_from_rotvec(np.outer(rng.uniform(-np.pi / 2, np.pi / 2, n), [0.0, 0.0, 1.0]))
    R = R_tilt @ matrix_from_rotvec([np.pi, 0.0, 0.0]) @ roll  # +z of the camera at the target
    eye = -rng.uniform(0.3, 0.6, n)[:, None] * R[:, :, 2]
    viewer = transform_from(R, eye)  # T_target_cam
    C = transform_inverse(viewer)
    X, Y = truth.X, truth.Y
    G = Y @ (viewer if setup == "eye-in-hand" else C) @ transform_inverse(X)
    return (*noisy(G, C, Noise.typical(), rng), X, Y)


EXPECTED_UNOBSERVABLE = {
    "planar": ["translation along the rotation axis"],
    "single-joint": ["rotation about the rotation axis", "translation along the rotation axis"],
}
SPREADS = (2.0, 5.0, 10.0, 20.0, 45.0, 90.0)
TRAJECTORIES = ("tilt cone", "simulate")


def _auto_without_doctor(G: np.ndarray, C: np.ndarray, setup: str, strict: bool):
    """The pipeline ``calibrate`` runs once the doctor finds nothing (``calibrate_auto``)."""
    from handeye.calibration import calibrate_auto
    from handeye.poses import Poses
    from handeye.result import Frames

    return calibrate_auto(
        Poses.checked(G, C, setup),
        frames=Frames(),
        noise=None,
        loss="none",
        strict=strict,
        seed=0,
    )


def _degenerate_outcome(run: Callable[[bool], Any], X: np.ndarray, axis: np.ndarray) -> dict:
    """What ``run(strict)`` gives: the named parts, the axis, the errors; and the strict error."""
    out: dict[str, Any] = {}
    try:
        cal = run(False)
        out["unobservable"] = list(cal.observability.unobservable)
        got = cal.observability.axis
        cos = abs(float(np.dot(got, axis))) if got is not None else np.nan
        out["axis_deg"] = float(np.degrees(np.arccos(min(1.0, cos))))
        dr = rotvec_from_matrix(cal.X[:3, :3] @ X[:3, :3].T)
        out["rot_deg"] = float(np.degrees(np.linalg.norm(dr)))
        out["rot_perp_deg"] = float(np.degrees(np.linalg.norm(dr - (dr @ axis) * axis)))
        dt = cal.X[:3, 3] - X[:3, 3]
        out["perp_mm"] = 1e3 * float(np.linalg.norm(dt - (dt @ axis) * axis))
    except handeye.HandEyeError as exc:
        out["error"] = f"{type(exc).__name__}: {str(exc)[:160]}"
    try:
        run(True)
        out["strict"] = "no error"
    except handeye.DegenerateMotionError as exc:
        out["strict"] = "DegenerateMotionError"
        out["strict_unobservable"] = list(exc.unobservable)
    except handeye.HandEyeError as exc:
        out["strict"] = type(exc).__name__
    return out


def degeneracy_trial(task: tuple[str, str, int, int, int]) -> dict[str, Any]:
    kind, setup, n, cell, trial = task
    rng = generator(4, cell, trial)
    if kind in EXPECTED_UNOBSERVABLE:
        G, C, X, _, axis = degenerate_poses(kind, setup, n, rng)
        return {
            "calibrate": _degenerate_outcome(
                lambda strict: handeye.calibrate(G, C, setup=setup, strict=strict), X, axis
            ),
            "no doctor": _degenerate_outcome(
                lambda strict: _auto_without_doctor(G, C, setup, strict), X, axis
            ),
        }
    trajectory, spread = kind.split(":")
    if trajectory == "simulate":
        d = simulate(n, setup=setup, rng=rng, spread_deg=float(spread))
        G, C, X = d.T_base_gripper, d.T_cam_target, d.X
    else:
        G, C, X, _ = cone_poses(setup, n, float(spread), rng)
    try:
        cal = handeye.calibrate(G, C, setup=setup)
    except handeye.HandEyeError as exc:
        return {"error": f"{type(exc).__name__}: {str(exc)[:160]}"}
    return {
        "unobservable": list(cal.observability.unobservable),
        "e": tangent_error(cal.X, X),
        "cov": cal.covariance_X,
    }


def section_degeneracy(scale: float, processes: int) -> None:
    trials = trials_for(150, 10, scale)
    spread_trials = trials_for(250, 20, scale)
    cells = [(k, setup) for k in EXPECTED_UNOBSERVABLE for setup in SETUPS]
    tasks = [
        (k, setup, int(generator(5, c, t).integers(10, 31)), c, t)
        for c, (k, setup) in enumerate(cells)
        for t in range(trials)
    ]
    scells = [(f"{tr}:{s:g}", setup) for tr in TRAJECTORIES for s in SPREADS for setup in SETUPS]
    offset = len(cells)
    stasks = [
        (k, setup, 15, offset + c, t)
        for c, (k, setup) in enumerate(scells)
        for t in range(spread_trials)
    ]
    records = run_trials(degeneracy_trial, tasks + stasks, processes, "degeneracy")
    recs, srecs = records[: len(tasks)], records[len(tasks) :]
    print(
        f"{trials} trials per row, 10-30 poses (uniform), Noise.typical(); the robot rotates "
        "about parallel vertical axes, moving in a horizontal plane (planar), or about one "
        "vertical line (single joint), the camera looking at the target. `calibrate` runs the "
        "convention doctor first; 'without the doctor' is the pipeline `calibrate` runs when the "
        "doctor finds nothing (`handeye.calibration.calibrate_auto`). Axis error: angle between "
        "`diagnostics['closed_form']['rotation_axis']` and the true axis (gripper frame). "
        "Errors of X: rotation (single joint: its part across the axis; the rotation about the "
        "line is not determined) and translation across the axis (planar).\n"
    )
    print(
        "| motion | setup | run | names the unobservable part | ConventionError raised | "
        "strict: DegenerateMotionError (same parts) | axis error, max (deg) | "
        "X rotation error, median (deg) | X translation across the axis, median (mm) |"
    )
    print("|---|---|---|---:|---:|---:|---:|---:|---:|")
    for c, (kind, setup) in enumerate(cells):
        for run in ("calibrate", "no doctor"):
            rs = [r[run] for task, r in zip(tasks, recs, strict=True) if task[3] == c]
            expected = sorted(EXPECTED_UNOBSERVABLE[kind])
            named = sum(sorted(r.get("unobservable", [])) == expected for r in rs)
            convention = sum(r.get("error", "").startswith("ConventionError") for r in rs)
            strict = sum(
                r.get("strict") == "DegenerateMotionError"
                and sorted(r.get("strict_unobservable", [])) == expected
                for r in rs
            )
            ok = [r for r in rs if "error" not in r]
            if ok:
                axis = f"{np.nanmax([r['axis_deg'] for r in ok]):.3f}"
                key = "rot_deg" if kind == "planar" else "rot_perp_deg"
                rot = f"{np.median([r[key] for r in ok]):.4f}"
                perp = f"{np.median([r['perp_mm'] for r in ok]):.3f}" if kind == "planar" else "-"
            else:
                axis = rot = perp = "-"
            label = "`calibrate`" if run == "calibrate" else "without the doctor"
            print(
                f"| {kind} | {setup} | {label} | {percent(named, len(rs))} | "
                f"{percent(convention, len(rs))} | {percent(strict, len(rs))} | {axis} | {rot} | "
                f"{perp} |"
            )
    print()
    seen: dict[str, int] = {}
    for r in recs:
        for run in ("calibrate", "no doctor"):
            for msg in (r[run].get("error"), r[run].get("strict")):
                if msg and msg not in ("DegenerateMotionError", "no error"):
                    first = msg.split(":")[0] + ": " + msg.split("] ")[0].split("[")[-1]
                    key = f"{run}: {first if '[' in msg else msg[:80]}"
                    seen[key] = seen.get(key, 0) + 1
    for k, v in sorted(seen.items()):
        print(f"- {k} (x{v})")
    if seen:
        print()

    print(
        f"### Spread of the rotation axes: reported uncertainty against the actual error\n\n"
        f"{spread_trials} trials per row, 15 poses, Noise.typical(). Trajectories: 'tilt cone' "
        "(`cone_poses`: the line of sight tilted from the target normal by up to the spread, "
        "rolled +-90 degrees about it; small spreads approach rotation about one line) and "
        "'simulate' (`simulate(spread_deg=)`, whose stations add a random 5-degree tilt, so its "
        "axes never spread less than that). Ratio = RMS actual error / RMS reported sigma "
        "(sqrt of the mean trace of the covariance block of X), target 0.5 to 2; trials where "
        "`auto` declared the motion degenerate have no full covariance and are counted apart.\n"
    )
    print(
        "| trajectory | spread (deg) | setup | RMS reported rot (deg) | RMS actual rot (deg) | "
        "ratio rot | RMS reported trans (mm) | RMS actual trans (mm) | ratio trans | "
        "declared degenerate |"
    )
    print("|---|---:|---|---:|---:|---:|---:|---:|---:|---:|")
    for c, (k, setup) in enumerate(scells):
        rs = [r for task, r in zip(stasks, srecs, strict=True) if task[3] == offset + c]
        full = [r for r in rs if "e" in r and not r["unobservable"]]
        degenerate = sum(bool(r.get("unobservable")) for r in rs)
        raised = sum("error" in r for r in rs)
        cells_out = []
        if full:
            e = np.array([r["e"] for r in full])
            cov = np.array([r["cov"] for r in full])
            for sl, to_unit in ((slice(0, 3), np.degrees(1.0)), (slice(3, 6), 1e3)):
                e2 = np.sum(e[:, sl] ** 2, axis=1)
                tr = np.trace(cov[:, sl, sl], axis1=1, axis2=2)
                ratio = float(rms_ratio(e2, tr))
                cells_out += [
                    f"{to_unit * np.sqrt(np.mean(tr)):.4f}",
                    f"{to_unit * np.sqrt(np.mean(e2)):.4f}",
                    fmt(ratio, bootstrap_se(rms_ratio, e2, tr, seed=c), 2),
                ]
        else:
            cells_out = ["-"] * 6
        note = f" ({raised} raised)" if raised else ""
        trajectory, spread = k.split(":")
        print(
            f"| {trajectory} | {spread} | {setup} | "
            + " | ".join(cells_out)
            + f" | {percent(degenerate, len(rs))}{note} |"
        )
    print()
    errs = sorted({r["error"] for r in srecs if "error" in r})
    for e in errs[:10]:
        print(f"- raised: {e}")
    if errs:
        print()


# --------------------------------------------------------------------------------------------
# section doctor


def misordered(T: np.ndarray) -> np.ndarray:
    """Poses whose quaternions were written ``xyzw`` and read as ``wxyz``."""
    q = quat_from_matrix(T[:, :3, :3])
    wrong = q[:, [1, 2, 3, 0]]  # the file's (x, y, z, w) read as (w, x, y, z)
    wrong /= np.linalg.norm(wrong, axis=1, keepdims=True)
    return transform_from(matrix_from_quat(wrong), T[:, :3, 3])


#: case -> (expected codes, expected units scale or None)
DOCTOR_CASES: dict[str, tuple[list[str], float | None]] = {
    "correct": ([], None),
    "correct, other quaternion order offered": ([], None),
    "robot inverted": (["robot-inverted"], None),
    "camera inverted": (["camera-inverted"], None),
    "files swapped": (["files-swapped"], None),
    "robot in mm, camera in m": (["units-mismatch"], 1000.0),
    "camera in mm, robot in m": (["units-mismatch"], 1e-3),
    "robot in inches, camera in m": (["units-mismatch"], 39.37),
    "robot quaternions xyzw read as wxyz": (["quaternion-order"], None),
    "camera quaternions xyzw read as wxyz": (["quaternion-order"], None),
}


def doctor_trial(task: tuple[str, int, int, int]) -> dict[str, tuple[list[str], float | None]]:
    setup, n, cell, trial = task
    d = simulate(n, setup=setup, rng=generator(6, cell, trial))
    G, T = d.T_base_gripper, d.T_cam_target

    def scaled_t(P: np.ndarray, s: float) -> np.ndarray:
        P = P.copy()
        P[:, :3, 3] *= s
        return P

    inputs: dict[str, tuple[np.ndarray, np.ndarray, dict[str, np.ndarray]]] = {
        "correct": (G, T, {}),
        "correct, other quaternion order offered": (
            G,
            T,
            {"robot_reordered": misordered(G), "camera_reordered": misordered(T)},
        ),
        "robot inverted": (transform_inverse(G), T, {}),
        "camera inverted": (G, transform_inverse(T), {}),
        "files swapped": (T, G, {}),
        "robot in mm, camera in m": (scaled_t(G, 1000.0), T, {}),
        "camera in mm, robot in m": (G, scaled_t(T, 1000.0), {}),
        "robot in inches, camera in m": (scaled_t(G, 1.0 / 0.0254), T, {}),
        "robot quaternions xyzw read as wxyz": (misordered(G), T, {"robot_reordered": G}),
        "camera quaternions xyzw read as wxyz": (G, misordered(T), {"camera_reordered": T}),
    }
    out = {}
    for case, (Gi, Ti, extra) in inputs.items():
        diagnosis = handeye.diagnose(Gi, Ti, setup=setup, **extra)
        scale = next((f.scale for f in diagnosis.findings if f.code == "units-mismatch"), None)
        out[case] = (diagnosis.codes(), scale)
    return out


def section_doctor(scale: float, processes: int) -> None:
    trials = trials_for(500, 20, scale)
    tasks = [
        (setup, int(generator(7, c, t).integers(10, 31)), c, t)
        for c, setup in enumerate(SETUPS)
        for t in range(trials)
    ]
    records = run_trials(doctor_trial, tasks, processes, "doctor")
    print(
        f"{trials} trials per setup, 10-30 poses (uniform), Noise.typical(); detected = "
        "`diagnose(...).codes()` is exactly the expected finding (and for units, the named factor "
        "is the right one); the correct-data rows count trials with no finding at all.\n"
    )
    print(
        "| case | expected | "
        + " | ".join(f"{s}: detected" for s in SETUPS)
        + " | other findings |"
    )
    print("|---|---|" + "---:|" * len(SETUPS) + "---|")
    for case, (codes, units) in DOCTOR_CASES.items():
        cells, wrong = [], {}
        for setup in SETUPS:
            rs = [r[case] for task, r in zip(tasks, records, strict=True) if task[0] == setup]
            ok = 0
            for got, s in rs:
                good = got == codes and (
                    units is None or (s is not None and abs(s / units - 1) < 0.01)
                )
                ok += good
                if not good:
                    label = ",".join(got) or "none"
                    if units is not None and got == codes:
                        label += f" (scale {s:g})"
                    wrong[f"{setup}: {label}"] = wrong.get(f"{setup}: {label}", 0) + 1
            cells.append(percent(ok, len(rs)))
        other = "; ".join(f"{k} x{v}" for k, v in sorted(wrong.items())) or "none"
        print(
            f"| {case} | {', '.join(codes) or 'no finding'} | "
            + " | ".join(cells)
            + f" | {other} |"
        )
    print()


# --------------------------------------------------------------------------------------------
# section speed


def section_speed(scale: float, processes: int) -> None:
    cv2 = _cv2()
    sets, repeats = trials_for(30, 5, scale), 5
    print(
        f"Median of {sets} data sets x {repeats} calls, eye-in-hand, Noise.typical(), one process "
        f"(load average before: {os.getloadavg()[0]:.2f}, {os.cpu_count()} cores); OpenCV's "
        "Daniilidis on the same poses (all pairs, as OpenCV forms them); milliseconds.\n"
    )
    print(
        "| poses | auto, noise estimated | of which the doctor | the rest (calibrate_auto) | "
        "auto, noise given | target | handeye daniilidis | OpenCV daniilidis | "
        "auto / OpenCV daniilidis |"
    )
    print("|---:|---:|---:|---:|---:|---:|---:|---:|---:|")
    for n, target in ((20, 20.0), (100, 150.0)):
        times: dict[str, list[float]] = {
            k: [] for k in ("auto", "doctor", "pipeline", "given", "dq", "cv")
        }
        for k in range(sets):
            d = simulate(n, rng=generator(8, n, k))
            G, T = d.T_base_gripper, d.T_cam_target
            model = d.noise.model()
            calls = {
                "auto": lambda G=G, T=T: handeye.calibrate(G, T),
                "doctor": lambda G=G, T=T: handeye.diagnose(G, T),
                "pipeline": lambda G=G, T=T: _auto_without_doctor(G, T, "eye-in-hand", False),
                "given": lambda G=G, T=T, m=model: handeye.calibrate(G, T, noise=m),
                "dq": lambda G=G, T=T: handeye.calibrate(G, T, method="daniilidis"),
                "cv": lambda G=G, T=T: cv2.calibrateHandEye(
                    G[:, :3, :3],
                    G[:, :3, 3],
                    T[:, :3, :3],
                    T[:, :3, 3],
                    method=cv2.CALIB_HAND_EYE_DANIILIDIS,
                ),
            }
            for name, call in calls.items():
                call()  # warm
                for _ in range(repeats):
                    t0 = time.perf_counter()
                    call()
                    times[name].append(1e3 * (time.perf_counter() - t0))
        med = {k: float(np.median(v)) for k, v in times.items()}
        print(
            f"| {n} | {med['auto']:.1f} | {med['doctor']:.1f} | {med['pipeline']:.1f} | "
            f"{med['given']:.1f} | <= {target:g} | {med['dq']:.2f} | "
            f"{med['cv']:.2f} | {med['auto'] / med['cv']:.1f} |"
        )
        print(f"  speed: {n} poses done", file=sys.stderr, flush=True)
    print(f"\nLoad average after: {os.getloadavg()[0]:.2f}.\n")


# --------------------------------------------------------------------------------------------

SECTIONS: dict[str, Callable[[float, int], None]] = {
    "efficiency": section_efficiency,
    "outliers": section_outliers,
    "uncertainty": section_uncertainty,
    "degeneracy": section_degeneracy,
    "doctor": section_doctor,
    "speed": section_speed,
}
TITLES = {
    "efficiency": "Statistical efficiency: `auto` against the Cramér-Rao bound and OpenCV",
    "outliers": "Outliers",
    "uncertainty": "Honest uncertainty: coverage of the reported covariance",
    "degeneracy": "Degeneracy",
    "doctor": "The convention doctor",
    "speed": "Speed of `auto`",
}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument(
        "trials", nargs="?", type=int, default=200, help="data sets per cell of closed-forms"
    )
    parser.add_argument(
        "--section",
        nargs="+",
        default=["closed-forms"],
        choices=["closed-forms", *SECTIONS, "auto", "all"],
    )
    parser.add_argument("--quick", action="store_true", help="about a tenth of the trials")
    parser.add_argument(
        "--smoke", action="store_true", help="2 trials a cell: that it runs (for the tests)"
    )
    parser.add_argument("--processes", type=int, default=2)
    args = parser.parse_args()
    chosen: list[str] = []
    for s in args.section:
        chosen += {"auto": list(SECTIONS), "all": ["closed-forms", *SECTIONS]}.get(s, [s])
    chosen = list(dict.fromkeys(chosen))
    scale = 0.0 if args.smoke else 0.1 if args.quick else 1.0
    cv2 = _cv2()
    start = time.perf_counter()
    if any(s != "closed-forms" for s in chosen):
        print(
            f"handeye {handeye.__version__}, OpenCV {cv2.__version__}, numpy {np.__version__}; "
            f"{os.cpu_count()} cores, {args.processes} worker processes, load average "
            f"{os.getloadavg()[0]:.2f} at the start{_run_kind(args)}\n"
        )
    for s in chosen:
        t0 = time.perf_counter()
        print(f"[{s}] starting", file=sys.stderr, flush=True)
        if s == "closed-forms":
            section_closed_forms(trials_for(args.trials, 10, scale), args.processes)
        else:
            print(f"## {TITLES[s]}\n")
            SECTIONS[s](scale, args.processes)
        print(f"[{s}] {time.perf_counter() - t0:.0f} s", file=sys.stderr, flush=True)
        if s != "closed-forms":
            print(f"_Section time: {time.perf_counter() - t0:.0f} s._\n")
    if len(chosen) > 1:
        print(
            f"_Total time: {time.perf_counter() - start:.0f} s; load average at the end "
            f"{os.getloadavg()[0]:.2f}._"
        )


if __name__ == "__main__":
    main()
