"""The camera translation scale: its Jacobian column, its estimate with X and Y (monocular
scales, a wrong board size), ``scale="auto"`` led by the doctor, and the bad cases."""

import numpy as np
import pytest

import handeye
from handeye.errors import ConventionError, InputError
from handeye.estimation import likelihood as L
from handeye.poses import Poses
from handeye.sim import Noise, simulate

SETUPS = ["eye-in-hand", "eye-to-hand"]
TYPICAL = L.NoiseModel.from_degrees_mm(0.05, 0.5, 0.1, 1.0)


def scaled(d, factor):
    """The simulated camera poses in units ``factor`` metres long."""
    T = d.T_cam_target.copy()
    T[:, :3, 3] /= factor
    return T


@pytest.mark.parametrize("setup", SETUPS)
def test_scale_column_matches_finite_differences(setup):
    d = simulate(5, setup=setup, noise=Noise.typical(), rng=4)
    C = Poses.checked(d.T_base_gripper, d.T_cam_target, setup).C
    G, k = d.T_base_gripper, 0.9
    res = L._residuals(G, C, G, d.X, d.Y, setup, k)
    Jg, _ = L._jacobians(res, G, d.X, d.Y, setup, TYPICAL, k)
    h = 1e-7
    r = L.pose_residuals_whitened(res, TYPICAL)
    r2 = L.pose_residuals_whitened(L._residuals(G, C, G, d.X, d.Y, setup, k + h), TYPICAL)
    np.testing.assert_allclose((r2 - r) / h, Jg[:, :, 12], rtol=1e-5, atol=1e-6)
    # the X and Y columns are those of the metric problem divided by the scale
    Jm, _ = L._jacobians(L._residuals(G, C, G, d.X, d.Y, setup), G, d.X, d.Y, setup, TYPICAL)
    np.testing.assert_allclose(Jg[:, 9:12, :12] * k, Jm[:, 9:12], rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("setup", SETUPS)
@pytest.mark.parametrize("factor", [0.1, 0.93, 1.07, 10.0])
def test_estimate_recovers_the_scale_and_x(setup, factor):
    d = simulate(20, setup=setup, noise=Noise.typical(), rng=11)
    metric = handeye.calibrate(d.T_base_gripper, d.T_cam_target, setup=setup)
    cal = handeye.calibrate(d.T_base_gripper, scaled(d, factor), setup=setup, scale="estimate")
    assert cal.scale is not None and cal.scale.source == "estimated"
    assert cal.scale.std is not None and cal.scale.std > 0
    assert abs(cal.scale.value / factor - 1) < 4 * cal.scale.std / factor + 1e-12
    assert abs(cal.scale.value / factor - 1) < 0.01
    # X as well as with metric poses (one more parameter costs little)
    err = np.linalg.norm(cal.X[:3, 3] - d.X[:3, 3])
    assert err < 2.0 * np.linalg.norm(metric.X[:3, 3] - d.X[:3, 3]) + 1e-4
    # the result's camera poses and residuals are metric
    assert cal.residuals.translation_rms_mm < 3 * metric.residuals.translation_rms_mm
    assert cal.to_dict()["scale"]["source"] == "estimated"


def test_auto_estimates_a_board_size_error_and_holds_a_right_scale():
    d = simulate(20, noise=Noise.typical(), rng=2)
    wrong = handeye.calibrate(d.T_base_gripper, scaled(d, 1.08), scale="auto")
    assert wrong.scale.source == "estimated" and "doctor" in wrong.scale.reason
    assert abs(wrong.scale.value - 1.08) < 0.01
    assert not any("times the camera's" in w for w in wrong.warnings)
    right = handeye.calibrate(d.T_base_gripper, d.T_cam_target, scale="auto")
    assert right.scale.source == "fixed" and right.scale.value == 1.0
    assert "held at 1" in right.scale.reason


def test_auto_leaves_a_unit_mix_up_to_the_doctor_and_says_how_to_estimate():
    d = simulate(20, noise=Noise.typical(), rng=2)
    with pytest.raises(ConventionError, match="scale='estimate'"):
        handeye.calibrate(d.T_base_gripper, scaled(d, 0.001), scale="auto")
    cal = handeye.calibrate(d.T_base_gripper, scaled(d, 0.001), scale="estimate")
    assert abs(cal.scale.value / 0.001 - 1) < 0.01


def test_fixed_is_todays_result():
    d = simulate(12, noise=Noise.typical(), rng=5)
    a = handeye.calibrate(d.T_base_gripper, d.T_cam_target)
    b = handeye.calibrate(d.T_base_gripper, d.T_cam_target, scale="fixed")
    np.testing.assert_array_equal(a.X, b.X)
    assert a.scale.source == "fixed" and a.scale.reason is None


def test_bad_scale_options():
    d = simulate(6, rng=1)
    with pytest.raises(InputError, match="unknown scale 'metric'"):
        handeye.calibrate(d.T_base_gripper, d.T_cam_target, scale="metric")
    with pytest.raises(InputError, match="needs method='auto'"):
        handeye.calibrate(d.T_base_gripper, d.T_cam_target, method="tsai", scale="estimate")


@pytest.mark.parametrize("setup", ["eye-in-hand", "eye-to-hand"])
def test_the_bound_with_the_scale_estimated(setup):
    """The Cramér-Rao bound with the scale as a 13th parameter: X's translation bound is above
    the one with the scale known (one more parameter to estimate never tightens it), the scale's
    own bound is positive, and Monte Carlo of the estimate is near it (benchmarks/scale.py
    compares it with Andreff's method with scale)."""
    d = simulate(20, setup=setup, noise=Noise(0.02, 0.2, 0.1, 1.0), rng=3)
    args = (d.true_T_base_gripper, d.true_T_cam_target, d.X, d.Y)
    known = L.cramer_rao_bound(*args, setup=setup, noise=d.noise.model())
    free = L.cramer_rao_bound(*args, setup=setup, noise=d.noise.model(), scale=1.0)
    assert known.shape == (12, 12) and free.shape == (13, 13)
    assert np.trace(free[3:6, 3:6]) > np.trace(known[3:6, 3:6])
    assert np.linalg.eigvalsh(free[:12, :12] - known).min() > -1e-15
    assert free[12, 12] > 0
    cal = handeye.calibrate(d.T_base_gripper, d.T_cam_target, setup=setup, scale="estimate")
    assert cal.scale.std == pytest.approx(np.sqrt(free[12, 12]), rel=0.3)
