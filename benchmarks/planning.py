"""``handeye.plan`` on simulated real arms: 10 planned poses against 30 random ones from the same
workspace, the predicted 1-sigma of X against the one measured by Monte Carlo, and the planner's
time.

A rig: a simulated arm (``handeye.sim.simulate_arm``: UR5e, Panda, iiwa 14 in turn, realistic
systematic errors: joint offsets 0.03 deg, links 0.5 mm, twists 0.01 deg, readings 0.01 deg;
camera 0.05 deg / 0.5 mm; setups alternate) and its first 5 poses, the poses "recorded so far".
Those are calibrated with ``auto`` and given to the planner (D-optimal, greedy, 2000 candidate
views at 0.3-0.8 m and 10-40 deg from the target's normal, the default workspace box around the
5 poses, and a feasibility filter: the arm's inverse kinematics on its nominal model). The
random design draws 30 of the same feasible candidates.

Monte Carlo: each design's joint angles are fixed (the inverse kinematics of its poses); each
draw measures every pose again (fresh joint reading and camera noise; the rig's kinematic
errors stay, as on one real arm) and calibrates the 5 + 10 (planned) or 5 + 30 (random) poses
with ``auto``. The measured 1-sigma of X is the RMS error against the truth over the draws
(rotation and translation, the norm over the three axes: sqrt of the trace), bias included;
the predicted one is the planner's, from the information at the 5-pose estimate with its
estimated noise levels. Both tables are printed twice: against the physical truth ``X`` and
against the EFFECTIVE truth ``X_eff = R X`` (``ArmData.effective_X``: the part ``R`` of the arm's
error that is a constant transform in the flange frame, absorbed by X whatever the method); the
prediction is of the effective X by construction, the model cannot see ``R``.

``--model links``: the same rigs with the joint readings everywhere: the 5 recorded poses
calibrated with them (``robot_model="auto"``), the planner on the link model (``kinematics=``,
``joints=``, ``inverse=``: the information of X, Y and the inner link errors, marginalised),
and every Monte Carlo draw calibrated with its readings by ``robot_model="auto"`` and
``"links"``; the measured 1-sigma against the effective truth, for both.

``--bound``: instead of the Monte Carlo, per rig and for both models, a lower bound on the
predicted trace of X's covariance (rotation, translation) over every design of 10 of the
planner's candidates (``handeye.planning.relaxation_bound``, the convex relaxation of
A-optimal design), against the predicted trace of 30 random candidates and of the greedy
design.

Run: ``PYTHONPATH=src python benchmarks/planning.py [--rigs N] [--draws K] [--processes P]
[--model poses|links] [--bound] [--smoke]``.
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent))
import handeye  # noqa: E402
from accuracy import run_trials  # noqa: E402
from handeye.errors import HandEyeError  # noqa: E402
from handeye.geometry import rotvec_from_matrix, transform_inverse  # noqa: E402
from handeye.planning import (  # noqa: E402
    CRITERIA,
    ViewConstraints,
    _candidates,
    _Solved,
    design_model,
    relaxation_bound,
)
from handeye.sim import add_noise  # noqa: E402
from handeye.sim.arms import ARMS, ArmErrors, inverse, sag, simulate_arm  # noqa: E402

N0, N_PLANNED, N_RANDOM = 5, 10, 30
CONSTRAINTS = ViewConstraints(distance_m=(0.3, 0.8), tilt_deg=(10.0, 40.0))
CAMERA_DEG, CAMERA_MM = 0.05, 0.5
ERRORS = {
    "realistic": ArmErrors.realistic(),
    "readings only": ArmErrors(reading_deg=0.01),
}


def measure(
    data, arm, q: np.ndarray, gen: np.random.Generator, readings_too: bool = False
) -> tuple[np.ndarray, ...]:
    """The reported robot poses and measured camera poses at joints ``q`` (one draw), and the
    joint readings with ``readings_too``."""
    kin = data.kinematic_error
    G = sag(kin.apply(arm).forward(q), kin.compliance_rad_per_m)
    readings = q + np.radians(data.errors.reading_deg) * gen.standard_normal(q.shape)
    if data.setup == "eye-in-hand":
        C = transform_inverse(data.X) @ transform_inverse(G) @ data.Y
    else:
        C = transform_inverse(data.Y) @ G @ data.X
    out = (arm.forward(readings), add_noise(C, np.radians(CAMERA_DEG), CAMERA_MM / 1e3, gen))
    return (*out, readings) if readings_too else out


def x_error(cal, X: np.ndarray) -> np.ndarray:
    """(6,) the error of X in the covariance's tangent convention (radians, metres)."""
    return np.r_[rotvec_from_matrix(X[:3, :3] @ cal.X[:3, :3].T), X[:3, 3] - cal.X[:3, 3]]


def monte_carlo(data, arm, q: np.ndarray, draws: int, seed: int) -> np.ndarray:
    """(draws, 2, 6) errors of X calibrated from the poses at joints ``q``: against the physical
    truth ``data.X`` and against the effective truth ``data.effective_X`` (``R X``, the flange
    part of the arm's error absorbed)."""
    gen = np.random.default_rng(seed)
    errors = []
    for _ in range(draws):
        G, C = measure(data, arm, q, gen)
        try:
            cal = handeye.calibrate(G, C, setup=data.setup)
        except HandEyeError:
            continue
        errors.append([x_error(cal, data.X), x_error(cal, data.effective_X)])
    return np.array(errors)


def trial(task: tuple) -> dict | None:
    seed, draws, errors, criterion, exchange, edges = task
    arm = ARMS[list(ARMS)[seed % len(ARMS)]]
    setup = "eye-in-hand" if seed % 2 == 0 else "eye-to-hand"
    data = simulate_arm(
        arm,
        N0,
        setup=setup,
        errors=ERRORS[errors],
        camera_rotation_deg=CAMERA_DEG,
        camera_translation_mm=CAMERA_MM,
        rng=seed,
    )
    try:
        cal0 = handeye.calibrate(data.T_base_gripper, data.T_cam_target, setup=setup)
    except HandEyeError:
        return None
    gen = np.random.default_rng(seed)

    def feasible(G: np.ndarray) -> np.ndarray:
        return inverse(arm, G, rng=gen)[1]

    start, cpu = time.perf_counter(), time.process_time()
    try:
        p = handeye.plan(
            calibration=cal0,
            n_poses=N_PLANNED,
            constraints=CONSTRAINTS,
            feasible=feasible,
            criterion=criterion,
            exchange=exchange,
            edges=edges,
            rng=seed,
        )
    except HandEyeError:
        return None
    seconds, cpu = time.perf_counter() - start, time.process_time() - cpu
    start, cpu_no_ik = time.perf_counter(), time.process_time()
    handeye.plan(calibration=cal0, n_poses=N_PLANNED, constraints=CONSTRAINTS, rng=seed,
                 criterion=criterion, exchange=exchange, edges=edges)  # fmt: skip
    seconds_no_ik, cpu_no_ik = time.perf_counter() - start, time.process_time() - cpu_no_ik
    # the random designs have their own generator: the same for every criterion (paired)
    other = np.random.default_rng(50_000 + seed)

    def feasible_random(G: np.ndarray) -> np.ndarray:
        return inverse(arm, G, rng=other)[1]

    G_pool, _ = _candidates(2000, np.random.default_rng(seed + 1), CONSTRAINTS, cal0.X, cal0.Y,
                            setup, cal0.T_base_gripper, feasible_random)  # fmt: skip
    if len(G_pool) < N_RANDOM:
        return None
    G_random = G_pool[other.choice(len(G_pool), N_RANDOM, replace=False)]
    q_plan, ok_plan = inverse(arm, p.T_base_gripper, rng=gen)
    q_rand, ok_rand = inverse(arm, G_random, rng=other)
    q_rand = q_rand[ok_rand]
    q_plan = np.vstack([data.joints, q_plan[ok_plan]])
    q_rand10 = np.vstack([data.joints, q_rand[:N_PLANNED]])
    q_rand = np.vstack([data.joints, q_rand])
    e_plan = monte_carlo(data, arm, q_plan, draws, 100_000 + seed)
    e_rand = monte_carlo(data, arm, q_rand, draws, 200_000 + seed)
    e_rand10 = monte_carlo(data, arm, q_rand10, draws, 300_000 + seed)
    if min(len(e_plan), len(e_rand), len(e_rand10)) < 2:
        return None

    def rms(e: np.ndarray, part: slice) -> float:
        return float(np.sqrt(np.mean(np.sum(e[:, 0, part] ** 2, axis=1))))

    def rms_eff(e: np.ndarray, part: slice) -> float:
        return float(np.sqrt(np.mean(np.sum(e[:, 1, part] ** 2, axis=1))))

    return {
        "seed": seed,
        "arm": arm.name,
        "setup": setup,
        "seconds": seconds,
        "seconds_no_ik": seconds_no_ik,
        "cpu": cpu,
        "cpu_no_ik": cpu_no_ik,
        "planned_rot_deg": np.degrees(rms(e_plan, slice(0, 3))),
        "planned_trans_mm": 1e3 * rms(e_plan, slice(3, 6)),
        "random_rot_deg": np.degrees(rms(e_rand, slice(0, 3))),
        "random_trans_mm": 1e3 * rms(e_rand, slice(3, 6)),
        "random10_rot_deg": np.degrees(rms(e_rand10, slice(0, 3))),
        "random10_trans_mm": 1e3 * rms(e_rand10, slice(3, 6)),
        "planned_eff_rot_deg": np.degrees(rms_eff(e_plan, slice(0, 3))),
        "planned_eff_trans_mm": 1e3 * rms_eff(e_plan, slice(3, 6)),
        "random_eff_rot_deg": np.degrees(rms_eff(e_rand, slice(0, 3))),
        "random_eff_trans_mm": 1e3 * rms_eff(e_rand, slice(3, 6)),
        "random10_eff_rot_deg": np.degrees(rms_eff(e_rand10, slice(0, 3))),
        "random10_eff_trans_mm": 1e3 * rms_eff(e_rand10, slice(3, 6)),
        "predicted_rot_deg": float(np.linalg.norm(p.sigma_rotation_deg[-1])),
        "predicted_trans_mm": float(np.linalg.norm(p.sigma_translation_mm[-1])),
        "reached": int(ok_plan.sum()),
        "adequacy": cal0.uncertainty.statistic,  # the 5 poses' tr(S C_jack) / p
        "jackknife": bool(cal0.uncertainty.kind == "jackknife"),
    }


# --------------------------------------------------------------------------------------------
# --model links: the recorded poses, the planner and the Monte Carlo with the joints


ESTIMATORS = ("auto", "links")  # calibrate(..., joints=, robot_model=...)


def monte_carlo_links(data, arm, q: np.ndarray, draws: int, seed: int) -> dict[str, np.ndarray]:
    """Per estimator (``robot_model="auto"`` and ``"links"``), (draws, 6) errors of X against
    the effective truth, calibrated from the poses at joints ``q`` WITH their readings; and the
    share of the draws where ``auto`` chose the link model."""
    gen, chain = np.random.default_rng(seed), arm.chain()
    out: dict[str, list] = {name: [] for name in ESTIMATORS}
    chose = []
    for _ in range(draws):
        G, C, readings = measure(data, arm, q, gen, readings_too=True)
        try:
            cal = handeye.calibrate(G, C, setup=data.setup, joints=readings, kinematics=chain)
            chose.append(cal.robot_model.chosen == "links")
            links = cal if chose[-1] else handeye.calibrate(
                G, C, setup=data.setup, joints=readings, kinematics=chain, robot_model="links"
            )  # fmt: skip
        except HandEyeError:
            continue
        out["auto"].append(x_error(cal, data.effective_X))
        out["links"].append(x_error(links, data.effective_X))
    result = {name: np.array(e) for name, e in out.items()}
    result["chose_links"] = np.array([np.mean(chose) if chose else np.nan])
    return result


def rig(seed: int, errors: str):
    """The rig of ``seed``: its arm, setup and simulated data (5 recorded poses)."""
    arm = ARMS[list(ARMS)[seed % len(ARMS)]]
    setup = "eye-in-hand" if seed % 2 == 0 else "eye-to-hand"
    data = simulate_arm(arm, N0, setup=setup, errors=ERRORS[errors],
                        camera_rotation_deg=CAMERA_DEG, camera_translation_mm=CAMERA_MM,
                        rng=seed)  # fmt: skip
    return arm, setup, data


def random_pool(arm, seed: int, cal, design=None):
    """The random designs' candidates (their own generator, as in the pose model's run): the
    feasible poses of 2000 views, their joints, and the generator that draws from them."""
    other = np.random.default_rng(50_000 + seed)
    solved = _Solved(lambda G: inverse(arm, G, rng=other), arm.dof)
    G_pool, C_pool = _candidates(2000, np.random.default_rng(seed + 1), CONSTRAINTS, cal.X, cal.Y,
                                 cal.setup, cal.T_base_gripper, solved)  # fmt: skip
    return G_pool, C_pool, solved.joints, other


def trial_links(task: tuple) -> dict | None:
    seed, draws, errors, criterion, exchange, edges = task
    arm, setup, data = rig(seed, errors)
    chain = arm.chain()
    try:
        cal0 = handeye.calibrate(data.T_base_gripper, data.T_cam_target, setup=setup,
                                 joints=data.joint_readings, kinematics=chain)  # fmt: skip
    except HandEyeError:
        return None
    gen = np.random.default_rng(seed)
    start, cpu = time.perf_counter(), time.process_time()
    try:
        p = handeye.plan(calibration=cal0, kinematics=chain, joints=data.joint_readings,
                         inverse=lambda G: inverse(arm, G, rng=gen), n_poses=N_PLANNED,
                         constraints=CONSTRAINTS, criterion=criterion, exchange=exchange,
                         edges=edges, rng=seed)  # fmt: skip
    except HandEyeError:
        return None
    seconds, cpu = time.perf_counter() - start, time.process_time() - cpu
    G_pool, _, q_pool, other = random_pool(arm, seed, cal0)
    if len(G_pool) < N_RANDOM:
        return None
    q_rand = q_pool[other.choice(len(G_pool), N_RANDOM, replace=False)]
    e_plan = monte_carlo_links(data, arm, np.vstack([data.joints, p.joints]), draws, 100_000 + seed)
    e_rand = monte_carlo_links(data, arm, np.vstack([data.joints, q_rand]), draws, 200_000 + seed)
    if min(len(e_plan["links"]), len(e_rand["links"])) < 2:
        return None

    def rms(e: np.ndarray, part: slice) -> float:
        return float(np.sqrt(np.mean(np.sum(e[:, part] ** 2, axis=1))))

    row = {"seed": seed, "arm": arm.name, "setup": setup, "seconds": seconds, "cpu": cpu,
           "predicted_rot_deg": float(np.linalg.norm(p.sigma_rotation_deg[-1])),
           "predicted_trans_mm": float(np.linalg.norm(p.sigma_translation_mm[-1])),
           "recorded_chose_links": cal0.robot_model.chosen == "links",
           "chose_links_planned": float(e_plan["chose_links"][0]),
           "chose_links_random": float(e_rand["chose_links"][0])}  # fmt: skip
    for name in ESTIMATORS:
        for design, e in (("planned", e_plan[name]), ("random", e_rand[name])):
            row[f"{design}_{name}_rot_deg"] = np.degrees(rms(e, slice(0, 3)))
            row[f"{design}_{name}_trans_mm"] = 1e3 * rms(e, slice(3, 6))
    return row


def report_links(rows: list[dict], asked: int, draws: int) -> None:
    def col(key: str) -> np.ndarray:
        return np.array([r[key] for r in rows])

    print(f"\n{len(rows)} of {asked} rigs ({draws} Monte Carlo draws per design), "
          f"5 recorded poses + {N_PLANNED} planned or + {N_RANDOM} random, every calibration "
          "with the joint readings; errors against the effective truth X_eff.\n")  # fmt: skip
    print("| 1-sigma of X_eff (RMS error, MC) | estimator | median, 5 + 10 planned | median, "
          "5 + 30 random | planned / random 30, median over rigs | rigs where planned <= "
          "random 30 |")  # fmt: skip
    print("|---|---|---|---|---|---|")
    for part, unit in (("rot", "deg"), ("trans", "mm")):
        for name in ESTIMATORS:
            a, b = col(f"planned_{name}_{part}_{unit}"), col(f"random_{name}_{part}_{unit}")
            print(f"| {'rotation' if part == 'rot' else 'translation'} ({unit}) | `{name}` | "
                  f"{np.median(a):.4f} | {np.median(b):.4f} | {np.median(a / b):.3f} | "
                  f"{np.mean(a <= b):.0%} |")  # fmt: skip
    print(
        "\n| predicted (link model) / measured 1-sigma of X_eff (5 + 10 planned) | estimator | "
        "median over rigs | pooled (RMS predicted / RMS measured) | rigs within 20% |"
    )
    print("|---|---|---|---|---|")
    for part, unit in (("rot", "deg"), ("trans", "mm")):
        for name in ESTIMATORS:
            p, m = col(f"predicted_{part}_{unit}"), col(f"planned_{name}_{part}_{unit}")
            r = p / m
            pooled = np.sqrt(np.mean(p**2)) / np.sqrt(np.mean(m**2))
            within = np.mean(np.abs(r - 1) <= 0.2)
            print(f"| {'rotation' if part == 'rot' else 'translation'} | `{name}` | "
                  f"{np.median(r):.3f} | {pooled:.3f} | {within:.0%} |")  # fmt: skip
    s, c = col("seconds"), col("cpu")
    print(f"\nThe link model chosen by `auto`: on the 5 recorded poses in "
          f"{np.mean(col('recorded_chose_links')):.0%} of the rigs; on 5 + 10 planned in "
          f"{np.nanmean(col('chose_links_planned')):.0%} of the draws, on 5 + 30 random in "
          f"{np.nanmean(col('chose_links_random')):.0%}.")  # fmt: skip
    print(f"Planner time for 10 poses (2000 candidates, the link model, the inverse kinematics "
          f"included), CPU: median {np.median(c):.3f} s, max {np.max(c):.3f} s (wall "
          f"{np.median(s):.2f} / {np.max(s):.2f} s).")  # fmt: skip


# --------------------------------------------------------------------------------------------
# --bound: the best any 10 poses of the candidates can do, in the model


PARTS = (("rotation", slice(0, 3)), ("translation", slice(3, 6)))


def trial_bound(task: tuple) -> dict | None:
    seed, _, errors, criterion, exchange, edges = task
    arm, setup, data = rig(seed, errors)
    chain = arm.chain()
    try:
        cal_poses = handeye.calibrate(data.T_base_gripper, data.T_cam_target, setup=setup)
        cal_joints = handeye.calibrate(data.T_base_gripper, data.T_cam_target, setup=setup,
                                       joints=data.joint_readings, kinematics=chain)  # fmt: skip
    except HandEyeError:
        return None
    row: dict = {"seed": seed, "arm": arm.name, "setup": setup}
    for model, cal in (("poses", cal_poses), ("links", cal_joints)):
        links = model == "links"
        design = design_model(calibration=cal, kinematics=chain if links else None,
                              joints=data.joint_readings if links else None)  # fmt: skip
        G_pool, C_pool, q_pool, other = random_pool(arm, seed, cal)
        if len(G_pool) < N_RANDOM:
            return None
        F_pool = design.factors(G_pool, C_pool, q_pool)
        # the planner's own candidates (its generators, as plan() draws and solves them)
        ik = np.random.default_rng(seed)
        solved = _Solved(lambda G, ik=ik: inverse(arm, G, rng=ik), arm.dof)
        G_c, C_c = _candidates(2000, np.random.default_rng(seed), CONSTRAINTS, design.X,
                               design.Y, design.setup, design.recorded, solved)  # fmt: skip
        F = design.factors(G_c, C_c, solved.joints)
        gen = np.random.default_rng(seed)
        p = handeye.plan(calibration=cal, kinematics=chain if links else None,
                         joints=data.joint_readings if links else None,
                         inverse=lambda G, gen=gen: inverse(arm, G, rng=gen), n_poses=N_PLANNED,
                         constraints=CONSTRAINTS, criterion=criterion, exchange=exchange,
                         edges=edges, rng=seed)  # fmt: skip
        Fp = design.factors(p.T_base_gripper, p.T_cam_target, p.joints)
        idx = other.choice(len(G_pool), N_RANDOM, replace=False)
        M_rand = design.M0 + np.einsum("mpk,mqk->pq", F_pool[idx], F_pool[idx])
        M_plan = design.M0 + np.einsum("mpk,mqk->pq", Fp, Fp)
        for name, part in PARTS:
            bound, value, _ = relaxation_bound(design.M0, F, N_PLANNED, part)
            row[f"{model}_{name}_bound"] = bound
            row[f"{model}_{name}_relaxed"] = value
            row[f"{model}_{name}_random30"] = float(np.sum(design.sigmas(M_rand)[part] ** 2))
            row[f"{model}_{name}_planned"] = float(np.sum(design.sigmas(M_plan)[part] ** 2))
    return row


def report_bound(rows: list[dict], asked: int, criterion: str = "D") -> None:
    def col(key: str) -> np.ndarray:
        return np.array([r[key] for r in rows])

    print(f"\n{len(rows)} of {asked} rigs: the predicted trace of X's covariance (rotation, "
          "translation) after 5 recorded + 10 poses: the lower bound over every design of 10 of "
          "the planner's candidates (the convex relaxation, certified by the Frank-Wolfe gap), "
          f"the planner's greedy design ({criterion}) on them, against 5 + 30 random candidates "
          "(the random designs' own draw of 2000 views); the square roots (1-sigma as the norm "
          "over the axes) in the medians.\n")  # fmt: skip
    print(
        "| model | part | median sqrt(bound) | median sqrt(relaxed optimum) | median sqrt(greedy "
        f"{criterion}, 10) | median sqrt(random 30) | bound / random 30, median | rigs where "
        "even the bound is above random 30 | greedy / bound, median | rigs where greedy < bound |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|")
    for model in ("poses", "links"):
        for name, _ in PARTS:
            b, v = col(f"{model}_{name}_bound"), col(f"{model}_{name}_relaxed")
            r, g = col(f"{model}_{name}_random30"), col(f"{model}_{name}_planned")
            unit, scale = ("deg", np.degrees(1.0)) if name == "rotation" else ("mm", 1e3)
            print(f"| {model} | {name} ({unit}) | {scale * np.median(np.sqrt(b)):.4f} | "
                  f"{scale * np.median(np.sqrt(v)):.4f} | {scale * np.median(np.sqrt(g)):.4f} | "
                  f"{scale * np.median(np.sqrt(r)):.4f} | {np.median(b / r):.3f} | "
                  f"{np.mean(b > r):.0%} | {np.median(g / b):.3f} | "
                  f"{np.mean(g < b * (1 - 1e-9)):.0%} |")  # fmt: skip


def sigma_tables(rows: list[dict], truth: str) -> None:
    """The measured 1-sigma of the designs and the predicted / measured table, against the
    physical truth (``truth=""``) or the effective one (``"eff_"``)."""

    def col(key: str) -> np.ndarray:
        return np.array([r[key] for r in rows])

    print("| 1-sigma of X (RMS error, MC) | median, 5 + 10 planned | median, 5 + 30 random | "
          "planned / random 30, median over rigs | rigs where planned <= random 30 | "
          "median, 5 + 10 random | planned / random 10, median |")  # fmt: skip
    print("|---|---|---|---|---|---|---|")
    for part, unit in (("rot", "deg"), ("trans", "mm")):
        a, b = col(f"planned_{truth}{part}_{unit}"), col(f"random_{truth}{part}_{unit}")
        c = col(f"random10_{truth}{part}_{unit}")
        print(f"| {'rotation' if part == 'rot' else 'translation'} ({unit}) | {np.median(a):.4f} "
              f"| {np.median(b):.4f} | {np.median(a / b):.3f} | {np.mean(a <= b):.0%} | "
              f"{np.median(c):.4f} | {np.median(a / c):.3f} |")  # fmt: skip
    print(
        "\n| predicted / measured 1-sigma of X (5 + 10 planned) | median over rigs | "
        "pooled (RMS predicted / RMS measured) | rigs within 20% |"
    )
    print("|---|---|---|---|")
    for part, unit in (("rot", "deg"), ("trans", "mm")):
        p, m = col(f"predicted_{part}_{unit}"), col(f"planned_{truth}{part}_{unit}")
        r = p / m
        pooled = np.sqrt(np.mean(p**2)) / np.sqrt(np.mean(m**2))
        print(
            f"| {'rotation' if part == 'rot' else 'translation'} | {np.median(r):.3f} | "
            f"{pooled:.3f} | {np.mean(np.abs(r - 1) <= 0.2):.0%} |"
        )


def report(rows: list[dict], asked: int, draws: int) -> None:
    def col(key: str) -> np.ndarray:
        return np.array([r[key] for r in rows])

    print(f"\n{len(rows)} of {asked} rigs ({draws} Monte Carlo draws per design), "
          f"5 recorded poses + {N_PLANNED} planned or + {N_RANDOM} random.\n")  # fmt: skip
    sigma_tables(rows, "")
    print(
        "\nAgainst the EFFECTIVE truth X_eff = R X (ArmData.effective_X: the flange part R of "
        "the arm's error absorbed, which no method can tell from X; the planner's prediction is "
        "of this X by construction):\n"
    )
    sigma_tables(rows, "eff_")
    T, jack = col("adequacy"), col("jackknife")
    print(
        "\n| predicted / measured, the prediction inflated by the 5 poses' adequacy statistic T "
        f"(jackknife in {np.mean(jack):.0%} of the rigs) | rotation, median | rotation, "
        "within 20% | translation, median | translation, within 20% |"
    )
    print("|---|---|---|---|---|")
    for label, factor in (
        ("none", np.ones(len(T))),
        ("sqrt(T) where the result is a jackknife", np.where(jack, np.sqrt(T), 1.0)),
        ("sqrt(max(T, 1)) always", np.sqrt(np.maximum(T, 1.0))),
    ):
        cells = []
        for part, unit in (("rot", "deg"), ("trans", "mm")):
            r = factor * col(f"predicted_{part}_{unit}") / col(f"planned_{part}_{unit}")
            cells += [f"{np.median(r):.3f}", f"{np.mean(np.abs(r - 1) <= 0.2):.0%}"]
        print(f"| {label} | " + " | ".join(cells) + " |")
    s, s0, c, c0 = col("seconds"), col("seconds_no_ik"), col("cpu"), col("cpu_no_ik")
    print(f"\nPlanner time for 10 poses (2000 candidates), CPU (wall on a shared machine): "
          f"with the inverse-kinematics filter median {np.median(c):.3f} s, max {np.max(c):.3f} s "
          f"(wall {np.median(s):.2f} / {np.max(s):.2f} s); without it median {np.median(c0):.3f} "
          f"s, max {np.max(c0):.3f} s (wall {np.median(s0):.3f} / {np.max(s0):.3f} s). Planned "
          f"poses the arm reached: {col('reached').sum()} of {N_PLANNED * len(rows)}.")  # fmt: skip
    for arm in ARMS:
        sel = [r for r in rows if r["arm"] == arm]
        if sel:
            ratio = np.median([r["planned_trans_mm"] / r["random_trans_mm"] for r in sel])
            print(f"- {arm}: {len(sel)} rigs, planned/random translation sigma median {ratio:.3f}")


def paired(first: str, second: str) -> None:
    """Two runs' ``--rows`` on the same rigs, rig by rig: the geometric mean of second / first
    of each measured 1-sigma and its standard error (the random designs, drawn the same way
    for every criterion, must come out 1.000), over all rigs and per arm and setup."""
    import json

    a, b = ({r["seed"]: r for r in json.loads(Path(f).read_text())} for f in (first, second))
    seeds = sorted(set(a) & set(b))
    keys = [k for k in a[seeds[0]] if k.startswith(("planned_", "random_"))]
    groups = {"all": seeds}
    for s in seeds:
        groups.setdefault(f"{a[s]['arm']} {a[s]['setup']}", []).append(s)
    print(f"\n{second} / {first}, rig by rig (geometric mean +- its standard error):\n")
    print("| rigs | n | " + " | ".join(keys) + " |")
    print("|---|---|" + "---|" * len(keys))
    for name, ss in groups.items():
        cells = []
        for k in keys:
            r = np.log([b[s][k] / a[s][k] for s in ss])
            g = float(np.exp(r.mean()))
            cells.append(f"{g:.3f} +- {g * r.std(ddof=1) / np.sqrt(len(r)):.3f}")
        print(f"| {name} | {len(ss)} | " + " | ".join(cells) + " |")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--rigs", type=int, default=100)
    parser.add_argument("--draws", type=int, default=10)
    parser.add_argument("--processes", type=int, default=os.cpu_count() or 1)
    parser.add_argument("--errors", choices=tuple(ERRORS), default="realistic")
    parser.add_argument("--criterion", choices=CRITERIA, default="D")
    parser.add_argument("--exchange", action=argparse.BooleanOptionalAction, default=True,
                        help="Fedorov's exchange after the greedy choice (default on)")  # fmt: skip
    parser.add_argument("--edges", type=float, default=0.5,
                        help="fraction of candidates on the constraints' edges (0.5)")  # fmt: skip
    parser.add_argument("--model", choices=("poses", "links"), default="poses",
                        help="links: the 5 recorded poses, the planner and the Monte Carlo with "
                        "the joint readings (the robot's link model)")  # fmt: skip
    parser.add_argument("--bound", action="store_true",
                        help="instead of the Monte Carlo: the lower bound of any 10 poses (the "
                        "convex relaxation of A-optimal design), both models")  # fmt: skip
    parser.add_argument("--rows", metavar="FILE", help="also write each rig's figures (JSON)")
    parser.add_argument("--paired", nargs=2, metavar=("FIRST", "SECOND"),
                        help="instead of a run: two runs' --rows compared rig by rig")  # fmt: skip
    parser.add_argument(
        "--smoke", action="store_true",
        help="2 rigs (1 with --model links or --bound), 2 draws, one process",
    )  # fmt: skip
    args = parser.parse_args()
    if args.paired:
        return paired(*args.paired)
    light = args.bound or args.model == "links"  # the smoke of these modes: one rig
    rigs, draws = ((1 if light else 2), 2) if args.smoke else (args.rigs, args.draws)
    processes = 1 if args.smoke else args.processes
    start = time.perf_counter()
    tasks = [(s, draws, args.errors, args.criterion, args.exchange, args.edges)
             for s in range(rigs)]  # fmt: skip
    fn = trial_bound if args.bound else trial_links if args.model == "links" else trial
    rows = [r for r in run_trials(fn, tasks, processes, "planning") if r is not None]
    print(f"\nArm errors: {args.errors} ({ERRORS[args.errors]}); criterion {args.criterion}, "
          f"exchange {args.exchange}, edges {args.edges}; model {args.model}.")  # fmt: skip
    if args.bound:
        report_bound(rows, rigs, args.criterion)
    elif args.model == "links":
        report_links(rows, rigs, draws)
    else:
        report(rows, rigs, draws)
    if args.rows:
        import json

        Path(args.rows).write_text(json.dumps(rows))
    print(f"\n{time.perf_counter() - start:.0f} s on {processes} processes")


if __name__ == "__main__":
    main()
