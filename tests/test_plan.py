"""handeye.plan and ``handeye plan``: the per-pose information, the greedy design, its
constraints, and the command line."""

from __future__ import annotations

import json

import numpy as np
import pytest

import handeye
from handeye import io
from handeye.cli import main
from handeye.estimation.likelihood import information
from handeye.planning import ViewConstraints, _candidates, pose_information, weakest_direction
from handeye.sim import simulate


@pytest.fixture(scope="module")
def data():
    return simulate(12, rng=3)


@pytest.mark.parametrize("setup", ["eye-in-hand", "eye-to-hand"])
def test_pose_information_sums_to_the_schur_complement(setup):
    d = simulate(10, setup=setup, rng=1)
    noise = d.noise.model()
    F = pose_information(d.true_T_base_gripper, d.true_T_cam_target, d.X, d.Y, setup, noise)
    S = information(d.true_T_base_gripper, d.true_T_cam_target, d.X, d.Y, setup=setup, noise=noise)
    assert F.shape == (10, 12, 6)
    np.testing.assert_allclose((F @ np.swapaxes(F, 1, 2)).sum(0), S, rtol=1e-9, atol=1e-9 * S.max())


def test_a_first_plan_determines_x_and_its_sigma_only_falls():
    p = handeye.plan(n_poses=8, rng=1)
    assert p.T_base_gripper.shape == (8, 4, 4) and p.n_recorded == 0
    rot, trans = p.sigma_rotation_deg, p.sigma_translation_mm
    assert np.isnan(rot[:3]).all()  # no pose, one pose, one motion: X undetermined
    assert np.isfinite(rot[3:]).all() and np.isfinite(trans[3:]).all()
    assert np.all(np.diff(rot[3:], axis=0) <= 1e-12) and np.all(np.diff(trans[3:], axis=0) <= 1e-12)
    # the camera sees the target through the nominal chain: G X C = Y
    np.testing.assert_allclose(
        p.T_base_gripper @ p.X @ p.T_cam_target, np.broadcast_to(p.Y, (8, 4, 4)), atol=1e-12
    )


def test_planned_poses_beat_random_ones_on_the_criterion(data):
    cal = handeye.calibrate(data.T_base_gripper[:5], data.T_cam_target[:5])
    p = handeye.plan(calibration=cal, n_poses=6, rng=2)
    M0 = information(
        cal.T_base_gripper, cal.T_cam_target, cal.X, cal.Y, setup=cal.setup, noise=cal.noise.model
    )
    G, C = _candidates(
        600,
        np.random.default_rng(9),
        ViewConstraints(),
        cal.X,
        cal.Y,
        cal.setup,
        cal.T_base_gripper,
        None,
    )

    def logdet(Gs, Cs):
        F = pose_information(Gs, Cs, cal.X, cal.Y, cal.setup, cal.noise.model)
        return np.linalg.slogdet(M0 + (F @ np.swapaxes(F, 1, 2)).sum(0))[1]

    planned = logdet(p.T_base_gripper, p.T_cam_target)
    rng = np.random.default_rng(0)
    randoms = [
        logdet(G[i], C[i]) for i in (rng.choice(len(G), 6, replace=False) for _ in range(20))
    ]
    assert planned > max(randoms)
    assert np.max(p.sigma_translation_mm[-1]) < np.max(p.sigma_translation_mm[0])


def test_constraints_are_respected(data):
    cal = handeye.calibrate(data.T_base_gripper, data.T_cam_target)
    c = ViewConstraints(distance_m=(0.35, 0.5), tilt_deg=(10.0, 30.0), max_rotation_deg=40.0)
    p = handeye.plan(calibration=cal, n_poses=5, constraints=c, rng=0)
    distance = np.linalg.norm(p.T_cam_target[:, :3, 3], axis=1)
    assert np.all((distance >= 0.35 - 1e-9) & (distance <= 0.5 + 1e-9))
    normal = p.T_cam_target[:, :3, 2]  # the target's z axis in the camera
    sight = p.T_cam_target[:, :3, 3] / distance[:, None]
    tilt = np.degrees(np.arccos(-np.sum(normal * sight, axis=1)))
    assert np.all(tilt <= 30.0 + 5.0)  # the aim's offset moves the line of sight a little
    lo = cal.T_base_gripper[:, :3, 3].min(0) - 0.1
    hi = cal.T_base_gripper[:, :3, 3].max(0) + 0.1
    assert np.all((p.T_base_gripper[:, :3, 3] >= lo) & (p.T_base_gripper[:, :3, 3] <= hi))
    box = ViewConstraints(workspace_min=(0.0, 0.0, 0.0), workspace_max=(0.01, 0.01, 0.01))
    with pytest.raises(handeye.InputError, match="satisfy the constraints"):
        handeye.plan(calibration=cal, n_poses=3, constraints=box)
    with pytest.raises(handeye.InputError, match="tilt_deg"):
        ViewConstraints(tilt_deg=(20.0, 95.0))


def test_a_feasibility_filter_is_applied_and_checked(data):
    cal = handeye.calibrate(data.T_base_gripper, data.T_cam_target)

    def left_only(G):
        return G[:, 1, 3] > np.median(G[:, 1, 3])

    p = handeye.plan(calibration=cal, n_poses=4, feasible=left_only, rng=0)
    assert p.n_feasible < p.n_candidates
    with pytest.raises(handeye.InputError, match="one bool per pose"):
        handeye.plan(calibration=cal, n_poses=4, feasible=lambda G: np.ones(3, bool))


def test_poses_needed_reach_the_target_and_one_fewer_does_not(data):
    cal = handeye.calibrate(data.T_base_gripper[:6], data.T_cam_target[:6])
    p = handeye.plan(calibration=cal, n_poses=3, target=(0.04, 0.4), max_poses=40, rng=0)
    assert p.poses_needed is not None
    full = handeye.plan(calibration=cal, n_poses=p.poses_needed, rng=0)
    k = p.poses_needed
    assert (
        np.max(full.sigma_rotation_deg[k]) <= 0.04 and np.max(full.sigma_translation_mm[k]) <= 0.4
    )
    assert (
        np.max(full.sigma_rotation_deg[k - 1]) > 0.04
        or np.max(full.sigma_translation_mm[k - 1]) > 0.4
    )


def test_the_worst_direction_criterion_and_the_weakest_direction(data):
    cal = handeye.calibrate(data.T_base_gripper[:6], data.T_cam_target[:6])
    kind, sigma, axis = weakest_direction(cal)
    assert kind in ("rotation", "translation") and sigma > 0
    assert np.linalg.norm(axis) == pytest.approx(1.0)
    p = handeye.plan(calibration=cal, n_poses=3, criterion="worst", rng=0)
    assert p.criterion == "worst" and len(p.T_base_gripper) == 3
    with pytest.raises(handeye.InputError, match="unknown criterion"):
        handeye.plan(calibration=cal, criterion="A")


def test_cli_plan(tmp_path, capsys):
    assert main(["simulate", "-o", str(tmp_path / "s"), "--seed", "2", "--poses", "8"]) == 0
    out = tmp_path / "next.tum"
    args = [
        "plan",
        "--robot",
        str(tmp_path / "s/robot.csv"),
        "--camera",
        str(tmp_path / "s/camera.csv"),
    ]
    code = main([*args, "--poses", "4", "-o", str(out), "--target-sigma", "0.05,0.5"])
    assert code == 0
    text = capsys.readouterr().out
    assert "4 poses from" in text and "to reach 0.05 deg / 0.5 mm" in text
    assert len(io.read_poses(out).poses) == 4
    assert main(["plan", "--poses", "5", "--fixed-at", "0.6,0.1,0.0", "--json"]) == 0
    plan = json.loads(capsys.readouterr().out)
    assert plan["n_planned"] == 5 and len(plan["predicted_X"]["std_rotation_deg"]) == 6
    assert main([*args, "--fixed-at", "0.6,0.1,0.0"]) == 2
    assert "--fixed-at is for a first plan" in capsys.readouterr().err
    assert main(["plan", "-o", str(tmp_path / "poses.xyz")]) == 2
    assert "cannot tell a pose format" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main(["plan", "--distance", "0.3"])


def test_the_next_pose_hint_reduces_the_weakest_direction(data):
    from handeye.planning import next_pose_hint
    from handeye.report.planning import axis_words, planning_hint

    cal = handeye.calibrate(data.T_base_gripper[:6], data.T_cam_target[:6])
    hint = next_pose_hint(cal)
    assert hint is not None and 0 < hint.sigma_after < hint.sigma_before
    assert 0 <= hint.from_pose < 6 and hint.tilt_deg > 0
    ((title, detail),) = planning_hint(cal)
    assert "handeye plan --robot" in detail
    assert title.startswith("Next pose: the weakest direction of X is ")
    assert f"would reduce it by {100 * hint.reduction:.0f}%" in title
    assert axis_words(np.array([0.0, -1.0, 0.0])) == "-y"
    assert axis_words(np.array([0.6, 0.8, 0.0])) == "[0.60, 0.80, 0.00]"
    tsai = handeye.calibrate(data.T_base_gripper, data.T_cam_target, method="tsai")
    assert planning_hint(tsai) == []


def test_the_benchmark_runs():
    from test_benchmarks import run_benchmark

    out = run_benchmark("planning.py", "--smoke")
    assert "5 + 10 planned" in out and "Planner time for 10 poses" in out, out
    assert "Against the EFFECTIVE truth X_eff = R X" in out, out


def test_the_exchange_never_worsens_the_greedy_design(data):
    from handeye.planning import _exchange, _greedy, _prior

    cal = handeye.calibrate(data.T_base_gripper[:5], data.T_cam_target[:5])
    M0 = information(
        cal.T_base_gripper, cal.T_cam_target, cal.X, cal.Y, setup=cal.setup, noise=cal.noise.model
    )
    G, C = _candidates(
        400, np.random.default_rng(4), ViewConstraints(), cal.X, cal.Y, cal.setup, None, None
    )
    F = pose_information(G, C, cal.X, cal.Y, cal.setup, cal.noise.model)
    prior = _prior(30.0, 0.5)

    def value(chosen, criterion):
        M = M0 + sum(F[j] @ F[j].T for j in chosen)
        CX = np.linalg.inv(M + prior)[:6, :6] * np.outer(*[np.r_[np.full(3, 0.55), np.ones(3)]] * 2)
        return np.linalg.slogdet(M + prior)[1] if criterion == "D" else -np.trace(CX)

    for criterion in ("D", "AX"):
        greedy = _greedy(M0, F, 6, criterion, 0.55, prior)
        swapped = _exchange(M0, F, greedy, criterion, 0.55, prior)
        assert len(set(swapped)) == 6
        assert value(swapped, criterion) >= value(greedy, criterion) - 1e-9


def test_candidates_on_the_edges_and_the_new_options(data):
    from handeye.planning import _views

    c = ViewConstraints(distance_m=(0.3, 0.7), tilt_deg=(10.0, 35.0), roll_deg=90.0)
    V = _views(500, np.random.default_rng(0), c, edges=1.0)
    eye = V[:, :3, 3]
    distance = np.linalg.norm(eye, axis=1)
    tilt = np.degrees(np.arccos(eye[:, 2] / distance))
    np.testing.assert_allclose(tilt, 35.0, atol=1e-9)
    assert set(np.round(distance, 9)) == {0.3, 0.7}
    uniform = _views(500, np.random.default_rng(0), c)
    t = np.degrees(np.arccos(uniform[:, 2, 3] / np.linalg.norm(uniform[:, :3, 3], axis=1)))
    assert t.min() >= 10.0 - 1e-9 and t.max() <= 35.0 + 1e-9 and np.ptp(t) > 20.0
    cal = handeye.calibrate(data.T_base_gripper[:5], data.T_cam_target[:5])
    p = handeye.plan(calibration=cal, n_poses=4, criterion="AX", exchange=True, edges=0.5, rng=0)
    assert p.criterion == "AX" and len(p.T_base_gripper) == 4
    with pytest.raises(handeye.InputError, match="edges must be a fraction"):
        handeye.plan(calibration=cal, edges=1.5)
