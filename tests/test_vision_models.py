"""The corner model of calibrate_from_images: chosen by held-out images, its adequacy, the board
scale, the uncertainty over images and the failed-fit check (projected corners, no rendering)."""

from __future__ import annotations

import numpy as np
import pytest

from handeye.errors import CalibrationFailedError
from handeye.estimation.reprojection import leave_one_image_out
from handeye.geometry import translation_distance
from handeye.geometry.camera import project
from handeye.sim import Noise, simulate
from handeye.sim.images import board_frame
from handeye.vision import Detection, parse_board
from handeye.vision.models import floored_jackknife, image_adequacy_bound
from handeye.vision.pipeline import calibrate_from_images
from test_vision_pipeline import CAMERA, DIST, SIZE, K, synthetic

pytest.importorskip("cv2")
BOARD = parse_board("chessboard:8x5:0.02")


def scaled_board_views(factor: float, seed: int, n: int = 12, robot=(0.005, 0.02)):
    """Corners of a board ``factor`` times the SPEC's size (a square size given wrong), seen
    along a simulated trajectory with 0.1 px noise: the robot poses, the detections (labelled
    with the SPEC) and the true X."""
    true = parse_board(f"chessboard:8x5:{0.02 * factor}")
    d = simulate(n, rng=seed, noise=Noise(*robot, 0.0, 0.0))
    rng = np.random.default_rng(seed)
    dets = []
    for k, T in enumerate(d.true_T_cam_target @ board_frame(true)):
        uv = project(true.object_points @ T[:3, :3].T + T[:3, 3], K, DIST)
        uv = uv + rng.normal(0.0, 0.1, uv.shape)
        dets.append(Detection(f"v{k:02d}.png", BOARD.spec, True, uv, BOARD.ids, SIZE))
    return d.T_base_gripper, dets, d.X


def test_a_board_scale_off_is_chosen_and_estimated() -> None:
    """A board 3% larger than its SPEC: the scale candidate predicts the held-out images better,
    is chosen, and is estimated within its sigma; X's translation is better for it."""
    G, dets, X = scaled_board_views(1.03, seed=4)
    cal = calibrate_from_images(G, dets, BOARD, intrinsics=CAMERA)
    scale = cal.calibration.scale
    assert scale is not None and scale.source == "estimated" and scale.std is not None
    assert abs(scale.value - 1.03) < max(4 * scale.std, 1e-3)
    assert cal.model_choice is not None and "scale estimated" in cal.model_choice.chosen
    fixed = calibrate_from_images(G, dets, BOARD, intrinsics=CAMERA, scale="fixed")
    assert translation_distance(cal.X, X) < 0.5 * translation_distance(fixed.X, X)
    d = cal.to_dict()
    assert d["scale"]["source"] == "estimated"
    assert "scale estimated" in d["diagnostics"]["refinement"]["model_selection"]["chosen"]


def test_without_a_scale_error_the_scale_is_held() -> None:
    G, dets, _ = scaled_board_views(1.0, seed=5)
    cal = calibrate_from_images(G, dets, BOARD, intrinsics=CAMERA)
    assert cal.calibration.scale is not None and cal.calibration.scale.source == "fixed"
    assert cal.fit is not None and cal.fit.scale == 1.0
    with pytest.raises(Exception, match="scale must be"):
        calibrate_from_images(G, dets, BOARD, intrinsics=CAMERA, scale="yes")


def test_the_one_step_leave_one_out_matches_refits() -> None:
    """The one-step held-out figures and changes of X, Y and the intrinsics match refits
    without each image (the choice and the jackknife rest on them)."""
    G, dets, _, _, _ = synthetic(BOARD, "eye-in-hand", seed=6, n=12)
    cal = calibrate_from_images(
        G, dets, BOARD, robot_noise="fixed", scale="fixed", refine_intrinsics=True
    )
    assert cal.fit is not None
    one_step, exact = leave_one_image_out(cal.fit), leave_one_image_out(cal.fit, exact=True)
    np.testing.assert_allclose(one_step.squared_px, exact.squared_px, rtol=0.05)
    spread = np.std(exact.steps, axis=0)
    assert np.all(np.abs(one_step.steps - exact.steps) <= 0.1 * spread + 1e-9)


def test_adequacy_with_the_right_model_and_with_robot_error() -> None:
    """Exact robot poses and the robot held exact: the chain's corners are what their PnP fit
    predicts, the linearised covariance is kept. A robot 0.05 deg / 0.3 mm off per pose, held
    exact: the model does not fit, a warning names the figure, and the 1-sigma are the
    jackknife over the images (never below the linearised)."""
    G, dets, _ = scaled_board_views(1.0, seed=7, n=16, robot=(0.0, 0.0))
    exact = calibrate_from_images(G, dets, BOARD, intrinsics=CAMERA, robot_noise="fixed")
    assert exact.adequacy is not None and exact.adequacy.adequate
    assert 0.8 < exact.adequacy.ratio < 1.2
    u = exact.calibration.uncertainty
    assert u is not None and u.over == "images" and u.kind == "linearised" and u.n == 16
    assert not any("does not fit" in w for w in exact.warnings)
    G, dets, _ = scaled_board_views(1.0, seed=7, n=16, robot=(0.05, 0.3))
    off = calibrate_from_images(G, dets, BOARD, intrinsics=CAMERA, robot_noise="fixed")
    assert off.adequacy is not None and not off.adequacy.adequate
    assert any("the corner model does not fit" in w and "ratio" in w for w in off.warnings)
    u = off.calibration.uncertainty
    assert u is not None and u.kind == "jackknife" and u.statistic > u.bound
    assert u.linearised_X is not None and off.covariance_X is not None
    assert np.all(np.diag(off.covariance_X) >= np.diag(u.linearised_X) * (1 - 1e-9))
    d = off.to_dict()
    assert d["uncertainty"]["kind"] == "jackknife"
    assert d["uncertainty"]["adequacy"]["over"] == "images"
    assert d["reprojection_px"]["adequacy"]["adequate"] is False
    assert "model adequacy" in str(off) and "does not fit" in str(off)


def test_the_floored_jackknife_never_narrows() -> None:
    rng = np.random.default_rng(0)
    A = rng.normal(size=(6, 6))
    C_L = A @ A.T + np.eye(6)
    B = rng.normal(size=(6, 3))
    C_J = B @ B.T  # rank 3: below C_L in three directions
    C = floored_jackknife(C_L, C_J)
    assert np.linalg.eigvalsh(C - C_L).min() > -1e-9
    assert np.linalg.eigvalsh(C - C_J).min() > -1e-9
    np.testing.assert_allclose(floored_jackknife(C_L, 3 * C_L), 3 * C_L, rtol=1e-9)
    assert image_adequacy_bound(8) > image_adequacy_bound(28) > 1.0


def test_the_floor_holds_across_units() -> None:
    """Parameters of other units (metres with variances near 1e-8 m^2 beside pixels of 1e2 px^2,
    as X's translation beside the intrinsics): no direction passes for null, so the floored
    covariance is at least the jackknife and the linearised one on every axis."""
    rng = np.random.default_rng(1)
    units = np.array([1e-4] * 6 + [10.0] * 4)
    A = rng.normal(size=(10, 10))
    C_L = (A @ A.T + np.eye(10)) * np.outer(units, units)
    B = rng.normal(size=(10, 10))
    C_J = (B @ B.T) * np.outer(units, units) * 50.0
    C = floored_jackknife(C_L, C_J)
    assert np.all(np.diag(C) >= np.diag(C_J) * (1 - 1e-9))
    assert np.all(np.diag(C) >= np.diag(C_L) * (1 - 1e-9))
    w = np.linalg.eigvalsh((C - C_J) / np.outer(units, units))
    assert w.min() > -1e-9


def test_a_fit_far_beyond_the_pnp_error_is_not_returned_silently() -> None:
    """Robot poses of another trajectory (each image paired with the wrong pose): the corners
    through the chain are tens of times their PnP error; CalibrationFailedError, or with
    ``force`` the result with a warning."""
    G, dets, _ = scaled_board_views(1.0, seed=8, n=12)
    other = simulate(12, rng=99).T_base_gripper
    wrong = G.copy()
    wrong[:, :3, 3] = other[:, :3, 3]  # the rotations kept: the motions still rotate alike
    with pytest.raises(CalibrationFailedError, match="PnP"):
        calibrate_from_images(wrong, dets, BOARD, intrinsics=CAMERA, robot_noise="fixed")
    forced = calibrate_from_images(
        wrong, dets, BOARD, intrinsics=CAMERA, robot_noise="fixed", force=True
    )
    assert any(w.startswith("the fit failed (forced)") for w in forced.warnings)
