"""``calibrate_from_images(..., joints=, kinematics=)``: the robot's link model in the image
pipeline, on a rendered set of a simulated UR5e with realistic link errors (clean 1024x768 images
of a 9x6 board, so the camera is nearly exact and the robot's error dominates): the result carries
the choice, ``robot_model="poses"`` is bit for bit the result without joints, the link model moves
X toward the effective truth ``R X``, bad joint readings fail at the door naming the pose, and
``handeye calibrate --images --joints`` end to end."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from handeye import io
from handeye.cli import main
from handeye.errors import InputError
from handeye.geometry import rotation_distance, translation_distance
from handeye.sim.arms import ARMS, ArmErrors, board_visible, render_arm_images, simulate_arm

pytest.importorskip("cv2")

BOARD = "chessboard:9x6:0.025"


@pytest.fixture(scope="module")
def rendered(tmp_path_factory: pytest.TempPathFactory) -> Any:
    """10 clean views of a UR5e (seed 1) with realistic link errors, their detections."""
    from handeye.sim.images import ImageNoise
    from handeye.vision import detect_board

    d = simulate_arm("ur5e", 10, errors=ArmErrors.realistic(), rng=1, visible=board_visible(BOARD))
    folder = tmp_path_factory.mktemp("arm-images")
    rs = render_arm_images(folder, d, BOARD, rng=1, image_noise=ImageNoise.none())
    io.write_joints(folder / "joints.csv", ARMS["ur5e"].chain().joint_names, d.joint_readings)
    return rs, detect_board(folder, BOARD, workers=1)


@pytest.fixture(scope="module")
def results(rendered: Any) -> dict[str, Any]:
    """The calibration without joints and with them (``robot_model="auto"``)."""
    from handeye.vision import calibrate_from_images

    rs, dets = rendered
    G = rs.data.T_base_gripper
    chain = ARMS["ur5e"].chain()
    return {
        "none": calibrate_from_images(G, dets, BOARD),
        "auto": calibrate_from_images(
            G, dets, BOARD, joints=rs.data.joint_readings, kinematics=chain
        ),
    }


def errors(X: np.ndarray, truth: np.ndarray) -> tuple[float, float]:
    """(mm, deg) of X from the truth."""
    mm = 1e3 * float(translation_distance(X, truth))
    return mm, float(np.degrees(rotation_distance(X[:3, :3], truth[:3, :3])))


def test_the_result_carries_the_robot_model(results: dict[str, Any]) -> None:
    cal = results["auto"]
    record = cal.robot_model
    assert record is not None and record.mode == "auto"
    assert record.chosen.startswith("links") and record.n == 10
    assert len(record.link_errors) == len(ARMS["ur5e"].chain().joint_names) - 1
    d = cal.to_dict()
    assert d["robot_model"]["chosen"] == record.chosen  # top level, as for pose results
    assert "robot_model" not in results["none"].to_dict()
    # the robot poses of the result are the corrected flange poses, and the images' records
    # hold them: the corners through the chain from them are the result's figure
    G = cal.T_base_gripper
    assert not np.allclose(G, results["none"].T_base_gripper, atol=1e-6)
    used = [r.T_base_gripper for r in cal.images if r.used]
    np.testing.assert_array_equal(np.stack(used), G)
    # the corrected poses fit the corners: far below the poses as reported (the test can fail)
    assert cal.reprojection_rms_px < 0.5 * results["none"].reprojection_rms_px


def test_poses_forced_is_bit_for_bit_the_result_without_joints(rendered, results) -> None:
    from handeye.vision import calibrate_from_images

    rs, dets = rendered
    chain = ARMS["ur5e"].chain()
    q = rs.data.joint_readings
    forced = calibrate_from_images(
        rs.data.T_base_gripper, dets, BOARD, joints=q, kinematics=chain, robot_model="poses"
    )
    plain = results["none"]
    assert forced.robot_model is not None and forced.robot_model.chosen == "poses"
    np.testing.assert_array_equal(forced.X, plain.X)
    np.testing.assert_array_equal(forced.Y, plain.Y)
    np.testing.assert_array_equal(forced.covariance_X, plain.covariance_X)
    assert forced.reprojection_rms_px == plain.reprojection_rms_px
    a, b = forced.to_dict(), plain.to_dict()
    assert a.pop("robot_model")["mode"] == "poses"
    assert json.dumps(a, sort_keys=True) == json.dumps(b, sort_keys=True)


def test_the_link_model_moves_X_toward_the_effective_truth(rendered, results) -> None:
    """The part of the arm's error no data separates from X stays in X (``effective_X``); the
    rest, the link errors, the link model removes: X moves toward ``R X``."""
    rs, _ = rendered
    before = errors(results["none"].X, rs.effective_X)
    after = errors(results["auto"].X, rs.effective_X)
    assert after[0] < 0.5 * before[0], (before, after)
    assert after[1] < 0.75 * before[1], (before, after)
    assert after[0] < 0.4  # mm: the camera is nearly exact


def test_bad_joints_fail_at_the_door(rendered) -> None:
    from handeye.vision import calibrate_from_images

    rs, dets = rendered
    chain = ARMS["ur5e"].chain()
    G, q = rs.data.T_base_gripper, rs.data.joint_readings

    def run(**kw: Any) -> None:
        calibrate_from_images(G, dets, BOARD, **kw)

    with pytest.raises(InputError, match="joints= and kinematics= go together"):
        run(joints=q)
    with pytest.raises(InputError, match=r"joints must be \(10, 6\).*got shape \(9, 6\)"):
        run(joints=q[:9], kinematics=chain)
    bad = q.copy()
    bad[3, 2] = np.nan
    with pytest.raises(InputError, match=r"^joints: pose 3, joint_3 is nan \(robot pose k"):
        run(joints=bad, kinematics=chain)
    with pytest.raises(InputError, match=r"^joints: pose 0: .*pair with image k\)$"):
        run(joints=np.degrees(q), kinematics=chain)
    moved = q.copy()
    moved[4, 0] += 0.01  # 0.57 deg on the base joint of image 4
    with pytest.raises(InputError, match=r"joints: pose 4: the forward kinematics"):
        run(joints=moved, kinematics=chain)
    with pytest.raises(InputError, match="needs method='auto'"):
        run(joints=q, kinematics=chain, method="tsai")
    with pytest.raises(InputError, match="unknown robot_model"):
        run(joints=q, kinematics=chain, robot_model="link")


def test_cli_images_with_joints_end_to_end(rendered, results, tmp_path: Path, capsys) -> None:
    rs, _ = rendered
    folder = rs.folder
    out = tmp_path / "result.json"
    argv = ["calibrate", "--robot", str(rs.robot_path), "--images", str(folder)]
    argv += ["--board", BOARD, "--joints", str(folder / "joints.csv"), "--arm", "ur5e"]
    assert main([*argv, "--no-cache", "--quiet", "-o", str(out)]) == 0, capsys.readouterr().err
    d = json.loads(out.read_text())
    expected = results["auto"]
    assert d["robot_model"]["chosen"] == expected.robot_model.chosen
    assert d["inputs"]["kinematics"] == ARMS["ur5e"].chain().name
    np.testing.assert_allclose(d["X"]["matrix"], expected.X, atol=1e-9)
    # the joints alone: the robot poses are their forward kinematics (the reported ones here)
    alone = [a for a in argv if a not in ("--robot", str(rs.robot_path))]
    assert main([*alone, "--no-cache", "--quiet", "-o", str(out)]) == 0, capsys.readouterr().err
    d = json.loads(out.read_text())
    assert d["robot_model"]["chosen"] == expected.robot_model.chosen
    np.testing.assert_allclose(d["X"]["matrix"], expected.X, atol=1e-6)
    # a reading off its pose is named by its file line and image
    lines = (folder / "joints.csv").read_text().splitlines(keepends=True)
    values = lines[3].rstrip("\n").split(",")
    values[0] = repr(float(values[0]) + 0.01)
    lines[3] = ",".join(values) + "\n"
    bad = tmp_path / "joints.csv"
    bad.write_text("".join(lines))
    argv[argv.index(str(folder / "joints.csv"))] = str(bad)
    assert main([*argv, "--no-cache", "--quiet"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "(image 2; joints:" in err, err


def test_the_link_errors_share_is_in_the_interval(rendered, results) -> None:
    """The refinement on the corners holds the link errors at their pose-level estimate: the
    interval of X gets their share ``G_img C_E G_img^T``, with ``G_img`` (the corner
    refinement's sensitivity to the link errors, from its normal equations) checked against
    refits of the corners under perturbed link errors (noise levels held), in a few
    directions."""
    import copy

    from handeye.estimation.engine import SE3Block, State, least_squares, retract
    from handeye.geometry import rotvec_from_matrix
    from handeye.robot_model import corner_sensitivity

    rs, _ = rendered
    cal = results["auto"]
    record, fit, u = cal.robot_model, cal.fit, cal.calibration.uncertainty
    assert record is not None and record.errors is not None and fit is not None and u is not None
    assert record.link_share is not None and record.link_share_included
    assert record.errors_covariance is not None
    # with the joints, the images' floored jackknife whatever the adequacy test says
    assert u.kind == "jackknife" and "floored at the linearised covariance" in (u.note or "")
    floor = u.jackknife_X - u.linearised_X
    assert np.linalg.eigvalsh(0.5 * (floor + floor.T)).min() > -1e-12 * np.abs(floor).max()
    np.testing.assert_allclose(cal.covariance_X, u.jackknife_X + record.link_share[:6, :6])
    # the share is a real part of the interval here: the camera is nearly exact
    assert np.trace(record.link_share[3:6, 3:6]) > 0.2 * np.trace(cal.covariance_X[3:6, 3:6])
    assert "link errors" in (u.note or "")
    assert cal.to_dict()["robot_model"]["link_share"]["included"] is True
    chain = ARMS["ur5e"].chain()
    q = rs.data.joint_readings[[i for i, r in enumerate(cal.images) if r.used]]
    G = corner_sensitivity(fit, chain, q, record.errors)
    k, h = chain.dof - 1, 1e-6
    blocks, origin = tuple(SE3Block() for _ in range(k)), State(tuple(record.errors))
    problem, sol = fit.problem, fit.solution
    assert problem is not None and sol is not None

    def refit(E: np.ndarray) -> np.ndarray:
        held = copy.copy(problem)
        held.estimate_pixels = held.estimate_robot = False
        held.sigma = problem.sigma.copy()
        if held.adjust_robot:
            held.Gt, state = chain.forward(q, E), sol.state
        else:
            state = State(sol.state.globals, chain.forward(q, E))
        X = least_squares(held, state, tolerance=1e-14).state.globals[0]
        return np.asarray(X)

    for c in (0, 4, 9, 14, 21, 27):  # rotations and translations of several links
        moved = []
        for sign in (1.0, -1.0):
            step = np.zeros(6 * k)
            step[c] = sign * h
            moved.append(refit(np.array(retract(blocks, origin, step, None).globals)))
        Xp, Xm = moved
        numeric = np.r_[rotvec_from_matrix(Xp[:3, :3] @ Xm[:3, :3].T), Xp[:3, 3] - Xm[:3, 3]]
        np.testing.assert_allclose(numeric / (2 * h), G[:6, c], atol=2e-3 * np.abs(G).max())


def test_the_link_errors_covariance_is_their_estimates_scatter(rendered) -> None:
    """The link errors' covariance that the share carries (``link_estimate_covariance``) is
    their estimate's scatter over the poses floored at the linearised covariance: never below
    the linearised one, and, unlike it, not shrunk by camera levels set too small (the
    whitened rows grow with them, the scatter they show does not), so an interval that holds
    the link errors at their estimate is not narrower than what the data show."""
    from dataclasses import replace

    import handeye
    from handeye.estimation.kinematics import (
        choose_robot_model,
        link_covariance,
        pose_sensitivity,
    )
    from handeye.robot_model import link_estimate_covariance

    rs, _ = rendered
    d, chain = rs.data, ARMS["ur5e"].chain()
    start = handeye.calibrate(d.T_base_gripper, d.T_cam_target)
    assert start.noise is not None
    m = start.noise.model
    levels = (m.camera_rotation, m.camera_translation)
    args = (chain, d.joint_readings, d.T_cam_target, "eye-in-hand")
    fit = choose_robot_model(*args, start.X, start.Y, levels).fits["links"]
    small = replace(fit, levels=(fit.levels[0] / 2, fit.levels[1] / 2))
    G = pose_sensitivity(*args, fit.X, fit.Y, fit.levels, fit.errors)[:6]

    def share(C: np.ndarray) -> float:  # what the link errors add to the variance of X
        return float(np.trace(G @ C @ G.T))

    floored, linear = link_estimate_covariance(*args, fit), link_covariance(*args, fit)
    gap = floored - linear
    assert np.min(np.linalg.eigvalsh((gap + gap.T) / 2)) > -1e-9 * np.max(np.abs(linear))
    ratio_floored = share(link_estimate_covariance(*args, small)) / share(floored)
    ratio_linear = share(link_covariance(*args, small)) / share(linear)
    assert ratio_linear < 0.6 < 0.7 < ratio_floored, (ratio_linear, ratio_floored)
