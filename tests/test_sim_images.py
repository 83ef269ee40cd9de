"""Rendered image sets: the files, the truth, the corners, and the whole pipeline on them."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from handeye import io
from handeye.errors import InputError
from handeye.geometry import rotation_distance, rotvec_from_matrix, translation_distance
from handeye.sim import Noise
from handeye.sim.images import ImageNoise, render_camera_view, render_image_set
from handeye.vision import Intrinsics, detect_board, parse_board, read_intrinsics
from handeye.vision.pipeline import calibrate_from_images

cv2 = pytest.importorskip("cv2")

CHESSBOARD = "chessboard:8x5:0.02"
CHARUCO = "charuco:6x5:0.024:0.018:DICT_4X4_50"
SETUPS = ["eye-in-hand", "eye-to-hand"]
#: chi-square(6) 99.9% quantile, square-rooted: the bound on an X error's Mahalanobis distance.
MAHALANOBIS_BOUND = np.sqrt(22.46)


def corner_errors(rendered, detections) -> np.ndarray:
    return np.concatenate(
        [
            np.linalg.norm(d.image_points - c[d.ids], axis=1)
            for d, c in zip(detections, rendered.corners, strict=True)
            if d.found
        ]
    )


def test_the_files_and_the_truth(rendered_set) -> None:
    rs = rendered_set
    names = sorted(p.name for p in rs.folder.iterdir())
    images = [f"image_{k:03d}.png" for k in range(8)]
    assert names == [*images, "intrinsics.json", "robot.csv", "truth.json"]
    np.testing.assert_allclose(io.read_poses(rs.robot_path).poses, rs.T_base_gripper, atol=1e-9)
    camera = read_intrinsics(rs.folder / "intrinsics.json")
    np.testing.assert_array_equal(camera.K, rs.intrinsics.K)
    truth = json.loads((rs.folder / "truth.json").read_text())
    np.testing.assert_allclose(truth["X"], rs.X)
    assert truth["board"] == CHESSBOARD and truth["setup"] == "eye-in-hand"
    # the chain holds exactly for the true poses, in the board's frame
    chain = rs.true_T_base_gripper @ rs.X @ rs.T_cam_target
    np.testing.assert_allclose(chain, np.broadcast_to(rs.Y, chain.shape), atol=1e-12)
    # the measured robot poses carry the robot noise (0.005 deg, 0.02 mm per axis)
    angles = np.degrees(rotation_distance(rs.T_base_gripper, rs.true_T_base_gripper))
    assert 0.001 < np.median(angles) < 0.03
    image = cv2.imread(str(rs.image_paths[0]), cv2.IMREAD_UNCHANGED)
    assert image.shape == (480, 640) and image.dtype == np.uint8


def test_seeded_sets_are_identical(tmp_path: Path, small_camera) -> None:
    options = {"board": CHARUCO, "intrinsics": small_camera, "rng": 7, "pose_format": "tum"}
    a = render_image_set(tmp_path / "a", 2, **options)
    b = render_image_set(tmp_path / "b", 2, **options)
    for pa, pb in zip(a.image_paths, b.image_paths, strict=True):
        assert pa.read_bytes() == pb.read_bytes()
    assert a.robot_path.read_bytes() == b.robot_path.read_bytes()
    assert a.robot_path.name == "robot.tum"
    c = render_image_set(tmp_path / "c", 2, **{**options, "rng": 8})
    assert c.image_paths[0].read_bytes() != a.image_paths[0].read_bytes()


@pytest.mark.parametrize(("board", "bound_px"), [(CHESSBOARD, 0.3), (CHARUCO, 0.2)])
def test_detected_corners_are_the_distorted_projections(render_small, board, bound_px) -> None:
    """The corners found in the rendered images are ``cv2.projectPoints`` of the true corners
    through the distorted camera (a view rendered without the distortion would be off by
    pixels: k1 = -0.15 moves the image corners by about 20 px)."""
    rs = render_small(board)
    detections = detect_board(rs.folder, board, workers=1)
    assert all(d.found for d in detections)
    errors = corner_errors(rs, detections)
    assert np.sqrt(np.mean(errors**2)) < bound_px
    assert np.max(errors) < 1.0


def test_degradations_change_the_image_and_not_the_geometry(small_camera) -> None:
    board = parse_board(CHARUCO)
    T = np.eye(4)  # fronto-parallel: the board's z away from the camera, 0.35 m ahead
    T[:3, 3] = [0.0, 0.0, 0.35] - board.object_points.mean(axis=0)
    clean = render_camera_view(board, small_camera, T, noise=ImageNoise.none(), rng=0)
    noisy = render_camera_view(board, small_camera, T, rng=0)
    assert clean.shape == noisy.shape == (480, 640)
    assert 1.0 < np.std(noisy.astype(float) - clean.astype(float)) < 60.0
    straight = Intrinsics(small_camera.K, np.zeros(5), small_camera.image_size)
    undistorted = render_camera_view(board, straight, T, noise=ImageNoise.none(), rng=0)
    assert np.mean(undistorted != clean) > 0.01  # the distortion is rendered
    for image, camera in ((clean, small_camera), (noisy, small_camera), (undistorted, straight)):
        det = cv2.aruco.CharucoDetector(board.cv_board()).detectBoard(image)
        p = board.object_points @ T[:3, :3].T + T[:3, 3]
        uv = cv2.projectPoints(p, np.zeros(3), np.zeros(3), camera.K, camera.dist)[0]
        uv = uv.reshape(-1, 2)
        found = np.asarray(det[0]).reshape(-1, 2)
        ids = np.asarray(det[1]).ravel()
        assert len(ids) == len(board.object_points)
        assert np.sqrt(np.mean(np.sum((found - uv[ids]) ** 2, axis=1))) < 0.2


def test_a_board_too_large_for_the_camera(tmp_path: Path, small_camera) -> None:
    with pytest.raises(InputError, match="stations show the whole board"):
        render_image_set(tmp_path, 3, board="chessboard:9x6:0.08", intrinsics=small_camera)


def mahalanobis(cal, X_true: np.ndarray) -> float:
    e = np.concatenate(
        [rotvec_from_matrix(X_true[:3, :3] @ cal.X[:3, :3].T), X_true[:3, 3] - cal.X[:3, 3]]
    )
    return float(np.sqrt(e @ np.linalg.solve(cal.covariance_X, e)))


@pytest.mark.parametrize("setup", SETUPS)
@pytest.mark.parametrize("board", [CHESSBOARD, CHARUCO])
def test_the_pipeline_recovers_X_to_the_accuracy_the_noise_allows(render_small, board, setup):
    """With the camera known and the noise model of the simulation (white robot noise,
    estimated), the X error is within the 99.9% bound of its reported covariance, which is itself
    small; with the defaults (intrinsics calibrated from the 8 views, robot held fixed), X is
    within the accuracy of 8 views at 640x480 (the principal point, from so few views, is the
    limit)."""
    rs = render_small(board, setup)
    detections = detect_board(rs.folder, board, workers=1)
    modelled = calibrate_from_images(
        rs.T_base_gripper,
        detections,
        board,
        setup=setup,
        intrinsics=rs.intrinsics,
        robot_noise="estimated",
    )
    assert mahalanobis(modelled, rs.X) < MAHALANOBIS_BOUND
    sd = np.sqrt(np.diag(modelled.covariance_X))
    assert np.degrees(sd[:3]).max() < 0.2 and 1e3 * sd[3:].max() < 2.0
    assert all(r.used for r in modelled.images)
    defaults = calibrate_from_images(rs.T_base_gripper, detections, board, setup=setup)
    assert np.degrees(rotation_distance(defaults.X, rs.X)) < 0.6
    assert translation_distance(defaults.X, rs.X) < 3e-3
    assert defaults.reprojection_rms_px < 0.5
    assert defaults.intrinsics_refined and defaults.intrinsics_source == "calibrated"


def test_robot_noise_auto_chooses_by_held_out_images(tmp_path: Path, small_camera) -> None:
    """White robot noise (the simulation's, here 0.05 deg and 0.2 mm): the robot model and the
    intrinsics are chosen by the held-out images (one Gauss-Newton step from the full fit,
    checked here against refits without each image), by the one-standard-error rule; the robot
    held exact predicts as well (within a standard error) but does not fit the corners, so the
    robot estimated, the model of these data, is taken."""
    from handeye.estimation.reprojection import leave_one_image_out

    rs = render_image_set(
        tmp_path, 10, board=CHARUCO, intrinsics=small_camera, robot_noise=Noise(0.05, 0.2), rng=2
    )
    cal = calibrate_from_images(rs.T_base_gripper, rs.folder, CHARUCO, robot_noise="auto")
    selection = cal.diagnostics["refinement"]["model_selection"]
    table = selection["held_out_rms_px"]
    assert {"robot fixed, intrinsics held", "robot fixed, intrinsics refined"} <= set(table)
    assert any(k.startswith("robot estimated") for k in table)
    chosen = selection["chosen"]
    assert cal.diagnostics["refinement"]["robot_model"] == chosen.split(",")[0].split()[1]
    for label, rms in table.items():  # nothing predicts better by more than a standard error
        assert rms > table[chosen] - selection["standard_error_px"][label] - 1e-9
    assert chosen.startswith("robot estimated") and "does not fit the corners" in selection["why"]
    assert cal.adequacy is not None and cal.adequacy.adequate
    fixed = calibrate_from_images(rs.T_base_gripper, rs.folder, CHARUCO, robot_noise="fixed")
    assert fixed.adequacy is not None and not fixed.adequacy.adequate
    assert fixed.fit is not None
    one_step, exact = leave_one_image_out(fixed.fit), leave_one_image_out(fixed.fit, exact=True)
    assert one_step.rms_px == pytest.approx(exact.rms_px, rel=0.03)
    np.testing.assert_allclose(one_step.steps[:, :12], exact.steps[:, :12], atol=2e-4)
