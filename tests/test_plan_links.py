"""handeye.plan on the robot's link model (``kinematics=``, ``joints=``, ``inverse=``): the
information against the link fit's own covariance, the plan's joints, the relaxation bound
against every design and the greedy one, and ``handeye plan --joints``."""

from __future__ import annotations

import itertools
import json

import numpy as np
import pytest

import handeye
from handeye import io
from handeye.cli import main
from handeye.estimation.kinematics import fit_links, link_information
from handeye.planning import ViewConstraints, _reduced, design_model, relaxation_bound
from handeye.sim.arms import ARMS, ArmErrors, inverse, simulate_arm

PRIOR = (np.radians(0.03), np.radians(0.01), 3e-4)
CONSTRAINTS = ViewConstraints(distance_m=(0.3, 0.8), tilt_deg=(10.0, 40.0))


def arm_set(n: int, setup: str = "eye-in-hand", seed: int = 0, arm: str = "ur5e"):
    return simulate_arm(
        ARMS[arm], n, setup=setup, errors=ArmErrors.realistic(), camera_rotation_deg=0.05,
        camera_translation_mm=0.5, rng=seed,
    )  # fmt: skip


def covariance(M: np.ndarray) -> np.ndarray:
    return np.linalg.inv(M)[:12, :12]


@pytest.mark.parametrize("setup", ["eye-in-hand", "eye-to-hand"])
def test_the_link_information_is_the_link_fits_covariance(setup):
    """At the fit's own estimate and levels, sum_i F_i F_i^T + P in the gauge's complement is the
    fit's reduced system: its inverse is the covariance the fit reports, to rounding."""
    d = arm_set(25, setup, seed=1)
    chain = ARMS["ur5e"].chain()
    levels = (np.radians(0.05), 5e-4)
    fit = fit_links(chain, d.joint_readings, d.T_cam_target, setup, d.X, d.Y, levels, PRIOR, levels)
    F, P, gauge = link_information(
        chain, d.joint_readings, d.T_cam_target, setup, fit.X, fit.Y, fit.errors, fit.levels, PRIOR
    )
    assert F.shape == (25, 12 + 6 * 5, 6) and P.shape == (42, 42) and gauge.shape == (4, 42)
    from scipy.linalg import null_space

    basis = null_space(gauge[:, 12:])
    N = np.zeros((42, 12 + basis.shape[1]))
    N[:12, :12], N[12:, 12:] = np.eye(12), basis
    Fr = _reduced(F, basis)
    M = np.einsum("mpk,mqk->pq", Fr, Fr) + N.T @ P @ N
    np.testing.assert_allclose(
        covariance(M), fit.covariance, rtol=1e-6, atol=1e-9 * fit.covariance.max()
    )


def test_a_designs_predicted_covariance_is_what_the_fit_reports():
    """The information at the truth and at the levels of the noise the data were measured with
    (the camera's alone: 0.05 deg / 0.5 mm, no reading noise) against the link fit on those
    data: the 1-sigma of X and Y agree to a few percent (the fit estimates its levels and its
    point from the 60 poses)."""
    d = simulate_arm(
        ARMS["ur5e"], 60, setup="eye-in-hand", errors=ArmErrors(), camera_rotation_deg=0.05,
        camera_translation_mm=0.5, rng=0,
    )  # fmt: skip
    chain = ARMS["ur5e"].chain()
    levels = (np.radians(0.05), 5e-4)
    fit = fit_links(
        chain, d.joint_readings, d.T_cam_target, d.setup, d.X, d.Y, levels, PRIOR, levels
    )
    F, P, gauge = link_information(
        chain, d.joint_readings, d.T_cam_target, d.setup, d.X, d.Y, None, levels, PRIOR
    )
    from scipy.linalg import null_space

    basis = null_space(gauge[:, 12:])
    N = np.zeros((len(P), 12 + basis.shape[1]))
    N[:12, :12], N[12:, 12:] = np.eye(12), basis
    Fr = _reduced(F, basis)
    predicted = np.sqrt(np.diag(covariance(np.einsum("mpk,mqk->pq", Fr, Fr) + N.T @ P @ N)))
    reported = np.sqrt(np.diag(fit.covariance))
    np.testing.assert_allclose(predicted, reported, rtol=0.06)


@pytest.fixture(scope="module")
def recorded():
    d = arm_set(5, "eye-in-hand", seed=0)
    chain = ARMS["ur5e"].chain()
    cal = handeye.calibrate(
        d.T_base_gripper, d.T_cam_target, joints=d.joint_readings, kinematics=chain
    )
    return d, chain, cal


def ik(seed: int = 0):
    gen = np.random.default_rng(seed)
    return lambda G: inverse(ARMS["ur5e"], G, rng=gen)


def test_a_plan_on_the_link_model(recorded):
    d, chain, cal = recorded
    p = handeye.plan(
        calibration=cal, kinematics=chain, joints=d.joint_readings, inverse=ik(), n_poses=6,
        constraints=CONSTRAINTS, candidates=600, rng=1,
    )  # fmt: skip
    assert p.model == "links" and p.joints is not None and p.joints.shape == (6, 6)
    np.testing.assert_allclose(chain.forward(p.joints), p.T_base_gripper, atol=1e-6)
    assert p.joint_names == chain.joint_names and p.link_prior is not None
    # the prior's sizes are the calibration's estimate
    links = next(c for c in cal.robot_model.candidates if c["name"] == "links")
    assert np.isclose(np.degrees(p.link_prior[0]), links["prior"]["offset_deg"])
    rot, trans = p.sigma_rotation_deg, p.sigma_translation_mm
    assert np.isfinite(rot).all() and np.all(np.diff(rot, axis=0) <= 1e-12)
    assert np.all(np.diff(trans, axis=0) <= 1e-12)
    out = p.to_dict()
    assert out["model"] == "links" and len(out["joints"]) == 6
    # the same design on the pose model: X's 1-sigma from its information, E not in it
    q = handeye.plan(calibration=cal, inverse=ik(), n_poses=6, constraints=CONSTRAINTS,
                     candidates=600, rng=1)  # fmt: skip
    assert q.model == "poses" and q.joints is not None and q.link_prior is None
    # the default criterion per model (planning.DEFAULT_CRITERION: measured, docs/benchmarks.md)
    assert (p.criterion, q.criterion) == ("AX", "D")


def test_bad_combinations_are_refused(recorded):
    d, chain, cal = recorded
    with pytest.raises(handeye.InputError, match="needs each candidate's joints: give inverse="):
        handeye.plan(calibration=cal, kinematics=chain, joints=d.joint_readings)
    with pytest.raises(handeye.InputError, match="not both"):
        handeye.plan(calibration=cal, inverse=ik(), feasible=lambda G: np.ones(len(G), bool))
    with pytest.raises(handeye.InputError, match="joints= goes with kinematics="):
        handeye.plan(calibration=cal, joints=d.joint_readings)
    with pytest.raises(handeye.InputError, match="needs joints="):
        handeye.plan(calibration=cal, kinematics=chain, inverse=ik())
    with pytest.raises(handeye.InputError, match=r"joints must be \(5, 6\)"):
        handeye.plan(calibration=cal, kinematics=chain, joints=d.joint_readings[:4], inverse=ik())
    with pytest.raises(handeye.InputError, match="one bool per pose"):
        handeye.plan(calibration=cal, inverse=lambda G: (np.zeros((len(G), 6)), np.ones(2, bool)))


def test_the_relaxation_bound_is_below_every_design(recorded):
    """Small enough to try every design: the bound is below the best of them, and close."""
    cal = recorded[2]
    design = design_model(calibration=cal)
    G = handeye.plan(calibration=cal, n_poses=12, candidates=300, rng=4).T_base_gripper
    C = np.linalg.inv(cal.X) @ np.linalg.inv(G) @ cal.Y
    F = design.factors(G, C)
    for part in (slice(0, 3), slice(3, 6)):
        bound, value, w = relaxation_bound(design.M0, F, 3, part)
        traces = [
            np.trace(
                np.linalg.inv(design.M0 + np.einsum("mpk,mqk->pq", F[list(s)], F[list(s)]))[
                    part, part
                ]
            )
            for s in itertools.combinations(range(12), 3)
        ]
        assert bound <= value * (1 + 1e-9) and bound <= min(traces) * (1 + 1e-9)
        assert abs(w.sum() - 3) < 1e-9 and w.min() >= -1e-12 and w.max() <= 1 + 1e-12
        assert min(traces) < 1.5 * bound  # and the relaxation is not vacuous


@pytest.mark.parametrize("links", [False, True])
def test_the_bound_is_below_the_greedy_design(recorded, links):
    d, chain, cal = recorded
    kin: dict = dict(kinematics=chain, joints=d.joint_readings) if links else {}
    design = design_model(calibration=cal, **kin)
    solved = handeye.planning._Solved(ik(3), 6)
    G, C = handeye.planning._candidates(
        400, np.random.default_rng(5), CONSTRAINTS, design.X, design.Y, design.setup,
        design.recorded, solved,
    )  # fmt: skip
    F = design.factors(G, C, solved.joints)
    p = handeye.plan(calibration=cal, inverse=ik(3), n_poses=10, constraints=CONSTRAINTS,
                     candidates=400, rng=5, **kin)  # fmt: skip
    Fp = design.factors(p.T_base_gripper, p.T_cam_target, p.joints)
    cov = np.linalg.inv(design.M0 + np.einsum("mpk,mqk->pq", Fp, Fp))
    for part in (slice(0, 3), slice(3, 6)):
        bound, _, _ = relaxation_bound(design.M0, F, 10, part)
        assert 0 < bound <= np.trace(cov[part, part])


def test_cli_plan_with_joints(tmp_path, capsys):
    d = arm_set(6, "eye-in-hand", seed=3)
    robot, camera, joints = tmp_path / "robot.csv", tmp_path / "camera.csv", tmp_path / "j.csv"
    io.write_poses(robot, d.T_base_gripper)
    io.write_poses(camera, d.T_cam_target)
    chain = ARMS["ur5e"].chain()
    io.write_joints(joints, chain.joint_names, d.joint_readings)
    out, qout = tmp_path / "next.csv", tmp_path / "next_joints.csv"
    argv = ["plan", "--robot", robot, "--camera", camera, "--joints", joints, "--arm", "ur5e",
            "--poses", "4", "--candidates", "300", "--tilt", "10,40", "-o", out,
            "--joints-out", qout, "--json"]  # fmt: skip
    assert main([str(a) for a in argv]) == 0
    result = json.loads(capsys.readouterr().out)
    assert result["model"] == "links" and result["n_recorded"] == 6
    G = io.read_poses(out).poses
    q = io.read_joints(qout, chain.joint_names).values
    assert q.shape == (4, 6)
    np.testing.assert_allclose(chain.forward(q), G, atol=1e-6)
    # --arm alone: the pose model, the poses the arm reaches, their joints written
    argv = ["plan", "--robot", robot, "--camera", camera, "--arm", "ur5e", "--poses", "3",
            "--candidates", "300", "--joints-out", qout]  # fmt: skip
    assert main([str(a) for a in argv]) == 0
    assert "criterion D, greedy)" in capsys.readouterr().out
    assert io.read_joints(qout, chain.joint_names).values.shape == (3, 6)
    for bad, message in (
        (["--joints", joints], "needs the robot's kinematics"),
        (["--joints", joints, "--arm", "ur5e", "--urdf", "x.urdf", "--tip", "t"], "not both"),
        (["--joints-out", qout], "--joints-out needs the arm's inverse kinematics"),
        (["--joint-units", "deg"], "--joint-units applies to joint readings"),
    ):
        assert main(["plan", "--robot", str(robot), "--camera", str(camera), *map(str, bad)]) == 2
        assert message in capsys.readouterr().err


def test_the_link_model_benchmark_runs():
    from test_benchmarks import run_benchmark

    out = run_benchmark(
        "planning.py", "--smoke", "--model", "links", "--no-exchange", "--edges", "0"
    )
    assert "predicted (link model) / measured" in out and "Planner time" in out, out


def test_the_bound_benchmark_runs():
    from test_benchmarks import run_benchmark

    out = run_benchmark("planning.py", "--smoke", "--bound", "--no-exchange", "--edges", "0")
    assert "rigs where even the bound is above random 30" in out, out
    assert "| links | translation (mm) |" in out, out


def test_the_paired_comparison_of_two_runs(tmp_path):
    """``planning.py --paired A B``: B / A rig by rig, as a geometric mean (here exactly 0.5
    for the planned designs and 1 for the random ones)."""
    import json

    from test_benchmarks import run_benchmark

    rows = [
        {"seed": s, "arm": "ur5e", "setup": "eye-in-hand", "planned_auto_rot_deg": 1.0 + s,
         "random_auto_rot_deg": 2.0 + s}
        for s in range(4)
    ]  # fmt: skip
    half = [{**r, "planned_auto_rot_deg": r["planned_auto_rot_deg"] / 2} for r in rows]
    (tmp_path / "a.json").write_text(json.dumps(rows))
    (tmp_path / "b.json").write_text(json.dumps(half))
    out = run_benchmark(
        "planning.py", "--paired", str(tmp_path / "a.json"), str(tmp_path / "b.json")
    )
    assert "| all | 4 | 0.500 +- 0.000 | 1.000 +- 0.000 |" in out, out
