"""Maximum likelihood on the absolute poses: Jacobians, the Schur step, exactness, efficiency,
honest covariance, robust loss."""

import numpy as np
import pytest

import handeye
from handeye.estimation import engine as E
from handeye.estimation import likelihood as L
from handeye.estimation.model import NoiseModel
from handeye.geometry import rotvec_from_matrix
from handeye.sim import Noise, simulate
from helpers import assert_transforms_close

SETUPS = ["eye-in-hand", "eye-to-hand"]
TYPICAL = NoiseModel.from_degrees_mm(0.05, 0.5, 0.1, 1.0)


def retract(X, Y, G, dg, dl):
    """X, Y and the gripper poses moved by the engine's retractions."""
    state = E.retract(L.PoseProblem.blocks, E.State((X, Y), G), dg, dl)
    return (*state.globals, state.local)


def tangent_error(T_est, T_true):
    """(rotation, translation) error (6,) in the tangent of the covariances (parent frame)."""
    dr = rotvec_from_matrix(T_est[:3, :3] @ T_true[:3, :3].T)
    return np.concatenate([dr, T_est[:3, 3] - T_true[:3, 3]])


@pytest.mark.parametrize("setup", SETUPS)
def test_jacobians_match_finite_differences(setup):
    d = simulate(5, setup=setup, rng=3)
    X, Y, G = retract(d.X, d.Y, d.T_base_gripper.copy(), np.full(12, 1e-3), np.full((5, 6), 1e-3))
    res = L._residuals(d.T_base_gripper, d.T_cam_target, G, X, Y, setup)
    r = L.pose_residuals_whitened(res, TYPICAL)
    Jg, Jl = L._jacobians(res, G, X, Y, setup, TYPICAL)
    h = 1e-6
    for k in range(12):
        dg = np.zeros(12)
        dg[k] = h
        X2, Y2, G2 = retract(X, Y, G, dg, np.zeros((5, 6)))
        r2 = L.pose_residuals_whitened(
            L._residuals(d.T_base_gripper, d.T_cam_target, G2, X2, Y2, setup), TYPICAL
        )
        np.testing.assert_allclose((r2 - r) / h, Jg[:, :, k], atol=1e-5 * np.abs(Jg).max())
    for k in range(6):
        dl = np.zeros((5, 6))
        dl[:, k] = h
        X2, Y2, G2 = retract(X, Y, G, np.zeros(12), dl)
        r2 = L.pose_residuals_whitened(
            L._residuals(d.T_base_gripper, d.T_cam_target, G2, X2, Y2, setup), TYPICAL
        )
        np.testing.assert_allclose((r2 - r) / h, Jl[:, :, k], atol=1e-5 * np.abs(Jl).max())


def test_schur_step_equals_the_dense_least_squares_step():
    n = 6
    d = simulate(n, rng=1)
    X, Y, G = retract(d.X, d.Y, d.T_base_gripper.copy(), np.full(12, 1e-3), np.zeros((n, 6)))
    res = L._residuals(d.T_base_gripper, d.T_cam_target, G, X, Y, "eye-in-hand")
    r = L.pose_residuals_whitened(res, TYPICAL)
    Jg, Jl = L._jacobians(res, G, X, Y, "eye-in-hand", TYPICAL)
    J = np.zeros((12 * n, 12 + 6 * n))
    for i in range(n):
        J[12 * i : 12 * i + 12, :12] = Jg[i]
        J[12 * i : 12 * i + 12, 12 + 6 * i : 18 + 6 * i] = Jl[i]
    dense = np.linalg.lstsq(J, -r.reshape(-1), rcond=None)[0]
    normal = E.normal_equations(E.Linearization(Jg, Jl), E.Evaluation(r), np.ones(n), 0.0)
    dg, _, _ = E.solve_reduced(normal.S, normal.rhs)
    dl = normal.back_substitute(dg)
    np.testing.assert_allclose(dg, dense[:12], atol=1e-12)
    np.testing.assert_allclose(dl, dense[12:].reshape(n, 6), atol=1e-12)
    # and the Schur complement's inverse is the marginal covariance of the global parameters
    np.testing.assert_allclose(
        E.covariance_of(normal.S), np.linalg.inv(J.T @ J)[:12, :12], rtol=1e-8, atol=1e-16
    )


@pytest.mark.parametrize("setup", SETUPS)
def test_noise_free_data_is_recovered_exactly_from_a_poor_start(setup):
    d = simulate(10, setup=setup, rng=4, noise=Noise.none())
    X0, Y0, _ = retract(d.X, d.Y, d.T_base_gripper, np.full(12, 2e-2), np.zeros((10, 6)))
    fit = L.fit_maximum_likelihood(
        d.T_base_gripper, d.T_cam_target, X0, Y0, setup=setup, noise=TYPICAL
    )
    assert fit.converged
    assert_transforms_close(fit.X, d.X, 1e-10, 1e-10)
    assert_transforms_close(fit.Y, d.Y, 1e-10, 1e-10)


MIXED = Noise(0.05, 0.5, 0.1, 1.0)


def _monte_carlo(setup, n, trials, estimate, noise=MIXED):
    errors, crbs, reported = [], [], []
    for seed in range(trials):
        d = simulate(n, setup=setup, rng=seed, noise=noise)
        cal = handeye.calibrate(
            d.T_base_gripper,
            d.T_cam_target,
            setup=setup,
            noise=None if estimate else d.noise.model(),
        )
        errors.append(tangent_error(cal.X, d.X))
        reported.append(cal.covariance_X)
        crbs.append(
            L.cramer_rao_bound(
                d.true_T_base_gripper,
                d.true_T_cam_target,
                d.X,
                d.Y,
                setup=setup,
                noise=d.noise.model(),
            )[:6, :6]
        )
    return np.array(errors), np.array(crbs), np.array(reported)


@pytest.mark.parametrize("setup", SETUPS)
def test_auto_reaches_the_cramer_rao_bound(setup):
    # a fast version of the benchmark: 120 trials of 10 poses
    for estimate, bound in ((False, 1.10), (True, 1.20)):
        e, crb, _ = _monte_carlo(setup, 10, 120, estimate)
        for block in (slice(0, 3), slice(3, 6)):
            rms = np.sqrt(np.mean(np.sum(e[:, block] ** 2, axis=1)))
            limit = np.sqrt(np.mean(np.trace(crb[:, block, block], axis1=1, axis2=2)))
            assert rms <= bound * limit, (estimate, block, rms / limit)


@pytest.mark.parametrize("setup", SETUPS)
def test_five_poses_with_the_noise_estimated_stay_near_the_bound(setup):
    # 15 degrees of freedom for the noise estimate: good poses must not be set aside by the start
    # or the inlier test (they were: 3 of 5 kept, the noise estimated on those, 10x the bound)
    e, crb, _ = _monte_carlo(setup, 5, 60, True, noise=Noise(0.01, 1.0, 0.01, 1.0))
    for block in (slice(0, 3), slice(3, 6)):
        rms = np.sqrt(np.mean(np.sum(e[:, block] ** 2, axis=1)))
        limit = np.sqrt(np.mean(np.trace(crb[:, block, block], axis1=1, axis2=2)))
        assert rms <= 1.3 * limit, (block, rms / limit)


def test_reported_uncertainty_is_honest():
    # 95% ellipsoids from the reported covariance contain the truth about 95% of the time
    e, _, cov = _monte_carlo("eye-in-hand", 12, 200, estimate=True)
    for block in (slice(0, 3), slice(3, 6)):
        sub = cov[:, block, block]
        d2 = np.einsum("ni,nij,nj->n", e[:, block], np.linalg.inv(sub), e[:, block])
        coverage = np.mean(d2 <= 7.815)  # chi-square(3) 95%
        assert 0.90 <= coverage <= 0.99, coverage


def test_robust_loss_resists_a_bad_pose():
    d = simulate(15, rng=5)
    C = d.T_cam_target.copy()
    C[3, :3, 3] += 0.05  # a 5 cm error in one camera pose
    cal = handeye.calibrate(d.T_base_gripper, d.T_cam_target, method="daniilidis")
    err = {}
    for loss in ("none", "cauchy"):
        fit = L.fit_maximum_likelihood(
            d.T_base_gripper, C, cal.X, cal.Y, setup="eye-in-hand", noise=d.noise.model(), loss=loss
        )
        err[loss] = np.linalg.norm(fit.X[:3, 3] - d.X[:3, 3])
        if loss == "cauchy":
            assert fit.weights[3] < 0.1 * np.median(fit.weights)
    assert err["cauchy"] < 0.5 * err["none"]


def test_unknown_loss_is_named():
    d = simulate(5, rng=0)
    with pytest.raises(handeye.InputError, match="unknown robust loss 'tukey'; expected one of"):
        L.fit_maximum_likelihood(
            d.T_base_gripper,
            d.T_cam_target,
            d.X,
            d.Y,
            setup="eye-in-hand",
            noise=TYPICAL,
            loss="tukey",
        )
