"""The robot's link model on simulated real arms: handeye with the joint readings against
``auto`` on the poses and every OpenCV method.

The pose sets of ``benchmarks/real_arms.py`` (``handeye.sim.simulate_arm``: a UR5e, a Franka
Panda and a KUKA iiwa 14 whose true links are off by joint zero offsets, link-length and twist
errors; the robot reports the nominal kinematics of its joint readings). Per set, on the same
data:

- ``auto``: ``handeye.calibrate`` on the reported poses (white pose noise);
- ``joints``: ``handeye.calibrate(..., joints=readings, kinematics=arm.chain())``, the robot's
  error model chosen by held-out prediction (``robot_model="auto"``: the poses as reported or
  the chain's inner link errors under a prior; ``handeye.robot_model``);
- ``links``: the same with ``robot_model="links"`` (a link model always);
- every OpenCV method (``real_arms.opencv_all``).

X is scored against the physical truth and against the EFFECTIVE truth ``X_eff = R X``
(``ArmData.effective_X``: the part of the arm's error that is the same at every pose in the
flange frame, which no data can tell from X, taken into the truth). Reported per configuration:
median X errors (deg / mm) against both truths, the ratios to the best OpenCV method (the best of
each column, chosen after the fact; targets: translation <= 0.8, rotation <= 1.0), the share of
sets whose effective truth is inside the reported 95% ellipsoid of X (target 90-97%), the models
chosen, and the time of a calibration with the joints.

Run: ``python benchmarks/robot_model.py [--sets 200] [--poses 10 20 40] [--arms ...]
[--setups ...] [--levels realistic] [--processes 2] [--exact 0|1|2] [--smoke]``.
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")  # one thread per worker: the pool gives the parallelism

import argparse  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from collections import Counter  # noqa: E402
from concurrent.futures import ProcessPoolExecutor  # noqa: E402
from typing import Any  # noqa: E402

import numpy as np  # noqa: E402

import handeye  # noqa: E402
from handeye.estimation import kinematics  # noqa: E402
from handeye.sim.arms import ARMS  # noqa: E402

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from real_arms import (  # noqa: E402
    CHI2_6_95,
    COVERAGE,
    LEVELS,
    SETUPS,
    TARGET_ROTATION,
    TARGET_TRANSLATION,
    opencv_all,
    simulate_set,
    tangent_error,
    x_errors,
)

OURS = ("auto", "joints", "links")
TRUTHS = ("physical", "effective")


#: The intervals of the ``joints`` result compared (coverage of ``X_eff``): as reported; as
#: before the link errors' share (``current``); the linearised covariance plus the share; the
#: link model's covariance (of the ``links`` run) about the chosen X.
INTERVALS = ("reported", "current", "linearised + share", "links' covariance")


def interval_variants(cal: Any, links: Any, truth: np.ndarray) -> dict[str, Any]:
    """Whether each interval of :data:`INTERVALS` of ``cal`` (the joints run) holds ``truth``,
    and how much the share widens the translation interval (``widened``: the ratio of the
    RMS 1-sigma of the translation of X reported to that of ``current``)."""
    u = cal.uncertainty
    e = tangent_error(cal.X, truth)
    base = {"linearised": u.linearised_X, "sandwich": u.sandwich_X}.get(u.kind, u.jackknife_X)
    share = u.link_X if u.link_X is not None else np.zeros((6, 6))
    covs = {
        "reported": cal.covariance_X,
        "current": base,
        "linearised + share": u.linearised_X + share,
        "links' covariance": links.covariance_X,
    }
    out: dict[str, Any] = {
        k: bool(float(e @ np.linalg.pinv(c) @ e) <= CHI2_6_95) for k, c in covs.items()
    }
    out["widened"] = float(np.sqrt(np.trace(cal.covariance_X[3:, 3:]) / np.trace(base[3:, 3:])))
    return out


def choice_figures(cal: Any) -> tuple[float, float]:
    """The held-out difference of the link model against the poses (sum over the poses of the
    whitened squared errors) and its standard error, from the record of a joints result."""
    links = next(c for c in cal.robot_model.candidates if c["name"] == "links")
    return float(links["difference"]), float(links["standard_error"])


#: The metrics of the held-out errors compared: the poses fit's camera residual levels (what
#: the choice uses since "Ten poses, the metric") and ``auto``'s camera levels (before).
METRICS = ("poses fit's levels", "auto's camera levels")


def held_out_figures(cal: Any, d: Any, chain: Any, exact: int) -> dict[str, Any]:
    """The choice of the joints run made again from ``auto``'s result ``cal`` (its inliers, X,
    Y and camera levels: what ``with_robot_model`` does), and the held-out difference of the
    link model against the poses and its standard error per source (``one-step``: the
    engine's; with ``exact`` >= 1 ``exact refit``, each model refitted without each pose, its
    levels and prior held; with ``exact`` >= 2 ``exact refit, hyperparameters``, the camera
    levels and the prior's sizes re-estimated in each refit) and metric (:data:`METRICS`); the
    per-pose relative discrepancies of the exact refits against the one-step figures."""
    inl, m = cal.inliers, cal.noise.model
    levels = (m.camera_rotation, m.camera_translation)
    q, C = d.joint_readings[inl], cal.T_cam_target[inl]
    choice = kinematics.choose_robot_model(chain, q, C, cal.setup, cal.X, cal.Y, levels)
    assert choice.metric is not None
    rows = {"one-step": {k: f.held_out_rows for k, f in choice.fits.items()}}
    for name, hyper in (("exact refit", False), ("exact refit, hyperparameters", True))[:exact]:
        rows[name] = {
            k: kinematics.refit_held_out(
                chain, q, C, cal.setup, f, choice.metric, hyperparameters=hyper
            )
            for k, f in choice.fits.items()
        }
    scale = {METRICS[0]: np.ones(6), METRICS[1]: np.repeat(np.divide(choice.metric, levels), 3)}
    out: dict[str, Any] = {"rules": {}, "discrepancy": {}}
    for source, by_model in rows.items():
        for metric, w in scale.items():
            e = {k: np.sum((r * w) ** 2, axis=1) for k, r in by_model.items()}
            diff = e["links"] - e["poses"]
            se = float(np.sqrt(len(diff) * np.var(diff, ddof=1)))
            out["rules"][source, metric] = (float(np.sum(diff)), se)
        if source != "one-step":
            out["discrepancy"][source] = {
                k: np.abs(np.sum(r**2, axis=1) / np.sum(rows["one-step"][k] ** 2, axis=1) - 1)
                for k, r in by_model.items()
            }
    return out


def run_set(task: tuple[str, str, int, str, int, int]) -> dict[str, Any]:
    """One set: the errors of every method against both truths, ours' coverage and choice."""
    arm, setup, n, level_name, seed, exact = task
    d = simulate_set(arm, setup, n, level_name, seed, 7)  # other sets than real_arms.py's
    truths = {"physical": d.X, "effective": d.effective_X}
    chain = ARMS[arm].chain()
    estimates: dict[str, np.ndarray] = {}
    out: dict[str, Any] = {"inside": {}, "chosen": None, "seconds": np.nan}
    for name, options in (
        ("auto", {}),
        ("joints", {"joints": d.joint_readings, "kinematics": chain}),
        ("links", {"joints": d.joint_readings, "kinematics": chain, "robot_model": "links"}),
    ):
        start = time.perf_counter()
        try:
            cal = handeye.calibrate(d.T_base_gripper, d.T_cam_target, setup=setup, **options)
        except handeye.HandEyeError:
            estimates[name] = np.full((4, 4), np.nan)
            continue
        if name == "auto":
            out["held_out"] = held_out_figures(cal, d, chain, exact)
        if name == "joints":
            out["seconds"] = time.perf_counter() - start
            out["chosen"] = cal.robot_model.chosen if cal.robot_model else None
            joints_cal = cal
        estimates[name] = cal.X
        e = tangent_error(cal.X, d.effective_X)
        out["inside"][name] = float(e @ np.linalg.pinv(cal.covariance_X) @ e) <= CHI2_6_95
        if name == "links" and cal.uncertainty is not None:  # the floored jackknife: before
            jack = cal.uncertainty.jackknife_X
            out["links_jackknife"] = float(e @ np.linalg.pinv(jack) @ e) <= CHI2_6_95
            out["record"] = choice_figures(cal)
        if name == "links" and "joints" in estimates and np.all(np.isfinite(estimates["joints"])):
            out["variants"] = interval_variants(joints_cal, cal, d.effective_X)
    for name, X in opencv_all(d.T_base_gripper, d.T_cam_target, setup).items():
        estimates[f"OpenCV {name}"] = X
    out["errors"] = {
        truth: {name: x_errors(X, T) for name, X in estimates.items()}
        for truth, T in truths.items()
    }
    return out


def table(cells: list[tuple[tuple[str, str, int], list[dict[str, Any]]]], level: str) -> None:
    """The summary: per configuration and truth, ours against the best OpenCV method."""
    print(f"\n### {level}: X error, median over the sets (rotation deg / translation mm)\n")
    print(
        "| arm | setup | poses | truth | auto | joints (chosen) | links | best OpenCV rot | "
        "best OpenCV trans | joints / best: rot | joints / best: trans | targets | "
        "95% ellipsoid holds X_eff: auto / joints / links | models chosen | s per calibration |"
    )
    print("|---|---|---:|---|---:|---:|---:|---:|---:|---:|---:|---|---|---|---:|")
    for (arm, setup, n), results in cells:
        for truth in TRUTHS:
            med = {
                name: np.nanmedian([r["errors"][truth][name] for r in results], axis=0)
                for name in results[0]["errors"][truth]
            }
            cv = [name for name in med if name.startswith("OpenCV")]
            best_r = min(cv, key=lambda m: med[m][0])
            best_t = min(cv, key=lambda m: med[m][1])
            rr, rt = med["joints"][0] / med[best_r][0], med["joints"][1] / med[best_t][1]
            met = (
                f"t {'met' if rt <= TARGET_TRANSLATION else 'missed'}, "
                f"r {'met' if rr <= TARGET_ROTATION else 'missed'}"
            )
            cover = " / ".join(
                f"{100 * np.mean([r['inside'].get(o, False) for r in results]):.1f}" for o in OURS
            )
            chosen = Counter(r["chosen"] for r in results)
            models = ", ".join(f"{k}: {v}" for k, v in sorted(chosen.items(), key=str))
            seconds = np.nanmedian([r["seconds"] for r in results])
            fmt = "{:.4f} / {:.3f}"
            print(
                f"| {arm} | {setup} | {n} | {truth} | {fmt.format(*med['auto'])} | "
                f"{fmt.format(*med['joints'])} | {fmt.format(*med['links'])} | "
                f"{med[best_r][0]:.4f} ({best_r[7:]}) | {med[best_t][1]:.3f} ({best_t[7:]}) | "
                f"{rr:.2f} | {rt:.2f} | {met} | "
                f"{cover if truth == 'effective' else '-'} | "
                f"{models if truth == 'effective' else '-'} | "
                f"{seconds:.2f} |"
            )
    lo, hi = COVERAGE
    print(f"\nCoverage target {100 * lo:.0f}-{100 * hi:.0f}% (of the effective truth).")
    intervals(cells)


def intervals(cells: list[tuple[tuple[str, str, int], list[dict[str, Any]]]]) -> None:
    """The coverage of ``X_eff`` by each interval of the joints result (:data:`INTERVALS`), over
    all sets and over the sets where the poses as reported were chosen."""
    print("\n### The interval of the joints result: 95% ellipsoid holds X_eff (%)\n")
    head = " | ".join(INTERVALS)
    print(
        f"| arm | setup | poses | poses chosen | all sets: {head} | poses chosen: {head} | "
        "translation 1-sigma widened by the share, poses chosen (median) | "
        "links: floored jackknife (before) |"
    )
    print("|---|---|---:|---:|" + "---:|" * (2 * len(INTERVALS) + 2))
    for (arm, setup, n), results in cells:
        rows = [r for r in results if "variants" in r]
        chosen = [r for r in rows if r["chosen"] == "poses"]

        def share(subset: list[dict[str, Any]]) -> str:
            if not subset:
                return " | ".join("-" for _ in INTERVALS)
            return " | ".join(
                f"{100 * np.mean([r['variants'][k] for r in subset]):.1f}" for k in INTERVALS
            )

        widened = np.median([r["variants"]["widened"] for r in chosen]) if chosen else np.nan
        before = 100 * np.mean([r.get("links_jackknife", False) for r in results])
        print(
            f"| {arm} | {setup} | {n} | {len(chosen)} | {share(rows)} | {share(chosen)} | "
            f"{widened:.2f}x | {before:.1f} |"
        )
    rules(cells)


def rules(cells: list[tuple[tuple[str, str, int], list[dict[str, Any]]]]) -> None:
    """What the choice rules give, from the held-out figures of each source and metric
    (:func:`held_out_figures`): the one-standard-error rule (the link model when it predicts
    the held-out poses better by more than the standard error of the difference: what
    ``robot_model="auto"`` does, with the one-step figures in the poses fit's levels) and the
    plain held-out rule (the link model when it predicts them better at all): the share of sets
    where each takes the link model, and the median X translation error against ``X_eff`` of
    the X each gives (``links``' X or ``auto``'s, which is the X of the poses as reported)."""
    print("\n### The choice rules: link model taken (%) and X translation against X_eff (mm)\n")
    print(
        "| arm | setup | poses | held-out figures | metric | one-SE rule: links | "
        "one-SE rule: X mm | plain held-out: links | plain held-out: X mm | links always: X mm | "
        "poses always: X mm |"
    )
    print("|---|---|---:|---|---|---:|---:|---:|---:|---:|---:|")
    agree = []
    for (arm, setup, n), results in cells:
        rows = [r for r in results if "held_out" in r and "links" in r["errors"]["effective"]]
        if not rows:
            continue
        err = {k: np.array([r["errors"]["effective"][k][1] for r in rows]) for k in OURS}
        for key in rows[0]["held_out"]["rules"]:
            diff = np.array([r["held_out"]["rules"][key] for r in rows])
            cells_out = []
            for take in (diff[:, 0] < -diff[:, 1], diff[:, 0] < 0):
                picked = np.where(take, err["links"], err["auto"])
                cells_out.append(f"{100 * np.mean(take):.0f} | {np.nanmedian(picked):.3f}")
            print(
                f"| {arm} | {setup} | {n} | {key[0]} | {key[1]} | {' | '.join(cells_out)} | "
                f"{np.nanmedian(err['links']):.3f} | {np.nanmedian(err['auto']):.3f} |"
            )
        diff = np.array([r["held_out"]["rules"]["one-step", METRICS[0]] for r in rows])
        same = (diff[:, 0] < -diff[:, 1]) == np.array([r["chosen"] == "links" for r in rows])
        agree.append(f"{arm} {setup} {n}: {int(np.sum(same))} of {len(rows)}")
    print(
        f"\nThe joints run's choice is the one-step one-SE rule in the poses fit's levels in: "
        f"{'; '.join(agree)}."
    )
    discrepancies(cells)


def discrepancies(cells: list[tuple[tuple[str, str, int], list[dict[str, Any]]]]) -> None:
    """The exact refits' held-out squared errors against the one-step ones: the relative
    difference per pose, ``|e_exact / e_one-step - 1|``, median and 90th percentile over the
    poses of all sets, per model (with ``--exact``)."""
    sources = [s for s in cells[0][1][0].get("held_out", {}).get("discrepancy", {})]
    if not sources:
        return
    print(
        "\n### Exact refit against the one-step held-out errors: |relative difference| per pose\n"
    )
    print(
        "| arm | setup | poses | exact refit | poses: median | poses: 90% | links: median | "
        "links: 90% |"
    )
    print("|---|---|---:|---|---:|---:|---:|---:|")
    for (arm, setup, n), results in cells:
        for source in sources:
            cols = []
            for model in ("poses", "links"):
                rel = np.concatenate(
                    [
                        r["held_out"]["discrepancy"][source][model]
                        for r in results
                        if "held_out" in r
                    ]
                )
                cols.append(f"{np.median(rel):.2e} | {np.percentile(rel, 90):.2e}")
            print(f"| {arm} | {setup} | {n} | {source} | {' | '.join(cols)} |")


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--sets", type=int, default=200)
    p.add_argument("--poses", type=int, nargs="+", default=[10, 20, 40])
    p.add_argument("--arms", nargs="+", default=list(ARMS), choices=list(ARMS))
    p.add_argument("--setups", nargs="+", default=list(SETUPS), choices=list(SETUPS))
    p.add_argument("--levels", default="realistic", choices=list(LEVELS))
    p.add_argument("--processes", type=int, default=2)
    p.add_argument("--smoke", action="store_true", help="one set of one arm, both setups")
    p.add_argument(
        "--exact",
        type=int,
        default=0,
        choices=(0, 1, 2),
        help="the exact refit held-out figures beside the one-step ones: 1 with the levels and "
        "prior held, 2 also with them re-estimated in each refit (slow: about 1 s a set at 10 "
        "poses, 4 s at 20)",
    )
    args = p.parse_args()
    if args.smoke:
        args.sets, args.poses, args.arms, args.setups = 1, [10], args.arms[:1], SETUPS
    configs = [(a, s, n) for a in args.arms for s in args.setups for n in args.poses]
    tasks = [
        (a, s, n, args.levels, seed, args.exact) for a, s, n in configs for seed in range(args.sets)
    ]
    start = time.perf_counter()
    if args.processes > 1:
        with ProcessPoolExecutor(args.processes) as pool:
            results = list(pool.map(run_set, tasks, chunksize=4))
    else:
        results = [run_set(t) for t in tasks]
    cells = [(c, results[i * args.sets : (i + 1) * args.sets]) for i, c in enumerate(configs)]
    print(
        f"# The robot's link model on simulated real arms ({args.levels}: "
        f"{LEVELS[args.levels].describe()}), {args.sets} sets per configuration"
    )
    table(cells, args.levels)
    print(f"\n{len(tasks)} sets in {time.perf_counter() - start:.0f} s", file=sys.stderr)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
