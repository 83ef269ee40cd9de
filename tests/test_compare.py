"""handeye.compare and ``handeye compare``: the difference of two calibrations against their
uncertainties (a chi-square test), its exits, and its errors at the door."""

from __future__ import annotations

import copy
import json

import numpy as np
import pytest
from scipy import stats

import handeye
from handeye.cli import main
from handeye.compare import covariance_12, covariance_dict
from handeye.geometry import matrix_from_rotvec, transform_from
from handeye.sim import simulate
from handeye.sim.trajectories import add_noise


@pytest.fixture(scope="module")
def pair():
    """Two calibrations of one rig (same X and Y, other stations and noise)."""
    d = simulate(40, rng=5)
    old = handeye.calibrate(d.T_base_gripper[:20], d.T_cam_target[:20])
    new = handeye.calibrate(d.T_base_gripper[20:], d.T_cam_target[20:])
    return d, old, new


def moved_dict(result: dict, dt_m=(0.0, 0.0, 0.0), dr_rad=(0.0, 0.0, 0.0), key="X") -> dict:
    out = copy.deepcopy(result)
    T = np.asarray(out[key]["matrix"])
    T = transform_from(matrix_from_rotvec(dr_rad) @ T[:3, :3], T[:3, 3] + np.asarray(dt_m))
    out[key]["matrix"] = T.tolist()
    return out


def test_the_12x12_covariance_holds_the_reported_blocks(pair):
    _, old, _ = pair
    C, full = covariance_12(old)
    assert full
    np.testing.assert_allclose(C[:6, :6], old.covariance_X, rtol=1e-6, atol=1e-14)
    np.testing.assert_allclose(C[6:, 6:], old.covariance_Y, rtol=1e-6, atol=1e-14)
    assert np.abs(C[:6, 6:]).max() > 0  # X and Y are correlated through the chain


def test_a_calibration_against_itself_has_not_moved(pair):
    _, old, _ = pair
    c = handeye.compare(old, old)
    assert c.total.statistic == pytest.approx(0.0, abs=1e-12) and not c.moved
    assert c.total.dof == 12 and c.total.p_value == pytest.approx(1.0)


def test_the_statistic_is_the_hand_computed_chi_square(pair):
    _, old, _ = pair
    d = _known(old)
    shift = np.array([0.4e-3, -0.2e-3, 0.3e-3])
    new = moved_dict(d, dt_m=shift)
    c = handeye.compare(d, new)
    C = 2.0 * np.asarray(d["covariance"]["matrix"], dtype=float)
    delta = np.r_[np.zeros(3), shift, np.zeros(6)]
    expected = delta @ np.linalg.solve(C, delta)
    assert c.total.statistic == pytest.approx(expected, rel=1e-6)
    assert c.total.p_value == pytest.approx(stats.chi2.sf(expected, 12), rel=1e-6)
    assert np.isinf(c.total.denominator_dof) and c.total.scale == 1.0
    # X alone: the likelihood ratio of "only X changed", Y's difference read through the
    # correlations (more than the marginal test of X's block)
    Ci = np.linalg.inv(C)
    g = Ci[:, :6].T @ delta
    assert c.X.dof == 6
    assert c.X.statistic == pytest.approx(g @ np.linalg.solve(Ci[:6, :6], g), rel=1e-6)
    assert c.X.statistic > delta[:6] @ np.linalg.solve(C[:6, :6], delta[:6])
    assert c.X.translation_mm == pytest.approx(1e3 * np.linalg.norm(shift))
    assert c.Y.translation_mm == pytest.approx(0.0, abs=1e-9)


def test_a_moved_camera_is_detected_and_named(pair):
    d, old, _ = pair
    X2 = d.X @ transform_from(matrix_from_rotvec([0.0, np.radians(0.3), 0.0]), [0.003, 0, 0])
    G = d.true_T_base_gripper[20:]
    C = np.linalg.inv(X2) @ np.linalg.inv(G) @ d.Y
    rng = np.random.default_rng(0)
    Gm = add_noise(G, np.radians(0.02), 0.2e-3, rng)
    Cm = add_noise(C, np.radians(0.05), 0.5e-3, rng)
    moved = handeye.calibrate(Gm, Cm)
    c = handeye.compare(old, moved)
    assert c.moved and c.X.sigma > 4 and c.X.p_value < 1e-4
    assert c.X.translation_mm == pytest.approx(3.0, abs=1.0)
    assert "the camera (X) moved by" in c.summary() and "MOVED" in c.summary()


def test_an_unchanged_rig_is_not_flagged(pair):
    _, old, new = pair
    c = handeye.compare(old, new)
    assert c.total.dof == 12 and 0 <= c.total.p_value <= 1
    # far from the "moved" of a real move (p < 1e-4 above); the 5% level over many pairs is
    # measured in benchmarks/compare.py
    assert c.total.p_value > 1e-3, c.summary()


def _known(calibration) -> dict:
    d = calibration.to_dict()
    d.update(covariance_dict(calibration))
    d["covariance"].update(perturbations=[], adjustment=None, dof=None)  # taken as known
    return d


def _changed(d: dict, delta: np.ndarray) -> dict:
    """``d`` with X and Y moved by the 12 tangent components ``delta`` (module docstring)."""
    out = moved_dict(d, dt_m=delta[3:6], dr_rad=delta[:3], key="X")
    return moved_dict(out, dt_m=delta[9:12], dr_rad=delta[6:9], key="Y")


def test_the_tests_of_one_transform_follow_their_laws_and_the_decision_its_level(pair):
    """Differences drawn from the summed covariance: each "only it changed" statistic is
    chi-square with 6 dof, and the decision (the smaller p doubled) says "moved" in at most
    alpha of the draws (Bonferroni)."""
    _, old, _ = pair
    d = _known(old)
    C = 2.0 * np.asarray(d["covariance"]["matrix"], dtype=float)
    rng = np.random.default_rng(7)
    draws = rng.multivariate_normal(np.zeros(12), C, size=400)
    # alpha tiny: no step down, X and Y keep their "only it changed" tests in every draw
    comparisons = [handeye.compare(d, _changed(d, delta), alpha=1e-12) for delta in draws]
    for which in ("X", "Y"):
        T = [getattr(c, which).statistic for c in comparisons]
        assert stats.kstest(T, stats.chi2(6).cdf).pvalue > 1e-3, which
    p = np.array([c.p_value for c in comparisons])
    np.testing.assert_allclose(
        p, [min(1.0, 2.0 * min(c.X.p_value, c.Y.p_value)) for c in comparisons]
    )
    assert np.mean(p < 0.05) <= 0.05 + 3 * np.sqrt(0.05 * 0.95 / len(p))


def test_the_covariance_is_the_results_own_with_the_reported_blocks():
    """covariance_12 of an ``auto`` calibration is its uncertainty's (12, 12) of the kind it
    reports, correlations between X and Y included, and its blocks are covariance_X and _Y."""
    d = simulate(20, rng=4)
    cal = handeye.calibrate(d.T_base_gripper, d.T_cam_target)
    C, full = covariance_12(cal)
    assert full and cal.uncertainty is not None
    np.testing.assert_array_equal(C, cal.uncertainty.joint)
    np.testing.assert_array_equal(C[:6, :6], cal.covariance_X)
    np.testing.assert_array_equal(C[6:, 6:], cal.covariance_Y)
    assert np.abs(C[:6, 6:]).max() > 0


def test_a_knocked_camera_does_not_make_the_target_look_moved(pair):
    """The camera moved alone: its test flags it; the target is then tested on its own block
    with the camera's change left free (the step down), so it is not flagged with it."""
    _, old, _ = pair
    d = _known(old)
    C = 2.0 * np.asarray(d["covariance"]["matrix"], dtype=float)
    shift = 6.0 * np.sqrt(C[3, 3])  # 6 sigma of the camera's x
    c = handeye.compare(d, _changed(d, np.r_[0, 0, 0, shift, 0, 0, np.zeros(6)]))
    assert c.moved and c.X.sigma > 4 and c.Y.sigma < 2
    assert any("Y tested on its own components" in n for n in c.notes)
    # Y did not change: on its own block its statistic is 0 (through the correlations it is not)
    assert c.Y.statistic == pytest.approx(0.0, abs=1e-9)


def test_results_without_the_covariance_fall_back_to_the_per_axis_sigmas(pair):
    _, old, new = pair
    c = handeye.compare(old.to_dict(), new.to_dict())
    assert c.total.dof == 12 and any("approximate" in n for n in c.notes)
    d = old.to_dict()
    d["X"]["std_translation_mm"][2] = None  # an undetermined component is left out
    c = handeye.compare(d, new.to_dict())
    assert c.total.dof == 11 and any("X.tz" in n for n in c.notes)


def test_errors_at_the_door(pair):
    d, old, new = pair
    e2h = old.to_dict()
    e2h["setup"] = "eye-to-hand"
    with pytest.raises(handeye.InputError, match="eye-in-hand and NEW is eye-to-hand"):
        handeye.compare(old, e2h)
    other = new.to_dict()
    other["X"]["child"] = "camera_link"
    with pytest.raises(handeye.InputError, match="different frames"):
        handeye.compare(old.to_dict(), other)
    tsai = handeye.calibrate(d.T_base_gripper, d.T_cam_target, method="tsai")
    with pytest.raises(handeye.InputError, match="no uncertainty"):
        handeye.compare(tsai, new)
    with pytest.raises(handeye.InputError, match="no uncertainty"):
        handeye.compare(tsai.to_dict(), new.to_dict())
    with pytest.raises(handeye.InputError, match=r"not a handeye result \(no 'X.matrix'\)"):
        handeye.compare({"setup": "eye-in-hand"}, new)
    bad = old.to_dict()
    bad["X"]["matrix"] = [[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 2, 0], [0, 0, 0, 1]]
    with pytest.raises(handeye.InputError, match=r"OLD: X\.matrix"):
        handeye.compare(bad, new)
    with pytest.raises(handeye.InputError, match="alpha"):
        handeye.compare(old, new, alpha=1.5)


def test_cli_exit_codes(tmp_path, capsys):
    assert main(["simulate", "-o", str(tmp_path / "s"), "--seed", "4", "--poses", "30"]) == 0
    a, b = tmp_path / "a.json", tmp_path / "b.json"
    robot, camera = str(tmp_path / "s/robot.csv"), str(tmp_path / "s/camera.csv")
    assert main(["calibrate", "--robot", robot, "--camera", camera, "-o", str(a)]) == 0
    result = json.loads(a.read_text())
    assert len(result["covariance"]["matrix"]) == 12 and result["covariance"]["units"] == "rad, m"
    capsys.readouterr()
    assert main(["compare", str(a), str(a)]) == 0
    assert "same rig" in capsys.readouterr().out
    b.write_text(json.dumps(moved_dict(result, dt_m=(0.005, 0.0, 0.0))))
    assert main(["compare", str(a), str(b)]) == 1
    out = capsys.readouterr().out
    assert "MOVED" in out and "the camera (X) moved by 5.00 mm" in out
    assert main(["compare", str(a), str(b), "--json"]) == 1
    assert json.loads(capsys.readouterr().out)["moved"] is True
    (tmp_path / "c.json").write_text('{"poses": []}')
    assert main(["compare", str(a), str(tmp_path / "c.json")]) == 2
    assert "c.json: not a handeye result" in capsys.readouterr().err
    assert main(["compare", str(a), str(tmp_path / "missing.json")]) == 2
    assert "missing.json: no such file" in capsys.readouterr().err
    (tmp_path / "d.json").write_text("{not json")
    assert main(["compare", str(a), str(tmp_path / "d.json")]) == 2
    assert "d.json line 1: not valid JSON" in capsys.readouterr().err


def test_the_benchmark_runs():
    from test_benchmarks import run_benchmark

    out = run_benchmark("compare.py", "--smoke")
    assert "| simulate, camera 0.1 deg / 1 mm | estimated |" in out and "| real arms" in out, out
