"""The one-step jackknife over views, the model-adequacy test and ``uncertainty.kind``."""

import numpy as np
import pytest

import handeye
from handeye.estimation.engine import (
    RobustLoss,
    State,
    jackknife_covariance,
    least_squares,
    leave_one_out,
)
from handeye.estimation.likelihood import PoseProblem
from handeye.estimation.model import NoiseModel
from handeye.estimation.uncertainty import adequacy_bound, adequacy_statistic
from handeye.geometry import rotvec_from_matrix
from handeye.sim import Noise, simulate

TYPICAL = Noise.typical().model()


def tangent(T0, T1):
    return np.concatenate([rotvec_from_matrix((T1[:3, :3] @ T0[:3, :3].T)[None])[0],
                           T1[:3, 3] - T0[:3, 3]])  # fmt: skip


def solved(G, T, X, Y):
    problem = PoseProblem(G, T, "eye-in-hand", TYPICAL, RobustLoss())
    return problem, least_squares(problem, State((X, Y), G.copy()))


@pytest.mark.parametrize("pairs", [False, True])
def test_one_step_leave_one_out_matches_refits(pairs):
    d = simulate(16, noise=Noise.typical(), rng=8)
    G, T = d.T_base_gripper, d.T_cam_target
    problem, sol = solved(G, T, d.X, d.Y)
    X, Y = sol.state.globals
    groups = np.arange(16) // 2 if pairs else None
    steps = leave_one_out(problem, sol, groups=groups)
    exact = []
    for v in range(8 if pairs else 16):
        keep = (np.arange(16) // 2 if pairs else np.arange(16)) != v
        _, s2 = solved(G[keep], T[keep], X, Y)
        exact.append(np.concatenate([tangent(X, s2.state.globals[0]),
                                     tangent(Y, s2.state.globals[1])]))  # fmt: skip
    exact = np.array(exact)
    assert steps.shape == exact.shape
    assert np.abs(steps - exact).max() < 0.02 * np.abs(exact).max()
    np.testing.assert_allclose(
        np.sqrt(np.diag(jackknife_covariance(steps))),
        np.sqrt(np.diag(jackknife_covariance(exact))),
        rtol=0.02,
    )


def test_groups_may_join_poses():
    d = simulate(6, rng=2)
    problem, sol = solved(d.T_base_gripper, d.T_cam_target, d.X, d.Y)
    # one row per pose: any numbering of the rows is a numbering of the poses, so it works
    assert leave_one_out(problem, sol, groups=np.array([0, 0, 1, 1, 2, 2])).shape == (3, 12)


def test_white_noise_is_adequate_and_reported_linearised():
    d = simulate(20, noise=Noise.typical(), rng=4)
    cal = handeye.calibrate(d.T_base_gripper, d.T_cam_target)
    u = cal.uncertainty
    assert u.kind == "linearised" and u.adequate and u.over == "poses" and u.n == 20
    np.testing.assert_array_equal(cal.covariance_X, u.linearised_X)
    assert cal.to_dict()["uncertainty"]["kind"] == "linearised"


def test_optimistic_noise_levels_are_caught_and_the_jackknife_reported():
    """Noise levels given five times too small: the linearised 1-sigma is five times too small,
    the jackknife sees the real scatter."""
    truth = Noise(0.05, 0.5, 0.2, 2.0)
    wrong = NoiseModel.from_degrees_mm(0.01, 0.1, 0.04, 0.4)
    errors, sig_lin, sig_jack, kinds = [], [], [], []
    for seed in range(12):
        d = simulate(25, noise=truth, rng=seed)
        cal = handeye.calibrate(d.T_base_gripper, d.T_cam_target, noise=wrong, force=True)
        u = cal.uncertainty
        kinds.append(u.kind)
        errors.append(tangent(d.X, cal.X))
        sig_lin.append(np.sqrt(np.diag(u.linearised_X)))
        sig_jack.append(np.sqrt(np.diag(cal.covariance_X)))
    assert kinds.count("jackknife") >= 11
    spread = np.sqrt(np.mean(np.square(errors), axis=0))
    ratio_lin = spread / np.median(sig_lin, axis=0)
    ratio_jack = spread / np.median(sig_jack, axis=0)
    assert np.all(ratio_lin > 2.5)  # the linearised is far too small
    assert np.all((ratio_jack > 0.6) & (ratio_jack < 1.7))  # the jackknife is about right
    d = simulate(25, noise=truth, rng=0)
    cal = handeye.calibrate(d.T_base_gripper, d.T_cam_target, noise=wrong, force=True)
    assert "jackknife" in cal.uncertainty.note and "jackknife" in str(cal)


def test_the_bound_is_the_documented_one():
    assert [round(adequacy_bound(k), 2) for k in (6, 10, 20, 40)] == [3.47, 1.98, 1.37, 1.18]
    assert adequacy_bound(2) > adequacy_bound(3) > adequacy_bound(1000) > 1.0


def test_statistic_counts_determined_directions_only():
    S = np.diag([4.0, 1.0, 0.0])
    C = np.diag([0.25, 1.0, 0.0])
    T, p = adequacy_statistic(S, C)
    assert p == 2 and pytest.approx(1.0) == T
