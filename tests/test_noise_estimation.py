"""Noise levels from the data: REML of the identifiable variance components."""

import numpy as np
import pytest
from scipy.optimize import check_grad

import handeye
from handeye.estimation.likelihood import chain_residual_model
from handeye.estimation.noise import (
    _negative_restricted_log_likelihood,
    chain_mahalanobis,
    estimate_noise,
)
from handeye.sim import Noise, simulate


def test_reml_gradient_is_analytic_and_right():
    d = simulate(8, rng=1)
    cal = handeye.calibrate(d.T_base_gripper, d.T_cam_target, method="daniilidis")
    eps, A, _, J = chain_residual_model(
        d.T_base_gripper, d.T_cam_target, cal.X, cal.Y, "eye-in-hand"
    )
    for x0 in (np.log([1e-6, 2e-6, 1e-6]), np.log([1e-4, 1e-7, 1e-5])):
        err = check_grad(
            lambda x: _negative_restricted_log_likelihood(x, A, eps, J)[0],
            lambda x: _negative_restricted_log_likelihood(x, A, eps, J)[1],
            x0,
        )
        scale = np.linalg.norm(_negative_restricted_log_likelihood(x0, A, eps, J)[1])
        assert err <= 1e-5 * max(scale, 1.0)


@pytest.mark.parametrize("setup", ["eye-in-hand", "eye-to-hand"])
@pytest.mark.parametrize("noise", [Noise(0.05, 0.5, 0.1, 1.0), Noise(0.1, 1.0, 0.02, 0.2)])
def test_estimates_recover_the_identifiable_levels(setup, noise):
    ratios = []
    for seed in range(40):
        d = simulate(40, setup=setup, rng=seed, noise=noise)
        est = estimate_noise(d.T_base_gripper, d.T_cam_target, d.X, d.Y, setup=setup)
        truth = d.noise.model()
        total = np.hypot(truth.robot_translation, truth.camera_translation)
        ratios.append(
            [
                np.hypot(est.model.robot_rotation, est.model.camera_rotation)
                / np.hypot(truth.robot_rotation, truth.camera_rotation),
                est.translation_total / total,
                est.model.robot_rotation / truth.robot_rotation,
                est.model.camera_rotation / truth.camera_rotation,
            ]
        )
    median = np.median(ratios, axis=0)
    # the totals are well determined; the robot/camera split of the rotation noise only through
    # the lever arm (robot rotation noise moves the target sideways), so more loosely
    assert np.all(np.abs(median[:2] - 1) < 0.1), median
    assert np.all((median[2:] > 0.5) & (median[2:] < 2.0)), median


def test_translation_split_is_a_convention_not_data():
    d = simulate(20, rng=2)
    a = estimate_noise(d.T_base_gripper, d.T_cam_target, d.X, d.Y, setup="eye-in-hand")
    b = estimate_noise(
        d.T_base_gripper, d.T_cam_target, d.X, d.Y, setup="eye-in-hand", translation_split=0.2
    )
    assert a.translation_total == pytest.approx(b.translation_total, rel=1e-9)
    assert b.model.robot_translation == pytest.approx(np.sqrt(0.2) * b.translation_total)


def test_mahalanobis_distances_are_chi_square_6_for_correct_poses():
    d2 = []
    for seed in range(30):
        d = simulate(30, rng=seed)
        d2.append(
            chain_mahalanobis(
                d.T_base_gripper,
                d.T_cam_target,
                d.X,
                d.Y,
                setup="eye-in-hand",
                noise=d.noise.model(),
            )
        )
    d2 = np.concatenate(d2)
    assert np.mean(d2) == pytest.approx(6.0, rel=0.08)
    assert np.mean(d2 > 22.46) < 0.004  # the 99.9% quantile


def test_planar_motion_with_an_exact_robot_estimates_the_camera_noise() -> None:
    """Planar motion leaves X's offset along the axis free: the REML correction counts only the
    free parameters (the gauge is fixed), so the information stays invertible whatever the BLAS
    rounds, and the camera noise is recovered (this case raised 'Singular matrix' before)."""
    from handeye.geometry import matrix_from_rotvec, transform_from, transform_inverse
    from helpers import perturb

    rng = np.random.default_rng(3)
    angles = rng.uniform(-1.5, 1.5, 12)
    R = matrix_from_rotvec(np.outer(angles, [0, 0, 1.0]))
    t = np.column_stack([rng.uniform(0.3, 0.7, 12), rng.uniform(-0.3, 0.3, 12), np.full(12, 0.4)])
    G = transform_from(R, t)
    d = simulate(12, rng=3)
    C = perturb(transform_inverse(d.X) @ transform_inverse(G) @ d.Y, 1e-3, 1e-3, rng)
    cal = handeye.calibrate(G, C)
    assert cal.diagnostics["unobservable"] == ["translation along the rotation axis"]
    noise = cal.diagnostics["noise"]
    assert 0.7 < noise["camera_rotation_deg"] / np.degrees(1e-3) < 1.3
    assert noise["robot_rotation_deg"] < 0.2 * noise["camera_rotation_deg"]
