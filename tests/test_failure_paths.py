"""Issue 10 (items 3, 4, 9, 13, 15): every failure path of the pose pipeline is a named error
(API) and a documented exit code (CLI), a failed fit never looks like success, printed rotation
matrices follow one policy, and the messages speak the caller's language."""

import dataclasses

import numpy as np
import pytest

import handeye
import handeye.report
from handeye.calibration import FAILED_ROTATION_DEG, fit_failure
from handeye.cli import main
from handeye.errors import CalibrationFailedError, DegenerateMotionError, InputError
from handeye.geometry import matrix_from_rotvec, transform_from, transform_inverse
from handeye.io import write_poses
from handeye.sim import Noise, simulate

SETUPS = ["eye-in-hand", "eye-to-hand"]


def run(capsys, *argv):
    code = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


def files(tmp_path, G, C):
    write_poses(tmp_path / "robot.csv", G)
    write_poses(tmp_path / "camera.csv", C)
    return ["--robot", tmp_path / "robot.csv", "--camera", tmp_path / "camera.csv"]


def pure_translations(setup, seed, n=12):
    """Robot poses that only translate (identity rotations) and the camera poses they give."""
    d = simulate(n, setup=setup, rng=seed)
    t = np.random.default_rng(seed).uniform(-0.3, 0.3, (n, 3))
    G = transform_from(np.broadcast_to(np.eye(3), (n, 3, 3)), t)
    if setup == "eye-in-hand":
        return G, transform_inverse(d.X) @ transform_inverse(G) @ d.Y
    return G, transform_inverse(d.Y) @ G @ d.X


# item 3: each case at its cause -------------------------------------------------------------


def test_a_huge_translation_is_refused_at_the_door(tmp_path, capsys):
    d = simulate(10, rng=1)
    G = d.T_base_gripper.copy()
    G[3, 0, 3] = 1e300
    with pytest.raises(InputError, match=r"T_base_gripper\[3\]: translation \[1e\+300, .*1e\+06 m"):
        handeye.calibrate(G, d.T_cam_target)
    G[3, 0, 3] = 2e6  # beyond the bound, still finite everywhere downstream: refused too
    with pytest.raises(InputError, match=r"T_base_gripper\[3\]"):
        handeye.calibrate(G, d.T_cam_target)
    argv = files(tmp_path, d.T_base_gripper, d.T_cam_target)
    robot = (tmp_path / "robot.csv").read_text().splitlines()
    robot[4] = "1e300" + robot[4][robot[4].index(",") :]  # pose 3 (after the header)
    (tmp_path / "robot.csv").write_text("\n".join(robot) + "\n")
    for command in ("calibrate", "check"):
        code, _, err = run(capsys, command, *argv)
        assert code == 2 and "beyond 1e+06 m" in err and "Traceback" not in err


@pytest.mark.parametrize("n", [1, 2])
def test_too_few_poses_say_how_many_and_why(tmp_path, capsys, n):
    d = simulate(5, rng=1)
    G, C = d.T_base_gripper[:n], d.T_cam_target[:n]
    with pytest.raises(InputError, match=f"at least 3 poses are needed, got {n}: .*two motions"):
        handeye.calibrate(G, C)
    for command in ("calibrate", "check"):
        code, _, err = run(capsys, command, *files(tmp_path, G, C))
        assert code == 2 and "at least 3 poses are needed" in err, err


@pytest.mark.parametrize("setup", SETUPS)
def test_pure_translations_name_the_rotation_of_X(tmp_path, capsys, setup):
    for seed in range(4):  # seeds 0, 2 and 3 ended in "Eigenvalues did not converge"
        G, C = pure_translations(setup, seed)
        with pytest.raises(DegenerateMotionError, match="every motion is a pure translation") as e:
            handeye.calibrate(G, C, setup=setup)
        assert "rotation of X is unobservable" in str(e.value) and "Add motions" in str(e.value)
        assert e.value.unobservable == ["rotation", "translation"]
    code, _, err = run(capsys, "calibrate", *files(tmp_path, G, C), "--setup", setup)
    assert code == 1 and "pure translation" in err


def test_identical_poses_and_a_repeated_one():
    d = simulate(10, rng=1)
    G, C = d.T_base_gripper, d.T_cam_target
    with pytest.raises(DegenerateMotionError, match="pure translation"):
        handeye.calibrate(np.repeat(G[:1], 10, axis=0), np.repeat(C[:1], 10, axis=0))
    G2, C2 = G.copy(), C.copy()
    G2[5], C2[5] = G2[4], C2[4]
    cal = handeye.calibrate(G2, C2)
    assert cal.residuals.translation_rms_mm < 5 and cal.inliers.all()
    three = handeye.calibrate(G[:3], C[:3])
    assert three.residuals.translation_rms_mm < 5


def test_a_single_nan_is_the_validations_error():
    d = simulate(10, rng=1)
    G = d.T_base_gripper.copy()
    G[2, 1, 2] = np.nan
    with pytest.raises(InputError, match=r"T_base_gripper\[2\] has a non-finite entry \(nan"):
        handeye.calibrate(G, d.T_cam_target)


@pytest.mark.parametrize(
    "levels", [(1, 1, 1, 5e-307), (1e300,) * 4, (1, 1, 1, 1e-9), (100, 1, 1, 1), (1, 1, 1, 1e4)]
)
def test_noise_levels_beyond_any_robot_or_camera_are_refused(tmp_path, capsys, levels):
    d = simulate(8, rng=8, setup="eye-to-hand")
    noise = handeye.NoiseModel.from_degrees_mm(*levels)
    with pytest.raises(InputError, match=r"noise level .* is outside"):  # a LinAlgError before
        handeye.calibrate(d.T_base_gripper, d.T_cam_target, setup="eye-to-hand", noise=noise)
    argv = [*files(tmp_path, d.T_base_gripper, d.T_cam_target), "--setup", "eye-to-hand"]
    code, _, err = run(capsys, "calibrate", *argv, "--noise", ",".join(map(str, levels)))
    assert code == 2 and "noise level" in err  # the CLI checks the upper bounds first


# item 4: failed fits ------------------------------------------------------------------------


def shuffled(seed=0):
    d = simulate(20, rng=seed)
    p = np.random.default_rng(seed).permutation(20)
    return d.T_base_gripper, d.T_cam_target[p]


def still_robot(seed=0):
    d = simulate(20, rng=seed)
    G = d.T_base_gripper.copy()
    G[:, :3, 3] = 0.0
    return G, d.T_cam_target


@pytest.mark.parametrize("case", [shuffled, still_robot])
def test_a_failed_fit_is_an_error_unless_forced(tmp_path, capsys, case):
    G, C = case()
    with pytest.raises(CalibrationFailedError, match=r"the fit failed: .*force=True") as e:
        handeye.calibrate(G, C)
    assert e.value.reasons and e.value.figures["translation_rms_mm"] > 100
    forced = handeye.calibrate(G, C, force=True)
    assert any(w.startswith("the fit failed (forced)") for w in forced.warnings)
    argv = [*files(tmp_path, G, C), "-o", tmp_path / "r.json"]
    code, _, err = run(capsys, "calibrate", *argv)
    assert code == 1 and "--force returns" in err and "force=True" not in err
    assert not (tmp_path / "r.json").exists()
    code, out, _ = run(capsys, "calibrate", *argv, "--force")
    assert code == 0 and "the fit failed (forced)" in out and (tmp_path / "r.json").exists()


def test_shuffled_stamps_fail_on_rotation():
    G, C = shuffled()
    reasons, figures = fit_failure(handeye.calibrate(G, C, force=True))
    assert figures["rotation_rms_deg"] > 10 * FAILED_ROTATION_DEG
    assert "rotation residuals" in reasons[0]


@pytest.mark.parametrize("setup", SETUPS)
def test_no_false_alarm_on_clean_and_noisy_simulations(setup):
    regimes = [
        Noise.none(),
        Noise.typical(),
        Noise(0.1, 1.0, 0.5, 5.0),
        Noise(0.25, 2.5, 0.25, 2.5),
    ]
    for seed, noise in enumerate(regimes):
        for n, spread in ((5, 40.0), (20, 10.0)):
            d = simulate(n, setup=setup, rng=seed, noise=noise, spread_deg=spread)
            cal = handeye.calibrate(d.T_base_gripper, d.T_cam_target, setup=setup)
            assert fit_failure(cal) is None


# item 9: printed rotation matrices ----------------------------------------------------------


def test_six_decimal_rotation_matrices_are_accepted_and_projected():
    d = simulate(15, rng=4)
    G, C = np.round(d.T_base_gripper, 6), np.round(d.T_cam_target, 6)
    defect = np.abs(np.swapaxes(G[:, :3, :3], 1, 2) @ G[:, :3, :3] - np.eye(3)).max()
    assert 1e-6 < defect < 1e-5  # as printed data are (refused before)
    cal = handeye.calibrate(G, C)
    R = cal.T_base_gripper[:, :3, :3]
    assert np.abs(np.swapaxes(R, 1, 2) @ R - np.eye(3)).max() <= 1e-6
    assert any("replaced by the nearest rotation" in w for w in cal.warnings)
    closed = handeye.calibrate(G, C, method="tsai")
    assert any("replaced by the nearest rotation" in w for w in closed.warnings)
    exact = handeye.calibrate(d.T_base_gripper, d.T_cam_target)
    assert not any("nearest rotation" in w for w in exact.warnings)
    bad = d.T_base_gripper.copy()
    bad[2, :3, :3] = bad[2, :3, :3] @ (np.eye(3) + 2e-3 * np.diag([1.0, -1.0, 0.0]))
    with pytest.raises(InputError, match=r"T_base_gripper\[2\]: rotation part is not orthonormal"):
        handeye.calibrate(bad, d.T_cam_target)


def test_the_api_and_the_files_repair_printed_rotations_alike():
    from handeye.io import formats
    from handeye.validation import REPAIR_ATOL, ROTATION_ATOL

    assert formats.REPAIR_ATOL == REPAIR_ATOL and formats.ROTATION_ATOL == ROTATION_ATOL


# item 13: the caller's words ----------------------------------------------------------------


def test_messages_speak_the_language_of_their_caller(tmp_path, capsys):
    d = simulate(15, rng=2)
    G = d.T_base_gripper.copy()
    G[:, :3, 3] *= 1000.0  # robot file in millimetres read as metres
    with pytest.raises(handeye.ConventionError, match="fix_conventions=True") as e:
        handeye.calibrate(G, d.T_cam_target)
    assert "--fix-conventions" not in str(e.value) and "divide them by 1000" in str(e.value)
    argv = files(tmp_path, G, d.T_cam_target)
    code, _, err = run(capsys, "calibrate", *argv)
    assert code == 2 and "Give --fix-conventions" in err and "fix_conventions=True" not in err
    assert "--robot-units mm" in err and "divide them" not in err
    code, out, _ = run(capsys, "check", *argv)
    assert code == 1 and "fix: give --robot-units mm" in out and "divide them" not in out
    code, _, _ = run(capsys, "check", *argv, "--robot-units", "mm")
    assert code == 0  # the fix it names works


# item 15 and frame names ----------------------------------------------------------------------


def test_the_repr_is_one_short_line_and_print_the_summary():
    d = simulate(10, rng=0)
    cal = handeye.calibrate(d.T_base_gripper, d.T_cam_target)
    text = repr(cal)
    assert "\n" not in text and len(text) < 200, text
    assert text.startswith("<Calibration eye-in-hand, method auto, 10 of 10 poses")
    t = 1e3 * cal.X[:3, 3]
    assert f"X.t = [{t[0]:.2f}, {t[1]:.2f}, {t[2]:.2f}] mm" in text
    assert str(cal).startswith("handeye calibration (eye-in-hand, method auto)")


def test_the_report_package_exports_only_its_public_names():
    import types

    names = {
        k
        for k, v in vars(handeye.report).items()
        if not k.startswith("_") and not isinstance(v, types.ModuleType)
    }
    assert names == set(handeye.report.__all__)


@pytest.mark.parametrize("field", [f.name for f in dataclasses.fields(handeye.Frames)])
def test_frames_check_their_names(field):
    with pytest.raises(InputError, match=f"Frames.{field}: .* is not a valid frame name"):
        handeye.Frames(**{field: 'tool0""";import os;os.system("x");"""'})
    assert getattr(handeye.Frames(**{field: "robot1/tool0"}), field) == "robot1/tool0"


def test_a_rotation_is_not_mistaken_for_pure_translation():
    d = simulate(10, rng=3)
    G = d.T_base_gripper.copy()
    G[:, :3, :3] = matrix_from_rotvec([0.0, 0.0, 0.2])  # one orientation, then two tilts
    G[3, :3, :3] = matrix_from_rotvec([0.4, 0.0, 0.0])
    with pytest.raises(handeye.HandEyeError):  # inconsistent with C, but not "pure translation"
        try:
            handeye.calibrate(G, d.T_cam_target)
        except DegenerateMotionError as e:
            assert "pure translation" not in str(e)
            raise


def test_five_poses_four_of_them_outliers_never_look_like_success():
    for seed in range(8):  # before: seeds 3 and 5 returned a wrong X with exit 0
        d = simulate(5, rng=seed, outlier_fraction=0.8)
        with pytest.raises((CalibrationFailedError, handeye.ConventionError)) as e:
            handeye.calibrate(d.T_base_gripper, d.T_cam_target)
        if isinstance(e.value, handeye.ConventionError):  # no unit factor: the pairing named
            assert "paired with the wrong robot poses" in str(e.value)
